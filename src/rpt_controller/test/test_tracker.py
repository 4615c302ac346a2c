"""The per-drone loop logic: hold rule, trajectory hand-over, stale and NaN poses (no ROS)."""

import dataclasses
import math

import numpy as np
import pytest

from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from rpt_controller import closed_loop
from rpt_controller.tracker import (HOLD_BRAKE, HOLD_PLAN, ramp_distance, STATE_FINISHED,
                                    STATE_HOLD, STATE_STALE, STATE_TRACKING, Tracker,
                                    TrackerConfig)

DT = 0.02


def line(start, end, duration):
    """A rest-to-rest cubic B-spline from ``start`` to ``end`` over ``duration`` s."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    points = [start, start, start + 0.25 * (end - start), start + 0.75 * (end - start), end, end]
    return BSplineCurve(clamped_uniform_knots(len(points) - 3, duration), np.array(points), 3)


class Plant:
    """A drone that does exactly what it is told (ZOH double integrator), fixes every 20 ms.

    Its autopilot says it accepts setpoints (a vehicle state without a stamp: never stale).
    """

    def __init__(self, tracker, position, velocity=(0.0, 0.0, 0.0), accepting=True):
        self.tracker = tracker
        if accepting is not None:
            tracker.on_vehicle_state(accepting)
        self.p = np.array(position, float)
        self.v = np.array(velocity, float)
        self.t = 0.0

    def run(self, seconds, fixes=True):
        steps = []
        for _ in range(int(round(seconds / DT))):
            if fixes:
                self.tracker.on_pose(self.t - 0.005, self.p - 0.005 * self.v)
            step = self.tracker.step(self.t)
            a = step.acceleration
            self.p = self.p + self.v * DT + 0.5 * a * DT * DT
            self.v = self.v + a * DT
            self.t += DT
            steps.append(step)
        return steps


def test_no_pose_yet_is_stale_and_commands_nothing():
    tracker = Tracker()
    step = tracker.step(0.0)
    assert step.state == STATE_STALE and step.stale
    np.testing.assert_allclose(step.acceleration, 0.0)


def test_holds_the_first_settled_pose_once_the_vehicle_acts():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 2.0, 3.0])
    steps = plant.run(1.0)
    assert all(s.state == STATE_HOLD and not s.stale and s.switch_id == 0 for s in steps[1:])
    assert all(s.acting for s in steps)
    np.testing.assert_allclose(steps[-1].reference, [1.0, 2.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(plant.p, [1.0, 2.0, 3.0], atol=1e-6)


def test_an_unknown_vehicle_state_is_not_acting_and_latches_nothing():
    """The takeoff of the flaky end-to-end run: no VehicleState yet while the autopilot climbs,
    then the bridge says it accepts setpoints at 2 m; the hold point is where the drone is
    then, not where it was when the filter settled (0.7 m)."""
    tracker = Tracker()
    for k in range(150):                     # the autopilot's own climb (1 m/s), then it hovers
        t = k * DT
        tracker.on_pose(t, [1.0, 2.0, min(2.0, 0.02 * k)])
        step = tracker.step(t)
        assert step.state == STATE_HOLD and not step.acting
    assert not tracker.hold_latched
    np.testing.assert_allclose(tracker.rpt.integral, 0.0)
    np.testing.assert_allclose(tracker.hold_point, step.position)
    tracker.on_vehicle_state(True)
    plant = Plant(tracker, [1.0, 2.0, 2.0], accepting=None)
    plant.t = 150 * DT
    plant.run(1.0)
    np.testing.assert_allclose(tracker.hold_point, [1.0, 2.0, 2.0], atol=0.05)
    assert tracker.hold_latched
    np.testing.assert_allclose(plant.p, [1.0, 2.0, 2.0], atol=0.05)


def test_a_silent_bridge_stops_the_acting_and_the_drone_is_held_where_it_is_on_return():
    config = TrackerConfig(vehicle_timeout=1.0)
    tracker = Tracker(config)
    plant = Plant(tracker, [1.0, 2.0, 2.0], accepting=None)
    tracker.on_vehicle_state(True, stamp=0.0)
    steps = plant.run(0.8)
    assert steps[-1].acting and tracker.hold_latched
    # the bridge dies: no vehicle state any more, and the vehicle drifts off on its own
    for k in range(100):
        plant.p = plant.p + [0.01, 0.0, -0.004]
        step = plant.run(DT)[-1]
    step = plant.run(1.0)[-1]                # then its own brake: it hovers 1 m away
    assert not step.acting and not tracker.hold_latched
    np.testing.assert_allclose(tracker.rpt.integral, 0.0)
    # the bridge is back: the hold is latched where the drone is now, not where it was
    tracker.on_vehicle_state(True, stamp=plant.t)
    here = plant.p.copy()
    steps = plant.run(0.2)
    assert steps[-1].acting and tracker.hold_latched
    np.testing.assert_allclose(tracker.hold_point, here, atol=0.05)
    assert max(np.linalg.norm(s.acceleration) for s in steps) < 0.3


def test_hold_point_follows_the_estimate_until_the_vehicle_accepts_setpoints():
    tracker = Tracker()
    tracker.on_vehicle_state(False)
    for k in range(50):          # carried by hand (on the ground, or taking off)
        t = k * DT
        tracker.on_pose(t, [1.0, 2.0, 0.02 * k])
        step = tracker.step(t)
    assert step.state == STATE_HOLD
    np.testing.assert_allclose(tracker.hold_point, step.position)
    np.testing.assert_allclose(tracker.rpt.integral, 0.0)
    tracker.on_vehicle_state(True)
    tracker.on_pose(50 * DT, [1.0, 2.0, 1.0])
    step = tracker.step(50 * DT)   # latched at the first step that acts on setpoints
    latched = tracker.hold_point.copy()
    np.testing.assert_allclose(latched, step.position)
    for k in range(51, 60):      # now in the air and in setpoint mode: the point stays
        t = k * DT
        tracker.on_pose(t, [1.0, 2.0, 0.02 * k])
        step = tracker.step(t)
    np.testing.assert_allclose(tracker.hold_point, latched)
    assert step.position_error[2] < -0.1      # it is pulled back down to the latch


def test_hold_point_is_latched_only_once_the_filter_settled():
    """After a gap the first fixes are noisy (or an outlier): the hold waits for 25 of them."""
    rng = np.random.default_rng(3)
    tracker = Tracker()
    tracker.on_vehicle_state(True)
    truth = np.array([2.0, 3.0, 2.0])
    points = []
    for k in range(40):
        t = k * DT
        tracker.on_pose(t, truth + (rng.normal(0.0, 0.1, 3) if k else [0.3, -0.3, 0.2]))
        tracker.step(t)
        points.append(tracker.hold_point.copy())
    # it followed the estimate for the first 25 fixes, then stayed put
    assert not np.allclose(points[0], points[24])
    for point in points[26:]:
        np.testing.assert_allclose(point, points[25])
    # the settled estimate is far closer to the truth than the first (deliberately bad) fix
    assert np.linalg.norm(points[25] - truth) < 0.12 < np.linalg.norm(points[0] - truth)


def test_landed_counts_as_not_accepting():
    tracker = Tracker()
    tracker.on_vehicle_state(True, landed=True)
    assert tracker.accepting is False


def jump(steps):
    commands = np.array([s.acceleration for s in steps])
    return np.max(np.linalg.norm(np.diff(commands, axis=0), axis=1))


def test_a_trajectory_waits_for_its_stamp_then_takes_over_without_a_jump():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    before = plant.run(1.0)
    # the plan starts 0.3 m away from where the drone holds (it was planned from a noisy pose)
    curve = line([1.3, 1.0, 2.0], [4.0, 3.0, 2.5], 6.0)
    tracker.on_trajectory(curve, 2.0, switch_id=7)
    waiting = plant.run(1.0)
    assert all(s.state == STATE_HOLD and s.switch_id == 0 for s in waiting)
    around = plant.run(0.02)
    offset = np.linalg.norm(tracker.rpt.offset)
    around += plant.run(0.4)
    assert around[0].state == STATE_TRACKING and around[0].switch_id == 7
    assert around[0].virtual_time == pytest.approx(0.0, abs=1e-9)
    # the 0.3 m step in the reference is K_p * 0.3 = 0.54 m/s^2 of RPT command at once; the
    # hand-over starts from the last setpoint and fades that in
    assert offset > 0.4
    assert jump(waiting[-1:] + around[:1]) < 0.01
    assert jump(waiting[-3:] + around) < 0.08
    assert jump(before[5:]) < 0.05
    rest = plant.run(7.0)
    assert rest[-1].state == STATE_FINISHED and rest[-1].switch_id == 7
    np.testing.assert_allclose(rest[-1].reference, [4.0, 3.0, 2.5])
    np.testing.assert_allclose(plant.p, [4.0, 3.0, 2.5], atol=0.06)


def test_a_new_trajectory_takes_over_a_running_one_at_its_stamp():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    plant.run(0.5)
    tracker.on_trajectory(line([1.0, 1.0, 2.0], [5.0, 1.0, 2.0], 8.0), 0.6, switch_id=1)
    plant.run(3.0)
    # re-planned from where the drone is, a little off the running reference
    here = plant.p + [0.1, -0.15, 0.05]
    tracker.on_trajectory(line(here, [2.0, 4.0, 3.0], 6.0), plant.t + 0.5, switch_id=2)
    pending = plant.run(0.5)
    assert all(s.switch_id == 1 and s.state == STATE_TRACKING for s in pending[:-1])
    after = plant.run(0.02)
    offset = np.linalg.norm(tracker.rpt.offset)
    after += plant.run(0.5)
    assert after[0].switch_id == 2 and after[0].state == STATE_TRACKING
    # the new plan starts at rest while the drone flies at 0.7 m/s: its RPT command differs by
    # more than 1 m/s^2 from the running one; the setpoint still continues smoothly
    assert offset > 1.0
    assert jump(pending[-1:] + after[:1]) < 0.05
    assert jump(pending[-5:] + after) < 0.15


def test_the_newest_waiting_trajectory_wins_and_repeats_are_ignored():
    tracker = Tracker()
    first = line([0, 0, 1], [1, 0, 1], 3.0)
    assert tracker.on_trajectory(first, 5.0, 1)
    assert not tracker.on_trajectory(first, 5.0, 1)
    second = line([0, 0, 1], [0, 1, 1], 3.0)
    assert tracker.on_trajectory(second, 6.0, 2)
    assert tracker.pending.switch_id == 2
    with pytest.raises(ValueError, match='start'):
        tracker.on_trajectory(second, math.nan, 3)


@pytest.mark.parametrize('k_s', [0.0, 2.0, 50.0])
def test_virtual_time_runs_at_exp_minus_k_s_error(k_s):
    tracker = Tracker(TrackerConfig(k_s=k_s))
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    plant.run(0.2)
    tracker.on_trajectory(line([1.0, 1.0, 2.0], [3.0, 1.0, 2.0], 5.0), 0.3, 1)
    plant.p = plant.p + [0.0, 0.2, 0.0]          # pushed off the path by 0.2 m
    steps = plant.run(2.0)
    tracking = [s for s in steps if s.state == STATE_TRACKING]
    for previous, step in zip(tracking, tracking[1:]):
        assert step.s_dot == pytest.approx(math.exp(-k_s * np.linalg.norm(step.position_error)))
        advance = step.virtual_time - previous.virtual_time
        assert advance == pytest.approx(previous.s_dot * DT, rel=1e-6)
    if k_s == 0.0:
        assert tracking[-1].virtual_time == pytest.approx(tracking[-1].time - 0.3, abs=1e-9)
    else:
        assert tracking[-1].virtual_time < tracking[-1].time - 0.3 - 0.05


def test_stale_pose_brakes_freezes_the_integrator_and_recovers():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    plant.run(0.2)
    tracker.on_trajectory(line([1.0, 1.0, 2.0], [5.0, 1.0, 2.0], 6.0), 0.3, 1)
    plant.run(3.0)                                 # mid-way, flying at about 0.9 m/s
    assert plant.v[0] > 0.6
    last_fix = tracker.filter.stamp
    steps, integrals = [], []
    for _ in range(75):
        steps += plant.run(DT, fixes=False)
        integrals.append(tracker.rpt.integral.copy())
    stale = [s for s in steps if s.stale]
    frozen = [i for s, i in zip(steps, integrals) if s.stale]
    first = stale[0]
    assert first.state == STATE_STALE and first.switch_id == 1
    assert first.time - last_fix == pytest.approx(0.2, abs=DT + 1e-9)
    assert all(s.time - last_fix <= 0.2 + 1e-9 for s in steps if not s.stale)
    # hover-and-brake: against the motion, the dead-reckoned velocity decays to zero
    assert first.acceleration[0] < -1.0
    assert first.acceleration[0] == pytest.approx(-first.velocity[0] / 0.5, rel=0.05) \
        or first.saturated
    assert np.linalg.norm(stale[-1].acceleration) < 0.15
    assert np.linalg.norm(plant.v) < 0.1
    # the integrator was frozen the whole time
    assert all(np.array_equal(frozen[0], i) for i in frozen)
    back = plant.run(8.0)
    assert not back[0].stale and back[0].state == STATE_TRACKING
    # back from stale the law acts at once on the fresh estimate (no offset carries the
    # brake's command over): the drone, braked to rest, is behind its reference
    np.testing.assert_allclose(tracker.rpt.offset, 0.0)
    assert back[0].acceleration[0] > 1.0
    assert back[-1].state == STATE_FINISHED
    np.testing.assert_allclose(plant.p, [5.0, 1.0, 2.0], atol=0.1)


def test_nan_pose_is_stale_at_once_and_recovers_on_the_next_fix():
    tracker = Tracker()
    plant = Plant(tracker, [2.0, 2.0, 2.0])
    plant.run(0.5)
    integral = tracker.rpt.integral.copy()
    tracker.on_pose(plant.t - 0.005, [math.nan, 2.0, 2.0])
    step = tracker.step(plant.t)
    assert step.stale and step.state == STATE_STALE
    np.testing.assert_allclose(tracker.rpt.integral, integral)
    plant.t += DT
    back = plant.run(0.1)
    assert not back[0].stale and back[0].state == STATE_HOLD


def test_a_trajectory_can_start_while_the_pose_is_stale():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    plant.run(0.5)
    tracker.on_trajectory(line([1.0, 1.0, 2.0], [2.0, 1.0, 2.0], 3.0), 1.0, 4)
    steps = plant.run(1.0, fixes=False)
    assert steps[-1].state == STATE_STALE and steps[-1].switch_id == 4
    # the reference kept running in real time
    assert steps[-1].virtual_time == pytest.approx(steps[-1].time - 1.0, abs=1e-9)
    back = plant.run(8.0)
    assert back[0].state == STATE_TRACKING
    assert back[-1].state == STATE_FINISHED
    # it caught up on the real-time reference (an integral overshoot, then settling)
    np.testing.assert_allclose(plant.p, [2.0, 1.0, 2.0], atol=0.1)


def test_reconfigure_keeps_the_setpoint_continuous():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    plant.run(0.3)
    tracker.on_trajectory(line([1.0, 1.0, 2.0], [4.0, 2.0, 2.0], 5.0), 0.4, 1)
    before = plant.run(2.0)
    config = dataclasses.replace(tracker.config, horizontal=dataclasses.replace(
        tracker.config.horizontal, omega_n=1.6))
    tracker.reconfigure(config)
    after = plant.run(0.2)
    assert jump(before[-3:] + after[:3]) < 0.05
    assert tracker.rpt.horizontal.omega_n == 1.6


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match='k_s'):
        TrackerConfig(k_s=-1.0)
    with pytest.raises(ValueError, match='pose_timeout'):
        TrackerConfig(pose_timeout=0.0)
    with pytest.raises(ValueError, match='position_noise'):
        TrackerConfig(position_noise=(0.1, 0.0, 0.1))


def test_simulated_outage_in_hover_does_not_fly_away():
    log = closed_loop.simulate(6.0, [3.0, 8.0, 2.0], config=TrackerConfig(), inner_lag=0.1,
                               sensor=closed_loop.Sensor(outages=((2.0, 3.0),)),
                               start_velocity=(0.0, 0.0, 0.0), seed=3)
    stale = log['stale'] & (log['time'] > 1.0)
    times = log['time'][stale]
    assert times.min() == pytest.approx(2.2, abs=0.05) and times.max() < 3.05
    assert np.all(log['state'][stale] == STATE_STALE)
    drift = np.linalg.norm(log['position'] - [3.0, 8.0, 2.0], axis=1)
    assert drift.max() < 0.4
    assert drift[-1] < 0.25 and log['state'][-1] == STATE_HOLD


# stale plans ---------------------------------------------------------------------------------
def test_a_plan_that_started_before_the_controller_came_up_is_not_flown_from_elsewhere():
    """The restarted controller of the issue: the latched set started 45.9 s ago; its drone
    hovers 2 m from that plan's end point. It holds where it is and reports the refusal."""
    tracker = Tracker()
    plant = Plant(tracker, [3.0, 5.0, 2.0])
    plant.t = 100.0
    plant.run(0.6)
    old = line([1.0, 5.0, 2.0], [1.0, 7.0, 2.0], 10.0)
    assert tracker.on_trajectory(old, 100.6 - 45.9, switch_id=3)
    steps = plant.run(2.0)
    assert all(s.state == STATE_HOLD and s.switch_id == 0 for s in steps)
    assert tracker.refused_switch_id == 3 and tracker.pending is None
    assert any('refused' in text and 'started before' in text for _, text in tracker.events)
    np.testing.assert_allclose(plant.p, [3.0, 5.0, 2.0], atol=0.02)


def test_a_late_plan_is_joined_when_the_drone_is_on_it():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 7.0, 2.0])
    plant.t = 100.0
    plant.run(0.6)
    ended = line([1.0, 5.0, 2.0], [1.0, 7.0, 2.0], 10.0)   # ended 20 s ago, where it holds
    tracker.on_trajectory(ended, 70.0, switch_id=3)
    steps = plant.run(1.0)
    assert steps[-1].state == STATE_FINISHED and steps[-1].switch_id == 3
    assert tracker.refused_switch_id == 0
    np.testing.assert_allclose(plant.p, [1.0, 7.0, 2.0], atol=0.02)


def test_landing_ends_the_plan_and_the_next_takeoff_does_not_replay_it():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    plant.run(0.6)
    plan = line([1.0, 1.0, 2.0], [3.0, 1.0, 2.0], 4.0)
    tracker.on_trajectory(plan, plant.t + 0.1, switch_id=2)
    finished = plant.run(6.0)
    assert finished[-1].state == STATE_FINISHED
    tracker.on_vehicle_state(False, landed=True)            # landed at the end point
    landed = plant.run(0.1)
    assert landed[-1].state == STATE_HOLD and landed[-1].switch_id == 0
    assert not landed[-1].acting
    # carried home, takes off again: nothing pulls it back to the old end point
    plant.p = np.array([1.0, 1.0, 2.0])
    plant.run(0.6)
    tracker.on_vehicle_state(True)
    again = plant.run(1.0)
    assert all(s.state == STATE_HOLD for s in again)
    np.testing.assert_allclose(plant.p, [1.0, 1.0, 2.0], atol=0.05)
    # the latched set delivered again is refused when it comes due: it started long ago and
    # the drone is not on it
    assert tracker.on_trajectory(plan, plant.t - 7.0, switch_id=3)
    plant.run(0.5)
    assert tracker.active is None and tracker.refused_switch_id == 3
    # the same switch re-planned with a new start (a restarted planner) is not flown again
    assert not tracker.on_trajectory(plan, plant.t + 1.0, switch_id=2)
    assert tracker.refused_switch_id == 3 and tracker.pending is None


# team hold -------------------------------------------------------------------------------
def _flying(mode_plan=True):
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    plant.run(0.6)
    curve = BSplineCurve(clamped_uniform_knots(5, 8.0), np.array(
        [[1.0, 1.0, 2.0], [1.0, 1.0, 2.0], [2.5, 1.5, 2.0], [3.5, 3.5, 2.5], [2.5, 5.0, 2.5],
         [2.0, 6.0, 2.5], [2.0, 6.0, 2.5], [2.0, 6.0, 2.5]]), 3)
    tracker.on_trajectory(curve, plant.t + 0.1, switch_id=4)
    plant.run(3.0)
    return tracker, plant, curve


@pytest.mark.parametrize('mode', [HOLD_PLAN, HOLD_BRAKE])
def test_a_team_hold_stops_a_flying_plan_over_the_stop_time(mode):
    tracker, plant, curve = _flying()
    start = tracker.active.start
    stamp = plant.t - 0.01              # the supervisor's stamp, a little before it arrives
    s_hold = stamp - start
    assert tracker.on_hold(stamp, 4, mode, stop_time=1.0, hold_id=1)
    steps = plant.run(8.0)
    assert tracker.active is None and steps[-1].state == STATE_HOLD
    assert tracker.hold_id == 1
    stop = s_hold + ramp_distance(10.0, 1.0)
    if mode == HOLD_PLAN:
        # every reference lies on the verified curve, at s_hold + tau - tau^2 / 2
        for step in steps[:45]:
            tau = step.time - stamp
            np.testing.assert_allclose(step.reference, curve(s_hold + ramp_distance(tau, 1.0)),
                                       atol=1e-9)
        np.testing.assert_allclose(tracker.hold_point, curve(stop), atol=1e-9)
    else:
        tangent = curve.evaluate(s_hold, 1)
        np.testing.assert_allclose(tracker.hold_point, curve(s_hold) + 0.5 * tangent,
                                   atol=1e-9)
    np.testing.assert_allclose(plant.p, tracker.hold_point, atol=0.05)
    speeds = [np.linalg.norm(s.velocity) for s in steps]
    assert speeds[-1] < 0.02
    # a constant deceleration |v| / stop_time: the setpoint steps by that at the ramp's start
    # and end (about 1 m/s^2 here), and no more
    speed = np.linalg.norm(curve.evaluate(s_hold, 1))
    assert 0.8 < speed < 1.2
    assert jump(steps) < speed / 1.0 + 0.2
    # it stays there: the plan is over for good, and a repeat of it is not flown again
    assert not tracker.on_trajectory(curve, start, switch_id=4)
    assert plant.run(1.0)[-1].state == STATE_HOLD


def test_a_team_hold_cancels_waiting_and_later_plans_it_covers_but_not_newer_ones():
    tracker = Tracker()
    plant = Plant(tracker, [1.0, 1.0, 2.0])
    plant.run(0.6)
    here = [1.0, 1.0, 2.0]
    tracker.on_trajectory(line(here, [2.0, 1.0, 2.0], 3.0), plant.t + 2.0, 7)
    tracker.on_hold(plant.t, 8, HOLD_PLAN, 1.0, hold_id=3)
    assert tracker.pending is None
    assert not tracker.on_trajectory(line(here, [2.0, 1.0, 2.0], 3.0), plant.t + 2.0, 8)
    assert tracker.on_trajectory(line(here, [2.0, 1.0, 2.0], 3.0), plant.t + 0.5, 9)
    steps = plant.run(5.0)
    assert steps[-1].state == STATE_FINISHED and steps[-1].switch_id == 9
    # an older hold (a second supervisor's, or a repeat) changes nothing
    assert not tracker.on_hold(plant.t - 10.0, 2, HOLD_PLAN, 1.0, hold_id=1)
    assert tracker.hold_id == 3


def test_hold_inputs_are_checked():
    tracker = Tracker()
    with pytest.raises(ValueError, match='mode'):
        tracker.on_hold(1.0, 1, 7, 1.0)
    with pytest.raises(ValueError, match='stop_time'):
        tracker.on_hold(1.0, 1, HOLD_PLAN, 0.0)
