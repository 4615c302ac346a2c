"""What a flight recording holds, and the bag writer that survives a killed recorder.

No rclpy. :func:`default_topics` lists the topics recorded for a team, each with its type and
the QoS its publisher offers (the contracts of DESIGN.md); :class:`BagWriter` writes CDR bytes
to a rosbag2 bag with the ``rosbags`` library and :meth:`BagWriter.flush` pushes everything
received so far to the file, so a recorder killed with SIGKILL loses only what came after its
last flush.
"""

from collections import defaultdict
from dataclasses import dataclass
from io import BytesIO
from itertools import chain
from pathlib import Path
import re
import struct
from types import MethodType

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, \
    QosTime
from rosbags.rosbag2 import CompressionMode, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter, PendingChunk, write_record, write_string, \
    write_uint16, write_uint32, write_uint64
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

from formation_core import topics

#: Storage plugins by name (``storage`` parameter, ``--storage`` option).
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
#: rosbag2 metadata version written (ROS 2 Jazzy's rosbag2 writes and reads version 9).
BAG_VERSION = 9
#: Drones recorded when none are named.
DEFAULT_DRONES = tuple(f'drone_{i}' for i in range(6))


def _qos(reliability, durability, depth):
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, depth, reliability, durability, zero, zero,
               QosLiveliness.AUTOMATIC, zero, False)


#: QoS profiles by name: what each kind of publisher offers (DESIGN.md contracts). ``auto``
#: (user topics only) means: adopt what the topic's publishers offer once one appears.
QOS_PROFILES = {
    'latched': _qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1),
    'sensor': _qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 5),
    'status': _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 10),
    'state': _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 1),
    'reliable': _qos(QosReliability.RELIABLE, QosDurability.VOLATILE, 10),
    'best_effort': _qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 10),
}
QOS_NAMES = tuple(QOS_PROFILES) + ('auto',)


@dataclass(frozen=True)
class TopicSpec:
    """A topic to record.

    Attributes
    ----------
    name : str
        Absolute topic name.
    msgtype : str
        ``pkg/msg/Type``.
    qos : str
        A key of :data:`QOS_PROFILES`, or ``auto``.
    """

    name: str
    msgtype: str
    qos: str

    @property
    def profile(self):
        """The rosbags QoS profile its publishers offer (``None`` for ``auto``)."""
        return QOS_PROFILES.get(self.qos)


def default_topics(drones=DEFAULT_DRONES):
    """The topics a flight recording holds: the team-wide plans, then each drone's topics.

    Parameters
    ----------
    drones : sequence of str
        Drone names.

    Returns
    -------
    list of TopicSpec
    """
    specs = [
        TopicSpec(topics.GOALS, 'formation_msgs/msg/FormationGoals', 'latched'),
        TopicSpec(topics.NOMINAL, 'formation_msgs/msg/NominalPlan', 'latched'),
        TopicSpec(topics.TRAJECTORIES, 'formation_msgs/msg/TrajectorySet', 'latched'),
        TopicSpec(topics.PLAN_STATUS, 'formation_msgs/msg/PlanStatus', 'status'),
        # the supervisor's: every team hold (the report judges a held switch against where it
        # stopped) and the team health (5 Hz, why a drone was unhealthy)
        TopicSpec(topics.TEAM_HOLD, 'formation_msgs/msg/TeamHold', 'latched'),
        TopicSpec(topics.HEALTH, 'formation_msgs/msg/TeamHealth', 'latched'),
        # the live view (markers node): Foxglove and RViz2 draw a replayed flight from it
        TopicSpec(topics.MARKERS, 'visualization_msgs/msg/MarkerArray', 'reliable'),
    ]
    for drone in drones:
        specs += [
            TopicSpec(topics.uwb_pose(drone), 'geometry_msgs/msg/PoseStamped', 'sensor'),
            TopicSpec(topics.ground_truth(drone), 'nav_msgs/msg/Odometry', 'sensor'),
            TopicSpec(topics.setpoint_accel(drone), 'geometry_msgs/msg/AccelStamped', 'sensor'),
            TopicSpec(topics.tracking(drone), 'formation_msgs/msg/TrackingStatus', 'sensor'),
            TopicSpec(topics.mavlink_state(drone), 'formation_msgs/msg/VehicleState', 'state'),
            TopicSpec(topics.mavlink_odom(drone), 'nav_msgs/msg/Odometry', 'sensor'),
        ]
    return specs


def known_topic(name):
    """The :class:`TopicSpec` of a topic of :func:`default_topics` (any drone), or ``None``.

    Parameters
    ----------
    name : str
        Absolute topic name, e.g. ``/drone_0/uwb/pose``.
    """
    parts = name.split('/')
    drones = [parts[1]] if len(parts) > 2 and parts[1] else []
    for spec in default_topics(drones):
        if spec.name == name:
            return spec
    return None


_TOPIC = re.compile(r'^/?[A-Za-z_~{][A-Za-z0-9_/{}~]*$')
_TYPE = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:msg/)?([A-Z][A-Za-z0-9]*)$')


def normalize_type(msgtype):
    """``pkg/Type`` or ``pkg/msg/Type`` as ``pkg/msg/Type``; ``ValueError`` otherwise.

    Parameters
    ----------
    msgtype : str
        A ROS message type.
    """
    match = _TYPE.match(msgtype.strip())
    if not match:
        raise ValueError(f'bad message type {msgtype!r}: expected pkg/msg/Type')
    return f'{match.group(1)}/msg/{match.group(2)}'


def parse_topic_entry(entry):
    """A user's ``TOPIC:TYPE[:QOS]`` entry as a :class:`TopicSpec`.

    ``QOS`` is one of :data:`QOS_NAMES`; without it the recorder adopts the QoS the topic's
    publishers offer (``auto``). Relative names get a leading ``/``.

    Parameters
    ----------
    entry : str
        ``TOPIC:TYPE[:QOS]``.

    Raises
    ------
    ValueError
        Naming the entry and what is wrong with it.
    """
    parts = [part.strip() for part in str(entry).split(':')]
    if len(parts) not in (2, 3) or not all(parts):
        raise ValueError(f'bad topic entry {entry!r}: expected TOPIC:TYPE or TOPIC:TYPE:QOS')
    name, msgtype = parts[0], parts[1]
    qos = parts[2] if len(parts) == 3 else 'auto'
    if not _TOPIC.match(name) or '//' in name or name.endswith('/'):
        raise ValueError(f'bad topic name {name!r} in {entry!r}')
    if qos not in QOS_NAMES:
        raise ValueError(f'bad QoS {qos!r} in {entry!r}: expected one of {", ".join(QOS_NAMES)}')
    try:
        msgtype = normalize_type(msgtype)
    except ValueError as error:
        raise ValueError(f'{error} in {entry!r}') from None
    return TopicSpec(name if name.startswith('/') else '/' + name, msgtype, qos)


def merge_topics(specs):
    """Drop repeated topic names (the first entry wins); ``ValueError`` on a type clash.

    Parameters
    ----------
    specs : iterable of TopicSpec
        The topics, in order of precedence.
    """
    seen = {}
    for spec in specs:
        have = seen.get(spec.name)
        if have is None:
            seen[spec.name] = spec
        elif have.msgtype != spec.msgtype:
            raise ValueError(f'topic {spec.name} given with two types: {have.msgtype} and '
                             f'{spec.msgtype}')
    return list(seen.values())


def _flush_storage(storage):
    """Push what rosbags keeps in memory into the storage file.

    This and :func:`_write_mcap` are the places that rely on rosbags internals (pinned
    rosbags 0.11.9, see ``rosbags/rosbag2/storage_mcap.py`` and ``storage_sqlite3.py``);
    :func:`_check_flushable` checks they are there when a bag is opened. ``McapWriter`` collects
    messages in an in-memory chunk (``chunk``, written by ``close_chunk()`` only when it
    passes 1 MiB or at close) to a buffered file (``bio``); ``Sqlite3Writer`` inserts through
    ``conn`` and commits only at close.
    """
    if isinstance(storage, McapWriter):
        if storage.chunk.msgs:
            storage.close_chunk()
        storage.bio.flush()
    elif isinstance(storage, Sqlite3Writer):
        storage.conn.commit()
    else:
        raise TypeError(f'cannot flush storage {type(storage).__name__}')


#: An MCAP Message record's opcode, length, channel id, sequence, log and publish times.
_MCAP_MESSAGE = struct.Struct('<BQHIQQ')
#: Bytes of an MCAP Message record's body before the payload.
_MCAP_MESSAGE_HEAD = _MCAP_MESSAGE.size - 9
#: An MCAP MessageIndex record's opcode, length, channel id and the bytes of its entries.
_MCAP_INDEX = struct.Struct('<BQHI')
#: rosbags' in-memory chunk is written out past this size (``McapWriter.write``).
_MCAP_CHUNK_SIZE = 2**20


def _write_mcap(writer, connection, rows):
    """``writer.write(connection, t, data)`` for every ``(data, t)`` of ``rows``, in one go.

    What rosbags 0.11.9 ``Writer.write`` and ``McapWriter.write`` do for each message (the
    counts and time bounds, the chunk's message index, the Message record, the chunk closed
    past 1 MiB), with one ``struct`` pack per message and one file write per batch instead of
    a dozen calls per message: the bag's bytes are the same (tested). Not for per-message
    compression (the recorder uses none). ``t`` must be an ``int`` (ns).
    """
    storage = writer.storage
    chunk, cid = storage.chunk, connection.id
    index, bio, pack = chunk.msgs[cid], chunk.bio, _MCAP_MESSAGE.pack
    append, parts = index.append, []
    extend = parts.extend
    position = bio.tell()
    low = high = rows[0][1]
    for count, (data, timestamp) in enumerate(rows, 1):
        if timestamp < low:
            low = timestamp
        elif timestamp > high:
            high = timestamp
        append((timestamp, position))
        size = len(data)
        extend((pack(0x05, _MCAP_MESSAGE_HEAD + size, cid, 0, timestamp, timestamp), data))
        position += _MCAP_MESSAGE.size + size
        if position > _MCAP_CHUNK_SIZE:
            bio.write(b''.join(parts))
            _bounds(writer, storage, chunk, low, high, cid, count)
            storage.close_chunk()
            rows = rows[count:]
            if rows:
                _write_mcap(writer, connection, rows)
            return
    bio.write(b''.join(parts))
    _bounds(writer, storage, chunk, low, high, cid, len(rows))


def _bounds(writer, storage, chunk, low, high, cid, count):
    writer.counts[cid] += count
    writer.min_timestamp = min(writer.min_timestamp, low)
    writer.max_timestamp = max(writer.max_timestamp, high)
    storage.channel_stats[cid] += count
    storage.message_start_time = min(storage.message_start_time, low)
    storage.message_end_time = max(storage.message_end_time, high)
    chunk.message_start_time = min(chunk.message_start_time, low)
    chunk.message_end_time = max(chunk.message_end_time, high)


def _close_mcap_chunk(storage):
    """rosbags 0.11.9 ``McapWriter.close_chunk``, with each message index packed at once.

    rosbags writes two 8-byte integers per message with a call each (the chunk's message
    indexes, one per channel): at 100 drones that is most of the chunk's cost. The same
    bytes (tested); bound to the writer's storage by :class:`BagWriter`, so rosbags' own
    writes and its close use it too.
    """
    chunk, bio = storage.chunk, storage.bio
    rec = BytesIO()
    write_uint64(rec, chunk.message_start_time)
    write_uint64(rec, chunk.message_end_time)
    write_uint64(rec, chunk.bio.tell())
    write_uint32(rec, 0)
    compressed = storage.compressor(chunk.bio.getvalue())
    write_string(rec, storage.compression)
    write_uint64(rec, len(compressed))
    rec.write(compressed)
    chunk_start = bio.tell()
    write_record(bio, 0x06, rec)
    chunk_end = bio.tell()
    offsets = []
    for cid, msgs in chunk.msgs.items():
        offsets.append((cid, bio.tell()))
        entries = 16 * len(msgs)
        bio.write(_MCAP_INDEX.pack(0x07, 6 + entries, cid, entries))
        bio.write(struct.pack(f'<{2 * len(msgs)}Q', *chain.from_iterable(msgs)))
    rec = BytesIO()
    write_uint64(rec, chunk.message_start_time)
    write_uint64(rec, chunk.message_end_time)
    write_uint64(rec, chunk_start)
    write_uint64(rec, chunk_end - chunk_start)
    write_uint32(rec, len(offsets) * 10)
    for cid, offset in offsets:
        write_uint16(rec, cid)
        write_uint64(rec, offset)
    write_uint64(rec, bio.tell() - chunk_end)
    write_string(rec, storage.compression)
    write_uint64(rec, len(compressed))
    write_uint64(rec, chunk.bio.tell())
    storage.chunks.append(rec)
    storage.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))


def _check_flushable(storage):
    needs = {McapWriter: ('chunk', 'close_chunk', 'bio', 'channel_stats', 'message_start_time',
                          'message_end_time', 'chunks', 'compressor', 'compression'),
             Sqlite3Writer: ('conn',)}
    for cls, attributes in needs.items():
        if isinstance(storage, cls):
            missing = [a for a in attributes if not hasattr(storage, a)]
            if missing:
                raise RuntimeError(f'this rosbags version lacks {cls.__name__}.'
                                   f'{", ".join(missing)}: the recorder cannot flush')


class BagWriter:
    """A rosbag2 bag being written: topics added as they are known, CDR bytes as they come.

    Parameters
    ----------
    path : str or pathlib.Path
        Bag directory to create (must not exist). The storage file inside is named after it
        (``<dir>/<dir>.mcap`` or ``.db3``), as rosbags and ``ros2 bag record`` do.
    storage : str
        ``mcap`` (default) or ``sqlite3``.
    typestore : rosbags typestore
        Knows every recorded type (:func:`ground_station.bag.formation_typestore`).
    """

    def __init__(self, path, typestore, storage='mcap'):
        if storage not in STORAGES:
            raise ValueError(f'unknown storage {storage!r}: expected one of '
                             f'{", ".join(STORAGES)}')
        self.path = Path(path)
        if self.path.exists():
            raise ValueError(f'{self.path} exists already; a recording never overwrites')
        self.storage = storage
        self.typestore = typestore
        self.connections = {}
        self.counts = {}
        self.definitions = {}  # msgtype -> (definition, RIHS01 hash), generated once
        self.writer = Writer(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        try:
            self.writer.open()
        except (WriterError, OSError) as error:
            raise ValueError(f'cannot create bag {self.path}: {error}') from None
        _check_flushable(self.writer.storage)
        if isinstance(self.writer.storage, McapWriter):
            self.writer.storage.close_chunk = MethodType(_close_mcap_chunk, self.writer.storage)

    def add_topic(self, name, msgtype, qos=None):
        """Register a topic before writing to it.

        Parameters
        ----------
        name : str
        msgtype : str
            ``pkg/msg/Type``, known to the typestore.
        qos : rosbags.interfaces.Qos, optional
            What its publishers offer; stored in the bag for replay.
        """
        if name in self.connections:
            return
        if msgtype not in self.typestore.fielddefs:
            raise ValueError(f'unknown message type {msgtype} for {name}: not a ROS 2 Jazzy '
                             'interface nor formation_msgs')
        profiles = [qos] if qos is not None else []
        if msgtype not in self.definitions:  # what rosbags would generate for every topic
            self.definitions[msgtype] = (
                self.typestore.generate_msgdef(msgtype, ros_version=2)[0],
                self.typestore.hash_rihs01(msgtype))
        msgdef, rihs01 = self.definitions[msgtype]
        self.connections[name] = self.writer.add_connection(
            name, msgtype, msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=profiles)
        self.counts[name] = 0

    def write(self, name, timestamp, data):
        """Write one CDR payload received on ``name`` at ``timestamp`` (ns).

        Parameters
        ----------
        name : str
            Topic name (one of the writer's topics).
        timestamp : int
            Receive time, ns.
        data : bytes
            The CDR payload.
        """
        self.writer.write(self.connections[name], int(timestamp), data)
        self.counts[name] += 1

    def write_many(self, name, rows):
        """Write ``(CDR bytes, receive time ns)`` rows received on ``name``, in order.

        The same bag as :meth:`write` for each row; for MCAP (uncompressed) in one go
        (:func:`_write_mcap`), several times cheaper per message: the recorder's drain writes
        everything a subscription holds with one call.

        Parameters
        ----------
        name : str
            Topic name (one of the writer's topics).
        rows : sequence of (bytes, int)
            CDR payloads and their receive times, ns (``int``), in order.
        """
        if not rows:
            return
        if not self.is_open:
            raise WriterError('Bag was not opened.')
        connection = self.connections[name]
        if isinstance(self.writer.storage, McapWriter) and \
                self.writer.compression_mode != CompressionMode.MESSAGE:
            _write_mcap(self.writer, connection, rows)
        else:
            for data, timestamp in rows:
                self.writer.write(connection, int(timestamp), data)
        self.counts[name] += len(rows)

    @property
    def message_count(self):
        """Messages written so far, on every topic."""
        return sum(self.counts.values())

    @property
    def is_open(self):
        """True while the bag is open for writing."""
        return self.writer.storage is not None

    def flush(self):
        """Make everything written so far durable against the recorder being killed."""
        if self.is_open:
            _flush_storage(self.writer.storage)

    def close(self):
        """Finish the bag (MCAP summary and footer, sqlite commit, ``metadata.yaml``)."""
        if self.is_open:
            self.writer.close()
