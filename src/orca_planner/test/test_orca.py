"""The ORCA planner on the paper's cases (Section 7), its limits and its bad-input checks."""

import numpy as np
import pytest

from orca_planner import capt, checks, orca, scenarios

RADIUS = 1.0       # the paper's virtual radius in the simulation studies
HALF_HEIGHT = 1.0


def assert_well_formed(times, positions, starts, goals, dt=0.25, v_h=1.0, v_v=0.5):
    assert positions.shape == (len(times), len(starts), 3)
    np.testing.assert_allclose(times, dt * np.arange(len(times)))
    np.testing.assert_array_equal(positions[0], starts)
    np.testing.assert_array_equal(positions[-1], goals)
    step = np.diff(positions, axis=0)
    # speed limits (plus the goal snap of at most the goal tolerance in the last step)
    assert np.max(np.hypot(step[..., 0], step[..., 1])) <= v_h * dt + 1e-3 + 1e-9
    assert np.max(np.abs(step[..., 2])) <= v_v * dt + 1e-9


def assert_synchronized(result, starts, goals):
    """Algorithms 2-3: all end together; while no drone was held at its height by one above
    or below it, the vertical motion is uniform and ends at the team arrival."""
    positions = result.positions
    assert np.all(result.arrival_times <= result.transition_duration + 1e-9)
    assert result.vertical_duration <= result.transition_duration + 1e-9
    moving = np.abs(goals[:, 2] - starts[:, 2]) > 1e-9
    if result.held_steps:
        return
    assert result.vertical_duration == pytest.approx(result.transition_duration)
    if np.any(moving):
        z_steps = np.diff(positions[:, moving, 2], axis=0)
        np.testing.assert_allclose(z_steps, z_steps[:1].repeat(len(z_steps), axis=0),
                                   atol=1e-9)
        assert np.all(np.abs(positions[-2, moving, 2] - goals[moving, 2]) > 1e-9)


def deviation_from_straight(positions, starts, goals):
    """Largest distance of each drone's path from its straight start-goal segment, m."""
    out = []
    for i in range(len(starts)):
        a, b = starts[i], goals[i]
        d = (b - a) / np.linalg.norm(b - a)
        rel = positions[:, i] - a
        out.append(np.max(np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)))
    return np.array(out)


def test_six_drones_from_a_flat_circle_to_a_tilted_pentagram():
    starts, goals = scenarios.circle_to_pentagram()
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT)
    assert_well_formed(result.times, result.positions, starts, goals)
    assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == []
    assert_synchronized(result, starts, goals)
    # at the paper's limits the switch takes about 10 s (the vertical leg of 2.5 m at 0.5 m/s
    # sets it here)
    assert 5.0 <= result.transition_duration <= 15.0


@pytest.mark.parametrize('n', [2, 4])
def test_drones_swapping_at_one_altitude_avoid_each_other(n):
    starts, goals = scenarios.swap(n, radius=5.0, height=2.0)
    times, positions = orca.plan(starts, goals, RADIUS, HALF_HEIGHT)
    assert_well_formed(times, positions, starts, goals)
    # same altitude: they always overlap vertically, so they must never come within 2 r
    assert checks.conflicts(times, positions, RADIUS, HALF_HEIGHT) == []
    separation = checks.min_horizontal_separation(times, positions, HALF_HEIGHT, 10.0)
    assert separation >= 2 * RADIUS
    np.testing.assert_array_equal(positions[..., 2], 2.0)
    # no straight lines: every drone swerves
    assert np.all(deviation_from_straight(positions, starts, goals) > 0.5)


@pytest.mark.parametrize('n', [6, 8])
def test_larger_symmetric_swaps_do_not_deadlock(n):
    starts, goals = scenarios.swap(n, radius=6.0)
    times, positions = orca.plan(starts, goals, RADIUS, HALF_HEIGHT)
    assert checks.conflicts(times, positions, RADIUS, HALF_HEIGHT) == []
    assert times[-1] < 40.0


def test_fifty_drones_in_a_30_m_cube_over_many_seeds():
    # Fig. 9 and the paper's "another fifty tests": random starts and goals under CAPT's
    # separation condition, Hungarian assignment
    durations = []
    for seed in range(50):
        starts, goals = scenarios.random_cube(50, seed)
        assert capt.separation_condition(starts, goals, RADIUS)
        result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, seed=seed)
        assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == [], \
            f'seed {seed}'
        assert_well_formed(result.times, result.positions, starts, goals)
        assert_synchronized(result, starts, goals)
        durations.append(result.transition_duration)
    assert max(durations) < 60.0


def test_capt_conflicts_in_the_vertical_where_orca_does_not():
    # CAPT-valid: starts and goals more than 2 sqrt(2) r apart and the assignment optimal, so
    # spheres would never touch; but drone 0 climbs under drone 1 (1.9 m apart in plan view,
    # 1.9 m vertically): inside the downwash cylinder
    starts = np.array([[1.4, 7.5, 0.2], [1.4, 5.6, 3.8]])
    goals = np.array([[6.0, 8.5, 2.8], [9.0, 8.1, 3.0]])
    assert capt.separation_condition(starts, goals, RADIUS)
    np.testing.assert_array_equal(capt.assignment(starts, goals), [0, 1])
    times, positions = capt.plan(starts, goals, RADIUS, HALF_HEIGHT)
    found = checks.conflicts(times, positions, RADIUS, HALF_HEIGHT)
    assert len(found) == 1
    dh, dv = found[0].horizontal, found[0].vertical
    assert dh < 2 * RADIUS and dv < 2 * HALF_HEIGHT
    assert np.min(np.linalg.norm(positions[:, 0] - positions[:, 1], axis=1)) > 2 * RADIUS
    times, positions = orca.plan(starts, goals, RADIUS, HALF_HEIGHT)
    assert checks.conflicts(times, positions, RADIUS, HALF_HEIGHT) == []


def test_capt_conflicts_in_random_cubes_where_orca_does_not():
    capt_conflicts = 0
    for seed in (0, 10, 22):
        starts, goals = scenarios.random_cube(50, seed)
        times, positions = capt.plan(starts, goals, RADIUS, HALF_HEIGHT)
        capt_conflicts += bool(checks.conflicts(times, positions, RADIUS, HALF_HEIGHT))
        times, positions = orca.plan(starts, goals, RADIUS, HALF_HEIGHT, seed=seed)
        assert checks.conflicts(times, positions, RADIUS, HALF_HEIGHT) == []
    assert capt_conflicts == 3


def test_stacked_drones_swapping_heights_step_aside():
    # one directly above the other, flying side by side while they swap heights: they must
    # separate horizontally before their vertical gap closes
    starts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
    goals = np.array([[10.0, 0.0, 3.0], [10.0, 0.0, 0.0]])
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT)
    assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == []
    assert_synchronized(result, starts, goals)
    times, positions = capt.plan(starts, goals, RADIUS, HALF_HEIGHT)
    assert len(checks.conflicts(times, positions, RADIUS, HALF_HEIGHT)) == 1


def test_columns_of_stacked_drones_swapping_heights():
    # six columns of two, each pair swapping heights and shifting a little: every pair must
    # step apart while it crosses vertically, so the horizontal arrival keeps lagging the
    # vertical one; the best-synchronized safe run is kept
    rng = np.random.default_rng(5)
    base = np.array([[x, y] for x in range(3) for y in range(2)], float) * 5.0
    starts = np.concatenate([np.c_[base, np.zeros(6)], np.c_[base, np.full(6, 3.0)]])
    goals = starts.copy()
    goals[:, 2] = 3.0 - goals[:, 2]
    goals[:, :2] += rng.uniform(-1.0, 1.0, (12, 2))
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT)
    assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == []
    assert_well_formed(result.times, result.positions, starts, goals)
    assert result.vertical_duration <= result.transition_duration


def test_goals_closer_than_the_margin_are_still_reached():
    # goals 2.004 m apart: legal for r = 1 m, but inside 2 r + the default 1 cm margin
    starts = np.array([[0.0, -6.0, 1.0], [2.004, -6.0, 1.0]])
    goals = np.array([[0.0, 0.0, 1.0], [2.004, 0.0, 1.0]])
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT)
    assert result.margin == pytest.approx(0.002)
    assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == []
    np.testing.assert_array_equal(result.positions[-1], goals)


def test_drones_at_different_heights_ignore_each_other():
    # 3 m apart vertically all the time: no constraint, straight lines (up to the small
    # random perturbation of Algorithm 1)
    starts = np.array([[-5.0, 0.0, 1.0], [0.0, -5.0, 4.0]])
    goals = np.array([[5.0, 0.0, 1.0], [0.0, 5.0, 4.0]])
    times, positions = orca.plan(starts, goals, RADIUS, HALF_HEIGHT)
    assert np.all(deviation_from_straight(positions, starts, goals) < 0.05)
    assert times[-1] == pytest.approx(10.0)
    times, positions = orca.plan(starts, goals, RADIUS, HALF_HEIGHT, perturbation=0.0)
    assert np.all(deviation_from_straight(positions, starts, goals) < 1e-9)


def test_a_thousand_drones():
    starts, goals = scenarios.random_cube(1000, 0)
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT)
    assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == []
    assert_well_formed(result.times, result.positions, starts, goals)
    assert result.agent_steps == 1000 * result.steps


def test_the_same_seed_gives_the_same_plan():
    starts, goals = scenarios.swap(4)
    first = orca.plan(starts, goals, seed=3)
    second = orca.plan(starts, goals, seed=3)
    np.testing.assert_array_equal(first[1], second[1])
    other = orca.plan(starts, goals, seed=4)
    assert other[1].shape != first[1].shape or not np.array_equal(other[1], first[1])


def test_a_single_drone_flies_straight():
    times, positions = orca.plan([[0.0, 0.0, 1.0]], [[3.0, 4.0, 2.0]])
    assert times[-1] == pytest.approx(5.0)
    assert np.all(deviation_from_straight(positions, np.array([[0.0, 0.0, 1.0]]),
                                          np.array([[3.0, 4.0, 2.0]])) < 0.05)


def test_arrival_time_slows_the_transition_down():
    starts, goals = scenarios.swap(2)
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, arrival_time=20.0)
    assert result.transition_duration >= 20.0
    assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == []
    step = np.diff(result.positions, axis=0)
    assert np.max(np.hypot(step[..., 0], step[..., 1])) < 0.8 * 0.25


def test_time_limit_names_the_drones():
    starts = np.array([[0.0, 0.0, 1.0], [0.0, 5.0, 1.0]])
    goals = np.array([[2.0, 0.0, 1.0], [30.0, 5.0, 1.0]])
    with pytest.raises(orca.PlanningError, match='alpha, beta cannot|beta cannot') as caught:
        orca.plan(starts, goals, time_limit=10.0, names=['alpha', 'beta'])
    assert caught.value.drones == [1]


def test_a_deadlock_ends_the_plan_with_an_error():
    # without the deadlock breakers the symmetric four-drone swap never finishes (as in
    # RVO2): the planner notices that nobody gets closer, stops and names every stuck drone
    starts, goals = scenarios.swap(4)
    with pytest.raises(orca.PlanningError, match='drone 0, drone 1, drone 2, drone 3 did not '
                       'reach their goals \\(deadlocked') as caught:
        orca.plan(starts, goals, perturbation=0.0, bias=0.0)
    assert caught.value.drones == [0, 1, 2, 3]
    with pytest.raises(orca.PlanningError, match='within the time limit of 10 s'):
        orca.plan(starts, goals, perturbation=0.0, bias=0.0, time_limit=10.0)


def test_tight_swaps_in_the_room_are_planned():
    # the flight vehicle (r = 0.75 m) swapping across a 2.5 m circle: needs the stronger
    # bias of a later attempt
    for n in (4, 6):
        starts, goals = scenarios.swap(n, radius=2.5)
        times, positions = orca.plan(starts, goals, radius=0.75)
        assert checks.conflicts(times, positions, 0.75, HALF_HEIGHT) == []


@pytest.mark.parametrize('change, message', [
    (dict(starts=[[0, 0, np.nan], [5, 0, 0]]), 'start of drone 0 is not finite'),
    (dict(goals=[[0, 5, 0]]), '2 starts but 1 goals'),
    (dict(starts=[[1, 1, 1], [1, 1, 1]]), 'drone 0 and drone 1 start at the same point'),
    (dict(goals=[[0, 5, 0], [1, 5, 0]]), 'goals of drone 0 and drone 1 are closer'),
    (dict(starts=[[0, 0, 0], [1, 0, 1]]), 'starts of drone 0 and drone 1 are closer'),
    (dict(starts=np.zeros((0, 3)), goals=np.zeros((0, 3))), 'no drones'),
    (dict(dt=0.0), 'dt must be positive'),
    (dict(tau=0.1), 'tau'),
    (dict(radius=-1.0), 'radius must be positive'),
    (dict(v_h=np.inf), 'v_h must be positive and finite'),
    (dict(seed=-1), 'seed'),
    (dict(seed=1.5), 'seed'),
    (dict(pref_speed=2.0), 'pref_speed'),
    (dict(time_limit=-5.0), 'time_limit'),
])
def test_bad_inputs_are_rejected(change, message):
    arguments = dict(starts=[[0, 0, 0], [5, 0, 0]], goals=[[0, 5, 0], [5, 5, 0]])
    arguments.update(change)
    with pytest.raises(ValueError, match=message):
        orca.plan(**arguments)


def test_walls_keep_a_crowded_transition_inside_a_narrow_room():
    """Six drones through a 7 m wide room: without walls ORCA may dodge into a wall."""
    from formation_core.model import Room
    room = Room()
    homes = np.array([[1.5, 5.5, 2], [3.5, 5.5, 2], [5.5, 5.5, 2], [1.5, 10.5, 2],
                      [3.5, 10.5, 2], [5.5, 10.5, 2]], dtype=float)
    angles = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    ring = np.column_stack([3.5 + 2.1 * np.cos(angles), 8.0 + 2.1 * np.sin(angles),
                            np.full(6, 3.0)])
    for seed in range(4):
        times, positions = orca.plan(homes, ring[::-1], radius=0.9, seed=seed, room=room)
        assert np.all(room.fits(positions, 0.9))
        assert checks.conflicts(times, positions, 0.9, 1.0) == []
        np.testing.assert_allclose(positions[-1], ring[::-1], atol=0.05)
    with pytest.raises(orca.PlanningError, match='not inside the room'):
        orca.plan(homes - [1.0, 0.0, 0.0], ring, radius=0.9, room=room)
