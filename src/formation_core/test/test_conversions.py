from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.conversions import (curve_from_msg, curve_to_msg, curves_from_set, point_msgs,
                                        points_array, seconds_stamp, stamp_seconds,
                                        vector_msgs)
from formation_msgs.msg import TrajectorySet
import numpy as np
import pytest


def test_points_round_trip():
    array = np.random.default_rng(8).normal(size=(5, 3))
    np.testing.assert_array_equal(points_array(point_msgs(array)), array)
    np.testing.assert_array_equal(points_array(vector_msgs(array)), array)
    assert points_array([]).shape == (0, 3)


def test_curve_round_trip():
    curve = BSplineCurve(clamped_uniform_knots(6, 4.0), np.random.default_rng(9).normal(
        size=(9, 3)))
    msg = curve_to_msg('drone_3', curve)
    assert msg.drone == 'drone_3' and msg.degree == 3
    back = curve_from_msg(msg)
    np.testing.assert_array_equal(back.control_points, curve.control_points)
    np.testing.assert_array_equal(back(np.linspace(0, 4, 9)), curve(np.linspace(0, 4, 9)))


def test_malformed_trajectory_message_raises():
    msg = curve_to_msg('d', BSplineCurve([0, 0, 1, 1], [[0, 0, 0], [1, 1, 1]], 1))
    msg.knots = [0.0, 1.0]
    with pytest.raises(ValueError, match='knots'):
        curve_from_msg(msg)


def test_a_set_gives_its_well_formed_curves_and_names_the_malformed_ones():
    good = curve_to_msg('a', BSplineCurve([0, 0, 1, 1], [[0, 0, 0], [1, 1, 1]], 1))
    bad = curve_to_msg('b', BSplineCurve([0, 0, 1, 1], [[0, 0, 0], [1, 1, 1]], 1))
    bad.knots = [0.0, 1.0]
    curves, problems = curves_from_set(TrajectorySet(trajectories=[good, bad]))
    assert list(curves) == ['a'] and list(problems) == ['b'] and 'knots' in problems['b']
    np.testing.assert_array_equal(curves['a'](0.5), [0.5, 0.5, 0.5])


@pytest.mark.parametrize('seconds', [0.0, 1.5, 1_700_000_000.123456789, 12.9999999999])
def test_stamps(seconds):
    stamp = seconds_stamp(seconds)
    assert 0 <= stamp.nanosec < 1_000_000_000
    assert stamp_seconds(stamp) == pytest.approx(seconds, abs=2e-9)


def test_plan_status():
    from builtin_interfaces.msg import Time
    from formation_core.conversions import plan_status
    from formation_msgs.msg import PlanStatus
    status = plan_status(PlanStatus.STAGE_PLANNER, 7, False, 'drone_2 cannot arrive',
                         Time(sec=3))
    assert (status.switch_id, status.stage, status.ok) == (7, PlanStatus.STAGE_PLANNER, False)
    assert status.message == 'drone_2 cannot arrive'
    assert status.header.frame_id == 'world' and status.header.stamp.sec == 3
