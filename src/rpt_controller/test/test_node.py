"""The rpt_controller node through real DDS on an in-process executor (and as a process)."""

import math
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

from formation_core import ros as formation_ros, topics
from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.conversions import curve_to_msg, seconds_stamp
from formation_msgs.msg import (BSplineTrajectory, TeamHold, TrackingStatus, TrajectorySet,
                                VehicleState)
from formation_testing.processes import executable
from geometry_msgs.msg import AccelStamped, Point, PoseStamped

from rpt_controller.rpt_controller_node import RptController

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
SENSOR = qos_profile_sensor_data


class SimulatedDrone:
    """A point mass on the helper node: integrates the setpoints, publishes 50 Hz poses."""

    def __init__(self, ros, drone, position, follow=True):
        self.ros = ros
        self.node = ros.helper
        self.position = np.array(position, dtype=float)
        self.velocity = np.zeros(3)
        self.command = np.zeros(3)
        self.follow = follow
        self.publishing = True
        self.nan = False
        self.last = None
        self.publisher = ros.publisher(PoseStamped, topics.uwb_pose(drone), SENSOR)
        self.node.create_subscription(AccelStamped, topics.setpoint_accel(drone),
                                      self.on_setpoint, SENSOR)
        self.timer = self.node.create_timer(0.02, self.tick)

    def on_setpoint(self, msg):
        a = msg.accel.linear
        self.command = np.array([a.x, a.y, a.z])

    def tick(self):
        now = time.monotonic()
        if self.last is not None and self.follow:
            dt = min(now - self.last, 0.1)
            self.position += self.velocity * dt + 0.5 * self.command * dt * dt
            self.velocity += self.command * dt
        self.last = now
        if not self.publishing:
            return
        msg = PoseStamped()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = topics.WORLD_FRAME
        x, y, z = (math.nan, 0.0, 0.0) if self.nan else self.position
        msg.pose.position = Point(x=float(x), y=float(y), z=float(z))
        msg.pose.orientation.w = 1.0
        self.publisher.publish(msg)


def make_controller(ros, drone='d1', **overrides):
    parameters = [Parameter('drone', value=drone)] + [
        Parameter(name, value=value) for name, value in overrides.items()]
    return ros.add(RptController(context=ros.context, parameter_overrides=parameters))


def line_set(drone, start, end, duration, start_time, switch_id=1, others=('other',)):
    start, end = np.asarray(start, float), np.asarray(end, float)
    points = np.array([start, start, start + 0.25 * (end - start),
                       start + 0.75 * (end - start), end, end])
    curve = BSplineCurve(clamped_uniform_knots(len(points) - 3, duration), points, 3)
    msg = TrajectorySet(switch_id=switch_id, pattern='line', duration=duration)
    msg.header.stamp = seconds_stamp(start_time)
    msg.header.frame_id = topics.WORLD_FRAME
    for other in others:
        msg.trajectories.append(curve_to_msg(other, BSplineCurve(curve.knots, points + 5.0, 3)))
    msg.trajectories.append(curve_to_msg(drone, curve))
    msg.check.safe = True
    return msg


def now_of(node):
    return node.get_clock().now().nanoseconds * 1e-9


def test_holds_the_first_pose_and_publishes_setpoints_in_world(ros):
    controller = make_controller(ros)
    assert controller.get_name() == 'rpt_controller_d1'
    SimulatedDrone(ros, 'd1', [1.0, 2.0, 3.0], follow=False)
    setpoints = ros.collect(AccelStamped, topics.setpoint_accel('d1'), SENSOR)
    statuses = ros.collect(TrackingStatus, topics.tracking('d1'), SENSOR)
    ros.wait_for(lambda: sum(not s.stale_pose for s in statuses) >= 20, 20.0,
                 '20 fresh tracking statuses')
    fresh = [s for s in statuses if not s.stale_pose]
    assert all(s.state == TrackingStatus.STATE_HOLD and s.drone == 'd1' for s in fresh)
    assert all(s.switch_id == 0 and s.s_dot == 1.0 for s in fresh)
    assert all(s.position_error_norm < 0.05 for s in fresh[-10:])
    assert setpoints and all(s.header.frame_id == 'world' for s in setpoints)
    last = setpoints[-1].accel.linear
    assert math.hypot(last.x, last.y, last.z) < 0.2
    # each status counts the setpoints published so far: one more per control step
    counts = [s.setpoints for s in statuses]
    assert counts[0] >= 1 and all(np.diff(counts) >= 1), counts
    assert counts[-1] >= len(setpoints)


def test_stale_and_nan_poses_hold_and_recover(ros):
    make_controller(ros)
    drone = SimulatedDrone(ros, 'd1', [1.0, 2.0, 3.0], follow=False)
    statuses = ros.collect(TrackingStatus, topics.tracking('d1'), SENSOR)
    ros.wait_for(lambda: statuses and not statuses[-1].stale_pose, 20.0, 'a fresh pose')
    drone.publishing = False
    stopped = time.monotonic()
    ros.wait_for(lambda: statuses[-1].stale_pose, 10.0, 'the stale flag')
    assert time.monotonic() - stopped >= 0.15
    assert statuses[-1].state == TrackingStatus.STATE_STALE
    drone.publishing = True
    ros.wait_for(lambda: not statuses[-1].stale_pose, 10.0, 'recovery')
    assert statuses[-1].state == TrackingStatus.STATE_HOLD
    drone.nan = True
    ros.wait_for(lambda: statuses[-1].stale_pose, 10.0, 'the stale flag on a NaN pose')
    assert statuses[-1].state == TrackingStatus.STATE_STALE
    drone.nan = False
    ros.wait_for(lambda: not statuses[-1].stale_pose, 10.0, 'recovery after NaN')


def test_flies_its_trajectory_from_a_trajectory_set(ros):
    controller = make_controller(ros, 'd2')
    drone = SimulatedDrone(ros, 'd2', [1.0, 1.0, 2.0])
    statuses = ros.collect(TrackingStatus, topics.tracking('d2'), SENSOR)
    ros.wait_for(lambda: statuses and not statuses[-1].stale_pose, 20.0, 'a fresh pose')
    start = now_of(controller) + 1.0
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, LATCHED).publish(
        line_set('d2', [1.0, 1.0, 2.0], [2.0, 1.5, 2.5], 3.0, start, switch_id=9))
    ros.wait_for(lambda: statuses[-1].state == TrackingStatus.STATE_TRACKING, 20.0, 'tracking')
    assert now_of(controller) >= start
    first = next(s for s in statuses if s.state == TrackingStatus.STATE_TRACKING)
    assert first.switch_id == 9 and first.virtual_time < 0.1
    assert all(s.state in (TrackingStatus.STATE_HOLD, TrackingStatus.STATE_STALE)
               for s in statuses[:statuses.index(first)])
    ros.wait_for(lambda: statuses[-1].state == TrackingStatus.STATE_FINISHED, 20.0, 'finished')
    assert statuses[-1].switch_id == 9
    assert statuses[-1].virtual_time == pytest.approx(3.0)
    ros.spin_for(2.0)
    np.testing.assert_allclose(drone.position, [2.0, 1.5, 2.5], atol=0.15)
    assert max(s.position_error_norm for s in statuses if not s.stale_pose) < 0.3


def test_hold_point_follows_until_the_vehicle_accepts_setpoints(ros):
    make_controller(ros, 'd3')
    drone = SimulatedDrone(ros, 'd3', [1.0, 1.0, 0.0], follow=False)
    statuses = ros.collect(TrackingStatus, topics.tracking('d3'), SENSOR)
    state = ros.publisher(VehicleState, topics.mavlink_state('d3'), STATE_QOS)
    ros.wait_for(lambda: statuses and not statuses[-1].stale_pose, 20.0, 'a fresh pose')
    ros.wait_for(lambda: state.get_subscription_count() > 0, 10.0, 'the state subscription')
    state.publish(VehicleState(drone='d3', accepting_setpoints=False,
                               landed_state=VehicleState.LANDED_STATE_ON_GROUND))
    ros.spin_for(0.3)
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:            # carried up by hand: the hold point follows
        drone.position[2] += 0.01
        ros.spin_for(0.02)
    assert statuses[-1].position_error_norm < 0.05
    state.publish(VehicleState(drone='d3', accepting_setpoints=True,
                               landed_state=VehicleState.LANDED_STATE_IN_AIR))
    ros.spin_for(0.3)
    drone.position[2] += 0.5                      # now it holds where it was latched
    ros.wait_for(lambda: statuses[-1].position_error.z < -0.4, 10.0, 'the latched hold point')


def test_ignores_sets_without_its_drone_and_malformed_ones(ros):
    controller = make_controller(ros, 'd4')
    SimulatedDrone(ros, 'd4', [1.0, 1.0, 2.0], follow=False)
    statuses = ros.collect(TrackingStatus, topics.tracking('d4'), SENSOR)
    ros.wait_for(lambda: statuses and not statuses[-1].stale_pose, 20.0, 'a fresh pose')
    publisher = ros.publisher(TrajectorySet, topics.TRAJECTORIES, LATCHED)
    start = now_of(controller) + 0.2
    publisher.publish(line_set('someone_else', [0, 0, 1], [1, 0, 1], 2.0, start, others=()))
    ros.spin_for(0.3)
    bad = line_set('d4', [1, 1, 2], [2, 1, 2], 2.0, start, switch_id=5)
    bad.trajectories[-1] = BSplineTrajectory(drone='d4', degree=3, knots=[0.0, 1.0],
                                             control_points=[Point()])
    publisher.publish(bad)
    ros.spin_for(0.3)
    wrong_frame = line_set('d4', [1, 1, 2], [2, 1, 2], 2.0, start, switch_id=6)
    wrong_frame.header.frame_id = 'map'
    publisher.publish(wrong_frame)
    ros.spin_for(0.3)
    unchecked = line_set('d4', [1, 1, 2], [2, 1, 2], 2.0, start, switch_id=7)
    unchecked.check.safe = False
    publisher.publish(unchecked)
    ros.spin_for(0.5)
    assert controller.tracker.active is None and controller.tracker.pending is None
    assert statuses[-1].state == TrackingStatus.STATE_HOLD and not statuses[-1].stale_pose


def test_parameters_are_validated_and_applied(ros):
    controller = make_controller(ros, 'd5')
    results = controller.set_parameters([Parameter('k_s', value=-1.0)])
    assert not results[0].successful and 'k_s' in results[0].reason
    results = controller.set_parameters([Parameter('xy.omega_n', value=0.0)])
    assert not results[0].successful and 'omega_n' in results[0].reason
    results = controller.set_parameters([Parameter('max_tilt_deg', value=95.0)])
    assert not results[0].successful and 'max_tilt' in results[0].reason
    results = controller.set_parameters([Parameter('drone', value='d6')])
    assert not results[0].successful and 'drone' in results[0].reason
    assert controller.get_parameter('k_s').value == 0.0
    results = controller.set_parameters([Parameter('k_s', value=5.0),
                                         Parameter('z.k_i', value=0.7),
                                         Parameter('rate', value=25.0),
                                         Parameter('kalman.accel_noise', value=2.0)])
    assert all(r.successful for r in results)
    config = controller.tracker.config
    assert config.k_s == 5.0 and config.vertical.k_i == 0.7 and config.rate == 25.0
    assert config.accel_noise == (2.0, 2.0, 2.0)
    assert controller.timer.timer_period_ns == 40_000_000
    statuses = ros.collect(TrackingStatus, topics.tracking('d5'), SENSOR)
    ros.wait_for(lambda: len(statuses) >= 3, 10.0, 'statuses at the new rate')


def test_bad_start_parameters_raise_a_clear_error(ros):
    with pytest.raises(formation_ros.BAD_PARAMETER_ERRORS, match='pose_timeout'):
        make_controller(ros, 'd7', pose_timeout=-0.2)
    with pytest.raises(ValueError, match='max_tilt'):            # the range's open end
        make_controller(ros, 'd7', max_tilt_deg=90.0)
    with pytest.raises(ValueError, match='drone'):
        RptController(drone='7bad', context=ros.context)


def test_a_team_hold_stops_the_flying_trajectory_and_the_drone_hovers(ros):
    controller = make_controller(ros, 'd10')
    drone = SimulatedDrone(ros, 'd10', [1.0, 1.0, 2.0])
    statuses = ros.collect(TrackingStatus, topics.tracking('d10'), SENSOR)
    state = ros.publisher(VehicleState, topics.mavlink_state('d10'), STATE_QOS)
    ros.helper.create_timer(0.5, lambda: state.publish(VehicleState(
        drone='d10', accepting_setpoints=True, landed_state=VehicleState.LANDED_STATE_IN_AIR)))
    ros.wait_for(lambda: statuses and statuses[-1].acting and not statuses[-1].stale_pose,
                 20.0, 'a fresh pose and a vehicle acting on setpoints')
    start = now_of(controller) + 0.5
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, LATCHED).publish(
        line_set('d10', drone.position, [5.0, 1.0, 2.0], 6.0, start, switch_id=3))
    ros.wait_for(lambda: now_of(controller) > start + 2.0, 20.0, 'mid-way')
    assert statuses[-1].state == TrackingStatus.STATE_TRACKING
    hold = TeamHold(hold_id=4, switch_id=3, mode=TeamHold.MODE_PLAN, stop_time=1.0,
                    reason='test')
    hold.header.stamp = seconds_stamp(now_of(controller))
    ros.publisher(TeamHold, topics.TEAM_HOLD, LATCHED).publish(hold)
    ros.wait_for(lambda: statuses[-1].hold_id == 4, 5.0, 'the hold confirmed')
    ros.wait_for(lambda: statuses[-1].state == TrackingStatus.STATE_HOLD, 5.0, 'a hover')
    ros.spin_for(1.5)
    assert np.linalg.norm(drone.velocity) < 0.15
    assert drone.position[0] < 4.0              # it did not fly on to the end of the plan
    assert controller.tracker.cancelled_through == 3


def test_a_restarted_controller_does_not_fly_the_latched_plan_from_elsewhere(ros):
    now = ros.helper.get_clock().now().nanoseconds * 1e-9
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, LATCHED).publish(
        line_set('d11', [3.0, 1.0, 2.0], [5.0, 1.0, 2.0], 6.0, now - 45.9, switch_id=8))
    drone = SimulatedDrone(ros, 'd11', [1.0, 1.0, 2.0])
    ros.spin_for(0.5)
    make_controller(ros, 'd11')
    statuses = ros.collect(TrackingStatus, topics.tracking('d11'), SENSOR)
    ros.wait_for(lambda: statuses and statuses[-1].refused_switch_id == 8, 20.0,
                 'the stale plan refused')
    ros.spin_for(1.0)
    assert all(s.state in (TrackingStatus.STATE_HOLD, TrackingStatus.STATE_STALE)
               for s in statuses)
    np.testing.assert_allclose(drone.position, [1.0, 1.0, 2.0], atol=0.1)


def test_runs_as_a_process(ros, processes):
    process = processes.start([executable('rpt_controller', 'rpt_controller'), '--ros-args',
                               '-p', 'drone:=d8'])
    setpoints = ros.collect(AccelStamped, topics.setpoint_accel('d8'), SENSOR)
    ros.wait_for(lambda: len(setpoints) >= 5 or process.poll() is not None, 60.0,
                 'setpoints from the process')
    assert process.poll() is None
    # the graph (node names) is discovered separately from the data: wait for it too
    ros.wait_for(lambda: 'rpt_controller_d8' in ros.helper.get_node_names(), 30.0,
                 'the node rpt_controller_d8 in the ROS graph')
    out, err = processes.stop(process)
    assert 'tracking for d8' in out + err


@pytest.mark.parametrize('value', ['-3.0', '50'])      # out of range; an integer for a double
def test_process_with_a_bad_parameter_exits_with_one_line(processes, value):
    process = processes.start([executable('rpt_controller', 'rpt_controller'), '--ros-args',
                               '-p', 'drone:=d9', '-p', f'k_s:={value}'])
    out, err = process.communicate(timeout=60.0)
    assert process.returncode == 2
    lines = [line for line in err.splitlines() if line.startswith('rpt_controller:')]
    assert len(lines) == 1 and 'k_s' in lines[0], err
    assert 'Traceback' not in err
