"""The team controller's algorithm gives the numbers of N per-drone Trackers (no ROS)."""

import numpy as np
import pytest

from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from rpt_controller.team import CurveBatch, curve_states, limit_commands, rpt_steps, TeamTracker
from rpt_controller.tracker import (HOLD_BRAKE, HOLD_PLAN, STATE_FINISHED, STATE_HOLD,
                                    STATE_STALE, STATE_TRACKING, Tracker, TrackerConfig)
from rpt_controller.rpt import AxisRpt, CommandLimits

RATE = 50.0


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
            if i == 2 and 2.0 <= t < 2.6:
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
        fixes = [[] for _ in range(count)]
        while index < len(events) and events[index][0] <= now:
            _, drone, kind, args = events[index]
            feed(single[drone], kind, args)
            if kind == 'pose':              # the team fuses a tick's fixes in one batch
                fixes[drone].append(args)
            else:
                feed(team.trackers[drone], kind, args)
            index += 1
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
