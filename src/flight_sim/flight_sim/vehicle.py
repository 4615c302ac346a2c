"""One simulated vehicle on the wire: a pymavlink endpoint that speaks like an autopilot.

:class:`SimVehicle` reads what arrives on its connection (commands, mode changes, setpoints,
message-interval requests, external positions, the EKF origin, the parameter protocol, the
ground station's heartbeat), hands it to its :class:`~flight_sim.autopilot.Autopilot`, answers
with ``COMMAND_ACK`` / ``PARAM_VALUE``, and streams telemetry at the configured intervals:
``HEARTBEAT`` (1 Hz), ``LOCAL_POSITION_NED`` (indoors: once external positions are fused) and
``ATTITUDE`` (telemetry rate), ``EXTENDED_SYS_STATE`` (2 Hz and on every change of
``landed_state``), ``SYS_STATUS`` (prearm bit, battery) and ``BATTERY_STATUS`` (1 Hz),
``EKF_STATUS_REPORT`` (ArduPilot) and ``GPS_RAW_INT``, ``POSITION_TARGET_LOCAL_NED`` (the last
accepted setpoint, while flying on setpoints), ``HOME_POSITION`` (once home is known),
``GPS_GLOBAL_ORIGIN`` (when set, and on request) and ``STATUSTEXT``. Anything else, malformed
bytes and messages addressed to another system are counted and ignored. With a signing key,
unsigned or wrongly signed messages are rejected (and counted) and everything sent is signed.

Local frame: ``LOCAL_POSITION_NED`` is the world frame in NED (its origin is the world origin),
so the bridge's ENU telemetry is directly comparable with UWB and ground truth.
"""

import math

from formation_core import mavlink as mav
from formation_core.mavlink import mavlink
from formation_core.mavlink_frames import DatagramReader, send_plain
from formation_core.ned import enu_euler_to_ned, enu_to_ned, quaternion_from_euler, \
    yaw_ned_to_enu

#: Reference point of the simulated GPS (PX4 SITL's default home), deg.
REFERENCE_LAT, REFERENCE_LON = 47.397742, 8.545594
_EARTH_RADIUS = 6378137.0
#: Every message id of the dialect (the others are pymavlink's UNKNOWN_<id>: ignored).
_KNOWN = frozenset(mavlink.mavlink_map)


class SimVehicle:
    """A simulated autopilot on its own MAVLink connection.

    Parameters
    ----------
    name : str
        Drone name (for messages).
    url : str
        Connection URL of the vehicle side, e.g. ``udpin:127.0.0.1:14600``.
    sysid, compid : int
        The vehicle's MAVLink system and component id.
    autopilot : flight_sim.autopilot.Autopilot
    now : float
        Start time, s.
    telemetry_rate : float
        Default rate of ``LOCAL_POSITION_NED`` and ``ATTITUDE``, Hz.
    signing_key : bytes or None
        32-byte MAVLink 2 signing key: enforce signing when given.
    on_setpoint : callable or None
        ``on_setpoint(vehicle, msg, now, accepted)`` for every SET_POSITION_TARGET_LOCAL_NED
        addressed to this vehicle (benchmarks time the link with it).
    """

    def __init__(self, name, url, sysid, autopilot, now, compid=1, telemetry_rate=10.0,
                 signing_key=None, on_setpoint=None):
        if not 1 <= int(sysid) <= 255:
            raise ValueError(f'{name}: sysid must be in 1..255, got {sysid}')
        if not telemetry_rate > 0.0:
            raise ValueError(f'{name}: telemetry_rate must be > 0, got {telemetry_rate}')
        self.name = name
        self.url = url
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.autopilot = autopilot
        self.start = float(now)
        self.on_setpoint = on_setpoint
        try:
            self.connection = mav.open_connection(url, self.sysid, self.compid)
        except OSError as error:
            raise ValueError(f'{name}: cannot open {url}: {error}') from None
        self.signing = signing_key is not None
        if self.signing:
            self.connection.setup_signing(bytes(signing_key), sign_outgoing=True,
                                          allow_unsigned_callback=None)
        # UDP: datagrams walked by their frames' headers (formation_core.mavlink_frames); the
        # ids the dialect does not know (pymavlink's UNKNOWN_<id>) skipped, counted as ignored
        self.datagram = mav.parse_url(url).datagram
        self._reader = DatagramReader(_KNOWN) if self.datagram else None
        telemetry = 1.0 / telemetry_rate
        self.defaults = {
            mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: telemetry,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: telemetry,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 0.5,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
            mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 0.25,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
            mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
            mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
            mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: None,     # on request and when set
        }
        if autopilot.kind == mav.AUTOPILOT_ARDUPILOT:
            self.defaults[mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT] = 0.5
        self.intervals = dict(self.defaults)
        self.next_due = {msgid: now for msgid in self.intervals}
        #: the earliest next_due of a streamed message: before it, only events are sent (at
        #: 50 Hz physics and 10 Hz telemetry, four steps in five)
        self.earliest_due = now
        self.sent_landed_state = None
        self.counts = {'received': 0, 'bad_data': 0, 'bad_signature': 0, 'ignored': 0,
                       'commands': 0, 'setpoints': 0, 'setpoints_accepted': 0,
                       'external_positions': 0, 'origins': 0, 'param_sets': 0,
                       'param_reads': 0}
        self.last_gcs_heartbeat = None
        self.last_external_position = None      # (time, NED position, usec) of the last one
        self._pending_request = None
        self._pending_params = []

    # --- plumbing -----------------------------------------------------------------------
    @property
    def fileno(self):
        """File descriptor to wait on (None when the transport has none)."""
        return getattr(self.connection, 'fd', None)

    def close(self):
        """Close the vehicle's MAVLink connection."""
        self.connection.close()

    def boot_ms(self, now):
        """Milliseconds since the vehicle booted at ``now``, wrapped to 32 bits
        (``time_boot_ms``).

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        return int(max(0.0, now - self.start) * 1000.0) & 0xFFFFFFFF

    # --- receiving ----------------------------------------------------------------------
    def receive(self, now, position, velocity, limit=64):
        """Handle everything waiting on the connection (up to ``limit`` datagrams or reads).

        Parameters
        ----------
        now : float
            s.
        position, velocity : numpy.ndarray, shape (3,)
            The vehicle's state, world ENU.
        limit : int, optional
            Most datagrams (stream: reads) taken.
        """
        reader = self._reader
        if reader is None:
            messages = mav.read_messages(self.connection, limit)
        else:
            skipped = reader.skipped
            messages = reader.read(self.connection, limit)
            if reader.skipped != skipped:
                self.counts['received'] += reader.skipped - skipped
                self.counts['ignored'] += reader.skipped - skipped
        for msg in messages:
            self.counts['received'] += 1
            kind = msg.get_type()
            if kind == 'BAD_DATA':
                reason = str(getattr(msg, 'reason', ''))
                self.counts['bad_signature' if 'signature' in reason else 'bad_data'] += 1
                continue
            handler = self._handlers.get(kind)
            if handler is None:
                self.counts['ignored'] += 1
                continue
            handler(self, msg, now, position, velocity)

    def _addressed(self, msg, broadcast=True):
        system = msg.target_system
        component = msg.target_component
        return ((system == self.sysid or (broadcast and system == 0))
                and component in (0, self.compid))

    def _on_heartbeat(self, msg, now, position, velocity):
        if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            self.last_gcs_heartbeat = now
            self.autopilot.gcs_heartbeat(now, msg.get_srcSystem())

    def _on_command_long(self, msg, now, position, velocity):
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                  msg.param7]
        self._command(msg, params, now, position, velocity)

    def _on_command_int(self, msg, now, position, velocity):
        params = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                  msg.z]
        self._command(msg, params, now, position, velocity)

    def _command(self, msg, params, now, position, velocity):
        if not self._addressed(msg):
            self.counts['ignored'] += 1
            return
        self.counts['commands'] += 1
        command = msg.command
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(params[0], params[1], now)
        elif command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            result = self._request_message(params[0], now, position, velocity)
        else:
            result = self.autopilot.command(command, params, now, position, velocity)
        self.connection.mav.command_ack_send(command, result, 0, 0, msg.get_srcSystem(),
                                             msg.get_srcComponent())

    def _on_set_mode(self, msg, now, position, velocity):
        if msg.target_system != self.sysid:
            self.counts['ignored'] += 1
            return
        custom = int(msg.custom_mode)
        if self.autopilot.kind == mav.AUTOPILOT_PX4:
            params = (msg.base_mode, (custom >> 16) & 0xFF, (custom >> 24) & 0xFF)
        else:
            params = (msg.base_mode, custom, 0)
        name = mav.mode_from_set_mode(self.autopilot.kind, *params)
        result = self.autopilot.set_mode(name, now, position, velocity)
        # ArduPilot acknowledges SET_MODE with the message id as the command
        self.connection.mav.command_ack_send(mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                             msg.get_srcSystem(), msg.get_srcComponent())

    def _on_set_position_target(self, msg, now, position, velocity):
        if not self._addressed(msg, broadcast=False):
            self.counts['ignored'] += 1
            return
        self.counts['setpoints'] += 1
        accepted = self.autopilot.setpoint(msg, now, position, velocity)
        self.counts['setpoints_accepted'] += int(accepted)
        if self.on_setpoint is not None:
            self.on_setpoint(self, msg, now, accepted)

    def _external_position(self, now, usec, ned, with_velocity):
        self.counts['external_positions'] += 1
        if not all(math.isfinite(v) for v in ned):
            self.counts['ignored'] += 1
            return
        if self.autopilot.external_position(now, usec, with_velocity):
            self.last_external_position = (now, tuple(float(v) for v in ned), int(usec))

    def _on_vision_position(self, msg, now, position, velocity):
        # no target system in the message: a vehicle takes what its link carries
        self._external_position(now, msg.usec, (msg.x, msg.y, msg.z), False)

    def _on_odometry(self, msg, now, position, velocity):
        frames = ((mav.ODOMETRY_FRAME,) if self.autopilot.kind == mav.AUTOPILOT_ARDUPILOT
                  else (mav.ODOMETRY_FRAME, mavlink.MAV_FRAME_LOCAL_NED))
        if msg.frame_id not in frames or msg.child_frame_id != mav.ODOMETRY_CHILD_FRAME:
            self.counts['ignored'] += 1             # ArduPilot drops other frames silently
            return
        self._external_position(now, msg.time_usec, (msg.x, msg.y, msg.z),
                                all(math.isfinite(v) for v in (msg.vx, msg.vy, msg.vz)))

    def _on_set_origin(self, msg, now, position, velocity):
        if msg.target_system not in (0, self.sysid):
            self.counts['ignored'] += 1
            return
        self.counts['origins'] += 1
        self.autopilot.set_origin(now, msg.latitude, msg.longitude, msg.altitude)

    def _on_param_request_read(self, msg, now, position, velocity):
        if not self._addressed(msg):
            self.counts['ignored'] += 1
            return
        self.counts['param_reads'] += 1
        table = self.autopilot.params
        if msg.param_index >= 0:
            if msg.param_index < len(table):
                self._pending_params.append(table.specs[msg.param_index].name)
            return
        name = mav.param_name(msg.param_id)
        if name in table:                       # an unknown name gets no answer
            self._pending_params.append(name)

    def _on_param_request_list(self, msg, now, position, velocity):
        if not self._addressed(msg):
            self.counts['ignored'] += 1
            return
        self._pending_params.extend(spec.name for spec in self.autopilot.params.specs)

    def _on_param_set(self, msg, now, position, velocity):
        if not self._addressed(msg, broadcast=False):
            self.counts['ignored'] += 1
            return
        self.counts['param_sets'] += 1
        autopilot = self.autopilot
        table = autopilot.params
        name = mav.param_name(msg.param_id)
        if name not in table:
            return
        spec = table.spec(name)
        if autopilot.kind == mav.AUTOPILOT_PX4:
            if msg.param_type != spec.param_type:   # PX4 decodes by the declared type
                autopilot.messages.append((mavlink.MAV_SEVERITY_ERROR,
                                           f'[pm] param types mismatch param: {name}'))
                return
            value = mav.decode_param(autopilot.kind, msg.param_value, msg.param_type)
        else:
            value = float(msg.param_value)          # ArduPilot: a float of the value
        if table.set(name, value) is None:
            self._pending_params.append(name)       # the new value, read back

    _handlers = {
        'HEARTBEAT': _on_heartbeat,
        'COMMAND_LONG': _on_command_long,
        'COMMAND_INT': _on_command_int,
        'SET_MODE': _on_set_mode,
        'SET_POSITION_TARGET_LOCAL_NED': _on_set_position_target,
        'VISION_POSITION_ESTIMATE': _on_vision_position,
        'ODOMETRY': _on_odometry,
        'SET_GPS_GLOBAL_ORIGIN': _on_set_origin,
        'PARAM_REQUEST_READ': _on_param_request_read,
        'PARAM_REQUEST_LIST': _on_param_request_list,
        'PARAM_SET': _on_param_set,
    }

    def _set_interval(self, message_id, interval_us, now):
        if not (math.isfinite(message_id) and math.isfinite(interval_us)):
            return mavlink.MAV_RESULT_DENIED
        message_id = int(message_id)
        if message_id not in self.defaults or message_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us == 0:
            self.intervals[message_id] = self.defaults[message_id]
        elif interval_us < 0:
            self.intervals[message_id] = None
        else:
            self.intervals[message_id] = max(interval_us * 1e-6, 0.001)
        self.next_due[message_id] = now
        self.earliest_due = min(self.earliest_due, now)
        return mavlink.MAV_RESULT_ACCEPTED

    def _request_message(self, message_id, now, position, velocity):
        if not math.isfinite(message_id) or int(message_id) not in self.defaults:
            return mavlink.MAV_RESULT_UNSUPPORTED
        self._pending_request = int(message_id)
        return mavlink.MAV_RESULT_ACCEPTED

    def origin(self, now):
        """The EKF origin (degE7, degE7, mm AMSL): set by the ground station indoors, the
        GPS's reference point once ready otherwise; None while there is none.

        Parameters
        ----------
        now : float
            Simulation time, s.
        """
        autopilot = self.autopilot
        if autopilot.origin is None and not autopilot.external_nav and autopilot.ready(now):
            lat, lon, _ = self._geodetic(autopilot.home)
            autopilot.origin = (lat, lon, int((autopilot.config.home_amsl
                                               - autopilot.home[2]) * 1000))
        return autopilot.origin

    # --- sending --------------------------------------------------------------------------
    def send_due(self, now, position, velocity, attitude, rates, ned=None):
        """Send the telemetry that is due at ``now``.

        Parameters
        ----------
        now : float
            s.
        position, velocity : numpy.ndarray, shape (3,)
            World ENU, m and m/s.
        attitude : tuple of 3 floats
            Roll, pitch, yaw of the FLU body in ENU, rad.
        rates : tuple of 3 floats
            Body rates (FLU), rad/s.
        ned : sequence of 6 floats or None, optional
            ``position`` and ``velocity`` in local NED (``enu_to_ned`` of each) when the caller
            has them (:meth:`TeamSimulator.send` converts the team's at once); else converted
            here.
        """
        link = self.connection.mav
        autopilot = self.autopilot
        for severity, text in autopilot.messages:
            link.statustext_send(severity, text[:50].encode('ascii', 'replace'))
        autopilot.messages.clear()
        table = autopilot.params
        for name in dict.fromkeys(self._pending_params):
            spec = table.spec(name)
            link.param_value_send(name.encode('ascii'),
                                  mav.encode_param(autopilot.kind, table[name], spec.param_type),
                                  spec.param_type, len(table), table.index[name])
        self._pending_params.clear()
        if now < self.earliest_due and autopilot.landed_state == self.sent_landed_state \
                and not autopilot.origin_changed and self._pending_request is None:
            return          # no stream due, no event to send
        due = [msgid for msgid, interval in self.intervals.items()
               if interval is not None and now >= self.next_due[msgid]]
        if autopilot.landed_state != self.sent_landed_state:
            due.append(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
        if autopilot.origin_changed:
            autopilot.origin_changed = False
            due.append(mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        if self._pending_request is not None:
            due.append(self._pending_request)
            self._pending_request = None
        for msgid in dict.fromkeys(due):
            interval = self.intervals.get(msgid)
            if interval is not None:
                late = now - self.next_due[msgid]
                self.next_due[msgid] = now + interval if late > interval \
                    else self.next_due[msgid] + interval
            self._send(msgid, now, position, velocity, attitude, rates, ned)
        self.earliest_due = min((self.next_due[msgid] for msgid, interval
                                 in self.intervals.items() if interval is not None),
                                default=math.inf)

    def _send(self, msgid, now, position, velocity, attitude, rates, ned=None):
        link = self.connection.mav
        connection = self.connection
        autopilot = self.autopilot
        boot_ms = self.boot_ms(now)
        # the messages of scalar fields are framed by send_plain (the bytes pymavlink's
        # <name>_send writes, its default for the fields left out: mavlink_version 3,
        # extensions 0); the others by pymavlink
        if msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            base_mode, custom_mode = autopilot.base_mode()
            status = (mavlink.MAV_STATE_ACTIVE if autopilot.armed
                      else mavlink.MAV_STATE_STANDBY)
            send_plain(connection, msgid, (mavlink.MAV_TYPE_QUADROTOR, autopilot.kind,
                                           base_mode, custom_mode, status, 3))
        elif msgid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            if not autopilot.local_position_valid(now):
                return
            if ned is None:
                ned = (*enu_to_ned(position), *enu_to_ned(velocity))
            send_plain(connection, msgid, (boot_ms, *ned))
        elif msgid == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            roll, pitch, yaw = enu_euler_to_ned(*attitude)
            send_plain(connection, msgid, (boot_ms, roll, pitch, yaw, rates[0], -rates[1],
                                           -rates[2]))
        elif msgid == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            send_plain(connection, msgid, (mavlink.MAV_VTOL_STATE_UNDEFINED,
                                           autopilot.landed_state))
            self.sent_landed_state = autopilot.landed_state
        elif msgid == mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            ready = autopilot.ready(now)
            variance = 0.05 if ready else 1.0
            send_plain(connection, msgid, (autopilot.ekf_flags(now), variance, variance,
                                           variance, variance, 0.0, 0))
        elif msgid == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT:
            fix = autopilot.gps_fix(now)
            lat, lon, alt = self._geodetic(position) if fix > 1 else (0, 0, 0)
            speed = math.hypot(velocity[0], velocity[1])
            course = math.degrees(math.atan2(velocity[0], velocity[1])) % 360.0
            send_plain(connection, msgid, (int(now * 1e6), fix, lat, lon, alt, 80, 120,
                                           int(speed * 100), int(course * 100) % 36000,
                                           12 if fix >= mav.GPS_FIX_REQUIRED else 0,
                                           0, 0, 0, 0, 0, 0))
        elif msgid == mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            echo = autopilot.echo
            if echo is None or not autopilot.in_setpoint_control:
                return
            send_plain(connection, msgid, (boot_ms, echo.frame, echo.type_mask, *echo.position,
                                           *echo.velocity, *echo.acceleration, echo.yaw,
                                           echo.yaw_rate))
        elif msgid == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            if not autopilot.home_known(now):
                return
            lat, lon, alt = self._geodetic(autopilot.home)
            n, e, d = enu_to_ned(autopilot.home)
            qx, qy, qz, qw = quaternion_from_euler(0.0, 0.0, yaw_ned_to_enu(autopilot.home_yaw))
            link.home_position_send(lat, lon, alt, n, e, d, [qw, qx, qy, qz], 0.0, 0.0, 0.0,
                                    int(now * 1e6))

        elif msgid == mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            origin = self.origin(now)
            if origin is not None:
                send_plain(connection, msgid, (*origin, int(now * 1e6)))
        elif msgid == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            self._send_sys_status(now)
        elif msgid == mavlink.MAVLINK_MSG_ID_BATTERY_STATUS:
            battery = autopilot.battery
            cells = [int(battery.voltage / battery.config.cells * 1000)] * battery.config.cells
            cells += [0xFFFF] * (10 - len(cells))
            link.battery_status_send(0, mavlink.MAV_BATTERY_FUNCTION_ALL,
                                     mavlink.MAV_BATTERY_TYPE_LIPO, 0x7FFF, cells[:10],
                                     int(battery.current * 100), -1, -1, battery.remaining)

    def _send_sys_status(self, now):
        """SYS_STATUS: the sensors, the pre-arm bit (ArduPilot: present; enabled while the
        checks are on; healthy when they pass or armed. PX4 sets it in health only, never in
        present or enabled: its ``SYS_STATUS.hpp``) and the battery."""
        autopilot = self.autopilot
        sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
                   | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)
        source = (mavlink.MAV_SYS_STATUS_SENSOR_VISION_POSITION if autopilot.external_nav
                  else mavlink.MAV_SYS_STATUS_SENSOR_GPS)
        px4 = autopilot.kind == mav.AUTOPILOT_PX4
        present = sensors | source | (0 if px4 else mav.PREARM_CHECK)
        enabled = sensors | source
        health = sensors
        if autopilot.position_ok(now):
            health |= source
        if autopilot.prearm_checks_enabled():
            enabled |= 0 if px4 else mav.PREARM_CHECK
            if autopilot.prearm_passing(now):
                health |= mav.PREARM_CHECK
        battery = autopilot.battery
        send_plain(self.connection, mavlink.MAVLINK_MSG_ID_SYS_STATUS, (
            present, enabled, health, 300, int(battery.voltage * 1000),
            int(battery.current * 100), battery.remaining, 0, 0, 0, 0, 0, 0, 0, 0, 0))

    def _geodetic(self, position):
        """lat, lon (degE7) and altitude AMSL (mm) of an ENU position (flat earth)."""
        lat = REFERENCE_LAT + math.degrees(position[1] / _EARTH_RADIUS)
        lon = REFERENCE_LON + math.degrees(
            position[0] / (_EARTH_RADIUS * math.cos(math.radians(REFERENCE_LAT))))
        alt = self.autopilot.config.home_amsl + (position[2] - self.autopilot.home[2])
        return int(lat * 1e7), int(lon * 1e7), int(alt * 1000)
