"""Read rosbag2 bags (MCAP or sqlite3), complete or cut short by a killed recorder.

No rclpy: messages come out as CDR bytes with their topic and receive time (ns, system clock),
and :attr:`Bag.typestore` decodes them (rosbags typestore: ROS 2 Jazzy's interfaces plus the
definitions stored in the bag, plus formation_msgs from the ament index when the bag lacks
them).

A complete bag (``metadata.yaml`` written, MCAP summary and footer present) is read with the
rosbags reader. What a killed recorder leaves is read too, with a warning in
:attr:`Bag.warnings`:

- a bag directory without ``metadata.yaml``: its ``.mcap`` / ``.db3`` files are read directly;
- an MCAP file without summary or footer: its records are scanned in file order with the
  ``mcap`` library up to the last complete record;
- a sqlite3 file with a ``-journal`` (or ``-wal``) left over: a copy is opened with sqlite so
  the unfinished transaction is rolled back, and the committed rows are read.
"""

from dataclasses import dataclass, field
import glob
import heapq
import os
from pathlib import Path
import shutil
import sqlite3
import tempfile

from mcap.exceptions import EndOfFile, InvalidMagic, McapError
import numpy as np
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import MessageDefinitionFormat, Nodetype
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import get_typestore, get_types_from_idl, get_types_from_msg, Stores
from rosbags.typesys.base import TypesysError

#: Type store the bags are decoded against before their own definitions are added.
BASE_STORE = Stores.ROS2_JAZZY
#: Storage plugins by the suffix of their files.
STORAGE_SUFFIXES = {'.mcap': 'mcap', '.db3': 'sqlite3'}


class BagError(ValueError):
    """A bag that cannot be read at all; the message says which and why."""


@dataclass
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    name : str
    msgtype : str
        ``pkg/msg/Type``.
    count : int
        Messages readable on it.
    qos : list of rosbags.interfaces.Qos
        QoS profiles its publishers offered when it was recorded (may be empty).
    msgdef : str
        Message definition stored with it (``ros2msg`` text, may be empty).
    encoding : str
        ``ros2msg``, ``ros2idl`` or ``''``.
    """

    name: str
    msgtype: str
    count: int = 0
    qos: list = field(default_factory=list)
    msgdef: str = ''
    encoding: str = ''


def formation_typestore():
    """A rosbags typestore with ROS 2 Jazzy's interfaces and every formation_msgs message.

    The formation_msgs definitions are read from the installed ``.msg`` files
    (``share/formation_msgs/msg/*.msg`` found through the ament index).

    Returns
    -------
    rosbags.typesys.store.Typestore

    Raises
    ------
    BagError
        When formation_msgs is not installed.
    """
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    store = get_typestore(BASE_STORE)
    try:
        share = get_package_share_directory('formation_msgs')
    except PackageNotFoundError:
        raise BagError('formation_msgs is not installed (not in the ament index): '
                       'source install/setup.bash') from None
    types = {}
    for path in sorted(glob.glob(os.path.join(share, 'msg', '*.msg'))):
        name = 'formation_msgs/msg/' + os.path.splitext(os.path.basename(path))[0]
        with open(path, encoding='utf-8') as stream:
            types.update(get_types_from_msg(stream.read(), name))
    store.register(types)
    return store


def _definition_types(msgtype, encoding, text):
    """Parse a stored definition (``ros2msg`` with dependencies appended, or ``ros2idl``)."""
    if encoding == 'ros2msg':
        return get_types_from_msg(text, msgtype)
    separator = '=' * 80 + '\n'
    types = {}
    if text.startswith(separator + 'IDL: '):
        for part in text.split(separator)[1:]:
            types.update(get_types_from_idl(part.split('\n', 1)[1]))
    else:
        types.update(get_types_from_idl(text))
    return types


# backends ------------------------------------------------------------------------------------
class _RosbagsSource:
    """A bag or storage file the rosbags reader opens (complete MCAP, any sqlite3 file)."""

    def __init__(self, path):
        self.reader = Reader(path)
        self.reader.open()
        self.topics = {}
        self.connections = {}
        for connection in self.reader.connections:
            encoding = {MessageDefinitionFormat.MSG: 'ros2msg',
                        MessageDefinitionFormat.IDL: 'ros2idl'}.get(connection.msgdef.format, '')
            info = self.topics.setdefault(connection.topic, TopicInfo(
                connection.topic, connection.msgtype, 0,
                list(connection.ext.offered_qos_profiles), connection.msgdef.data, encoding))
            info.count += connection.msgcount
            self.connections.setdefault(connection.topic, []).append(connection)

    def messages(self, topics, start, stop):
        connections = [c for name in topics for c in self.connections.get(name, [])]
        if not connections:
            return
        for connection, timestamp, data in self.reader.messages(connections, start, stop):
            yield timestamp, connection.topic, bytes(data)

    def close(self):
        self.reader.close()


class _StrictStream:
    """A file that raises EndOfFile on a short read, so a cut record is never half-parsed."""

    def __init__(self, stream):
        self.stream = stream

    def read(self, size=-1):
        data = self.stream.read(size)
        if size is not None and size >= 0 and len(data) < size:
            raise EndOfFile()
        return data


class _McapScan:
    """An MCAP file without a usable summary or footer, read record by record."""

    def __init__(self, path):
        schemas, channels, self.rows = {}, {}, []
        self.topics = {}
        self.cut = None
        self.not_mcap = False
        with open(path, 'rb') as stream:
            try:
                for record in StreamReader(_StrictStream(stream)).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                        schema = schemas.get(record.schema_id)
                        if record.topic not in self.topics:
                            self.topics[record.topic] = TopicInfo(
                                record.topic, schema.name if schema else '', 0,
                                parse_qos(record.metadata.get('offered_qos_profiles', '')),
                                schema.data.decode() if schema else '',
                                schema.encoding if schema else '')
                    elif isinstance(record, Message):
                        channel = channels.get(record.channel_id)
                        if channel is not None:
                            self.rows.append((record.log_time, channel.topic, record.data))
                            self.topics[channel.topic].count += 1
            except InvalidMagic:
                self.not_mcap = True
            except (EndOfFile, McapError, ValueError) as error:
                # ValueError covers struct.error and bad lengths in a cut record
                self.cut = str(error) or type(error).__name__
        self.rows.sort(key=lambda row: row[0])

    def messages(self, topics, start, stop):
        wanted = set(topics)
        for timestamp, topic, data in self.rows:
            if topic in wanted and (start is None or timestamp >= start) \
                    and (stop is None or timestamp < stop):
                yield timestamp, topic, data

    def close(self):
        self.rows = []


def _recover_sqlite(path, workdir):
    """A readable copy of a sqlite3 bag whose writer died mid-transaction, or ``None``.

    The leftover ``-journal`` (or ``-wal``) is copied with the database and sqlite rolls the
    unfinished transaction back (or folds committed WAL frames in) when the copy is opened.
    """
    sidecars = [Path(f'{path}{suffix}') for suffix in ('-journal', '-wal')]
    if not any(s.exists() for s in sidecars):
        return None
    copy = Path(workdir) / path.name
    shutil.copyfile(path, copy)
    for sidecar in sidecars:
        if sidecar.exists():
            shutil.copyfile(sidecar, Path(workdir) / sidecar.name)
    connection = sqlite3.connect(copy)
    try:
        connection.execute('PRAGMA journal_mode=DELETE').fetchall()
        connection.execute('SELECT count(*) FROM messages').fetchall()
    finally:
        connection.close()
    return copy


# many messages at once -----------------------------------------------------------------------
#: Sizes of the CDR primitive types :func:`cdr_columns` reads, bytes.
PRIMITIVES = {'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
              'int32': 4, 'uint32': 4, 'float32': 4, 'int64': 8, 'uint64': 8, 'float64': 8}
_DTYPES = {'bool': '?', 'byte': 'u1', 'char': 'u1', 'int8': 'i1', 'uint8': 'u1', 'int16': '<i2',
           'uint16': '<u2', 'int32': '<i4', 'uint32': '<u4', 'float32': '<f4', 'int64': '<i8',
           'uint64': '<u8', 'float64': '<f8'}


class NotColumnar(ValueError):
    """The messages cannot be read as columns (a sequence field, big-endian CDR, a short
    payload...): decode them one by one instead."""


def _strings(buffer, begin, length):
    """The strings at ``begin`` (``length`` bytes each) as a list; each distinct one decoded
    once (a topic's frame ids are nearly always the same)."""
    if not len(begin):
        return []
    width = max(1, int(length.max()))
    index = begin[:, None] + np.arange(width)
    inside = np.arange(width) < length[:, None]
    raw = np.where(inside, buffer[np.minimum(index, len(buffer) - 1)], 0).astype(np.uint8)
    distinct, inverse = np.unique(raw.view(f'S{width}')[:, 0], return_inverse=True)
    try:
        text = np.array([d.decode() for d in distinct], dtype=object)
    except UnicodeDecodeError:
        raise NotColumnar('a string is not UTF-8') from None
    return text[inverse.ravel()].tolist()


def cdr_columns(payloads, msgtype, typestore, fields):
    """Read fields of many CDR payloads of one type at once, as numpy columns.

    The payloads are laid side by side in one buffer and walked field by field with one
    offset per message (numpy), following the type's definition in ``typestore`` and the CDR
    rules (XCDR1, little-endian, each primitive aligned to its size, at most 8, from the end of
    the 4-byte encapsulation header): strings may differ in length from message to message.
    What :meth:`Bag.decode` (rosbags) gives one message at a time, for the numeric fields of
    thousands of messages in a few numpy operations.

    Parameters
    ----------
    payloads : sequence of bytes
        CDR payloads, all of type ``msgtype``.
    msgtype : str
        ``pkg/msg/Type``.
    typestore : rosbags typestore
        Knows ``msgtype`` (e.g. :attr:`Bag.typestore`).
    fields : iterable of str
        Dotted field paths (``header.stamp.sec``, ``pose.pose.position.x``): primitives, fixed
        arrays of primitives (one row per message), or strings (a list of ``str``).

    Returns
    -------
    dict
        Field path -> numpy array of shape (n,) (or (n, length) for an array), or list of str.

    Raises
    ------
    NotColumnar
        When the type has a field this reader does not walk (sequences, wstrings), a payload
        is not little-endian CDR or is shorter than its fields, or a field is unknown.
    """
    wanted = set(fields)
    count = len(payloads)
    lengths = np.fromiter((len(p) for p in payloads), dtype=np.int64, count=count)
    buffer = np.frombuffer(b''.join(payloads), dtype=np.uint8)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64) if count \
        else np.zeros(0, dtype=np.int64)
    if np.any(lengths < 4):
        raise NotColumnar('a payload is shorter than the CDR encapsulation header')
    if count and (np.any(buffer[starts] != 0) or np.any(buffer[starts + 1] != 1)):
        raise NotColumnar('not little-endian CDR')
    origin, limit = starts + 4, lengths - 4
    offset = np.zeros(count, dtype=np.int64)
    out = {}

    def align(size):
        nonlocal offset
        step = min(size, 8)
        offset = (offset + step - 1) // step * step

    def read(kind, shape=1):
        nonlocal offset
        size = PRIMITIVES[kind]
        align(size)
        if np.any(offset + size * shape > limit):
            raise NotColumnar('a payload ends before its fields')
        index = (origin + offset)[:, None] + np.arange(size * shape)
        values = buffer[index].view(_DTYPES[kind]) if count else np.zeros((0, shape),
                                                                          _DTYPES[kind])
        offset = offset + size * shape
        return values.reshape(count, shape)

    def walk(typename, prefix):
        try:
            definition = typestore.fielddefs[typename][1]
        except KeyError:
            raise NotColumnar(f'unknown type {typename}') from None
        nonlocal offset
        for name, (nodetype, detail) in definition:
            path = prefix + name
            if nodetype == Nodetype.NAME:
                walk(detail, path + '.')
            elif nodetype == Nodetype.BASE and detail[0] == 'string':
                size = read('uint32')[:, 0].astype(np.int64)
                if np.any(size < 1) or np.any(offset + size > limit):
                    raise NotColumnar(f'bad string length in {path}')
                if path in wanted:
                    out[path] = _strings(buffer, origin + offset, size - 1)
                offset = offset + size
            elif nodetype == Nodetype.BASE and detail[0] in PRIMITIVES:
                values = read(detail[0])
                if path in wanted:
                    out[path] = values[:, 0].copy()
            elif nodetype == Nodetype.ARRAY and detail[0][0] == Nodetype.BASE \
                    and detail[0][1][0] in PRIMITIVES:
                values = read(detail[0][1][0], detail[1])
                if path in wanted:
                    out[path] = values.copy()
            else:
                raise NotColumnar(f'{path} of {typename}: a {nodetype.name} field')

    walk(msgtype, '')
    missing = wanted - set(out)
    if missing:
        raise NotColumnar(f'{msgtype} has no field {", ".join(sorted(missing))}')
    return out


# the bag -------------------------------------------------------------------------------------
class Bag:
    """An open bag: its topics, its messages in receive-time order, a typestore to decode them.

    Use :func:`open_bag`. Attributes: ``path``, ``storage`` (``mcap`` | ``sqlite3``),
    ``complete`` (False when the recorder did not close it), ``warnings`` (one line each),
    ``topics`` (name -> :class:`TopicInfo`), ``start`` and ``end`` (ns, first and last receive
    time; 0 when empty), ``message_count``.

    Parameters
    ----------
    path : str or os.PathLike
        The bag (a directory with ``metadata.yaml``, or a file).
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    sources : list
        The open readers of its storage files; their topics are merged.
    warnings : list of str
        What was wrong reading it; a bag with warnings is not ``complete``.
    workdir : tempfile.TemporaryDirectory, optional
        Scratch directory, removed by :meth:`close`.
    """

    def __init__(self, path, storage, sources, warnings, workdir=None):
        self.path = Path(path)
        self.storage = storage
        self.sources = sources
        self.warnings = list(warnings)
        self.complete = not warnings
        self._workdir = workdir
        self._typestore = None
        self.topics = {}
        for source in sources:
            for name, info in source.topics.items():
                mine = self.topics.get(name)
                if mine is None:
                    self.topics[name] = TopicInfo(name, info.msgtype, info.count, list(info.qos),
                                                  info.msgdef, info.encoding)
                else:
                    mine.count += info.count
        stamps = [row for source in sources for row in self._bounds(source)]
        self.start = min(stamps) if stamps else 0
        self.end = max(stamps) if stamps else 0

    @staticmethod
    def _bounds(source):
        if isinstance(source, _McapScan):
            return [source.rows[0][0], source.rows[-1][0]] if source.rows else []
        reader = source.reader
        if not reader.message_count:
            return []
        return [reader.start_time, reader.end_time - 1]

    @property
    def message_count(self):
        """Number of readable messages."""
        return sum(info.count for info in self.topics.values())

    @property
    def duration(self):
        """Seconds between the first and the last message."""
        return (self.end - self.start) * 1e-9

    def check_topics(self, topics):
        """Return ``topics`` as a list, or raise :class:`BagError` naming one the bag lacks.

        Parameters
        ----------
        topics : iterable of str
            Topic names.
        """
        topics = list(topics)
        for name in topics:
            if name not in self.topics:
                known = ', '.join(sorted(self.topics)) or 'none'
                raise BagError(f'unknown topic {name} (not in {self.path}; its topics: {known})')
        return topics

    def messages(self, topics=None, start=None, stop=None):
        """Messages in receive-time order.

        Parameters
        ----------
        topics : iterable of str, optional
            Topic names to read (all when omitted); an unknown name raises :class:`BagError`.
        start, stop : int, optional
            Receive-time window ``[start, stop)``, ns.

        Yields
        ------
        (topic, timestamp, data) : (str, int, bytes)
            ``timestamp`` is the receive time in ns, ``data`` the CDR payload.
        """
        topics = sorted(self.topics) if topics is None else self.check_topics(topics)
        streams = [source.messages(topics, start, stop) for source in self.sources]
        for timestamp, topic, data in heapq.merge(*streams, key=lambda row: row[0]):
            yield topic, timestamp, data

    @property
    def typestore(self):
        """A rosbags typestore that decodes every topic of this bag."""
        if self._typestore is None:
            self._typestore = self._make_typestore()
        return self._typestore

    def _make_typestore(self):
        store = get_typestore(BASE_STORE)
        missing = set()
        for info in self.topics.values():
            if info.msgtype in store.fielddefs:
                continue
            try:
                if not info.msgdef:
                    raise TypesysError('no definition stored')
                store.register(_definition_types(info.msgtype, info.encoding, info.msgdef))
            except TypesysError:
                missing.add(info.msgtype)
        if any(name.startswith('formation_msgs/') for name in missing):
            try:
                formation = formation_typestore()
            except BagError as error:
                self.warnings.append(str(error))
            else:
                store.register({name: formation.fielddefs[name] for name in formation.fielddefs
                                if name.startswith('formation_msgs/')})
        return store

    def decode(self, data, msgtype):
        """Deserialize one CDR payload of type ``msgtype`` (a rosbags message object).

        Parameters
        ----------
        data : bytes
            The CDR payload.
        msgtype : str
            ROS message type, e.g. ``'geometry_msgs/msg/PoseStamped'``.
        """
        return self.typestore.deserialize_cdr(data, msgtype)

    def close(self):
        """Close the readers and remove the scratch directory."""
        for source in self.sources:
            source.close()
        self.sources = []
        if self._workdir is not None:
            self._workdir.cleanup()
            self._workdir = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _storage_files(directory):
    files = sorted(p for p in directory.iterdir() if p.suffix in STORAGE_SUFFIXES)
    return files


def _open_file(path, workdir, warnings):
    """Open one storage file, falling back to the tolerant readers; returns a source."""
    if path.suffix == '.db3':
        recovered = _recover_sqlite(path, workdir.name)
        if recovered is not None:
            warnings.append(f'{path.name}: the recorder died in the middle of a transaction; '
                            'rolled it back and read the committed messages')
        try:
            return _RosbagsSource(recovered or path)
        except (ReaderError, sqlite3.Error) as error:
            raise BagError(f'cannot read {path}: {error}') from None
    try:
        return _RosbagsSource(path)
    except ReaderError as reason:
        scan = _McapScan(path)
        if scan.not_mcap:
            raise BagError(f'cannot read {path}: not an MCAP file ({reason})') from None
        warnings.append(f'{path.name}: no MCAP summary/footer (file cut short); read '
                        f'{len(scan.rows)} messages up to the last complete record')
        return scan


def open_bag(path):
    """Open a bag directory, or one ``.mcap`` / ``.db3`` file, for reading.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 directory (with or without ``metadata.yaml``) or a storage file.

    Returns
    -------
    Bag
        Check ``Bag.warnings``: a bag its recorder did not close is read as far as it goes.

    Raises
    ------
    BagError
        When nothing readable is there (no such path, not a bag, not MCAP or sqlite3).
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'no bag at {path}: no such file or directory')
    warnings = []
    workdir = tempfile.TemporaryDirectory(prefix='formation_bag_')
    try:
        if path.is_dir() and (path / 'metadata.yaml').exists():
            files = _storage_files(path)
            try:
                source = _RosbagsSource(path)
                storage = STORAGE_SUFFIXES.get(files[0].suffix if files else '', 'mcap')
                return Bag(path, storage, [source], warnings, workdir)
            except (ReaderError, OSError, KeyError, ValueError) as reason:
                if not files:
                    raise BagError(f'cannot read bag {path}: {reason}') from None
                warnings.append(f'{path}: metadata.yaml unusable ({reason}); reading the '
                                'storage files directly')
                return _open_files(path, files, workdir, warnings)
        if path.is_dir():
            files = _storage_files(path)
            if not files:
                raise BagError(f'{path} is not a bag: no metadata.yaml and no .mcap or .db3 file')
            warnings.append(f'{path}: no metadata.yaml (the recorder did not close the bag: '
                            'killed?); reading its storage files directly')
            return _open_files(path, files, workdir, warnings)
        if path.suffix not in STORAGE_SUFFIXES:
            raise BagError(f'{path} is not a bag: expected a directory, .mcap or .db3 file')
        return _open_files(path, [path], workdir, warnings)
    except BaseException:
        workdir.cleanup()
        raise


def _open_files(path, files, workdir, warnings):
    sources = []
    try:
        for file in files:
            sources.append(_open_file(file, workdir, warnings))
    except BaseException:
        for source in sources:
            source.close()
        raise
    return Bag(path, STORAGE_SUFFIXES[files[0].suffix], sources, warnings, workdir)
