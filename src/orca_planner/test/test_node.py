"""The orca_planner node over real DDS: goals in, verified NominalPlan and PlanStatus out."""

import math
import subprocess

import numpy as np
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from formation_core import topics
from formation_core.conversions import point_msgs, points_array, vector_msgs
from formation_msgs.msg import FormationGoals, NominalPlan, PlanStatus, SampledReference
from formation_testing.harness import latched_qos
from formation_testing.processes import ProcessGroup, executable
from orca_planner import checks, scenarios
from orca_planner.orca_planner_node import OrcaPlannerNode

STATUS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
TIMEOUT = 30.0


class Link:
    """The planner node plus a goals publisher and collected plans and statuses."""

    def __init__(self, ros, **parameters):
        self.ros = ros
        self.node = ros.add(OrcaPlannerNode(
            context=ros.context,
            parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()]))
        self.goals = ros.publisher(FormationGoals, topics.GOALS, latched_qos())
        self.plans = ros.collect(NominalPlan, topics.NOMINAL, latched_qos())
        self.statuses = ros.collect(PlanStatus, topics.PLAN_STATUS, STATUS_QOS)
        ros.wait_for(lambda: self.goals.get_subscription_count() > 0, TIMEOUT,
                     'the planner to subscribe to the goals')
        ros.wait_for(lambda: self.node.status_publisher.get_subscription_count() > 0, TIMEOUT,
                     'the status subscription to match')

    def send(self, msg):
        """Publish goals and return the PlanStatus that answers them."""
        self.goals.publish(msg)

        def answered():
            return any(s.switch_id == msg.switch_id for s in self.statuses)

        self.ros.wait_for(answered, TIMEOUT, f'the status of switch {msg.switch_id}')
        status = [s for s in self.statuses if s.switch_id == msg.switch_id][-1]
        assert status.stage == PlanStatus.STAGE_PLANNER
        return status

    def plan(self, switch_id):
        self.ros.wait_for(lambda: any(p.switch_id == switch_id for p in self.plans), TIMEOUT,
                          f'the plan of switch {switch_id}')
        return [p for p in self.plans if p.switch_id == switch_id][-1]


def goals_msg(switch_id, starts, goals, names=None, references=None, arrival_time=0.0):
    names = [f'drone_{i}' for i in range(len(starts))] if names is None else names
    msg = FormationGoals(switch_id=switch_id, pattern='test', drone_names=names,
                         starts=point_msgs(starts), goals=point_msgs(goals),
                         assignment=FormationGoals.ASSIGNMENT_LABELLED,
                         arrival_time=arrival_time)
    msg.header.frame_id = topics.WORLD_FRAME
    if references is not None:
        msg.kind = FormationGoals.KIND_DYNAMIC
        msg.references = references
    return msg


def plan_arrays(plan):
    positions = np.stack([points_array(path.points) for path in plan.paths], axis=1)
    return plan.paths[0].dt * np.arange(len(positions)), positions


def room_swap():
    """Four drones at 2 m in the 7 m x 16 m room, swapping across a circle."""
    starts, goals = scenarios.swap(4, radius=2.5, height=2.0)
    offset = np.array([3.5, 8.0, 0.0])
    return starts + offset, goals + offset


def test_static_goals_give_a_verified_plan(ros):
    link = Link(ros)
    starts, goals = room_swap()
    status = link.send(goals_msg(7, starts, goals))
    assert status.ok, status.message
    assert '4 drones' in status.message and 'transition' in status.message
    plan = link.plan(7)
    assert plan.pattern == 'test'
    assert plan.header.frame_id == topics.WORLD_FRAME
    assert [p.drone for p in plan.paths] == [f'drone_{i}' for i in range(4)]
    assert {p.dt for p in plan.paths} == {0.25}
    assert len({len(p.points) for p in plan.paths}) == 1
    assert plan.radius == 0.75 and plan.half_height == 1.0
    times, positions = plan_arrays(plan)
    np.testing.assert_allclose(positions[0], starts)
    np.testing.assert_allclose(positions[-1], goals)
    assert plan.transition_duration == pytest.approx(times[-1])
    assert checks.conflicts(times, positions, 0.75, 1.0) == []
    # a late joiner gets the plan (transient local)
    late = ros.collect(NominalPlan, topics.NOMINAL, latched_qos())
    ros.wait_for(lambda: late, TIMEOUT, 'the latched plan')
    assert late[-1].switch_id == 7


def test_the_papers_six_drone_case_with_the_study_vehicle(ros):
    link = Link(ros, radius=1.0, check_room=False)
    starts, goals = scenarios.circle_to_pentagram()
    status = link.send(goals_msg(1, starts, goals))
    assert status.ok, status.message
    times, positions = plan_arrays(link.plan(1))
    assert link.plan(1).radius == 1.0
    assert checks.conflicts(times, positions, 1.0, 1.0) == []
    np.testing.assert_allclose(positions[-1], goals)


def arc_reference(name, goal, center, duration=6.0, dt=0.1):
    """A reference from ``goal`` a quarter turn about ``center``, starting and ending at rest."""
    t = np.arange(0.0, duration + 1e-9, dt)
    s = t / duration
    start_angle = math.atan2(goal[1] - center[1], goal[0] - center[0])
    radius = math.hypot(goal[0] - center[0], goal[1] - center[1])
    angle = start_angle + 0.5 * math.pi * (3 * s ** 2 - 2 * s ** 3)
    rate = 0.5 * math.pi * (6 * s - 6 * s ** 2) / duration
    positions = np.stack([center[0] + radius * np.cos(angle), center[1] + radius * np.sin(angle),
                          np.full_like(t, goal[2])], axis=1)
    velocities = np.stack([-radius * np.sin(angle) * rate, radius * np.cos(angle) * rate,
                           np.zeros_like(t)], axis=1)
    return SampledReference(drone=name, dt=dt, positions=point_msgs(positions),
                            velocities=vector_msgs(velocities),
                            accelerations=vector_msgs(np.zeros_like(positions)))


def test_dynamic_pattern_appends_the_references(ros):
    link = Link(ros)
    center = np.array([3.5, 8.0, 2.0])
    starts = np.array([[1.5, 3.0, 2.0], [5.5, 3.0, 2.0]])
    goals = np.array([[1.5, 8.0, 2.0], [5.5, 8.0, 2.0]])
    references = [arc_reference(f'drone_{i}', goals[i], center) for i in range(2)]
    status = link.send(goals_msg(3, starts, goals, references=references))
    assert status.ok, status.message
    assert 'reference 6.00 s' in status.message
    plan = link.plan(3)
    times, positions = plan_arrays(plan)
    k = round(plan.transition_duration / 0.25)
    np.testing.assert_allclose(positions[k], goals)
    assert times[-1] == pytest.approx(plan.transition_duration + 6.0)
    ends = np.array([[p.x, p.y, p.z] for p in (r.positions[-1] for r in references)])
    np.testing.assert_allclose(positions[-1], ends)
    # the appended part is on the rotation circle
    np.testing.assert_allclose(np.hypot(*(positions[k:, :, :2] - center[:2]).T), 2.0, atol=1e-3)
    assert checks.conflicts(times, positions, 0.75, 1.0) == []


def test_an_unsafe_plan_is_never_published(ros):
    # both references end at the same point: the transition is fine, the pattern is not
    link = Link(ros)
    starts = np.array([[1.5, 3.0, 2.0], [5.5, 3.0, 2.0]])
    goals = np.array([[1.5, 8.0, 2.0], [5.5, 8.0, 2.0]])
    meeting = np.array([[1.5, 8.0, 2.0], [3.5, 9.0, 2.0]]), np.array([[5.5, 8.0, 2.0],
                                                                     [3.5, 9.0, 2.0]])
    references = [SampledReference(drone=f'drone_{i}', dt=2.0, positions=point_msgs(meeting[i]))
                  for i in range(2)]
    status = link.send(goals_msg(4, starts, goals, references=references))
    assert not status.ok
    assert 'unsafe plan: drone_0 and drone_1 conflict at t =' in status.message
    assert 'dynamic reference' in status.message
    ros.spin_for(0.5)
    assert not any(p.switch_id == 4 for p in link.plans)


def test_bad_goals_are_refused_and_the_node_keeps_running(ros):
    link = Link(ros)
    starts, goals = room_swap()
    nan_goals = goals.copy()
    nan_goals[2, 0] = math.nan
    close_goals = goals.copy()
    close_goals[1] = close_goals[0] + [1.0, 0.0, 0.5]
    same_starts = starts.copy()
    same_starts[3] = same_starts[0]
    cases = [
        (goals_msg(10, starts, nan_goals), 'goal of drone_2 is not finite'),
        (goals_msg(11, starts, goals[:3]), '4 drone names, 4 starts and 3 goals'),
        (goals_msg(12, starts, close_goals), 'goals of drone_0 and drone_1 are closer'),
        (goals_msg(13, same_starts, goals), 'drone_0 and drone_3 start at the same point'),
        (goals_msg(14, [], [], names=[]), 'no drones'),
        (goals_msg(15, starts, goals, names=['a', 'b', 'a', 'c']), 'unique'),
    ]
    for msg, reason in cases:
        status = link.send(msg)
        assert not status.ok
        assert reason in status.message, status.message
    status = link.send(goals_msg(16, starts, goals))
    assert status.ok, status.message
    link.plan(16)
    assert {p.switch_id for p in link.plans} == {16}


def test_time_limit_and_room_refusals_name_the_drone(ros):
    link = Link(ros, time_limit=5.0)
    starts = np.array([[1.0, 1.0, 2.0], [6.0, 1.0, 2.0]])
    goals = np.array([[1.0, 3.0, 2.0], [6.0, 15.0, 2.0]])
    status = link.send(goals_msg(20, starts, goals))
    assert not status.ok
    assert 'drone_1 cannot reach its goal within the time limit of 5 s' in status.message
    outside = np.array([[-2.0, 1.0, 2.0], [6.0, 1.0, 2.0]])
    status = link.send(goals_msg(21, outside, starts + [0.0, 2.0, 0.0]))
    assert not status.ok
    assert 'the start of drone_0 [-2.0, 1.0, 2.0] is not inside the room' in status.message
    assert not link.plans


def test_starts_near_a_wall_and_columns_are_planned(ros):
    # planning radius 0.9 m (0.75 m and the show's 0.15 m margin); a home drifted to 0.8 m
    # from the wall plans away from it; inside the physical 0.75 m it is refused
    link = Link(ros, radius=0.9)
    starts = np.array([[0.8, 6.0, 0.5], [3.5, 6.0, 0.5], [3.5, 6.0, 2.7]])
    goals = np.array([[2.0, 10.0, 3.0], [3.5, 12.0, 3.0], [5.0, 10.0, 3.0]])
    status = link.send(goals_msg(30, starts, goals))
    assert status.ok, status.message
    _, positions = plan_arrays(link.plan(30))
    assert checks.conflicts(np.arange(len(positions)) * 0.25, positions, 0.9, 1.0) == []
    starts[0, 0] = 0.7
    status = link.send(goals_msg(31, starts, goals))
    assert not status.ok
    assert 'drone_0' in status.message and 'physical radius' in status.message


def test_a_close_start_pair_plans_apart_and_inside_the_physical_distance_is_refused(ros):
    # planning radius 1.0 m (0.75 m physical, start_radius); the fault test's pair stopped
    # 1.788 m apart horizontally, 0.254 m vertically: planned apart first
    link = Link(ros, radius=1.0)
    starts = np.array([[3.0, 3.0, 1.5], [4.788, 3.0, 1.754], [3.0, 6.0, 1.5]])
    goals = np.array([[3.0, 8.0, 1.5], [6.0, 3.0, 1.5], [6.0, 7.0, 1.5]])
    status = link.send(goals_msg(40, starts, goals))
    assert status.ok, status.message
    times, positions = plan_arrays(link.plan(40))
    assert checks.conflicts(times, positions, 1.0, 1.0, 0.75) == []
    dh = np.hypot(*(positions[:, 0, :2] - positions[:, 1, :2]).T)
    assert np.all(dh >= 1.788 - 1e-9) and dh[-1] >= 2.0
    starts[1, 0] = 4.4
    status = link.send(goals_msg(41, starts, goals))
    assert not status.ok
    assert ('starts of drone_0 and drone_1 are closer than the vehicles allow: 1.400 m apart '
            'horizontally (needs 1.500 m)') in status.message


def test_parameters_are_validated(ros):
    link = Link(ros)
    node = link.node
    for name, value, reason in [('dt', -0.25, 'dt out of range'),
                                ('tau', 0.1, 'at least dt'),
                                ('radius', math.inf, 'radius out of range'),
                                ('v_h', 0.0, 'v_h out of range'),
                                ('seed', -3, 'seed'),
                                ('room', [0.0, 7.0, 16.0, 0.0, 0.0, 6.0], 'room')]:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful
        assert reason in result.reason
    assert node.get_parameter('dt').value == 0.25
    assert node.set_parameters([Parameter('tau', value=3.0)])[0].successful
    assert node.get_parameter('tau').value == 3.0
    with pytest.raises(InvalidParameterValueException):
        OrcaPlannerNode(context=ros.context, parameter_overrides=[Parameter('v_h', value=0.0)])


@pytest.mark.parametrize('override, name', [('dt:=-0.25', 'dt'), ('v_h:=0.0', 'v_h'),
                                            ('seed:=1.5', 'seed')])
def test_the_executable_exits_with_one_line_on_a_bad_override(override, name):
    result = subprocess.run([executable('orca_planner', 'orca_planner'), '--ros-args',
                             '-p', override], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('orca_planner: bad parameter: '), lines
    assert name in lines[0] and 'Traceback' not in result.stderr


def test_the_installed_node_plans_across_processes(ros, processes):
    # the executable `ros2 run orca_planner orca_planner` would start, with a parameter
    planner = processes.start([executable('orca_planner', 'orca_planner'), '--ros-args',
                               '-p', 'seed:=3'])
    plans = ros.collect(NominalPlan, topics.NOMINAL, latched_qos())
    statuses = ros.collect(PlanStatus, topics.PLAN_STATUS, STATUS_QOS)
    goals = ros.publisher(FormationGoals, topics.GOALS, latched_qos())
    # the status is volatile: make sure the planner's status publisher is known first
    ros.wait_for(lambda: goals.get_subscription_count() > 0
                 and ros.helper.count_publishers(topics.PLAN_STATUS) > 0, 60.0,
                 'the planner process on the graph')
    ros.spin_for(0.5)
    starts, ends = room_swap()
    goals.publish(goals_msg(30, starts, ends))
    ros.wait_for(lambda: plans or planner.poll() is not None, 60.0, 'the plan from the process')
    assert planner.poll() is None, ProcessGroup.stop(planner)
    assert plans[-1].switch_id == 30
    ros.wait_for(lambda: statuses, 10.0, 'its status')
    assert statuses[-1].ok
    out, err = ProcessGroup.stop(planner)
    assert "switch 30 ('test')" in out + err


def test_simple_ranges_are_in_the_descriptors(ros):
    node = OrcaPlannerNode(context=ros.context)
    margin = node.describe_parameter('margin').floating_point_range[0]
    assert margin.from_value == 0.0 and math.isfinite(margin.to_value)
    assert node.describe_parameter('bias').floating_point_range[0].from_value == 0.0
    assert node.describe_parameter('seed').integer_range[0].from_value == 0
    for name, value in [('margin', -0.1), ('perturbation', math.inf), ('bias', math.nan),
                        ('seed', -1)]:
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and name in result.reason, (name, result.reason)
    assert node.set_parameters([Parameter('margin', value=0.0)])[0].successful
    node.destroy_node()
