import math

from formation_core.bspline import BSplineCurve
from formation_core.flatness import ActuatorLimits
from formation_core.model import Limits, Room
import numpy as np
from orca_planner import checks as orca_checks
import pytest
from spline_smoother import checks, cnubs
from spline_smoother.smoother import SmootherOptions, SmoothingError, smooth_plan


def _lanes(n=6, dx=4.0, duration=10.0, dt=0.25):
    """n drones on parallel lanes 2.5 m apart, straight lines, synchronized arrival."""
    times = np.arange(0, duration + 1e-9, dt)
    starts = np.column_stack([np.full(n, 1.5), 2.0 + 2.5 * np.arange(n), np.full(n, 2.0)])
    goals = starts + [dx, 0.0, 1.0]
    s = np.clip(times / duration, 0, 1)[:, None, None]
    return times, starts + s * (goals - starts)


def _around(duration=12.0, radius=2.05):
    """Drone 0 flies half a circle around drone 1, which hovers: safe by 5 cm."""
    times = np.arange(0, duration + 1e-9, 0.25)
    center = np.array([3.5, 8.0, 2.0])
    angle = -np.pi / 2 + np.pi * times / duration
    moving = center + np.column_stack([radius * np.cos(angle), radius * np.sin(angle),
                                       0 * times])
    return times, np.stack([moving, np.tile(center, (len(times), 1))], axis=1)


def _bounds_hold(curves, limits):
    for curve in curves:
        t = np.arange(curve.start, curve.end, 0.001)
        v, a = curve.evaluate(t, 1), curve.evaluate(t, 2)
        assert np.max(np.hypot(v[:, 0], v[:, 1])) <= limits.v_h
        assert np.max(np.abs(v[:, 2])) <= limits.v_v
        assert np.max(np.hypot(a[:, 0], a[:, 1])) <= limits.a_h
        assert np.max(np.abs(a[:, 2])) <= limits.a_v


def test_team_of_straight_lines():
    times, positions = _lanes()
    result = smooth_plan(times, positions, Limits(), 1.0, 1.0, room=Room())
    assert result.check.safe and result.check.synchronized
    # the smoother's own outputs must hover at both ends: required, not only reported
    assert result.check.hover_required and result.check.hover_ends
    assert result.check.min_horizontal_separation == pytest.approx(2.5, abs=1e-3)
    assert result.duration >= 10.0
    for drone, curve in enumerate(result.curves):
        np.testing.assert_allclose(curve(0.0), positions[0, drone], atol=1e-12)
        np.testing.assert_allclose(curve(result.duration), positions[-1, drone], atol=1e-12)
        assert curve.end == pytest.approx(result.duration)
    _bounds_hold(result.curves, Limits())


def test_refinement_removes_a_conflict_introduced_by_smoothing():
    times, positions = _around()
    options = SmootherOptions(jerk_weight=5.0)       # smooth enough to cut the corner
    plain = [BSplineCurve(*cnubs.fit(times, positions[:, d], 1, 1, 0.5, 0.5, jerk_weight=5.0))
             for d in range(2)]
    before = checks.check_plan(plain, 1.0, 1.0, Limits(), Room())
    assert not before.safe and before.min_horizontal_separation < 1.95
    assert orca_checks.conflicts(times, positions, 1.0, 1.0) == []

    result = smooth_plan(times, positions, Limits(), 1.0, 1.0, room=Room(), options=options)
    assert result.check.safe and result.rounds >= 1
    assert result.check.min_horizontal_separation >= 2.0
    assert result.time_scale == 1.0                  # fixed by refinement, not by slowing
    _bounds_hold(result.curves, Limits())
    # the rest is unchanged: before the padded conflict window the curve is the plain fit
    window_start = before.windows[0].start - options.refine_pad
    if result.rounds == 1 and window_start > 0.5:
        early = np.linspace(0, window_start - 0.5, 50)
        np.testing.assert_allclose(result.curves[0](early), plain[0](early), atol=1e-9)


def test_refinement_fails_loudly_when_out_of_rounds():
    times, positions = _around()
    with pytest.raises(SmoothingError, match='drone_0 and drone_1') as caught:
        smooth_plan(times, positions, Limits(), 1.0, 1.0, room=Room(),
                    options=SmootherOptions(jerk_weight=5.0, refine_rounds=0))
    assert caught.value.check.safe is False
    report = caught.value.check
    assert 0.0 < report.worst_time < 12.0
    assert f't = {report.worst_time:.3f} s' in str(caught.value)


def test_nominal_at_full_speed_is_slowed_down():
    """ORCA flies at v_h from the first step; hover ends need more time: time scaling."""
    times, positions = _lanes(n=3, dx=10.0)       # exactly 1 m/s for 10 s
    result = smooth_plan(times, positions, Limits(), 1.0, 1.0)
    assert result.check.safe and result.time_scale > 1.0
    assert result.duration > 10.0
    assert result.plan_times[-1] == pytest.approx(result.duration)
    _bounds_hold(result.curves, Limits())


def test_thrust_and_tilt_limits_slow_the_maneuver():
    times, positions = _lanes(n=2, dx=6.0, duration=8.0)
    actuator = ActuatorLimits(max_tilt=math.radians(2.0))
    plain = smooth_plan(times, positions, Limits(), 1.0, 1.0, actuator=None)
    assert checks.actuator_extremes(plain.curves[0])['max_tilt'] > actuator.max_tilt
    result = smooth_plan(times, positions, Limits(), 1.0, 1.0, actuator=actuator)
    assert result.check.actuator_ok and result.check.max_tilt <= actuator.max_tilt
    assert result.time_scale > plain.time_scale


def test_a_conflicting_nominal_plan_is_refused():
    # the planner checks its own nominal plan; a conflicting one handed to the smoother
    # still ends in a refusal, since the B-splines fitted to it conflict too
    times, positions = _lanes(n=2)
    positions[:, 1, 1] = positions[:, 0, 1] + 1.0           # lanes 1 m apart, radius 1
    with pytest.raises(SmoothingError, match='plan refused: drone_0 and drone_1 are 1.000 m'):
        smooth_plan(times, positions, Limits(), 1.0, 1.0)


@pytest.mark.parametrize(('times', 'positions', 'message'), [
    (np.arange(3.0), np.zeros((3, 2, 2)), 'shape'),
    (np.arange(3.0), np.full((3, 2, 3), np.nan), 'NaN'),
    (np.zeros(3), np.zeros((3, 2, 3)), 'increasing'),
])
def test_bad_nominal_input(times, positions, message):
    with pytest.raises(ValueError, match=message):
        smooth_plan(times, positions)


def test_options_are_validated():
    with pytest.raises(ValueError, match='knot_interval'):
        SmootherOptions(knot_interval=0.0)
    with pytest.raises(ValueError, match='refine_rounds'):
        SmootherOptions(refine_rounds=-1)
    with pytest.raises(ValueError, match='time_scale_step'):
        SmootherOptions(time_scale_step=1.0)


def test_knot_insertion_keeps_the_curve():
    from formation_core.bspline import clamped_uniform_knots
    from spline_smoother.smoother import insert_knots
    rng = np.random.default_rng(0)
    curve = BSplineCurve(clamped_uniform_knots(8, 8.0), rng.normal(size=(11, 3)))
    finer = insert_knots(curve, [0.5, 2.25, 2.5, 7.9])
    assert len(finer.control_points) == 15
    t = np.linspace(0, 8, 801)
    np.testing.assert_allclose(finer(t), curve(t), atol=1e-12)
    np.testing.assert_allclose(finer.evaluate(t, 2), curve.evaluate(t, 2), atol=1e-9)
