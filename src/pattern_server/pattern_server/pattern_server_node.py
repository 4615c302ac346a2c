"""The pattern_server node: SwitchFormation and ListPatterns, goals on /formation/goals.

Knows the team (parameter ``drones``) and their positions from ``/<drone>/uwb/pose``, and
their vehicles from ``/<drone>/mavlink/state``, taken with the middleware's receipt times
(``formation_core.ros.take_all``) rather than dispatched one callback per message: the
vehicle states every ``TAKE_PERIOD`` (0.5 s) and at every request, the poses only at every
request (their queue, ``POSE_DEPTH`` deep, holds the newest ones: a position is only needed
to plan a switch, and taking 50 drones' poses 20 times a second cost most of this node's
CPU). A
SwitchFormation request is checked and turned into goals by :mod:`pattern_server.switch`; an
accepted one is published as a ``FormationGoals`` (reliable, transient-local) with a
``PlanStatus`` for the pattern stage, and the service callback (a coroutine) then waits, up to
``response_timeout``, for the ``TrajectorySet`` of that switch (accepted, with its duration and
minimum separation) or a ``PlanStatus`` refusing it (refused, with that stage's reason). A
request that cannot be served is refused with a reason and publishes nothing.

Parameters (all validated when declared and when set):

- ``drones`` (string[], read-only): the team, in order.
- ``radius``, ``half_height`` (m): the vehicle cylinder (``formation_core.model.Vehicle()``).
- ``room`` (double[6], m): x0, x1, y0, y1, z0, z1.
- ``v_h``, ``a_h``, ``v_v``, ``a_v``: translational limits (``Limits()``).
- ``pose_timeout`` (s): a pose older than this means the drone dropped out.
- ``response_timeout`` (s): how long a switch waits for its trajectories.
- ``wait_for_trajectories`` (bool): false answers right after publishing the goals.
- ``default_scale``, ``default_height`` (m): static shapes when the request gives 0.
- ``rotation_angle`` (rad), ``angular_velocity_max``, ``angular_acceleration_max``,
  ``angular_jerk_max``: rotations (paper: 240 deg, 0.4 rad/s, 1 rad/s^2, 1 rad/s^3).
- ``figure_eight_size`` (double[2], m): largest half-length and half-width of the eight.
- ``spiral_angle`` (rad), ``spiral_climb`` (m): spirals.
- ``reference_dt`` (s): sample step of dynamic references.
- ``pose_window`` (s): a drone's position is the median of its poses over this window.
- ``hold_tolerance`` (m): a drone that close to its last goal starts from that goal (see
  :func:`pattern_server.switch.resolve_positions`); 0 always uses the measured pose.
- ``require_health`` (bool): refuse switches unless the supervisor's ``TeamHealth`` (on
  ``topics.HEALTH``) is fresh and says every drone is healthy; ``health_timeout`` (s): how
  old that report may be.

A ``TeamHold`` (``topics.TEAM_HOLD``) ends the plans it covers here too: a switch still
waiting for its trajectories is answered as cancelled, a held switch no longer keeps the
server busy, switch ids continue above the hold's, and the team is taken to be where the hold
stops it (:func:`formation_core.hold.stop_point` of each drone's trajectory, what its
controller flies): with ``MODE_PLAN`` a configuration of the verified plan, so the next switch
starts from points that plan checked (a drone that is not there, e.g. one whose controller
died, starts from its measured position; see ``hold_tolerance``). A drone that lands is
forgotten.
"""

import math
import sys
import threading
import time
from collections import deque
from functools import partial

import numpy as np

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.task import Future

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import Header

from formation_msgs.msg import (FormationGoals, PlanStatus, SampledReference, TeamHealth,
                                TeamHold, TrajectorySet, VehicleState)
from formation_msgs.srv import ListPatterns, SwitchFormation

from formation_core import cdr, ros, topics, validate
from formation_core.conversions import (curve_from_msg, plan_status, point_msgs, points_array,
                                        seconds_stamp, stamp_seconds, vector_msgs)
from formation_core.hold import stop_point
from formation_core.model import Limits, Room, Vehicle, SMOOTH_DT
from pattern_server import switch

#: Vehicle states are taken this often, s (and at every request; poses only then): their
#: queue (``ros.STATUS``, 10 deep) holds 3 s or more of them, so that no landing is missed.
TAKE_PERIOD = 0.5
#: Poses kept per drone until a request takes them: over ``pose_window`` (0.5 s) at 50 Hz.
POSE_DEPTH = 30
_STAGES = {PlanStatus.STAGE_PATTERN: 'pattern_server', PlanStatus.STAGE_PLANNER: 'orca_planner',
           PlanStatus.STAGE_SMOOTHER: 'spline_smoother'}


def _check_parameter(parameter):
    """Why a parameter value is unacceptable, or None.

    What a descriptor range cannot say (the numbers' ranges are in their descriptors): names,
    the room, angles that must not be 0, the figure-eight size's entries.
    """
    name, value = parameter.name, parameter.value
    if name == 'drones':
        try:
            validate.drone_names('drones', value)     # the team config's rule
        except ValueError as error:
            return str(error)
    elif name == 'room':
        try:
            Room.from_bounds(value)
        except ValueError as error:
            return f'room: {error}'
    elif name in ('rotation_angle', 'spiral_angle') and value == 0.0:
        return f'{name} must not be 0'
    elif name == 'figure_eight_size':
        values = list(value)
        if len(values) != 2 or not all(math.isfinite(v) and v > 0 for v in values):
            return f'figure_eight_size must be 2 positive numbers (half-length, half-width), ' \
                   f'got {values}'
    return None


_LANDED = {VehicleState.LANDED_STATE_ON_GROUND: 'on the ground',
           VehicleState.LANDED_STATE_IN_AIR: 'in the air',
           VehicleState.LANDED_STATE_TAKEOFF: 'taking off',
           VehicleState.LANDED_STATE_LANDING: 'landing'}


class PatternServer(Node):
    """Formation patterns and the SwitchFormation service (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('pattern_server', **kwargs)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        vehicle, limits, room = Vehicle(), Limits(), Room()
        self.declare_parameter(
            'drones', [f'drone_{i}' for i in range(6)],
            ParameterDescriptor(description='the team, in order', read_only=True))
        positive, finite, non_negative = ros.POSITIVE, (-ros.FINITE, ros.FINITE), \
            ros.NON_NEGATIVE
        for name, default, description, limits in (
                ('radius', vehicle.radius, 'vehicle radius, m', positive),
                ('half_height', vehicle.half_height, 'vehicle half-height, m', positive),
                ('room', list(room.bounds), 'x0, x1, y0, y1, z0, z1, m', None),
                ('v_h', limits.v_h, 'horizontal speed limit, m/s', positive),
                ('a_h', limits.a_h, 'horizontal acceleration limit, m/s^2', positive),
                ('v_v', limits.v_v, 'vertical speed limit, m/s', positive),
                ('a_v', limits.a_v, 'vertical acceleration limit, m/s^2', positive),
                ('pose_timeout', 1.0, 'an older pose means the drone dropped out, s', positive),
                ('response_timeout', 60.0, 'how long to wait for the trajectories, s',
                 positive),
                ('wait_for_trajectories', True, 'false: answer right after the goals', None),
                ('default_scale', 1.0, 'static shape scale when the request says 0', positive),
                ('default_height', 3.0, 'static shape height when the request says 0, m',
                 finite),
                ('rotation_angle', math.radians(240.0), 'rotation angle, rad, not 0', finite),
                ('angular_velocity_max', 0.4, 'rotation speed limit, rad/s', positive),
                ('angular_acceleration_max', 1.0, 'rotation acceleration limit, rad/s^2',
                 positive),
                ('angular_jerk_max', 1.0, 'rotation jerk limit, rad/s^3', positive),
                ('figure_eight_size', [4.0, 1.5], 'largest half-length, half-width, m', None),
                ('spiral_angle', 2.0 * math.pi, 'spiral angle, rad, not 0', finite),
                ('spiral_climb', 1.0, 'spiral climb, m', non_negative),
                ('reference_dt', SMOOTH_DT, 'time between reference samples, s', positive),
                ('pose_window', 0.5, "poses whose median is a drone's position, s", positive),
                ('hold_tolerance', 0.5, 'a drone this close to its last goal starts there, m',
                 non_negative),
                ('vehicle_state_timeout', 3.0, 'an older VehicleState is a silent bridge, s',
                 positive),
                ('require_health', True, "refuse switches the supervisor's health forbids",
                 None),
                ('health_timeout', 1.0, 'an older TeamHealth is no supervisor, s', positive)):
            ros.declare(self, name, default, description, range=limits)

        latched, status_qos = ros.LATCHED, ros.STATUS

        self.names = list(self.get_parameter('drones').value)
        self.poses = {}       # name -> (receipt time s, (x, y, z)) of the latest pose
        self.recent = {name: deque() for name in self.names}  # (receipt s, (x, y, z))
        self.formation = {}   # name -> where the last goals / TrajectorySet leave it
        self.vehicles = {}    # name -> (receipt s, connected, accepting, detail)
        self.waiting = {}     # switch_id -> (Future, asked at s, pattern)
        self.flight = None    # (switch_id, pattern, start s, end s) of the latest TrajectorySet
        self.curves = {}      # name -> its trajectory in that set
        self.last_id = 0
        self.health = None    # (receipt s, {name: (healthy, problem)}) of the last TeamHealth
        self.hold = None      # the last TeamHold
        self.lock = threading.Lock()

        self.goals_publisher = self.create_publisher(FormationGoals, topics.GOALS, latched)
        self.status_publisher = self.create_publisher(PlanStatus, topics.PLAN_STATUS, status_qos)
        self.create_subscription(TrajectorySet, topics.TRAJECTORIES, self.on_trajectories,
                                 latched)
        self.create_subscription(PlanStatus, topics.PLAN_STATUS, self.on_plan_status, status_qos)
        self.create_subscription(TeamHealth, topics.HEALTH, self.on_health, latched)
        self.create_subscription(TeamHold, topics.TEAM_HOLD, self.on_team_hold, latched)
        # the vehicle states are taken every TAKE_PERIOD and at each request, the poses at
        # each request only (formation_core.ros.take_all, with their receipt times), not one
        # executor callback per message: 2 N subscriptions the executor never waits on
        taken = dict(callback_group=ros.TakenInTimer(),
                     event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        pose_qos = ros.sensor(POSE_DEPTH)
        #: (drone, subscription, handler(name, msg, received s)) of the vehicle states
        self.streams = []
        #: the same of the poses, taken at requests
        self.pose_streams = []
        for name in self.names:
            for msg_type, topic, handler, qos, streams in (
                    (PoseStamped, topics.uwb_pose(name), self.on_pose_data, pose_qos,
                     self.pose_streams),
                    (VehicleState, topics.mavlink_state(name), self.on_vehicle_state,
                     ros.STATUS, self.streams)):
                subscription = self.create_subscription(
                    msg_type, topic, partial(handler, name), qos,
                    raw=msg_type is PoseStamped, **taken)
                streams.append((name, subscription, handler))
        self.create_timer(TAKE_PERIOD, self.take_streams)
        self.create_service(SwitchFormation, topics.SWITCH, self.on_switch,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(ListPatterns, topics.LIST_PATTERNS, self.on_list_patterns)
        self.get_logger().info(f'serving {topics.SWITCH} for {len(self.names)} drones: '
                               f'{", ".join(self.names)}')

    # parameters ------------------------------------------------------------------------
    def on_set_parameters(self, parameters):
        for parameter in parameters:
            reason = _check_parameter(parameter)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def settings(self):
        """The switch settings from the current parameter values."""
        def value(name):
            return self.get_parameter(name).value

        return switch.Settings(
            vehicle=Vehicle(value('radius'), value('half_height')),
            limits=Limits(value('v_h'), value('a_h'), value('v_v'), value('a_v')),
            room=Room.from_bounds(value('room')),
            default_scale=value('default_scale'),
            default_height=value('default_height'),
            rotation_angle=value('rotation_angle'),
            angular_limits=(value('angular_velocity_max'), value('angular_acceleration_max'),
                            value('angular_jerk_max')),
            figure_eight_size=tuple(value('figure_eight_size')),
            spiral_angle=value('spiral_angle'),
            spiral_climb=value('spiral_climb'),
            reference_dt=value('reference_dt'))

    # subscriptions ---------------------------------------------------------------------
    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def on_health(self, msg):
        self.health = (self.now(), {d.drone: (d.healthy, d.problem) for d in msg.drones})

    def on_team_hold(self, msg):
        """A team hold: the plans it covers are over (see the module docstring)."""
        if self.hold is not None and self.hold.hold_id == msg.hold_id \
                and self.hold.header.stamp == msg.header.stamp:
            return
        self.hold = msg
        self.last_id = max(self.last_id, msg.switch_id)
        if self.flight is not None and self.flight[0] <= msg.switch_id:
            stamp, start = stamp_seconds(msg.header.stamp), self.flight[2]
            for name, curve in self.curves.items():
                try:
                    point = stop_point(curve, start, stamp, msg.mode, msg.stop_time)
                except ValueError as error:
                    self.get_logger().warning(f'team hold {msg.hold_id}: {error}')
                    self.formation.pop(name, None)
                    continue
                self.formation[name] = tuple(float(c) for c in point)
            self.flight = None
        for switch_id, (future, _, _) in list(self.waiting.items()):
            if switch_id <= msg.switch_id and not future.done():
                future.set_result(msg)

    def take_streams(self, poses=False):
        """Take every queued vehicle state (and with ``poses`` every queued pose), at their
        receipt times."""
        now, sim_time = self.now(), ros.sim_time_active(self.get_clock())
        for name, subscription, handler in self.streams + (self.pose_streams if poses else []):
            for msg, received_ns in ros.take_all(subscription):
                handler(name, msg, ros.receipt_seconds(received_ns, now, sim_time))

    def on_vehicle_state(self, name, msg, now):
        if msg.landed_state == VehicleState.LANDED_STATE_ON_GROUND:
            # landed: the plan that left it somewhere is over
            self.formation.pop(name, None)
        landed = _LANDED.get(msg.landed_state, 'landed state unknown')
        detail = (f'mode {msg.mode or "?"}, {"armed" if msg.armed else "disarmed"}, {landed}')
        self.vehicles[name] = (now, msg.connected, msg.accepting_setpoints, detail)

    def on_pose_data(self, name, data, now):
        """A pose taken serialized (CDR bytes): frame and position read with formation_core.cdr."""
        try:
            _, _, frame_id, position = cdr.read_pose_stamped(data)
        except ValueError as error:
            self.get_logger().warning(f'{name}: ignoring a malformed pose: {error}',
                                      throttle_duration_sec=5.0)
            return
        self.on_position(name, position, frame_id, now)

    def on_position(self, name, position, frame_id, now):
        """A drone's UWB position (m, world ENU) in frame ``frame_id``, received at ``now``."""
        if not all(math.isfinite(c) for c in position):
            self.get_logger().warning(f'{name}: ignoring a pose with NaN or infinite position',
                                      throttle_duration_sec=5.0)
            return
        if frame_id not in ('', topics.WORLD_FRAME):
            self.get_logger().warning(
                f'{name}: ignoring a pose in frame {frame_id!r} (expected '
                f'{topics.WORLD_FRAME!r})', throttle_duration_sec=5.0)
            return
        self.poses[name] = (now, position)
        recent = self.recent[name]
        recent.append((now, position))
        window = self.get_parameter('pose_window').value
        while recent and recent[0][0] < now - window:
            recent.popleft()

    def on_trajectories(self, msg):
        self.last_id = max(self.last_id, msg.switch_id)
        held = self.hold is not None and msg.switch_id <= self.hold.switch_id
        if msg.check.safe and not held:
            start = stamp_seconds(msg.header.stamp)
            self.flight = (msg.switch_id, msg.pattern, start, start + msg.duration)
            self.curves = {}
            for trajectory in msg.trajectories:
                if trajectory.drone not in self.names:
                    continue
                try:
                    curve = curve_from_msg(trajectory)
                except ValueError as error:
                    self.get_logger().warning(f'switch {msg.switch_id}: ignoring the '
                                              f'trajectory of {trajectory.drone}: {error}')
                    continue
                end = curve(curve.end)
                self.curves[trajectory.drone] = curve
                if np.all(np.isfinite(end)):
                    self.formation[trajectory.drone] = tuple(float(c) for c in end)
        pending = self.waiting.get(msg.switch_id)
        if pending is not None and not pending[0].done():
            pending[0].set_result(msg)

    def on_plan_status(self, msg):
        if msg.stage == PlanStatus.STAGE_PATTERN:
            return
        self.last_id = max(self.last_id, msg.switch_id)
        if msg.ok:
            return
        pending = self.waiting.get(msg.switch_id)
        if pending is not None and not pending[0].done():
            pending[0].set_result(msg)

    # services --------------------------------------------------------------------------
    def on_list_patterns(self, request, response):
        response.names = list(switch.PATTERNS)
        response.kinds = [kind for kind, _ in switch.PATTERNS.values()]
        response.descriptions = [text for _, text in switch.PATTERNS.values()]
        return response

    def refuse(self, response, message):
        self.get_logger().warning(f'switch refused: {message}')
        response.accepted = False
        response.message = message
        response.switch_id = 0
        response.duration = 0.0
        response.min_separation = 0.0
        return response

    def busy(self, now):
        """Why a new switch must wait, or None."""
        if self.waiting:     # the first switch still awaited (at most one is: this rule)
            switch_id, (_, asked, pattern) = next(iter(self.waiting.items()))
            timeout = self.get_parameter('response_timeout').value
            return (f'switch {switch_id} ({pattern}) is still being planned (asked '
                    f'{now - asked:.1f} s ago; its answer is awaited up to {timeout:g} s); '
                    'ask again when it is done')
        if self.flight is not None and now < self.flight[3]:
            switch_id, pattern, start, end = self.flight
            clock = time.strftime('%H:%M:%S', time.localtime(end)) + f'.{int(end * 10) % 10}'
            state = 'still flying' if now >= start else 'about to start'
            return (f'switch {switch_id} ({pattern}) is {state}: it ends at {clock} (in '
                    f'{end - now:.1f} s); ask again then')
        return None

    def request_fields(self, request):
        c = request.center
        return switch.Request(
            pattern=request.pattern, polygon=points_array(request.polygon),
            scale=request.scale, center=(c.x, c.y, c.z), yaw=request.yaw, tilt=request.tilt,
            assignment=request.assignment, arrival_time=request.arrival_time,
            angle=request.angle, duration=request.duration)

    def plan(self, request, now):
        """Check a request and compute its plan; ``switch.Refused`` when it cannot be served."""
        fields = self.request_fields(request)
        switch.validate(fields)
        reason = self.busy(now)
        if reason is not None:
            raise switch.Refused(reason)
        poses = {name: (stamp, switch.robust_position([p for _, p in self.recent[name]]
                                                      or [position]))
                 for name, (stamp, position) in self.poses.items()}
        switch.check_vehicles(self.names, self.vehicles, now,
                              self.get_parameter('vehicle_state_timeout').value)
        if self.get_parameter('require_health').value:
            switch.check_health(self.names, self.health, now,
                                self.get_parameter('health_timeout').value)
        starts = switch.resolve_positions(self.names, poses, self.formation, now,
                                          self.get_parameter('pose_timeout').value,
                                          self.get_parameter('hold_tolerance').value)
        formation = None
        if all(name in self.formation for name in self.names):
            formation = np.array([self.formation[name] for name in self.names])
        return fields, switch.plan_switch(fields, self.names, starts, formation,
                                          self.settings())

    def goals_message(self, switch_id, plan, fields, now):
        msg = FormationGoals(
            header=Header(stamp=seconds_stamp(now), frame_id=topics.WORLD_FRAME),
            switch_id=switch_id, pattern=plan.pattern, kind=plan.kind,
            assignment=plan.assignment, drone_names=list(self.names),
            starts=point_msgs(plan.starts), goals=point_msgs(plan.goals),
            arrival_time=float(fields.arrival_time))
        reference = plan.reference
        if reference is not None:
            msg.references = [
                SampledReference(drone=name, dt=float(reference.dt),
                                 positions=point_msgs(reference.positions[:, i]),
                                 velocities=vector_msgs(reference.velocities[:, i]),
                                 accelerations=vector_msgs(reference.accelerations[:, i]))
                for i, name in enumerate(self.names)]
        return msg

    def publish_status(self, switch_id, ok, message):
        self.status_publisher.publish(plan_status(
            PlanStatus.STAGE_PATTERN, switch_id, ok, message, self.get_clock().now().to_msg()))

    async def on_switch(self, request, response):
        wait = self.get_parameter('wait_for_trajectories').value
        with self.lock:
            self.take_streams(poses=True)
            now = self.now()
            try:
                fields, plan = self.plan(request, now)
            except switch.Refused as error:
                return self.refuse(response, str(error))
            except Exception as error:  # a bug must cost one request, not the node
                self.get_logger().error(f'switch failed: {error!r}')
                return self.refuse(response, f'internal error while planning the goals: '
                                             f'{error}')
            self.last_id += 1
            switch_id = self.last_id
            future = Future()
            if wait:
                self.waiting[switch_id] = (future, now, plan.pattern)
            self.goals_publisher.publish(self.goals_message(switch_id, plan, fields, now))
            self.publish_status(switch_id, True, plan.summary)
        self.get_logger().info(f'switch {switch_id} published: {plan.summary}')
        response.switch_id = switch_id
        if not wait:
            self.formation = dict(zip(self.names, map(tuple, plan.final)))
            response.accepted = True
            response.duration = 0.0
            response.min_separation = float(plan.min_separation)
            response.message = f'switch {switch_id}: goals published ({plan.summary})'
            return response
        timeout = self.get_parameter('response_timeout').value
        timer = self.create_timer(timeout, partial(self._expire, future))
        try:
            outcome = await future
        finally:
            timer.cancel()
            self.destroy_timer(timer)
            self.waiting.pop(switch_id, None)
        return self.answer(response, switch_id, plan, outcome, timeout)

    @staticmethod
    def _expire(future):
        if not future.done():
            future.set_result(None)

    def answer(self, response, switch_id, plan, outcome, timeout):
        response.switch_id = switch_id
        if isinstance(outcome, TrajectorySet):
            if not outcome.check.safe:
                response.accepted = False
                response.message = (f'switch {switch_id}: the trajectory set failed its check: '
                                    f'{outcome.check.message}')
                return response
            start = stamp_seconds(outcome.header.stamp)
            response.accepted = True
            response.duration = float(outcome.duration)
            response.min_separation = float(outcome.check.min_horizontal_separation)
            response.message = (
                f'switch {switch_id} to {plan.pattern}: {len(self.names)} drones, starts in '
                f'{start - self.now():.1f} s, lasts {outcome.duration:.1f} s, closest pair '
                f'{outcome.check.min_horizontal_separation:.2f} m')
            self.get_logger().info(response.message)
            return response
        response.accepted = False
        response.duration = 0.0
        response.min_separation = 0.0
        if isinstance(outcome, PlanStatus):
            stage = _STAGES.get(outcome.stage, f'stage {outcome.stage}')
            response.message = f'switch {switch_id}: {stage} refused it: {outcome.message}'
        elif isinstance(outcome, TeamHold):
            response.message = (f'switch {switch_id}: cancelled by team hold {outcome.hold_id} '
                                f'({outcome.reason})')
        else:
            response.message = (
                f'switch {switch_id}: no trajectories and no refusal within {timeout:g} s '
                '(are orca_planner and spline_smoother running?); its goals are published, so '
                'the team still flies it if the trajectories arrive late')
        self.get_logger().warning(response.message)
        return response


def main(args=None):
    return ros.run_node('pattern_server', PatternServer, args, prefix='bad parameter: ',
                        errors=(InvalidParameterValueException, InvalidParameterTypeException,
                                ValueError))


if __name__ == '__main__':
    sys.exit(main())
