"""Bag writing and reading without DDS: topics, flush durability, truncated bags, bad input."""

import shutil

from formation_msgs.msg import TrajectorySet
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer

from formation_core import topics
from ground_station.bag import BagError, formation_typestore, open_bag
from ground_station.recording import BAG_VERSION, BagWriter, default_topics, known_topic, \
    merge_topics, parse_topic_entry, QOS_PROFILES

T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope='module')
def typestore():
    return formation_typestore()


def pose(i):
    msg = PoseStamped()
    msg.header.frame_id = 'world'
    msg.pose.position.x = float(i)
    return serialize_message(msg)


def write_poses(writer, first, count):
    for i in range(first, first + count):
        writer.write('/drone_0/uwb/pose', T0 + i * 20_000_000, pose(i))


def new_writer(path, typestore, storage):
    writer = BagWriter(path, typestore, storage)
    writer.add_topic('/drone_0/uwb/pose', 'geometry_msgs/msg/PoseStamped', QOS_PROFILES['sensor'])
    writer.add_topic(topics.TRAJECTORIES, 'formation_msgs/msg/TrajectorySet',
                     QOS_PROFILES['latched'])
    return writer


def snapshot(bag_dir, to):
    """What a SIGKILL leaves: the files as they are on disk now, writer still open."""
    shutil.copytree(bag_dir, to)
    return to


def test_default_topics_cover_the_team_with_the_contract_types():
    specs = default_topics(['drone_0', 'drone_1'])
    names = {s.name: s for s in specs}
    assert len(names) == len(specs) == 7 + 2 * 6
    assert names[topics.TRAJECTORIES].msgtype == 'formation_msgs/msg/TrajectorySet'
    assert names[topics.TRAJECTORIES].qos == 'latched'
    assert names[topics.GOALS].qos == names[topics.NOMINAL].qos == 'latched'
    assert names[topics.PLAN_STATUS].qos == 'status'
    assert names[topics.TEAM_HOLD].msgtype == 'formation_msgs/msg/TeamHold'
    assert names[topics.TEAM_HOLD].qos == names[topics.HEALTH].qos == 'latched'
    assert names[topics.MARKERS].msgtype == 'visualization_msgs/msg/MarkerArray'
    assert names[topics.MARKERS].qos == 'reliable'     # reliable, volatile, depth 10
    for drone in ('drone_0', 'drone_1'):
        assert names[topics.uwb_pose(drone)].msgtype == 'geometry_msgs/msg/PoseStamped'
        assert names[topics.ground_truth(drone)].msgtype == 'nav_msgs/msg/Odometry'
        assert names[topics.setpoint_accel(drone)].msgtype == 'geometry_msgs/msg/AccelStamped'
        assert names[topics.tracking(drone)].msgtype == 'formation_msgs/msg/TrackingStatus'
        assert names[topics.mavlink_state(drone)].msgtype == 'formation_msgs/msg/VehicleState'
        assert names[topics.mavlink_odom(drone)].msgtype == 'nav_msgs/msg/Odometry'
        assert names[topics.uwb_pose(drone)].qos == 'sensor'
        assert names[topics.mavlink_state(drone)].qos == 'state'
    assert known_topic(topics.ground_truth('drone_9')).msgtype == 'nav_msgs/msg/Odometry'
    assert known_topic('/chatter') is None


def test_every_default_type_is_in_the_typestore(typestore):
    for spec in default_topics(['drone_0']):
        assert spec.msgtype in typestore.fielddefs, spec.msgtype


@pytest.mark.parametrize('entry, expected', [
    ('/chatter:std_msgs/String', ('/chatter', 'std_msgs/msg/String', 'auto')),
    ('chatter:std_msgs/msg/String:latched', ('/chatter', 'std_msgs/msg/String', 'latched')),
    ('/a/b:geometry_msgs/PoseStamped:sensor', ('/a/b', 'geometry_msgs/msg/PoseStamped',
                                               'sensor')),
])
def test_topic_entries(entry, expected):
    spec = parse_topic_entry(entry)
    assert (spec.name, spec.msgtype, spec.qos) == expected


@pytest.mark.parametrize('entry, words', [
    ('/chatter', 'TOPIC:TYPE'),
    ('/chatter:String', 'pkg/msg/Type'),
    ('/chatter:std_msgs/String:fast', "'fast'"),
    ('/bad topic:std_msgs/String', 'bad topic name'),
    ('/a:b:c:d', 'TOPIC:TYPE'),
])
def test_bad_topic_entries_say_what_is_wrong(entry, words):
    with pytest.raises(ValueError, match=words):
        parse_topic_entry(entry)


def test_merge_keeps_the_first_and_rejects_type_clashes():
    a = parse_topic_entry('/x:std_msgs/String')
    assert merge_topics([a, a]) == [a]
    with pytest.raises(ValueError, match='two types'):
        merge_topics([a, parse_topic_entry('/x:std_msgs/Int32')])


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_closed_bag_reads_back_in_order_with_types_and_qos(tmp_path, typestore, storage):
    writer = new_writer(tmp_path / 'bag', typestore, storage)
    write_poses(writer, 0, 30)
    writer.write(topics.TRAJECTORIES, T0 + 5, serialize_message(TrajectorySet(switch_id=4)))
    writer.close()
    assert (tmp_path / 'bag' / 'metadata.yaml').exists()
    with open_bag(tmp_path / 'bag') as bag:
        assert bag.complete and bag.warnings == [] and bag.storage == storage
        assert bag.topics['/drone_0/uwb/pose'].count == 30
        assert bag.topics[topics.TRAJECTORIES].msgtype == 'formation_msgs/msg/TrajectorySet'
        assert bag.topics[topics.TRAJECTORIES].qos[0] == QOS_PROFILES['latched']
        rows = list(bag.messages())
        assert [r[1] for r in rows] == sorted(r[1] for r in rows)
        assert rows[1][0] == topics.TRAJECTORIES
        assert bag.decode(rows[1][2], 'formation_msgs/msg/TrajectorySet').switch_id == 4
        poses = [bag.decode(d, 'geometry_msgs/msg/PoseStamped').pose.position.x
                 for t, _, d in bag.messages(['/drone_0/uwb/pose'])]
        assert poses == list(range(30))
        assert bag.duration == pytest.approx(29 * 0.02)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_killed_writer_keeps_everything_up_to_its_last_flush(tmp_path, typestore, storage):
    writer = new_writer(tmp_path / 'bag', typestore, storage)
    write_poses(writer, 0, 40)
    writer.write(topics.TRAJECTORIES, T0 + 5, serialize_message(TrajectorySet(switch_id=2)))
    before = snapshot(tmp_path / 'bag', tmp_path / 'before_flush')
    writer.flush()
    write_poses(writer, 40, 25)  # after the flush: may be lost
    killed = snapshot(tmp_path / 'bag', tmp_path / 'killed')
    writer.close()

    with open_bag(killed) as bag:
        assert not bag.complete
        assert any('metadata.yaml' in w for w in bag.warnings)
        assert bag.topics['/drone_0/uwb/pose'].count == 40
        xs = [bag.decode(d, 'geometry_msgs/msg/PoseStamped').pose.position.x
              for _, _, d in bag.messages(['/drone_0/uwb/pose'])]
        assert xs == list(range(40))
        assert bag.topics[topics.TRAJECTORIES].count == 1
    with open_bag(before) as bag:  # nothing flushed yet: an empty but readable bag
        assert bag.message_count == 0 and not bag.complete
    with open_bag(tmp_path / 'bag') as bag:
        assert bag.complete and bag.topics['/drone_0/uwb/pose'].count == 65


def test_mcap_cut_anywhere_reads_a_prefix(tmp_path, typestore):
    writer = new_writer(tmp_path / 'bag', typestore, 'mcap')
    for chunk in range(5):
        write_poses(writer, chunk * 20, 20)
        writer.flush()
    writer.close()
    data = (tmp_path / 'bag' / 'bag.mcap').read_bytes()
    full = 100
    seen = set()
    for cut in np.linspace(9, len(data) - 1, 23).astype(int):
        path = tmp_path / f'cut{cut}.mcap'
        path.write_bytes(data[:cut])
        with open_bag(path) as bag:
            xs = [bag.decode(d, 'geometry_msgs/msg/PoseStamped').pose.position.x
                  for _, _, d in bag.messages()]
        assert xs == list(range(len(xs))), cut  # a prefix, never a half-read message
        seen.add(len(xs))
    assert min(seen) == 0 and full in seen and len(seen) >= 4


def test_bad_paths_are_one_clear_error(tmp_path):
    with pytest.raises(BagError, match='no bag at'):
        open_bag(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='not a bag'):
        open_bag(tmp_path / 'empty')
    (tmp_path / 'fake.mcap').write_bytes(b'this is not mcap at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        open_bag(tmp_path / 'fake.mcap')
    (tmp_path / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match='not a bag'):
        open_bag(tmp_path / 'notes.txt')


def test_unknown_topics_are_named(tmp_path, typestore):
    writer = new_writer(tmp_path / 'bag', typestore, 'mcap')
    write_poses(writer, 0, 3)
    writer.close()
    with open_bag(tmp_path / 'bag') as bag:
        with pytest.raises(BagError, match='unknown topic /nope'):
            list(bag.messages(['/drone_0/uwb/pose', '/nope']))


def test_writer_refuses_to_overwrite_and_unknown_types(tmp_path, typestore):
    (tmp_path / 'taken').mkdir()
    with pytest.raises(ValueError, match='exists already'):
        BagWriter(tmp_path / 'taken', typestore)
    with pytest.raises(ValueError, match='unknown storage'):
        BagWriter(tmp_path / 'x', typestore, 'rosbag1')
    writer = BagWriter(tmp_path / 'bag', typestore)
    with pytest.raises(ValueError, match='unknown message type foo_msgs/msg/Bar'):
        writer.add_topic('/bar', 'foo_msgs/msg/Bar')
    writer.close()


# many messages at once: cdr_columns against rosbags, message by message -------------------
def _random_messages(rng, count):
    """Odometry, PoseStamped, AccelStamped and TrackingStatus with random values and frame ids
    of every length (empty included), serialized by rclpy as DDS would."""
    from formation_msgs.msg import TrackingStatus
    from geometry_msgs.msg import AccelStamped
    from nav_msgs.msg import Odometry
    names = ['', 'w', 'world', 'drone_12/base_link', 'a' * 37, 'ünïcode']
    out = {'nav_msgs/msg/Odometry': [], 'geometry_msgs/msg/PoseStamped': [],
           'geometry_msgs/msg/AccelStamped': [], 'formation_msgs/msg/TrackingStatus': []}
    for _ in range(count):
        stamp_sec, stamp_ns = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
        odom = Odometry(child_frame_id=str(rng.choice(names)))
        pose_msg, accel, tracking = PoseStamped(), AccelStamped(), TrackingStatus(
            drone=str(rng.choice(names)), state=int(rng.integers(0, 4)),
            switch_id=int(rng.integers(0, 2**32)), saturated=bool(rng.integers(0, 2)))
        for msg in (odom, pose_msg, accel, tracking):
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_sec, stamp_ns
            msg.header.frame_id = str(rng.choice(names))
        v = rng.normal(size=20)
        odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = v[:3]
        (odom.pose.pose.orientation.x, odom.pose.pose.orientation.y,
         odom.pose.pose.orientation.z, odom.pose.pose.orientation.w) = v[3:7]
        odom.pose.covariance = rng.normal(size=36)
        odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = \
            v[7:10]
        pose_msg.pose.position.x, pose_msg.pose.position.y, pose_msg.pose.position.z = \
            v[10:13]
        accel.accel.linear.x, accel.accel.linear.y, accel.accel.linear.z = v[13:16]
        tracking.position_error_norm, tracking.virtual_time, tracking.s_dot = v[16:19]
        for msg, kind in ((odom, 'nav_msgs/msg/Odometry'),
                          (pose_msg, 'geometry_msgs/msg/PoseStamped'),
                          (accel, 'geometry_msgs/msg/AccelStamped'),
                          (tracking, 'formation_msgs/msg/TrackingStatus')):
            out[kind].append(serialize_message(msg))
    return out


def _field(msg, path):
    for part in path.split('.'):
        msg = getattr(msg, part)
    return msg


def test_columns_equal_rosbags_message_by_message(typestore):
    from ground_station.bag import cdr_columns
    from ground_station.flight import _FIELDS
    messages = _random_messages(np.random.default_rng(3), 300)
    extra = {'nav_msgs/msg/Odometry': ['pose.covariance', 'twist.covariance'],
             'formation_msgs/msg/TrackingStatus': ['drone', 'state', 'switch_id', 'saturated',
                                                   'stale_pose', 's_dot', 'virtual_time',
                                                   'position_error.y']}
    for msgtype, payloads in messages.items():
        fields = list(_FIELDS[msgtype]) + extra.get(msgtype, [])
        columns = cdr_columns(payloads, msgtype, typestore, fields)
        decoded = [typestore.deserialize_cdr(p, msgtype) for p in payloads]
        for path in fields:
            expected = [_field(m, path) for m in decoded]
            if isinstance(expected[0], str):
                assert columns[path] == expected, path
            else:
                np.testing.assert_array_equal(columns[path], np.array(expected), path)
    assert cdr_columns([], 'geometry_msgs/msg/PoseStamped', typestore,
                       ['pose.position.x'])['pose.position.x'].shape == (0,)


def test_columns_refuse_what_they_do_not_walk(typestore):
    from ground_station.bag import cdr_columns, NotColumnar
    good = pose(1)
    with pytest.raises(NotColumnar, match='SEQUENCE'):
        cdr_columns([serialize_message(TrajectorySet())], 'formation_msgs/msg/TrajectorySet',
                    typestore, ['duration'])
    with pytest.raises(NotColumnar, match='ends before'):
        cdr_columns([good, good[:30]], 'geometry_msgs/msg/PoseStamped', typestore,
                    ['pose.position.x'])
    big_endian = bytes(typestore.serialize_cdr(typestore.deserialize_cdr(
        good, 'geometry_msgs/msg/PoseStamped'), 'geometry_msgs/msg/PoseStamped',
        little_endian=False))
    with pytest.raises(NotColumnar, match='little-endian'):
        cdr_columns([good, big_endian], 'geometry_msgs/msg/PoseStamped', typestore,
                    ['pose.position.x'])
    with pytest.raises(NotColumnar, match='no field'):
        cdr_columns([good], 'geometry_msgs/msg/PoseStamped', typestore, ['pose.position.w'])


def test_flight_loads_the_same_from_columns_and_message_by_message(tmp_path, monkeypatch):
    """The report's loader reads columns; forced onto rosbags message by message (what it
    falls back to) it loads the very same flight."""
    from ground_station import bag as bag_module
    from ground_station.flight import load_flight
    from ground_station.synthetic import write_bag
    path = tmp_path / 'flight'
    write_bag(path, count=2, seconds=6.0, period=3.0, duration=2.0)
    with open_bag(path) as bag:
        fast = load_flight(bag)

    def refuse(*args, **kwargs):
        raise bag_module.NotColumnar('forced')

    monkeypatch.setattr(bag_module, 'cdr_columns', refuse)
    with open_bag(path) as bag:
        slow = load_flight(bag)
    assert fast.names == slow.names == ['drone_0', 'drone_1']
    assert [r.switch_id for r in fast.trajectories] == [1, 2]
    for name in fast.names:
        for part in ('position', 'velocity', 'setpoint', 'tracking_error'):
            a, b = getattr(fast.drones[name], part), getattr(slow.drones[name], part)
            np.testing.assert_array_equal(a.t, b.t)
            np.testing.assert_array_equal(a.values, b.values)
        assert len(fast.drones[name].position) == 300


# the recorder's batch write: the same bag as one write per message -------------------------
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_write_many_gives_the_bag_write_gives(tmp_path, typestore, storage):
    rng = np.random.default_rng(4)
    names = ['/drone_0/uwb/pose', '/drone_1/uwb/pose', topics.TRAJECTORIES]
    batches = []  # (topic, rows): 0-29 rows of 100 B-6 kB (5 MB: chunks close mid-batch)
    for k in range(120):
        rows = [(bytes(rng.integers(0, 256, int(rng.integers(100, 6000)), dtype=np.uint8)),
                 T0 + int(rng.integers(-10**9, 10**10))) for _ in range(int(rng.integers(0, 30)))]
        batches.append((names[k % 3], rows))
    bags = {}
    for way in ('one', 'many'):
        path = tmp_path / way / 'bag'
        path.parent.mkdir()
        writer = BagWriter(path, typestore, storage)
        for name in names:
            writer.add_topic(name, 'geometry_msgs/msg/PoseStamped' if 'pose' in name else
                             'formation_msgs/msg/TrajectorySet', QOS_PROFILES['sensor'])
        for name, rows in batches:
            if way == 'one':
                for data, t in rows:
                    writer.write(name, t, data)
            else:
                writer.write_many(name, rows)
        assert writer.message_count == sum(len(rows) for _, rows in batches)
        counts = dict(writer.counts)
        writer.close()
        bags[way] = path, counts
    assert bags['one'][1] == bags['many'][1]
    if storage == 'mcap':  # byte for byte: records, chunk boundaries, indexes, statistics
        assert (bags['one'][0] / 'bag.mcap').read_bytes() == \
            (bags['many'][0] / 'bag.mcap').read_bytes()
    assert (bags['one'][0] / 'metadata.yaml').read_text() == \
        (bags['many'][0] / 'metadata.yaml').read_text()
    with open_bag(bags['one'][0]) as one, open_bag(bags['many'][0]) as many:
        assert list(one.messages()) == list(many.messages())
        assert len(list(many.messages())) == sum(len(rows) for _, rows in batches)


def test_batch_write_and_chunk_close_give_the_bytes_rosbags_gives(tmp_path, typestore):
    """``write_many`` and the packed chunk close (``recording._close_mcap_chunk``, bound to the
    writer) against rosbags' own ``Writer`` untouched: the same ``.mcap`` byte for byte,
    over chunks closed by size (5 MB) and by the close."""
    rng = np.random.default_rng(7)
    names = [f'/drone_{i}/uwb/pose' for i in range(40)]
    batches = [(names[k % 40], [(bytes(rng.integers(0, 256, int(rng.integers(40, 3000)),
                                                    dtype=np.uint8)), T0 + k * 10**6 + j)
                                for j in range(int(rng.integers(1, 12)))])
               for k in range(800)]
    qos = QOS_PROFILES['sensor']
    msgdef = typestore.generate_msgdef('geometry_msgs/msg/PoseStamped', ros_version=2)[0]
    rihs01 = typestore.hash_rihs01('geometry_msgs/msg/PoseStamped')
    (tmp_path / 'plain').mkdir()
    (tmp_path / 'ours').mkdir()
    plain = Writer(tmp_path / 'plain' / 'bag', version=BAG_VERSION,
                   storage_plugin=StoragePlugin.MCAP)
    plain.open()
    connections = {name: plain.add_connection(name, 'geometry_msgs/msg/PoseStamped',
                                              msgdef=msgdef, rihs01=rihs01,
                                              offered_qos_profiles=[qos]) for name in names}
    ours = BagWriter(tmp_path / 'ours' / 'bag', typestore)
    for name in names:
        ours.add_topic(name, 'geometry_msgs/msg/PoseStamped', qos)
    for name, rows in batches:
        for data, t in rows:
            plain.write(connections[name], t, data)
        ours.write_many(name, rows)
    plain.close()
    ours.close()
    assert (tmp_path / 'plain' / 'bag' / 'bag.mcap').stat().st_size > 5 * 2**20
    assert (tmp_path / 'ours' / 'bag' / 'bag.mcap').read_bytes() == \
        (tmp_path / 'plain' / 'bag' / 'bag.mcap').read_bytes()
