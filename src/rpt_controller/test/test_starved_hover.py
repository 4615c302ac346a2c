"""A starved hover (the 50-drone show on 2 cores): the drones must stay at their hold points.

In that show two hovering drones 2.5 m apart wandered 0.6 and 0.9 m towards each other
(minimum separation 1.07 m against 1.5 m) while their poses came at 13-21 Hz with gaps of up
to 0.3 s, late, with 1 m outliers, and the setpoints went out late and with gaps.
``closed_loop.hover_starved`` feeds the trackers that way (``StarvedFeed``); with the
controller of 2026-12-21 this seed wandered 1.18 m (an outlier fused after a gap, the filter
locked on it, then stale, the brake on the bogus velocity and its command carried into the
recovery) and every other seed 0.3-0.8 m (``bench/hover_starved.py``, README "A starved
hover").
"""

import numpy as np

from rpt_controller import closed_loop
from rpt_controller.tracker import TrackerConfig

#: the show's controller settings (config/show50.yaml)
SHOW = TrackerConfig(pose_timeout=0.5)


def test_a_starved_hover_stays_at_its_hold_point():
    result = closed_loop.hover_starved(30.0, closed_loop.StarvedFeed(), SHOW, seed=2,
                                       drones=2)
    # the feed was starved as in the show: 13-20 Hz with gaps, outliers, stale moments
    duration = 30.0
    assert np.all(result['poses'] < 20.0 * (duration + 2.0))
    assert np.all(result['poses'] > 10.0 * duration)
    assert result['outliers'].sum() >= 3
    assert np.all(result['stale'] > 0)
    # well inside the 1.0 m between the 2.5 m spacing and the 1.5 m safety distance
    assert np.all(result['wander'] < 0.3), result['wander']


def test_a_well_fed_hover_stays_at_its_hold_point():
    result = closed_loop.hover_starved(20.0, closed_loop.WELL_FED, SHOW, seed=2, drones=2)
    assert np.all(result['stale'] == 0)
    assert np.all(result['wander'] < 0.15), result['wander']


def test_the_filter_is_quieter_only_when_its_fixes_are_slow():
    pose_filter = SHOW.make_filter()
    assert pose_filter.noise_scale(1.0 / 50.0) == 1.0
    assert pose_filter.noise_scale(1.0 / 25.0) == 1.0
    # below full_rate (25 Hz) the noise density goes with the cube of the rate
    assert pose_filter.noise_scale(1.0 / 12.5) == 0.125
    # the measured rate follows the fixes (time constant rate_window, 1 s), and a 0.5 s gap
    # counts into it as one long interval: the fix after it is fused with a quiet prediction
    rng = np.random.default_rng(0)
    for k in range(150):
        pose_filter.update(0.02 * k, rng.normal(0.0, 0.1, 3))
    assert 45.0 < pose_filter.rate < 50.0
    pose_filter.update(0.02 * 149 + 0.5, [0.0, 0.0, 0.0])
    assert pose_filter.rate < 6.0
    assert pose_filter.noise_scale(pose_filter.interval) < 0.02
