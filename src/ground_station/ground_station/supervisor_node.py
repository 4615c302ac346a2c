"""The supervisor node: health watchdog, team hold and the team commands.

Per drone ``d`` it listens to ``/<d>/tracking`` (the controller is alive), ``/<d>/uwb/pose``
(the pose stream), ``/<d>/mavlink/state`` and ``/<d>/mavlink/odom`` (the bridge and its link),
and team-wide to the goals, trajectories and plan statuses (which switches exist). A timer at
``rate`` Hz judges the team (:class:`ground_station.supervisor.Watchdog`); when the team must
hold it publishes a ``formation_msgs/TeamHold`` on ``topics.TEAM_HOLD`` (reliable,
transient-local) at once, in the same timer tick. ``formation_msgs/TeamHealth`` goes out on
``topics.HEALTH`` (reliable, transient-local) at ``health_rate`` and on every change.

Team services (coroutines in a reentrant group, so the watchdog never waits for them):
``topics.TAKEOFF`` (formation_msgs/TeamTakeoff), ``topics.LAND``, ``topics.HOLD`` and
``topics.EMERGENCY_LAND`` (formation_msgs/TeamCommand); each calls the bridge's per-drone
services and names the drones that did not comply.

The same commands, ``status`` and ``switch`` are served on a UNIX-domain socket
(:func:`formation_core.topics.supervisor_socket` of the ROS domain), one JSON object per line
each way, so the ``formation`` command reaches a running supervisor without ROS start-up or
DDS discovery (:mod:`ground_station.operator`). The ROS services remain the contract.
"""

from functools import partial
import json
import math
import socket
import sys
import threading
import time

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.task import Future
from rcl_interfaces.msg import SetParametersResult

from formation_core import cdr, ros, topics
from formation_core.conversions import seconds_stamp, stamp_seconds
from formation_core.team import check_drone_names
from formation_msgs.msg import (DroneHealth, FormationGoals, PlanStatus, TeamHealth, TeamHold,
                                TrackingStatus, TrajectorySet, VehicleState)
from formation_msgs.srv import SwitchFormation, TeamCommand, TeamTakeoff, Takeoff
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
from std_srvs.srv import SetBool, Trigger

from ground_station.operator import domain_id
from ground_station.supervisor import (stacked_pairs, TrackingReport, VehicleReport, Watchdog,
                                       WatchdogConfig)

LATCHED = ros.LATCHED
STATE_QOS = ros.STATUS      # depth 10: every drone's state, none dropped
STATUS_QOS = ros.STATUS
HOLD_MODES = {'plan': TeamHold.MODE_PLAN, 'brake': TeamHold.MODE_BRAKE}
#: After the supervisor's own timer stalled, s to wait before judging again (the queue drains).
STALL_SETTLE = 0.25
_TRACKING = {TrackingStatus.STATE_HOLD: 'hold', TrackingStatus.STATE_TRACKING: 'tracking',
             TrackingStatus.STATE_FINISHED: 'finished', TrackingStatus.STATE_STALE: 'stale'}
_LANDED = {VehicleState.LANDED_STATE_ON_GROUND: 'ground', VehicleState.LANDED_STATE_IN_AIR: 'air',
           VehicleState.LANDED_STATE_TAKEOFF: 'takeoff',
           VehicleState.LANDED_STATE_LANDING: 'landing'}

# parameter name -> (default, description, range or None); read-only unless in _LIVE
_P, _N = ros.POSITIVE, ros.NON_NEGATIVE
PARAMETERS = {
    'drones': (['drone_0'], 'the team, in order (read-only)', None),
    'radius': (0.75, 'vehicle radius for the landing columns, m', _P),
    'half_height': (1.0, 'vehicle half-height, m', _P),
    'rate': (50.0, "watchdog rate, Hz (the controllers' control rate)", _P),
    'health_rate': (5.0, 'TeamHealth publication rate, Hz (and on every change)', _P),
    'controller_timeout': (0.3, 'a controller silent this long is unhealthy, s', _P),
    'pose_timeout': (0.5, 'a pose stream silent this long is unhealthy, s', _P),
    'link_timeout': (0.5, 'bridge telemetry silent this long is a lost link, s', _P),
    'state_timeout': (3.0, 'a bridge vehicle state this old is a lost link, s', _P),
    'grace': (2.0, 'after start, streams never heard are not faults for this long, s', _N),
    'start_tolerance': (0.75, 'a new plan must start every drone this close to where it is, m',
                        _P),
    'min_pose_rate': (0.0, 'fewest UWB poses per second of a healthy drone, Hz (0: no rule)',
                      _N),
    'min_setpoint_rate': (0.0, "fewest setpoints per second of a healthy drone's controller, "
                               'Hz (0: no rule)', _N),
    'rate_window': (3.0, 'min_pose_rate and min_setpoint_rate count over this many seconds, s',
                    _P),
    'land_after': (5.0, 'an airborne team whose rates stay below min_pose_rate or '
                        'min_setpoint_rate this long is landed, s (0: never, only held)', _N),
    'hold_mode': ('plan', 'how a team hold stops a flying plan: plan (along it) or brake', None),
    'stop_time': (1.0, 'length of the stop ramp of a team hold, s', _P),
    'command_timeout': (10.0, 'how long a bridge service call may take, s', _P),
    'takeoff_timeout': (90.0, 'how long a team takeoff waits for every drone to hover, s', _P),
    'hold_confirm_timeout': (0.5, 'how long a hold waits for every controller to confirm, s',
                             _P),
    'socket': (True, 'serve the formation command on the UNIX socket of the ROS domain', None),
}
_LIVE = ('controller_timeout', 'pose_timeout', 'link_timeout', 'state_timeout', 'grace',
         'start_tolerance', 'min_pose_rate', 'min_setpoint_rate', 'rate_window', 'land_after',
         'hold_mode', 'stop_time', 'command_timeout', 'takeoff_timeout',
         'hold_confirm_timeout', 'health_rate')


def _check(name, value):
    """Why ``value`` is not acceptable for parameter ``name``, or None.

    Only what a descriptor range cannot say (the numbers' ranges are in the descriptors).
    """
    if name == 'drones':
        try:
            check_drone_names(value)
        except ValueError as error:
            return f'drones: {error}'
    elif name == 'hold_mode':
        if value not in HOLD_MODES:
            return f'hold_mode must be one of {", ".join(HOLD_MODES)}, got {value!r}'
    return None


class Supervisor(Node):
    """Health watchdog, team hold and team commands (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('supervisor', **kwargs)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        for name, (default, description, limits) in PARAMETERS.items():
            ros.declare(self, name, default, description, range=limits,
                        read_only=name not in _LIVE)
        self.names = list(self.get_parameter('drones').value)
        self.lock = threading.RLock()
        self.watchdog = Watchdog(self.names, self._watchdog_config(), self.now())
        self.started = time.monotonic()
        self.last_health = None
        self.last_health_time = -math.inf
        self.vehicle_states = {}
        self.hold_message = None
        self.last_tick = None
        self.judge_after = -math.inf
        #: the watchdog's landing of a team short of its rates, while it runs
        self.rate_land_task = None
        self.group = ReentrantCallbackGroup()
        self.add_post_set_parameters_callback(self.on_parameters_set)

        self.hold_publisher = self.create_publisher(TeamHold, topics.TEAM_HOLD, LATCHED)
        self.health_publisher = self.create_publisher(TeamHealth, topics.HEALTH, LATCHED)
        # no QoS event handlers on the per-drone streams: each is one more waitable in every
        # executor wake-up (py-spy on a 50-drone show: a third of this node's time was the
        # wait set, 200 subscriptions with their handlers), as flight_sim and the bridge do
        quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
        # the per-drone streams are taken by the watchdog timer (formation_core.ros.take_all),
        # with the time the middleware received each message, instead of one executor
        # callback per message: 4 N subscriptions the executor never waits on
        # (a second of every stream queued: a stalled tick still counts every pose)
        taken = dict(event_callbacks=quiet, callback_group=ros.TakenInTimer())
        sensor = ros.sensor(50)
        # An empty take costs about as much as a full one, so each stream is taken every
        # ``every`` ticks, about as often as it carries messages: poses (50 Hz) every tick,
        # tracking status and odometry (10-50 Hz) every 2nd (40 ms late at most, against the
        # 0.3 s controller timeout), vehicle states (1-10 Hz) every 5th. Receipt times are
        # the middleware's, so a later take makes nothing look older.
        # Odometry is only a sign of life: taken serialized, never decoded (the setpoint
        # rate comes from the tracking status's count of published setpoints);
        # poses are taken serialized and only their position read (formation_core.cdr).
        #: (every, drone, subscription, raw, handler(name, msg, received s))
        self.streams = []
        self.ticks = 0
        for name in self.names:
            for every, msg_type, topic, handler, qos, raw in (
                    (2, TrackingStatus, topics.tracking(name), self.on_tracking, sensor, False),
                    (1, PoseStamped, topics.uwb_pose(name), self.on_pose_data, sensor, True),
                    (2, Odometry, topics.mavlink_odom(name), self.on_odom, sensor, True),
                    (5, VehicleState, topics.mavlink_state(name), self.on_vehicle_state,
                     STATE_QOS, False)):
                subscription = self.create_subscription(
                    msg_type, topic, partial(handler, name), qos, **taken)
                self.streams.append((every, name, subscription, raw, handler))
        self.create_subscription(FormationGoals, topics.GOALS, self.on_goals, LATCHED)
        self.create_subscription(TrajectorySet, topics.TRAJECTORIES, self.on_trajectories,
                                 LATCHED)
        self.create_subscription(PlanStatus, topics.PLAN_STATUS, self.on_plan_status,
                                 STATUS_QOS)
        # The service clients (4 per drone, and the switch) live on a node of their own,
        # spun by an executor in a thread of its own: in this node's executor they were 200
        # entities of the wait set it rebuilds at every wake (45 % of this process's CPU at
        # 50 drones, py-spy), for calls made only by team commands. ``call`` polls their
        # futures, so no callback of theirs runs in this node's executor.
        self.clients_node = Node(f'{self.get_name()}_clients', context=self.context,
                                 start_parameter_services=False)
        clients = self.clients_node
        self.bridge = {name: {
            'mode': clients.create_client(Trigger, topics.mode_service(name)),
            'arm': clients.create_client(SetBool, topics.arm_service(name)),
            'takeoff': clients.create_client(Takeoff, topics.takeoff_service(name)),
            'land': clients.create_client(Trigger, topics.land_service(name)),
        } for name in self.names}
        self.switch_client = clients.create_client(SwitchFormation, topics.SWITCH)
        self.clients_executor = SingleThreadedExecutor(context=self.context)
        self.clients_executor.add_node(clients)
        self.clients_thread = threading.Thread(target=self._spin_clients,
                                               name='supervisor-clients', daemon=True)
        self.clients_thread.start()
        self.create_service(TeamTakeoff, topics.TAKEOFF, self.on_takeoff,
                            callback_group=self.group)
        self.create_service(TeamCommand, topics.LAND, partial(self.on_command, 'land'),
                            callback_group=self.group)
        self.create_service(TeamCommand, topics.HOLD, partial(self.on_command, 'hold'),
                            callback_group=self.group)
        self.create_service(TeamCommand, topics.EMERGENCY_LAND,
                            partial(self.on_command, 'emergency'), callback_group=self.group)
        self.timer = self.create_timer(1.0 / self.get_parameter('rate').value, self.on_timer)
        self.server = None
        if self.get_parameter('socket').value:
            self.server = SocketServer(self, topics.supervisor_socket(domain_id()))
        self.get_logger().info(
            f'supervising {len(self.names)} drones ({", ".join(self.names)}): controller '
            f'{self.value("controller_timeout"):g} s, pose {self.value("pose_timeout"):g} s, '
            f'link {self.value("link_timeout"):g} s; hold mode {self.value("hold_mode")}'
            + (f'; operator socket for ROS domain {domain_id()}' if self.server else ''))

    # parameters ----------------------------------------------------------------------------
    def value(self, name):
        return self.get_parameter(name).value

    def _watchdog_config(self, overrides=None):
        values = {name: self.value(name) for name in (
            'controller_timeout', 'pose_timeout', 'link_timeout', 'state_timeout', 'grace',
            'start_tolerance', 'min_pose_rate', 'min_setpoint_rate', 'rate_window',
            'land_after')}
        values.update(overrides or {})
        return WatchdogConfig(**values)

    def on_set_parameters(self, parameters):
        """Validate a change: each value, then the watchdog configuration it makes."""
        overrides = {}
        for parameter in parameters:
            reason = _check(parameter.name, parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            if parameter.name in WatchdogConfig.__dataclass_fields__:
                overrides[parameter.name] = parameter.value
        if overrides and hasattr(self, 'watchdog'):
            try:
                self._watchdog_config(overrides)
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def on_parameters_set(self, parameters):
        """Post-set: the watchdog takes the accepted configuration."""
        if hasattr(self, 'watchdog') and any(
                p.name in WatchdogConfig.__dataclass_fields__ for p in parameters):
            config = self._watchdog_config()
            with self.lock:
                self.watchdog.config = config

    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    # inputs --------------------------------------------------------------------------------
    def take_streams(self, now):
        """Take the queued per-drone messages due this tick into the watchdog, at their
        receipt times."""
        sim_time = ros.sim_time_active(self.get_clock())
        self.ticks += 1
        with self.lock:
            for period, name, subscription, raw, handler in self.streams:
                if self.ticks % period == 0:
                    for msg, received_ns in ros.take_all(subscription, raw=raw):
                        handler(name, msg, ros.receipt_seconds(received_ns, now, sim_time))

    def on_tracking(self, name, msg, now):
        report = TrackingReport(msg.state, msg.switch_id, msg.position_error_norm, msg.s_dot,
                                msg.stale_pose, msg.acting, msg.hold_id, msg.refused_switch_id,
                                stamp_seconds(msg.header.stamp), msg.setpoints)
        with self.lock:
            self.watchdog.on_tracking(name, now, report)

    def on_pose_data(self, name, data, now):
        """A pose taken serialized: its position read from the CDR bytes."""
        try:
            _, _, _, position = cdr.read_pose_stamped(data)
        except ValueError as error:
            self.get_logger().warning(f'{name}: ignoring a malformed pose: {error}',
                                      throttle_duration_sec=5.0)
            return
        with self.lock:
            self.watchdog.on_pose(name, now, position)

    def on_odom(self, name, msg, now):
        with self.lock:
            self.watchdog.on_odom(name, now)

    def on_vehicle_state(self, name, msg, now):
        report = VehicleReport(msg.connected, msg.armed, msg.mode, msg.landed_state,
                               msg.accepting_setpoints, msg.ready, msg.not_ready_reason,
                               float(msg.battery_voltage), int(msg.battery_remaining),
                               msg.message)
        with self.lock:
            self.watchdog.on_vehicle_state(name, now, report)

    def on_goals(self, msg):
        with self.lock:
            self.watchdog.on_goals(msg.switch_id, self.now(), msg.pattern)

    def on_plan_status(self, msg):
        with self.lock:
            self.watchdog.on_switch_id(msg.switch_id)

    def on_trajectories(self, msg):
        if not msg.check.safe:
            return
        first = {}
        from formation_core.conversions import curve_from_msg
        for trajectory in msg.trajectories:
            try:
                curve = curve_from_msg(trajectory)
                first[trajectory.drone] = curve.evaluate(curve.start)
            except ValueError:
                continue
        with self.lock:
            order = self.watchdog.on_trajectories(
                msg.switch_id, self.now(), stamp_seconds(msg.header.stamp), msg.duration,
                first, msg.pattern, msg.check.min_horizontal_separation)
        if order is not None:
            self.publish_hold(order)

    # the watchdog --------------------------------------------------------------------------
    def on_timer(self):
        now = self.now()
        self.take_streams(now)
        period = 1.0 / self.value('rate')
        if self.last_tick is not None and now - self.last_tick > max(3.0 * period, 0.1):
            # this process stalled (a loaded machine): the messages queued meanwhile are
            # older than they look; let the executor take them before judging again
            self.judge_after = now + STALL_SETTLE
            self.get_logger().warning(f'the supervisor stalled for {now - self.last_tick:.2f} '
                                      f's; judging again in {STALL_SETTLE:g} s',
                                      throttle_duration_sec=10.0)
        self.last_tick = now
        if now < self.judge_after:
            return
        with self.lock:
            order = self.watchdog.update(now)
            land = self.watchdog.land_reason
            health = self.health_message(now)
        if order is not None:
            self.publish_hold(order)
        if land is not None and (self.rate_land_task is None or self.rate_land_task.done()):
            self.get_logger().error(f'LANDING THE TEAM: {land}')
            self.rate_land_task = self.executor.create_task(self.rate_land, land)
        key = [(h.drone, h.healthy, h.problem.split(' for ')[0]) for h in health.drones]
        if key != self.last_health or now - self.last_health_time >= \
                1.0 / self.value('health_rate'):
            self.health_publisher.publish(health)
            self.last_health, self.last_health_time = key, now

    def health_message(self, now):
        msg = TeamHealth()
        msg.header.stamp = seconds_stamp(now)
        msg.hold_id = self.watchdog.hold_id
        for name in self.names:
            h = self.watchdog.health[name]
            msg.drones.append(DroneHealth(
                drone=name, healthy=h.healthy, controller_ok=h.controller_ok,
                pose_ok=h.pose_ok, link_ok=h.link_ok, flying=h.flying,
                controller_age=h.controller_age, pose_age=h.pose_age, link_age=h.link_age,
                state_age=h.state_age, problem=h.problem))
        msg.healthy = all(d.healthy for d in msg.drones)
        msg.message = '; '.join(f'{d.drone}: {d.problem}' for d in msg.drones if not d.healthy)
        return msg

    def publish_hold(self, order):
        msg = TeamHold(hold_id=order.hold_id, switch_id=order.switch_id,
                       mode=HOLD_MODES[self.value('hold_mode')],
                       stop_time=float(self.value('stop_time')), reason=order.reason,
                       drones=list(order.drones))
        msg.header.stamp = seconds_stamp(order.stamp)
        self.hold_publisher.publish(msg)
        self.hold_message = msg
        self.get_logger().warning(f'TEAM HOLD {order.hold_id} (switches up to '
                                  f'{order.switch_id}): {order.reason}')

    def hold(self, reason, drones=()):
        """Order a team hold now; returns the HoldOrder."""
        with self.lock:
            order = self.watchdog.order(self.now(), reason, drones)
        self.publish_hold(order)
        return order

    # waiting inside coroutines ---------------------------------------------------------------
    async def sleep(self, seconds):
        future = Future()
        timer = self.create_timer(max(seconds, 1e-3), lambda: future.done() or
                                  future.set_result(True), callback_group=self.group)
        try:
            await future
        finally:
            timer.cancel()
            self.destroy_timer(timer)

    async def wait_until(self, predicate, timeout, step=0.02):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() >= deadline:
                return False
            await self.sleep(step)
        return True

    async def call(self, client, request, timeout):
        """Call a service; returns (response or None, why not)."""
        if not await self.wait_until(client.service_is_ready, min(timeout, 2.0)):
            return None, f'{client.srv_name} is not available (is mavlink_bridge running?)'
        future = client.call_async(request)
        if not await self.wait_until(future.done, timeout):
            client.remove_pending_request(future)
            return None, f'no answer from {client.srv_name} within {timeout:g} s'
        return future.result(), ''

    # team commands ---------------------------------------------------------------------------
    def _snapshot(self):
        with self.lock:
            return ({n: self.watchdog.health.get(n) for n in self.names},
                    {n: self.watchdog.drones[n].vehicle for n in self.names},
                    {n: self.watchdog.drones[n].robust_position() for n in self.names})

    async def team_hold(self, reason='operator'):
        order = self.hold(f'operator hold: {reason}' if reason else 'operator hold')
        timeout = self.value('hold_confirm_timeout')

        def confirmed(name):
            record = self.watchdog.drones[name]
            return record.tracking is not None and record.tracking.hold_id >= order.hold_id

        await self.wait_until(lambda: all(confirmed(n) for n in self.names), timeout)
        health, vehicles, _ = self._snapshot()
        failed, notes = [], []
        for name in self.names:
            if not confirmed(name):
                failed.append(name)
                notes.append(f'{name}: its controller did not confirm within {timeout:g} s'
                             + (f' ({health[name].problem})' if health[name] and
                                health[name].problem else ''))
            elif vehicles[name] is not None and vehicles[name].landed_state == \
                    VehicleState.LANDED_STATE_IN_AIR and not vehicles[name].accepting:
                failed.append(name)
                notes.append(f'{name}: in the air but not accepting setpoints (mode '
                             f'{vehicles[name].mode or "?"})')
        message = (f'team hold {order.hold_id}: every controller stops the plans up to switch '
                   f'{order.switch_id} and hovers')
        return not failed, message + ('; ' + '; '.join(notes) if notes else ''), failed

    async def _land_each(self, names, what):
        futures = {}
        for name in names:
            futures[name] = self.executor.create_task(
                self.call, self.bridge[name]['land'], Trigger.Request(),
                self.value('command_timeout'))
        failed, notes = [], []
        for name, task in futures.items():
            response, why = await task
            if response is None or not response.success:
                failed.append(name)
                notes.append(f'{name}: {why or response.message}')
        return failed, notes

    async def team_land(self, emergency=False, reason=''):
        what = 'emergency land' if emergency else 'land'
        order = self.hold(f'{what}' + (f': {reason}' if reason else ''))
        health, vehicles, positions = self._snapshot()
        airborne = [n for n in self.names if vehicles[n] is not None and
                    vehicles[n].landed_state != VehicleState.LANDED_STATE_ON_GROUND]
        known = [n for n in self.names if positions[n] is not None]
        stacked = stacked_pairs([positions[n] for n in known], known, self.value('radius'))
        refused, notes = [], []
        if not emergency:
            for lower, upper, distance in stacked:
                if upper in airborne and upper not in refused:
                    refused.append(upper)
                    notes.append(f'{upper}: not landed, it is above {lower} ({distance:.2f} m '
                                 'apart horizontally): switch to a flat formation first, or '
                                 'use formation emergency')
        to_land = [n for n in airborne if n not in refused]
        failed, more = await self._land_each(to_land, what)
        notes += more
        if emergency and stacked:
            notes.append('warning: stacked pairs land onto each other: ' + ', '.join(
                f'{upper} above {lower}' for lower, upper, _ in stacked))
        landing = [n for n in to_land if n not in failed]
        message = (f'{what}: team hold {order.hold_id}, '
                   f'{len(landing)} drone(s) landing ({", ".join(landing) or "none"})')
        if len(airborne) < len(self.names):
            message += f', {len(self.names) - len(airborne)} already on the ground'
        failed = refused + failed
        return not failed, message + ('; ' + '; '.join(notes) if notes else ''), failed

    async def rate_land(self, reason):
        """The watchdog's landing of a team whose rates stay short: a team land."""
        ok, message, _ = await self.team_land(reason=reason)
        (self.get_logger().warning if ok else self.get_logger().error)(message)

    async def team_takeoff(self, altitude, stagger=0.0, timeout=0.0):
        with self.lock:
            self.watchdog.taking_off = True
        try:
            return await self._team_takeoff(altitude, stagger, timeout)
        finally:
            with self.lock:
                self.watchdog.taking_off = False

    async def _team_takeoff(self, altitude, stagger, timeout):
        if not (math.isfinite(altitude) and altitude > 0.0):
            return False, f'altitude must be a finite height > 0 m, got {altitude}', []
        if not (math.isfinite(stagger) and stagger >= 0.0):
            return False, f'stagger must be a finite number >= 0 s, got {stagger}', []
        timeout = timeout if (math.isfinite(timeout) and timeout > 0.0) \
            else self.value('takeoff_timeout')
        health, vehicles, _ = self._snapshot()
        sick = [n for n in self.names if health[n] is None or not health[n].healthy]
        if sick:
            return False, 'takeoff refused: ' + '; '.join(
                f'{n}: {health[n].problem if health[n] else "not judged yet"}' for n in sick), sick
        # a new flight: no controller may fly a plan of the last one
        order = self.hold('takeoff: plans of the previous flight end')
        command_timeout = self.value('command_timeout')
        failed, notes = [], []
        grounded = [n for n in self.names if vehicles[n].landed_state !=
                    VehicleState.LANDED_STATE_IN_AIR]
        for name in self.names:
            if name not in grounded and not vehicles[name].accepting:
                # in the air in another mode (an autopilot failsafe, a pilot): back to the
                # setpoint mode, where it hovers under its controller
                response, why = await self.call(self.bridge[name]['mode'], Trigger.Request(),
                                                command_timeout)
                if response is None or not response.success:
                    failed.append(name)
                    notes.append(f'{name}: mode: {why or response.message}')
        for index, name in enumerate(grounded):
            if index and stagger:
                await self.sleep(stagger)
            clients = self.bridge[name]
            for key, request in (('mode', Trigger.Request()),
                                 ('arm', SetBool.Request(data=True)),
                                 ('takeoff', Takeoff.Request(altitude=float(altitude)))):
                response, why = await self.call(clients[key], request, command_timeout)
                if response is None or not response.success:
                    failed.append(name)
                    notes.append(f'{name}: {key}: {why or response.message}')
                    break
        flying = [n for n in self.names if n not in failed]

        def hovering():
            return all(self.watchdog.drones[n].vehicle is not None
                       and self.watchdog.drones[n].vehicle.landed_state ==
                       VehicleState.LANDED_STATE_IN_AIR
                       and self.watchdog.drones[n].vehicle.accepting for n in flying)

        if not await self.wait_until(hovering, timeout, step=0.1):
            late = [n for n in flying if not (
                self.watchdog.drones[n].vehicle.landed_state ==
                VehicleState.LANDED_STATE_IN_AIR and self.watchdog.drones[n].vehicle.accepting)]
            failed += late
            notes += [f'{n}: not hovering and accepting setpoints within {timeout:g} s'
                      for n in late]
        message = (f"takeoff to {altitude:g} m (hold {order.hold_id} ended the last flight's "
                   f'plans): {len(self.names) - len(failed)} of {len(self.names)} drones '
                   'hovering and accepting setpoints')
        return not failed, message + ('; ' + '; '.join(notes) if notes else ''), failed

    async def switch(self, fields, timeout):
        request = SwitchFormation.Request()
        for key, value in fields.items():
            if key == 'center':
                request.center = Point(**dict(zip('xyz', value)))
            elif key == 'polygon':
                request.polygon = [Point(x=float(x), y=float(y)) for x, y in value]
            else:
                setattr(request, key, value)
        response, why = await self.call(self.switch_client, request, timeout)
        if response is None:
            # a server killed a moment ago still looks available (DDS forgets it only when
            # its lease ends): the call then goes unanswered
            why = why.replace(' (is mavlink_bridge running?)', '')
            return {'ok': False, 'message': f'{why} (is pattern_server running?)'}
        return {'ok': bool(response.accepted), 'message': response.message,
                'switch_id': int(response.switch_id), 'duration': float(response.duration),
                'min_separation': float(response.min_separation)}

    # ROS services ------------------------------------------------------------------------------
    async def on_command(self, kind, request, response):
        if kind == 'hold':
            result = await self.team_hold(request.reason)
        else:
            result = await self.team_land(kind == 'emergency', request.reason)
        response.success, response.message, response.failed = result[0], result[1], result[2]
        return response

    async def on_takeoff(self, request, response):
        result = await self.team_takeoff(request.altitude, request.stagger, request.timeout)
        response.success, response.message, response.failed = result[0], result[1], result[2]
        return response

    # status --------------------------------------------------------------------------------
    def status(self):
        """The team's state as one JSON-able dict (what ``formation status`` prints)."""
        now = self.now()
        with self.lock:
            watchdog = self.watchdog
            drones = []
            for name in self.names:
                record, health = watchdog.drones[name], watchdog.health.get(name)
                vehicle, tracking = record.vehicle, record.tracking
                position = record.robust_position()
                drones.append({
                    'drone': name,
                    'healthy': bool(health and health.healthy),
                    'problem': health.problem if health else 'not judged yet',
                    'position': None if position is None else [float(v) for v in position],
                    'link': None if vehicle is None else (
                        'up' if health and health.link_ok else 'lost'),
                    'link_problem': '' if health is None or health.link_ok else
                    next((p for p in health.problem.split('; ') if 'link' in p or
                          'vehicle state' in p), ''),
                    'armed': None if vehicle is None else vehicle.armed,
                    'mode': None if vehicle is None else vehicle.mode,
                    'landed': None if vehicle is None else _LANDED.get(vehicle.landed_state, '?'),
                    'accepting': None if vehicle is None else vehicle.accepting,
                    'ready': None if vehicle is None else vehicle.ready,
                    'not_ready_reason': '' if vehicle is None else vehicle.not_ready_reason,
                    'battery_voltage': None if vehicle is None or
                    not math.isfinite(vehicle.battery_voltage) else vehicle.battery_voltage,
                    'battery_remaining': None if vehicle is None or vehicle.battery_remaining < 0
                    else vehicle.battery_remaining,
                    'tracking': None if tracking is None or not (
                        health and health.controller_ok) else _TRACKING.get(tracking.state, '?'),
                    'acting': None if tracking is None else tracking.acting,
                    'error': None if tracking is None or not tracking.acting or
                    not math.isfinite(tracking.error) else tracking.error,
                    's_dot': None if tracking is None or not math.isfinite(tracking.s_dot)
                    else tracking.s_dot,
                })
            plan = watchdog.current_plan()
            hold = watchdog.last_hold
            pattern = None
            if plan is not None:
                pattern = {'switch_id': plan.switch_id, 'pattern': plan.pattern,
                           'start': plan.start, 'duration': plan.duration,
                           'min_separation': plan.min_separation,
                           # a hold after the plan ended did not stop it
                           'held': hold is not None and plan.switch_id <= hold.switch_id
                           and hold.stamp < plan.start + plan.duration,
                           'refused': plan.refused}
            return {'now': now, 'source': 'supervisor', 'uptime': time.monotonic() - self.started,
                    'healthy': watchdog.team_healthy(), 'drones': drones, 'pattern': pattern,
                    'hold': None if hold is None else {
                        'hold_id': hold.hold_id, 'stamp': hold.stamp, 'reason': hold.reason,
                        'switch_id': hold.switch_id}}

    def _spin_clients(self):
        """The clients' executor (its own thread) until it is shut down."""
        try:
            self.clients_executor.spin()
        except (ExternalShutdownException, _rclpy.RCLError):
            pass            # the context shut down (Ctrl-C): the node is going away

    def destroy_node(self):
        if self.server is not None:
            self.server.close()
            self.server = None
        if getattr(self, 'clients_executor', None) is not None:
            self.clients_executor.shutdown(timeout_sec=2.0)
            self.clients_thread.join(timeout=2.0)
            self.clients_node.destroy_node()
            self.clients_executor = None
        return super().destroy_node()


class SocketServer:
    """The supervisor's operator socket: one thread accepting, one thread per connection.

    A request is one JSON object on one line: ``{"op": OP, ...}`` with OP ``status``,
    ``hold``, ``land``, ``emergency``, ``takeoff`` (``altitude``, ``stagger``, ``timeout``) or
    ``switch`` (``fields``, ``timeout``); the answer is one JSON object on one line with at
    least ``ok`` and ``message``. Commands run as tasks of the node's executor, exactly what
    the ROS services run.
    """

    def __init__(self, node, address):
        self.node = node
        self.address = address
        self.socket = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            self.socket.bind(address)
        except OSError as error:
            self.socket.close()
            raise RuntimeError(f'another supervisor already serves this ROS domain '
                               f'({address[1:].decode()}: {error.strerror})') from None
        self.socket.listen(16)
        self.closed = False
        self.thread = threading.Thread(target=self._accept, name='operator-socket',
                                       daemon=True)
        self.thread.start()

    def close(self):
        self.closed = True
        try:
            self.socket.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.socket.close()

    def _accept(self):
        while not self.closed:
            try:
                connection, _ = self.socket.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(connection,), daemon=True).start()

    def _serve(self, connection):
        with connection:
            try:
                connection.settimeout(5.0)
                data = b''
                while not data.endswith(b'\n') and len(data) < 1 << 20:
                    chunk = connection.recv(65536)
                    if not chunk:
                        break
                    data += chunk
                request = json.loads(data.decode() or 'null')
                connection.settimeout(None)
                answer = self.answer(request)
            except (ValueError, TypeError, KeyError) as error:
                answer = {'ok': False, 'message': f'bad request: {error}'}
            except OSError:
                return
            try:
                connection.sendall(json.dumps(answer).encode() + b'\n')
            except OSError:
                pass

    def _run(self, coroutine_function, *args, timeout):
        """Run a coroutine on the node's executor; wait for it here (another thread)."""
        executor = self.node.executor
        if executor is None:
            raise RuntimeError('the supervisor is not spinning')
        done = threading.Event()
        task = executor.create_task(coroutine_function, *args)
        task.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            return None
        return task.result()

    def answer(self, request):
        if not isinstance(request, dict) or 'op' not in request:
            raise ValueError('expected a JSON object with "op"')
        node, op = self.node, request['op']
        if op == 'status':
            return {'ok': True, 'message': '', 'status': node.status()}
        if op in ('hold', 'land', 'emergency'):
            reason = str(request.get('reason', ''))
            function = node.team_hold if op == 'hold' else partial(node.team_land,
                                                                   op == 'emergency')
            result = self._run(function, reason, timeout=60.0)
        elif op == 'takeoff':
            timeout = float(request.get('timeout', 0.0))
            result = self._run(node.team_takeoff, float(request['altitude']),
                               float(request.get('stagger', 0.0)), timeout,
                               timeout=(timeout or node.value('takeoff_timeout')) + 60.0)
        elif op == 'switch':
            timeout = float(request.get('timeout', 90.0))
            result = self._run(node.switch, dict(request['fields']), timeout,
                               timeout=timeout + 5.0)
            return result or {'ok': False, 'message': 'the supervisor did not finish in time'}
        else:
            raise ValueError(f'unknown op {op!r}')
        if result is None:
            return {'ok': False, 'message': 'the supervisor did not finish in time'}
        ok, message, failed = result
        return {'ok': bool(ok), 'message': message, 'failed': list(failed)}


def main(args=None):
    return ros.run_node('supervisor', Supervisor, args, prefix='error: ',
                        errors=(ValueError, RuntimeError, ParameterException))


if __name__ == '__main__':
    sys.exit(main())
