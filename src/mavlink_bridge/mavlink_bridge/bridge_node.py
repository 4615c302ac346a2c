"""The MAVLink bridge node: one process, one link per vehicle of the team.

Per drone ``d`` (names from ``formation_core.topics``):

- subscribes ``/<d>/setpoint/accel`` (geometry_msgs/AccelStamped, ENU kinematic acceleration,
  frame ``world``, sensor-data QoS) and forwards it as SET_POSITION_TARGET_LOCAL_NED (with a
  fixed heading: ``yaws`` or the vehicle's own) while the vehicle accepts setpoints (to PX4
  with its integral as velocity target, ``px4_setpoints``); non-finite values or another
  frame are rejected and never sent;
- for a drone whose ``position_sources`` entry is ``uwb`` (``odometry``), subscribes its
  ``position_topics`` entry (default ``/<d>/uwb/pose``, geometry_msgs/PoseStamped;
  ``/<d>/external_nav/odom``, nav_msgs/Odometry) and forwards it as VISION_POSITION_ESTIMATE
  (ODOMETRY), and sets the EKF ``origin``;
- publishes ``/<d>/mavlink/state`` (formation_msgs/VehicleState, reliable, depth 1) at
  ``state_publish_rate`` and on every change, and ``/<d>/mavlink/odom`` (nav_msgs/Odometry,
  LOCAL_POSITION_NED and ATTITUDE in ENU, sensor-data QoS) on every LOCAL_POSITION_NED;
- on every connection sets the failsafe parameters (``guid_timeout``, ``fs_gcs_*`` on
  ArduPilot, ``com_of_loss_t``, ``com_obl_rc_act``, ``nav_dll_act``, ``com_dl_loss_t`` on PX4)
  and reads them back; on exit brakes every vehicle it flies and sets back what it changed on
  the vehicles standing on the ground (see the README: a vehicle in the air keeps them);
- serves ``/<d>/arm`` (std_srvs/SetBool), ``/<d>/set_setpoint_mode`` (std_srvs/Trigger:
  GUIDED on ArduPilot, OFFBOARD on PX4), ``/<d>/takeoff`` (formation_msgs/Takeoff) and
  ``/<d>/land`` (std_srvs/Trigger); each answers when the COMMAND_ACK arrives or the timeout
  passes. The callbacks are coroutines awaiting futures that the I/O timer resolves, so a
  vehicle that never answers blocks nothing.

One timer (``io_rate``) drains every readable link without blocking (``select`` with a zero
timeout), sends heartbeats and the setpoint floor, and resolves the futures. A second timer
(``setpoint_take_rate``, 200 Hz) takes every queued setpoint of every drone
(``take_message`` until empty): the setpoint subscriptions are in a callback group the
executor never waits on (:class:`TakenInTimer`), so a hundred drones' setpoints cost a few
executor wake-ups per tick instead of one per message (``setpoint_take_rate 0``: one callback
per message, the former way).
"""

from functools import partial
import math
import select
import sys
import time

from formation_core import mavlink as mav
from formation_core import cdr, ros, topics
from formation_core.mavlink import mavlink
from formation_core.ned import (euler_from_quaternion, quaternion_from_euler,
                                rotation_from_euler)
from formation_core.team import default_team, check_drone_names
from formation_msgs.msg import VehicleState
from formation_msgs.srv import Takeoff
from geometry_msgs.msg import AccelStamped, PoseStamped
import numpy as np
from nav_msgs.msg import Odometry
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import (NameValidationException, ParameterException,
                              ParameterUninitializedException)
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rclpy.task import Future
from rcl_interfaces.msg import SetParametersResult
from std_srvs.srv import SetBool, Trigger

from mavlink_bridge.link import (CommandResult, FAILSAFE_MODES, LinkConfig, POSITION_SOURCES,
                                 PX4_SETPOINTS, VehicleLink)

STATE_QOS = ros.STATE
SETPOINT_QOS = qos_profile_sensor_data
ODOM_QOS = qos_profile_sensor_data
POSE_QOS = qos_profile_sensor_data
ACCEPTED_FRAMES = ('', topics.WORLD_FRAME)
#: Parameters that can change while the bridge runs (the others are read-only).
_LIVE = ('link_timeout', 'command_timeout', 'command_retries', 'setpoint_timeout',
         'min_setpoint_rate', 'readiness_grace', 'takeoff_settle_speed', 'takeoff_settle_time')
#: Failsafe parameters: bridge parameter -> (autopilot, vehicle parameter name(s), default,
#: what the default does). A negative value leaves the vehicle's own.
FAILSAFES = {
    'guid_timeout': ('ardupilot', 'GUID_TIMEOUT', 0.5),
    'fs_gcs_enable': ('ardupilot', 'FS_GCS_ENABLE', 5),
    'fs_gcs_timeout': ('ardupilot', 'FS_GCS_TIMEOUT', 10.0),
    'com_of_loss_t': ('px4', 'COM_OF_LOSS_T', 0.5),
    'com_obl_rc_act': ('px4', 'COM_OBL_RC_ACT', 5),
    'nav_dll_act': ('px4', 'NAV_DLL_ACT', 3),
    'com_dl_loss_t': ('px4', 'COM_DL_LOSS_T', 10),
}
#: Default topic per position source.
POSITION_TOPICS = {'uwb': topics.uwb_pose, 'odometry': topics.external_nav_odom}


_FINITE = ros.FINITE
#: rcutils severity of a link event's level (``_log_events``)
_SEVERITIES = {'error': LoggingSeverity.ERROR, 'warn': LoggingSeverity.WARN,
               'info': LoggingSeverity.INFO}
#: the line reported as the log call's (rcutils wants one)
_LOG_LINE = sys._getframe().f_lineno
TakenInTimer = ros.TakenInTimer


def _fixed(low=None, high=None, integer=False, description=''):
    """Read-only after start, with an optional closed range (``formation_core.ros``)."""
    return ros.descriptor(description, low=low, high=high, integer=integer, read_only=True)


def _live(low=None, high=None, integer=False, description=''):
    """Settable while the bridge runs, with an optional closed range."""
    return ros.descriptor(description, low=low, high=high, integer=integer)


_P = ros.POSITIVE


class MavlinkBridge(Node):
    """ROS 2 side of the team's MAVLink links (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('mavlink_bridge', **kwargs)
        # validate in the on-set callback, apply in the post-set one (ros2/demos)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.declare_parameter('drones', ['drone_0'], _fixed())
        self.declare_parameter('urls', Parameter.Type.STRING_ARRAY, _fixed())
        self.declare_parameter('sysids', Parameter.Type.INTEGER_ARRAY, _fixed())
        self.declare_parameter('compids', Parameter.Type.INTEGER_ARRAY, _fixed())
        self.declare_parameter('yaws', Parameter.Type.DOUBLE_ARRAY, _fixed())
        self.declare_parameter('system_id', 255, _fixed(low=1, high=255, integer=True))
        self.declare_parameter('component_id', mavlink.MAV_COMP_ID_MISSIONPLANNER,
                               _fixed(low=0, high=255, integer=True))
        self.declare_parameter('signing_key_file', '', _fixed())
        self.declare_parameter('link_timeout', 3.0, _live(*_P))
        self.declare_parameter('command_timeout', 3.0, _live(*_P))
        self.declare_parameter('command_retries', 2, _live(low=0, high=10, integer=True))
        self.declare_parameter('setpoint_timeout', 0.5, _live(*_P))
        self.declare_parameter('min_setpoint_rate', 4.0, _live(
            2.0, _FINITE, description='Hz, >= 2: PX4 leaves OFFBOARD below 2 Hz'))
        self.declare_parameter('telemetry_rate', 10.0, _fixed(low=0.0, high=_FINITE))
        self.declare_parameter('state_rate', 2.0, _fixed(low=0.0, high=_FINITE))
        self.declare_parameter('readiness_grace', 2.0, _live(low=0.0, high=_FINITE))
        self.declare_parameter('reconnect_delay', 2.0, _fixed(*_P))
        self.declare_parameter('px4_prestream', 1.0, _fixed(*_P))
        self.declare_parameter('px4_setpoints', 'velocity', _fixed())
        self.declare_parameter('px4_velocity_leash', 1.0, _fixed(*_P))
        self.declare_parameter('px4_ready_settle', 3.0, _fixed(low=0.0, high=_FINITE))
        self.declare_parameter('io_rate', 50.0, _fixed(*_P))
        self.declare_parameter('setpoint_take_rate', 200.0, _fixed(low=0.0, high=_FINITE))
        self.declare_parameter('state_publish_rate', 1.0, _fixed(*_P))
        self.declare_parameter('takeoff_settle_speed', 0.1, _live(*_P))
        self.declare_parameter('takeoff_settle_time', 0.5, _live(low=0.0, high=_FINITE))
        self.declare_parameter('setpoint_max_age', 0.5, _live(low=0.0, high=_FINITE))
        self.declare_parameter('position_sources', Parameter.Type.STRING_ARRAY, _fixed())
        self.declare_parameter('position_topics', Parameter.Type.STRING_ARRAY, _fixed())
        self.declare_parameter('origin', Parameter.Type.DOUBLE_ARRAY, _fixed())
        self.declare_parameter('origin_retry', 1.0, _fixed(*_P))
        self.declare_parameter('external_nav_rate', 50.0, _fixed(
            ros.POSITIVE_LOW, 50.0,
            description='Hz, in (0, 50]: EKF3 drops external-nav samples closer than 20 ms'))
        self.declare_parameter('external_nav_max_age', 0.3, _fixed(*_P))
        self.declare_parameter('external_nav_noise', 0.0, _fixed(low=0.0, high=_FINITE))
        self.declare_parameter('external_nav_attitude', 'vehicle', _fixed())
        self.declare_parameter('set_failsafes', True, _fixed())
        self.declare_parameter('require_failsafes', True, _fixed())
        for name, (_, _, default) in FAILSAFES.items():
            self.declare_parameter(name, default, _fixed())
        self.declare_parameter('restore_timeout', 2.0, _fixed(*_P))

        names = list(self.get_parameter('drones').value)
        team = default_team(len(names))
        urls = list(self._array('urls') or [d.mavlink_url for d in team.drones])
        sysids = list(self._array('sysids') or [d.sysid for d in team.drones])
        compids = list(self._array('compids') or [1] * len(names))
        yaws = list(self._array('yaws') or [None] * len(names))
        sources = list(self._array('position_sources') or ['vehicle'] * len(names))
        pose_topics = list(self._array('position_topics') or
                           [POSITION_TOPICS.get(s, lambda d: '')(n)
                            for s, n in zip(sources, names)])
        for what, values in (('urls', urls), ('sysids', sysids), ('compids', compids),
                             ('yaws', yaws), ('position_sources', sources),
                             ('position_topics', pose_topics)):
            if len(values) != len(names):
                raise ValueError(f'parameter {what} has {len(values)} entries for '
                                 f'{len(names)} drones')
        seen = {}
        for name, url, sysid in zip(names, urls, sysids):
            key = (mav.parse_url(url), sysid)
            if key in seen:
                raise ValueError(f'drones {seen[key]} and {name} both use sysid {sysid} on '
                                 f'{url}: every vehicle on one link needs its own sysid')
            seen[key] = name
        key_file = self.get_parameter('signing_key_file').value
        self.config = self._link_config(mav.read_signing_key(key_file) if key_file else None)

        self.bridge_start = self.get_clock().now().nanoseconds * 1e-9
        now = time.monotonic()
        self.links = []
        try:
            for name, url, sysid, compid, yaw, source in zip(
                    names, urls, sysids, compids, yaws, sources):
                link = VehicleLink(name, url, sysid, self.config, compid, yaw, source)
                link.open(now)
                self.links.append(link)
        except Exception:
            for link in self.links:
                link.close()
            raise
        self._waits = []
        self._published = {}

        self.state_publishers = []
        self.odom_publishers = []
        self._odom = [cdr.OdometryWriter(topics.WORLD_FRAME, f'{link.name}/base_link')
                      for link in self.links]
        #: the orientation (x, y, z, w) and body rates of each vehicle's last Odometry
        self._odom_attitude = [((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0)) for _ in self.links]
        self.service_group = ReentrantCallbackGroup()
        # no QoS event handlers: rclpy waits on one per publisher and subscription, and with
        # a hundred drones those waitables cost several ms per executor wake-up
        quiet_pub = dict(event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        quiet_sub = dict(event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        take_rate = self.get_parameter('setpoint_take_rate').value
        taken = dict(callback_group=TakenInTimer())
        self._setpoint_subscriptions = []
        services = []
        for link in self.links:
            name = link.name
            self.state_publishers.append(self.create_publisher(
                VehicleState, topics.mavlink_state(name), STATE_QOS, **quiet_pub))
            self.odom_publishers.append(self.create_publisher(
                Odometry, topics.mavlink_odom(name), ODOM_QOS, **quiet_pub))
            self._setpoint_subscriptions.append((link, self.create_subscription(
                AccelStamped, topics.setpoint_accel(name),
                lambda msg, link=link: self._on_setpoint(link, msg), SETPOINT_QOS,
                **(taken if take_rate > 0.0 else {}), **quiet_sub)))
            if link.position_source == 'uwb':
                self.create_subscription(PoseStamped, pose_topics[self.links.index(link)],
                                         lambda msg, link=link: self._on_pose(link, msg),
                                         POSE_QOS, **quiet_sub)
            elif link.position_source == 'odometry':
                self.create_subscription(Odometry, pose_topics[self.links.index(link)],
                                         lambda msg, link=link: self._on_odometry(link, msg),
                                         POSE_QOS, **quiet_sub)
            # partial() of a coroutine function stays one: the executor awaits it. The
            # reentrant group lets the node's timer and subscriptions run while a call waits;
            # with a take timer the I/O timer takes the requests (_take_requests)
            group = taken['callback_group'] if take_rate > 0.0 else self.service_group
            services.extend((
                self.create_service(SetBool, topics.arm_service(name),
                                    partial(self._arm, link), callback_group=group),
                self.create_service(Trigger, topics.mode_service(name),
                                    partial(self._setpoint_mode, link), callback_group=group),
                self.create_service(Takeoff, topics.takeoff_service(name),
                                    partial(self._takeoff, link), callback_group=group),
                self.create_service(Trigger, topics.land_service(name),
                                    partial(self._land, link), callback_group=group)))
        #: the services whose requests the I/O timer takes (none: the executor takes them)
        self._taken_services = services if take_rate > 0.0 else []
        self.io_timer = self.create_timer(1.0 / self.get_parameter('io_rate').value, self._io)
        self.setpoint_timer = None
        if take_rate > 0.0:
            self.setpoint_timer = self.create_timer(1.0 / take_rate, self._take_setpoints)
        self.state_timer = self.create_timer(
            1.0 / self.get_parameter('state_publish_rate').value, self._publish_all_states)
        self.get_logger().info(
            f'bridging {len(self.links)} vehicle(s) as sysid {self.config.own_sysid}/'
            f'{self.config.own_compid}' + (', signing' if self.config.signing_key else '') +
            ': ' + ', '.join(f'{k.name}={k.url}#{k.sysid}' +
                             (f' ({k.position_source} -> {pose_topics[i]})'
                              if k.external_nav else '')
                             for i, k in enumerate(self.links)))
        forwarded = [k.name for k in self.links if k.external_nav]
        if forwarded and self.config.origin is None:
            self.get_logger().warning(
                f'{", ".join(forwarded)}: positions are forwarded but no origin is set: '
                'ArduPilot will not arm without an EKF origin ("AHRS: waiting for home")')

    # --- parameters -----------------------------------------------------------------------
    def _array(self, name):
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:       # left unset: the default
            return None

    def _link_config(self, signing_key):
        value = self.get_parameter
        return LinkConfig(own_sysid=value('system_id').value,
                          own_compid=value('component_id').value,
                          link_timeout=value('link_timeout').value,
                          command_timeout=value('command_timeout').value,
                          command_retries=value('command_retries').value,
                          setpoint_timeout=value('setpoint_timeout').value,
                          min_setpoint_rate=value('min_setpoint_rate').value,
                          telemetry_rate=value('telemetry_rate').value,
                          state_rate=value('state_rate').value,
                          readiness_grace=value('readiness_grace').value,
                          reconnect_delay=value('reconnect_delay').value,
                          tick_period=1.0 / value('io_rate').value,
                          signing_key=signing_key,
                          takeoff_settle_speed=value('takeoff_settle_speed').value,
                          takeoff_settle_time=value('takeoff_settle_time').value,
                          origin=self._origin(),
                          origin_retry=value('origin_retry').value,
                          external_nav_rate=value('external_nav_rate').value,
                          external_nav_noise=value('external_nav_noise').value,
                          ardupilot_failsafes=self._failsafes('ardupilot'),
                          px4_failsafes=self._failsafes('px4'),
                          require_failsafes=(value('require_failsafes').value
                                             and value('set_failsafes').value),
                          px4_setpoints=value('px4_setpoints').value,
                          px4_velocity_leash=value('px4_velocity_leash').value,
                          px4_ready_settle=value('px4_ready_settle').value)

    def _origin(self):
        origin = self._array('origin')
        if not origin:
            return None
        if len(origin) != 3:
            raise ValueError(f'parameter origin: expected [lat deg, lon deg, alt m AMSL], got '
                             f'{list(origin)}')
        return mav.geodetic_to_mavlink(*origin)

    def _failsafes(self, autopilot):
        """The failsafe parameters to set on ``autopilot`` vehicles: ((name, value), ...)."""
        if not self.get_parameter('set_failsafes').value:
            return ()
        wanted = []
        for parameter, (kind, name, _) in FAILSAFES.items():
            value = float(self.get_parameter(parameter).value)
            if kind == autopilot and value >= 0.0:
                wanted.append((name, value))
        if autopilot == 'ardupilot' and any(n == 'FS_GCS_ENABLE' and v > 0 for n, v in wanted):
            # the GCS failsafe watches only MAV_GCS_SYSID's heartbeats: make that the bridge
            wanted.append(('MAV_GCS_SYSID|SYSID_MYGCS',
                           float(self.get_parameter('system_id').value)))
        return tuple(wanted)

    def _check_parameters(self, parameters):
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            problem = None
            # every number's range is in its descriptor (rclpy checks it first): here the
            # choices, names, URLs, the arrays' entries and the failsafes' types
            if name == 'px4_setpoints':
                if value not in PX4_SETPOINTS:
                    problem = (f'must be one of {", ".join(PX4_SETPOINTS)} (velocity: the '
                               'acceleration with its integral as velocity target, so that '
                               "PX4's velocity loop closes; acceleration: open loop)")
            elif name == 'external_nav_attitude':
                if value not in ('vehicle', 'pose'):
                    problem = ("must be 'vehicle' (send the vehicle's own attitude: UWB measures "
                               "none) or 'pose' (the pose's orientation, e.g. motion capture)")
            elif name == 'position_sources' and value is not None:
                bad = [v for v in value if v not in POSITION_SOURCES]
                if bad:
                    problem = (f'entries must be one of {", ".join(POSITION_SOURCES)}, got '
                               f'{", ".join(map(repr, bad))}')
            elif name == 'origin' and value is not None and len(value):
                try:
                    if len(value) != 3:
                        raise ValueError(f'expected [lat deg, lon deg, alt m AMSL], got '
                                         f'{list(value)}')
                    mav.geodetic_to_mavlink(*value)
                except ValueError as error:
                    problem = str(error)
            elif name in FAILSAFES:
                integer = isinstance(FAILSAFES[name][2], int)
                kind = int if integer else float
                if not (isinstance(value, kind) and math.isfinite(value)):
                    problem = (f'must be {"an integer" if integer else "a float"} (negative: '
                               "leave the vehicle's value)")
            elif name == 'yaws' and value is not None:
                if not all(math.isfinite(v) for v in value):
                    problem = 'entries must be finite headings (rad, ENU)'
            elif name in ('sysids', 'compids') and value is not None:
                low = 1 if name == 'sysids' else 0
                if any(not low <= v <= 255 for v in value):
                    problem = f'entries must be in {low}..255'
            elif name == 'urls':
                try:
                    mav.check_urls(value)
                except ValueError as error:
                    problem = str(error)
            elif name == 'drones':
                try:
                    check_drone_names(value)
                except ValueError as error:
                    problem = str(error)
            if problem is not None:
                return SetParametersResult(successful=False, reason=f'{name}: {problem}')
        if hasattr(self, 'links'):
            try:
                self._live_config(parameters)
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _live_config(self, parameters):
        """The ``LinkConfig`` with the live ``parameters`` applied (``ValueError`` if bad)."""
        updated = {p.name: p.value for p in parameters if p.name in _LIVE}
        return LinkConfig(**{**self.config.__dict__, **updated})

    def _apply_parameters(self, parameters):
        """Post-set: reconfigure every link with the change :meth:`_check_parameters` passed."""
        if hasattr(self, 'links'):
            self.config = self._live_config(parameters)
            for link in self.links:
                link.configure(self.config)

    # --- the I/O loop ---------------------------------------------------------------------
    def _io(self):
        self._take_requests()
        now = time.monotonic()
        links = [k for k in self.links if k.fileno is not None]
        readable = set()
        if links:
            readable, _, _ = select.select([k.fileno for k in links], [], [], 0.0)
            readable = set(readable)
        for index, link in enumerate(self.links):
            if link.fileno is None or link.fileno in readable:
                link.poll(now)
            if link.new_telemetry:
                link.new_telemetry = False
                self._publish_odom(index, link)
            link.tick(now)
            self._log_events(link)
        for wait in list(self._waits):
            predicate, deadline, future = wait
            satisfied = predicate()
            if satisfied or now >= deadline:
                self._waits.remove(wait)
                if not future.done():
                    future.set_result(bool(satisfied))
        for index, link in enumerate(self.links):
            if self._state_key(link, now) != self._published.get(index):
                self._publish_state(index, link, now)

    def _log_events(self, link):
        """Log the link's events; a warning or error that a later event would replace in
        ``message`` before the next VehicleState gets a VehicleState of its own.

        Logged through rcutils directly: rclpy's ``logger.warning`` looks its caller up
        (``inspect.getframeinfo``, ``os.path.realpath``) on every call, 0.3-1 ms, and a
        bridge that falls behind at a hundred vehicles (holds, the vehicles' "setpoint
        timeout" texts) spent a quarter of its time there and fell further behind.
        """
        events, link.events = link.events, []
        if not events:
            return
        logger = self.get_logger()
        last = link.message
        for number, (level, text) in enumerate(events):
            severity = _SEVERITIES[level]
            if logger.is_enabled_for(severity):
                _rclpy.rclpy_logging_rcutils_log(severity, logger.name, f'{link.name}: {text}',
                                                 '_log_events', __file__, _LOG_LINE)
            if level != 'info' and number + 1 < len(events) and text != last:
                link.message = text
                self._publish_state(self.links.index(link), link, time.monotonic())
                link.message = last

    def _wait(self, predicate, timeout):
        """A future that becomes True when ``predicate()`` holds, False after ``timeout``."""
        future = Future()
        self._waits.append((predicate, time.monotonic() + timeout, future))
        return future

    def _command(self, link, command, params, timeout=None):
        """A future with the CommandResult of a COMMAND_LONG."""
        future = Future()
        refusal = link.command(command, params, time.monotonic(), future.set_result, timeout)
        if refusal is not None:
            future.set_result(CommandResult(False, None, refusal))
        return future

    # --- topics -----------------------------------------------------------------------------
    def _age(self, stamp):
        """s from a message stamp to now on the node's clock (None for an unset stamp)."""
        stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if stamp_ns == 0:
            return None
        return (self.get_clock().now().nanoseconds - stamp_ns) * 1e-9

    def _take_requests(self):
        """Take every queued service request and run its callback as an executor task (with a
        take timer the services are in a group the executor does not wait on: 4 per drone
        would make every executor wake-up rebuild a wait set of several hundred entities)."""
        executor = self.executor
        if executor is None:
            return
        for service in self._taken_services:
            request, header = service.handle.service_take_request(service.srv_type.Request)
            while header is not None:
                executor.create_task(self._serve, service, request, header)
                request, header = service.handle.service_take_request(
                    service.srv_type.Request)

    @staticmethod
    async def _serve(service, request, header):
        """What rclpy's executor does with a request it takes: await the callback, reply."""
        response = await service.callback(request, service.srv_type.Response())
        service.send_response(response, header)

    def _take_setpoints(self):
        """Handle every queued setpoint of every drone, oldest first (the take timer).

        Taken serialized and read with ``formation_core.cdr`` (no AccelStamped object)."""
        max_age = self.get_parameter('setpoint_max_age').value
        for link, subscription in self._setpoint_subscriptions:
            for data, _ in ros.take_all(subscription, raw=True):
                try:
                    sec, nanosec, frame, linear, _ = cdr.read_accel_stamped(data)
                except ValueError as error:
                    link.reject_setpoint(f'malformed AccelStamped: {error}', time.monotonic())
                    self._log_events(link)
                else:
                    self._setpoint(link, frame, linear, sec * 1_000_000_000 + nanosec,
                                   max_age)

    def _on_setpoint(self, link, msg):
        stamp = msg.header.stamp
        a = msg.accel.linear
        self._setpoint(link, msg.header.frame_id, (a.x, a.y, a.z),
                       stamp.sec * 1_000_000_000 + stamp.nanosec,
                       self.get_parameter('setpoint_max_age').value)

    def _setpoint(self, link, frame, values, stamp_ns, max_age):
        """Check one setpoint (``frame``, ENU acceleration ``values``, header stamp in ns)
        and offer it to the link's stream, or reject it with the reason."""
        now = time.monotonic()
        age = None
        if max_age > 0.0 and stamp_ns != 0:
            age = (self.get_clock().now().nanoseconds - stamp_ns) * 1e-9
        if frame not in ACCEPTED_FRAMES:
            link.reject_setpoint(f'frame {frame!r}, expected {topics.WORLD_FRAME!r}', now)
        elif not all(math.isfinite(v) for v in values):
            link.reject_setpoint(f'non-finite acceleration {values}', now)
        elif age is not None and age > max_age:
            link.reject_setpoint(f'stale: stamped {age:.2f} s ago (setpoint_max_age '
                                 f'{max_age:g} s)', now)
        else:
            link.offer_setpoint(values, now)
        self._log_events(link)

    def _pose_checks(self, link, header, values, now):
        """Why a position must not be forwarded, or None; and its stamp in us."""
        frame = header.frame_id
        if frame not in ACCEPTED_FRAMES:
            return f'frame {frame!r}, expected {topics.WORLD_FRAME!r}', 0
        if not all(math.isfinite(v) for v in values):
            return f'non-finite values {tuple(values)}', 0
        age = self._age(header.stamp)
        max_age = self.get_parameter('external_nav_max_age').value
        if age is not None and age > max_age:
            return (f'stale: stamped {age:.2f} s ago (external_nav_max_age {max_age:g} s)', 0)
        stamp = header.stamp
        usec = (stamp.sec * 1_000_000 + stamp.nanosec // 1000 if age is not None
                else int(now * 1e6))
        return None, usec

    def _pose_attitude(self, orientation):
        if self.get_parameter('external_nav_attitude').value != 'pose':
            return None
        q = orientation
        return euler_from_quaternion((q.x, q.y, q.z, q.w))

    def _on_pose(self, link, msg):
        self._forward(link, msg.header, msg.pose.position, msg.pose.orientation)

    def _on_odometry(self, link, msg):
        self._forward(link, msg.header, msg.pose.pose.position, msg.pose.pose.orientation,
                      msg.twist.twist.linear)

    def _forward(self, link, header, p, q, v=None):
        """Check one external position (with a body-frame velocity ``v`` from nav_msgs/
        Odometry, whose twist is in child_frame_id, the body the pose orients) and forward
        it, or reject it with the reason."""
        now = time.monotonic()
        values = (p.x, p.y, p.z, q.x, q.y, q.z, q.w) + (() if v is None else (v.x, v.y, v.z))
        why, usec = self._pose_checks(link, header, values, now)
        velocity = None
        if why is None:
            try:
                if v is not None:
                    orientation = euler_from_quaternion((q.x, q.y, q.z, q.w))
                    velocity = rotation_from_euler(*orientation) @ np.array([v.x, v.y, v.z])
                attitude = self._pose_attitude(q)
            except ValueError as error:
                why = str(error)
        if why is not None:
            link.reject_pose(why, now)
        else:
            link.offer_pose((p.x, p.y, p.z), now, usec, attitude, velocity)
        self._log_events(link)

    def _publish_odom(self, index, link):
        """The vehicle's Odometry, serialized (``formation_core.cdr``: no message object);
        the orientation and body rates are the last ATTITUDE's (identity and zero before
        one)."""
        t = link.telemetry
        velocity = np.asarray(t.velocity, dtype=float)
        if t.attitude is not None:
            self._odom_attitude[index] = (
                tuple(float(v) for v in quaternion_from_euler(*t.attitude)),
                tuple(float(v) for v in t.rates))
            # nav_msgs/Odometry: the twist is in child_frame_id (the FLU body)
            velocity = rotation_from_euler(*t.attitude).T @ velocity
        orientation, rates = self._odom_attitude[index]
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        self.odom_publishers[index].publish(self._odom[index].message(
            sec, nanosec, [float(v) for v in t.position], orientation, velocity.tolist(),
            rates))

    def _state_key(self, link, now):
        return (link.connected, link.autopilot, link.mode, link.armed, link.setpoint_mode,
                link.landed_state, link.accepting, link.stream.holding, link.message,
                link.taking_off, link.ready(now), link.failsafes.status(),
                link.origin_confirmed)

    def _publish_state(self, index, link, now):
        msg = VehicleState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.drone = link.name
        msg.connected = link.connected
        msg.last_heartbeat_age = float(link.heartbeat_age(now))
        msg.sysid = link.sysid
        msg.autopilot = link.autopilot if link.autopilot in (
            VehicleState.AUTOPILOT_ARDUPILOT, VehicleState.AUTOPILOT_PX4) \
            else VehicleState.AUTOPILOT_UNKNOWN
        msg.mode = link.mode
        msg.armed = link.armed
        msg.setpoint_mode = link.setpoint_mode
        msg.landed_state = link.landed_state
        msg.accepting_setpoints = link.accepting
        msg.holding = link.stream.holding
        msg.setpoints_sent = link.counts['setpoints_sent'] & 0xFFFFFFFF
        msg.message = link.message
        ready = link.ready(now)
        msg.ready = ready is True
        msg.not_ready_reason = '' if msg.ready else link.readiness_text(now)
        msg.battery_voltage = float(link.battery_voltage)
        msg.battery_remaining = max(-1, min(100, int(link.battery_remaining)))
        msg.taking_off = link.taking_off
        msg.position_source = link.position_source
        msg.origin_set = link.origin_confirmed
        msg.poses_forwarded = link.counts['poses_forwarded'] & 0xFFFFFFFF
        msg.last_pose_age = (math.inf if link.last_pose_time is None
                             else float(now - link.last_pose_time))
        msg.failsafes_set = link.failsafes.ok and bool(link.failsafes.entries)
        msg.failsafes = link.failsafes.summary() if link.failsafes.entries else (
            'not set (set_failsafes false)' if not self.get_parameter('set_failsafes').value
            else '')
        msg.bridge_start = self.bridge_start
        msg.link_ups = link.link_ups & 0xFFFFFFFF
        self.state_publishers[index].publish(msg)
        self._published[index] = self._state_key(link, now)

    def _publish_all_states(self):
        now = time.monotonic()
        for index, link in enumerate(self.links):
            self._publish_state(index, link, now)

    # --- services ---------------------------------------------------------------------------
    def _timeout(self, requested=0.0):
        return requested if requested and requested > 0.0 else self.config.command_timeout

    async def _wait_ready(self, link, timeout):
        """Wait (without blocking) for the vehicle's EKF/GPS readiness.

        Returns
        -------
        refusal : str or None
            Why the command must not go out (still not ready after ``timeout``).
        note : str
            For the reply when readiness is unknown (a report never arrived), else ''.
        """
        if link.ready(time.monotonic()) is False:
            await self._wait(lambda: link.ready(time.monotonic()) is not False, timeout)
        now = time.monotonic()
        ready = link.ready(now)
        if ready is False:
            return (f'not ready to fly after waiting {timeout:g} s: '
                    f'{link.readiness_text(now)}'), ''
        if ready is None:
            return None, f' (readiness not checked: {link.readiness_text(now)})'
        return None, ''

    async def _ensure_setpoint_mode(self, link, timeout):
        """ArduPilot arms and takes off in GUIDED: check the heartbeat really says so.

        A vehicle that fell back to its boot mode on the ground (a mode set while ArduPilot
        boots is ACKed, then lost) gets the setpoint mode re-asserted once, if the operator
        asked for it on this connection. A failsafe or landing mode, a vehicle in the air, or a
        second fall-back is refused with the reason: the operator re-enters the mode.

        Returns
        -------
        refusal : str or None
        note : str
            For the reply when the mode was re-asserted.
        """
        mode = link.setpoint_mode_name
        if link.autopilot != mav.AUTOPILOT_ARDUPILOT or link.mode == mode:
            return None, ''
        found = link.mode
        refusal = f'vehicle is in {found}, not {mode}'
        if found in FAILSAFE_MODES:
            return (f'{refusal} (a failsafe or a landing put it there: call set_setpoint_mode '
                    'to fly on setpoints again)'), ''
        if not link.mode_requested:
            return f'{refusal}: call set_setpoint_mode first', ''
        if link.landed_state not in (mavlink.MAV_LANDED_STATE_ON_GROUND,
                                     mavlink.MAV_LANDED_STATE_UNDEFINED):
            return f'{refusal}, and it is flying: not changed automatically', ''
        if link.mode_reasserted:
            return f'{refusal} (it fell back again after {mode} was re-asserted once)', ''
        link.mode_reasserted = True
        result = await self._command(link, mavlink.MAV_CMD_DO_SET_MODE,
                                     mav.set_mode_params(link.autopilot, mode))
        if not (result.success and await self._wait(lambda: link.mode == mode, timeout)):
            return f'{refusal}; re-asserting {mode}: {result.message}', ''
        return None, f' ({mode} re-asserted: the vehicle had fallen back to {found})'

    async def _arm(self, link, request, response):
        verb = 'arm' if request.data else 'disarm'
        timeout = self._timeout()
        refusal = link.refuse_command(time.monotonic())
        note = ''
        if refusal is None and request.data:
            refusal, note = await self._ensure_setpoint_mode(link, timeout)
        if refusal is None and request.data:
            refusal, ready_note = await self._wait_ready(link, timeout)
            note += ready_note
        if refusal is not None:
            response.success, response.message = False, f'{verb} {link.name}: {refusal}'
            return response
        result = await self._command(link, mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                     [1.0 if request.data else 0.0], timeout)
        message = result.message
        if result.success:
            message += await self._confirm(link, lambda: link.armed == request.data,
                                           'armed' if request.data else 'disarmed')
        message += note
        response.success = result.success
        response.message = f'{verb} {link.name}: {message}'
        return response

    async def _confirm(self, link, predicate, what):
        """After an accepted command, wait for the heartbeat to show its effect."""
        if predicate():
            return ''
        timeout = self.config.command_timeout + self.config.heartbeat_period
        if await self._wait(predicate, timeout):
            return f', heartbeat says {what}'
        return f', but the heartbeat does not say {what} after {timeout:g} s'

    async def _setpoint_mode(self, link, request, response):
        now = time.monotonic()
        refusal = link.refuse_command(now)
        if refusal is None:
            link.mode_requested = True      # the operator's intent, for a boot fall-back
        mode = link.setpoint_mode_name
        if refusal is None and mode is None:
            refusal = (f'autopilot {mav.autopilot_name(link.autopilot)} has no setpoint mode '
                       'known to the bridge (ArduPilot: GUIDED, PX4: OFFBOARD)')
        if refusal is not None:
            response.success, response.message = False, f'set mode {link.name}: {refusal}'
            return response
        if link.mode == mode:
            response.success, response.message = True, f'{link.name} is already in {mode}'
            return response
        if link.autopilot == mav.AUTOPILOT_PX4 and link.landed_state in (
                mavlink.MAV_LANDED_STATE_ON_GROUND, mavlink.MAV_LANDED_STATE_UNDEFINED):
            # PX4 takes off in its own mode and will not arm in OFFBOARD: the bridge enters
            # OFFBOARD once the takeoff is over (so that the ArduPilot order, mode, arm,
            # takeoff, flies PX4 too)
            link.request_offboard_after_takeoff(self.get_parameter('px4_prestream').value)
            response.success = True
            response.message = (f'set {mode} on {link.name}: on the ground: PX4 enters {mode} '
                                'once its takeoff is over (arm and take off next)')
            return response
        if link.autopilot == mav.AUTOPILOT_PX4:
            # PX4 enters OFFBOARD only with a setpoint stream already running
            prestream = self.get_parameter('px4_prestream').value
            link.prestream_until = now + prestream + self._timeout()
            await self._wait(lambda: False, prestream)
        result = await self._command(link, mavlink.MAV_CMD_DO_SET_MODE,
                                     mav.set_mode_params(link.autopilot, mode))
        message = result.message
        if result.success:
            message += await self._confirm(link, lambda: link.mode == mode, mode)
        link.prestream_until = -math.inf
        response.success = result.success
        response.message = f'set {mode} on {link.name}: {message}'
        return response

    async def _takeoff(self, link, request, response):
        altitude = request.altitude
        timeout = self._timeout(request.timeout)
        now = time.monotonic()
        refusal = link.refuse_command(now)
        if refusal is None and not (math.isfinite(altitude) and altitude > 0.0):
            refusal = f'altitude must be a finite height > 0 m above home, got {altitude}'
        if refusal is None and not math.isfinite(request.timeout):
            refusal = f'timeout must be finite, got {request.timeout}'
        if refusal is None and not link.armed:
            refusal = 'not armed'
        note = ''
        if refusal is None:
            refusal, note = await self._ensure_setpoint_mode(link, timeout)
        if refusal is None:
            refusal, ready_note = await self._wait_ready(link, timeout)
            note += ready_note
        param7 = altitude
        if refusal is None and link.autopilot == mav.AUTOPILOT_PX4:
            # param 7 is AMSL: home + height, with the home PX4 set again at arming
            if not link.home_current():
                link.request_home()
                await self._wait(link.home_current, timeout)
            if not link.home_current():
                refusal = (f'no HOME_POSITION from the vehicle since it armed, within '
                           f'{timeout:g} s (PX4 takes the takeoff altitude above mean sea '
                           'level)')
            else:
                param7 = link.home_amsl + altitude
        if refusal is not None:
            response.success, response.message = False, f'takeoff {link.name}: {refusal}'
            return response
        nan = float('nan')
        result = await self._command(link, mavlink.MAV_CMD_NAV_TAKEOFF,
                                     [0.0, 0.0, 0.0, nan, nan, nan, param7], timeout)
        if result.success:
            link.takeoff_height = altitude
        response.success = result.success
        response.message = f'takeoff {link.name} to {altitude:g} m: {result.message}{note}'
        return response

    async def _land(self, link, request, response):
        nan = float('nan')
        result = await self._command(link, mavlink.MAV_CMD_NAV_LAND,
                                     [0.0, 0.0, 0.0, nan, nan, nan, nan])
        response.success = result.success
        response.message = f'land {link.name}: {result.message}'
        return response

    # --- exit ----------------------------------------------------------------------------
    def leave_vehicles(self):
        """What the bridge does to its vehicles when it stops (MAVLink only: it works after
        the ROS context is gone).

        - Every vehicle the bridge streams to gets a brake (zero velocity) at once, so that it
          hovers now instead of acting on the last setpoint for GUID_TIMEOUT.
        - A vehicle in the air (or armed) keeps the failsafe parameters: without a ground
          station it must brake on setpoint silence (GUID_TIMEOUT 0.5 s) and land on the GCS
          failsafe (FS_GCS_*, NAV_DLL_ACT); a restarted bridge takes it over.
        - A vehicle on the ground, disarmed, gets back the values the bridge changed, read
          back within ``restore_timeout``.

        Returns
        -------
        list of str
            One line per vehicle, for the log.
        """
        lines = []
        now = time.monotonic()
        restoring = []
        for link in self.links:
            if link.connection is None:
                continue
            if link.accepting or link.stream_required(now):
                for _ in range(2):              # UDP may lose one
                    link.send_brake(now)
                lines.append(f'{link.name}: stopping: sent a zero-velocity hold')
            plan = link.restore_plan()
            grounded = link.connected and not link.armed and link.landed_state in (
                mavlink.MAV_LANDED_STATE_ON_GROUND, mavlink.MAV_LANDED_STATE_UNDEFINED)
            if plan and grounded:
                link.send_restore()
                restoring.append(link)
            elif plan:
                lines.append(f'{link.name}: in the air or armed: failsafe parameters left as '
                             f'set ({link.failsafes.summary()}): it holds, and lands after '
                             'the GCS failsafe timeout unless a bridge takes it over')
        deadline = now + self.get_parameter('restore_timeout').value
        while any(link.restoring for link in restoring) and time.monotonic() < deadline:
            for link in restoring:
                link.poll(time.monotonic())
            time.sleep(0.02)
        for link in restoring:
            restored = ', '.join(f'{name}={value:g}' for name, value, _ in link.restore_plan()
                                 if name not in link.restoring)
            if link.restoring:
                lines.append(f'{link.name}: failsafe parameters NOT read back as restored '
                             f'within {self.get_parameter("restore_timeout").value:g} s: '
                             f'{", ".join(link.restoring)}' +
                             (f' (restored: {restored})' if restored else ''))
            else:
                lines.append(f'{link.name}: failsafe parameters restored: {restored}')
        return lines

    def destroy_node(self):
        for link in getattr(self, 'links', []):
            link.close()
        return super().destroy_node()


def _leave(node):
    try:
        for line in node.leave_vehicles():
            print(f'mavlink_bridge: {line}', file=sys.stderr, flush=True)
    except KeyboardInterrupt:       # a second Ctrl-C: leave now
        pass


def main(args=None):
    errors = (ValueError, ParameterException, NameValidationException)
    return ros.run_node('mavlink_bridge', MavlinkBridge, args, errors=errors, rclpy_signals=True,
                        spin_errors=errors, finish=_leave)


if __name__ == '__main__':
    raise SystemExit(main())
