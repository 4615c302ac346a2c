from pathlib import Path

from formation_core.bspline import BSplineCurve, clamped_uniform_knots, validate
import numpy as np
import pytest
from scipy.interpolate import BSpline


def _random_curve(rng, degree, count, duration=10.0, uniform=True):
    if uniform:
        knots = clamped_uniform_knots(count - degree, duration, degree)
    else:
        inner = np.sort(rng.uniform(0, duration, count - degree - 1))
        knots = np.concatenate([np.zeros(degree + 1), inner, np.full(degree + 1, duration)])
    return knots, rng.uniform(-5, 5, (count, 3))


@pytest.mark.parametrize('degree', [1, 2, 3, 5])
@pytest.mark.parametrize('uniform', [True, False])
def test_matches_scipy_with_derivatives(degree, uniform):
    rng = np.random.default_rng(degree + 10 * uniform)
    knots, points = _random_curve(rng, degree, 17, uniform=uniform)
    curve = BSplineCurve(knots, points, degree)
    reference = BSpline(knots, points, degree)
    times = np.concatenate([np.linspace(0.0, 10.0, 1001), knots])
    for order in range(degree + 1):
        np.testing.assert_allclose(curve.evaluate(times, order), reference(times, nu=order),
                                   rtol=1e-9, atol=1e-9 * 10 ** order)


def test_repeated_inner_knots_match_scipy():
    knots = np.array([0, 0, 0, 0, 2, 2, 5, 7, 7, 7, 7], dtype=float)
    points = np.random.default_rng(4).normal(size=(7, 3))
    times = np.linspace(0, 7, 351)
    np.testing.assert_allclose(BSplineCurve(knots, points)(times),
                               BSpline(knots, points, 3)(times), atol=1e-12)


def test_clamped_ends_and_hold_outside():
    rng = np.random.default_rng(5)
    knots, points = _random_curve(rng, 3, 12, duration=8.0)
    curve = BSplineCurve(knots, points)
    np.testing.assert_allclose(curve(0.0), points[0])
    np.testing.assert_allclose(curve(8.0), points[-1])
    np.testing.assert_allclose(curve(-3.0), points[0])
    np.testing.assert_allclose(curve(11.0), points[-1])
    assert np.all(curve.evaluate([-1.0, 9.0], 1) == 0.0)
    assert np.all(curve.evaluate(2.0, 4) == 0.0)
    assert curve.evaluate(2.0).shape == (3,)
    assert curve.evaluate([2.0]).shape == (1, 3)
    assert (curve.start, curve.end, curve.duration) == (0.0, 8.0, 8.0)


def test_state_and_derivative_curve_bound_the_velocity():
    rng = np.random.default_rng(6)
    knots, points = _random_curve(rng, 3, 20)
    curve = BSplineCurve(knots, points)
    p, v, a, j = curve.state(np.linspace(0, 10, 2001))
    velocity = curve.derivative_curve(1)
    np.testing.assert_allclose(velocity(np.linspace(0, 10, 2001)), v, atol=1e-9)
    # convex hull property: each velocity component stays inside its control-point range
    assert np.all(v.max(axis=0) <= velocity.control_points.max(axis=0) + 1e-9)
    assert np.all(v.min(axis=0) >= velocity.control_points.min(axis=0) - 1e-9)


def test_cnubs_knot_vector():
    knots = clamped_uniform_knots(5, 10.0)
    np.testing.assert_allclose(knots, [0, 0, 0, 0, 2, 4, 6, 8, 10, 10, 10, 10])
    assert len(knots) == 8 + 3 + 1


@pytest.mark.parametrize(('args', 'message'), [
    (([0, 0, 1, 1], [[0, 0, 0]], 1), 'at least 2 control points'),
    (([0, 0, 1], [[0, 0, 0], [1, 1, 1]], 1), 'need 4 knots'),
    (([0, 0, 1, 0.5], [[0, 0, 0], [1, 1, 1]], 1), 'non-decreasing'),
    (([0, 0, 0, 0], [[0, 0, 0], [1, 1, 1]], 1), 'empty'),
    (([0, 0, 1, 1], [[0, 0, np.nan], [1, 1, 1]], 1), 'finite'),
    (([0, 0, 1, 1], [[0, 0, 0], [1, 1, 1]], -1), 'degree'),
])
def test_validate_rejects(args, message):
    with pytest.raises(ValueError, match=message):
        validate(*args)


def test_evaluate_rejects_bad_times():
    curve = BSplineCurve([0, 0, 1, 1], [[0, 0, 0], [1, 1, 1]], 1)
    with pytest.raises(ValueError, match='finite'):
        curve.evaluate(np.nan)
    with pytest.raises(ValueError, match='derivative'):
        curve.evaluate(0.5, -1)


# the fast path: one span lookup for position and derivatives, scalar and vectorised -------
REFERENCE = Path(__file__).parent / 'data' / 'bspline_reference.npz'


def _reference_cases():
    data = np.load(REFERENCE)
    return [(data[f'knots_{i}'], data[f'points_{i}'], int(data[f'degree_{i}']),
             data[f'times_{i}'], data[f'values_{i}']) for i in range(int(data['count']))]


@pytest.mark.parametrize('case', range(15))
def test_same_values_as_the_de_boor_evaluator_it_replaced(case):
    """Values stored from the de Boor evaluator before the fast path (commit 7fa4002).

    15 curves: degrees 1-5, uniform, random and repeated inner knots, a shifted domain;
    times inside, outside, and on every knot; every derivative up to p + 1.
    """
    knots, points, degree, times, values = _reference_cases()[case]
    curve = BSplineCurve(knots, points, degree)
    for order in range(degree + 2):
        scale = max(1.0, float(np.max(np.abs(values[order]))))
        np.testing.assert_allclose(curve.evaluate(times, order), values[order],
                                   rtol=0, atol=1e-13 * scale)
        scalar = np.array([curve.evaluate(float(x), order) for x in times])
        np.testing.assert_allclose(scalar, values[order], rtol=0, atol=1e-13 * scale)
    for order, value in enumerate(curve.state(times, degree + 1)):
        np.testing.assert_array_equal(value, curve.evaluate(times, order))


def _property_curve(seed):
    """A random spline: degree 1-5, 1-20 spans, any domain, any knot spacing (with repeats)."""
    rng = np.random.default_rng(seed)
    degree = int(rng.integers(1, 6))
    count = degree + 1 + int(rng.integers(0, 20))
    start, duration = rng.uniform(-100, 100), 10 ** rng.uniform(-2, 3)
    inner = np.sort(rng.uniform(start, start + duration, count - degree - 1))
    if len(inner) > 2 and rng.random() < 0.5:  # a repeated inner knot (multiplicity <= p)
        i = int(rng.integers(1, len(inner)))
        inner[i:min(len(inner), i + int(rng.integers(1, degree + 1)))] = inner[i - 1]
    knots = np.concatenate([np.full(degree + 1, start), inner,
                            np.full(degree + 1, start + duration)])
    points = rng.normal(0, 10 ** rng.uniform(-1, 2), (count, int(rng.integers(1, 5))))
    times = np.concatenate([rng.uniform(start, start + duration, 200), knots])
    return knots, points, degree, times


@pytest.mark.parametrize('seed', range(40))
def test_property_state_matches_scipy_scalar_and_vectorised(seed):
    knots, points, degree, times = _property_curve(seed)
    curve, reference = BSplineCurve(knots, points, degree), BSpline(knots, points, degree)
    vectorised = curve.state(times, degree)
    for order in range(degree + 1):
        expected = reference(times, nu=order)
        # derivatives scale with 1/span^order: compare against the size of the values
        atol = 1e-12 * max(1.0, float(np.max(np.abs(expected))))
        np.testing.assert_allclose(vectorised[order], expected, rtol=1e-10, atol=atol)
        np.testing.assert_allclose(curve.evaluate(times, order), vectorised[order], rtol=0,
                                   atol=atol)
    for x in times[::7]:
        for order, value in enumerate(curve.state(float(x), degree)):
            np.testing.assert_allclose(value, vectorised[order][times == x][0], rtol=0,
                                       atol=1e-12 * max(1.0, float(np.max(np.abs(value)))))


def test_state_shapes_orders_and_hold_outside():
    rng = np.random.default_rng(7)
    knots, points = _random_curve(rng, 3, 9, duration=6.0)
    curve = BSplineCurve(knots, points)
    p, v, a = curve.state(2.5, 2)
    assert p.shape == v.shape == a.shape == (3,)
    np.testing.assert_array_equal(p, curve.evaluate(2.5))
    np.testing.assert_array_equal(a, curve.evaluate(2.5, 2))
    for t in (-1.0, 7.0):  # held: end position, zero derivatives, also through state()
        p, v, a, j, s = curve.state(t, 4)
        np.testing.assert_array_equal(p, points[0] if t < 0 else points[-1])
        assert not np.any(v) and not np.any(a) and not np.any(j) and not np.any(s)
    values = curve.state(np.array([-1.0, 0.0, 3.0, 6.0, 7.0]), 4)
    assert len(values) == 5 and all(v.shape == (5, 3) for v in values)
    assert not np.any(values[4])  # beyond the degree: zero
    assert not np.any(values[1][[0, 4]])
    assert curve.state(np.zeros(0), 2)[2].shape == (0, 3)
    assert [v.shape for v in curve.state(np.int64(3), 1)] == [(3,), (3,)]
    with pytest.raises(ValueError, match='order'):
        curve.state(1.0, -1)
    with pytest.raises(ValueError, match='finite'):
        curve.state(np.inf, 2)
    with pytest.raises(ValueError, match='1-D'):
        curve.state(np.zeros((2, 2)), 2)


def test_end_of_the_domain_on_an_empty_last_span():
    """Knots ``[0, 0, 1, 1, 1]`` (degree 1): the span before t[m] is empty. The end value is
    the limit from the left (scipy, which picks the empty span there, returns 0)."""
    knots, points = [0.0, 0.0, 1.0, 1.0, 1.0], [[0.0], [2.0], [5.0]]
    curve = BSplineCurve(knots, points, 1)
    reference = BSpline(np.array(knots), np.array(points), 1)
    for t in (0.0, 0.5, 0.999, 1.0 - 1e-12):
        np.testing.assert_allclose(curve.evaluate(t), reference(t), atol=1e-11)
        np.testing.assert_allclose(curve.evaluate(t, 1), reference(t, nu=1), atol=1e-12)
    np.testing.assert_array_equal(curve.evaluate([1.0, 2.0]), [[2.0], [2.0]])
    np.testing.assert_array_equal(curve.evaluate(1.0, 1), [2.0])
