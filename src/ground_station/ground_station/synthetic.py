"""A synthetic, self-consistent flight on the real topics, for tests and benchmarks.

:class:`SyntheticFlight` publishes, from one node, what a flying team would: the goals, the
nominal plan, a checked TrajectorySet (latched), the stages' PlanStatus, and per drone the
ground truth following that trajectory (plus a fixed ``offset``: a known tracking error), UWB
poses, acceleration setpoints (the reference acceleration), tracking status, MAVLink state and
odometry, at the given rate, and the markers node's MarkerArray at 10 Hz. Every message goes
out as CDR bytes it keeps in ``sent``, so a test can compare what was recorded or replayed
byte for byte.
"""

import numpy as np

from formation_msgs.msg import FormationGoals, NominalPath, NominalPlan, PlanStatus, \
    TrackingStatus, TrajectorySet, VehicleState
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from formation_core import topics
from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.conversions import curve_to_msg, point_msgs, seconds_stamp
from formation_core.model import NOMINAL_DT, Room, Vehicle
from ground_station.markers import marker_array, path_points, team_markers
from ground_station.recording import default_topics
from ground_station.rosio import message_class, to_rclpy

#: Fractions of the way from start to goal of the 7 control points: at rest at both ends.
_PROFILE = np.array([0.0, 0.0, 0.1, 0.5, 0.9, 1.0, 1.0])


def line_curve(start, goal, duration):
    """A clamped cubic B-spline from ``start`` to ``goal`` (m) in ``duration`` s, at rest at
    both ends (zero velocity)."""
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    points = start + _PROFILE[:, None] * (goal - start)
    return BSplineCurve(clamped_uniform_knots(len(points) - 3, duration), points, 3)


class SyntheticFlight:
    """Publish a synthetic flight of ``drones`` from ``node``.

    Parameters
    ----------
    node : rclpy.node.Node
    starts, goals : dict of str -> (3,) array
        Where each drone starts and ends, m (the drones, in order, are the keys of ``starts``).
    duration : float
        Trajectory duration, s.
    delay : float
        The trajectories start this long after :meth:`begin`, s.
    rate : float
        Ground truth, UWB, setpoint and tracking rate, Hz (MAVLink odometry at a fifth, state
        at 1 Hz).
    offset : (3,) array
        Ground truth = reference + offset (a known tracking error), m.
    uwb_noise : float
        Standard deviation of the UWB pose noise, m.
    """

    def __init__(self, node, starts, goals, duration=3.0, delay=0.5, rate=50.0,
                 offset=(0.0, 0.0, 0.05), uwb_noise=0.1, seed=1):
        self.node = node
        self.drones = list(starts)
        self.curves = {d: line_curve(starts[d], goals[d], duration) for d in self.drones}
        self.duration = float(duration)
        self.delay = float(delay)
        self.rate = float(rate)
        self.offset = np.asarray(offset, dtype=float)
        self.uwb_noise = float(uwb_noise)
        self.rng = np.random.default_rng(seed)
        self.starts, self.goals = starts, goals
        self.publishers = {}
        for spec in default_topics(self.drones):
            self.publishers[spec.name] = node.create_publisher(
                message_class(spec.msgtype), spec.name, to_rclpy(spec.profile))
        self.sent = {name: [] for name in self.publishers}
        self.paths = {d: path_points(c, 0.2) for d, c in self.curves.items()}
        self.cache = {}
        self.start = None
        self.ticks = 0
        self.timer = None

    # ----------------------------------------------------------------------------------
    def publish(self, name, msg):
        data = serialize_message(msg)
        self.publishers[name].publish(data)
        self.sent[name].append(data)

    def all_matched(self):
        """True once every publisher has at least one matched subscription."""
        return all(p.get_subscription_count() > 0 for p in self.publishers.values())

    def now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def begin(self):
        """Publish the plan messages and start the per-drone timer."""
        now = self.now()
        self.start = now + self.delay
        for name, msg in plan_messages(1, self.drones, self.starts, self.goals, self.curves,
                                       self.duration, now, self.start):
            self.publish(name, msg)
        self.timer = self.node.create_timer(1.0 / self.rate, self.tick)

    @property
    def finished(self):
        """True once the trajectories have ended."""
        return self.start is not None and self.now() > self.start + self.duration

    def tick(self):
        t = self.now()
        if self.ticks % max(1, int(round(self.rate / 10.0))) == 0:   # the markers at 10 Hz
            self.publish(topics.MARKERS, marker_message(
                self.drones, {d: self.curves[d](t - self.start) + self.offset
                              for d in self.drones}, self.paths, self.goals, t, self.cache))
        for drone in self.drones:
            tau = t - self.start
            for name, msg in drone_messages(drone, self.drones.index(drone) + 1, t, tau,
                                            self.curves[drone], self.duration, self.offset,
                                            self.rng.normal(0.0, self.uwb_noise, 3),
                                            self.ticks, self.rate):
                self.publish(name, msg)
        self.ticks += 1

    def stop(self):
        if self.timer is not None:
            self.node.destroy_timer(self.timer)
            self.timer = None


def plan_messages(switch_id, drones, starts, goals, curves, duration, now, start):
    """The messages of one synthetic switch, stamped ``now`` (s): goals, nominal plan, the
    checked TrajectorySet starting at ``start`` (s) and the stages' PlanStatus.

    Returns
    -------
    list of (topic, message)
    """
    stamp = seconds_stamp(now)
    out = []
    goals_msg = FormationGoals(switch_id=switch_id, pattern='synthetic', drone_names=drones,
                               starts=point_msgs([starts[d] for d in drones]),
                               goals=point_msgs([goals[d] for d in drones]),
                               assignment=FormationGoals.ASSIGNMENT_LABELLED)
    goals_msg.header.stamp, goals_msg.header.frame_id = stamp, topics.WORLD_FRAME
    out.append((topics.GOALS, goals_msg))
    vehicle = Vehicle()
    steps = int(np.ceil(duration / NOMINAL_DT)) + 1
    times = np.linspace(0.0, duration, steps)
    plan = NominalPlan(switch_id=switch_id, pattern='synthetic', transition_duration=duration,
                       radius=vehicle.radius, half_height=vehicle.half_height,
                       paths=[NominalPath(drone=d, dt=NOMINAL_DT,
                                          points=point_msgs(curves[d](times)))
                              for d in drones])
    plan.header.stamp, plan.header.frame_id = stamp, topics.WORLD_FRAME
    out.append((topics.NOMINAL, plan))
    trajectories = TrajectorySet(switch_id=switch_id, pattern='synthetic', duration=duration,
                                 trajectories=[curve_to_msg(d, curves[d]) for d in drones])
    trajectories.header.stamp = seconds_stamp(start)
    trajectories.header.frame_id = topics.WORLD_FRAME
    trajectories.check.safe = True
    trajectories.check.radius = vehicle.radius
    trajectories.check.half_height = vehicle.half_height
    out.append((topics.TRAJECTORIES, trajectories))
    for stage in (PlanStatus.STAGE_PATTERN, PlanStatus.STAGE_PLANNER,
                  PlanStatus.STAGE_SMOOTHER):
        status = PlanStatus(switch_id=switch_id, stage=stage, ok=True, message='synthetic')
        status.header.stamp = stamp
        out.append((topics.PLAN_STATUS, status))
    return out


def marker_message(drones, positions, paths, goals, t, cache=None):
    """The markers node's MarkerArray of a healthy team at ``positions`` (m), flying
    ``paths`` (trajectories or their sampled points) to ``goals``, stamped ``t`` (s)."""
    vehicle = Vehicle()
    specs = team_markers(drones, positions, {d: 'ok' for d in drones}, vehicle.radius,
                         vehicle.half_height, paths, goals, Room())
    return marker_array(specs, seconds_stamp(t), cache=cache)


def drone_messages(drone, sysid, t, tau, curve, duration, offset, noise, tick, rate,
                   switch_id=1, offset_velocity=None):
    """One drone's messages at time ``t`` (s, also the stamp) of a synthetic flight.

    Ground truth (Odometry) follows ``curve`` at ``tau`` (s from its start) plus ``offset``;
    the UWB pose adds ``noise`` (m) to it; the setpoint is the reference acceleration; the
    tracking status reports ``-offset``. MAVLink odometry every ``rate / 10`` ticks and
    state once a second (``tick`` counts the calls from 0). ``offset_velocity`` (m/s), when
    the offset moves, is added to the ground-truth velocity.

    Returns
    -------
    list of (topic, message)
    """
    stamp = seconds_stamp(t)
    every = max(1, int(round(rate / 10.0)))
    position, velocity, accel = curve.state(tau, 2)
    position = position + offset
    if offset_velocity is not None:
        velocity = velocity + offset_velocity
    out = []
    odom = Odometry(child_frame_id=f'{drone}/base_link')
    odom.header.stamp, odom.header.frame_id = stamp, topics.WORLD_FRAME
    odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = \
        (float(v) for v in position)
    odom.pose.pose.orientation.w = 1.0
    odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = \
        (float(v) for v in velocity)
    out.append((topics.ground_truth(drone), odom))
    pose = PoseStamped()
    pose.header = odom.header
    noisy = position + noise
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = \
        (float(v) for v in noisy)
    pose.pose.orientation.w = 1.0
    out.append((topics.uwb_pose(drone), pose))
    setpoint = AccelStamped()
    setpoint.header = odom.header
    setpoint.accel.linear.x, setpoint.accel.linear.y, setpoint.accel.linear.z = \
        (float(v) for v in accel)
    out.append((topics.setpoint_accel(drone), setpoint))
    tracking = TrackingStatus(drone=drone, switch_id=switch_id, s_dot=1.0,
                              state=TrackingStatus.STATE_TRACKING if 0 <= tau <= duration
                              else TrackingStatus.STATE_FINISHED,
                              virtual_time=float(max(0.0, tau)),
                              position_error_norm=float(np.linalg.norm(offset)))
    tracking.header = odom.header
    error = -offset
    tracking.position_error.x, tracking.position_error.y, tracking.position_error.z = \
        (float(v) for v in error)
    out.append((topics.tracking(drone), tracking))
    if tick % every == 0:
        out.append((topics.mavlink_odom(drone), odom))
    if tick % int(rate) == 0:
        state = VehicleState(drone=drone, connected=True, armed=True, mode='GUIDED',
                             setpoint_mode=True, accepting_setpoints=True,
                             landed_state=VehicleState.LANDED_STATE_IN_AIR, sysid=sysid,
                             last_heartbeat_age=0.1)
        state.header = odom.header
        out.append((topics.mavlink_state(drone), state))
    return out


def team_layout(count, spacing=2.5, height=2.0, origin=(1.5, 1.5)):
    """``count`` drones on a square grid ``spacing`` m apart at ``height`` m: name -> (3,)."""
    columns = max(1, int(np.ceil(np.sqrt(count))))
    return {f'drone_{i}': np.array([origin[0] + spacing * (i % columns),
                                    origin[1] + spacing * (i // columns), height])
            for i in range(count)}


def write_bag(path, count=3, seconds=400.0, rate=50.0, period=20.0, duration=15.0,
              offset=(0.0, 0.0, 0.05), wobble=0.08, uwb_noise=0.1, seed=1, storage='mcap',
              latency=0.002, epoch=1.8e9):
    """Write a synthetic flight straight into a bag, without DDS (for benchmarks).

    What :class:`SyntheticFlight` publishes, over ``seconds`` of simulated time, for a team of
    ``count`` drones (:func:`team_layout`) that switches every ``period`` s between its layout
    and the same layout in reverse order (drone i takes the place of drone n - 1 - i: the
    paths cross, so some pairs conflict). Each switch is a new goals / nominal plan /
    TrajectorySet (``duration`` s, starting 0.5 s after it is sent) and PlanStatus; per drone
    ground truth, UWB pose, setpoint and tracking at ``rate``, MAVLink odometry at a fifth of
    it and state at 1 Hz. The ground truth is the reference plus ``offset`` plus a circular
    ``wobble`` (m) at about 0.5 Hz (a little faster for each drone: no two instants of the
    flight are alike), so tracking errors and accelerations vary. Each message is
    stamped with its simulated time from ``epoch`` (s) and written with the receive time
    ``latency`` s later, with the recorder's writer (:class:`ground_station.recording.
    BagWriter`).

    Returns
    -------
    int
        Messages written.
    """
    from ground_station.bag import formation_typestore
    from ground_station.recording import BagWriter
    first = team_layout(count)
    drones = list(first)
    second = {d: first[drones[-1 - i]] for i, d in enumerate(drones)}
    offset = np.asarray(offset, dtype=float)
    rng = np.random.default_rng(seed)
    writer = BagWriter(path, formation_typestore(), storage)
    for spec in default_topics(drones):
        writer.add_topic(spec.name, spec.msgtype, spec.profile)
    lag = int(round(latency * 1e9))

    def write(name, msg, t):
        writer.write(name, int(round(t * 1e9)) + lag, serialize_message(msg))

    legs = []  # (start, curves) of the switches sent so far
    try:
        for tick in range(int(round(seconds * rate))):
            t = epoch + tick / rate
            if tick % int(round(period * rate)) == 0:
                starts, goals = (first, second) if len(legs) % 2 == 0 else (second, first)
                curves = {d: line_curve(starts[d], goals[d], duration) for d in drones}
                legs.append((t + 0.5, curves))
                for name, msg in plan_messages(len(legs), drones, starts, goals, curves,
                                               duration, t, t + 0.5):
                    write(name, msg, t)
            k = max([i for i, (start, _) in enumerate(legs) if start <= t] or [0])
            start, curves = legs[k]
            for sysid, drone in enumerate(drones, 1):
                omega = 2.0 * np.pi * (0.5 + 0.0137 * sysid)
                phase = omega * (t - epoch) + sysid
                circle = np.array([np.cos(phase), np.sin(phase), np.sin(phase)])
                turning = np.array([-np.sin(phase), np.cos(phase), np.cos(phase)])
                for name, msg in drone_messages(
                        drone, sysid, t, t - start, curves[drone], duration,
                        offset + wobble * circle, rng.normal(0.0, uwb_noise, 3), tick, rate,
                        switch_id=k + 1, offset_velocity=wobble * omega * turning):
                    write(name, msg, t)
    finally:
        writer.close()
    return writer.message_count
