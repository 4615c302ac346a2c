"""Close start pairs (issue 13) in the smoother and its checker."""

import numpy as np
import pytest

from formation_core.model import Limits
from orca_planner import orca
from spline_smoother import checks
from spline_smoother.smoother import SmoothingError, smooth_plan

#: Planning radius (0.75 m physical and a 0.25 m safety margin) and the physical radius, m.
RADIUS, START_RADIUS, HALF_HEIGHT = 1.0, 0.75, 1.0


def fault_plan():
    """An ORCA plan from the fault test's pair (1.788 m apart, 0.254 m vertically)."""
    starts = np.array([[3.0, 3.0, 1.5], [4.788, 3.0, 1.754], [3.0, 6.0, 1.5]])
    goals = np.array([[3.0, 8.0, 1.5], [6.0, 3.0, 1.5], [6.0, 7.0, 1.5]])
    return orca.plan(starts, goals, RADIUS, HALF_HEIGHT, start_radius=START_RADIUS)


def test_close_starts_smooth_into_a_checked_plan():
    times, positions = fault_plan()
    result = smooth_plan(times, positions, Limits(), RADIUS, HALF_HEIGHT,
                         start_radius=START_RADIUS)
    assert result.check.safe, result.check.message
    # never closer than they started: the minimum is the start distance
    assert result.check.min_horizontal_separation >= 1.788 - 1e-6
    assert result.check.worst_pair == ['drone_0', 'drone_1']
    # the same trajectories under the normal rule conflict at the start
    plain = checks.check_plan(result.curves, RADIUS, HALF_HEIGHT, Limits())
    assert not plain.safe and plain.windows[0].pair == (0, 1)
    assert plain.windows[0].start == pytest.approx(0.0)
    # without the start rule the smoother refuses the plan (its B-splines conflict at t = 0)
    with pytest.raises(SmoothingError, match='plan refused: drone_0 and drone_1 are 1.788 m'):
        smooth_plan(times, positions, Limits(), RADIUS, HALF_HEIGHT)


def pair_curves(*xs):
    """Degree-1 paths of two drones at one height, the second xs[k] m from the first."""
    times = 0.25 * np.arange(len(xs))
    positions = np.zeros((len(xs), 2, 3))
    positions[:, :, 2] = 1.5
    positions[:, 1, 0] = xs
    return checks.nominal_curves(times, positions)


def separated(*xs, start_radius=START_RADIUS):
    return checks.separation(pair_curves(*xs), RADIUS, HALF_HEIGHT, start_radius=start_radius)


def test_the_checker_holds_a_close_pair_to_its_start_distance_until_clear():
    for xs in ((1.8, 1.8, 2.1, 3.0), (1.8, 2.5, 2.5)):
        result = separated(*xs)
        assert result.separation_ok, (xs, result.message)
        assert result.min_horizontal_separation == pytest.approx(1.8, abs=1e-3)
    closer = separated(1.8, 1.7, 2.5)
    assert not closer.separation_ok
    assert 'start distance' in closer.message and '1.700 m apart' in closer.message
    assert closer.windows[0].pair == (0, 1)
    # clear, then back inside the planning distance: the normal rule
    again = separated(1.8, 2.5, 1.9, 2.5)
    assert not again.separation_ok and '1.900 m apart' in again.message
    assert 't = 0.500 s' in again.message
    # never clear
    never = separated(1.8, 1.9, 1.95)
    assert not never.separation_ok and 'never clear' in never.message
    # without the rule, or from inside the physical distance: refused at the start
    assert not separated(1.8, 2.5, 2.5, start_radius=None).separation_ok
    assert not separated(1.4, 2.5, 2.5).separation_ok


def test_a_smoothed_plan_that_brings_a_close_pair_closer_is_refused():
    curves = pair_curves(1.8, 1.75, 2.5, 3.0)
    fast = Limits(v_h=10.0, a_h=100.0, v_v=10.0, a_v=100.0)
    report = checks.check_plan(curves, RADIUS, HALF_HEIGHT, fast, start_radius=START_RADIUS)
    assert not report.safe and 'start distance' in report.message
