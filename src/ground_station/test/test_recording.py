"""The recorder as a process over real DDS, independent readers, replay, report, the CLI.

One synthetic flight (three drones, 50 Hz, 4 s) is recorded once per module by a real
recorder process; the tests read that bag with the ``mcap`` and ``rosbags`` readers, replay it
and report on it. Other tests kill a recorder, record to sqlite3, and run ``formation record``.
"""

import os
from pathlib import Path
import signal
import sqlite3
import subprocess
import sys
import time
from types import SimpleNamespace

from formation_msgs.msg import TrajectorySet
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import String

from formation_core import topics
from formation_testing.harness import latched_qos, RosHarness
from formation_testing.processes import executable, ProcessGroup
from ground_station import cli
from ground_station.bag import open_bag
from ground_station.recorder_node import RecorderNode
from ground_station.recording import known_topic
from ground_station.replay import Replayer
from ground_station.rosio import message_class, to_rclpy
from ground_station.synthetic import SyntheticFlight

DRONES = ['drone_0', 'drone_1', 'drone_2']
STARTS = {'drone_0': (1.0, 1.0, 1.0), 'drone_1': (1.0, 5.0, 1.0), 'drone_2': (1.5, 2.5, 3.5)}
GOALS = {'drone_0': (2.0, 2.0, 1.0), 'drone_1': (2.0, 3.6, 1.0), 'drone_2': (2.0, 2.8, 3.5)}
OFFSET = (0.0, 0.0, 0.05)


def recorder_command(output, *parameters):
    args = [executable('ground_station', 'recorder'), '--ros-args', '-p', f'output:={output}']
    for parameter in parameters:
        args += ['-p', parameter]
    return args


def is_reliable(name):
    spec = known_topic(name)
    return spec is not None and spec.profile.reliability.name == 'RELIABLE'


def is_subsequence(part, whole):
    iterator = iter(whole)
    return all(any(item == other for other in iterator) for item in part)


def padded(data):
    """CDR bytes padded to a multiple of 4, as DDS sends them (the padding carries nothing)."""
    return bytes(data) + b'\0' * (-len(data) % 4)


def assert_recorded(recorded, sent):
    """Reliable topics exactly, best-effort ones at least 90 % and in order."""
    for name, payloads in sent.items():
        got = recorded.get(name, [])
        got, payloads = [padded(d) for d in got], [padded(d) for d in payloads]
        if is_reliable(name):
            assert got == payloads, name
        else:
            assert len(got) >= 0.9 * len(payloads), (name, len(got), len(payloads))
            assert is_subsequence(got, payloads), name


def fly(harness, flight, what='the recorder'):
    harness.wait_for(flight.all_matched, 60, f'{what} to subscribe to every topic')
    flight.begin()
    harness.wait_for(lambda: flight.finished, 60, 'the synthetic flight to end')
    harness.spin_for(0.2)
    flight.stop()


def payloads(bag):
    return {name: [d for _, _, d in bag.messages([name])] for name in bag.topics}


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp('flight') / 'flight'
    group, harness = ProcessGroup(), RosHarness()
    try:
        recorder = group.start(recorder_command(out, 'drones:=[drone_0, drone_1, drone_2]',
                                                'flush_period:=0.5'))
        flight = SyntheticFlight(harness.node('synthetic_flight'), STARTS, GOALS, duration=4.0,
                                 delay=0.5, offset=OFFSET)
        fly(harness, flight)
        hashes = {name: {str(e.topic_type_hash)
                         for e in harness.helper.get_publishers_info_by_topic(name)}
                  for name in flight.publishers}
        harness.spin_for(1.0)  # the last best-effort samples are in flight
        _, err = group.stop(recorder, timeout=30)
        assert recorder.returncode == 0, err
    finally:  # the synthetic publishers go too: the tests must hear only the replays
        harness.close()
        group.stop_all()
    return SimpleNamespace(path=out, sent=flight.sent, hashes=hashes, log=err)


# the bag a clean stop leaves --------------------------------------------------------------
def test_clean_stop_writes_a_complete_bag(recorded):
    assert (recorded.path / 'metadata.yaml').exists()
    assert (recorded.path / 'flight.mcap').exists()
    assert 'closed' in recorded.log
    with open_bag(recorded.path) as bag:
        assert bag.complete and bag.warnings == []
        assert set(bag.topics) == set(recorded.sent)
        assert_recorded(payloads(bag), recorded.sent)


def test_mcap_library_reads_and_decodes_the_bag(recorded):
    with open(recorded.path / 'flight.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == set(recorded.sent)
        counts = {channels_id_topic: 0 for channels_id_topic in channels}
        for cid, count in summary.statistics.channel_message_counts.items():
            counts[summary.channels[cid].topic] = count
        for name, sent in recorded.sent.items():
            schema = summary.schemas[channels[name].schema_id]
            assert schema.name == known_topic(name).msgtype and schema.encoding == 'ros2msg'
            assert channels[name].message_encoding == 'cdr'
            if is_reliable(name):
                assert counts[name] == len(sent), name
            else:
                assert 0.9 * len(sent) <= counts[name] <= len(sent), name
        decoded = list(reader.iter_decoded_messages(topics=[topics.TRAJECTORIES]))
    assert len(decoded) == 1
    msg = decoded[0].decoded_message
    sent = deserialize_message(recorded.sent[topics.TRAJECTORIES][0], TrajectorySet)
    assert msg.switch_id == sent.switch_id == 1
    assert [t.drone for t in msg.trajectories] == DRONES
    for got, want in zip(msg.trajectories, sent.trajectories):
        np.testing.assert_array_equal(got.knots, want.knots)
        assert [(p.x, p.y, p.z) for p in got.control_points] == \
            [(p.x, p.y, p.z) for p in want.control_points]
    assert msg.check.radius == 0.75


def test_rosbags_reader_reads_the_bag_with_the_publishers_type_hashes(recorded):
    with AnyReader([recorded.path]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert set(by_topic) == set(recorded.sent)
        for name, connection in by_topic.items():
            assert connection.msgtype == known_topic(name).msgtype
            assert recorded.hashes[name] == {connection.digest}, name
            if is_reliable(name):
                assert connection.msgcount == len(recorded.sent[name])
        gt = by_topic[topics.ground_truth('drone_1')]
        positions = [reader.deserialize(data, gt.msgtype).pose.pose.position
                     for _, _, data in reader.messages([gt])]
        status = [reader.deserialize(d, 'formation_msgs/msg/TrackingStatus')
                  for _, _, d in reader.messages([by_topic[topics.tracking('drone_0')]])]
        markers = [reader.deserialize(d, 'visualization_msgs/msg/MarkerArray')
                   for _, _, d in reader.messages([by_topic[topics.MARKERS]])]
    assert (positions[0].x, positions[0].y) == pytest.approx(STARTS['drone_1'][:2])
    assert (positions[-1].x, positions[-1].y) == pytest.approx(GOALS['drone_1'][:2])
    assert status[0].drone == 'drone_0'
    # the markers of the flight (Foxglove draws them from the bag): a cylinder per drone
    assert len(markers) >= 30 and all(m.header.frame_id == 'world' for m in markers[-1].markers)
    assert sorted(m.id for m in markers[-1].markers if m.ns == 'drones') == [0, 1, 2]
    assert status[0].position_error_norm == pytest.approx(0.05)


# replay ----------------------------------------------------------------------------------
def subscribe_raw(ros, bag, names, received):
    for name in names:
        info = bag.topics[name]
        ros.helper.create_subscription(
            message_class(info.msgtype), name,
            lambda data, name=name: received[name].append((time.monotonic(), data)),
            to_rclpy(info.qos[0], depth=200), raw=True)


def test_replay_reproduces_payloads_order_and_timing(ros, recorded):
    rate = 2.0
    with open_bag(recorded.path) as bag:
        expected = payloads(bag)
        stamp_of = {data: t for _, t, data in bag.messages()}
        replayer = Replayer(ros.node('replayer'), bag, rate=rate)
        publishers = replayer.prepare()
        assert publishers[topics.TRAJECTORIES].qos_profile.durability == \
            DurabilityPolicy.TRANSIENT_LOCAL
        assert publishers[topics.uwb_pose('drone_0')].qos_profile.reliability == \
            ReliabilityPolicy.BEST_EFFORT
        received = {name: [] for name in bag.topics}
        subscribe_raw(ros, bag, bag.topics, received)
        ros.wait_for(lambda: all(p.get_subscription_count() for p in publishers.values()), 30,
                     'the test subscriptions to match the replay publishers')
        replayer.start()
        ros.wait_for(lambda: not replayer._thread.is_alive(), 60, 'the replay to end')
        ros.spin_for(0.5)
        result = replayer.result
        replayer.close()
    assert result.published == sum(len(v) for v in expected.values())
    assert_recorded({n: [d for _, d in got] for n, got in received.items()}, expected)
    # timing: arrival times follow the recorded receive times divided by the rate
    gt = received[topics.ground_truth('drone_0')]
    arrival = np.array([t for t, _ in gt])
    original = np.array([stamp_of[d] for _, d in gt]) * 1e-9
    replayed = (arrival - arrival[0]) * rate
    span = original[-1] - original[0]
    assert span > 3.5
    assert replayed[-1] == pytest.approx(span, rel=0.1)
    assert np.max(np.abs(replayed - (original - original[0]))) < 0.5


def test_replay_window_filter_loop_and_latched_catch_up(ros, recorded):
    gt = topics.ground_truth('drone_2')
    with open_bag(recorded.path) as bag:
        stamp_of = {data: (t - bag.start) * 1e-9 for _, t, data in bag.messages([gt])}
        replayer = Replayer(ros.node('replayer'), bag, rate=4.0, loop=True,
                            topics=[topics.TRAJECTORIES, gt], start=2.0, duration=1.0)
        publishers = replayer.prepare()
        assert set(publishers) == {topics.TRAJECTORIES, gt}
        received = {topics.TRAJECTORIES: [], gt: []}
        subscribe_raw(ros, bag, received, received)
        ros.wait_for(lambda: all(p.get_subscription_count() for p in publishers.values()), 30,
                     'the test subscriptions to match the replay publishers')
        replayer.start()
        ros.wait_for(lambda: replayer.result is not None and replayer.result.loops >= 2, 60,
                     'two loops of the replay')
        replayer.stop()
        ros.spin_for(0.3)
        replayer.close()
    # the TrajectorySet was recorded before 2 s: re-sent at the start of every loop
    loops = replayer.result.loops
    assert len(received[topics.TRAJECTORIES]) >= loops >= 2
    times = [stamp_of[d] for _, d in received[gt]]
    assert times and min(times) >= 2.0 - 1e-6 and max(times) < 3.0, (min(times), max(times))
    # each pass sends the ~50 samples of the window (best effort: most of them arrive)
    assert len(times) > 0.6 * 50 * loops, (len(times), loops)


# report and command line -----------------------------------------------------------------
def test_report_of_the_recorded_flight(recorded, tmp_path, capsys):
    assert cli.main(['report', str(recorded.path), '-o', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert 'minimum separation: 1.6' in out and 'constraint violations: none' in out
    names = {p.name for p in tmp_path.iterdir()}
    assert {'trajectories.png', 'separation.png', 'summary.txt', 'summary.json'} <= names
    assert {f'{kind}_{d}.png' for kind in ('tracking', 'motion') for d in DRONES} <= names
    import json
    summary = json.loads((tmp_path / 'summary.json').read_text())
    # drone_2 flies 2.5 m above the others: never vertically overlapping, never counted
    assert summary['min_separation']['distance'] == pytest.approx(1.6, abs=0.02)
    assert summary['min_separation']['pair'] == ['drone_0', 'drone_1']
    assert summary['vehicle']['source'] == 'recorded TrajectorySet check'
    assert summary['worst_tracking_error']['error'] == pytest.approx(0.05, abs=1e-6)
    assert summary['worst_tracking_error']['reported_by_controllers'] == pytest.approx(0.05)
    assert summary['conflicts'] == [] and summary['violations'] == []
    assert summary['drones'] == {d: 'ground truth' for d in DRONES}
    # a taller vehicle makes drone_2 overlap: the 0.8 m pair appears, as a conflict
    assert cli.main(['report', str(recorded.path), '-o', str(tmp_path / 'tall'),
                     '--half-height', '1.3', '--drones', 'drone_0']) == 0
    summary = json.loads((tmp_path / 'tall' / 'summary.json').read_text())
    assert summary['min_separation']['pair'] == ['drone_0', 'drone_2']
    assert summary['min_separation']['distance'] == pytest.approx(0.8, abs=0.02)
    assert len(summary['conflicts']) == 2
    assert not (tmp_path / 'tall' / 'tracking_drone_1.png').exists()


@pytest.mark.parametrize('args, words', [
    (['replay', '/no/such/bag'], 'no bag at /no/such/bag'),
    (['report', '/no/such/bag', '-o', '/tmp/x'], 'no bag at /no/such/bag'),
])
def test_missing_bag_is_one_line_and_exit_1(args, words, capsys):
    assert cli.main(args) == 1
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1


def test_unknown_replay_topic_is_named(recorded, capsys):
    assert cli.main(['replay', str(recorded.path), '--topics', topics.GOALS, '/nope']) == 1
    err = capsys.readouterr().err.strip()
    assert 'unknown topic /nope' in err and len(err.splitlines()) == 1


def test_replay_command_runs_a_bag(recorded, capsys):
    assert cli.main(['replay', str(recorded.path), '--rate', '20', '--delay', '0',
                     '--topics', topics.TRAJECTORIES, topics.uwb_pose('drone_0')]) == 0
    out = capsys.readouterr().out
    with open_bag(recorded.path) as bag:
        count = 1 + bag.topics[topics.uwb_pose('drone_0')].count
    assert f'replaying {recorded.path}: 2 topics, {count} messages' in out
    assert f'published {count} messages in 1 pass(es)' in out


# killed, sqlite3, parameters, formation record -------------------------------------------
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_killed_recorder_keeps_what_it_flushed(storage, ros, processes, tmp_path, capsys):
    out = tmp_path / 'killed'
    recorder = processes.start(recorder_command(out, f'storage:={storage}',
                                                'drones:=[drone_0]'))
    flight = SyntheticFlight(ros.node('synthetic_flight'), {'drone_0': (1.0, 1.0, 1.0)},
                             {'drone_0': (2.0, 1.5, 1.0)}, duration=1.5, delay=0.2)
    fly(ros, flight)
    ros.spin_for(2.5)  # more than the 1 s flush period since the last message
    os.killpg(recorder.pid, signal.SIGKILL)
    recorder.wait(timeout=30)
    assert not (out / 'metadata.yaml').exists()
    with open_bag(out) as bag:
        assert not bag.complete
        assert any('no metadata.yaml' in w for w in bag.warnings)
        assert_recorded(payloads(bag), flight.sent)
    # the readable part reports and replays, with a warning
    assert cli.main(['report', str(out), '-o', str(tmp_path / 'report')]) == 0
    captured = capsys.readouterr()
    assert 'warning' in captured.err and 'INCOMPLETE' in captured.out
    assert 'worst tracking error: 0.050 m' in captured.out
    assert cli.main(['replay', str(out), '--rate', '50', '--delay', '0']) == 0
    assert 'warning' in capsys.readouterr().err


def test_sqlite3_late_recorder_extra_topic_and_sigterm(ros, processes, tmp_path):
    out = tmp_path / 'late'
    goals = ros.publisher(message_class('formation_msgs/msg/FormationGoals'), topics.GOALS,
                          latched_qos())
    chatter = ros.publisher(String, '/extra/chatter', latched_qos(depth=5))
    goals.publish(message_class('formation_msgs/msg/FormationGoals')(switch_id=9))
    chatter.publish(String(data='before'))
    recorder = processes.start(recorder_command(out, 'storage:=sqlite3', 'drones:=[drone_0]',
                                                "topics:=['/extra/chatter:std_msgs/String']"))
    ros.wait_for(lambda: goals.get_subscription_count() and chatter.get_subscription_count(), 60,
                 'the recorder to subscribe (the extra topic once it sees the publisher)')
    ros.spin_for(1.0)  # the history reaches the new subscription before live samples do
    for i in range(5):
        chatter.publish(String(data=f'n{i}'))
    ros.spin_for(1.0)
    os.killpg(recorder.pid, signal.SIGTERM)
    _, err = processes.stop(recorder, timeout=30)
    assert recorder.returncode == 0, err
    assert (out / 'metadata.yaml').exists() and (out / 'late.db3').exists()
    with open_bag(out) as bag:
        assert bag.complete and bag.storage == 'sqlite3'
        got = [bag.decode(d, 'formation_msgs/msg/FormationGoals').switch_id
               for _, _, d in bag.messages([topics.GOALS])]
        assert got == [9]  # published before the recorder started: transient-local
        words = [bag.decode(d, 'std_msgs/msg/String').data
                 for _, _, d in bag.messages(['/extra/chatter'])]
        assert words == ['before'] + [f'n{i}' for i in range(5)]
        qos = bag.topics['/extra/chatter'].qos[0]
        assert qos.durability.name == 'TRANSIENT_LOCAL' and qos.reliability.name == 'RELIABLE'
    with sqlite3.connect(out / 'late.db3') as db:  # plain sqlite sees the rosbag2 schema
        (count,) = db.execute('SELECT count(*) FROM messages JOIN topics ON topic_id = '
                              "topics.id WHERE name = '/extra/chatter'").fetchone()
    assert count == 6


def test_recorder_node_parameters_and_subscription_qos(ros, tmp_path):
    node = RecorderNode(context=ros.context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag')),
        Parameter('drones', value=['drone_0']), Parameter('flush_period', value=0.25)])
    ros.add(node)
    assert node.flush_timer.timer_period_ns == 250_000_000
    assert not node.set_parameters([Parameter('flush_period', value=-1.0)])[0].successful
    assert node.set_parameters([Parameter('flush_period', value=0.5)])[0].successful
    assert node.flush_timer.timer_period_ns == 500_000_000
    result = node.set_parameters([Parameter('storage', value='sqlite3')])[0]
    assert not result.successful  # fixed while recording
    info = {name: node.get_subscriptions_info_by_topic(name)[0].qos_profile
            for name in (topics.TRAJECTORIES, topics.ground_truth('drone_0'),
                         topics.mavlink_state('drone_0'))}
    assert info[topics.TRAJECTORIES].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert info[topics.TRAJECTORIES].reliability == ReliabilityPolicy.RELIABLE
    assert info[topics.ground_truth('drone_0')].reliability == ReliabilityPolicy.BEST_EFFORT
    assert info[topics.mavlink_state('drone_0')].reliability == ReliabilityPolicy.RELIABLE
    assert len(node.specs) == 7 + 6


@pytest.mark.parametrize('parameters, words', [
    (['storage:=tape'], 'storage must be one of mcap, sqlite3'),
    (['executor:=threads'], 'executor must be one of drain, events'),
    (['drain_period:=0.0'], 'drain_period must be in (0, 1], got 0.0'),
    (['drain_period:=1.5'], 'drain_period must be in (0, 1], got 1.5'),
    (['drain_period:=fast'], 'drain_period'),
    (['queue_depth:=0'], 'queue_depth must be >= 1, got 0'),
    (["topics:=['/x:NotAType']"], 'bad message type'),
    (["topics:=['/x:nope_msgs/Thing']"], 'nope_msgs/msg/Thing is not installed'),
])
def test_recorder_refuses_bad_parameters(parameters, words, processes, tmp_path):
    recorder = processes.start(recorder_command(tmp_path / 'bag', *parameters))
    _, err = recorder.communicate(timeout=60)
    assert recorder.returncode == 2
    assert words in err
    assert not (tmp_path / 'bag').exists()


def test_formation_record_command(ros, processes, tmp_path):
    out = tmp_path / 'cli_bag'
    command = processes.start([sys.executable, '-m', 'ground_station.cli', 'record', '-o',
                               str(out), '--drones', '1', '--duration', '8'])
    flight = SyntheticFlight(ros.node('synthetic_flight'), {'drone_0': (1.0, 1.0, 1.0)},
                             {'drone_0': (1.5, 1.0, 1.0)}, duration=1.0, delay=0.1)
    fly(ros, flight, 'formation record')
    stdout, stderr = command.communicate(timeout=60)
    assert command.returncode == 0, stderr
    assert 'recording 13 topics' in stdout and f'wrote {out}' in stdout
    with open_bag(out) as bag:
        assert bag.complete
        assert bag.topics[topics.TRAJECTORIES].count == 1
        assert bag.topics[topics.ground_truth('drone_0')].count > 0
    assert Path(out / 'cli_bag.mcap').exists()
    assert subprocess.run(['formation', 'record', '--help'], capture_output=True,
                          timeout=60).returncode == 0


def test_recorder_with_the_events_executor(ros, processes, tmp_path):
    """``executor:=events`` (the alternative the bench compares): one callback per message,
    stamped with the callback's time; the same bag otherwise."""
    out = tmp_path / 'events'
    recorder = processes.start(recorder_command(out, 'executor:=events',
                                                'drones:=[drone_0, drone_1, drone_2]'))
    flight = SyntheticFlight(ros.node('synthetic_events'), STARTS, GOALS, duration=2.0,
                             delay=0.5, offset=OFFSET)
    fly(ros, flight)
    ros.spin_for(1.0)
    _, err = processes.stop(recorder, timeout=30)
    assert recorder.returncode == 0, err
    with open_bag(out) as bag:
        assert bag.complete
        assert_recorded(payloads(bag), flight.sent)


def test_a_burst_is_recorded_whole_and_in_order(ros, processes, tmp_path):
    """Bursts of queue_depth messages between two drains (10 Hz): every one, in order, with
    receipt times that never go back; the close logs the drains' figures."""
    out = tmp_path / 'burst'
    recorder = processes.start(recorder_command(out, 'drones:=[drone_0]',
                                                "topics:=['/burst/chatter:std_msgs/String:"
                                                "reliable']"))
    qos = to_rclpy(known_topic(topics.mavlink_state('drone_0')).profile, depth=100)
    chatter = ros.publisher(String, '/burst/chatter', qos)
    ros.wait_for(chatter.get_subscription_count, 60, 'the recorder to subscribe')
    ros.spin_for(0.5)
    for rounds in range(3):
        for i in range(100):  # the subscription's depth, at once
            chatter.publish(String(data=f'{rounds}.{i}'))
        ros.spin_for(0.5)
    os.killpg(recorder.pid, signal.SIGINT)
    _, err = processes.stop(recorder, timeout=30)
    assert recorder.returncode == 0, err
    with open_bag(out) as bag:
        assert bag.complete
        rows = list(bag.messages(['/burst/chatter']))
        words = [bag.decode(d, 'std_msgs/msg/String').data for _, _, d in rows]
    assert words == [f'{r}.{i}' for r in range(3) for i in range(100)]
    stamps = [t for _, t, _ in rows]
    assert stamps == sorted(stamps) and stamps[0] > 0
    assert 'drained every 100 ms: p95 ' in err


def test_the_recorder_deepens_fast_dds_shared_memory_port_unless_told_otherwise():
    import xml.etree.ElementTree as ElementTree
    from ground_station.recorder_node import deep_shm_profile, SHM_PORT_QUEUE
    environ = {'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp'}
    path = deep_shm_profile(environ)
    try:
        assert environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == path
        tree = ElementTree.parse(path)
        ns = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
        types = [e.text for e in tree.iter(f'{ns}type')]
        assert types == ['SHM', 'UDPv4']  # Fast DDS's default transports, nothing less
        assert [int(e.text) for e in tree.iter(f'{ns}port_queue_capacity')] == [SHM_PORT_QUEUE]
    finally:
        os.unlink(path)
    for chosen in ({'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'},
                   {'FASTRTPS_DEFAULT_PROFILES_FILE': '/x.xml'},
                   {'FASTDDS_DEFAULT_PROFILES_FILE': '/x.xml'}):
        environ = dict(chosen)
        assert deep_shm_profile(environ) is None and environ == chosen
    environ = {'FASTDDS_BUILTIN_TRANSPORTS': ''}  # empty: Fast DDS's defaults
    assert deep_shm_profile(environ) is None and environ == {}
    environ = {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}
    assert deep_shm_profile(environ) is None and 'FASTRTPS_DEFAULT_PROFILES_FILE' not in environ
