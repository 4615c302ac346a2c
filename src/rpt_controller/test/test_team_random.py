"""TeamTracker.step against N per-drone Tracker.step on random event sequences (no ROS).

Each seed draws a team and a sequence: pose drops and gaps that make a drone stale, outliers,
vehicle states that start, stop and lapse, plans that start on time, late or off the drone,
plan switches, team holds in both modes, saturating errors, ``k_s`` and new settings in
flight. Every step of every drone, and the state the next step reads (integral, offset, lag,
hold point, the filter's recorded commands), must be the per-drone Tracker's.
"""

import numpy as np
import pytest

from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from rpt_controller.rpt import CommandLimits
from rpt_controller.team import TeamSteps, TeamTracker
from rpt_controller.tracker import (HOLD_BRAKE, HOLD_PLAN, STATE_FINISHED, STATE_HOLD,
                                    STATE_STALE, STATE_TRACKING, Tracker, TrackerConfig)

RATE = 50.0


def random_curve(rng, start, duration):
    segments = int(rng.integers(3, 8))
    points = np.asarray(start) + np.cumsum(rng.uniform(-0.6, 0.6, (segments + 3, 3)), axis=0)
    points[0] = start
    return BSplineCurve(clamped_uniform_knots(segments, duration), points, 3)


def random_events(rng, count, seconds):
    """(time, drone, kind, args) in time order, and the control ticks."""
    ticks = [(k + 1) / RATE + rng.uniform(-0.002, 0.002) for k in range(int(seconds * RATE))]
    homes = rng.uniform([0, 0, 0.5], [8, 8, 3], (count, 3))
    truth = homes.copy()
    gaps = {i: (rng.uniform(0.5, seconds), rng.uniform(0.1, 0.8)) for i in range(count)
            if rng.random() < 0.5}
    events = []
    for tick in range(len(ticks)):
        t = tick / RATE + 0.011
        for i in range(count):
            if i in gaps and gaps[i][0] <= t < gaps[i][0] + gaps[i][1]:
                continue
            if rng.random() < 0.08:
                continue
            noisy = truth[i] + rng.normal(0, 0.05, 3)
            if rng.random() < 0.01:
                noisy = noisy + rng.uniform(2, 4, 3)
            if rng.random() < 0.003:
                noisy = np.array([np.nan, 0.0, 0.0])
            events.append((t, i, 'pose', (t - rng.uniform(0, 0.004), noisy)))
        truth = truth + rng.normal(0, 0.004, truth.shape)
    for i in range(count):
        mode = rng.integers(0, 3)        # 0: never heard, 1: acting, 2: flips and lapses
        if mode == 0:
            continue
        t = rng.uniform(0, 0.5)
        while t < seconds:
            acting = mode == 1 or rng.random() < 0.7
            events.append((t, i, 'state', (acting, t)))
            t += rng.uniform(0.3, 1.0) if mode == 1 or rng.random() < 0.8 else 3.0
    switch = 0
    t = rng.uniform(0.2, 1.0)
    while t < seconds:
        switch += 1
        start = t + rng.uniform(-0.8, 0.6)        # some start before they arrive: late
        for i in range(count):
            if rng.random() < 0.9:
                offset = rng.normal(0, 0.3, 3) * (5.0 if rng.random() < 0.15 else 1.0)
                curve = random_curve(rng, homes[i] + offset, rng.uniform(1.0, 4.0))
                events.append((t, i, 'trajectory', (curve, start, switch)))
        if rng.random() < 0.3:
            hold = (t + rng.uniform(0.2, 1.5), switch, int(rng.choice([HOLD_PLAN, HOLD_BRAKE])),
                    rng.uniform(0.3, 1.2), switch)
            for i in range(count):
                events.append((hold[0], i, 'hold', hold))
        t += rng.uniform(0.8, 3.0)
    events.sort(key=lambda event: event[0])
    return events, ticks


def feed(tracker, kind, args):
    if kind == 'pose':
        tracker.on_pose(*args)
    elif kind == 'state':
        tracker.on_vehicle_state(args[0], stamp=args[1])
    elif kind == 'trajectory':
        tracker.on_trajectory(*args)
    else:
        tracker.on_hold(*args)


def random_config(rng):
    limits = CommandLimits(accel_h=float(rng.uniform(0.3, 2.0)),
                           accel_v=float(rng.uniform(0.2, 1.0)))
    return TrackerConfig(rate=RATE, k_s=float(rng.choice([0.0, 0.8, 3.0])), limits=limits,
                         latch_poses=int(rng.integers(0, 10)),
                         anti_windup=bool(rng.random() < 0.8),
                         command_input=bool(rng.random() < 0.8))


def assert_same_step(got, expected):
    for name in ('acceleration', 'position_error', 'reference', 'position', 'velocity'):
        np.testing.assert_allclose(getattr(got, name), getattr(expected, name), rtol=1e-9,
                                   atol=1e-12, err_msg=name)
    assert (got.state, got.switch_id, got.saturated, got.stale, got.acting) == \
        (expected.state, expected.switch_id, expected.saturated, expected.stale,
         expected.acting)
    assert got.time == expected.time
    np.testing.assert_allclose(got.virtual_time, expected.virtual_time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.s_dot, expected.s_dot, rtol=1e-12)


def assert_same_state(got, expected):
    np.testing.assert_allclose(got.rpt.integral, expected.rpt.integral, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.rpt.offset, expected.rpt.offset, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.last_command, expected.last_command, rtol=1e-9, atol=1e-12)
    assert (got.hold_point is None) == (expected.hold_point is None)
    if got.hold_point is not None:
        np.testing.assert_allclose(got.hold_point, expected.hold_point, rtol=1e-9, atol=1e-12)
    assert (got.hold_latched, got.was_acting, got.was_stale, got.last_time) == \
        (expected.hold_latched, expected.was_acting, expected.was_stale, expected.last_time)
    for plan_a, plan_b in ((got.active, expected.active), (got.pending, expected.pending)):
        assert (plan_a is None) == (plan_b is None)
        if plan_a is not None:
            assert (plan_a.switch_id, plan_a.start) == (plan_b.switch_id, plan_b.start)
            np.testing.assert_allclose(plan_a.lag, plan_b.lag, rtol=1e-9, atol=1e-12)
    inputs_a, inputs_b = got.filter.inputs, expected.filter.inputs
    assert [t for t, _ in inputs_a] == [t for t, _ in inputs_b]
    if inputs_a:
        np.testing.assert_allclose([a for _, a in inputs_a], [a for _, a in inputs_b],
                                   rtol=1e-9, atol=1e-12)
    assert (got.refused_switch_id, got.hold_id, got.poses) == \
        (expected.refused_switch_id, expected.hold_id, expected.poses)


SEEDS = range(6)
SECONDS = 6.0


@pytest.mark.parametrize('seed', SEEDS)
def test_team_steps_are_the_per_drone_steps_on_random_sequences(seed):
    rng = np.random.default_rng(100 + seed)
    count = int(rng.integers(3, 12))
    seconds = SECONDS
    config = random_config(rng)
    other = random_config(rng)
    events, ticks = random_events(rng, count, seconds)
    reconfigure_at = ticks[int(rng.integers(50, len(ticks) - 50))]
    single = [Tracker(config) for _ in range(count)]
    team = TeamTracker([f'drone_{i}' for i in range(count)], config)
    seen = dict.fromkeys((STATE_HOLD, STATE_TRACKING, STATE_FINISHED, STATE_STALE), 0)
    saturated = 0
    paths = {'common': 0, 'rare': 0}
    index = 0
    for now in ticks:
        fixes = [[] for _ in range(count)]
        while index < len(events) and events[index][0] <= now:
            _, drone, kind, args = events[index]
            feed(single[drone], kind, args)
            if kind == 'pose':
                fixes[drone].append(args)
            else:
                feed(team.trackers[drone], kind, args)
            index += 1
        if now == reconfigure_at:
            for tracker in single:
                tracker.reconfigure(other)
            team.reconfigure(other)
        team.on_poses(fixes)
        common, _, rare = team._common(now)         # which path each drone's step takes
        paths['common'] += len(common)
        paths['rare'] += len(rare)
        expected = [tracker.step(now) for tracker in single]
        got = team.step(now)
        assert isinstance(got, TeamSteps) and len(got) == count
        np.testing.assert_allclose(got.acceleration, [s.acceleration for s in expected],
                                   rtol=1e-9, atol=1e-12)
        for a, b in zip(expected, got):
            assert_same_step(b, a)
            seen[a.state] += 1
            saturated += a.saturated
        for a, b in zip(single, team.trackers):
            assert_same_state(b, a)
            assert b.events == a.events
            a.events.clear()
            b.events.clear()
    # the sequence went through the rare paths and the common ones
    assert seen[STATE_TRACKING] > 0 and seen[STATE_HOLD] > 0, seen
    assert seen[STATE_STALE] > 0 or not any(
        t.poses['restarted'] or t.poses['invalid'] for t in single), seen
    # most steps take the common path on arrays, and some the rare rules
    assert paths['common'] > 2 * paths['rare'] > 0, paths


def test_the_random_sequences_reach_every_state_and_saturation():
    """Across the seeds, every state, saturation, refusals and both holds occur (so the
    comparison above is not vacuous)."""
    seen = dict.fromkeys((STATE_HOLD, STATE_TRACKING, STATE_FINISHED, STATE_STALE), 0)
    saturated = refused = holds = 0
    for seed in SEEDS:
        rng = np.random.default_rng(100 + seed)
        count = int(rng.integers(3, 12))
        config = random_config(rng)
        random_config(rng)
        events, ticks = random_events(rng, count, SECONDS)
        single = [Tracker(config) for _ in range(count)]
        index = 0
        for now in ticks:
            while index < len(events) and events[index][0] <= now:
                _, drone, kind, args = events[index]
                feed(single[drone], kind, args)
                index += 1
            for tracker in single:
                step = tracker.step(now)
                seen[step.state] += 1
                saturated += step.saturated
        refused += sum(t.refused_switch_id > 0 for t in single)
        holds += sum(t.hold_id > 0 for t in single)
    assert all(value > 0 for value in seen.values()), seen
    assert saturated > 0 and refused > 0 and holds > 0
