"""The rpt_controller node: one drone's RPT outer loop at the control rate.

Subscribes ``topics.TRAJECTORIES`` (formation_msgs/TrajectorySet, reliable + transient-local;
takes the trajectory whose ``drone`` is this node's), ``topics.uwb_pose(drone)``
(geometry_msgs/PoseStamped, sensor-data QoS) and ``topics.mavlink_state(drone)``
(formation_msgs/VehicleState, reliable, volatile, depth 1) and ``topics.TEAM_HOLD``
(formation_msgs/TeamHold, reliable + transient-local: the supervisor's team hold). A timer
at ``rate`` Hz publishes geometry_msgs/AccelStamped on ``topics.setpoint_accel(drone)``
(frame ``world``, the limited kinematic ENU acceleration, hover = 0) and
formation_msgs/TrackingStatus on ``topics.tracking(drone)`` (both sensor-data QoS). The loop
itself is :class:`rpt_controller.tracker.Tracker`.

Run: ``install/rpt_controller/lib/rpt_controller/rpt_controller --ros-args -p drone:=drone_0``
(the node is named ``rpt_controller_<drone>``).
"""

import math
import sys

import numpy as np

from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult

from formation_core import ros, topics, validate
from formation_core.conversions import curve_from_msg, seconds_stamp, stamp_seconds
from formation_core.flatness import ActuatorLimits, GRAVITY
from formation_msgs.msg import TeamHold, TrackingStatus, TrajectorySet, VehicleState
from geometry_msgs.msg import AccelStamped, PoseStamped

from rpt_controller.rpt import CommandLimits, HORIZONTAL, RptGains, VERTICAL
from rpt_controller.tracker import Tracker, TrackerConfig


# parameter name -> (default, description, range or None); every one typed by its default,
# with its closed range in the descriptor (rclpy checks it); the whole configuration
# (config_from) checks the rest: tilt < 90 deg, thrust_min < g < thrust_max
_P, _N = ros.POSITIVE, ros.NON_NEGATIVE
PARAMETERS = {
    'drone': ('drone_0', 'drone name; topics under /<drone>/ (read-only after start)', None),
    'rate': (50.0, 'control rate, Hz', _P),
    'pose_timeout': (0.2, 'a pose older than this is stale, s', _P),
    'k_s': (0.0, 'virtual-vehicle gain, 1/m: ds/dt = exp(-k_s |p_e|); 0 = real time', _N),
    'brake_time': (0.5, 'time constant of the hover-and-brake on a stale pose, s', _P),
    'blend_time': (0.5, 'time constant of the jump-free hand-over to a new command, s', _P),
    'latch_poses': (25, 'fixes fused since the filter (re)started before a hold point is '
                        'latched', (0, ros.INT_MAX)),
    'anti_windup': (True, 'freeze the integral on axes the limits clip', None),
    'xy.omega_n': (HORIZONTAL.omega_n, 'x/y RPT natural frequency, rad/s', _P),
    'xy.zeta': (HORIZONTAL.zeta, 'x/y RPT damping ratio', _P),
    'xy.eps': (HORIZONTAL.eps, 'x/y RPT settling-time scale', _P),
    'xy.k_i': (HORIZONTAL.k_i, 'x/y RPT integral pole, rad/s', _P),
    'z.omega_n': (VERTICAL.omega_n, 'z RPT natural frequency, rad/s', _P),
    'z.zeta': (VERTICAL.zeta, 'z RPT damping ratio', _P),
    'z.eps': (VERTICAL.eps, 'z RPT settling-time scale', _P),
    'z.k_i': (VERTICAL.k_i, 'z RPT integral pole, rad/s', _P),
    'accel_limit_h': (CommandLimits().accel_h, 'largest horizontal command, m/s^2', _P),
    'accel_limit_v': (CommandLimits().accel_v, 'largest vertical command, m/s^2', _P),
    'max_tilt_deg': (round(math.degrees(ActuatorLimits().max_tilt), 9), 'largest tilt, deg',
                     (ros.POSITIVE_LOW, 90.0)),
    'thrust_min_g': (round(ActuatorLimits().thrust_min / GRAVITY, 9),
                     'smallest specific thrust, g', _N),
    'thrust_max_g': (round(ActuatorLimits().thrust_max / GRAVITY, 9),
                     'largest specific thrust, g', _P),
    'kalman.position_noise': (0.1, 'standard deviation of a UWB fix in x and y, m', _P),
    'kalman.position_noise_z': (0.1, 'standard deviation of a UWB fix in z, m', _P),
    'kalman.accel_noise': (1.0, 'Kalman acceleration noise density, m/s^2/sqrt(Hz)', _P),
    'kalman.gate': (16.0, 'chi-square outlier gate on a fix (0: off)', _N),
    'kalman.command_input': (True, 'the filter propagates with the commanded acceleration',
                             None),
    'kalman.full_rate': (25.0, 'below this fix rate the filter acceleration noise density '
                               'shrinks with the cube of the measured rate, Hz (0: never)', _N),
    'kalman.restart_after': (1.0, 'the filter restarts from the next fix after more than '
                                  'max(pose_timeout, this) without one, s', _P),
    'vehicle_timeout': (2.5, 'a vehicle state older than this no longer says the vehicle acts '
                             'on setpoints, s', _P),
    'join_tolerance': (0.75, 'a late trajectory is joined only when the drone is within this of '
                             'its reference, m', _P),
    'late_start': (0.5, 'a trajectory taken over more than this after its start is late and '
                        'joined only where the drone is on it, s', _P),
}


def config_from(values):
    """A :class:`TrackerConfig` from a parameter name -> value dict (``ValueError`` if bad)."""
    limits = CommandLimits(
        accel_h=values['accel_limit_h'], accel_v=values['accel_limit_v'],
        actuator=ActuatorLimits(max_tilt=math.radians(values['max_tilt_deg']),
                                thrust_min=values['thrust_min_g'] * GRAVITY,
                                thrust_max=values['thrust_max_g'] * GRAVITY))
    xy_noise, z_noise = values['kalman.position_noise'], values['kalman.position_noise_z']
    accel_noise = values['kalman.accel_noise']
    return TrackerConfig(
        rate=values['rate'],
        horizontal=RptGains(values['xy.omega_n'], values['xy.zeta'], values['xy.eps'],
                            values['xy.k_i']),
        vertical=RptGains(values['z.omega_n'], values['z.zeta'], values['z.eps'],
                          values['z.k_i']),
        limits=limits, k_s=values['k_s'], pose_timeout=values['pose_timeout'],
        brake_time=values['brake_time'], blend_time=values['blend_time'],
        latch_poses=values['latch_poses'],
        position_noise=(xy_noise, xy_noise, z_noise),
        accel_noise=(accel_noise,) * 3, gate=values['kalman.gate'],
        anti_windup=values['anti_windup'], command_input=values['kalman.command_input'],
        vehicle_timeout=values['vehicle_timeout'], join_tolerance=values['join_tolerance'],
        late_start=values['late_start'], full_rate=values['kalman.full_rate'],
        restart_after=values['kalman.restart_after'])


def _drone_from(parameter_overrides, argv):
    for parameter in parameter_overrides or ():
        if parameter.name == 'drone':
            return parameter.value
    for index, arg in enumerate(argv or ()):
        if arg in ('-p', '--param') and index + 1 < len(argv) \
                and argv[index + 1].startswith('drone:='):
            return argv[index + 1].split(':=', 1)[1]
    return PARAMETERS['drone'][0]


def trajectory_for(msg, drone):
    """The trajectory of ``drone`` in a TrajectorySet: ``(curve, start s, None)``, or
    ``(None, None, (level, reason))`` when it must be ignored (``level`` 'warning'/'error')."""
    mine = [trajectory for trajectory in msg.trajectories if trajectory.drone == drone]
    if not mine:
        return None, None, ('warning', f'TrajectorySet switch_id={msg.switch_id} has no '
                                       f'trajectory for {drone}; keeping the current one')
    if msg.header.frame_id not in ('', topics.WORLD_FRAME):
        return None, None, ('error', f'TrajectorySet switch_id={msg.switch_id} is in frame '
                                     f'{msg.header.frame_id!r}, not {topics.WORLD_FRAME!r}; '
                                     'ignored')
    if not msg.check.safe:
        return None, None, ('error', f'TrajectorySet switch_id={msg.switch_id} is not marked '
                                     'safe by the plan check; ignored')
    start = stamp_seconds(msg.header.stamp)
    if start <= 0.0:
        return None, None, ('error', f'TrajectorySet switch_id={msg.switch_id} has no start '
                                     'stamp; ignored')
    try:
        curve = curve_from_msg(mine[0])
        if curve.dimension != 3:
            raise ValueError('control points must be 3-D')
    except ValueError as error:
        return None, None, ('error', f'TrajectorySet switch_id={msg.switch_id}: bad trajectory '
                                     f'for {drone}: {error}; ignored')
    return curve, start, None


def pose_fix(msg, now):
    """A PoseStamped as a fix for the tracker: ``(stamp s, position (3,), warning)``.

    ``stamp`` is None (and ``warning`` says why) when the pose must be ignored (another
    frame). A missing stamp, or one more than 0.5 s ahead of ``now`` (s), becomes ``now``
    (a source clock ahead of ours would hide staleness); ``warning`` then says so.
    """
    p = msg.pose.position
    return fix_from(msg.header.frame_id, stamp_seconds(msg.header.stamp), (p.x, p.y, p.z), now)


def fix_from(frame_id, stamp, position, now):
    """:func:`pose_fix` of a pose's fields: ``frame_id``, ``stamp`` (s) and ``position``
    (x, y, z) (the team controller reads them from the serialized pose)."""
    if frame_id not in ('', topics.WORLD_FRAME):
        return None, None, (f'pose in frame {frame_id!r}, not '
                            f'{topics.WORLD_FRAME!r}; ignored')
    warning = None
    if stamp <= 0.0:
        stamp = now
    elif stamp > now + 0.5:
        warning = f'pose stamped {stamp - now:.2f} s in the future; using its arrival time'
        stamp = now
    return stamp, np.array(position, dtype=float), warning


def setpoint_message(stamp, acceleration):
    """The AccelStamped of a step (``stamp`` a builtin_interfaces Time)."""
    setpoint = AccelStamped()
    setpoint.header.stamp = stamp
    setpoint.header.frame_id = topics.WORLD_FRAME
    a = acceleration
    setpoint.accel.linear.x, setpoint.accel.linear.y, setpoint.accel.linear.z = \
        float(a[0]), float(a[1]), float(a[2])
    return setpoint


def tracking_fields(step, tracker, setpoints):
    """The TrackingStatus fields of a step of ``tracker`` after ``drone``, in message order:
    state, switch_id, position_error (x, y, z), position_error_norm, virtual_time, s_dot,
    saturated, stale_pose, acting, hold_id, refused_switch_id, setpoints (the count of
    setpoints published so far) (Python types; the team controller writes them serialized
    with ``formation_core.cdr.TrackingStatusWriter``)."""
    e = step.position_error
    error = (float(e[0]), float(e[1]), float(e[2]))
    return (int(step.state), int(step.switch_id), error, float(np.linalg.norm(e)),
            float(step.virtual_time), float(step.s_dot), bool(step.saturated),
            bool(step.stale), bool(step.acting), int(tracker.hold_id),
            int(tracker.refused_switch_id), int(setpoints) & 0xFFFFFFFF)


def tracking_message(stamp, drone, step, tracker, setpoints):
    """The TrackingStatus of a step of ``tracker`` (``drone``'s), ``setpoints`` published."""
    status = TrackingStatus()
    status.header.stamp = stamp
    status.header.frame_id = topics.WORLD_FRAME
    status.drone = drone
    (status.state, status.switch_id, error, status.position_error_norm, status.virtual_time,
     status.s_dot, status.saturated, status.stale_pose, status.acting, status.hold_id,
     status.refused_switch_id, status.setpoints) = tracking_fields(step, tracker, setpoints)
    status.position_error.x, status.position_error.y, status.position_error.z = error
    return status


def log_events(logger, tracker):
    """Log and clear the tracker's events."""
    for level, text in tracker.events:
        if level == 'warning':        # one call site per severity (rclpy requires it)
            logger.warning(text)
        else:
            logger.info(text)
    tracker.events.clear()


class RptController(Node):
    """One drone's outer loop (see the module docstring).

    Parameters
    ----------
    drone : str, optional
        Drone name; by default the ``drone`` entry of ``parameter_overrides`` or of the
        command line, else ``drone_0``. The node is named ``rpt_controller_<drone>``.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, drone=None, **kwargs):
        if drone is None:
            drone = _drone_from(kwargs.get('parameter_overrides'), sys.argv)
        validate.drone_name('drone', drone)       # the team config's rule (ValueError)
        super().__init__(f'rpt_controller_{drone}', **kwargs)
        for name, (default, description, limits) in PARAMETERS.items():
            ros.declare(self, name, default if name != 'drone' else drone, description,
                        range=limits)
        self.drone = self.get_parameter('drone').value
        if self.drone != drone:
            raise ValueError(f'parameter drone={self.drone!r} contradicts the node name for '
                             f'{drone!r}')
        self.values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.tracker = Tracker(config_from(self.values))     # ValueError names the setting
        # validate in the on-set callback, apply in the post-set one (ros2/demos)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)

        latched, state_qos, sensor = ros.LATCHED, ros.STATE, ros.SENSOR

        self.setpoint_publisher = self.create_publisher(
            AccelStamped, topics.setpoint_accel(self.drone), sensor)
        self.tracking_publisher = self.create_publisher(
            TrackingStatus, topics.tracking(self.drone), sensor)
        self.create_subscription(TrajectorySet, topics.TRAJECTORIES, self.on_trajectories,
                                 latched)
        self.create_subscription(PoseStamped, topics.uwb_pose(self.drone), self.on_pose, sensor)
        self.create_subscription(VehicleState, topics.mavlink_state(self.drone),
                                 self.on_vehicle_state, state_qos)
        self.create_subscription(TeamHold, topics.TEAM_HOLD, self.on_team_hold, latched)
        self.timer = self.create_timer(1.0 / self.tracker.config.rate, self.on_timer)
        #: stamp (s) of the newest fix the last step used; the benchmark reads it
        self.last_fix_stamp = None
        #: setpoints published so far (TrackingStatus.setpoints)
        self.setpoints = 0
        self.get_logger().info(
            f'tracking for {self.drone} at {self.tracker.config.rate:g} Hz '
            f'(k_s={self.tracker.config.k_s:g}, pose timeout '
            f'{self.tracker.config.pose_timeout:g} s)')

    # parameters ----------------------------------------------------------------------------
    def _values_with(self, parameters):
        values = dict(self.values)
        values.update({p.name: p.value for p in parameters if p.name in values})
        return values

    def on_set_parameters(self, parameters):
        """Validate a change: the whole configuration it makes (applied by the post-set)."""
        for parameter in parameters:
            if parameter.name == 'drone' and parameter.value != self.drone:
                return SetParametersResult(successful=False,
                                           reason='drone cannot change at run time; start a '
                                                  'node for the other drone')
        try:
            config_from(self._values_with(parameters))
        except (ValueError, TypeError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def on_parameters_set(self, parameters):
        """Post-set: reconfigure the tracker and re-time the loop with the accepted change."""
        values = self._values_with(parameters)
        config = config_from(values)
        old_rate = self.tracker.config.rate
        self.tracker.reconfigure(config)
        self.values = values
        if config.rate != old_rate:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / config.rate, self.on_timer)

    # inputs --------------------------------------------------------------------------------
    def on_trajectories(self, msg):
        curve, start, problem = trajectory_for(msg, self.drone)
        if problem is not None:
            if problem[0] == 'warning':
                self.get_logger().warning(problem[1])
            else:
                self.get_logger().error(problem[1])
            return
        now = self.now()
        if self.tracker.on_trajectory(curve, start, msg.switch_id):
            self.get_logger().info(
                f'trajectory switch_id={msg.switch_id} ({curve.duration:.1f} s) starts in '
                f'{start - now:.2f} s')
        self._log_events()

    def on_team_hold(self, msg):
        try:
            applied = self.tracker.on_hold(stamp_seconds(msg.header.stamp), msg.switch_id,
                                           msg.mode, msg.stop_time, msg.hold_id)
        except ValueError as error:
            self.get_logger().error(f'TeamHold {msg.hold_id} ignored: {error}')
            return
        if applied:
            self.get_logger().warning(
                f'team hold {msg.hold_id} (switches up to {msg.switch_id}): {msg.reason}')
        self._log_events()

    def _log_events(self):
        log_events(self.get_logger(), self.tracker)

    def on_pose(self, msg):
        stamp, position, warning = pose_fix(msg, self.now())
        if warning is not None:
            self.get_logger().warning(warning, throttle_duration_sec=5.0)
        if stamp is None:
            return
        verdict = self.tracker.on_pose(stamp, position)
        if verdict in ('invalid', 'outlier', 'restarted'):
            self.get_logger().warning(f'pose fix {verdict}', throttle_duration_sec=2.0)

    def on_vehicle_state(self, msg):
        landed = msg.landed_state == VehicleState.LANDED_STATE_ON_GROUND
        self.tracker.on_vehicle_state(msg.accepting_setpoints, landed=landed, stamp=self.now())

    # the loop ------------------------------------------------------------------------------
    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def on_timer(self):
        now = self.now()
        step = self.tracker.step(now)
        self.last_fix_stamp = self.tracker.filter.stamp
        stamp = seconds_stamp(now)
        self.setpoint_publisher.publish(setpoint_message(stamp, step.acceleration))
        self.setpoints += 1
        status = tracking_message(stamp, self.drone, step, self.tracker, self.setpoints)
        self.tracking_publisher.publish(status)
        if self.tracker.events:
            self._log_events()


def main(args=None):
    argv = sys.argv if args is None else args
    return ros.run_node('rpt_controller', lambda: RptController(drone=_drone_from(None, argv)),
                        args, prefix='bad parameter: ')


#: Spin a controller node until Ctrl-C or shutdown (the team controller's too).
spin = ros.spin_node

if __name__ == '__main__':
    sys.exit(main())
