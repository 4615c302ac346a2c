"""The markers node over real DDS: the MarkerArray on /formation/markers against the team state.

The test publishes the team state on the real topics (poses, the supervisor's TeamHealth and
TeamHold, a TrajectorySet, FormationGoals) and reads what the node publishes; the last test
starts the node as a process with its run script from a team config.
"""

import os

import numpy as np
import pytest
import yaml
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from scipy.interpolate import BSpline

from formation_core import topics
from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.conversions import curve_to_msg, point_msgs, seconds_stamp
from formation_msgs.msg import (DroneHealth, FormationGoals, TeamHealth, TeamHold,
                                TrajectorySet)
from formation_testing.harness import latched_qos
from geometry_msgs.msg import PoseStamped
from visualization_msgs.msg import Marker, MarkerArray

from ground_station.markers import HEALTH_COLOURS
from ground_station.markers_node import MARKERS_QOS, MarkersNode

ROOT = os.environ.get('FORMATION_ROOT', os.path.join(os.path.dirname(__file__), '..', '..',
                                                     '..'))
NAMES = ['drone_0', 'drone_1', 'drone_2']
# drone_0 and drone_1 1.0 m apart at one height (inside 2 x 0.6 m, the node's radius);
# drone_2 far off
POSITIONS = {'drone_0': (2.0, 4.0, 2.0), 'drone_1': (3.0, 4.0, 2.0), 'drone_2': (5.0, 10.0, 2.0)}
GOALS = {'drone_0': (2.0, 6.0, 2.0), 'drone_1': (4.0, 6.0, 2.0), 'drone_2': (5.0, 12.0, 2.0)}
ROOM = [0.0, 7.0, 0.0, 16.0, 0.0, 6.0]


def curves():
    out = {}
    for name in NAMES:
        start, goal = np.array(POSITIONS[name]), np.array(GOALS[name])
        points = start + np.array([0, 0, 0.1, 0.5, 0.9, 1, 1])[:, None] * (goal - start)
        points[3, 2] += 0.5    # a bump, so the path is no straight line
        out[name] = BSplineCurve(clamped_uniform_knots(4, 5.0), points, 3)
    return out


class Team:
    """The team state, published by the test on the real topics."""

    def __init__(self, ros):
        self.ros = ros
        self.poses = {n: ros.publisher(PoseStamped, topics.uwb_pose(n), qos_profile_sensor_data)
                      for n in NAMES}
        self.health = ros.publisher(TeamHealth, topics.HEALTH, latched_qos())
        self.holds = ros.publisher(TeamHold, topics.TEAM_HOLD, latched_qos())
        self.trajectories = ros.publisher(TrajectorySet, topics.TRAJECTORIES, latched_qos())
        self.goals = ros.publisher(FormationGoals, topics.GOALS, latched_qos())
        self.healthy = {n: True for n in NAMES}
        self.positions = dict(POSITIONS)
        self.timer = ros.helper.create_timer(0.05, self.tick)   # poses 20 Hz, health 5 Hz
        self.ticks = 0

    def now(self):
        return self.ros.helper.get_clock().now().nanoseconds * 1e-9

    def tick(self):
        for name, publisher in self.poses.items():
            msg = PoseStamped()
            msg.header.stamp, msg.header.frame_id = seconds_stamp(self.now()), 'world'
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = \
                self.positions[name]
            msg.pose.orientation.w = 1.0
            publisher.publish(msg)
        if self.ticks % 4 == 0 and self.healthy is not None:
            msg = TeamHealth(healthy=all(self.healthy.values()), drones=[
                DroneHealth(drone=n, healthy=h) for n, h in self.healthy.items()])
            msg.header.stamp = seconds_stamp(self.now())
            self.health.publish(msg)
        self.ticks += 1

    def plan(self, switch_id, start, duration=5.0):
        msg = TrajectorySet(switch_id=switch_id, duration=duration, pattern='test',
                            trajectories=[curve_to_msg(n, c) for n, c in curves().items()])
        msg.header.stamp, msg.header.frame_id = seconds_stamp(start), 'world'
        msg.check.safe = True
        self.trajectories.publish(msg)
        goals = FormationGoals(switch_id=switch_id, pattern='test', drone_names=NAMES,
                               goals=point_msgs([GOALS[n] for n in NAMES]))
        goals.header.frame_id = 'world'
        self.goals.publish(goals)


@pytest.fixture
def node(ros):
    markers = MarkersNode(context=ros.context, parameter_overrides=[
        Parameter('drones', value=NAMES), Parameter('radius', value=0.6),
        Parameter('half_height', value=0.9), Parameter('room', value=ROOM),
        Parameter('path_dt', value=0.25), Parameter('health_timeout', value=0.6)])
    return ros.add(markers)


def latest(arrays):
    """What a viewer draws after ``arrays``: each ADD replaces its key, DELETE removes it,
    DELETEALL clears (lifetimes aside: the arrays come well within them)."""
    drawn = {}
    for array in arrays:
        for m in array.markers:
            if m.action == Marker.DELETEALL:
                drawn.clear()
            elif m.action == Marker.DELETE:
                drawn.pop((m.ns, m.id), None)
            else:
                drawn[(m.ns, m.id)] = m
    return drawn


def wait_for_markers(ros, arrays, predicate, what, timeout=8.0):
    ros.wait_for(lambda: bool(arrays) and predicate(latest(arrays)), timeout, what)
    return latest(arrays)


def colour(marker):
    return (marker.color.r, marker.color.g, marker.color.b, marker.color.a)


def test_the_markers_follow_the_team_state(ros, node):
    arrays = ros.collect(MarkerArray, topics.MARKERS, MARKERS_QOS)
    team = Team(ros)
    team.healthy['drone_2'] = False
    team.plan(3, team.now() + 30.0)   # the hold below comes before the plan's end

    def complete(drawn):
        return (all(('drones', i) in drawn and ('paths', i) in drawn and ('goals', i) in drawn
                    for i in range(3))
                and colour(drawn[('drones', 2)]) == pytest.approx(HEALTH_COLOURS['lost']))

    drawn = wait_for_markers(ros, arrays, complete, 'every drone, path and goal drawn')
    # the first array a new subscriber gets clears what a predecessor left
    assert arrays[0].markers[0].action == Marker.DELETEALL
    assert all(m.action != Marker.DELETEALL for array in arrays[1:] for m in array.markers)
    for (ns, _), marker in drawn.items():
        assert marker.header.frame_id == 'world'
        # the drones 1 s (lifetime); the paths, goals and room, sent once a plan_period
        # (1 s), 2 s
        life = 2 if ns in ('paths', 'goals', 'room') else 1
        assert (marker.lifetime.sec, marker.lifetime.nanosec) == (life, 0), ns
    # the drones in every array, the paths, goals and room about once a second
    count = len(arrays)
    ros.spin_for(0.7)
    recent = arrays[count:]
    assert len(recent) >= 3
    assert all(any(m.ns == 'drones' for m in array.markers) for array in recent)
    assert sum(any(m.ns == 'paths' for m in array.markers) for array in recent) <= 2
    for index, name in enumerate(NAMES):
        cylinder = drawn[('drones', index)]
        assert cylinder.type == Marker.CYLINDER
        assert (cylinder.scale.x, cylinder.scale.y, cylinder.scale.z) == \
            pytest.approx((1.2, 1.2, 1.8))
        p = cylinder.pose.position
        assert (p.x, p.y, p.z) == pytest.approx(POSITIONS[name])
        assert drawn[('names', index)].type == Marker.TEXT_VIEW_FACING
        goal = drawn[('goals', index)].pose.position
        assert (goal.x, goal.y, goal.z) == pytest.approx(GOALS[name])
        # the path: the trajectory sampled every path_dt, against scipy's evaluator
        path = drawn[('paths', index)]
        assert path.type == Marker.LINE_STRIP
        curve = curves()[name]
        times = np.arange(0.0, 5.0 + 1e-9, 0.25)
        expected = BSpline(curve.knots, curve.control_points, 3)(times)
        np.testing.assert_allclose([[q.x, q.y, q.z] for q in path.points], expected,
                                   atol=1e-9)
    assert colour(drawn[('drones', 0)]) == pytest.approx(HEALTH_COLOURS['ok'])
    assert drawn[('names', 2)].text == 'drone_2 (lost)'
    assert drawn[('names', 0)].text == 'drone_0'
    # the red segment joins exactly the close pair
    red = drawn[('conflicts', 0)]
    assert red.type == Marker.LINE_LIST and len(red.points) == 2
    np.testing.assert_allclose(sorted((q.x, q.y, q.z) for q in red.points),
                               sorted([POSITIONS['drone_0'], POSITIONS['drone_1']]))
    room = drawn[('room', 0)]
    assert room.type == Marker.LINE_LIST and len(room.points) == 24

    # the pair moves apart to exactly the safety distance (safe): the red segment is deleted
    team.positions['drone_1'] = (3.2, 4.0, 2.0)
    count = len(arrays)
    wait_for_markers(ros, arrays, lambda d: ('conflicts', 0) not in d, 'no red segment')
    assert any((m.ns, m.id, m.action) == ('conflicts', 0, Marker.DELETE)
               for array in arrays[count:] for m in array.markers)

    # a team hold stops the plan: the healthy drones hold, the unhealthy one is still lost
    hold = TeamHold(hold_id=1, switch_id=3, reason='test')
    hold.header.stamp = seconds_stamp(team.now())
    team.holds.publish(hold)
    drawn = wait_for_markers(
        ros, arrays, lambda d: colour(d[('drones', 0)]) == pytest.approx(
            HEALTH_COLOURS['holding']), 'the held drones drawn holding')
    assert colour(drawn[('drones', 1)]) == pytest.approx(HEALTH_COLOURS['holding'])
    assert colour(drawn[('drones', 2)]) == pytest.approx(HEALTH_COLOURS['lost'])
    assert drawn[('names', 0)].text == 'drone_0 (holding)'

    # goals of a switch without drone_2: its goal is deleted
    goals = FormationGoals(switch_id=4, drone_names=NAMES[:2],
                           goals=point_msgs([GOALS[n] for n in NAMES[:2]]))
    count = len(arrays)
    team.goals.publish(goals)
    wait_for_markers(ros, arrays, lambda d: ('goals', 2) not in d, 'the goal of drone_2 gone')
    assert any((m.ns, m.id, m.action) == ('goals', 2, Marker.DELETE)
               for array in arrays[count:] for m in array.markers)

    # the supervisor goes silent: the health is unknown after health_timeout
    team.healthy = None
    drawn = wait_for_markers(
        ros, arrays, lambda d: all(colour(d[('drones', i)]) == pytest.approx(
            HEALTH_COLOURS['unknown']) for i in range(3)), 'every drone unknown')


def test_bad_parameters_are_refused_with_the_reason(ros, node):
    with pytest.raises(ParameterException, match='lifetime must be longer than one period'):
        MarkersNode(context=ros.context, parameter_overrides=[
            Parameter('lifetime', value=0.05)])
    result = node.set_parameters([Parameter('room', value=[0.0, 1.0, 0.0, 1.0, 2.0, 1.0])])[0]
    assert not result.successful and 'room' in result.reason
    result = node.set_parameters([Parameter('path_dt', value=-1.0)])[0]
    assert not result.successful and 'path_dt out of range' in result.reason
    assert node.get_parameter('path_dt').value == 0.25
    assert node.set_parameters([Parameter('lifetime', value=2.0)])[0].successful


def test_the_run_script_draws_the_vehicles_own_cylinder(ros, processes, tmp_path):
    config = tmp_path / 'team.yaml'
    config.write_text(yaml.safe_dump({
        'drones': [{'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14700'},
                   {'name': 'b', 'mavlink_url': 'udpout:127.0.0.1:14701'}],
        'vehicle': {'radius': 0.5, 'half_height': 0.4, 'safety_margin': 0.3}}))
    arrays = ros.collect(MarkerArray, topics.MARKERS, MARKERS_QOS)
    pose = ros.publisher(PoseStamped, topics.uwb_pose('b'), qos_profile_sensor_data)
    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 1.0, 2.0, 1.5
    timer = ros.helper.create_timer(0.1, lambda: pose.publish(msg))
    processes.start([os.path.join(ROOT, 'scripts', 'markers'), str(config), '--params-dir',
                     str(tmp_path / 'params')])
    drawn = wait_for_markers(ros, arrays, lambda d: ('drones', 1) in d, 'the cylinder of b',
                             timeout=30.0)
    ros.helper.destroy_timer(timer)
    cylinder = drawn[('drones', 1)]
    # the vehicle's own radius (0.5 m), not the planning radius (0.8 m); unknown health
    assert (cylinder.scale.x, cylinder.scale.z) == pytest.approx((1.0, 0.8))
    assert colour(cylinder) == pytest.approx(HEALTH_COLOURS['unknown'])
    assert ('drones', 0) not in drawn                      # a has no pose
    assert ('room', 0) in drawn


def test_the_show_flies_on_when_the_markers_node_exits(tmp_path):
    from types import SimpleNamespace
    from ground_station.show import Show, ShowError
    config = tmp_path / 'team.yaml'
    config.write_text(yaml.safe_dump({'drones': [
        {'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14710', 'home': [1.0, 1.0, 0.0]}]}))
    lines = []
    show = Show(config, tmp_path / 'runs', 1.0, ['circle'], say=lines.append)
    alive, dead = SimpleNamespace(poll=lambda: None), SimpleNamespace(poll=lambda: 1)
    show.named = {'supervisor': alive, 'markers': dead}
    show.check_processes()
    show.check_processes()
    warnings = [line for line in lines if 'markers exited' in line]
    assert len(warnings) == 1 and 'the flight goes on without it' in warnings[0]
    show.named['supervisor'] = dead
    with pytest.raises(ShowError, match=r'node process\(es\) supervisor exited'):
        show.check_processes()
