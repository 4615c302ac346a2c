"""One vehicle's MAVLink link on the ground-station side (pymavlink, no rclpy).

A :class:`VehicleLink` owns one pymavlink connection to one vehicle (system id ``sysid``,
autopilot component ``compid``) and speaks as the ground station (``own_sysid`` /
``own_compid``). It never blocks: the owner calls :meth:`VehicleLink.poll` when the connection
is readable and :meth:`VehicleLink.tick` often (the bridge node does both from one timer).

- State from the link: the vehicle's HEARTBEAT (autopilot, mode, armed), EXTENDED_SYS_STATE
  (landed state), SYS_STATUS (the autopilot's own pre-arm state, battery) and BATTERY_STATUS,
  the "PreArm:" STATUSTEXTs (the reason), EKF_STATUS_REPORT and GPS_RAW_INT (the readiness rule
  where the pre-arm bit is not reported), GPS_GLOBAL_ORIGIN, HOME_POSITION; ``connected`` while
  a heartbeat arrived within ``link_timeout``; link loss and restoration are reported as
  events. Stream links (TCP, serial) are re-opened after a loss or a failed read
  (``connected`` is false from then on); UDP needs nothing (the bridge's heartbeats reach the
  vehicle again when it is back).
- Takeoff: the vehicle accepts setpoints only once its own takeoff is over: in the air, out
  of the autopilot's takeoff (ArduCopter reports IN_AIR when its climb *target* arrives, with
  the vehicle still climbing) and with the vertical speed below ``takeoff_settle_speed`` for
  ``takeoff_settle_time`` (``taking_off`` until then).
- External position (``position_source`` ``uwb`` or ``odometry``): poses are forwarded as
  VISION_POSITION_ESTIMATE (or ODOMETRY, frames LOCAL_FRD / BODY_FRD, when a velocity comes
  with them), ENU -> NED, at most ``external_nav_rate`` by their stamps; the EKF origin is
  sent with SET_GPS_GLOBAL_ORIGIN and asked back (MAV_CMD_REQUEST_MESSAGE) every
  ``origin_retry`` until GPS_GLOBAL_ORIGIN echoes it.
- Failsafe parameters (:mod:`mavlink_bridge.params`): read, set and read back on every
  (re)connection; :meth:`VehicleLink.restore` sets back what the bridge changed.
- Telemetry: LOCAL_POSITION_NED and ATTITUDE, converted to ENU/FLU; on every (re)connection
  the link asks for them at ``telemetry_rate`` and for EXTENDED_SYS_STATE, EKF_STATUS_REPORT
  and GPS_RAW_INT at ``state_rate`` (MAV_CMD_SET_MESSAGE_INTERVAL).
- Commands: COMMAND_LONG resent with ``confirmation`` + 1 until a COMMAND_ACK from the vehicle
  arrives or ``timeout`` passes; the result goes to a callback.
- Setpoints: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED, acceleration and yaw
  (type_mask 0x083F), converted ENU -> NED; to PX4 (``px4_setpoints`` ``velocity``, the
  default) also a velocity target, the acceleration integrated from the vehicle's velocity
  at the start of the stream, as ArduCopter does in GUIDED (type_mask 0x0807): PX4 applies an
  acceleration-only target open loop, and with the velocity its own velocity loop closes
  around the setpoints; the stream rule of :mod:`mavlink_bridge.stream`
  (forward while accepting, floor rate, brake = zero velocity and yaw, type_mask 0x09C7, on
  silence). The yaw is a fixed heading: the configured one, else the vehicle's own from
  ATTITUDE, followed while it does not accept setpoints and frozen from the moment it does
  (on ArduPilot an ignored yaw hands the heading to WP_YAW_BEHAVIOR, which turns the nose to
  the direction of travel).
- Reading: a UDP link reads through :class:`formation_core.mavlink_frames.DatagramReader`
  (frames of the ids without a handler skipped undecoded, counted in ``counts['skipped']``; scalar
  messages unpacked without pymavlink's byte parser); TCP and serial through pymavlink's
  parser. Setpoints are framed by :func:`formation_core.mavlink_frames.send_plain`.
- Faults: malformed bytes and bad signatures are counted and reported, messages of other
  systems ignored (an unexpected vehicle is reported once), and two senders using the vehicle's
  system id on one link are detected from their interleaved sequence numbers.

Time is passed in (s, monotonic).
"""

from collections import deque
from dataclasses import dataclass, replace
import math
import threading

from formation_core import mavlink as mav
from formation_core.mavlink import mavlink
from formation_core.mavlink_frames import DatagramReader, message_ids, send_plain
from formation_core.ned import (enu_euler_to_ned, enu_to_ned, frd_rates_to_flu,
                                ned_euler_to_enu, ned_to_enu, quaternion_from_euler,
                                rotation_from_euler, wrap_angle, yaw_enu_to_ned)
# where a vehicle's position comes from (see :class:`VehicleLink`): the team config's values
from formation_core.team import POSITION_SOURCES
import numpy as np

from mavlink_bridge.params import ParameterSession, same_value
from mavlink_bridge.stream import ACCELERATION, SetpointStream

#: Duplicate-sysid detection: this many sequence regressions within the window, s.
DUPLICATE_REGRESSIONS = 3
DUPLICATE_WINDOW = 5.0
#: Report bad data at most this often, s.
REPORT_INTERVAL = 5.0
NAN = float('nan')
#: Modes a failsafe or a landing puts an ArduPilot vehicle in: never left automatically.
FAILSAFE_MODES = ('LAND', 'RTL', 'SMART_RTL', 'BRAKE', 'AUTO_RTL')
#: How setpoints go to PX4: ``velocity`` (the acceleration as feed-forward of a velocity
#: target, its integral) or ``acceleration`` (acceleration only, applied open loop by PX4).
PX4_SETPOINTS = ('velocity', 'acceleration')
#: SET_POSITION_TARGET_LOCAL_NED: velocity, acceleration and yaw used (0x0807).
VELOCITY_ACCELERATION_YAW = mav.MASK_POSITION | mav.MASK_YAW_RATE


@dataclass(frozen=True)
class LinkConfig:
    """Settings shared by every link of a bridge.

    Parameters
    ----------
    own_sysid, own_compid : int
        The ground station's MAVLink system and component id.
    heartbeat_period : float
        s between the ground station's HEARTBEATs.
    link_timeout : float
        Heartbeat silence, s, after which the link counts as lost.
    command_timeout : float
        Default wait for a COMMAND_ACK, s.
    command_retries : int
        Resends of a command while waiting (spread evenly over the timeout).
    setpoint_timeout : float
        Setpoint silence, s, after which the vehicle gets a brake.
    min_setpoint_rate : float
        Stream floor in setpoint mode, Hz (>= 2).
    telemetry_rate : float
        Rate asked for LOCAL_POSITION_NED and ATTITUDE, Hz (0: leave the vehicle's rates).
    state_rate : float
        Rate asked for EXTENDED_SYS_STATE, EKF_STATUS_REPORT and GPS_RAW_INT, Hz (0: leave
        EXTENDED_SYS_STATE to the vehicle and ask for the readiness messages at 1 Hz).
    readiness_grace : float
        s after a (re)connection during which a readiness message not yet received counts as
        not ready; afterwards its absence makes readiness unknown (reported, not waited for).
    reconnect_delay : float
        s between attempts to open a TCP or serial link.
    tick_period : float
        s between the owner's :meth:`VehicleLink.tick` calls (0: unknown); the stream floor
        sends one tick early so that no gap exceeds ``1 / min_setpoint_rate``.
    signing_key : bytes or None
        32-byte MAVLink 2 signing key: sign everything, accept only correctly signed messages.
    takeoff_settle_speed, takeoff_settle_time : float
        After the autopilot's takeoff, setpoints are forwarded once the vertical speed stayed
        below this (m/s) for this long (s).
    origin : tuple or None
        EKF origin ``(lat degE7, lon degE7, alt mm AMSL)`` for vehicles that get their
        position from the bridge; None: none is set.
    origin_retry : float
        s between SET_GPS_GLOBAL_ORIGIN attempts until the vehicle echoes it.
    external_nav_rate : float
        Most positions forwarded per second, Hz (<= 50: EKF3 drops samples closer than 20 ms).
    external_nav_noise : float
        Position standard deviation sent with each sample, m (0: NaN, the autopilot's own
        ``VISO_POS_M_NSE`` / ``EKF2_EVP_NOISE``).
    ardupilot_failsafes, px4_failsafes : tuple of (str, float)
        Parameters set on connection, per autopilot (see :mod:`mavlink_bridge.params`).
    require_failsafes : bool
        Refuse to arm until the failsafe parameters read back as set.
    param_retry : float
        s between resends of a parameter read or set.
    prearm_poll : float
        While the pre-arm checks fail, ask for their reason (MAV_CMD_RUN_PREARM_CHECKS) this
        often, s.
    px4_setpoints : str
        ``'velocity'``: PX4 gets each acceleration with a velocity target, the integral of
        the accelerations sent since the stream started from the vehicle's own velocity;
        ``'acceleration'``: acceleration only (:data:`PX4_SETPOINTS`).
    px4_velocity_leash : float
        The velocity target is kept within this of the vehicle's own velocity, per axis, m/s.
    px4_ready_settle : float
        PX4 is ready once its pre-arm bit has stayed set this long, s (its health checks come
        and go while the estimator settles: after the EKF origin is set its magnetic
        reference is wrong for about 10 s, and the bit flickers).
    """

    own_sysid: int = 255
    own_compid: int = mavlink.MAV_COMP_ID_MISSIONPLANNER
    heartbeat_period: float = 1.0
    link_timeout: float = 3.0
    command_timeout: float = 3.0
    command_retries: int = 2
    setpoint_timeout: float = 0.5
    min_setpoint_rate: float = 4.0
    telemetry_rate: float = 10.0
    state_rate: float = 2.0
    readiness_grace: float = 2.0
    reconnect_delay: float = 2.0
    tick_period: float = 0.0
    signing_key: bytes = None
    takeoff_settle_speed: float = 0.1
    takeoff_settle_time: float = 0.5
    origin: tuple = None
    origin_retry: float = 1.0
    external_nav_rate: float = 50.0
    external_nav_noise: float = 0.0
    ardupilot_failsafes: tuple = ()
    px4_failsafes: tuple = ()
    require_failsafes: bool = True
    param_retry: float = 1.0
    prearm_poll: float = 5.0
    px4_setpoints: str = 'velocity'
    px4_velocity_leash: float = 1.0
    px4_ready_settle: float = 3.0

    def __post_init__(self):
        if not 1 <= self.own_sysid <= 255:
            raise ValueError(f'system_id must be in 1..255, got {self.own_sysid}')
        if not 0 <= self.own_compid <= 255:
            raise ValueError(f'component_id must be in 0..255, got {self.own_compid}')
        for name in ('heartbeat_period', 'link_timeout', 'command_timeout', 'setpoint_timeout',
                     'reconnect_delay'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be > 0 s, got {value}')
        if not math.isfinite(self.min_setpoint_rate) or self.min_setpoint_rate < 2.0:
            raise ValueError(f'min_setpoint_rate must be >= 2 Hz, got {self.min_setpoint_rate}')
        for name in ('telemetry_rate', 'state_rate'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be >= 0 Hz, got {value}')
        for name in ('readiness_grace', 'tick_period'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be >= 0 s, got {value}')
        if self.command_retries < 0:
            raise ValueError(f'command_retries must be >= 0, got {self.command_retries}')
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError('signing_key must be 32 bytes')
        if self.px4_setpoints not in PX4_SETPOINTS:
            raise ValueError(f'px4_setpoints must be one of {", ".join(PX4_SETPOINTS)}, got '
                             f'{self.px4_setpoints!r}')
        for name in ('takeoff_settle_speed', 'origin_retry', 'param_retry', 'prearm_poll',
                     'px4_velocity_leash'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be > 0, got {value}')
        for name in ('takeoff_settle_time', 'external_nav_noise', 'px4_ready_settle'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be >= 0, got {value}')
        if not (math.isfinite(self.external_nav_rate) and 0.0 < self.external_nav_rate
                <= 1.0 / mav.EXTERNAL_NAV_MIN_INTERVAL):
            raise ValueError('external_nav_rate must be in (0, 50] Hz (EKF3 drops samples '
                             f'closer than 20 ms), got {self.external_nav_rate}')
        if self.origin is not None and len(self.origin) != 3:
            raise ValueError('origin must be (lat degE7, lon degE7, alt mm)')


@dataclass(frozen=True)
class CommandResult:
    """How a command ended: ``success``, the ``MAV_RESULT`` (None without an ACK), text.

    Attributes
    ----------
    success : bool
        The vehicle accepted the command.
    result : int or None
        The ``MAV_RESULT`` of its COMMAND_ACK; None when no ACK came.
    message : str
        What happened, for the service reply.
    """

    success: bool
    result: int
    message: str


class PendingCommand:
    """A COMMAND_LONG waiting for its COMMAND_ACK.

    Parameters
    ----------
    command : int
        ``MAV_CMD`` value.
    params : sequence of float
        Its parameters, padded with zeros to seven.
    now : float
        Time it is first sent, s.
    timeout : float
        Time from the first send to giving up, s.
    retries : int
        Resends within the timeout (the sends are ``timeout / (retries + 1)`` apart).
    on_done : callable
        Called with a :class:`CommandResult` when the command ends.
    """

    def __init__(self, command, params, now, timeout, retries, on_done):
        self.command = int(command)
        self.params = [float(p) for p in params] + [0.0] * (7 - len(params))
        self.deadline = now + timeout
        self.timeout = timeout
        self.interval = timeout / (retries + 1)
        self.next_send = now
        self.confirmation = 0
        self.in_progress = False
        self.on_done = on_done

    @property
    def name(self):
        """The command's ``MAV_CMD`` name, e.g. ``COMPONENT_ARM_DISARM``."""
        return mav.command_name(self.command)


@dataclass
class Telemetry:
    """The vehicle's latest telemetry, world ENU / FLU.

    Attributes
    ----------
    stamp : float or None
        Receipt time of the last LOCAL_POSITION_NED, s.
    position : numpy.ndarray, shape (3,), or None
        Position, m, world ENU.
    velocity : numpy.ndarray, shape (3,), or None
        Velocity, m/s, world ENU.
    attitude : tuple of 3 floats or None
        Roll, pitch, yaw of the FLU body in ENU, rad.
    rates : numpy.ndarray, shape (3,), or None
        FLU body rates, rad/s.
    boot_ms : int
        The vehicle's ``time_boot_ms`` of the last LOCAL_POSITION_NED, ms.
    """

    stamp: float = None            # receipt time of LOCAL_POSITION_NED, s
    position: np.ndarray = None     # m
    velocity: np.ndarray = None     # m/s
    attitude: tuple = None          # roll, pitch, yaw of the FLU body in ENU, rad
    rates: np.ndarray = None        # FLU body rates, rad/s
    boot_ms: int = 0


class VehicleLink:
    """The ground station's link to one vehicle.

    Parameters
    ----------
    name : str
        Drone name.
    url : str
        Connection URL (see :func:`formation_core.mavlink.parse_url`).
    sysid : int
        The vehicle's system id.
    config : LinkConfig
    compid : int
        The vehicle's autopilot component id (1).
    yaw : float or None
        Heading to hold in every setpoint, rad, world ENU (from east, counter-clockwise); None:
        the vehicle's own heading when it starts accepting setpoints (from ATTITUDE).
    position_source : str
        ``'vehicle'``: it has its own position (GPS, a companion computer), the bridge
        forwards none; ``'uwb'`` / ``'odometry'``: the bridge forwards the ground station's
        position (:meth:`offer_pose`) and sets the EKF origin.
    """

    def __init__(self, name, url, sysid, config=LinkConfig(), compid=1, yaw=None,
                 position_source='vehicle'):
        if not 1 <= int(sysid) <= 255:
            raise ValueError(f'{name}: sysid must be in 1..255, got {sysid}')
        if yaw is not None and not math.isfinite(yaw):
            raise ValueError(f'{name}: yaw must be finite, got {yaw}')
        if position_source not in POSITION_SOURCES:
            raise ValueError(f'{name}: position source must be one of '
                             f'{", ".join(POSITION_SOURCES)}, got {position_source!r}')
        self.name = name
        self.url = mav.parse_url(url)
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.config = config
        self.connection = None
        # UDP: frames of the ids the link ignores are skipped undecoded
        # (formation_core.mavlink_frames)
        self._reader = DatagramReader(self._wanted) if self.url.datagram else None
        self._opening = None
        self._next_open = -math.inf
        self.stream = SetpointStream(config.setpoint_timeout, config.min_setpoint_rate,
                                     config.tick_period)
        self.telemetry = Telemetry()
        self.new_telemetry = False
        self.events = []              # (level, text): 'info' | 'warn' | 'error'
        self.message = ''
        self.pending = {}
        # heartbeat-derived state
        self.last_heartbeat = None
        self.connected = False
        self.autopilot = 0
        self.mav_type = 0
        self.base_mode = 0
        self.custom_mode = 0
        self.mode = ''
        self.armed = False
        self.landed_state = mavlink.MAV_LANDED_STATE_UNDEFINED
        self.connected_since = None
        self.link_ups = 0
        self.ekf_flags = None
        self.gps_fix = None
        self.home_amsl = None
        self.home_position = None     # ENU, m
        self.home_stamp = None        # receipt time of the last HOME_POSITION, s
        self.armed_since = None       # when the heartbeat first said armed, s
        # the autopilot's own pre-arm state and power
        self.sys_status_seen = False
        self.prearm = None            # True / False from SYS_STATUS, None: not reported
        self.prearm_reason = ''       # the last "PreArm: ..." text
        self.prearm_since = None      # since when the bit has been set, s
        self._next_prearm_poll = -math.inf
        self.battery_voltage = NAN
        self.battery_remaining = -1
        # the autopilot's own takeoff
        self.takeoff_done = False
        self._settled_since = None
        self.takeoff_height = None
        # modes: the operator asked for the setpoint mode; the one re-assertion allowed
        self.mode_requested = False
        self.mode_reasserted = False
        self._next_hold_mode = -math.inf
        # PX4: OFFBOARD asked for on the ground, entered once its own takeoff is over
        self.offboard_after_takeoff = False
        self._offboard_prestream = 1.0
        self._offboard_at = None
        self._offboard_armed = False
        # position forwarding and the EKF origin
        self.position_source = position_source
        self._last_pose_usec = None
        self.last_pose_time = None
        self.origin_confirmed = False
        self.origin_echo = None
        self.origin_mismatch = False
        self._next_origin = -math.inf
        self.origin_attempts = 0
        # the failsafe parameters
        self.failsafes = ParameterSession((), config.param_retry)
        self._failsafe_state = None
        self.restoring = {}           # name -> original value sent back on exit
        # the heading held in setpoints (ENU, rad): configured, or the vehicle's own
        self.fixed_yaw = None if yaw is None else float(wrap_angle(yaw))
        self.heading = self.fixed_yaw
        self._yaw_ned = (None, None)    # (heading ENU, the same in NED), rad
        self._was_accepting = False
        self.prestream_until = -math.inf
        # PX4: the velocity target (NED, m/s) integrated from the accelerations sent, and when
        # and with which acceleration it was last advanced; None: not streaming
        self._velocity_target = None
        self._velocity_time = None
        self._velocity_acceleration = None
        # counters
        self.counts = {'received': 0, 'bad_data': 0, 'bad_signature': 0, 'setpoints_sent': 0,
                       'brakes_sent': 0, 'setpoints_dropped': 0, 'setpoints_rejected': 0,
                       'echoes': 0, 'poses_forwarded': 0, 'poses_skipped': 0,
                       'poses_rejected': 0, 'poses_dropped': 0, 'skipped': 0}
        self._reported = {}
        self._next_heartbeat = -math.inf
        self._last_seq = {}
        self._regressions = deque()
        self.duplicate = False
        self._unexpected = set()
        self._start = None

    # --- configuration and connection ----------------------------------------------------
    def configure(self, config):
        """Take new settings (timeouts, rates); ids, URL and key stay as they are.

        Parameters
        ----------
        config : LinkConfig
            The new settings.
        """
        config = replace(config, own_sysid=self.config.own_sysid,
                         own_compid=self.config.own_compid, signing_key=self.config.signing_key)
        self.config = config
        self.stream.configure(config.setpoint_timeout, config.min_setpoint_rate,
                              config.tick_period)

    def open(self, now):
        """Open the connection: UDP at once (errors raise), TCP/serial from a thread.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        self._start = now if self._start is None else self._start
        if self.url.datagram:
            try:
                self._attach(mav.open_connection(self.url, self.config.own_sysid,
                                                 self.config.own_compid))
            except OSError as error:
                raise ValueError(f'{self.name}: cannot open {self.url}: {error}') from None
            return
        self._open_in_thread(now)

    def _open_in_thread(self, now):
        if self._opening is not None or now < self._next_open:
            return
        self._next_open = now + self.config.reconnect_delay
        box = {}
        self._opening = box

        def run():
            try:
                box['connection'] = mav.open_connection(self.url, self.config.own_sysid,
                                                        self.config.own_compid)
            except Exception as error:  # any failure to open is reported and retried
                box['error'] = error

        threading.Thread(target=run, name=f'open-{self.name}', daemon=True).start()

    def _attach(self, connection):
        if self.config.signing_key is not None:
            connection.setup_signing(self.config.signing_key, sign_outgoing=True,
                                     allow_unsigned_callback=None)
        self.connection = connection
        self._next_heartbeat = -math.inf

    def _check_opening(self, now):
        box = self._opening
        if box is None or not box:
            return
        self._opening = None
        if 'connection' in box:
            self._attach(box['connection'])
            self._event('info', f'opened {self.url}')
        else:
            self._report('open', 'warn', f'cannot open {self.url}: {box["error"]} '
                         f'(retrying every {self.config.reconnect_delay:g} s)', now)

    def _drop_connection(self, now, why):
        if self.connection is not None:
            try:
                self.connection.close()
            except OSError:
                pass
        self.connection = None
        if self.connected:                  # nothing goes out until the link is back up
            self._lose_link()
        self._event('warn', f'{self.url}: {why}')
        self._next_open = now + self.config.reconnect_delay

    def _lose_link(self):
        self.connected = False
        self.connected_since = None
        self.telemetry.attitude = None
        self.heading = self.fixed_yaw
        self.takeoff_done = False
        self._settled_since = None
        self.origin_confirmed = False       # a rebooted vehicle has lost it
        self.mode_requested = False
        self.mode_reasserted = False

    def close(self):
        """Close the connection (a thread still opening one is left to finish alone)."""
        if self.connection is not None:
            self.connection.close()
            self.connection = None

    @property
    def fileno(self):
        """File descriptor to wait on, or None."""
        return None if self.connection is None else getattr(self.connection, 'fd', None)

    # --- events ---------------------------------------------------------------------------
    def _event(self, level, text):
        self.events.append((level, text))
        self.message = text

    def _report(self, key, level, text, now):
        """An event that may repeat: reported at most every REPORT_INTERVAL."""
        if now - self._reported.get(key, -math.inf) >= REPORT_INTERVAL:
            self._reported[key] = now
            self._event(level, text)

    # --- derived state ------------------------------------------------------------------
    @property
    def setpoint_mode_name(self):
        """GUIDED / OFFBOARD for this vehicle's autopilot, or None when unknown."""
        return mav.setpoint_mode(self.autopilot)

    @property
    def setpoint_mode(self):
        """True when connected and the vehicle is in the mode that takes setpoints
        (GUIDED/OFFBOARD).
        """
        return self.connected and self.mode == self.setpoint_mode_name

    @property
    def in_air(self):
        """True when the last EXTENDED_SYS_STATE says the vehicle is in the air."""
        return self.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR

    @property
    def external_nav(self):
        """The bridge forwards this vehicle's position (it has none of its own)."""
        return self.position_source != 'vehicle'

    @property
    def accepting(self):
        """Connected, armed, in the setpoint mode, in the air and its own takeoff over."""
        return (self.connected and self.armed and self.setpoint_mode and self.in_air
                and self.takeoff_done)

    @property
    def taking_off(self):
        """The autopilot's own takeoff is on (or not yet settled): nothing is forwarded."""
        return self.connected and self.armed and (
            self.landed_state == mavlink.MAV_LANDED_STATE_TAKEOFF
            or (self.in_air and not self.takeoff_done))

    def stream_required(self, now):
        """PX4 needs a setpoint stream in OFFBOARD and before switching to it.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        return (self.connected and self.autopilot == mav.AUTOPILOT_PX4
                and (self.mode == 'OFFBOARD' or now < self.prestream_until))

    @property
    def prearm_reported(self):
        """True when the vehicle's SYS_STATUS reports its prearm state."""
        return self.prearm is not None

    def _readiness(self, now):
        """(what is wrong, the reports not received yet) for arming and takeoff.

        The autopilot's own pre-arm state (SYS_STATUS bit) where it reports it; only where it
        does not, the EKF flags with GPS_RAW_INT (own position; indoors neither is a test).
        Then the bridge's own conditions: the EKF origin echoed, the failsafe parameters read
        back.
        """
        problems, missing = [], []
        if self.prearm is False:
            problems.append(self.prearm_reason or 'pre-arm checks failing (SYS_STATUS; no '
                            'PreArm: reason received yet)')
        elif self.prearm is True and self.autopilot == mav.AUTOPILOT_PX4 and not self.armed \
                and now - self.prearm_since < self.config.px4_ready_settle:
            problems.append(f'pre-arm checks passing for {now - self.prearm_since:.1f} s only '
                            f'(px4_ready_settle {self.config.px4_ready_settle:g} s)')
        if self.prearm is None and self.ekf_flags is not None and \
                not mav.ekf_ready(self.ekf_flags):
            problems.append(f'EKF flags 0x{self.ekf_flags:04x} (need 0x08 and 0x10 set, '
                            '0x80 clear)')
        if self.prearm is None:
            if not self.sys_status_seen and self._in_grace(now):
                missing.append('SYS_STATUS')
            if self.ekf_flags is None:
                missing.append('EKF_STATUS_REPORT')
            if not self.external_nav:
                if self.gps_fix is None:
                    missing.append('GPS_RAW_INT')
                elif self.gps_fix < mav.GPS_FIX_REQUIRED:
                    problems.append(f'GPS fix type {self.gps_fix} (need >= 3)')
        if self.external_nav and self.config.origin is not None and not self.origin_confirmed:
            problems.append("EKF origin of the vehicle differs from the team's"
                            if self.origin_mismatch else
                            f'EKF origin not confirmed yet ({self.origin_attempts} '
                            'SET_GPS_GLOBAL_ORIGIN sent, no GPS_GLOBAL_ORIGIN back)')
        if self.config.require_failsafes and not self.failsafes.ok:
            status = self.failsafes.status()
            problems.append('failsafe parameters not set yet' if status == 'setting'
                            else f'failsafe parameters {status}')
        return problems, missing

    def _in_grace(self, now):
        return (self.connected_since is None
                or now - self.connected_since < self.config.readiness_grace)

    def ready(self, now):
        """Ready to arm and take off through this bridge (see :meth:`_readiness`).

        Parameters
        ----------
        now : float
            Current time, s.

        Returns
        -------
        bool or None
            True: every report received says ready. False: one says not ready, or one has not
            arrived yet within ``readiness_grace`` of the connection. None: the grace period
            is over and the readiness reports never arrived (readiness unknown).
        """
        if not self.connected:
            return False
        problems, missing = self._readiness(now)
        if problems:
            return False
        if missing:
            return False if self._in_grace(now) else None
        return True

    def readiness_text(self, now):
        """Why the vehicle is not (known to be) ready, for messages.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        if not self.connected:
            return 'not connected'
        problems, missing = self._readiness(now)
        if missing:
            when = ('yet' if self._in_grace(now) else
                    f'within {self.config.readiness_grace:g} s of connecting')
            problems.append(f'no {" or ".join(missing)} from the vehicle {when}')
        return ', '.join(problems) or 'ready'

    def heartbeat_age(self, now):
        """Seconds since the vehicle's last HEARTBEAT at ``now`` (``inf`` before the first).

        Parameters
        ----------
        now : float
            Current time, s.
        """
        return math.inf if self.last_heartbeat is None else now - self.last_heartbeat

    def refuse_command(self, now):
        """Why no command can be sent now, or None.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        if self.connection is None:
            return f'link {self.url} is not open'
        if not self.connected:
            if self.last_heartbeat is None:
                return f'not connected: no heartbeat from sysid {self.sysid} on {self.url} yet'
            return (f'not connected: no heartbeat from sysid {self.sysid} for '
                    f'{self.heartbeat_age(now):.1f} s')
        return None

    # --- receiving ----------------------------------------------------------------------
    def poll(self, now):
        """Read and handle everything waiting on the connection (never blocks).

        Parameters
        ----------
        now : float
            Current time, s (the receipt time of what is read).
        """
        self._check_opening(now)
        if self.connection is None:
            return
        try:
            if self._reader is not None:
                messages = self._reader.read(self.connection)
                self.counts['skipped'] = self._reader.skipped
            else:
                messages = mav.read_messages(self.connection)
        except (ConnectionError, OSError) as error:
            self._drop_connection(now, f'read failed: {error}')
            return
        for msg in messages:
            self._handle(msg, now)

    def _handle(self, msg, now):
        self.counts['received'] += 1
        kind = msg.get_type()
        if kind == 'BAD_DATA':
            reason = str(getattr(msg, 'reason', ''))
            if 'signature' in reason:
                self.counts['bad_signature'] += 1
                self._report('signature', 'warn',
                             f'{self.counts["bad_signature"]} messages with a missing or bad '
                             'MAVLink signature rejected (wrong signing key?)', now)
            else:
                self.counts['bad_data'] += 1
                self._report('bad_data', 'warn', f'{self.counts["bad_data"]} malformed '
                             f'MAVLink packets ignored (last: {reason})', now)
            return
        source = msg.get_srcSystem()
        if source != self.sysid:
            if kind == 'HEARTBEAT' and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID \
                    and source not in self._unexpected:
                self._unexpected.add(source)
                self._event('warn', f'heartbeat of another vehicle (sysid {source}) on '
                            f'{self.url}, expected sysid {self.sysid}: ignored')
            return
        self._check_sequence(msg, now)
        handler = self._handlers.get(kind)
        if handler is not None:
            handler(self, msg, now)

    def _check_sequence(self, msg, now):
        """Two senders with one sysid interleave their sequence numbers; one never goes back."""
        component = msg.get_srcComponent()
        seq = msg.get_seq()
        last = self._last_seq.get(component)
        self._last_seq[component] = seq
        if last is None:
            return
        step = (seq - last) % 256
        if step == 0 or step > 128:
            while self._regressions and now - self._regressions[0] > DUPLICATE_WINDOW:
                self._regressions.popleft()
            self._regressions.append(now)
            if len(self._regressions) >= DUPLICATE_REGRESSIONS and not self.duplicate:
                self.duplicate = True
                self._event('error', f'duplicate sysid {self.sysid} on {self.url}: two '
                            'senders use it (their sequence numbers interleave)')
        elif self.duplicate and self._regressions and \
                now - self._regressions[-1] > 2 * DUPLICATE_WINDOW:
            self.duplicate = False
            self._event('info', f'sysid {self.sysid}: only one sender again')

    def _on_heartbeat(self, msg, now):
        if msg.get_srcComponent() != self.compid:
            return
        self.last_heartbeat = now
        self.autopilot = msg.autopilot
        self.mav_type = msg.type
        self.base_mode = msg.base_mode
        self.custom_mode = msg.custom_mode
        mode = mav.mode_name(msg.autopilot, msg.type, msg.base_mode, msg.custom_mode)
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if not self.connected:
            self.connected = True
            self.connected_since = now
            self.link_ups += 1
            self.ekf_flags = None           # what a vehicle reported before a loss is stale
            self.gps_fix = None
            self.sys_status_seen = False
            self.prearm = None
            self.prearm_reason = ''
            self._next_prearm_poll = now + 1.0   # after the first SYS_STATUS
            self.origin_attempts = 0
            self._next_origin = -math.inf
            self.origin_mismatch = False
            self._event('info', f'link up: {mav.autopilot_name(msg.autopilot)} {mode} '
                        f'{"armed" if armed else "disarmed"} (sysid {self.sysid})')
            self._start_failsafes(msg.autopilot)
            self._request_telemetry()
        elif mode != self.mode or armed != self.armed:
            self._event('info', f'{mode} {"armed" if armed else "disarmed"}')
        if armed and not self.armed:
            self.armed_since = now
            self.request_home()             # the autopilot sets home again at arming
        self.mode = mode
        self.armed = armed

    def _on_ack(self, msg, now):
        if msg.target_system not in (0, self.config.own_sysid) or \
                msg.target_component not in (0, self.config.own_compid):
            return
        pending = self.pending.get(msg.command)
        if pending is None:
            return
        if msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            pending.in_progress = True
            return
        del self.pending[msg.command]
        success = msg.result == mavlink.MAV_RESULT_ACCEPTED
        pending.on_done(CommandResult(success, int(msg.result),
                                      f'{pending.name}: {mav.result_name(msg.result)}'))

    def _on_local_position(self, msg, now):
        t = self.telemetry
        t.stamp = now
        t.position = ned_to_enu((msg.x, msg.y, msg.z))
        t.velocity = ned_to_enu((msg.vx, msg.vy, msg.vz))
        t.boot_ms = msg.time_boot_ms
        self.new_telemetry = True

    def _on_attitude(self, msg, now):
        attitude = ned_euler_to_enu(msg.roll, msg.pitch, msg.yaw)
        self.telemetry.attitude = attitude
        self.telemetry.rates = frd_rates_to_flu((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
        if self.fixed_yaw is None and (self.heading is None or not self.accepting):
            # the vehicle's own heading, until it accepts setpoints: then it is held
            self.heading = attitude[2]

    def _on_extended_state(self, msg, now):
        if msg.landed_state != self.landed_state:
            self._event('info', f'landed state {mav.landed_state_name(msg.landed_state)}')
        self.landed_state = msg.landed_state

    def _on_ekf(self, msg, now):
        self.ekf_flags = int(msg.flags)

    def _on_gps(self, msg, now):
        self.gps_fix = int(msg.fix_type)

    def _on_home(self, msg, now):
        self.home_stamp = now
        self.home_amsl = msg.altitude / 1000.0
        self.home_position = ned_to_enu((msg.x, msg.y, msg.z))

    def _on_statustext(self, msg, now):
        text = msg.text if isinstance(msg.text, str) else msg.text.decode('ascii', 'replace')
        text = text.split('\0', 1)[0]
        level = 'warn' if msg.severity <= mavlink.MAV_SEVERITY_WARNING else 'info'
        if text.startswith(('PreArm:', 'Arm:', 'Preflight Fail:', 'Arming denied:')):
            self.prearm_reason = text
        self._event(level, f'vehicle says: {text}')

    def _on_sys_status(self, msg, now):
        self.sys_status_seen = True
        if self.autopilot == mav.AUTOPILOT_PX4:
            # PX4 (SITL, main of 2026-03) sets the bit in health only, never in present or
            # enabled (its SYS_STATUS.hpp): the bit is always reported there
            prearm = bool(msg.onboard_control_sensors_health & mav.PREARM_CHECK)
        else:
            prearm = mav.prearm_state(msg.onboard_control_sensors_present,
                                      msg.onboard_control_sensors_enabled,
                                      msg.onboard_control_sensors_health)
        if prearm != self.prearm:
            self.prearm_since = now if prearm is True else None
            if prearm is True:
                self.prearm_reason = ''
                self._event('info', 'pre-arm checks pass')
            elif prearm is False and not self.armed:
                self._next_prearm_poll = now    # ask why
        self.prearm = prearm
        if msg.voltage_battery not in (0, 0xFFFF):
            self.battery_voltage = msg.voltage_battery / 1000.0
        if msg.battery_remaining >= 0:
            self.battery_remaining = int(msg.battery_remaining)

    def _on_battery(self, msg, now):
        if msg.id != 0:
            return
        cells = [v for v in msg.voltages if v != 0xFFFF]
        if cells and all(v not in (0, 0xFFFF) for v in cells):
            self.battery_voltage = sum(cells) / 1000.0
        if msg.battery_remaining >= 0:
            self.battery_remaining = int(msg.battery_remaining)

    def _on_origin(self, msg, now):
        self.origin_echo = (int(msg.latitude), int(msg.longitude), int(msg.altitude))
        if not self.external_nav or self.config.origin is None or self.origin_confirmed:
            return
        lat, lon, alt = self.config.origin
        # about 1 cm in latitude/longitude; ArduPilot keeps the altitude in cm
        if abs(msg.latitude - lat) <= 2 and abs(msg.longitude - lon) <= 2 \
                and abs(msg.altitude - alt) <= 20:
            self.origin_confirmed = True
            self.origin_mismatch = False
            self._event('info', f'EKF origin set: {lat * 1e-7:.7f}, {lon * 1e-7:.7f}, '
                        f'{alt / 1000:.1f} m (after {self.origin_attempts} '
                        'SET_GPS_GLOBAL_ORIGIN)')
        elif not self.origin_mismatch:
            self.origin_mismatch = True
            self._event('error', f'the vehicle has another EKF origin ({msg.latitude * 1e-7:.7f}'
                        f', {msg.longitude * 1e-7:.7f}, {msg.altitude / 1000:.1f} m) than the '
                        f"team's ({lat * 1e-7:.7f}, {lon * 1e-7:.7f}, {alt / 1000:.1f} m): "
                        'it cannot be moved; reboot the vehicle')

    def _on_param_value(self, msg, now):
        name = mav.param_name(msg.param_id)
        value = mav.decode_param(self.autopilot, msg.param_value, msg.param_type)
        if name in self.restoring:
            if same_value(value, self.restoring[name]):
                del self.restoring[name]
            return
        if self.failsafes.on_value(name, value, msg.param_type, now):
            self._check_failsafes()

    def _on_target(self, msg, now):
        self.counts['echoes'] += 1

    _handlers = {
        'HEARTBEAT': _on_heartbeat,
        'COMMAND_ACK': _on_ack,
        'LOCAL_POSITION_NED': _on_local_position,
        'ATTITUDE': _on_attitude,
        'EXTENDED_SYS_STATE': _on_extended_state,
        'EKF_STATUS_REPORT': _on_ekf,
        'GPS_RAW_INT': _on_gps,
        'HOME_POSITION': _on_home,
        'STATUSTEXT': _on_statustext,
        'POSITION_TARGET_LOCAL_NED': _on_target,
        'SYS_STATUS': _on_sys_status,
        'BATTERY_STATUS': _on_battery,
        'GPS_GLOBAL_ORIGIN': _on_origin,
        'PARAM_VALUE': _on_param_value,
    }
    #: the message ids read on a UDP link; every other frame is skipped without decoding
    _wanted = message_ids(_handlers)

    # --- sending ----------------------------------------------------------------------------
    def _request_telemetry(self):
        """Ask for the streams the bridge republishes (fire and forget: ACKs are ignored)."""
        if self.connection is None:
            return
        streams = []
        if self.config.telemetry_rate > 0.0:
            interval = 1e6 / self.config.telemetry_rate
            streams += [(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval),
                        (mavlink.MAVLINK_MSG_ID_ATTITUDE, interval)]
        if self.config.state_rate > 0.0:
            streams.append((mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                            1e6 / self.config.state_rate))
            # the echo of accepted targets is only counted: 1 Hz is plenty
            streams.append((mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 1e6))
        # readiness and power, whatever the vehicle streams by itself
        readiness = 1e6 / self.config.state_rate if self.config.state_rate > 0.0 else 1e6
        streams += [(mavlink.MAVLINK_MSG_ID_SYS_STATUS, readiness),
                    (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, readiness),
                    (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, readiness),
                    (mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 1e6)]
        send = self.connection.mav.command_long_send
        for message_id, interval in streams:
            send(self.sysid, self.compid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                 message_id, interval, 0, 0, 0, 0, 0)
        send(self.sysid, self.compid, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
             mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)

    def request_home(self):
        """Ask for HOME_POSITION (MAV_CMD_REQUEST_MESSAGE)."""
        if self.connection is not None:
            self.connection.mav.command_long_send(
                self.sysid, self.compid, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)

    def home_current(self):
        """A HOME_POSITION arrived since the vehicle armed (PX4 sets home again at arming)."""
        return self.home_stamp is not None and (self.armed_since is None
                                                or self.home_stamp >= self.armed_since)

    def _start_failsafes(self, autopilot):
        """A (re)connection: read, set and read back the failsafe parameters of this autopilot."""
        wanted = (self.config.px4_failsafes if autopilot == mav.AUTOPILOT_PX4 else
                  self.config.ardupilot_failsafes if autopilot == mav.AUTOPILOT_ARDUPILOT
                  else ())
        if [e.names for e in self.failsafes.entries] != [tuple(n.split('|')) for n, _ in wanted]:
            self.failsafes = ParameterSession(wanted, self.config.param_retry)
        self.failsafes.start()
        self._failsafe_state = None

    def _check_failsafes(self):
        state = self.failsafes.status()
        if state == self._failsafe_state:
            return
        self._failsafe_state = state
        if state == 'set':
            self._event('info', f'failsafes set, read back: {self.failsafes.summary()}')
        elif state.startswith('failed'):
            self._event('error', f'failsafe parameters: {state} (the vehicle will not be '
                        'armed)' if self.config.require_failsafes else
                        f'failsafe parameters: {state}')

    def _send_parameters(self, now):
        send = self.connection.mav
        for action in self.failsafes.due(now):
            name = action[1].encode('ascii')
            if action[0] == 'read':
                send.param_request_read_send(self.sysid, self.compid, name, -1)
            else:
                _, _, value, param_type = action
                send.param_set_send(self.sysid, self.compid, name,
                                    mav.encode_param(self.autopilot, value, param_type),
                                    param_type)
        self._check_failsafes()

    def restore_plan(self):
        """What :meth:`restore` would set back: ``[(name, original, type), ...]``."""
        return self.failsafes.restore_plan()

    def send_restore(self):
        """PARAM_SET every failsafe parameter the bridge changed back to its original value
        (the caller checks the vehicle is on the ground and waits for the read-back)."""
        if self.connection is None:
            return []
        plan = self.restore_plan()
        for name, value, param_type in plan:
            self.restoring[name] = value
            self.connection.mav.param_set_send(
                self.sysid, self.compid, name.encode('ascii'),
                mav.encode_param(self.autopilot, value, param_type), param_type)
        return plan

    def _send_origin(self, now):
        """SET_GPS_GLOBAL_ORIGIN (no ACK; lost while the EKF starts) and ask for it back."""
        if not (self.external_nav and self.config.origin is not None and self.connected) or \
                self.origin_confirmed or self.origin_mismatch or now < self._next_origin:
            return
        self._next_origin = now + self.config.origin_retry
        self.origin_attempts += 1
        lat, lon, alt = self.config.origin
        mav_link = self.connection.mav
        mav_link.set_gps_global_origin_send(self.sysid, lat, lon, alt, 0)
        mav_link.command_long_send(self.sysid, self.compid, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                   mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0, 0, 0)
        if self.origin_attempts % 10 == 0:
            self._event('warn', f'EKF origin: no GPS_GLOBAL_ORIGIN after '
                        f'{self.origin_attempts} attempts (is the EKF using external nav?)')

    def _poll_prearm(self, now):
        """While the pre-arm checks fail, ask the vehicle why (MAV_CMD_RUN_PREARM_CHECKS: the
        answer is a "PreArm:" STATUSTEXT; PX4 does not support it)."""
        if self.prearm is not False or self.armed or now < self._next_prearm_poll:
            return
        self._next_prearm_poll = now + self.config.prearm_poll
        if self.autopilot == mav.AUTOPILOT_ARDUPILOT:
            self.connection.mav.command_long_send(self.sysid, self.compid,
                                                  mavlink.MAV_CMD_RUN_PREARM_CHECKS, 0,
                                                  0, 0, 0, 0, 0, 0, 0)

    def _px4_hold_after_landing(self, now):
        """PX4 keeps OFFBOARD as its mode after disarming, and will not arm in it: put a
        landed vehicle in AUTO.LOITER (Hold)."""
        if not (self.autopilot == mav.AUTOPILOT_PX4 and self.connected and not self.armed
                and self.mode == 'OFFBOARD'
                and self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
                and now >= self._next_hold_mode
                and mavlink.MAV_CMD_DO_SET_MODE not in self.pending):
            return
        self._next_hold_mode = now + 3.0
        self._event('info', 'landed in OFFBOARD: switching to AUTO.LOITER so that it arms '
                    'again')
        self.command(mavlink.MAV_CMD_DO_SET_MODE, mav.set_mode_params(self.autopilot, 'LOITER'),
                     now, lambda result: self._event(
                         'info' if result.success else 'warn', f'AUTO.LOITER after landing: '
                         f'{result.message}'))

    def request_offboard_after_takeoff(self, prestream):
        """PX4 on the ground: enter OFFBOARD once its own takeoff is over.

        It will not take off in OFFBOARD, and a landed vehicle left in OFFBOARD will not arm.
        Cancelled by a landing, a disarm, a link loss or any other mode in the air (a
        failsafe: never left automatically).

        Parameters
        ----------
        prestream : float
            Seconds of brake setpoints streamed before OFFBOARD is asked for, s.
        """
        self.offboard_after_takeoff = True
        self._offboard_prestream = float(prestream)
        self._offboard_at = None
        self._offboard_armed = False

    def _cancel_offboard_after_takeoff(self, why=None):
        if why is not None:
            self._event('warn', f'OFFBOARD after takeoff cancelled: {why}')
        self.offboard_after_takeoff = False
        self._offboard_at = None
        self.prestream_until = -math.inf

    def _px4_offboard_after_takeoff(self, now):
        if not self.offboard_after_takeoff:
            return
        if self.mode == 'OFFBOARD':
            self._cancel_offboard_after_takeoff()       # done
            return
        if not self.connected:
            self._cancel_offboard_after_takeoff('link lost')
            return
        if self.armed:
            self._offboard_armed = True
        elif self._offboard_armed:
            self._cancel_offboard_after_takeoff('disarmed')
            return
        if self.in_air and self.mode not in ('TAKEOFF', 'LOITER'):
            self._cancel_offboard_after_takeoff(f'vehicle is in {self.mode}')
            return
        if not (self.armed and self.takeoff_done and self.mode == 'LOITER') or \
                mavlink.MAV_CMD_DO_SET_MODE in self.pending:
            return
        if self._offboard_at is None:
            # PX4 enters OFFBOARD only with a setpoint stream already running
            self._offboard_at = now + self._offboard_prestream
            self.prestream_until = self._offboard_at + self.config.command_timeout
            self._event('info', 'takeoff over: entering OFFBOARD as asked on the ground')
        elif now >= self._offboard_at:
            self._offboard_at = math.inf                # one attempt

            def done(result):
                self._event('info' if result.success else 'warn',
                            f'OFFBOARD after takeoff: {result.message}')
                if not result.success:
                    self._cancel_offboard_after_takeoff()

            self.command(mavlink.MAV_CMD_DO_SET_MODE,
                         mav.set_mode_params(self.autopilot, 'OFFBOARD'), now, done)

    def _update_takeoff(self, now):
        """The autopilot's takeoff is over once in the air, out of the autopilot's takeoff, and
        the vertical speed has stayed below ``takeoff_settle_speed`` for
        ``takeoff_settle_time`` (ArduCopter says IN_AIR when its climb target arrives, before
        the vehicle does)."""
        flying = (self.connected and self.in_air
                  and not (self.autopilot == mav.AUTOPILOT_PX4 and self.mode == 'TAKEOFF'))
        if not flying:
            self.takeoff_done = False
            self._settled_since = None
            return
        if self.takeoff_done:
            return
        t = self.telemetry
        fresh = t.stamp is not None and now - t.stamp < 1.0
        if fresh and abs(float(t.velocity[2])) < self.config.takeoff_settle_speed:
            if self._settled_since is None:
                self._settled_since = now
        else:
            self._settled_since = None
        if self._settled_since is not None and \
                now - self._settled_since >= self.config.takeoff_settle_time:
            self.takeoff_done = True
            height = ''
            if t.position is not None and self.home_position is not None:
                height = f' at {float(t.position[2] - self.home_position[2]):.2f} m'
                if self.takeoff_height is not None:
                    height += f' (asked {self.takeoff_height:g} m)'
            self._event('info', f'takeoff complete{height}: setpoints are forwarded in '
                        f'{self.setpoint_mode_name or "the setpoint mode"}')

    def offer_pose(self, position_enu, now, stamp_usec, attitude=None, velocity_enu=None):
        """Forward one external position (VISION_POSITION_ESTIMATE, or ODOMETRY with a
        velocity) if this vehicle takes one and the rate allows.

        Parameters
        ----------
        position_enu : sequence of 3 floats
            m, world ENU (finite).
        now : float
            s (monotonic).
        stamp_usec : int
            The measurement's time, us (its ROS stamp); the rate limit is on these.
        attitude : tuple of 3 floats or None
            Roll, pitch, yaw of the FLU body in ENU, rad, when the source measures it; None:
            the vehicle's own attitude from ATTITUDE is sent (UWB measures none, so the yaw
            must come from the compass, EK3_SRC1_YAW 1).
        velocity_enu : sequence of 3 floats or None
            World ENU velocity, m/s: sent as ODOMETRY.

        Returns
        -------
        bool
            True when it went out.
        """
        if not self.external_nav:
            return False
        if self.connection is None or not self.connected:
            self.counts['poses_dropped'] += 1
            return False
        stamp_usec = int(stamp_usec)
        interval = 1e6 / self.config.external_nav_rate
        last = self._last_pose_usec
        # strictly: EKF3 drops a sample closer than 20 ms to the last, even by 1 us
        if last is not None and 0 <= stamp_usec - last < interval:
            self.counts['poses_skipped'] += 1
            return False
        if attitude is None:
            raw = self.telemetry.attitude
            if raw is None:
                self.counts['poses_dropped'] += 1
                self._report('pose_attitude', 'warn', 'positions held back: no ATTITUDE from '
                             'the vehicle yet (sent with each position)', now)
                return False
            attitude = raw
        roll, pitch, yaw = enu_euler_to_ned(*attitude)
        x, y, z = (float(v) for v in enu_to_ned(position_enu))
        noise = self.config.external_nav_noise
        covariance = [NAN] * 21
        if noise > 0.0:
            covariance = [0.0] * 21
            for index in (0, 6, 11):                 # x, y, z variances (upper triangle)
                covariance[index] = noise * noise
            for index in (15, 18, 20):               # roll, pitch, yaw: not measured
                covariance[index] = 1.0
        link = self.connection.mav
        if velocity_enu is None:
            link.vision_position_estimate_send(stamp_usec, x, y, z, roll, pitch, yaw,
                                               covariance)
        else:
            # ODOMETRY: the velocity in the body frame of the attitude sent with it
            body = rotation_from_euler(roll, pitch, yaw).T @ enu_to_ned(velocity_enu)
            qx, qy, qz, qw = quaternion_from_euler(roll, pitch, yaw)
            link.odometry_send(stamp_usec, mav.ODOMETRY_FRAME, mav.ODOMETRY_CHILD_FRAME,
                               x, y, z, [qw, qx, qy, qz], *(float(v) for v in body),
                               NAN, NAN, NAN, covariance, [NAN] * 21, 0,
                               mavlink.MAV_ESTIMATOR_TYPE_VISION, 0)
        self._last_pose_usec = stamp_usec
        self.last_pose_time = now
        self.counts['poses_forwarded'] += 1
        return True

    def reject_pose(self, why, now):
        """Count and report a position that must not be forwarded.

        Parameters
        ----------
        why : str
            Why the position was refused.
        now : float
            Current time, s.
        """
        self.counts['poses_rejected'] += 1
        self._report('pose_rejected', 'warn', f'position not forwarded '
                     f'({self.counts["poses_rejected"]} so far): {why}', now)

    def command(self, command, params, now, on_done, timeout=None):
        """Send a COMMAND_LONG and call ``on_done(CommandResult)`` when it ends.

        Parameters
        ----------
        command : int
            ``MAV_CMD`` value; one of each may wait for its ACK at a time.
        params : sequence of float
            Up to seven parameters.
        now : float
            Current time, s.
        on_done : callable
            Called with a :class:`CommandResult` when the command ends.
        timeout : float, optional
            Time to wait for the ACK, s; None or 0: ``command_timeout`` of the config.

        Returns
        -------
        str or None
            Why it was not sent (then ``on_done`` is not called), or None.
        """
        refusal = self.refuse_command(now)
        if refusal is not None:
            return refusal
        if command in self.pending:
            return f'a {mav.command_name(command)} is already waiting for its COMMAND_ACK'
        timeout = self.config.command_timeout if not timeout else float(timeout)
        pending = PendingCommand(command, params, now, timeout, self.config.command_retries,
                                 on_done)
        self.pending[pending.command] = pending
        self._send_command(pending, now)
        return None

    def _send_command(self, pending, now):
        self.connection.mav.command_long_send(self.sysid, self.compid, pending.command,
                                              pending.confirmation, *pending.params)
        pending.confirmation = min(pending.confirmation + 1, 255)
        pending.next_send = now + pending.interval

    def offer_setpoint(self, acceleration_enu, now):
        """A controller setpoint (finite ENU kinematic acceleration, m/s^2): sent if accepted.

        Parameters
        ----------
        acceleration_enu : array_like, shape (3,)
            Kinematic acceleration, m/s^2, world ENU; sent as local NED.
        now : float
            Current time, s.

        Returns
        -------
        bool
            True when it went out.
        """
        acceleration = enu_to_ned(acceleration_enu)
        if not self.stream.offer(acceleration, now, self.accepting):
            self.counts['setpoints_dropped'] += 1
            return False
        return self._send_acceleration(acceleration, now)

    def reject_setpoint(self, why, now):
        """Count and report a setpoint that must not be sent.

        Parameters
        ----------
        why : str
            Why the setpoint was refused.
        now : float
            Current time, s.
        """
        self.counts['setpoints_rejected'] += 1
        self._report('rejected', 'warn', f'setpoint rejected, not sent '
                     f'({self.counts["setpoints_rejected"]} so far): {why}', now)

    def _time_boot_ms(self, now):
        return int((now - (self._start or now)) * 1000.0) & 0xFFFFFFFF

    def target_yaw(self, now):
        """The yaw of the next target, rad, NED (from north, clockwise), or None.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        if self.heading is None:
            self._report('heading', 'warn', 'no ATTITUDE from the vehicle yet: setpoints '
                         'leave the heading to the autopilot', now)
            return None
        if self._yaw_ned[0] != self.heading:            # once per new heading
            self._yaw_ned = (self.heading, yaw_enu_to_ned(self.heading))
        return self._yaw_ned[1]

    def _send_target(self, now, mask, velocity, acceleration):
        """One SET_POSITION_TARGET_LOCAL_NED on the held heading; False when not sent."""
        if self.connection is None:         # the link went away: nothing to send it on
            return False
        yaw = self.target_yaw(now)
        if yaw is None:
            mask, yaw = mask | mav.MASK_YAW, 0.0
        send_plain(self.connection, mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, (
            self._time_boot_ms(now), self.sysid, self.compid, mavlink.MAV_FRAME_LOCAL_NED,
            mask, 0.0, 0.0, 0.0, *velocity, *acceleration, yaw, 0.0))
        self.stream.sent(now)
        self.counts['setpoints_sent'] += 1
        return True

    def _send_acceleration(self, acceleration, now):
        acceleration = [float(a) for a in acceleration]
        if self.autopilot == mav.AUTOPILOT_PX4 and self.config.px4_setpoints == 'velocity':
            velocity = self._px4_velocity_target(np.array(acceleration), now)
            return self._send_target(now, VELOCITY_ACCELERATION_YAW,
                                     [float(v) for v in velocity], acceleration)
        return self._send_target(now, mav.ACCELERATION_YAW, (0.0, 0.0, 0.0), acceleration)

    def _px4_velocity_target(self, acceleration, now):
        """The velocity target (NED, m/s) that goes to PX4 with ``acceleration`` (NED).

        ArduCopter's GUIDED rule: the accelerations are integrated into a velocity target
        (each acting until the next one, zero-order hold), so that PX4's velocity loop closes
        around them (drag, a hover thrust that is off) instead of tilting open loop. The
        integral starts from the vehicle's own velocity (LOCAL_POSITION_NED) and stays within
        ``px4_velocity_leash`` of it per axis (a vehicle that cannot follow does not wind it
        up); it restarts after a brake or when the vehicle stops accepting setpoints.
        """
        t = self.telemetry
        measured = None
        if t.velocity is not None and t.stamp is not None and now - t.stamp < 1.0:
            measured = enu_to_ned(t.velocity)
        if self._velocity_target is None:
            target = np.zeros(3) if measured is None else np.array(measured, dtype=float)
        else:
            dt = min(max(now - self._velocity_time, 0.0), self.config.setpoint_timeout)
            target = self._velocity_target + self._velocity_acceleration * dt
            if measured is not None:
                leash = self.config.px4_velocity_leash
                target = np.clip(target, measured - leash, measured + leash)
        self._velocity_target = target
        self._velocity_time = now
        self._velocity_acceleration = acceleration
        return target

    def _reset_velocity_target(self):
        self._velocity_target = None
        self._velocity_time = None
        self._velocity_acceleration = None

    def _send_brake(self, now):
        self._reset_velocity_target()
        sent = self._send_target(now, mav.VELOCITY_YAW, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.counts['brakes_sent'] += int(sent)
        return sent

    def send_brake(self, now):
        """Send the brake (a zero velocity on the held heading) now; False when not sent.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        return self._send_brake(now)

    # --- time -----------------------------------------------------------------------------
    def tick(self, now):
        """Heartbeat, link loss, command retries and timeouts, the setpoint stream.

        Parameters
        ----------
        now : float
            Current time, s.
        """
        self._check_opening(now)
        if self.connected and self.heartbeat_age(now) > self.config.link_timeout:
            self._lose_link()
            self._event('error', f'link lost: no heartbeat for {self.heartbeat_age(now):.1f} s')
            if not self.url.datagram and self.connection is not None:
                self._drop_connection(now, 're-opening after the link loss')
        self._expire_commands(now)
        if self.connection is None:
            if not self.url.datagram:
                self._open_in_thread(now)
            return
        if now >= self._next_heartbeat:
            self.connection.mav.heartbeat_send(mavlink.MAV_TYPE_GCS,
                                               mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                               mavlink.MAV_STATE_ACTIVE)
            self._next_heartbeat = max(self._next_heartbeat + self.config.heartbeat_period,
                                       now)
        if self.connected:
            self._send_parameters(now)
            self._send_origin(now)
            self._poll_prearm(now)
            self._px4_hold_after_landing(now)
        self._update_takeoff(now)
        self._px4_offboard_after_takeoff(now)
        was_holding = self.stream.holding
        action = self.stream.due(now, self.accepting, self.stream_required(now))
        if action is not None:
            kind, acceleration = action
            if kind == ACCELERATION:
                self._send_acceleration(acceleration, now)
            else:
                self._send_brake(now)
        if self.stream.holding and not was_holding:
            self._event('warn', f'no setpoint for {self.config.setpoint_timeout:g} s: sent a '
                        'zero-velocity hold')
        elif was_holding and not self.stream.holding and self.accepting:
            self._event('info', 'setpoints resumed')
        accepting = self.accepting
        if not accepting:
            self._reset_velocity_target()
        if accepting and not self._was_accepting and self.heading is not None:
            source = 'configured' if self.fixed_yaw is not None else 'from ATTITUDE'
            self._event('info', f'accepting setpoints: heading held at '
                        f'{math.degrees(self.heading):.1f} deg ENU ({source})')
        self._was_accepting = accepting

    def _expire_commands(self, now):
        for command, pending in list(self.pending.items()):
            if now >= pending.deadline:
                del self.pending[command]
                pending.on_done(CommandResult(False, None, f'{pending.name}: no COMMAND_ACK '
                                              f'within {pending.timeout:g} s'))
            elif not pending.in_progress and now >= pending.next_send \
                    and self.connection is not None:
                self._send_command(pending, now)
