import math

from flight_sim.dynamics import downwash, DynamicsConfig, TeamDynamics
from formation_core.flatness import ActuatorLimits, GRAVITY, tilt
import numpy as np
import pytest


def _run(dynamics, command, seconds, dt=0.005, motors=True, grounded=False):
    n = len(dynamics)
    command = np.broadcast_to(np.asarray(command, dtype=float), (n, 3))
    for _ in range(int(round(seconds / dt))):
        dynamics.step(command, np.full(n, motors), np.full(n, grounded), dt)


def test_hover_command_holds_a_drone_still():
    dynamics = TeamDynamics([[1.0, 2.0, 3.0]], DynamicsConfig(downwash_accel=0.0))
    _run(dynamics, [0.0, 0.0, 0.0], 2.0)
    np.testing.assert_allclose(dynamics.position, [[1.0, 2.0, 3.0]], atol=1e-12)


@pytest.mark.parametrize('lag', [0.05, 0.2])
def test_inner_loop_is_a_first_order_lag(lag):
    dynamics = TeamDynamics([[0.0, 0.0, 5.0]], DynamicsConfig(lag=lag, drag=0.0,
                                                              downwash_accel=0.0))
    _run(dynamics, [1.0, 0.0, 0.0], lag)
    assert dynamics.acceleration[0, 0] == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)
    _run(dynamics, [1.0, 0.0, 0.0], 6 * lag)
    assert dynamics.acceleration[0, 0] == pytest.approx(1.0, abs=0.01)


def test_tilt_and_thrust_limits_clip_the_command():
    limits = ActuatorLimits(max_tilt=math.radians(20.0))
    dynamics = TeamDynamics([[0.0, 0.0, 50.0]], DynamicsConfig(lag=0.0, drag=0.0, limits=limits,
                                                               downwash_accel=0.0))
    _run(dynamics, [30.0, 0.0, 0.0], 0.01)
    assert tilt(dynamics.acceleration[0]) == pytest.approx(math.radians(20.0))
    assert dynamics.saturated[0]
    _run(dynamics, [0.0, 0.0, -30.0], 0.01)
    assert dynamics.acceleration[0, 2] == pytest.approx(limits.thrust_min - GRAVITY)


def test_drag_slows_a_coasting_drone():
    dynamics = TeamDynamics([[0.0, 0.0, 5.0]], DynamicsConfig(drag=0.5, downwash_accel=0.0))
    dynamics.velocity[0] = [2.0, 0.0, 0.0]
    _run(dynamics, [0.0, 0.0, 0.0], 1.0)
    assert dynamics.velocity[0, 0] == pytest.approx(2.0 * math.exp(-0.5), rel=0.01)


def test_downwash_acts_only_below_and_fades():
    positions = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, 2.0], [0.3, 0.0, 2.0], [2.0, 0.0, 2.0],
                          [0.0, 0.0, 0.2]])
    push = downwash(positions, 4.0, 0.6, 2.5)
    assert push[0, 2] == 0.0                        # nothing above the top drone
    assert push[1, 2] == pytest.approx(-4.0 * (1 - 1 / 2.5))
    assert push[1, 2] < push[2, 2] < 0.0            # weaker off the axis
    assert push[3, 2] == 0.0                        # beside, not below
    # contributions add: right below drone 1 and 0.3 m off drone 2 (drone 0 is too high)
    assert push[4, 2] == pytest.approx(-4.0 * (1 - 1.8 / 2.5) * (1.0 + 0.5))
    np.testing.assert_array_equal(push[:, :2], 0.0)


def _dense_downwash(positions, peak, radius, height):
    """The downwash over every pair (the former implementation), for comparison."""
    delta = positions[None, :, :] - positions[:, None, :]     # [i, j] = p_j - p_i
    horizontal = np.hypot(delta[..., 0], delta[..., 1])
    above = delta[..., 2]
    weight = (np.clip(1.0 - horizontal / radius, 0.0, None)
              * np.clip(1.0 - above / height, 0.0, None) * (above > 0.0))
    result = np.zeros_like(positions)
    result[:, 2] = -peak * weight.sum(axis=1)
    return result


@pytest.mark.parametrize('n', [2, 7, 50, 120])
def test_downwash_of_the_near_pairs_equals_the_sum_over_every_pair(n):
    rng = np.random.default_rng(n)
    for spread in (0.5, 2.0, 20.0):     # stacked (many pairs below each other) .. a wide team
        positions = rng.uniform(0.0, spread, (n, 3))
        positions[: n // 4, 2] = positions[0, 2]            # some at the same height
        positions[n // 4: n // 2, :2] = positions[n // 4, :2]   # a column, straight above
        positions[-1] = positions[0] + (0.1, 0.2, 0.5)          # one right above another
        push = downwash(positions, 3.0, 0.6, 2.0)
        np.testing.assert_allclose(push, _dense_downwash(positions, 3.0, 0.6, 2.0),
                                   rtol=1e-12, atol=1e-12)
        assert push[0, 2] < 0.0
    np.testing.assert_array_equal(downwash(positions, 0.0, 0.6, 2.0), 0.0)


def test_downwash_pushes_the_lower_drone_down():
    config = DynamicsConfig(lag=0.0, drag=0.0, downwash_accel=3.0)
    dynamics = TeamDynamics([[0.0, 0.0, 3.0], [0.0, 0.0, 2.0]], config, ground=[0.0, 0.0])
    _run(dynamics, [0.0, 0.0, 0.0], 0.5)
    assert dynamics.position[0, 2] == pytest.approx(3.0)
    assert dynamics.position[1, 2] < 2.0 - 0.1


def test_floor_stops_a_falling_drone_and_holds_a_grounded_one():
    dynamics = TeamDynamics([[0.0, 0.0, 0.0]], DynamicsConfig())
    dynamics.position[0, 2] = 0.5
    _run(dynamics, [0.0, 0.0, 0.0], 1.0, motors=False)
    assert dynamics.position[0, 2] == pytest.approx(0.0)
    np.testing.assert_array_equal(dynamics.velocity, 0.0)
    _run(dynamics, [1.0, 0.0, 3.0], 0.5, grounded=True)
    np.testing.assert_array_equal(dynamics.position, [[0.0, 0.0, 0.0]])


@pytest.mark.parametrize('kwargs', [{'lag': -0.1}, {'drag': math.nan},
                                    {'downwash_radius': 0.0}])
def test_bad_configs_are_refused(kwargs):
    with pytest.raises(ValueError, match='must be finite'):
        DynamicsConfig(**kwargs)


def test_bad_positions_are_refused():
    with pytest.raises(ValueError, match='finite'):
        TeamDynamics([[0.0, math.nan, 0.0]])


def test_a_mixed_team_steps_like_each_drone_alone():
    # flying, motors off in the air (falling), grounded, resting on the floor, taking off:
    # the team's masked step against each drone alone (all-or-none masks: the fast paths)
    rng = np.random.default_rng(3)
    n = 12
    config = DynamicsConfig(downwash_accel=0.0)
    start = rng.uniform(0.0, 5.0, (n, 3))
    start[::4, 2] = 0.0
    ground = np.zeros(n)
    team = TeamDynamics(start, config, ground=ground)
    alone = [TeamDynamics(start[k:k + 1], config, ground=ground[k:k + 1]) for k in range(n)]
    motors = rng.random(n) < 0.7
    grounded = (rng.random(n) < 0.3) & (start[:, 2] == 0.0)
    for step in range(200):
        command = rng.normal(0.0, 3.0, (n, 3))
        if step == 100:
            motors = ~motors
        team.step(command, motors, grounded, 0.01)
        for k, single in enumerate(alone):
            single.step(command[k:k + 1], motors[k:k + 1], grounded[k:k + 1], 0.01)
    for name in ('position', 'velocity', 'acceleration'):
        np.testing.assert_array_equal(getattr(team, name),
                                      np.concatenate([getattr(s, name) for s in alone]))
    # (a drone without motors: False in a team, left as it was alone: only read with motors)
    np.testing.assert_array_equal(team.saturated[motors],
                                  np.concatenate([s.saturated for s in alone])[motors])
    assert (team.position[:, 2] == 0.0).any() and (team.position[:, 2] > 0.0).any()
