"""One vehicle's MAVLink link on the ground-station side (pymavlink, no rclpy).

A :class:`VehicleLink` owns one pymavlink connection to one vehicle (system id ``sysid``,
autopilot component ``compid``) and speaks as the ground station (``own_sysid`` /
``own_compid``). It never blocks: the owner calls :meth:`VehicleLink.poll` when the connection
is readable and :meth:`VehicleLink.tick` often (the bridge node does both from one timer).

- State from the link: the vehicle's HEARTBEAT (autopilot, mode, armed), EXTENDED_SYS_STATE
  (landed state), EKF_STATUS_REPORT and GPS_RAW_INT (ready to take off: both must say so; one
  not reported within ``readiness_grace`` of the connection makes readiness unknown),
  HOME_POSITION; ``connected`` while a heartbeat arrived within ``link_timeout``; link loss
  and restoration are reported as events. Stream links (TCP, serial) are re-opened after a loss
  or a failed read (``connected`` is false from then on); UDP needs nothing (the bridge's
  heartbeats reach the vehicle again when it is back).
- Telemetry: LOCAL_POSITION_NED and ATTITUDE, converted to ENU/FLU; on every (re)connection
  the link asks for them at ``telemetry_rate`` and for EXTENDED_SYS_STATE, EKF_STATUS_REPORT
  and GPS_RAW_INT at ``state_rate`` (MAV_CMD_SET_MESSAGE_INTERVAL).
- Commands: COMMAND_LONG resent with ``confirmation`` + 1 until a COMMAND_ACK from the vehicle
  arrives or ``timeout`` passes; the result goes to a callback.
- Setpoints: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED, acceleration and yaw
  (type_mask 0x083F), converted ENU -> NED; the stream rule of :mod:`mavlink_bridge.stream`
  (forward while accepting, floor rate, brake = zero velocity and yaw, type_mask 0x09C7, on
  silence). The yaw is a fixed heading: the configured one, else the vehicle's own from
  ATTITUDE, followed while it does not accept setpoints and frozen from the moment it does
  (on ArduPilot an ignored yaw hands the heading to WP_YAW_BEHAVIOR, which turns the nose to
  the direction of travel).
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
from formation_core.ned import (enu_euler_to_ned, enu_to_ned, frd_rates_to_flu,
                                ned_euler_to_enu, ned_to_enu, wrap_angle)
import numpy as np

from mavlink_bridge.stream import ACCELERATION, SetpointStream

#: Duplicate-sysid detection: this many sequence regressions within the window, s.
DUPLICATE_REGRESSIONS = 3
DUPLICATE_WINDOW = 5.0
#: Report bad data at most this often, s.
REPORT_INTERVAL = 5.0
NAN = float('nan')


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


@dataclass(frozen=True)
class CommandResult:
    """How a command ended: ``success``, the ``MAV_RESULT`` (None without an ACK), text."""

    success: bool
    result: int
    message: str


class PendingCommand:
    """A COMMAND_LONG waiting for its COMMAND_ACK."""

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
        return mav.command_name(self.command)


@dataclass
class Telemetry:
    """The vehicle's latest telemetry, world ENU / FLU."""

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
    """

    def __init__(self, name, url, sysid, config=LinkConfig(), compid=1, yaw=None):
        if not 1 <= int(sysid) <= 255:
            raise ValueError(f'{name}: sysid must be in 1..255, got {sysid}')
        if yaw is not None and not math.isfinite(yaw):
            raise ValueError(f'{name}: yaw must be finite, got {yaw}')
        self.name = name
        self.url = mav.parse_url(url)
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.config = config
        self.connection = None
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
        self.ekf_flags = None
        self.gps_fix = None
        self.home_amsl = None
        # the heading held in setpoints (ENU, rad): configured, or the vehicle's own
        self.fixed_yaw = None if yaw is None else float(wrap_angle(yaw))
        self.heading = self.fixed_yaw
        self._was_accepting = False
        self.prestream_until = -math.inf
        # counters
        self.counts = {'received': 0, 'bad_data': 0, 'bad_signature': 0, 'setpoints_sent': 0,
                       'brakes_sent': 0, 'setpoints_dropped': 0, 'setpoints_rejected': 0,
                       'echoes': 0}
        self._reported = {}
        self._next_heartbeat = -math.inf
        self._last_seq = {}
        self._regressions = deque()
        self.duplicate = False
        self._unexpected = set()
        self._start = None

    # --- configuration and connection ----------------------------------------------------
    def configure(self, config):
        """Take new settings (timeouts, rates); ids, URL and key stay as they are."""
        config = replace(config, own_sysid=self.config.own_sysid,
                         own_compid=self.config.own_compid, signing_key=self.config.signing_key)
        self.config = config
        self.stream.configure(config.setpoint_timeout, config.min_setpoint_rate,
                              config.tick_period)

    def open(self, now):
        """Open the connection: UDP at once (errors raise), TCP/serial from a thread."""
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
        return self.connected and self.mode == self.setpoint_mode_name

    @property
    def in_air(self):
        return self.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR

    @property
    def accepting(self):
        """Connected, armed, in the setpoint mode and in the air."""
        return self.connected and self.armed and self.setpoint_mode and self.in_air

    def stream_required(self, now):
        """PX4 needs a setpoint stream in OFFBOARD and before switching to it."""
        return (self.connected and self.autopilot == mav.AUTOPILOT_PX4
                and (self.mode == 'OFFBOARD' or now < self.prestream_until))

    def _readiness(self):
        """(what the reports say is wrong, the readiness messages not received)."""
        problems, missing = [], []
        if self.ekf_flags is None:
            missing.append('EKF_STATUS_REPORT')
        elif not mav.ekf_ready(self.ekf_flags):
            problems.append(f'EKF flags 0x{self.ekf_flags:04x} (need 0x08 and 0x10 set, '
                            '0x80 clear)')
        if self.gps_fix is None:
            missing.append('GPS_RAW_INT')
        elif self.gps_fix < mav.GPS_FIX_REQUIRED:
            problems.append(f'GPS fix type {self.gps_fix} (need >= 3)')
        return problems, missing

    def _in_grace(self, now):
        return (self.connected_since is None
                or now - self.connected_since < self.config.readiness_grace)

    def ready(self, now):
        """Ready to take off per EKF_STATUS_REPORT and GPS_RAW_INT (MAVLINK_NOTES).

        Returns
        -------
        bool or None
            True: both received and both say ready. False: one says not ready, or one has
            not arrived yet within ``readiness_grace`` of the connection. None: the grace
            period is over and one of them never arrived (readiness unknown).
        """
        problems, missing = self._readiness()
        if problems:
            return False
        if missing:
            return False if self._in_grace(now) else None
        return True

    def readiness_text(self, now):
        """Why the vehicle is not (known to be) ready, for messages."""
        problems, missing = self._readiness()
        if missing:
            when = ('yet' if self._in_grace(now) else
                    f'within {self.config.readiness_grace:g} s of connecting')
            problems.append(f'no {" or ".join(missing)} from the vehicle {when}')
        return ', '.join(problems) or 'ready'

    def heartbeat_age(self, now):
        return math.inf if self.last_heartbeat is None else now - self.last_heartbeat

    def refuse_command(self, now):
        """Why no command can be sent now, or None."""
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
        """Read and handle everything waiting on the connection (never blocks)."""
        self._check_opening(now)
        if self.connection is None:
            return
        try:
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
            self.ekf_flags = None           # what a vehicle reported before a loss is stale
            self.gps_fix = None
            self._event('info', f'link up: {mav.autopilot_name(msg.autopilot)} {mode} '
                        f'{"armed" if armed else "disarmed"} (sysid {self.sysid})')
            self._request_telemetry()
        elif mode != self.mode or armed != self.armed:
            self._event('info', f'{mode} {"armed" if armed else "disarmed"}')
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
        self.home_amsl = msg.altitude / 1000.0

    def _on_statustext(self, msg, now):
        text = msg.text if isinstance(msg.text, str) else msg.text.decode('ascii', 'replace')
        level = 'warn' if msg.severity <= mavlink.MAV_SEVERITY_WARNING else 'info'
        self._event(level, f'vehicle says: {text}')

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
    }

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
        # readiness to take off needs both, whatever the vehicle streams by itself
        readiness = 1e6 / self.config.state_rate if self.config.state_rate > 0.0 else 1e6
        streams += [(mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, readiness),
                    (mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, readiness)]
        send = self.connection.mav.command_long_send
        for message_id, interval in streams:
            send(self.sysid, self.compid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                 message_id, interval, 0, 0, 0, 0, 0)
        send(self.sysid, self.compid, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
             mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)

    def command(self, command, params, now, on_done, timeout=None):
        """Send a COMMAND_LONG and call ``on_done(CommandResult)`` when it ends.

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
        """Count and report a setpoint that must not be sent."""
        self.counts['setpoints_rejected'] += 1
        self._report('rejected', 'warn', f'setpoint rejected, not sent '
                     f'({self.counts["setpoints_rejected"]} so far): {why}', now)

    def _time_boot_ms(self, now):
        return int((now - (self._start or now)) * 1000.0) & 0xFFFFFFFF

    def target_yaw(self, now):
        """The yaw of the next target, rad, NED (from north, clockwise), or None."""
        if self.heading is None:
            self._report('heading', 'warn', 'no ATTITUDE from the vehicle yet: setpoints '
                         'leave the heading to the autopilot', now)
            return None
        return float(enu_euler_to_ned(0.0, 0.0, self.heading)[2])

    def _send_target(self, now, mask, velocity, acceleration):
        """One SET_POSITION_TARGET_LOCAL_NED on the held heading; False when not sent."""
        if self.connection is None:         # the link went away: nothing to send it on
            return False
        yaw = self.target_yaw(now)
        if yaw is None:
            mask, yaw = mask | mav.MASK_YAW, 0.0
        self.connection.mav.set_position_target_local_ned_send(
            self._time_boot_ms(now), self.sysid, self.compid, mavlink.MAV_FRAME_LOCAL_NED,
            mask, 0.0, 0.0, 0.0, *velocity, *acceleration, yaw, 0.0)
        self.stream.sent(now)
        self.counts['setpoints_sent'] += 1
        return True

    def _send_acceleration(self, acceleration, now):
        return self._send_target(now, mav.ACCELERATION_YAW, (0.0, 0.0, 0.0),
                                 [float(a) for a in acceleration])

    def _send_brake(self, now):
        sent = self._send_target(now, mav.VELOCITY_YAW, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.counts['brakes_sent'] += int(sent)
        return sent

    # --- time -----------------------------------------------------------------------------
    def tick(self, now):
        """Heartbeat, link loss, command retries and timeouts, the setpoint stream."""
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
