"""The pattern_server node through real DDS: services, goals, waiting, refusals, parameters."""

import math

import numpy as np
import pytest

from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data

from geometry_msgs.msg import Point, PoseStamped
from std_msgs.msg import Header

from formation_msgs.msg import (BSplineTrajectory, DroneHealth, FormationGoals, PlanCheck,
                                PlanStatus, TeamHealth, TeamHold, TrajectorySet, VehicleState)
from formation_msgs.srv import ListPatterns, SwitchFormation

from formation_core import separation, topics
from formation_core.conversions import point_msgs, points_array, seconds_stamp
from formation_core.model import Room
from formation_testing.harness import latched_qos
from pattern_server.assignment import assign
from pattern_server.pattern_server_node import PatternServer

NAMES = [f'drone_{i}' for i in range(6)]
# six drones on the floor along the room's short wall
FLOOR = np.column_stack([np.linspace(1.0, 6.0, 6), np.full(6, 1.5), np.zeros(6)])
STATUS_QOS = 10
WAIT = 30.0


def make_server(ros, **parameters):
    """A server; without the supervisor's health unless the test asks for it."""
    parameters.setdefault('require_health', False)
    overrides = [Parameter(name, value=value) for name, value in parameters.items()]
    return ros.add(PatternServer(context=ros.context, parameter_overrides=overrides))


def feed_poses(ros, server, positions=FLOOR, names=NAMES):
    """Publish one pose per drone until the server has them all (sensor QoS is best effort)."""
    publishers = [ros.publisher(PoseStamped, topics.uwb_pose(name), qos_profile_sensor_data)
                  for name in names]

    def sent_and_seen():
        for publisher, position in zip(publishers, positions):
            msg = PoseStamped(header=Header(frame_id='world'))
            msg.pose.position = Point(x=float(position[0]), y=float(position[1]),
                                      z=float(position[2]))
            publisher.publish(msg)
        server.take_streams(poses=True)              # what a request does first
        return all(name in server.poses for name in names)

    ros.wait_for(sent_and_seen, WAIT, 'the poses at the server')


def call_async(ros, **fields):
    client = ros.helper.create_client(SwitchFormation, topics.SWITCH)
    ros.wait_for(client.service_is_ready, WAIT, 'the switch service')
    request = SwitchFormation.Request(**fields)
    return client.call_async(request)


def switch(ros, **fields):
    future = call_async(ros, **fields)
    ros.wait_for(future.done, WAIT, 'the switch response')
    return future.result()


def trajectory_set(goals_msg, duration=12.0, start_in=2.0, min_separation=1.8, now=None):
    """A TrajectorySet answering goals_msg: straight cubic segments from starts to goals."""
    trajectories = []
    for name, start, goal in zip(goals_msg.drone_names, points_array(goals_msg.starts),
                                 points_array(goals_msg.goals)):
        control = np.linspace(start, goal, 4)
        trajectories.append(BSplineTrajectory(
            drone=name, degree=3, knots=[0.0] * 4 + [duration] * 4,
            control_points=point_msgs(control)))
    return TrajectorySet(
        header=Header(stamp=seconds_stamp(now + start_in), frame_id='world'),
        switch_id=goals_msg.switch_id, pattern=goals_msg.pattern, trajectories=trajectories,
        duration=duration,
        check=PlanCheck(safe=True, min_horizontal_separation=min_separation, radius=0.75,
                        half_height=1.0))


def test_list_patterns(ros):
    make_server(ros)
    response = ros.call(ListPatterns, topics.LIST_PATTERNS, ListPatterns.Request(), WAIT)
    kinds = dict(zip(response.names, response.kinds))
    for name in ('circle', 'rectangle', 'octagon', 'pentagram', 'heart', 'polygon'):
        assert kinds[name] == ListPatterns.Response.KIND_STATIC
    for name in ('rotation', 'figure_eight', 'spiral'):
        assert kinds[name] == ListPatterns.Response.KIND_DYNAMIC
    assert len(response.descriptions) == len(response.names)
    assert all(response.descriptions)


def test_static_switch_publishes_assigned_goals(ros):
    server = make_server(ros, wait_for_trajectories=False, pose_timeout=60.0)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    status = ros.collect(PlanStatus, topics.PLAN_STATUS, STATUS_QOS)
    feed_poses(ros, server)
    response = switch(ros, pattern='pentagram', tilt=0.3)
    assert response.accepted, response.message
    assert response.switch_id == 1
    assert response.duration == 0.0
    ros.wait_for(lambda: goals and status, WAIT, 'the goals and the pattern status')
    msg = goals[-1]
    assert msg.switch_id == 1 and msg.pattern == 'pentagram'
    assert msg.kind == FormationGoals.KIND_STATIC and msg.assignment == 'hungarian'
    assert list(msg.drone_names) == NAMES
    assert msg.header.frame_id == 'world'
    assert not msg.references
    np.testing.assert_allclose(points_array(msg.starts), FLOOR)
    placed = points_array(msg.goals)
    assert np.all(Room().fits(placed, 0.75))
    assert separation.is_safe(placed, 0.75, 1.0)
    assert np.ptp(placed[:, 2]) > 0.5  # tilted
    # the published order is the Hungarian assignment of these goals
    np.testing.assert_array_equal(assign(FLOOR, placed), np.arange(6))
    assert response.min_separation == pytest.approx(
        separation.min_horizontal_separation(placed, 1.0))
    assert status[-1].stage == PlanStatus.STAGE_PATTERN and status[-1].ok
    assert status[-1].switch_id == 1


def test_switch_waits_for_its_trajectory_set(ros):
    server = make_server(ros, pose_timeout=60.0)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    trajectories = ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos())
    feed_poses(ros, server)
    future = call_async(ros, pattern='heart')
    ros.wait_for(lambda: goals, WAIT, 'the goals')
    ros.spin_for(0.3)
    assert not future.done()  # it waits for the smoother
    trajectories.publish(trajectory_set(goals[-1], duration=12.5, min_separation=1.83,
                                        now=server.now()))
    ros.wait_for(future.done, WAIT, 'the switch response')
    response = future.result()
    assert response.accepted, response.message
    assert response.switch_id == goals[-1].switch_id
    assert response.duration == pytest.approx(12.5)
    assert response.min_separation == pytest.approx(1.83)
    # the team is flying it: the next switch is refused with the time it ends
    busy = switch(ros, pattern='circle')
    assert not busy.accepted
    assert 'ends at' in busy.message and f'switch {response.switch_id}' in busy.message
    assert len(goals) == 1
    # the last goals are where that trajectory set ends
    np.testing.assert_allclose(
        [server.formation[name] for name in NAMES], points_array(goals[-1].goals))


def test_refusal_of_a_later_stage_is_returned(ros):
    server = make_server(ros, pose_timeout=60.0)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    status = ros.publisher(PlanStatus, topics.PLAN_STATUS, STATUS_QOS)
    feed_poses(ros, server)
    future = call_async(ros, pattern='octagon')
    ros.wait_for(lambda: goals, WAIT, 'the goals')
    status.publish(PlanStatus(switch_id=goals[-1].switch_id, stage=PlanStatus.STAGE_SMOOTHER,
                              ok=False, message='no collision-free smoothing in 5 s'))
    ros.wait_for(future.done, WAIT, 'the switch response')
    response = future.result()
    assert not response.accepted
    assert 'spline_smoother' in response.message
    assert 'no collision-free smoothing in 5 s' in response.message
    # not flying: the next switch is planned (and times out here, nobody answers)
    server.set_parameters([Parameter('response_timeout', value=0.5)])
    again = switch(ros, pattern='octagon')
    assert not again.accepted and 'no trajectories' in again.message
    assert again.switch_id == response.switch_id + 1
    assert [msg.switch_id for msg in goals][-1] == again.switch_id


def test_a_switch_while_one_is_planned_is_refused(ros):
    server = make_server(ros, pose_timeout=60.0)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    trajectories = ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos())
    feed_poses(ros, server)
    first = call_async(ros, pattern='circle')
    ros.wait_for(lambda: goals, WAIT, 'the goals')
    second = switch(ros, pattern='heart')
    assert not second.accepted
    assert 'still being planned' in second.message
    assert len(goals) == 1
    # the first still completes; a set that has already flown does not block
    trajectories.publish(trajectory_set(goals[-1], duration=1.0, start_in=-5.0,
                                        now=server.now()))
    ros.wait_for(first.done, WAIT, 'the first response')
    assert first.result().accepted
    server.set_parameters([Parameter('wait_for_trajectories', value=False)])
    assert switch(ros, pattern='heart').accepted


def bad_requests():
    square = [Point(x=0.0, y=0.0), Point(x=4.0, y=0.0), Point(x=4.0, y=4.0),
              Point(x=0.0, y=4.0)]
    bowtie = [Point(x=0.0, y=0.0), Point(x=4.0, y=4.0), Point(x=4.0, y=0.0),
              Point(x=0.0, y=4.0)]
    return [
        ({'pattern': 'hexagram'}, 'unknown pattern'),
        ({'pattern': 'heart', 'scale': math.nan}, 'scale'),
        ({'pattern': 'heart', 'center': Point(x=3.5, y=math.inf, z=3.0)}, 'center.y'),
        ({'pattern': 'heart', 'yaw': math.nan}, 'yaw'),
        ({'pattern': 'polygon', 'polygon': bowtie}, 'self-intersecting'),
        ({'pattern': 'polygon', 'polygon': square[:2]}, 'at least 3'),
        ({'pattern': 'heart', 'polygon': square}, "use pattern 'polygon'"),
        ({'pattern': 'heart', 'scale': 0.4}, 'hosts at most'),
        ({'pattern': 'circle', 'center': Point(x=1.0, y=8.0, z=3.0)}, 'outside the room'),
        ({'pattern': 'heart', 'assignment': 'greedy'}, 'unknown assignment'),
        ({'pattern': 'rotation', 'duration': -1.0}, 'negative'),
        ({'pattern': 'rotation', 'duration': 2.0}, 'at least'),
        ({'pattern': 'figure_eight', 'scale': 3.0}, 'out of the room'),
    ]


def test_bad_requests_are_refused_and_publish_nothing(ros):
    server = make_server(ros, wait_for_trajectories=False, pose_timeout=60.0)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    feed_poses(ros, server)
    assert switch(ros, pattern='pentagram').accepted  # gives the dynamic patterns a formation
    ros.wait_for(lambda: goals, WAIT, 'the first goals')
    for fields, words in bad_requests():
        response = switch(ros, **fields)
        assert not response.accepted, fields
        assert words in response.message, (fields, response.message)
        assert response.switch_id == 0
    ros.spin_for(0.5)
    assert len(goals) == 1
    # the node kept running
    response = switch(ros, pattern='rotation')
    assert response.accepted, response.message
    ros.wait_for(lambda: len(goals) == 2, WAIT, 'the rotation goals')
    msg = goals[-1]
    assert msg.kind == FormationGoals.KIND_DYNAMIC and len(msg.references) == 6
    for reference, goal in zip(msg.references, points_array(msg.goals)):
        np.testing.assert_allclose(points_array(reference.positions)[0], goal)
        assert len(reference.velocities) == len(reference.positions)
        np.testing.assert_allclose(points_array(reference.velocities)[[0, -1]], 0.0,
                                   atol=1e-12)
        np.testing.assert_allclose(points_array(reference.accelerations)[[0, -1]], 0.0,
                                   atol=1e-12)


def test_no_known_position_is_refused(ros):
    make_server(ros, wait_for_trajectories=False)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    response = switch(ros, pattern='circle')
    assert not response.accepted
    assert 'no known position' in response.message and 'drone_5' in response.message
    ros.spin_for(0.3)
    assert not goals


def test_a_stale_pose_is_a_drone_that_dropped_out(ros):
    server = make_server(ros, wait_for_trajectories=False, pose_timeout=0.5)
    feed_poses(ros, server)
    ros.spin_for(1.5)
    response = switch(ros, pattern='circle')
    assert not response.accepted
    assert 'dropped out' in response.message and 'drone_3' in response.message


def test_poses_in_another_frame_not_finite_or_malformed_are_ignored(ros):
    server = make_server(ros, wait_for_trajectories=False)
    good = ros.publisher(PoseStamped, topics.uwb_pose('drone_0'), qos_profile_sensor_data)
    others = {name: ros.publisher(PoseStamped, topics.uwb_pose(name), qos_profile_sensor_data)
              for name in ('drone_1', 'drone_2', 'drone_3')}
    ros.wait_for(lambda: good.get_subscription_count() > 0, WAIT, 'the server')
    for _ in range(20):
        msg = PoseStamped(header=Header(frame_id='world'))
        msg.pose.position = Point(x=1.0, y=2.0, z=0.5)
        good.publish(msg)
        others['drone_1'].publish(PoseStamped(header=Header(frame_id='map')))
        nan = PoseStamped(header=Header(frame_id='world'))
        nan.pose.position = Point(x=math.nan, y=2.0, z=0.5)
        others['drone_2'].publish(nan)
        others['drone_3'].publish(b'\x00\x01\x00\x00\x05')      # no PoseStamped
        ros.spin_for(0.05)
    assert not server.poses                      # poses are taken at requests only
    server.take_streams(poses=True)
    assert server.poses['drone_0'][1] == pytest.approx((1.0, 2.0, 0.5))
    assert not {'drone_1', 'drone_2', 'drone_3'} & set(server.poses)


def _vehicle_states(ros, server, states):
    publishers = {name: ros.publisher(VehicleState, topics.mavlink_state(name), 1)
                  for name in states}

    def sent_and_seen():
        for name, fields in states.items():
            publishers[name].publish(VehicleState(drone=name, **fields))
        return all(name in server.vehicles for name in states)

    ros.wait_for(sent_and_seen, WAIT, 'the vehicle states at the server')


FLYING = dict(connected=True, armed=True, mode='GUIDED', setpoint_mode=True,
              landed_state=VehicleState.LANDED_STATE_IN_AIR, accepting_setpoints=True)


@pytest.mark.parametrize(('state', 'words'), [
    (dict(FLYING, connected=False, accepting_setpoints=False), 'drone_4 (MAVLink link lost)'),
    (dict(FLYING, armed=False, accepting_setpoints=False, landed_state=1),
     'drone_4 (not accepting setpoints: mode GUIDED, disarmed, on the ground)'),
])
def test_a_drone_whose_autopilot_cannot_fly_is_named(ros, state, words):
    server = make_server(ros, wait_for_trajectories=False)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    feed_poses(ros, server, positions=FLOOR)
    _vehicle_states(ros, server, {**{n: FLYING for n in NAMES}, 'drone_4': state})
    response = switch(ros, pattern='circle')
    assert not response.accepted
    assert words in response.message and 'drone_0' not in response.message
    ros.spin_for(0.3)
    assert not goals
    server.vehicles.pop('drone_4')
    _vehicle_states(ros, server, {'drone_4': FLYING})   # recovered: the next switch goes
    assert switch(ros, pattern='circle').accepted


def test_a_silent_bridge_is_refused(ros):
    server = make_server(ros, wait_for_trajectories=False, vehicle_state_timeout=0.5)
    feed_poses(ros, server, positions=FLOOR)
    _vehicle_states(ros, server, {n: FLYING for n in NAMES})
    ros.spin_for(1.0)
    feed_poses(ros, server, positions=FLOOR)
    response = switch(ros, pattern='circle')
    assert not response.accepted and 'is mavlink_bridge running?' in response.message


def test_without_poses_the_last_trajectory_end_is_the_position(ros):
    server = make_server(ros, wait_for_trajectories=False)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    trajectories = ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos())
    hover = FLOOR + [0.0, 6.0, 2.5]
    earlier = FormationGoals(switch_id=7, pattern='line', drone_names=NAMES,
                             starts=point_msgs(FLOOR), goals=point_msgs(hover))
    trajectories.publish(trajectory_set(earlier, duration=3.0, start_in=-10.0,
                                        now=server.now()))
    ros.wait_for(lambda: len(server.formation) == 6, WAIT, 'the trajectory set at the server')
    response = switch(ros, pattern='octagon')
    assert response.accepted, response.message
    assert response.switch_id == 8  # continues after the ids it has seen
    ros.wait_for(lambda: goals, WAIT, 'the goals')
    np.testing.assert_allclose(points_array(goals[-1].starts), hover, atol=1e-9)


def test_parameters_are_validated(ros):
    with pytest.raises(InvalidParameterValueException):
        PatternServer(context=ros.context,
                      parameter_overrides=[Parameter('room', value=[0.0, 7.0, 16.0, 0.0, 0.0,
                                                                    6.0])])
    with pytest.raises(InvalidParameterValueException):
        PatternServer(context=ros.context,
                      parameter_overrides=[Parameter('drones', value=['a', 'a'])])
    server = make_server(ros)
    for name, value in (('radius', -1.0), ('v_h', math.nan), ('pose_timeout', 0.0),
                        ('figure_eight_size', [1.0]), ('room', [0.0, 1.0])):
        result = server.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, name
        assert name.split('_')[0] in result.reason
    assert not server.set_parameters([Parameter('drones', value=['x'])])[0].successful
    assert server.set_parameters([Parameter('radius', value=0.5)])[0].successful
    assert server.settings().vehicle.radius == 0.5


# the supervisor's health and team hold --------------------------------------------------------
def _health(ros, server, problems=None, stamp=None):
    problems = problems or {}
    msg = TeamHealth(healthy=not problems, drones=[
        DroneHealth(drone=name, healthy=name not in problems, problem=problems.get(name, ''))
        for name in NAMES])
    msg.header.stamp = seconds_stamp(server.now() if stamp is None else stamp)
    publisher = ros.publisher(TeamHealth, topics.HEALTH, latched_qos())
    publisher.publish(msg)
    ros.wait_for(lambda: server.health is not None and server.health[1] ==
                 {d.drone: (d.healthy, d.problem) for d in msg.drones}, WAIT,
                 'the health at the server')
    return publisher


def test_switches_wait_for_the_supervisor_to_say_every_drone_is_healthy(ros):
    server = make_server(ros, wait_for_trajectories=False, require_health=True,
                         health_timeout=1.0)
    feed_poses(ros, server, positions=FLOOR)
    response = switch(ros, pattern='circle')
    assert not response.accepted and 'no health report from the supervisor' in response.message
    _health(ros, server, {'drone_2': 'controller silent for 2.3 s'})
    response = switch(ros, pattern='circle')
    assert not response.accepted
    assert 'unhealthy: drone_2 (controller silent for 2.3 s)' in response.message
    assert 'drone_1' not in response.message
    _health(ros, server)
    assert switch(ros, pattern='circle').accepted
    ros.spin_for(1.2)               # the supervisor went silent: its report is too old
    response = switch(ros, pattern='octagon')
    assert not response.accepted and 's old (is it still running?)' in response.message


def test_a_team_hold_cancels_the_awaited_switch_and_ends_the_held_plan(ros):
    server = make_server(ros, response_timeout=2.0)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    feed_poses(ros, server, positions=FLOOR)
    future = call_async(ros, pattern='circle')
    ros.wait_for(lambda: goals, WAIT, 'the goals')
    hold = TeamHold(hold_id=2, switch_id=goals[-1].switch_id, reason='drone_3: controller '
                    'silent for 0.3 s', mode=TeamHold.MODE_PLAN, stop_time=1.0)
    hold.header.stamp = seconds_stamp(server.now())
    ros.publisher(TeamHold, topics.TEAM_HOLD, latched_qos()).publish(hold)
    ros.wait_for(future.done, WAIT, 'the switch response')
    response = future.result()
    assert not response.accepted
    assert 'cancelled by team hold 2 (drone_3: controller silent' in response.message
    # a late trajectory set of the held switch keeps nothing busy and leaves no formation
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos()).publish(
        trajectory_set(goals[-1], now=server.now()))
    ros.spin_for(0.5)
    assert server.flight is None and not server.formation
    response = switch(ros, pattern='octagon')
    assert response.switch_id > hold.switch_id


def test_after_a_team_hold_the_team_starts_from_where_the_hold_stopped_it(ros):
    from formation_core.conversions import curve_from_msg
    from formation_core.hold import stop_point
    server = make_server(ros, wait_for_trajectories=False)
    goals = ros.collect(FormationGoals, topics.GOALS, latched_qos())
    hover = FLOOR + [0.0, 6.0, 2.5]
    earlier = FormationGoals(switch_id=3, pattern='line', drone_names=NAMES,
                             starts=point_msgs(FLOOR + [0.0, 0.0, 2.5]), goals=point_msgs(hover))
    flying = trajectory_set(earlier, duration=12.0, start_in=-4.0, now=server.now())
    ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos()).publish(flying)
    ros.wait_for(lambda: server.flight is not None, WAIT, 'the trajectory set at the server')
    hold = TeamHold(hold_id=1, switch_id=3, mode=TeamHold.MODE_PLAN, stop_time=1.0,
                    reason='drone_5: controller silent for 0.3 s')
    hold.header.stamp = seconds_stamp(server.now())
    ros.publisher(TeamHold, topics.TEAM_HOLD, latched_qos()).publish(hold)
    ros.wait_for(lambda: server.flight is None, WAIT, 'the hold at the server')
    start = flying.header.stamp.sec + 1e-9 * flying.header.stamp.nanosec
    stamp = hold.header.stamp.sec + 1e-9 * hold.header.stamp.nanosec
    stops = np.array([stop_point(curve_from_msg(t), start, stamp, 0, 1.0)
                      for t in flying.trajectories])
    np.testing.assert_allclose([server.formation[n] for n in NAMES], stops, atol=1e-9)
    # the drones hover there (within hold_tolerance): the next switch starts from the stops
    feed_poses(ros, server, positions=stops + [0.05, -0.05, 0.0])
    response = switch(ros, pattern='octagon')
    assert response.accepted, response.message
    ros.wait_for(lambda: goals, WAIT, 'the goals')
    np.testing.assert_allclose(points_array(goals[-1].starts), stops, atol=1e-9)


def test_simple_ranges_are_in_the_descriptors(ros):
    server = make_server(ros)
    climb = server.describe_parameter('spiral_climb').floating_point_range[0]
    assert climb.from_value == 0.0 and math.isfinite(climb.to_value)
    for name, value in [('spiral_climb', -1.0), ('hold_tolerance', math.inf),
                        ('default_height', math.nan), ('rotation_angle', 0.0),
                        ('spiral_angle', -math.inf)]:
        result = server.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and name in result.reason, (name, result.reason)
    assert server.set_parameters([Parameter('default_height', value=-1.0)])[0].successful
