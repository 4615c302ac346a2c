"""The MAVLink side shared by ``mavlink_bridge`` and ``flight_sim`` (pymavlink, no rclpy).

Importing this module selects MAVLink 2 and the ``ardupilotmega`` dialect (a superset of
``common``) for pymavlink in this process. It holds what both ends of the link must agree on,
written once: the ``SET_POSITION_TARGET_LOCAL_NED`` type masks and how ArduPilot reads them,
the flight-mode tables of ArduPilot Copter and PX4 (pymavlink's), the signing key file
format, and connection URLs. See ``MAVLINK_NOTES.md`` of the shared folder for the autopilot
facts behind them.
"""

from dataclasses import dataclass
import math
import os
import re
import socket
import struct

os.environ['MAVLINK20'] = '1'

from pymavlink import mavutil  # noqa: E402  (after choosing MAVLink 2)

mavutil.set_dialect('ardupilotmega')

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

# --- SET_POSITION_TARGET_LOCAL_NED type masks (a set bit means: ignore that field) ---------
#: Bits of the position, velocity and acceleration groups.
MASK_POSITION = 0x0007
MASK_VELOCITY = 0x0038
MASK_ACCELERATION = 0x01C0
#: Acceleration means force (rejected by ArduPilot), yaw ignored, yaw rate ignored.
MASK_FORCE = 0x0200
MASK_YAW = 0x0400
MASK_YAW_RATE = 0x0800
#: Acceleration only, yaw and yaw rate ignored (3135): the setpoint the bridge streams.
ACCELERATION_ONLY = MASK_POSITION | MASK_VELOCITY | MASK_YAW | MASK_YAW_RATE
#: Velocity only, yaw and yaw rate ignored (3527): with zero velocity, the brake.
VELOCITY_ONLY = MASK_POSITION | MASK_ACCELERATION | MASK_YAW | MASK_YAW_RATE
#: Position only, yaw and yaw rate ignored (3576).
POSITION_ONLY = MASK_VELOCITY | MASK_ACCELERATION | MASK_YAW | MASK_YAW_RATE
#: Acceleration and yaw, yaw rate ignored (2111): the setpoint that also fixes the heading
#: (ArduCopter GUIDED hands an ignored yaw to WP_YAW_BEHAVIOR, which turns the nose).
ACCELERATION_YAW = MASK_POSITION | MASK_VELOCITY | MASK_YAW_RATE
#: Velocity and yaw, yaw rate ignored (2503): with zero velocity, the brake on a fixed heading.
VELOCITY_YAW = MASK_POSITION | MASK_ACCELERATION | MASK_YAW_RATE

# --- autopilots ----------------------------------------------------------------------------
AUTOPILOT_ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
AUTOPILOT_PX4 = mavlink.MAV_AUTOPILOT_PX4
#: Flight mode that takes external setpoints, per autopilot.
SETPOINT_MODES = {AUTOPILOT_ARDUPILOT: 'GUIDED', AUTOPILOT_PX4: 'OFFBOARD'}
_AUTOPILOT_NAMES = {'ardupilot': AUTOPILOT_ARDUPILOT, 'px4': AUTOPILOT_PX4}

#: ArduCopter custom_mode numbers by name (pymavlink's table).
ARDUCOPTER_MODES = {name: number for number, name in mavutil.mode_mapping_acm.items()}


@dataclass(frozen=True)
class TargetGroups:
    """Which parts of a ``SET_POSITION_TARGET_LOCAL_NED`` a vehicle acts on.

    ArduPilot Copter treats a group (position, velocity, acceleration) as ignored when any bit
    of it is set, so a group is used only when all three of its bits are clear.

    Attributes
    ----------
    position, velocity, acceleration : bool
        Whether the vehicle acts on the target's position (m), velocity (m/s) and
        acceleration (m/s^2), local NED.
    force : bool
        Whether the acceleration is read as a force (the ``FORCE_SET`` bit).
    yaw, yaw_rate : bool
        Whether it acts on the yaw (rad) and yaw rate (rad/s) target.
    """

    position: bool
    velocity: bool
    acceleration: bool
    force: bool
    yaw: bool
    yaw_rate: bool


def target_groups(type_mask):
    """Decode a ``POSITION_TARGET_TYPEMASK`` the way ArduPilot Copter does.

    Parameters
    ----------
    type_mask : int
        The message's ``type_mask`` (a set bit means ignore that field).

    Returns
    -------
    TargetGroups
    """
    type_mask = int(type_mask)
    return TargetGroups(position=not type_mask & MASK_POSITION,
                        velocity=not type_mask & MASK_VELOCITY,
                        acceleration=not type_mask & MASK_ACCELERATION,
                        force=bool(type_mask & MASK_FORCE),
                        yaw=not type_mask & MASK_YAW,
                        yaw_rate=not type_mask & MASK_YAW_RATE)


def autopilot_id(name):
    """``'ardupilot'`` or ``'px4'`` as its ``MAV_AUTOPILOT`` value; ``ValueError`` otherwise.

    Parameters
    ----------
    name : str
        ``'ardupilot'`` or ``'px4'`` (case and surrounding spaces ignored).
    """
    try:
        return _AUTOPILOT_NAMES[str(name).strip().lower()]
    except KeyError:
        raise ValueError(f'autopilot must be one of {", ".join(_AUTOPILOT_NAMES)}, '
                         f'got {name!r}') from None


def autopilot_name(autopilot):
    """Readable name of a ``MAV_AUTOPILOT`` value.

    Parameters
    ----------
    autopilot : int
        A ``MAV_AUTOPILOT`` value.
    """
    entry = mavlink.enums['MAV_AUTOPILOT'].get(int(autopilot))
    return entry.name[len('MAV_AUTOPILOT_'):] if entry else f'AUTOPILOT({autopilot})'


def setpoint_mode(autopilot):
    """The mode that accepts external setpoints (``GUIDED``/``OFFBOARD``), or None.

    Parameters
    ----------
    autopilot : int
        A ``MAV_AUTOPILOT`` value.
    """
    return SETPOINT_MODES.get(int(autopilot))


def mode_name(autopilot, mav_type, base_mode, custom_mode):
    """Flight mode name from the HEARTBEAT fields, decoded for that autopilot.

    Parameters
    ----------
    autopilot : int
        ``MAV_AUTOPILOT`` value of the sender.
    mav_type : int
        ``MAV_TYPE`` of the sender (selects the ArduPilot mode table).
    base_mode : int
        HEARTBEAT ``base_mode`` (``MAV_MODE_FLAG`` bits).
    custom_mode : int
        HEARTBEAT ``custom_mode``.
    """
    if int(autopilot) == AUTOPILOT_PX4:
        return mavutil.interpret_px4_mode(base_mode, custom_mode)
    if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return f'Mode(0x{int(base_mode):02x})'
    table = mavutil.mode_mapping_bynumber(mav_type) or mavutil.mode_mapping_acm
    return table.get(int(custom_mode), f'Mode({int(custom_mode)})')


def mode_encoding(autopilot, name):
    """What a vehicle of ``autopilot`` puts in its HEARTBEAT for mode ``name``.

    Parameters
    ----------
    autopilot : int
        A ``MAV_AUTOPILOT`` value (ArduPilot or PX4).
    name : str
        Mode name, e.g. ``'GUIDED'`` or ``'OFFBOARD'``.

    Returns
    -------
    base_mode : int
        ``MAV_MODE_FLAG`` bits of the mode (without the armed bit).
    custom_mode : int
        ArduCopter: the mode number; PX4: ``main << 16 | sub << 24``.

    Raises
    ------
    ValueError
        For a mode the autopilot does not have.
    """
    autopilot = int(autopilot)
    if autopilot == AUTOPILOT_PX4:
        if name not in mavutil.px4_map:
            raise ValueError(f'PX4 has no mode {name!r} (known: {", ".join(mavutil.px4_map)})')
        flags, main, sub = mavutil.px4_map[name]
        return flags, (main << 16) | (sub << 24)
    if name not in ARDUCOPTER_MODES:
        raise ValueError(f'ArduCopter has no mode {name!r}')
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if name == 'GUIDED':
        flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    return flags, ARDUCOPTER_MODES[name]


def set_mode_params(autopilot, name):
    """Parameters 1-3 of ``MAV_CMD_DO_SET_MODE`` that select mode ``name``.

    ArduPilot: ``(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode number, 0)``; PX4:
    ``(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main mode, sub mode)``.

    Parameters
    ----------
    autopilot : int
        A ``MAV_AUTOPILOT`` value (ArduPilot or PX4).
    name : str
        Mode name; ``ValueError`` for a mode the autopilot does not have.
    """
    _, custom_mode = mode_encoding(autopilot, name)
    flag = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    if int(autopilot) == AUTOPILOT_PX4:
        return flag, float((custom_mode >> 16) & 0xFF), float((custom_mode >> 24) & 0xFF)
    return flag, float(custom_mode), 0.0


def mode_from_set_mode(autopilot, param1, param2, param3=0.0):
    """The mode name a ``MAV_CMD_DO_SET_MODE`` (or ``SET_MODE``) asks for, or None.

    Parameters
    ----------
    autopilot : int
        ``MAV_AUTOPILOT`` value of the vehicle receiving the command.
    param1 : float
        Base mode flags; the custom-mode flag must be set.
    param2 : float
        ArduPilot: the mode number; PX4: the main mode.
    param3 : float, optional
        PX4: the sub mode (ignored by ArduPilot).
    """
    if not (math.isfinite(param1) and math.isfinite(param2)):
        return None
    if not int(param1) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return None
    if int(autopilot) == AUTOPILOT_PX4:
        sub = int(param3) & 0xFF if math.isfinite(param3) else 0
        name = mavutil.interpret_px4_mode(0, (int(param2) & 0xFF) << 16 | sub << 24)
        return None if name == 'UNKNOWN' else name
    return mavutil.mode_mapping_acm.get(int(param2))


def result_name(result):
    """``MAV_RESULT`` value as text, e.g. ``ACCEPTED``, ``DENIED``.

    Parameters
    ----------
    result : int
        A ``MAV_RESULT`` value.
    """
    entry = mavlink.enums['MAV_RESULT'].get(int(result))
    return entry.name[len('MAV_RESULT_'):] if entry else f'RESULT({result})'


def command_name(command):
    """``MAV_CMD`` value as text, e.g. ``COMPONENT_ARM_DISARM``.

    Parameters
    ----------
    command : int
        A ``MAV_CMD`` value.
    """
    entry = mavlink.enums['MAV_CMD'].get(int(command))
    return entry.name[len('MAV_CMD_'):] if entry else f'COMMAND({command})'


def landed_state_name(state):
    """``MAV_LANDED_STATE`` value as text, e.g. ``IN_AIR``.

    Parameters
    ----------
    state : int
        A ``MAV_LANDED_STATE`` value.
    """
    entry = mavlink.enums['MAV_LANDED_STATE'].get(int(state))
    return entry.name[len('MAV_LANDED_STATE_'):] if entry else f'LANDED_STATE({state})'


# --- EKF / position readiness (ArduPilot) ---------------------------------------------------
#: EKF_STATUS_REPORT.flags that must be set before takeoff: horizontal position rel. and abs.
EKF_REQUIRED = mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS
#: ... and that must be clear (constant position mode: no position estimate).
EKF_FORBIDDEN = mavlink.EKF_CONST_POS_MODE
#: GPS_RAW_INT.fix_type needed (3D fix; an indoor position source reports the same).
GPS_FIX_REQUIRED = mavlink.GPS_FIX_TYPE_3D_FIX


def ekf_ready(flags):
    """True when ``EKF_STATUS_REPORT.flags`` allow a takeoff (0x08 and 0x10 set, 0x80 clear).

    Parameters
    ----------
    flags : int
        ``EKF_STATUS_REPORT.flags`` (``EKF_STATUS_FLAGS`` bits).
    """
    flags = int(flags)
    return (flags & EKF_REQUIRED) == EKF_REQUIRED and not flags & EKF_FORBIDDEN


# --- prearm state (both autopilots) --------------------------------------------------------
#: ``SYS_STATUS.onboard_control_sensors_*`` bit of the autopilot's own pre-arm checks: present
#: (and enabled when arming checks are on) on ArduPilot; PX4 sets it in health only, never in
#: present or enabled (the bridge reads PX4's health bit alone); healthy = would arm now (or
#: armed).
PREARM_CHECK = mavlink.MAV_SYS_STATUS_PREARM_CHECK


def prearm_state(present, enabled, health):
    """What the ``SYS_STATUS`` prearm bit says: True (passing), False (failing), None (not
    reported: bit not present, or the vehicle's arming checks are off).

    Parameters
    ----------
    present, enabled, health : int
        ``SYS_STATUS`` ``onboard_control_sensors_present``, ``_enabled`` and ``_health``
        bit fields.
    """
    if not int(present) & PREARM_CHECK or not int(enabled) & PREARM_CHECK:
        return None
    return bool(int(health) & PREARM_CHECK)


# --- external navigation (position from the ground station) ---------------------------------
#: The only ODOMETRY frame pair ArduPilot accepts (it silently drops any other).
ODOMETRY_FRAME = mavlink.MAV_FRAME_LOCAL_FRD
ODOMETRY_CHILD_FRAME = mavlink.MAV_FRAME_BODY_FRD
#: EKF3 drops external-nav samples closer than this, s (ArduPilot ``extNavIntervalMin_ms``).
EXTERNAL_NAV_MIN_INTERVAL = 0.020


def geodetic_to_mavlink(lat, lon, alt):
    """(lat deg, lon deg, alt m AMSL) as the integers of ``SET_GPS_GLOBAL_ORIGIN``:
    degE7, degE7, mm. ``ValueError`` for an impossible point.

    Parameters
    ----------
    lat : float
        Latitude, deg, in [-90, 90].
    lon : float
        Longitude, deg, in [-180, 180].
    alt : float
        Altitude, m AMSL, in [-1000, 10000].
    """
    lat, lon, alt = float(lat), float(lon), float(alt)
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise ValueError(f'latitude must be in [-90, 90] deg, got {lat}')
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise ValueError(f'longitude must be in [-180, 180] deg, got {lon}')
    if not (math.isfinite(alt) and -1000.0 <= alt <= 10000.0):
        raise ValueError(f'altitude must be in [-1000, 10000] m AMSL, got {alt}')
    return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0))


# --- parameter protocol ---------------------------------------------------------------------
PARAM_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
PARAM_INT8 = mavlink.MAV_PARAM_TYPE_INT8
PARAM_INT32 = mavlink.MAV_PARAM_TYPE_INT32
_INTEGER_TYPES = {
    mavlink.MAV_PARAM_TYPE_UINT8: ('<B', 0, 2 ** 8 - 1),
    mavlink.MAV_PARAM_TYPE_INT8: ('<b', -2 ** 7, 2 ** 7 - 1),
    mavlink.MAV_PARAM_TYPE_UINT16: ('<H', 0, 2 ** 16 - 1),
    mavlink.MAV_PARAM_TYPE_INT16: ('<h', -2 ** 15, 2 ** 15 - 1),
    mavlink.MAV_PARAM_TYPE_UINT32: ('<I', 0, 2 ** 32 - 1),
    mavlink.MAV_PARAM_TYPE_INT32: ('<i', -2 ** 31, 2 ** 31 - 1),
}


def param_is_integer(param_type):
    """True for the MAV_PARAM_TYPE integer types (up to 32 bits).

    Parameters
    ----------
    param_type : int
        A ``MAV_PARAM_TYPE`` value.
    """
    return int(param_type) in _INTEGER_TYPES


def param_in_range(value, param_type):
    """True when ``value`` fits ``param_type`` (finite; an integer type's range).

    Parameters
    ----------
    value : float
        The parameter value.
    param_type : int
        A ``MAV_PARAM_TYPE`` value.
    """
    if not math.isfinite(value):
        return False
    if param_is_integer(param_type):
        _, low, high = _INTEGER_TYPES[int(param_type)]
        return low <= round(value) <= high
    return True


def encode_param(autopilot, value, param_type):
    """The ``param_value`` float of PARAM_SET / PARAM_VALUE for ``value``.

    ArduPilot sends every value as a float of the number (a C cast); PX4 copies the bytes of
    an integer into the float field (``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``).

    Parameters
    ----------
    autopilot : int
        ``MAV_AUTOPILOT`` value of the vehicle (selects the encoding).
    value : float
        The parameter value; an integer type's value is rounded.
    param_type : int
        A ``MAV_PARAM_TYPE`` value.
    """
    if int(autopilot) == AUTOPILOT_PX4 and param_is_integer(param_type):
        fmt = _INTEGER_TYPES[int(param_type)][0]
        raw = struct.pack(fmt, int(round(value))).ljust(4, b'\0')
        return struct.unpack('<f', raw)[0]
    return float(value)


def decode_param(autopilot, param_value, param_type):
    """The number a PARAM_VALUE (or PARAM_SET) carries: the inverse of :func:`encode_param`.

    Parameters
    ----------
    autopilot : int
        ``MAV_AUTOPILOT`` value of the vehicle (selects the encoding).
    param_value : float
        The message's ``param_value`` field.
    param_type : int
        The message's ``param_type`` (``MAV_PARAM_TYPE``).
    """
    if int(autopilot) == AUTOPILOT_PX4 and param_is_integer(param_type):
        fmt = _INTEGER_TYPES[int(param_type)][0]
        raw = struct.pack('<f', param_value)[:struct.calcsize(fmt)]
        return float(struct.unpack(fmt, raw)[0])
    return float(param_value)


def param_name(param_id):
    """A PARAM_* message's ``param_id`` (bytes or str, NUL-padded to 16) as text.

    Parameters
    ----------
    param_id : bytes or str
        The message's ``param_id`` field.
    """
    if isinstance(param_id, bytes):
        param_id = param_id.decode('ascii', 'replace')
    return str(param_id).split('\0', 1)[0]


# --- signing ---------------------------------------------------------------------------------
_HEX_KEY = re.compile(rb'^[0-9a-fA-F]{64}$')


def read_signing_key(path):
    """Read a MAVLink 2 signing key file.

    Parameters
    ----------
    path : str
        A file holding the 32-byte secret key, either as 64 hexadecimal digits (surrounding
        whitespace allowed) or as exactly 32 raw bytes.

    Returns
    -------
    bytes
        The 32-byte key.

    Raises
    ------
    ValueError
        When the file cannot be read or holds anything else.
    """
    try:
        with open(path, 'rb') as stream:
            raw = stream.read(4096)
    except OSError as error:
        raise ValueError(f'{path}: cannot read signing key: {error.strerror}') from None
    text = raw.strip()
    if _HEX_KEY.match(text):
        return bytes.fromhex(text.decode('ascii'))
    if len(raw) == 32:
        return bytes(raw)
    raise ValueError(f'{path}: a signing key file holds 64 hexadecimal digits or 32 raw bytes, '
                     f'got {len(raw)} bytes')


# --- connection URLs -------------------------------------------------------------------------
@dataclass(frozen=True)
class LinkUrl:
    """A parsed connection URL.

    ``kind`` is ``udpin``, ``udpout``, ``tcp``, ``tcpin`` or ``serial``; ``host``/``port`` for
    the network kinds, ``device``/``baud`` for serial.

    Attributes
    ----------
    kind : str
        ``'udpin'``, ``'udpout'``, ``'tcp'``, ``'tcpin'`` or ``'serial'``.
    host : str
        Host name or address (network kinds), else ``''``.
    port : int
        Port, 1..65535 (network kinds), else 0.
    device : str
        Serial device path (serial), else ``''``.
    baud : int
        Serial baud rate (serial), else 0.
    """

    kind: str
    host: str = ''
    port: int = 0
    device: str = ''
    baud: int = 0

    @property
    def datagram(self):
        """True for UDP links (no connection to re-open when the peer goes away)."""
        return self.kind in ('udpin', 'udpout')

    def __str__(self):
        if self.kind == 'serial':
            return f'serial:{self.device}:{self.baud}'
        return f'{self.kind}:{self.host}:{self.port}'


_NETWORK = {'udpin': 'udpin', 'udp': 'udpin', 'udpout': 'udpout', 'tcp': 'tcp', 'tcpin': 'tcpin'}
DEFAULT_BAUD = 115200


def parse_url(url):
    """Parse a connection URL: ``udpin:H:P``, ``udpout:H:P``, ``udp:H:P`` (= udpin),
    ``tcp:H:P``, ``tcpin:H:P``, ``serial:DEVICE[:BAUD]`` or ``/dev/...[:BAUD]``.

    Parameters
    ----------
    url : str
        The connection URL (surrounding spaces ignored).

    Raises
    ------
    ValueError
        With a message naming what is wrong.
    """
    if not isinstance(url, str) or not url.strip():
        raise ValueError(f'connection URL must be a non-empty string, got {url!r}')
    url = url.strip()
    scheme, _, rest = url.partition(':')
    if scheme in _NETWORK:
        host, _, port = rest.rpartition(':')
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f'connection URL {url!r}: expected {scheme}:HOST:PORT with a port '
                             'in 1..65535')
        return LinkUrl(_NETWORK[scheme], host=host, port=int(port))
    if scheme == 'serial' or url.startswith('/'):
        device = rest if scheme == 'serial' else url
        device, sep, baud = device.replace(',', ':').rpartition(':')
        if not sep:
            device, baud = baud, str(DEFAULT_BAUD)
        if not device or not baud.isdigit() or int(baud) <= 0:
            raise ValueError(f'connection URL {url!r}: expected serial:DEVICE[:BAUD]')
        return LinkUrl('serial', device=device, baud=int(baud))
    raise ValueError(f'connection URL {url!r}: unknown kind {scheme!r} (use udpin:, udpout:, '
                     'tcp:, tcpin: or serial:)')


def check_urls(urls):
    """Raise ``ValueError`` naming the first URL of ``urls`` that :func:`parse_url` refuses.

    Parameters
    ----------
    urls : iterable of str or None
        The URLs; None or empty checks nothing.
    """
    for url in urls or ():
        parse_url(url)


def open_connection(url, source_system, source_component):
    """Open a pymavlink connection (MAVLink 2, ardupilotmega) for a URL of :func:`parse_url`.

    UDP opens at once (``OSError`` when a ``udpin`` port is taken); TCP connects (it blocks
    until the peer answers or refuses: call it from a thread when that matters); serial opens
    the device.

    Parameters
    ----------
    url : str or LinkUrl
        Connection URL, or one already parsed.
    source_system : int
        MAVLink system id this end sends as, 1..255.
    source_component : int
        MAVLink component id this end sends as.

    Returns
    -------
    pymavlink.mavutil.mavfile
    """
    link = parse_url(url) if isinstance(url, str) else url
    kwargs = dict(source_system=int(source_system), source_component=int(source_component))
    if link.kind == 'udpin':
        # pymavlink binds with SO_REUSEADDR, which lets a second listener share a UDP port
        # silently; refuse a port that is taken instead
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind((link.host, link.port))
    if link.kind == 'serial':
        return mavutil.mavlink_connection(link.device, baud=link.baud, **kwargs)
    if link.kind == 'tcp':
        return mavutil.mavlink_connection(f'tcp:{link.host}:{link.port}', retries=0, **kwargs)
    return mavutil.mavlink_connection(f'{link.kind}:{link.host}:{link.port}', **kwargs)


def sim_url(bridge_url):
    """The simulator-side URL that answers a bridge URL: ``udpout:H:P`` -> ``udpin:H:P``,
    ``udpin:H:P`` -> ``udpout:H:P``, ``tcp:H:P`` -> ``tcpin:H:P``.

    Parameters
    ----------
    bridge_url : str
        The bridge's connection URL (network kinds only; ``ValueError`` for serial).
    """
    link = parse_url(bridge_url)
    peer = {'udpout': 'udpin', 'udpin': 'udpout', 'tcp': 'tcpin', 'tcpin': 'tcp'}.get(link.kind)
    if peer is None:
        raise ValueError(f'{bridge_url!r}: a serial link has no simulator side')
    return f'{peer}:{link.host}:{link.port}'


def read_messages(connection, limit=64):
    """Every message waiting on a pymavlink connection, read without blocking.

    Reads up to ``limit`` datagrams (or stream chunks) and parses them with the connection's
    parser, so malformed bytes come back as ``BAD_DATA`` messages (bad CRC, bad signature,
    garbage, a frame cut short at the end of a datagram) and unknown message ids as
    ``UNKNOWN_<id>``: the caller decides what to ignore.

    Parameters
    ----------
    connection : pymavlink.mavutil.mavfile
        A UDP, TCP or serial connection (non-blocking, as :func:`open_connection` makes them).
    limit : int

    Returns
    -------
    list of pymavlink messages

    Raises
    ------
    ConnectionError
        When a stream connection was closed by the peer.
    """
    messages = []
    stream = isinstance(connection, mavutil.mavtcp)
    for _ in range(limit):
        if stream:
            try:
                data = connection.port.recv(4096)
            except BlockingIOError:
                break
            if not data:
                raise ConnectionError(f'{connection.address}: closed by the peer')
        else:
            data = connection.recv(4096)
            if isinstance(connection, mavutil.mavtcpin) and isinstance(data, bytes) \
                    and not data and connection.port is not None:
                connection.port.close()       # the client went away: accept the next one
                connection.port = None
                connection.fd = connection.listen.fileno()
            if not data:
                break
        parsed = connection.mav.parse_buffer(data)
        if parsed:
            messages.extend(parsed)
        if not stream and connection.mav.buf_len():
            messages.append(_discard_partial(connection.mav))
    return messages


def _discard_partial(parser):
    """Drop the bytes of a frame cut short at the end of a datagram (a datagram holds whole
    frames: left in the parser they would swallow the next, good one)."""
    leftover = bytes(parser.buf[parser.buf_index:])
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.total_receive_errors += 1
    return mavlink.MAVLink_bad_data(leftover, 'frame cut short at the end of a datagram')
