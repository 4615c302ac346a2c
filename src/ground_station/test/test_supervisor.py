"""The supervisor's judgement without ROS (ground_station.supervisor), then its node."""

import math
import re

import numpy as np
import pytest

from ground_station.supervisor import (HoldOrder, LANDED_IN_AIR, LANDED_ON_GROUND,
                                       LANDED_TAKEOFF, stacked_pairs, TrackingReport,
                                       VehicleReport, Watchdog, WatchdogConfig)

NAMES = ['a', 'b', 'c']
HOVER = {'a': (1.0, 6.0, 2.0), 'b': (3.5, 6.0, 2.0), 'c': (6.0, 6.0, 2.0)}
FLYING = VehicleReport(connected=True, armed=True, mode='GUIDED', landed_state=LANDED_IN_AIR,
                       accepting=True)


def feed(watchdog, now, names=NAMES, tracking=True, pose=True, odom=True, state=FLYING,
         report=None):
    for name in names:
        if tracking:
            watchdog.on_tracking(name, now, report or TrackingReport(acting=True))
        if pose:
            watchdog.on_pose(name, now, HOVER[name])
        if odom:
            watchdog.on_odom(name, now)
        if state is not None:
            watchdog.on_vehicle_state(name, now, state)


def healthy_team(now=10.0):
    watchdog = Watchdog(NAMES, WatchdogConfig(), now=0.0)
    for t in np.arange(now - 1.0, now + 1e-9, 0.02):
        feed(watchdog, t)
        assert watchdog.update(t) is None
    assert watchdog.team_healthy()
    return watchdog


def test_streams_never_heard_are_not_judged_during_the_grace_and_hold_nothing_on_the_ground():
    watchdog = Watchdog(NAMES, WatchdogConfig(grace=2.0), now=0.0)
    assert watchdog.update(1.0) is None
    health = watchdog.health['a']
    assert not health.healthy and health.problem.startswith('starting up (')
    assert 'no controller heard (is rpt_controller_a running?)' in health.problem
    assert watchdog.update(3.0) is None           # nothing flying, no plan: nothing to stop
    assert not watchdog.team_healthy()
    assert 'no vehicle state heard (is mavlink_bridge running?)' in watchdog.health['c'].problem


def test_a_silent_controller_holds_the_team_at_the_first_update_past_the_timeout():
    watchdog = healthy_team()
    watchdog.on_goals(4, 10.0, 'rotation')
    t = 10.0
    while True:
        t += 0.02
        feed(watchdog, t, names=['a', 'c'])
        feed(watchdog, t, names=['b'], tracking=False)
        order = watchdog.update(t)
        if order is not None:
            break
    assert t - 10.0 == pytest.approx(0.3, abs=0.021)     # the first tick past 0.3 s
    assert isinstance(order, HoldOrder) and order.drones == ('b',)
    assert order.switch_id == 4 and order.stamp == t
    assert order.reason == 'b: controller silent for 0.3 s'
    assert watchdog.update(t + 0.02) is None               # once, not at every tick
    assert not watchdog.health['b'].healthy and watchdog.health['b'].link_ok


@pytest.mark.parametrize(('silence', 'words'), [
    (dict(pose=False), 'no pose for 0.5 s'),
    (dict(odom=False), 'link lost: no telemetry from the bridge for 0.5 s'),
    (dict(report=TrackingReport(stale_pose=True)), 'the controller calls its pose stale'),
    (dict(state=VehicleReport(connected=False, landed_state=LANDED_IN_AIR,
                              message='no heartbeat for 3.0 s')),
     'link lost: the bridge hears no heartbeat (no heartbeat for 3.0 s)'),
])
def test_each_fault_is_named(silence, words):
    watchdog = healthy_team()
    order = None
    for t in np.arange(10.02, 11.0, 0.02):
        feed(watchdog, t, names=['a', 'c'])
        feed(watchdog, t, names=['b'], **silence)
        order = order or watchdog.update(t)
    assert order is not None and order.drones == ('b',) and words in order.reason


def test_a_dead_bridge_is_a_lost_link_of_every_drone_within_the_link_timeout():
    watchdog = healthy_team()
    for t in np.arange(10.02, 10.6, 0.02):
        feed(watchdog, t, odom=False, state=None)     # the bridge's topics stop
        order = watchdog.update(t)
        if order is not None:
            break
    assert t - 10.0 == pytest.approx(0.5, abs=0.021)
    assert order.drones == tuple(NAMES)
    assert all('link lost' in h.problem for h in watchdog.health.values())
    # its vehicle state stops too: after state_timeout the problem says so
    for t in np.arange(10.6, 13.2, 0.02):
        feed(watchdog, t, odom=False, state=None)
        watchdog.update(t)
    assert 'no vehicle state from the bridge for 3.' in watchdog.health['a'].problem


def test_an_unhealthy_team_cancels_a_plan_it_hears_of():
    watchdog = healthy_team()
    t = 10.0
    for t in np.arange(10.02, 10.5, 0.02):
        feed(watchdog, t, names=['a', 'b'])           # c's streams stop
        first = watchdog.update(t) or locals().get('first')
    assert first.switch_id == 0 and first.drones == ('c',)
    watchdog.on_goals(5, t, 'circle')                 # asked just before the fault, say
    order = watchdog.update(t + 0.02)
    assert order is not None and order.switch_id == 5 and order.hold_id == first.hold_id + 1


def _first_points(offsets=None):
    offsets = offsets or {}
    return {n: np.add(HOVER[n], offsets.get(n, (0.0, 0.0, 0.0))) for n in NAMES}


@pytest.mark.parametrize(('start', 'holds'), [(50.0, False), (95.0, True)])
def test_a_restarted_supervisor_stops_a_flying_switch_not_one_that_ended(start, holds):
    """Restarted above a hovering team with c's streams not heard yet past the grace: the
    latched switch 4 (10 s long) ended at 60 s (nothing to stop) or flies until 105 s."""
    watchdog = Watchdog(NAMES, WatchdogConfig(grace=2.0), now=100.0)
    assert watchdog.on_trajectories(4, 100.1, start, 10.0, _first_points(), 'rotation') is None
    for t in np.arange(100.2, 103.0, 0.02):
        feed(watchdog, t, names=['a', 'b'], report=TrackingReport(acting=True, hold_id=7))
        order = watchdog.update(t)
        if order is not None:
            break
    assert not watchdog.team_healthy()
    assert (order is not None) == holds
    if holds:   # after the grace; hold ids go on above the controllers' (not 1 again)
        assert order.switch_id == 4 and order.drones == ('c',) and order.hold_id == 8
        assert order.stamp >= 102.0


def test_the_plan_gate_refuses_a_plan_that_does_not_start_where_the_team_is():
    watchdog = healthy_team()
    assert watchdog.on_trajectories(6, 10.0, 12.0, 8.0, _first_points({'b': (0.3, 0.2, 0.0)}),
                                    'circle') is None
    order = watchdog.on_trajectories(7, 10.0, 12.0, 8.0, _first_points({'b': (1.0, 0.0, 0.0)}),
                                     'circle')
    assert order is not None and order.switch_id == 7
    assert 'b (1.00 m from its start)' in order.reason and 'a (' not in order.reason
    assert watchdog.plans[7].refused
    missing = {k: v for k, v in _first_points().items() if k != 'c'}
    order = watchdog.on_trajectories(8, 10.0, 12.0, 8.0, missing, 'circle')
    assert order is not None and 'no trajectory for c' in order.reason
    # a set that started before the supervisor heard of it (it came up late) is not gated
    assert watchdog.on_trajectories(9, 10.0, 2.0, 8.0, missing, 'circle') is None


def test_a_controller_refusing_the_plan_holds_the_team():
    watchdog = healthy_team()
    watchdog.on_trajectories(3, 10.0, 12.0, 8.0, _first_points(), 'circle')
    feed(watchdog, 10.02, names=['a', 'c'])
    feed(watchdog, 10.02, names=['b'], report=TrackingReport(refused_switch_id=3, acting=True))
    order = watchdog.update(10.02)
    assert order is not None and order.drones == ('b',) and order.switch_id == 3
    assert 'refused by the controller of b' in order.reason
    assert watchdog.update(10.04) is None


@pytest.mark.parametrize(('every', 'healthy'), [(1, True), (2, True), (3, False)])
def test_a_starved_pose_stream_holds_the_flying_team_below_min_pose_rate(every, healthy):
    # a pose every 1, 2, 3 ticks of 20 ms: 50 and 25 Hz pass a 25 Hz minimum, 17 Hz (a
    # machine that cannot keep its rates) does not
    watchdog = Watchdog(NAMES, WatchdogConfig(min_pose_rate=25.0, rate_window=1.0),
                        now=0.0)
    watchdog.on_goals(3, 0.0, 'circle')
    orders = []
    for k in range(int(round(4.0 / 0.02)) + 1):
        t = k * 0.02
        feed(watchdog, t, pose=False)
        if k % every == 0:
            for name in NAMES:
                watchdog.on_pose(name, t, HOVER[name])
        orders.append(watchdog.update(t))
    assert watchdog.team_healthy() is healthy
    held = [o for o in orders if o is not None]
    if healthy:
        assert not held
    else:
        assert held[0].drones == tuple(NAMES)
        assert 'poses at 16 Hz, below min_pose_rate 25 Hz' in held[0].reason


@pytest.mark.parametrize(('every', 'starved', 'healthy'), [
    (1, (), True), (2, ('b',), True), (3, ('b',), False), (3, NAMES, False)])
def test_a_controller_behind_its_rate_holds_the_team_below_min_setpoint_rate(every, starved,
                                                                             healthy):
    # the starved drones' controllers publish a setpoint every 1, 2, 3 ticks of 20 ms (their
    # statuses' counts say so): 50 and 25 Hz pass a 25 Hz minimum, 17 Hz does not; the others
    # at 50 Hz; their tracking status is on time either way (only the setpoint rule can see
    # it), every 2nd tick (25 Hz) and received 5 ms after its stamp
    watchdog = Watchdog(NAMES, WatchdogConfig(min_setpoint_rate=25.0, rate_window=1.0),
                        now=0.0)
    watchdog.on_goals(3, 0.0, 'circle')
    orders, counts = [], dict.fromkeys(NAMES, 7)
    for k in range(int(round(4.0 / 0.02)) + 1):
        t = k * 0.02
        feed(watchdog, t, tracking=False)
        for name in NAMES:
            if name not in starved or k % every == 0:
                counts[name] += 1
            if k % 2 == 0:
                watchdog.on_tracking(name, t + 0.005, TrackingReport(
                    acting=True, stamp=t, setpoints=counts[name]))
        orders.append(watchdog.update(t + 0.005))
    assert watchdog.team_healthy() is healthy
    held = [o for o in orders if o is not None]
    if healthy:
        assert not held
    else:
        assert set(held[0].drones) == set(starved)
        # 16.7 Hz, seen through statuses 40 ms apart: 16 or 17
        assert re.search('setpoints at 1[67] Hz, below min_setpoint_rate 25 Hz', held[0].reason)
        assert not watchdog.health[starved[0]].controller_ok


def _starve(watchdog, start, stop, every=3, names=NAMES, state=FLYING):
    """Feed ticks of 20 ms from ``start`` to ``stop`` s, ``names``' poses only every
    ``every`` ticks (17 Hz for 3); returns [(t, hold order, land reason)] of every tick."""
    ticks = []
    for k in range(int(round((stop - start) / 0.02)) + 1):
        t = start + k * 0.02
        feed(watchdog, t, pose=False, state=state)
        for name in NAMES:
            if name not in names or k % every == 0:
                watchdog.on_pose(name, t, HOVER[name])
        ticks.append((t, watchdog.update(t), watchdog.land_reason))
    return ticks


@pytest.mark.parametrize(('window', 'healthy'), [(1.0, False), (3.0, True)])
def test_the_uwb_own_dropouts_are_not_short_rates_over_the_default_window(window, healthy):
    # poses at 25 Hz with two 0.2 s dropouts in one second (the simulated UWB's, now and
    # then): 15 in that second, below a minimum of 18, but 22 a second over 3 s
    watchdog = Watchdog(NAMES, WatchdogConfig(min_pose_rate=18.0, rate_window=window),
                        now=0.0)
    watchdog.on_goals(3, 0.0, 'circle')
    judged = []
    for k in range(int(round(8.0 / 0.02)) + 1):
        t = k * 0.02
        feed(watchdog, t, pose=False)
        dropout = 5.0 <= t < 5.2 or 5.6 <= t < 5.8
        if k % 2 == 0 and not dropout:
            for name in NAMES:
                watchdog.on_pose(name, t, HOVER[name])
        watchdog.update(t)
        judged.append(watchdog.team_healthy())
    assert all(judged[int(round(3.5 / 0.02)):]) is healthy
    assert WatchdogConfig().rate_window == 3.0


def test_a_flying_team_whose_rates_stay_short_is_landed_after_land_after():
    # hovering (no plan: a hold changes nothing), drone b's poses at 17 Hz against 25
    config = WatchdogConfig(min_pose_rate=25.0, land_after=2.0, rate_window=1.0)
    watchdog = Watchdog(NAMES, config, now=0.0)
    ticks = _starve(watchdog, 0.0, 7.0, names=['b'])
    landings = [(t, reason) for t, _, reason in ticks if reason is not None]
    # short from t = 1 s (the rule counts from a full second on): landed 2 s later, and
    # again every 2 s while a drone is still in the air
    assert [round(t, 2) for t, _ in landings] == [3.0, 5.0, 7.0]
    reason = landings[0][1]
    assert reason.startswith('rates short for 2 s or more while flying')
    assert 'b: poses at 17 Hz, below min_pose_rate 25 Hz' in reason and 'a:' not in reason
    assert not watchdog.health['b'].rates_ok and watchdog.health['a'].rates_ok


def test_short_rates_land_nothing_on_the_ground_nor_when_they_recover_or_land_after_is_0():
    config = WatchdogConfig(min_pose_rate=25.0, land_after=2.0, rate_window=1.0)
    grounded = VehicleReport(connected=True, landed_state=LANDED_ON_GROUND)
    watchdog = Watchdog(NAMES, config, now=0.0)
    assert not any(r for _, _, r in _starve(watchdog, 0.0, 6.0, state=grounded))
    assert not watchdog.team_healthy()               # so it does not take off either
    # short for 1.5 s at a time, fed again between: the time short starts over each time
    watchdog = Watchdog(NAMES, config, now=0.0)
    ticks = []
    for start in np.arange(0.0, 8.0, 2.5):
        ticks += _starve(watchdog, start, start + 1.5)
        ticks += _starve(watchdog, start + 1.52, start + 2.48, every=1)
    assert not any(r for _, _, r in ticks)
    config = WatchdogConfig(min_pose_rate=25.0, land_after=0.0, rate_window=1.0)
    watchdog = Watchdog(NAMES, config, now=0.0)
    assert not any(r for _, _, r in _starve(watchdog, 0.0, 6.0))


def test_short_rates_in_the_autopilots_takeoff_count_only_once_the_controller_flies():
    # starved all along: taking off on the autopilot's own profile for 4 s (not accepting
    # setpoints), then hovering under the controller: landed land_after after that
    config = WatchdogConfig(min_pose_rate=25.0, land_after=2.0, rate_window=1.0)
    taking_off = VehicleReport(connected=True, armed=True, mode='GUIDED',
                               landed_state=LANDED_TAKEOFF, accepting=False)
    watchdog = Watchdog(NAMES, config, now=0.0)
    ticks = _starve(watchdog, 0.0, 4.0, state=taking_off)
    ticks += _starve(watchdog, 4.02, 8.1)
    assert [round(t, 2) for t, _, r in ticks if r is not None] == [6.02, 8.02]


def test_a_silent_controller_is_held_for_not_landed_for_its_setpoints():
    # its setpoints stop with it, but a dead controller is the hold's fault (the bridge
    # brakes the drone, a restart takes it over), not a machine short of its rates
    config = WatchdogConfig(min_setpoint_rate=25.0, land_after=1.0, rate_window=1.0)
    watchdog = Watchdog(NAMES, config, now=0.0)
    for k in range(int(round(5.0 / 0.02)) + 1):
        t = k * 0.02
        feed(watchdog, t, tracking=False)
        for name in NAMES:
            if name != 'b' or t < 2.0:
                watchdog.on_tracking(name, t, TrackingReport(acting=True, stamp=t,
                                                             setpoints=k))
        watchdog.update(t)
        assert watchdog.land_reason is None, t
    assert not watchdog.health['b'].controller_ok and watchdog.health['b'].rates_ok


def test_the_setpoint_rate_is_the_count_over_the_stamps_and_starts_over_on_a_restart():
    watchdog = Watchdog(NAMES, WatchdogConfig(min_setpoint_rate=25.0, rate_window=1.0),
                        now=0.0)
    record = watchdog.drones['a']
    for k in range(11):                           # 10 Hz statuses of a 50 Hz controller
        t = 1.0 + 0.1 * k
        watchdog.on_tracking('a', t + 0.03, TrackingReport(stamp=t, setpoints=500 + 5 * k))
    np.testing.assert_allclose(record.setpoint_rate(2.03), 50.0)
    assert record.setpoint_rate(3.5) is None      # nothing received in the last second
    # restarted: its count starts from 0, its first statuses give no rate, then 40 Hz
    watchdog.on_tracking('a', 2.2, TrackingReport(stamp=2.15, setpoints=0))
    assert record.setpoint_rate(2.2) is None
    for k in range(1, 8):
        report = TrackingReport(stamp=2.15 + 0.1 * k, setpoints=4 * k)
        watchdog.on_tracking('a', 2.2 + 0.1 * k, report)
    np.testing.assert_allclose(record.setpoint_rate(2.9), 40.0)
    # a controller that says nothing of its setpoints gives no rate (no verdict)
    watchdog.on_tracking('b', 1.0, TrackingReport(stamp=1.0))
    watchdog.on_tracking('b', 1.9, TrackingReport(stamp=1.9))
    assert watchdog.drones['b'].setpoint_rate(1.95) is None


def test_the_setpoint_rule_is_off_by_default():
    watchdog = healthy_team()                     # no setpoint heard at all
    feed(watchdog, 10.02)
    assert watchdog.update(10.02) is None and watchdog.team_healthy()


def test_watchdog_settings_are_checked():
    with pytest.raises(ValueError, match='min_pose_rate'):
        WatchdogConfig(min_pose_rate=-1.0)
    with pytest.raises(ValueError, match='min_setpoint_rate'):
        WatchdogConfig(min_setpoint_rate=math.inf)
    with pytest.raises(ValueError, match='controller_timeout'):
        WatchdogConfig(controller_timeout=0.0)
    with pytest.raises(ValueError, match='grace'):
        WatchdogConfig(grace=math.nan)
    with pytest.raises(ValueError, match='land_after'):
        WatchdogConfig(land_after=-1.0)
    with pytest.raises(ValueError, match='unique'):
        Watchdog(['a', 'a'])


def test_stacked_pairs_are_the_columns_one_drone_could_land_onto():
    positions = [[1.0, 1.0, 1.0], [1.5, 1.0, 3.5], [5.0, 5.0, 2.0]]
    assert stacked_pairs(positions, ['low', 'high', 'far'], 0.75) == \
        [('low', 'high', pytest.approx(0.5))]
    assert stacked_pairs(positions[:1], ['low'], 0.75) == []


def test_a_landed_drone_is_not_flying():
    watchdog = healthy_team()
    feed(watchdog, 10.02, state=VehicleReport(connected=True, landed_state=LANDED_ON_GROUND))
    watchdog.update(10.02)
    assert watchdog.flying() == []
