"""CDR, the ROS 2 wire format, of the few messages on the team's hot paths, without rclpy.

rclpy takes a message serialized (``Subscription.handle.take_message(msg_type, True)`` or
``create_subscription(..., raw=True)``: the CDR bytes) and publishes one serialized
(``Publisher.publish(bytes)`` is ``publish_raw``). Building and reading Python message
objects costs tens of microseconds per message (six nested objects for a PoseStamped); the
functions here read and write the bytes with :mod:`struct` instead, for

- geometry_msgs/PoseStamped (read: :func:`read_pose_stamped`; write: :func:`pose_stamped`),
- geometry_msgs/AccelStamped (write: :class:`AccelStampedWriter`; read:
  :func:`read_accel_stamped`),
- formation_msgs/TrackingStatus (write: :class:`TrackingStatusWriter`),
- nav_msgs/Odometry (write: :class:`OdometryWriter`).

The layout (plain CDR, XCDR1, what rmw_fastrtps and rmw_cyclonedds use for these types): a
4-byte encapsulation header (``00 01 00 00`` little-endian, ``00 00 00 00`` big-endian; the
writers write little-endian, the readers read both), then the fields in declaration order,
each aligned to its own size (at most 8) counted from the end of the encapsulation header; a
string is a uint32 length (with the NUL) aligned to 4, its UTF-8 bytes and a NUL; a bool is
one byte. So the offset of everything after ``header.frame_id`` depends on the frame id's
length: nothing here assumes one. Padding bytes are written as zeros (rclpy leaves them
unset). ``test_cdr.py`` checks every function against itself; ``test_cdr_rclpy.py`` against
``rclpy.serialization`` (bit-exact but for the padding bytes).
"""

import struct

#: Encapsulation header of plain little-endian CDR (the writers' output).
CDR_LE = b'\x00\x01\x00\x00'
#: Encapsulation header of plain big-endian CDR.
CDR_BE = b'\x00\x00\x00\x00'
_HEADER = 4
_STAMP = {'<': struct.Struct('<iII'), '>': struct.Struct('>iII')}   # sec, nanosec, frame len
_POINT = {'<': struct.Struct('<3d'), '>': struct.Struct('>3d')}
_SIZES = {'?': 1, 'b': 1, 'B': 1, 'h': 2, 'H': 2, 'i': 4, 'I': 4, 'f': 4, 'q': 8, 'Q': 8,
          'd': 8}


def _align(offset, size):
    """``offset`` (from the end of the encapsulation header) rounded up to ``size``."""
    return (offset + size - 1) // size * size


def _fields(offset, codes):
    """The :mod:`struct` format (without byte order) of the fields ``codes`` (one
    :mod:`struct` code each) starting at body ``offset``, with the padding bytes (``x``)
    that align each; and the body offset after them."""
    out = []
    for code in codes:
        size = _SIZES[code]
        aligned = _align(offset, size)
        out.append('x' * (aligned - offset) + code)
        offset = aligned + size
    return ''.join(out), offset


def string_field(offset, text):
    """A CDR string field: the padding before its length, the length (uint32, with the NUL),
    the UTF-8 bytes and the NUL (little-endian).

    Parameters
    ----------
    offset : int
        Body offset (from the end of the encapsulation header) where the field starts.
    text : str

    Returns
    -------
    data : bytes
    end : int
        The body offset after the field.
    """
    data = text.encode('utf-8') + b'\x00'
    aligned = _align(offset, 4)
    return (b'\x00' * (aligned - offset) + struct.pack('<I', len(data)) + data,
            aligned + 4 + len(data))


def _order(data):
    """The :mod:`struct` byte order of a CDR buffer, from its encapsulation header."""
    if len(data) < _HEADER + 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f'not a plain CDR buffer (encapsulation {bytes(data[:4]).hex()}, '
                         f'{len(data)} bytes)')
    return '<' if data[1] == 1 else '>'


def read_header(data):
    """The std_msgs/Header at the start of a CDR message.

    Parameters
    ----------
    data : bytes
        The serialized message (with its encapsulation header).

    Returns
    -------
    sec : int
    nanosec : int
    frame_id : str
    offset : int
        Body offset (from the end of the encapsulation header) of the field after the header.
    order : str
        ``'<'`` or ``'>'``, the buffer's byte order.

    Raises
    ------
    ValueError
        Not plain CDR, cut short, or a frame id that is not a NUL-terminated UTF-8 string.
    """
    order = _order(data)
    sec, nanosec, length = _STAMP[order].unpack_from(data, _HEADER)
    start = _HEADER + 12
    end = start + length
    if length < 1 or end > len(data) or data[end - 1] != 0:
        raise ValueError(f'bad frame_id string (length {length}) in a {len(data)}-byte '
                         'message')
    try:
        frame_id = bytes(data[start:end - 1]).decode('utf-8')
    except UnicodeDecodeError as error:
        raise ValueError(f'frame_id is not UTF-8: {error}') from None
    return sec, nanosec, frame_id, 12 + length, order


def _read_vector(data, offset, order):
    """Three float64 at body ``offset`` (aligned to 8 first); and the offset after them."""
    offset = _align(offset, 8)
    if _HEADER + offset + 24 > len(data):
        raise ValueError(f'message cut short: {len(data)} bytes, needs '
                         f'{_HEADER + offset + 24}')
    return _POINT[order].unpack_from(data, _HEADER + offset), offset + 24


def read_pose_stamped(data):
    """A serialized geometry_msgs/PoseStamped: its header and position.

    The orientation is not read (its bytes must be there: the length is checked).

    Parameters
    ----------
    data : bytes

    Returns
    -------
    sec, nanosec : int
        ``header.stamp``.
    frame_id : str
    position : tuple of float
        ``pose.position`` (x, y, z).

    Raises
    ------
    ValueError
        Not a plain CDR PoseStamped (see :func:`read_header`), or too short.
    """
    sec, nanosec, frame_id, offset, order = read_header(data)
    position, offset = _read_vector(data, offset, order)
    if _HEADER + offset + 32 > len(data):
        raise ValueError(f'PoseStamped cut short: {len(data)} bytes, needs '
                         f'{_HEADER + offset + 32}')
    return sec, nanosec, frame_id, position


def read_accel_stamped(data):
    """A serialized geometry_msgs/AccelStamped.

    Parameters
    ----------
    data : bytes

    Returns
    -------
    sec, nanosec : int
        ``header.stamp``.
    frame_id : str
    linear, angular : tuple of float
        ``accel.linear`` and ``accel.angular`` (x, y, z).

    Raises
    ------
    ValueError
        As :func:`read_pose_stamped`.
    """
    sec, nanosec, frame_id, offset, order = read_header(data)
    linear, offset = _read_vector(data, offset, order)
    angular, offset = _read_vector(data, offset, order)
    return sec, nanosec, frame_id, linear, angular


def _stamp_bytes(sec, nanosec):
    return struct.pack('<iI', sec, nanosec)


def pose_stamped(sec, nanosec, frame_id, position, orientation=(0.0, 0.0, 0.0, 1.0)):
    """A geometry_msgs/PoseStamped serialized (little-endian CDR); for tests and benchmarks
    (a publisher of many uses :class:`PoseStampedWriter`).

    Parameters
    ----------
    sec, nanosec : int
        ``header.stamp``.
    frame_id : str
    position : sequence of 3 float
    orientation : sequence of 4 float
        Quaternion x, y, z, w.

    Returns
    -------
    bytes
    """
    return PoseStampedWriter(frame_id).message(sec, nanosec, position, orientation)


class _StampedWriter:
    """A message of a header of one frame id and then fixed fields ``codes``, serialized."""

    def __init__(self, frame_id, codes):
        self.frame_id = frame_id
        self._frame, offset = string_field(8, frame_id)
        body, _ = _fields(offset, codes)
        self._body = struct.Struct('<' + body)


class PoseStampedWriter(_StampedWriter):
    """geometry_msgs/PoseStamped messages of one frame id, serialized.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id`` of every message.
    """

    def __init__(self, frame_id):
        super().__init__(frame_id, 'ddddddd')

    def message(self, sec, nanosec, position, orientation=(0.0, 0.0, 0.0, 1.0)):
        """One message, serialized.

        Parameters
        ----------
        sec, nanosec : int
            ``header.stamp``.
        position : sequence of 3 float
            ``pose.position``, m.
        orientation : sequence of 4 float
            ``pose.orientation``, quaternion x, y, z, w.

        Returns
        -------
        bytes
        """
        return (CDR_LE + _stamp_bytes(sec, nanosec) + self._frame
                + self._body.pack(*position, *orientation))


class AccelStampedWriter(_StampedWriter):
    """geometry_msgs/AccelStamped messages of one frame id, serialized.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id`` of every message.
    """

    def __init__(self, frame_id):
        super().__init__(frame_id, 'dddddd')

    def message(self, sec, nanosec, linear, angular=(0.0, 0.0, 0.0)):
        """One message, serialized.

        Parameters
        ----------
        sec, nanosec : int
            ``header.stamp``.
        linear, angular : sequence of 3 float
            ``accel.linear`` and ``accel.angular``, m/s^2 and rad/s^2.

        Returns
        -------
        bytes
        """
        return (CDR_LE + _stamp_bytes(sec, nanosec) + self._frame
                + self._body.pack(*linear, *angular))

    def messages(self, sec, nanosec, linear):
        """One message per row of ``linear``, all with one stamp (``accel.angular`` zero).

        Parameters
        ----------
        sec, nanosec : int
            ``header.stamp`` of every message.
        linear : numpy.ndarray, shape (N, 3)
            ``accel.linear`` of each, m/s^2.

        Returns
        -------
        list of bytes
            N serialized messages.
        """
        head = CDR_LE + _stamp_bytes(sec, nanosec) + self._frame
        pack = self._body.pack
        return [head + pack(x, y, z, 0.0, 0.0, 0.0) for x, y, z in linear.tolist()]


class TrackingStatusWriter:
    """formation_msgs/TrackingStatus messages of one drone, serialized.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id``.
    drone : str
        ``drone``.
    """

    #: The fields after ``drone``: state (uint8), switch_id (uint32), position_error (3
    #: float64), position_error_norm, virtual_time, s_dot (float64), saturated, stale_pose,
    #: acting (bool), hold_id, refused_switch_id, setpoints (uint32).
    CODES = 'BIdddddd???III'

    def __init__(self, frame_id, drone):
        self.frame_id, self.drone = frame_id, drone
        frame, offset = string_field(8, frame_id)
        name, offset = string_field(offset, drone)
        self._strings = frame + name
        body, _ = _fields(offset, self.CODES)
        self._body = struct.Struct('<' + body)

    def message(self, sec, nanosec, state, switch_id, position_error, position_error_norm,
                virtual_time, s_dot, saturated, stale_pose, acting, hold_id,
                refused_switch_id, setpoints=0):
        """One message with these field values, serialized.

        Parameters
        ----------
        sec, nanosec : int
            ``header.stamp``.
        state : int
            ``STATE_*``.
        switch_id : int
        position_error : sequence of 3 float
            m.
        position_error_norm, virtual_time, s_dot : float
            m, s, 1.
        saturated, stale_pose, acting : bool
        hold_id, refused_switch_id, setpoints : int

        Returns
        -------
        bytes
        """
        ex, ey, ez = position_error
        return (CDR_LE + _stamp_bytes(sec, nanosec) + self._strings
                + self._body.pack(state, switch_id, ex, ey, ez, position_error_norm,
                                  virtual_time, s_dot, saturated, stale_pose, acting, hold_id,
                                  refused_switch_id, setpoints & 0xFFFFFFFF))


class OdometryWriter:
    """nav_msgs/Odometry messages of one frame id and child frame id, serialized.

    Parameters
    ----------
    frame_id, child_frame_id : str
    """

    #: pose.covariance and twist.covariance (row-major 6x6, no length prefix: fixed arrays)
    ZERO_COVARIANCE = (0.0,) * 36

    def __init__(self, frame_id, child_frame_id):
        self.frame_id, self.child_frame_id = frame_id, child_frame_id
        frame, offset = string_field(8, frame_id)
        child, offset = string_field(offset, child_frame_id)
        self._strings = frame + child
        body, _ = _fields(offset, 'd' * (7 + 36 + 6 + 36))
        self._body = struct.Struct('<' + body)

    def message(self, sec, nanosec, position, orientation, linear, angular,
                pose_covariance=ZERO_COVARIANCE, twist_covariance=ZERO_COVARIANCE):
        """One message, serialized.

        Parameters
        ----------
        sec, nanosec : int
            ``header.stamp``.
        position : sequence of 3 float
            ``pose.pose.position``, m.
        orientation : sequence of 4 float
            ``pose.pose.orientation``, quaternion x, y, z, w.
        linear, angular : sequence of 3 float
            ``twist.twist``, m/s and rad/s (in ``child_frame_id``).
        pose_covariance, twist_covariance : sequence of 36 float
            Row-major 6x6 covariances (default zero).

        Returns
        -------
        bytes
        """
        return (CDR_LE + _stamp_bytes(sec, nanosec) + self._strings
                + self._body.pack(*position, *orientation, *pose_covariance, *linear,
                                  *angular, *twist_covariance))
