"""Dynamic patterns: the rest-to-rest TPBVP, rotations, figure-eight and spiral references."""

import math

import numpy as np
import pytest

from formation_core import separation
from formation_core.model import Limits
from pattern_server import dynamic, shapes

SLACK = 1e-9


def integrates(values, derivatives, dt, tol):
    """values[k+1] - values[k] equals the trapezoid integral of derivatives within tol."""
    step = np.diff(values, axis=0)
    trapezoid = 0.5 * dt * (derivatives[1:] + derivatives[:-1])
    return float(np.max(np.abs(step - trapezoid))) <= tol


def test_the_paper_240_degree_rotation():
    t, theta, omega, alpha = dynamic.rotation_profile(math.radians(240.0))
    # w j < a^2: the acceleration peaks at sqrt(w j) before the velocity limit is reached;
    # duration = angle / w + 2 sqrt(w / j)
    expected = math.radians(240.0) / 0.4 + 2.0 * math.sqrt(0.4 / 1.0)
    profile = dynamic.rest_to_rest(math.radians(240.0), 0.4, 1.0, 1.0)
    assert profile.duration == pytest.approx(expected, rel=1e-12)
    assert profile.duration == pytest.approx(11.737, abs=1e-3)
    assert t[-1] == pytest.approx(11.75)  # the first 0.05 s sample at or after the end
    assert theta[-1] == math.radians(240.0)
    assert np.max(np.abs(omega)) == pytest.approx(0.4)
    assert np.max(np.abs(alpha)) <= math.sqrt(0.4) + SLACK


@pytest.mark.parametrize('angle', [math.radians(240.0), -math.pi / 2, 0.05, 4 * math.pi, 1e-4])
@pytest.mark.parametrize('limits', [(0.4, 1.0, 1.0), (1.0, 0.5, 2.0), (0.2, 0.3, 0.1)])
def test_rotation_profile_rest_to_rest_within_limits(angle, limits):
    w_max, a_max, j_max = limits
    dt = 0.01
    t, theta, omega, alpha = dynamic.rotation_profile(angle, w_max, a_max, j_max, dt)
    assert t[0] == 0.0 and np.allclose(np.diff(t), dt)
    assert theta[0] == 0.0 and theta[-1] == angle
    for rate in (omega, alpha):
        assert rate[0] == 0.0 and rate[-1] == 0.0
    assert np.max(np.abs(omega)) <= w_max * (1 + SLACK)
    assert np.max(np.abs(alpha)) <= a_max * (1 + SLACK)
    # the jerk: the profile's own value and the sampled change of alpha
    jerk = dynamic.rest_to_rest(angle, w_max, a_max, j_max).evaluate(t)[3]
    assert np.max(np.abs(jerk)) <= j_max * (1 + SLACK)
    assert np.max(np.abs(np.diff(alpha))) <= j_max * dt * (1 + 1e-6)
    # consistent: omega integrates to theta, alpha to omega
    assert integrates(theta, omega, dt, j_max * dt ** 3)
    assert integrates(omega, alpha, dt, j_max * dt ** 2)
    # monotone towards the goal
    assert np.all(np.sign(angle) * np.diff(theta) >= -1e-15)


@pytest.mark.parametrize('distance, limits', [
    (10.0, (1.0, 1.0, 1.0)),    # cruise at v_max, a_max reached
    (10.0, (0.4, 1.0, 1.0)),    # cruise at v_max, a_max not reached
    (1.2, (1.0, 0.5, 2.0)),     # a_max reached, v_max not
    (0.01, (1.0, 1.0, 1.0)),    # neither: pure jerk triangle
])
def test_rest_to_rest_is_on_a_limit(distance, limits):
    """Time-optimal: slowed down 2 % it is within every limit, sped up 2 % it breaks one."""
    profile = dynamic.rest_to_rest(distance, *limits)
    t = np.linspace(0.0, profile.duration, 20001)
    x, v, a, j = profile.evaluate(t)
    peaks = np.array([np.max(np.abs(v)), np.max(np.abs(a)), np.max(np.abs(j))])
    ratio = peaks / np.array(limits)
    assert np.all(ratio <= 1 + SLACK)
    faster = ratio * np.array([1 / 0.98, 1 / 0.98 ** 2, 1 / 0.98 ** 3])
    assert np.any(faster > 1.0)
    assert x[-1] == distance and v[-1] == 0.0 and a[-1] == 0.0


def test_rest_to_rest_stretched_to_a_duration():
    fastest = dynamic.rest_to_rest(2.0, 0.4, 1.0, 1.0)
    slow = dynamic.rest_to_rest(2.0, 0.4, 1.0, 1.0, duration=2 * fastest.duration)
    assert slow.duration == pytest.approx(2 * fastest.duration)
    t = np.linspace(0, slow.duration, 2001)
    x, v, a, _ = slow.evaluate(t)
    assert x[-1] == 2.0 and np.max(np.abs(v)) == pytest.approx(0.2, rel=1e-3)
    with pytest.raises(ValueError, match='at least'):
        dynamic.rest_to_rest(2.0, 0.4, 1.0, 1.0, duration=0.5 * fastest.duration)


def test_zero_rotation_is_one_sample_at_rest():
    t, theta, omega, alpha = dynamic.rotation_profile(0.0)
    np.testing.assert_array_equal(t, [0.0])
    np.testing.assert_array_equal(theta, [0.0])


@pytest.mark.parametrize(('arguments', 'name'), [
    ((math.nan,), 'angle'), ((1.0, 0.0), 'w_max'), ((1.0, 0.4, -1.0), 'a_max'),
    ((1.0, 0.4, 1.0, math.inf), 'j_max'), ((1.0, 0.4, 1.0, 1.0, 0.0), 'dt')])
def test_rotation_profile_bad_input_names_the_argument(arguments, name):
    with pytest.raises(ValueError, match=f'^{name} must be'):
        dynamic.rotation_profile(*arguments)


def ring(radius, n=6, center=(3.5, 8.0), z=3.0):
    angle = 2 * np.pi * np.arange(n) / n
    return np.column_stack([center[0] + radius * np.cos(angle),
                            center[1] + radius * np.sin(angle), np.full(n, z)])


@pytest.mark.parametrize('radius', [0.5, 1.0, 2.5, 5.0, 9.0])
def test_rotation_reference_keeps_the_translational_limits(radius):
    points = ring(radius)
    limits = Limits()
    reference = dynamic.rotation_reference(points, math.radians(240.0), limits=limits)
    found = dynamic.check_limits(reference, limits)
    assert found['max_speed_v'] == 0.0 and found['max_accel_v'] == 0.0
    w, a, j = dynamic.rotation_limits(radius, limits)
    assert w <= 0.4 and a <= 1.0 and j == 1.0
    if radius == 0.5:
        assert (w, a) == (0.4, 1.0)  # the paper's limits are safe this close to the axis
    if radius >= 2.5:
        assert a < 1.0  # lowered for the outer drones
    np.testing.assert_array_equal(reference.positions[0], points)
    np.testing.assert_array_equal(reference.velocities[[0, -1]], 0.0)
    np.testing.assert_array_equal(reference.accelerations[[0, -1]], 0.0)
    # rigid: the formation keeps its shape; it ends turned by the angle about its centre
    gaps = np.linalg.norm(reference.positions[:, :, None] - reference.positions[:, None], axis=-1)
    np.testing.assert_allclose(gaps, gaps[:1].repeat(len(gaps), 0), atol=1e-9)
    turned = ring(radius) - [3.5, 8.0, 0.0]
    c, s = math.cos(math.radians(240.0)), math.sin(math.radians(240.0))
    expected = np.column_stack([c * turned[:, 0] - s * turned[:, 1],
                                s * turned[:, 0] + c * turned[:, 1], turned[:, 2]])
    np.testing.assert_allclose(reference.final, expected + [3.5, 8.0, 0.0], atol=1e-9)
    # consistent p, v, a (a fine step makes the trapezoid error small next to a 1 % slip)
    fine = dynamic.rotation_reference(points, math.radians(240.0), limits=limits, dt=0.005)
    size = max(radius, 1.0)
    assert integrates(fine.positions, fine.velocities, fine.dt, 1e-6 * size)
    assert integrates(fine.velocities, fine.accelerations, fine.dt, 1e-5 * size)


def pentagram():
    return shapes.static_goals('pentagram', 6)


@pytest.mark.parametrize('limits', [Limits(), Limits(0.5, 0.4, 0.2, 0.2)])
def test_figure_eight_reference(limits):
    points = pentagram()
    reference = dynamic.figure_eight_reference(points, 4.0, 1.0, yaw=0.3, limits=limits)
    dynamic.check_limits(reference, limits)
    np.testing.assert_array_equal(reference.positions[0], points)
    np.testing.assert_allclose(reference.final, points, atol=1e-9)  # once around, back home
    np.testing.assert_array_equal(reference.velocities[[0, -1]], 0.0)
    np.testing.assert_array_equal(reference.accelerations[[0, -1]], 0.0)
    # it is an eight: the offset reaches +-half_length along the long axis and crosses itself
    offset = reference.positions[:, 0] - points[0]
    along = offset[:, :2] @ np.array([-math.sin(0.3), math.cos(0.3)])
    assert along.max() == pytest.approx(4.0, abs=1e-3)
    assert along.min() == pytest.approx(-4.0, abs=1e-3)
    # the whole team moves together: the same offset for every drone
    np.testing.assert_allclose(reference.positions - points, np.repeat(
        offset[:, None], len(points), 1), atol=1e-9)
    fine = dynamic.figure_eight_reference(points, 4.0, 1.0, yaw=0.3, limits=limits, dt=0.005)
    assert integrates(fine.positions, fine.velocities, fine.dt, 1e-6)
    assert integrates(fine.velocities, fine.accelerations, fine.dt, 1e-5)
    assert separation.min_horizontal_separation(reference.positions, 1.0) == pytest.approx(
        separation.min_horizontal_separation(points, 1.0))


@pytest.mark.parametrize('angle, climb, expansion', [(2 * math.pi, 1.0, 1.0),
                                                     (-math.pi, -0.5, 1.3),
                                                     (4 * math.pi, 2.0, 1.1)])
def test_spiral_reference(angle, climb, expansion):
    points = pentagram()
    limits = Limits()
    reference = dynamic.spiral_reference(points, angle, climb, expansion, limits=limits)
    dynamic.check_limits(reference, limits)
    np.testing.assert_array_equal(reference.positions[0], points)
    np.testing.assert_array_equal(reference.velocities[[0, -1]], 0.0)
    np.testing.assert_array_equal(reference.accelerations[[0, -1]], 0.0)
    center = points[:, :2].mean(axis=0)
    d = points[:, :2] - center
    c, s = math.cos(angle), math.sin(angle)
    expected = center + expansion * np.column_stack([c * d[:, 0] - s * d[:, 1],
                                                     s * d[:, 0] + c * d[:, 1]])
    np.testing.assert_allclose(reference.final[:, :2], expected, atol=1e-9)
    np.testing.assert_allclose(reference.final[:, 2], points[:, 2] + climb, atol=1e-12)
    fine = dynamic.spiral_reference(points, angle, climb, expansion, limits=limits, dt=0.005)
    assert integrates(fine.positions, fine.velocities, fine.dt, 1e-6)
    assert integrates(fine.velocities, fine.accelerations, fine.dt, 1e-5)
    # widening never brings two drones closer
    horizontal, _ = separation.pair_distances(reference.positions)
    assert np.all(np.diff(horizontal, axis=0) >= -1e-9)


def test_requested_duration_slows_a_reference():
    points = pentagram()
    fast = dynamic.figure_eight_reference(points, 3.0, 1.0)
    slow = dynamic.figure_eight_reference(points, 3.0, 1.0, duration=2 * fast.duration)
    assert slow.duration == pytest.approx(2 * fast.duration, abs=slow.dt)
    assert dynamic.peaks(slow)['max_speed_h'] < 0.6 * dynamic.peaks(fast)['max_speed_h']
    with pytest.raises(ValueError, match='at least'):
        dynamic.figure_eight_reference(points, 3.0, 1.0, duration=0.5 * fast.duration)


def test_check_limits_names_the_limit():
    points = ring(2.0)
    reference = dynamic.rotation_reference(points, 1.0, limits=Limits(v_h=2.0, a_h=2.0))
    with pytest.raises(ValueError, match='max_accel_h|max_speed_h'):
        dynamic.check_limits(reference, Limits(v_h=0.1, a_h=0.1))


@pytest.mark.parametrize('call', [
    lambda: dynamic.figure_eight_reference(np.zeros((2, 2)), 1.0, 1.0),
    lambda: dynamic.figure_eight_reference(np.full((2, 3), math.nan), 1.0, 1.0),
    lambda: dynamic.figure_eight_reference(np.zeros((2, 3)), 0.0, 1.0),
    lambda: dynamic.figure_eight_reference(np.zeros((2, 3)), 1.0, -1.0),
    lambda: dynamic.spiral_reference(np.zeros((2, 3)), expansion=0.0),
    lambda: dynamic.spiral_reference(np.zeros((2, 3)), angle=0.0, climb=0.0),
    lambda: dynamic.rotation_reference(np.zeros((2, 3)), 1.0, center=(1.0, math.nan)),
])
def test_reference_bad_input(call):
    with pytest.raises(ValueError):
        call()
