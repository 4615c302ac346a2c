"""The team-hold stop rule (formation_core.hold): the stop point and the held reference."""

import numpy as np
import pytest

from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.hold import held_reference, MODE_BRAKE, MODE_PLAN, ramp_distance, \
    stop_point


def curve(seed=3, duration=8.0):
    rng = np.random.default_rng(seed)
    points = np.cumsum(rng.normal(size=(9, 3)), axis=0)
    points[:3] = points[0]                       # at rest at the start and the end
    points[-3:] = points[-1]
    return BSplineCurve(clamped_uniform_knots(4, duration, degree=5), points, degree=5)


@pytest.mark.parametrize('mode', [MODE_PLAN, MODE_BRAKE])
@pytest.mark.parametrize('stamp', [12.5, 14.0, 16.9])
def test_the_held_reference_is_the_plan_before_the_stamp_and_its_stop_point_after(mode, stamp):
    c, start, stop_time = curve(), 10.0, 1.0
    t = np.linspace(9.0, 22.0, 1301)
    held = held_reference(c, start, t, stamp, mode, stop_time)
    before = t <= stamp
    np.testing.assert_allclose(held[before], c.evaluate(t[before] - start), atol=1e-12)
    stopped = t >= stamp + stop_time
    np.testing.assert_allclose(held[stopped], np.tile(stop_point(c, start, stamp, mode,
                                                                 stop_time), (stopped.sum(), 1)),
                               atol=1e-12)
    # continuous, and its derivatives are those of the positions
    assert np.max(np.linalg.norm(np.diff(held, axis=0), axis=1)) < 0.05
    for derivative in (1, 2):
        rate = held_reference(c, start, t, stamp, mode, stop_time, derivative - 1)
        numeric = np.gradient(rate, t, axis=0)
        exact = held_reference(c, start, t, stamp, mode, stop_time, derivative)
        inside = (np.abs(t - stamp) > 0.03) & (np.abs(t - stamp - stop_time) > 0.03)
        np.testing.assert_allclose(exact[inside], numeric[inside], atol=0.02 * derivative)


def test_the_ramp_travels_half_the_stop_time_along_the_plan():
    c, start, stamp = curve(), 0.0, 3.0
    held = held_reference(c, start, [stamp + 5.0], stamp, MODE_PLAN, 2.0)
    np.testing.assert_allclose(held[0], c.evaluate(stamp + ramp_distance(5.0, 2.0)))
    np.testing.assert_allclose(held[0], c.evaluate(stamp + 1.0))


def test_a_hold_before_the_start_cancels_and_one_after_the_end_changes_nothing():
    c, start = curve(), 10.0
    t = np.array([9.0, 11.0, 15.0, 25.0])
    np.testing.assert_allclose(held_reference(c, start, t, 9.5, MODE_PLAN, 1.0),
                               np.vstack([c.evaluate(c.start)] * 4))
    np.testing.assert_allclose(held_reference(c, start, t, 30.0, MODE_BRAKE, 1.0),
                               c.evaluate(t - start))
    np.testing.assert_allclose(held_reference(c, start, t, 9.5, MODE_PLAN, 1.0, 1)[1:], 0.0)


@pytest.mark.parametrize(('kwargs', 'words'), [
    ({'stop_time': 0.0}, 'stop_time'), ({'mode': 7}, 'mode'), ({'derivative': 3}, 'derivative')])
def test_bad_arguments_are_named(kwargs, words):
    arguments = dict(curve=curve(), start=0.0, t=[1.0], stamp=0.5, mode=MODE_PLAN, stop_time=1.0)
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=words):
        held_reference(**arguments)
