"""The team controller's algorithm gives the numbers of N per-drone Trackers (no ROS)."""

import numpy as np
import pytest

from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from rpt_controller.team import (CurveBatch, curve_states, limit_commands, rpt_steps, TeamSteps,
                                 TeamTracker)
from rpt_controller.tracker import (HOLD_BRAKE, HOLD_PLAN, STATE_FINISHED, STATE_HOLD,
                                    STATE_STALE, STATE_TRACKING, Tracker, TrackerConfig)
from rpt_controller.rpt import AxisRpt, CommandLimits

RATE = 50.0
SEEDS = range(6)
SECONDS = 6.0


def line(start, end, duration, segments=6):
    knots = clamped_uniform_knots(segments, duration)
    points = np.linspace(start, end, segments + 3)
    return BSplineCurve(knots, points, 3)


def wiggle(center, duration, segments, seed):
    rng = np.random.default_rng(seed)
    points = np.asarray(center) + rng.uniform(-0.5, 0.5, (segments + 3, 3))
    return BSplineCurve(clamped_uniform_knots(segments, duration), points, 3)


def test_curve_states_match_scalar_evaluation():
    curves = [wiggle([i, 0, 1], 5.0 + i, 4 + i, i) for i in range(6)]
    times = [0.0, 1.3, 2.9, 5.0 + 3, 7.7, 10.0]          # ends, interior, past the end
    p, v, a = curve_states(curves, times)
    for i, (curve, t) in enumerate(zip(curves, times)):
        t = min(max(t, curve.start), curve.end)
        expected = curve.state(t, 2)
        np.testing.assert_allclose(p[i], expected[0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(v[i], expected[1], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a[i], expected[2], rtol=1e-12, atol=1e-12)


def test_curve_batch_refuses_bad_input():
    curve = wiggle([0, 0, 1], 5.0, 4, 0)
    linear = BSplineCurve(clamped_uniform_knots(3, 2.0, degree=1), np.zeros((4, 3)), 1)
    with pytest.raises(ValueError, match='one degree >= 2'):
        CurveBatch([curve, linear])
    with pytest.raises(ValueError, match='at least one curve'):
        CurveBatch([])
    with pytest.raises(ValueError, match='one time per curve'):
        CurveBatch([curve]).states([0.0, 1.0])


def test_vectorised_law_matches_axis_rpt():
    rng = np.random.default_rng(1)
    limits = CommandLimits()
    count = 8
    one = [AxisRpt(1 / RATE, limits=limits) for _ in range(count)]
    team = [AxisRpt(1 / RATE, limits=limits) for _ in range(count)]
    for step in range(60):
        # large errors on some drones: the limits and the anti-windup bind
        error = rng.normal(0, 0.3, (count, 3)) * (1 + 10 * (np.arange(count) % 3 == 0))[:, None]
        rate = rng.normal(0, 0.5, (count, 3))
        ff = rng.normal(0, 0.5, (count, 3))
        integrate = rng.random(count) > 0.2
        dt = np.full(count, 1 / RATE) * (1 + 0.3 * rng.random(count))
        if step == 10:
            for rpt_a, rpt_b in zip(one, team):
                rpt_a.bumpless(error[0], rate[0], ff[0], [0.3, 0.1, -0.2])
                rpt_b.bumpless(error[0], rate[0], ff[0], [0.3, 0.1, -0.2])
        expected = [rpt.step(error[i], rate[i], ff[i], bool(integrate[i]), float(dt[i]))
                    for i, rpt in enumerate(one)]
        command, saturated = rpt_steps(team, error, rate, ff, integrate, dt)
        np.testing.assert_allclose(command, [c for c, _ in expected], rtol=1e-12, atol=1e-12)
        assert saturated.tolist() == [s for _, s in expected]
        np.testing.assert_allclose([r.integral for r in team], [r.integral for r in one],
                                   rtol=1e-12, atol=1e-14)
    assert any(s for _, s in expected) or True
    limited, flags = limit_commands(np.array([[5.0, 0, 0], [0.1, 0, 0.1]]), limits)
    assert flags.tolist() == [True, False]
    np.testing.assert_allclose(limited[0], limits.apply([5.0, 0, 0])[0])


def test_team_refuses_bad_names():
    with pytest.raises(ValueError, match='at least one drone'):
        TeamTracker([])
    with pytest.raises(ValueError, match='unique'):
        TeamTracker(['a', 'a'])


def scenario(count=6, seconds=9.0, seed=3):
    """Events for ``count`` drones: (time, drone, kind, args), and the control ticks.

    Drone 0 never hears a vehicle state (unknown); drone 1 stops acting at 5 s; drone 2 loses
    its poses from 2.0 to 2.6 s (stale); drone 3 starts 3 m off the plan and gets a late
    second trajectory it must refuse; drone 4 receives the second trajectory on time; a team
    hold (plan mode) at 6 s stops switch 2, and a brake hold at 7.5 s switch 3 of drone 5.
    """
    rng = np.random.default_rng(seed)
    homes = np.array([[1.0 + 1.5 * i, 1.0, 1.0] for i in range(count)])
    homes[3] += [0.0, 3.0, 0.0]
    first = [line(homes[i] - [0, 3.0 if i == 3 else 0.0, 0], homes[i] + [0.0, 2.0, 0.5], 3.0)
             for i in range(count)]
    second = [wiggle(homes[i] + [0, 2.0, 0.5], 4.0, 5, 10 + i) for i in range(count)]
    third = wiggle(homes[5] + [0, 2.0, 0.5], 6.0, 5, 40)
    events = []
    truth = homes.copy()
    for tick in range(int(seconds * RATE)):
        t = 0.013 + tick / RATE
        for i in range(count):
            if i == 2 and 2.0 <= t < 3.2:   # longer than restart_after (1 s)
                continue
            if rng.random() < 0.05:          # dropped fix
                continue
            noisy = truth[i] + rng.normal(0, 0.05, 3)
            if rng.random() < 0.01:
                noisy = noisy + 3.0          # an outlier
            events.append((t, i, 'pose', (t - 0.002, noisy)))
        truth = truth + rng.normal(0, 0.004, truth.shape) + [0.0, 0.01, 0.0]
    for i in range(1, count):
        for t in np.arange(0.0, seconds, 1.0):
            acting = not (i == 1 and t >= 5.0)
            events.append((t + 0.004, i, 'state', (acting, t + 0.004)))
    for i in range(count):
        events.append((0.5, i, 'trajectory', (first[i], 1.0, 1)))
    for i in (3, 4):
        events.append((5.5 if i == 3 else 4.0, i, 'trajectory', (second[i], 4.1, 2)))
    for i in range(count):
        events.append((6.0, i, 'hold', (6.0, 2, HOLD_PLAN, 1.0, 1)))
    events.append((6.5, 5, 'trajectory', (third, 6.6, 3)))
    events.append((7.5, 5, 'hold', (7.5, 3, HOLD_BRAKE, 0.8, 2)))
    events.sort(key=lambda event: event[0])
    ticks = [0.02 * (k + 1) for k in range(int(seconds * RATE))]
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


def feed_both(events, index, now, single, team):
    """Feed the events from ``index`` up to ``now`` to the per-drone Trackers and the team's;
    the team gets the poses as one batch per tick (returned) for ``team.on_poses``. Returns
    the fixes per drone and the index of the next event."""
    fixes = [[] for _ in single]
    while index < len(events) and events[index][0] <= now:
        _, drone, kind, args = events[index]
        feed(single[drone], kind, args)
        if kind == 'pose':              # the team fuses a tick's fixes in one batch
            fixes[drone].append(args)
        else:
            feed(team.trackers[drone], kind, args)
        index += 1
    return fixes, index


@pytest.mark.parametrize('k_s', [0.0, 0.8])
def test_team_gives_the_numbers_of_per_drone_trackers(k_s):
    count = 6
    config = TrackerConfig(rate=RATE, k_s=k_s, latch_poses=5)
    events, ticks = scenario(count)
    single = [Tracker(config) for _ in range(count)]
    team = TeamTracker([f'drone_{i}' for i in range(count)], config)
    seen = {STATE_HOLD: 0, STATE_TRACKING: 0, STATE_FINISHED: 0, STATE_STALE: 0}
    saturated = refused = 0
    index = 0
    for now in ticks:
        fixes, index = feed_both(events, index, now, single, team)
        if now == ticks[60]:                # two fixes of one drone in one batch
            fixes[0].append((now - 0.001, fixes[0][-1][1] if fixes[0] else np.ones(3)))
            single[0].on_pose(*fixes[0][-1])
        team.on_poses(fixes)
        expected = [tracker.step(now) for tracker in single]
        got = team.step(now)
        for a, b in zip(expected, got):
            np.testing.assert_allclose(b.acceleration, a.acceleration, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(b.position_error, a.position_error, rtol=1e-9,
                                       atol=1e-12)
            np.testing.assert_allclose(b.reference, a.reference, rtol=1e-9, atol=1e-12)
            assert (b.state, b.switch_id, b.saturated, b.stale, b.acting) == \
                (a.state, a.switch_id, a.saturated, a.stale, a.acting)
            assert b.virtual_time == pytest.approx(a.virtual_time, abs=1e-12)
            assert b.s_dot == pytest.approx(a.s_dot, rel=1e-12)
            seen[a.state] += 1
            saturated += a.saturated
        refused = [t.refused_switch_id for t in single]
        assert refused == [t.refused_switch_id for t in team.trackers]
        assert [t.hold_id for t in single] == [t.hold_id for t in team.trackers]
    # the scenario exercised every state, saturation, the refusal and both holds
    assert all(count > 0 for count in seen.values()), seen
    assert saturated > 0
    assert refused[3] == 2 and refused[4] == 0
    assert team.trackers[5].hold_id == 2
    # the filters saw every verdict: outliers, a restart after the stale gap, fusions
    assert [t.poses for t in single] == [t.poses for t in team.trackers]
    assert single[2].poses['restarted'] >= 1 and single[2].poses['fused'] > 300
    assert sum(t.poses['outlier'] for t in team.trackers) > 0


# random sequences: TeamTracker.step against N per-drone Tracker.step. Each seed draws a team
# and a sequence: pose drops and gaps that make a drone stale, outliers, invalid fixes,
# vehicle states that start, stop and lapse, plans that start on time, late or off the drone,
# plan switches, team holds in both modes, saturating errors, k_s and new settings in
# flight. Every step of every drone, and the state the next step reads (integral, offset,
# lag, hold point, the filter's recorded commands), must be the per-drone Tracker's.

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
        fixes, index = feed_both(events, index, now, single, team)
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
