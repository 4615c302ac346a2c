"""Close start pairs (issue 13): inside the planning distance, outside the physical one."""

import numpy as np
import pytest

from formation_core import separation
from orca_planner import checks, orca

#: Planning radius (0.75 m physical and a 0.25 m safety margin) and the physical radius, m.
RADIUS, START_RADIUS, HALF_HEIGHT = 1.0, 0.75, 1.0


def fault_starts():
    """The fault test's pair: 1.788 m apart horizontally, 0.254 m vertically, and a third."""
    starts = np.array([[3.0, 3.0, 1.5], [4.788, 3.0, 1.754], [3.0, 6.0, 1.5]])
    goals = np.array([[3.0, 8.0, 1.5], [6.0, 3.0, 1.5], [6.0, 7.0, 1.5]])
    return starts, goals


def horizontal(positions, i, j):
    return np.hypot(*(positions[:, i, :2] - positions[:, j, :2]).T)


def test_close_starts_are_found_by_the_shared_rule():
    starts, _ = fault_starts()
    i, j, dh = separation.close_starts(starts, RADIUS, HALF_HEIGHT, START_RADIUS)
    assert i.tolist() == [0] and j.tolist() == [1]
    assert dh[0] == pytest.approx(1.788)
    # inside the physical distance, or clear vertically: not a close start pair
    assert len(separation.close_starts(starts, RADIUS, HALF_HEIGHT, 0.95)[0]) == 0
    starts[1, 2] = 3.6
    assert len(separation.close_starts(starts, RADIUS, HALF_HEIGHT, START_RADIUS)[0]) == 0


def test_close_starts_plan_apart_and_never_come_closer():
    starts, goals = fault_starts()
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, start_radius=START_RADIUS)
    times, positions = result.times, result.positions
    np.testing.assert_allclose(positions[0], starts)
    np.testing.assert_allclose(positions[-1], goals)
    # the plan is verified under the start rule, and the normal rule sees the start
    assert checks.conflicts(times, positions, RADIUS, HALF_HEIGHT, START_RADIUS) == []
    plain = checks.conflicts(times, positions, RADIUS, HALF_HEIGHT)
    assert [c.pair for c in plain] == [(0, 1)] and plain[0].t < 0.25
    # never closer than it started; clear of the planning distance within a few steps
    dh = horizontal(positions, 0, 1)
    clear = int(np.argmax(dh >= 2.0 * RADIUS))
    assert 0 < clear <= 4
    assert np.all(dh[:clear + 1] >= dh[0] - 1e-9)
    assert np.all(dh[clear:] >= 2.0 * RADIUS - 1e-9)


def test_close_starts_are_refused_without_start_radius_and_inside_the_physical_distance():
    starts, goals = fault_starts()
    with pytest.raises(ValueError, match='starts of drone 0 and drone 1 are closer than the '
                       r'vehicles allow: 1\.788 m apart horizontally \(needs 2\.000 m\)'):
        orca.plan(starts, goals, RADIUS, HALF_HEIGHT)
    starts[1, 0] = 4.4
    with pytest.raises(ValueError, match='starts of drone 0 and drone 1 are closer than the '
                       r'vehicles allow: 1\.400 m apart horizontally \(needs 1\.500 m\)'):
        orca.plan(starts, goals, RADIUS, HALF_HEIGHT, start_radius=START_RADIUS)


def test_goals_still_need_the_planning_distance():
    starts, goals = fault_starts()
    goals[1] = goals[0] + [1.8, 0.0, 0.0]
    with pytest.raises(ValueError, match='goals of drone 0 and drone 1 are closer than the '
                       r'vehicles allow: 1\.800 m apart horizontally \(needs 2\.000 m\)'):
        orca.plan(starts, goals, RADIUS, HALF_HEIGHT, start_radius=START_RADIUS)


def pair_plan(*xs):
    """Two drones at one height, the second at x = xs[k] from the first at sample k."""
    times = 0.25 * np.arange(len(xs))
    positions = np.zeros((len(xs), 2, 3))
    positions[:, :, 2] = 1.5
    positions[:, 1, 0] = xs
    return times, positions


def test_the_checker_holds_a_close_pair_to_its_start_distance_until_clear():
    def found(*xs):
        return checks.conflicts(*pair_plan(*xs), RADIUS, HALF_HEIGHT, START_RADIUS)

    assert found(1.8, 1.8, 2.1, 3.0) == []          # held, then apart
    assert found(1.8, 2.5, 2.5) == []
    closer = found(1.8, 1.7, 2.5)                   # closer than it started
    assert len(closer) == 1 and closer[0].pair == (0, 1)
    assert closer[0].t == pytest.approx(0.25) and closer[0].horizontal == pytest.approx(1.7)
    # clear, then back inside the planning distance: the normal rule
    again = found(1.8, 2.5, 1.9, 2.5)
    assert len(again) == 1 and again[0].t == pytest.approx(0.5)
    assert again[0].horizontal == pytest.approx(1.9)
    # never clear: a conflict at the end of the plan
    never = found(1.8, 1.9, 1.95)
    assert len(never) == 1 and never[0].t == pytest.approx(0.5)
    # without the start rule every one of them conflicts at the start
    assert checks.conflicts(*pair_plan(1.8, 2.5, 2.5), RADIUS, HALF_HEIGHT)[0].t < 0.25
    # a start inside the physical distance gets no allowance
    assert len(found(1.4, 2.5, 2.5)) == 1
