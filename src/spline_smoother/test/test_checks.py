import math

from formation_core import separation
from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.flatness import ActuatorLimits, thrust_attitude, tilt
from formation_core.model import Limits, Room
from formation_core.separation import conflict_mask
import numpy as np
from orca_planner import checks as orca_checks
import pytest
from scipy.interpolate import BSpline
from spline_smoother import checks, cnubs


def _linear(start, velocity, duration=10.0, segments=10):
    """A cubic B-spline that is exactly p(t) = start + velocity t (Greville abscissae)."""
    knots = clamped_uniform_knots(segments, duration)
    greville = (knots[1:-3] + knots[2:-2] + knots[3:-1]) / 3.0
    return BSplineCurve(knots, np.asarray(start) + greville[:, None] * np.asarray(velocity))


def _hover_line(start, end, duration=10.0):
    times = np.arange(0, duration + 1e-9, 0.25)
    points = np.asarray(start) + (times / duration)[:, None] * (np.subtract(end, start))
    return BSplineCurve(*cnubs.fit(times, points, 1.0, 1.0, 0.5, 0.5))


def _random_curve(seed, duration=10.0):
    rng = np.random.default_rng(seed)
    knots = clamped_uniform_knots(12, duration)
    control = np.cumsum(rng.normal(scale=0.6, size=(15, 3)), axis=0) + [3.0, 8.0, 3.0]
    return BSplineCurve(knots, control)


def test_finds_a_conflict_between_nominal_samples():
    """Two drones cross 2.8 cm apart at t = 5.145 s; radius 5 cm (10 cm needed).

    At the nominal 0.25 s step the closest samples are 15 cm apart, so fixed-step sampling
    sees nothing; the checker must find the conflict and its time.
    """
    d = 0.04
    a = _linear([0.0, 0.0, 2.0], [1.0, 0.0, 0.0])
    b = _linear([5.125 + d, -5.125, 2.0], [0.0, 1.0, 0.0])
    samples = np.arange(0, 10.0001, 0.25)
    positions = np.stack([a(samples), b(samples)], axis=1)
    assert not np.any(conflict_mask(positions, 0.05, 1.0)[0])        # fixed step misses it
    for dt in (0.25, checks.CHECK_DT):
        report = checks.check_plan([a, b], 0.05, 1.0, Limits(2, 2, 1, 1), dt=dt)
        assert not report.safe
        assert report.worst_pair == ['drone_0', 'drone_1']
        assert report.worst_time == pytest.approx(5.125 + d / 2, abs=2e-3)
        assert report.min_horizontal_separation == pytest.approx(d / math.sqrt(2),
                                                                 abs=1e-3)
        assert report.windows[0].start <= 5.145 <= report.windows[0].end
        assert 'drone_0 and drone_1' in report.message and '5.14' in report.message


def test_clear_pass_is_safe_and_minimum_is_exact():
    d = 3.0
    a = _linear([0.0, 0.0, 2.0], [1.0, 0.0, 0.0])
    b = _linear([5.125 + d, -5.125, 2.0], [0.0, 1.0, 0.0])
    report = checks.check_plan([a, b], 1.0, 1.0, Limits(2, 2, 1, 1))
    assert report.separation_ok and report.conflicts == []
    assert report.min_horizontal_separation == pytest.approx(d / math.sqrt(2), abs=1e-3)
    assert report.separation_bound >= d / math.sqrt(2) - 1e-3 - 1e-9
    assert report.worst_time == pytest.approx(5.125 + d / 2, abs=0.01)
    # constant speed: no hover at the ends, reported but not a safety failure by default
    assert report.safe and not report.hover_ends and not report.hover_required
    assert report.failures == [] and report.message == ''


def test_hover_ends_count_only_when_required():
    moving = _linear([0.0, 0.0, 2.0], [1.0, 0.0, 0.0])
    hovering = _hover_line([3.0, 8.0, 2.0], [5.0, 8.0, 3.0])
    for curve, hover in ((moving, False), (hovering, True)):
        free = checks.check_plan([curve], 1.0, 1.0, Limits(2, 2, 1, 1))
        strict = checks.check_plan([curve], 1.0, 1.0, Limits(2, 2, 1, 1), require_hover=True)
        assert free.hover_ends is hover and strict.hover_ends is hover
        assert free.safe and not free.hover_required and strict.hover_required
        assert strict.safe is hover
        assert strict.message == ('' if hover else 'drone_0 does not start and end hovering')


@pytest.mark.parametrize(('height', 'safe'), [(4.1, True), (3.9, False)])
def test_downwash_is_the_vertical_extent(height, safe):
    still = _hover_line([3.0, 8.0, 2.0], [3.0, 8.0, 2.0], duration=12.0)
    over = _hover_line([3.0, 4.0, height], [3.0, 12.0, height], duration=12.0)
    report = checks.check_plan([still, over], 0.75, 1.0, Limits())
    assert report.safe is safe
    if safe:
        assert report.min_horizontal_separation == math.inf
        assert report.worst_pair is None
    else:
        assert report.min_horizontal_separation == pytest.approx(0.0, abs=1e-3)
        assert report.worst_time == pytest.approx(6.0, abs=0.01)


@pytest.mark.parametrize('seed', range(3))
def test_peaks_are_exact(seed):
    curve = _random_curve(seed)
    t = np.linspace(0, 10.0, 100001)
    v, a = curve.evaluate(t, 1), curve.evaluate(t, 2)
    sampled = {'speed_h': np.hypot(v[:, 0], v[:, 1]).max(), 'speed_v': np.abs(v[:, 2]).max(),
               'accel_h': np.hypot(a[:, 0], a[:, 1]).max(), 'accel_v': np.abs(a[:, 2]).max()}
    extremes = checks.curve_extremes(curve)
    for key, value in sampled.items():
        assert value <= extremes[key] + 1e-9
        assert extremes[key] - value <= 1e-3
    p = curve(t)
    np.testing.assert_allclose(extremes['lower'], p.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(extremes['upper'], p.max(axis=0), atol=1e-6)


@pytest.mark.parametrize('seed', range(3))
def test_minimum_separation_against_dense_sampling(seed):
    curves = [_random_curve(seed * 3 + k) for k in range(3)]
    report = checks.check_plan(curves, 0.3, 1.0, Limits(9, 9, 9, 9))
    t = np.arange(0, 10.0, 2e-4)
    positions = np.stack([c(t) for c in curves], axis=1)
    dense = math.inf
    for i, j in ((0, 1), (0, 2), (1, 2)):
        delta = positions[:, i] - positions[:, j]
        overlap = np.abs(delta[:, 2]) < 2.0
        if np.any(overlap):
            dense = min(dense, np.hypot(delta[overlap, 0], delta[overlap, 1]).min())
    got = report.min_horizontal_separation
    assert got <= dense + checks.TOLERANCE + 1e-9
    assert got >= dense - 1e-3
    assert report.separation_bound <= got


def test_room_limits_goals_and_timing():
    inside = _hover_line([2.0, 2.0, 2.0], [5.0, 8.0, 3.0])
    outside = _hover_line([2.0, 12.0, 2.0], [6.6, 12.0, 2.0])   # 6.6 + 0.75 > 7
    report = checks.check_plan([inside, outside], 0.75, 1.0, Limits(), Room(),
                               names=['a', 'b'])
    assert report.room_ok is False and report.outside_room == [1]
    assert not report.safe and 'b leaves the room' in report.message

    report = checks.check_plan([inside], 0.75, 1.0, Limits(v_h=0.5), Room())
    assert not report.limits_ok and 'speed h' in report.message

    report = checks.check_plan([inside], 0.75, 1.0, Limits(), Room(),
                               starts=[[2.0, 2.0, 2.0]], goals=[[5.0, 8.0, 2.0]])
    assert report.start_reached and report.goal_reached is False
    assert 'from its goal' in report.message

    late = _hover_line([2.0, 14.0, 2.0], [5.0, 14.0, 3.0], duration=12.0)
    report = checks.check_plan([inside, late], 0.75, 1.0, Limits(), Room())
    assert not report.synchronized and not report.safe

    report = checks.check_plan([inside, _hover_line([5, 14, 2], [2, 14, 3])], 0.75, 1.0,
                               Limits(), Room())
    assert report.safe and report.message == '' and report.failures == []


def test_actuator_extremes_are_exact():
    curve = _random_curve(5)
    t = np.linspace(0, 10.0, 100001)
    a = curve.evaluate(t, 2)
    thrust = thrust_attitude(a)[0]
    stats = checks.actuator_extremes(curve)
    assert stats['max_tilt'] == pytest.approx(tilt(a).max(), abs=1e-6)
    assert stats['max_thrust'] == pytest.approx(thrust.max(), abs=1e-6)
    assert stats['min_thrust'] == pytest.approx(thrust.min(), abs=1e-6)
    report = checks.check_plan([curve], 0.75, 1.0, Limits(9, 9, 9, 9),
                               actuator=ActuatorLimits(max_tilt=stats['max_tilt'] - 0.01))
    assert report.actuator_ok is False and not report.safe


def test_nominal_paths_are_checked_as_the_planner_checks_them():
    # the same rule and the same record as orca_planner.checks on degree-1 curves
    times = np.arange(0, 4.01, 0.25)
    still = np.tile([3.0, 8.0, 2.0], (len(times), 1))

    def passing(gap):
        moving = np.column_stack([3.0 + gap + 0 * times, 4.0 + 2 * times, 2.0 + 0 * times])
        return np.stack([still, moving], axis=1)

    for gap in (1.9, 1.995, 2.0, 2.5):
        positions = passing(gap)
        exact = orca_checks.conflicts(times, positions, 1.0, 1.0)
        found = checks.conflicts(checks.nominal_curves(times, positions), 1.0, 1.0)
        assert [c.pair for c in found] == [c.pair for c in exact], gap
        for ours, theirs in zip(found, exact):
            assert ours.horizontal == pytest.approx(theirs.horizontal, abs=1e-6)
            assert separation.in_conflict(ours.horizontal, ours.vertical, 2.0, 2.0)


def _scipy(curve):
    return BSpline(curve.knots, curve.control_points, curve.degree)


def _as_dict(curve, name):
    return {'drone': name, 'degree': curve.degree, 'knots': curve.knots.tolist(),
            'control_points': curve.control_points.tolist()}


def test_scipy_splines_and_plan_file_dicts_are_checked_like_curves():
    curves = [_random_curve(seed) for seed in range(3)]
    reference = checks.check_plan(curves, 0.3, 1.0, Limits(9, 9, 9, 9), Room())
    keys = ('safe', 'min_horizontal_separation', 'worst_time', 'max_speed_h', 'max_speed_v',
            'max_accel_h', 'max_accel_v', 'room_ok', 'hover_ends')
    for form in ([_scipy(c) for c in curves], [_as_dict(c, f'drone_{i}') for i, c in
                                               enumerate(curves)]):
        report = checks.check_plan(form, 0.3, 1.0, Limits(9, 9, 9, 9), Room())
        for key in keys:
            assert getattr(report, key) == getattr(reference, key), key
    # scipy allows more coefficients than len(t) - k - 1; the extra ones are not part of it
    padded = BSpline(curves[0].knots, np.vstack([curves[0].control_points, [[50, 50, 50]]]),
                     3)
    np.testing.assert_array_equal(checks.as_curves([padded])[0].control_points,
                                  curves[0].control_points)
    # plan-file dicts name their drones; the degree defaults to 3 like the tuple form
    named = [_as_dict(c, name) for c, name in zip(curves, 'abc')]
    del named[1]['degree']
    report = checks.check_plan(named, 0.3, 1.0, Limits(9, 9, 9, 9))
    assert set(report.worst_pair) <= set('abc')


def test_scipy_and_dict_trajectories_find_the_same_conflict():
    a = _linear([0.0, 0.0, 2.0], [1.0, 0.0, 0.0])
    b = _linear([5.165, -5.125, 2.0], [0.0, 1.0, 0.0])
    for form in ([_scipy(a), _scipy(b)], [_as_dict(a, 'a'), _as_dict(b, 'b')]):
        report = checks.check_plan(form, 0.05, 1.0, Limits(2, 2, 1, 1))
        assert not report.safe
        assert report.worst_time == pytest.approx(5.145, abs=2e-3)


def test_bad_input():
    curve = _random_curve(0)
    with pytest.raises(ValueError, match='radius'):
        checks.check_plan([curve], 0.0, 1.0, Limits())
    with pytest.raises(ValueError, match='no trajectories'):
        checks.check_plan([], 1.0, 1.0, Limits())
    with pytest.raises(ValueError, match='trajectory 0'):
        checks.check_plan([([0, 1], [[0, 0, 0]], 3)], 1.0, 1.0, Limits())
    with pytest.raises(ValueError, match='names'):
        checks.check_plan([curve], 1.0, 1.0, Limits(), names=['a', 'b'])
    with pytest.raises(ValueError, match="trajectory 0: missing field 'knots'"):
        checks.check_plan([{'control_points': [[0, 0, 0]] * 4}], 1.0, 1.0, Limits())
    with pytest.raises(ValueError, match='trajectory 0: .*knots'):
        checks.check_plan([{'knots': [0, 1], 'control_points': [[0, 0, 0]] * 4}], 1.0, 1.0,
                          Limits())
    with pytest.raises(ValueError, match='one trajectory per drone'):
        checks.check_plan(_scipy(curve), 1.0, 1.0, Limits())
    with pytest.raises(ValueError, match=r'trajectory 0: control points must be \[x, y, z\]'):
        checks.check_plan([BSpline(curve.knots, curve.control_points[:, 0], 3)], 1.0, 1.0,
                          Limits())


def _dense_pairs(curves, radius, half_height, count=20001):
    t = np.linspace(curves[0].start, curves[0].end, count)
    positions = np.stack([curve(t) for curve in curves], axis=1)
    conflict, i, j = conflict_mask(positions, radius, half_height)
    hit = conflict.any(axis=0)
    return set(zip(i[hit].tolist(), j[hit].tolist()))


@pytest.mark.parametrize('seed', range(4))
def test_every_conflict_dense_sampling_finds_is_found(seed):
    # random cubic teams: the B-spline evaluator finds every pair that dense sampling (0.5 ms)
    # catches, and each Conflict it reports really breaks the rule at its time
    curves = [_random_curve(seed * 10 + k) for k in range(6)]
    radius, half_height = 0.6, 0.8
    found = checks.conflicts(curves, radius, half_height)
    assert _dense_pairs(curves, radius, half_height) <= {c.pair for c in found}
    for c in found:
        dh, dv = separation.pair_distances(np.stack([curves[c.i](c.t), curves[c.j](c.t)]))
        assert (float(dh[0]), float(dv[0])) == pytest.approx((c.horizontal, c.vertical),
                                                             abs=1e-9)
        assert separation.in_conflict(c.horizontal, c.vertical, 2 * radius, 2 * half_height)
    report = checks.check_plan(curves, radius, half_height, Limits(9, 9, 9, 9))
    # the same pairs (check_plan also sharpens the minimum, so it may evaluate deeper points)
    assert {c.pair for c in report.conflicts} == {c.pair for c in found}
    assert report.safe is (not found)
    assert checks.min_horizontal_separation(curves, half_height) == pytest.approx(
        report.min_horizontal_separation, abs=checks.TOLERANCE)


@pytest.mark.parametrize('seed', range(4))
def test_both_evaluators_agree_on_piecewise_linear_plans(seed):
    # the same random nominal plan through orca_planner.checks (exact roots) and through the
    # B-spline branch and bound on its degree-1 curves: the same conflicting pairs
    rng = np.random.default_rng(seed)
    n, count = 10, 9
    times = np.cumsum(rng.uniform(0.2, 0.6, count))
    positions = np.cumsum(rng.normal(0, 0.8, (count, n, 3)), axis=0) + rng.uniform(0, 8, (n, 3))
    exact = orca_checks.conflicts(times, positions, 0.6, 0.5)
    ours = checks.conflicts(checks.nominal_curves(times, positions), 0.6, 0.5)
    assert {c.pair for c in ours} == {c.pair for c in exact}
    assert orca_checks.min_horizontal_separation(times, positions, 0.5) == pytest.approx(
        checks.min_horizontal_separation(checks.nominal_curves(times, positions), 0.5),
        abs=checks.TOLERANCE)
