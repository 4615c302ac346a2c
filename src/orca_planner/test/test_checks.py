"""The continuous-time conflict checker and the start/goal checks."""

import numpy as np
import pytest

from formation_core import separation
from orca_planner import capt, checks, scenarios


def two_drone_plan(a0, a1, b0, b1, duration=1.0):
    times = np.array([0.0, duration])
    positions = np.array([[a0, b0], [a1, b1]], dtype=float)
    return times, positions


def test_crossing_between_samples_is_found():
    # the drones cross at t = 0.5 s; at both samples they are 10 m apart
    times, positions = two_drone_plan([-5, 0, 0], [5, 0, 0], [0, -5, 0.5], [0, 5, 0.5])
    found = checks.conflicts(times, positions, 1.0, 1.0)
    assert separation.is_safe(positions[0], 1.0, 1.0)
    assert separation.is_safe(positions[1], 1.0, 1.0)
    assert len(found) == 1
    assert found[0].pair == (0, 1)
    assert found[0].t == pytest.approx(0.5, abs=1e-6)
    assert found[0].horizontal == pytest.approx(0.0, abs=1e-5)
    assert found[0].vertical == pytest.approx(0.5)


@pytest.mark.parametrize('height, expected', [
    (1.99, 1),   # inside the downwash: conflict
    (2.0, 0),    # exactly h_i + h_j apart vertically: safe (the rule is strict)
    (2.5, 0),    # well above: safe however close in plan view
])
def test_passing_over_needs_the_full_vertical_clearance(height, expected):
    times, positions = two_drone_plan([-5, 0, 0], [5, 0, 0], [0, -5, height], [0, 5, height])
    assert len(checks.conflicts(times, positions, 1.0, 1.0)) == expected


def test_touching_the_boundary_is_safe():
    # closest approach exactly 2 r at mid-interval
    times, positions = two_drone_plan([-5, 0, 0], [5, 0, 0], [5, 2, 0], [-5, 2, 0])
    assert checks.conflicts(times, positions, 1.0, 1.0) == []
    times, positions = two_drone_plan([-5, 0, 0], [5, 0, 0], [5, 1.999, 0], [-5, 1.999, 0])
    assert len(checks.conflicts(times, positions, 1.0, 1.0)) == 1


def test_vertical_crossing_with_horizontal_overlap():
    # one above the other, swapping heights: the vertical gap passes below 2 h only mid-way
    times, positions = two_drone_plan([0, 0, 0], [0, 0, 4], [0.5, 0, 4], [0.5, 0, 0], 4.0)
    found = checks.conflicts(times, positions, 1.0, 1.0)
    assert len(found) == 1
    assert found[0].t == pytest.approx(2.0, abs=1e-6)
    assert found[0].horizontal == pytest.approx(0.5)
    assert found[0].vertical == pytest.approx(0.0, abs=1e-6)


def test_a_conflict_across_samples_is_reported_once():
    # parallel flight 1 m apart for 10 samples
    times = np.arange(11) * 0.25
    positions = np.zeros((11, 2, 3))
    positions[:, 0, 0] = times
    positions[:, 1, 0] = times
    positions[:, 1, 1] = 1.0
    found = checks.conflicts(times, positions, 1.0, 1.0)
    assert len(found) == 1
    assert found[0].horizontal == pytest.approx(1.0)
    # two separate episodes are two entries
    positions[4:7, 1, 2] = 5.0
    found = checks.conflicts(times, positions, 1.0, 1.0)
    assert len(found) == 2
    assert found[0].t < found[1].t


def dense_conflict_pairs(times, positions, radius, half_height, per_interval=200):
    fine = np.concatenate([np.linspace(times[k], times[k + 1], per_interval, endpoint=False)
                           for k in range(len(times) - 1)] + [times[-1:]])
    n = positions.shape[1]
    sampled = np.stack([np.stack([np.interp(fine, times, positions[:, i, d]) for d in range(3)],
                                 axis=-1) for i in range(n)], axis=1)
    conflict, i, j = separation.conflict_mask(sampled, radius, half_height)
    hit = conflict.any(axis=0)
    return set(zip(i[hit].tolist(), j[hit].tolist()))


@pytest.mark.parametrize('seed', range(4))
def test_exact_check_agrees_with_dense_sampling(seed):
    # random piecewise-linear plans: every pair dense sampling catches is found, and every
    # reported time really breaks the rule
    rng = np.random.default_rng(seed)
    n, count = 12, 9
    times = np.cumsum(rng.uniform(0.2, 0.6, count))
    positions = np.cumsum(rng.normal(0, 0.8, (count, n, 3)), axis=0)
    positions[0] = rng.uniform(0, 8, (n, 3))
    positions[1:] += positions[0]
    found = checks.conflicts(times, positions, 0.6, 0.5)
    exact_pairs = {c.pair for c in found}
    assert dense_conflict_pairs(times, positions, 0.6, 0.5) <= exact_pairs
    for c in found:
        i, j, t, dh, dv = c.i, c.j, c.t, c.horizontal, c.vertical
        k = np.searchsorted(times, t, side='right') - 1
        k = min(k, len(times) - 2)
        f = (t - times[k]) / (times[k + 1] - times[k])
        p = positions[k] + f * (positions[k + 1] - positions[k])
        assert np.hypot(*(p[i, :2] - p[j, :2])) == pytest.approx(dh, abs=1e-9)
        assert abs(p[i, 2] - p[j, 2]) == pytest.approx(dv, abs=1e-9)
        assert separation.in_conflict(dh, dv, 1.2, 1.0)


def test_single_sample_and_single_drone():
    positions = np.array([[[0, 0, 0], [1, 0, 0]]], dtype=float)
    assert len(checks.conflicts([0.0], positions, 1.0, 1.0)) == 1
    assert checks.conflicts([0.0, 1.0], np.zeros((2, 1, 3)), 1.0, 1.0) == []


@pytest.mark.parametrize('times, positions, message', [
    ([0.0, 1.0], np.zeros((3, 2, 3)), 'samples'),
    ([0.0, 0.0], np.zeros((2, 2, 3)), 'increasing'),
    ([0.0, 1.0], np.zeros((2, 2, 2)), 'shape'),
    ([0.0, np.nan], np.zeros((2, 2, 3)), 'finite'),
    ([], np.zeros((0, 2, 3)), 'non-empty'),
])
def test_bad_plans_are_rejected(times, positions, message):
    with pytest.raises(ValueError, match=message):
        checks.conflicts(times, positions, 1.0, 1.0)


def test_bad_vehicle_is_rejected():
    with pytest.raises(ValueError, match='radius'):
        checks.conflicts([0.0, 1.0], np.zeros((2, 2, 3)), -1.0, 1.0)


def test_min_horizontal_separation_is_exact_between_samples():
    times, positions = two_drone_plan([-5, 0, 0], [5, 0, 0], [5, 3, 1], [-5, 3, 1])
    assert checks.min_horizontal_separation(times, positions, 1.0, 10.0) == pytest.approx(3.0)
    assert checks.min_horizontal_separation(times, positions, 1.0) == pytest.approx(3.0)
    closest = checks.closest_approach(times, positions, 1.0, 10.0)
    assert closest.pair == (0, 1)
    assert closest.t == pytest.approx(0.5)
    assert closest.horizontal == pytest.approx(3.0) and closest.vertical == pytest.approx(1.0)
    # vertically clear pairs do not count
    positions[:, 1, 2] = 5.0
    assert checks.min_horizontal_separation(times, positions, 1.0, 10.0) == np.inf
    assert checks.closest_approach(times, positions, 1.0, 10.0) is None


def test_endpoint_checks_name_the_drones():
    names = ['a', 'b', 'c']
    starts = np.array([[0, 0, 1], [5, 0, 1], [10, 0, 1]], dtype=float)
    goals = starts + [0, 5, 0]
    checks.check_endpoints(starts, goals, 1.0, 1.0, names)
    same = starts.copy()
    same[2] = same[1]
    with pytest.raises(ValueError, match='b and c start at the same point'):
        checks.check_endpoints(same, goals, 1.0, 1.0, names)
    close = goals.copy()
    close[1] = close[0] + [1.5, 0, 0.5]
    with pytest.raises(ValueError, match='goals of a and b are closer than the vehicles allow'):
        checks.check_endpoints(starts, close, 1.0, 1.0, names)
    with pytest.raises(ValueError, match='3 starts but 2 goals'):
        checks.check_endpoints(starts, goals[:2], 1.0, 1.0)
    with pytest.raises(ValueError, match='no drones'):
        checks.check_endpoints(np.zeros((0, 3)), np.zeros((0, 3)), 1.0, 1.0)
    bad = goals.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match='goal of c is not finite'):
        checks.check_endpoints(starts, bad, 1.0, 1.0, names)


def test_straight_lines_give_the_same_conflicts_however_they_are_sampled():
    # CAPT's lines sampled every 0.25 s or only at their two ends are the same motion
    starts, goals = scenarios.random_cube(200, 0)
    times, positions = capt.plan(starts, goals)
    sampled = checks.conflicts(times, positions, 1.0, 1.0)
    ends = checks.conflicts(times[[0, -1]], positions[[0, -1]], 1.0, 1.0)
    assert len(sampled) == 2
    assert [c.pair for c in sampled] == [c.pair for c in ends]
    np.testing.assert_allclose([(c.t, c.horizontal, c.vertical) for c in sampled],
                               [(c.t, c.horizontal, c.vertical) for c in ends], atol=1e-6)
