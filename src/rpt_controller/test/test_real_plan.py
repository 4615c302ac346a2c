"""A real plan from the planner, tracked: ORCA (orca_planner) -> CNUBS (spline_smoother) -> RPT.

The paper's six-drone switch from a flat circle to a tilted pentagram (Fig. 7, radius 1 m) is
planned by ``orca_planner.orca.plan``, smoothed and checked by the smoother's team-level
``smooth_plan`` (which fits every drone with ``spline_smoother.cnubs.fit``), and every drone's
trajectory is flown in the closed-loop simulation: double integrator behind a 0.1 s inner
loop, UWB fixes with 0.1 m noise at 50 Hz (jitter, drops), seeded wind.
"""

import math

import numpy as np
import pytest

from formation_core.flatness import feasible
from formation_core.model import Limits
from formation_core.separation import min_horizontal_separation
from orca_planner import orca, scenarios
from rpt_controller import closed_loop
from rpt_controller.tracker import STATE_FINISHED, TrackerConfig
from spline_smoother.smoother import smooth_plan

RADIUS, HALF_HEIGHT = 1.0, 1.0


@pytest.fixture(scope='module')
def planned():
    starts, goals = scenarios.circle_to_pentagram()
    times, positions = orca.plan(starts, goals, radius=RADIUS, half_height=HALF_HEIGHT)
    result = smooth_plan(times, positions, Limits(), radius=RADIUS, half_height=HALF_HEIGHT)
    assert result.check.safe
    return starts, goals, result


@pytest.fixture(scope='module')
def flown(planned):
    _, _, result = planned
    config = TrackerConfig()
    logs = []
    for index, curve in enumerate(result.curves):
        logs.append(closed_loop.simulate(
            result.duration + 4.0, curve.evaluate(0.0), curve, 1.0, config, inner_lag=0.1,
            sensor=closed_loop.Sensor(noise=0.1, drop=0.05, jitter=0.004),
            disturbance=closed_loop.random_wind(100 + index, sigma=0.1), seed=index))
    return config, logs


def test_every_drone_tracks_its_smoothed_plan_with_bounded_error(planned, flown):
    _, goals, result = planned
    config, logs = flown
    assert len(logs) == 6 and result.duration > 5.0
    for log, goal in zip(logs, goals):
        flying = log['time'] >= 1.0
        error = np.linalg.norm(log['error'][flying], axis=1)
        assert error.max() < 0.5
        assert math.sqrt(np.mean(error ** 2)) < 0.25
        assert not log['stale'][flying].any()
        assert log['state'][-1] == STATE_FINISHED
        np.testing.assert_allclose(log['position'][-1], goal, atol=0.3)


def test_commands_never_exceed_the_limits(flown):
    config, logs = flown
    limits = config.limits
    for log in logs:
        command = log['command']
        assert np.hypot(command[:, 0], command[:, 1]).max() <= limits.accel_h + 1e-9
        assert np.abs(command[:, 2]).max() <= limits.accel_v + 1e-9
        assert np.all(feasible(command, limits.actuator))


def test_the_flown_team_keeps_its_distance(planned, flown):
    _, _, result = planned
    _, logs = flown
    positions = np.stack([log['position'] for log in logs], axis=1)      # (T, n, 3)
    planned_separation = result.check.min_horizontal_separation
    flown_separation = min_horizontal_separation(positions, HALF_HEIGHT)
    worst_error = max(np.linalg.norm(log['error'][log['time'] >= 1.0], axis=1).max()
                      for log in logs)
    assert planned_separation >= 2 * RADIUS
    # what tracking errors can take away, and the flight safety distance (2 x 0.75 m)
    assert flown_separation >= planned_separation - 2 * worst_error - 0.05
    assert flown_separation > 1.5
