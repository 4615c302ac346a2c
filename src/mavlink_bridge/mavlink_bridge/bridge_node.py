"""The MAVLink bridge node: one process, one link per vehicle of the team.

Per drone ``d`` (names from ``formation_core.topics``):

- subscribes ``/<d>/setpoint/accel`` (geometry_msgs/AccelStamped, ENU kinematic acceleration,
  frame ``world``, sensor-data QoS) and forwards it as SET_POSITION_TARGET_LOCAL_NED (with a
  fixed heading: ``yaws`` or the vehicle's own) while the vehicle accepts setpoints;
  non-finite values or another frame are rejected and never sent;
- publishes ``/<d>/mavlink/state`` (formation_msgs/VehicleState, reliable, depth 1) at
  ``state_publish_rate`` and on every change, and ``/<d>/mavlink/odom`` (nav_msgs/Odometry,
  LOCAL_POSITION_NED and ATTITUDE in ENU, sensor-data QoS) on every LOCAL_POSITION_NED;
- serves ``/<d>/arm`` (std_srvs/SetBool), ``/<d>/set_setpoint_mode`` (std_srvs/Trigger:
  GUIDED on ArduPilot, OFFBOARD on PX4), ``/<d>/takeoff`` (formation_msgs/Takeoff) and
  ``/<d>/land`` (std_srvs/Trigger); each answers when the COMMAND_ACK arrives or the timeout
  passes. The callbacks are coroutines awaiting futures that the I/O timer resolves, so a
  vehicle that never answers blocks nothing.

One timer (``io_rate``) drains every readable link without blocking (``select`` with a zero
timeout), sends heartbeats and the setpoint floor, and resolves the futures.
"""

from functools import partial
import math
import select
import sys
import time

from formation_core import mavlink as mav
from formation_core import topics
from formation_core.mavlink import mavlink
from formation_core.ned import quaternion_from_euler, rotation_from_euler
from formation_core.team import default_team, check_drone_names
from formation_msgs.msg import VehicleState
from formation_msgs.srv import Takeoff
from geometry_msgs.msg import AccelStamped
import numpy as np
from nav_msgs.msg import Odometry
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import (NameValidationException, ParameterException,
                              ParameterUninitializedException)
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.task import Future
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from std_srvs.srv import SetBool, Trigger

from mavlink_bridge.link import CommandResult, LinkConfig, VehicleLink

STATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
SETPOINT_QOS = qos_profile_sensor_data
ODOM_QOS = qos_profile_sensor_data
ACCEPTED_FRAMES = ('', topics.WORLD_FRAME)
#: Parameters that can change while the bridge runs (the others are read-only).
_LIVE = ('link_timeout', 'command_timeout', 'command_retries', 'setpoint_timeout',
         'min_setpoint_rate', 'readiness_grace')


def _fixed():
    return ParameterDescriptor(read_only=True)


class MavlinkBridge(Node):
    """ROS 2 side of the team's MAVLink links (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('mavlink_bridge', **kwargs)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.declare_parameter('drones', ['drone_0'], _fixed())
        self.declare_parameter('urls', Parameter.Type.STRING_ARRAY, _fixed())
        self.declare_parameter('sysids', Parameter.Type.INTEGER_ARRAY, _fixed())
        self.declare_parameter('compids', Parameter.Type.INTEGER_ARRAY, _fixed())
        self.declare_parameter('yaws', Parameter.Type.DOUBLE_ARRAY, _fixed())
        self.declare_parameter('system_id', 255, _fixed())
        self.declare_parameter('component_id', mavlink.MAV_COMP_ID_MISSIONPLANNER, _fixed())
        self.declare_parameter('signing_key_file', '', _fixed())
        self.declare_parameter('link_timeout', 3.0)
        self.declare_parameter('command_timeout', 3.0)
        self.declare_parameter('command_retries', 2)
        self.declare_parameter('setpoint_timeout', 0.5)
        self.declare_parameter('min_setpoint_rate', 4.0)
        self.declare_parameter('telemetry_rate', 10.0, _fixed())
        self.declare_parameter('state_rate', 2.0, _fixed())
        self.declare_parameter('readiness_grace', 2.0)
        self.declare_parameter('reconnect_delay', 2.0, _fixed())
        self.declare_parameter('px4_prestream', 1.0)
        self.declare_parameter('io_rate', 50.0, _fixed())
        self.declare_parameter('state_publish_rate', 1.0, _fixed())

        names = list(self.get_parameter('drones').value)
        team = default_team(len(names))
        urls = list(self._array('urls') or [d.mavlink_url for d in team.drones])
        sysids = list(self._array('sysids') or [d.sysid for d in team.drones])
        compids = list(self._array('compids') or [1] * len(names))
        yaws = list(self._array('yaws') or [None] * len(names))
        for what, values in (('urls', urls), ('sysids', sysids), ('compids', compids),
                             ('yaws', yaws)):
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

        now = time.monotonic()
        self.links = []
        try:
            for name, url, sysid, compid, yaw in zip(names, urls, sysids, compids, yaws):
                link = VehicleLink(name, url, sysid, self.config, compid, yaw)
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
        self._odom = [Odometry() for _ in self.links]
        for msg, link in zip(self._odom, self.links):
            msg.header.frame_id = topics.WORLD_FRAME
            msg.child_frame_id = f'{link.name}/base_link'
        self.service_group = ReentrantCallbackGroup()
        # no QoS event handlers: rclpy waits on one per publisher and subscription, and with
        # a hundred drones those waitables cost several ms per executor wake-up
        quiet_pub = dict(event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        quiet_sub = dict(event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        for link in self.links:
            name = link.name
            self.state_publishers.append(self.create_publisher(
                VehicleState, topics.mavlink_state(name), STATE_QOS, **quiet_pub))
            self.odom_publishers.append(self.create_publisher(
                Odometry, topics.mavlink_odom(name), ODOM_QOS, **quiet_pub))
            self.create_subscription(AccelStamped, topics.setpoint_accel(name),
                                     lambda msg, link=link: self._on_setpoint(link, msg),
                                     SETPOINT_QOS, **quiet_sub)
            # partial() of a coroutine function stays one: the executor awaits it. The
            # reentrant group lets the node's timer and subscriptions run while a call waits
            group = self.service_group
            self.create_service(SetBool, topics.arm_service(name), partial(self._arm, link),
                                callback_group=group)
            self.create_service(Trigger, topics.mode_service(name),
                                partial(self._setpoint_mode, link), callback_group=group)
            self.create_service(Takeoff, topics.takeoff_service(name),
                                partial(self._takeoff, link), callback_group=group)
            self.create_service(Trigger, topics.land_service(name), partial(self._land, link),
                                callback_group=group)
        self.io_timer = self.create_timer(1.0 / self.get_parameter('io_rate').value, self._io)
        self.state_timer = self.create_timer(
            1.0 / self.get_parameter('state_publish_rate').value, self._publish_all_states)
        self.get_logger().info(
            f'bridging {len(self.links)} vehicle(s) as sysid {self.config.own_sysid}/'
            f'{self.config.own_compid}' + (', signing' if self.config.signing_key else '') +
            ': ' + ', '.join(f'{k.name}={k.url}#{k.sysid}' for k in self.links))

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
                          signing_key=signing_key)

    def _check_parameters(self, parameters):
        for parameter in parameters:
            name, value = parameter.name, parameter.value
            problem = None
            if name in ('link_timeout', 'command_timeout', 'setpoint_timeout', 'reconnect_delay',
                        'px4_prestream'):
                if not (isinstance(value, float) and math.isfinite(value) and value > 0.0):
                    problem = 'must be a float > 0 (s)'
            elif name == 'min_setpoint_rate':
                if not (isinstance(value, float) and math.isfinite(value) and value >= 2.0):
                    problem = 'must be a float >= 2.0 (Hz): PX4 leaves OFFBOARD below 2 Hz'
            elif name in ('telemetry_rate', 'state_rate'):
                if not (isinstance(value, float) and math.isfinite(value) and value >= 0.0):
                    problem = 'must be a float >= 0 (Hz, 0 = do not ask)'
            elif name == 'readiness_grace':
                if not (isinstance(value, float) and math.isfinite(value) and value >= 0.0):
                    problem = 'must be a float >= 0 (s)'
            elif name == 'yaws' and value is not None:
                if not all(math.isfinite(v) for v in value):
                    problem = 'entries must be finite headings (rad, ENU)'
            elif name in ('io_rate', 'state_publish_rate'):
                if not (isinstance(value, float) and math.isfinite(value) and value > 0.0):
                    problem = 'must be a float > 0 (Hz)'
            elif name == 'command_retries':
                if not (isinstance(value, int) and 0 <= value <= 10):
                    problem = 'must be an integer in 0..10'
            elif name == 'system_id':
                if not (isinstance(value, int) and 1 <= value <= 255):
                    problem = 'must be an integer in 1..255'
            elif name == 'component_id':
                if not (isinstance(value, int) and 0 <= value <= 255):
                    problem = 'must be an integer in 0..255'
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
            updated = {p.name: p.value for p in parameters}
            try:
                config = LinkConfig(**{**self.config.__dict__, **{
                    k: v for k, v in updated.items() if k in _LIVE}})
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
            self.config = config
            for link in self.links:
                link.configure(config)
        return SetParametersResult(successful=True)

    # --- the I/O loop ---------------------------------------------------------------------
    def _io(self):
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
            if self._state_key(link) != self._published.get(index):
                self._publish_state(index, link, now)

    def _log_events(self, link):
        logger = self.get_logger()
        for level, text in link.events:
            line = f'{link.name}: {text}'
            if level == 'error':        # one call site per severity (rclpy requires it)
                logger.error(line)
            elif level == 'warn':
                logger.warning(line)
            else:
                logger.info(line)
        link.events.clear()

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
    def _on_setpoint(self, link, msg):
        now = time.monotonic()
        frame = msg.header.frame_id
        a = msg.accel.linear
        values = (a.x, a.y, a.z)
        if frame not in ACCEPTED_FRAMES:
            link.reject_setpoint(f'frame {frame!r}, expected {topics.WORLD_FRAME!r}', now)
        elif not all(math.isfinite(v) for v in values):
            link.reject_setpoint(f'non-finite acceleration {values}', now)
        else:
            link.offer_setpoint(values, now)
        self._log_events(link)

    def _publish_odom(self, index, link):
        t = link.telemetry
        msg = self._odom[index]              # reused: building an Odometry costs more
        msg.header.stamp = self.get_clock().now().to_msg()
        p = msg.pose.pose.position
        p.x, p.y, p.z = (float(v) for v in t.position)
        velocity = np.asarray(t.velocity, dtype=float)
        if t.attitude is not None:
            q = msg.pose.pose.orientation
            q.x, q.y, q.z, q.w = (float(v) for v in quaternion_from_euler(*t.attitude))
            w = msg.twist.twist.angular
            w.x, w.y, w.z = (float(v) for v in t.rates)
            # nav_msgs/Odometry: the twist is in child_frame_id (the FLU body)
            velocity = rotation_from_euler(*t.attitude).T @ velocity
        v = msg.twist.twist.linear
        v.x, v.y, v.z = (float(c) for c in velocity)
        self.odom_publishers[index].publish(msg)

    def _state_key(self, link):
        return (link.connected, link.autopilot, link.mode, link.armed, link.setpoint_mode,
                link.landed_state, link.accepting, link.stream.holding, link.message)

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
        self.state_publishers[index].publish(msg)
        self._published[index] = self._state_key(link)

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

    async def _arm(self, link, request, response):
        verb = 'arm' if request.data else 'disarm'
        timeout = self._timeout()
        refusal = link.refuse_command(time.monotonic())
        note = ''
        if refusal is None and request.data:
            refusal, note = await self._wait_ready(link, timeout)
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
            refusal, note = await self._wait_ready(link, timeout)
        param7 = altitude
        if refusal is None and link.autopilot == mav.AUTOPILOT_PX4:
            if link.home_amsl is None:
                refusal = ('no HOME_POSITION from the vehicle yet (PX4 takes the takeoff '
                           'altitude above mean sea level)')
            else:
                param7 = link.home_amsl + altitude
        if refusal is not None:
            response.success, response.message = False, f'takeoff {link.name}: {refusal}'
            return response
        nan = float('nan')
        result = await self._command(link, mavlink.MAV_CMD_NAV_TAKEOFF,
                                     [0.0, 0.0, 0.0, nan, nan, nan, param7], timeout)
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

    def destroy_node(self):
        for link in getattr(self, 'links', []):
            link.close()
        return super().destroy_node()


def main(args=None):
    rclpy.init(args=args)
    node = None
    status = 0
    try:
        node = MavlinkBridge()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException, NameValidationException) as error:
        print(f'mavlink_bridge: {error}', file=sys.stderr, flush=True)
        status = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    raise SystemExit(main())
