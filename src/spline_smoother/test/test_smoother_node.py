import re
import subprocess

from formation_core import ros as formation_ros, topics
from formation_core.conversions import curve_from_msg, point_msgs, stamp_seconds
from formation_testing.processes import executable
from formation_msgs.msg import NominalPath, NominalPlan, PlanStatus, TrajectorySet
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from spline_smoother.smoother_node import SplineSmoother

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)


def _plan(switch_id=7, gap=2.5, n=3, duration=10.0, dt=0.25):
    times = np.arange(0, duration + 1e-9, dt)
    msg = NominalPlan(switch_id=switch_id, pattern='lanes', transition_duration=duration,
                      radius=0.75, half_height=1.0)
    msg.header.frame_id = topics.WORLD_FRAME
    for i in range(n):
        start = np.array([1.5, 2.0 + gap * i, 2.0])
        points = start + (times / duration)[:, None] * np.array([4.0, 0.0, 1.0])
        msg.paths.append(NominalPath(drone=f'drone_{i}', dt=dt, points=point_msgs(points)))
    return msg


@pytest.fixture
def smoother(ros):
    node = ros.add(SplineSmoother(context=ros.context,
                                  parameter_overrides=[Parameter('start_delay', value=3.0)]))
    trajectories = ros.collect(TrajectorySet, topics.TRAJECTORIES, LATCHED)
    statuses = ros.collect(PlanStatus, topics.PLAN_STATUS, STATUS)
    publisher = ros.publisher(NominalPlan, topics.NOMINAL, LATCHED)
    ros.wait_for(lambda: publisher.get_subscription_count() > 0, 10.0, 'the subscription')
    return node, publisher, trajectories, statuses


def test_publishes_checked_trajectories(ros, smoother):
    node, publisher, trajectories, statuses = smoother
    plan = _plan()
    sent = node.get_clock().now().nanoseconds * 1e-9
    publisher.publish(plan)
    ros.wait_for(lambda: trajectories and statuses, 60.0, 'the trajectory set and status')
    out = trajectories[0]
    assert out.switch_id == 7 and out.pattern == 'lanes'
    assert out.header.frame_id == topics.WORLD_FRAME
    start = stamp_seconds(out.header.stamp)
    assert sent + 2.9 <= start <= sent + 3.0 + 30.0
    assert [t.drone for t in out.trajectories] == ['drone_0', 'drone_1', 'drone_2']
    assert out.check.safe and out.check.message == ''
    assert out.check.radius == 0.75 and out.check.half_height == 1.0
    assert out.check.min_horizontal_separation == pytest.approx(2.5, abs=1e-3)
    assert out.check.max_speed_h <= 1.0 and out.check.max_accel_v <= 0.5
    for trajectory, path in zip(out.trajectories, plan.paths):
        curve = curve_from_msg(trajectory)
        assert curve.end == pytest.approx(out.duration)
        first, last = path.points[0], path.points[-1]
        np.testing.assert_allclose(curve(0.0), [first.x, first.y, first.z], atol=1e-9)
        np.testing.assert_allclose(curve(out.duration), [last.x, last.y, last.z], atol=1e-9)
    status = statuses[0]
    assert status.ok and status.stage == PlanStatus.STAGE_SMOOTHER and status.switch_id == 7
    assert '3 trajectories' in status.message


def test_refuses_an_unsafe_plan_and_keeps_running(ros, smoother):
    node, publisher, trajectories, statuses = smoother
    publisher.publish(_plan(switch_id=8, gap=1.0))           # lanes 1 m apart, 1.5 m needed
    ros.wait_for(lambda: statuses, 60.0, 'the refusal')
    assert not statuses[0].ok and statuses[0].switch_id == 8
    assert re.search(r'drone_\d and drone_\d are 1.000 m apart horizontally \(need 1.5 m\)',
                     statuses[0].message) and 't = ' in statuses[0].message
    ros.spin_for(0.5)
    assert trajectories == []

    bad = _plan(switch_id=9)
    bad.paths[1].points.pop()
    publisher.publish(bad)
    ros.wait_for(lambda: len(statuses) >= 2, 60.0, 'the second refusal')
    assert not statuses[1].ok and 'points' in statuses[1].message

    nan = _plan(switch_id=10)
    nan.paths[0].points[3].x = float('nan')
    publisher.publish(nan)
    ros.wait_for(lambda: len(statuses) >= 3, 60.0, 'the third refusal')
    assert not statuses[2].ok and 'NaN' in statuses[2].message

    publisher.publish(_plan(switch_id=11))
    ros.wait_for(lambda: trajectories, 60.0, 'a trajectory set after the refusals')
    assert trajectories[0].switch_id == 11


def test_parameters_are_validated(ros, smoother):
    node = smoother[0]
    assert node.get_parameter('sample_dt').value == 0.05
    assert node.get_parameter('v_h').value == 1.0
    for name, value in (('v_h', -1.0), ('max_tilt_deg', 95.0), ('polygon_sides', 5),
                        ('room', [0.0, 7.0, 16.0, 0.0, 0.0, 6.0]), ('time_scale_step', 1.0)):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and name in result.reason
    assert node.set_parameters([Parameter('v_h', value=0.8)])[0].successful
    assert node.settings()[0].v_h == 0.8


@pytest.mark.parametrize('name, value, words', [
    ('polygon_sides', 7, 'polygon_sides must be 4 plus a multiple of 2, got 7'),
    ('v_h', 0.0, 'v_h must be > 0, got 0.0'),
    ('refine_rounds', -1, 'refine_rounds must be >= 0, got -1'),
    ('max_tilt_deg', 90.0, 'max_tilt_deg must be in (0, 90) degrees, got 90.0'),
    ('time_scale_step', 1.0, 'time_scale_step must be > 1, got 1.0'),
])
def test_a_bad_override_is_refused_at_start(ros, name, value, words):
    with pytest.raises(formation_ros.BAD_PARAMETER_ERRORS) as raised:
        SplineSmoother(context=ros.context, parameter_overrides=[Parameter(name, value=value)])
    assert formation_ros.one_line(raised.value) == words


def test_ranges_are_in_the_descriptors(smoother):
    v_h, sides = smoother[0].describe_parameters(['v_h', 'polygon_sides'])
    assert v_h.floating_point_range[0].from_value == formation_ros.POSITIVE_LOW
    assert v_h.description.endswith('; > 0')
    assert sides.integer_range[0].from_value == 4 and sides.integer_range[0].step == 2


def test_the_executable_says_what_is_wrong_in_one_line():
    result = subprocess.run([executable('spline_smoother', 'spline_smoother'), '--ros-args',
                             '-p', 'start_delay:=-2.0'], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == ('spline_smoother: bad parameter: start_delay must be >= 0, '
                                     'got -2.0')
