"""The vertical motion planned with the horizontal (issue 12): stacked columns, random draws
with stacked points, starts near a wall."""

import numpy as np
import pytest

from formation_core import separation
from formation_core.model import Room
from orca_planner import checks, orca, scenarios

RADIUS = 0.75      # the show's vehicle
HALF_HEIGHT = 1.0
V_H, V_V = 1.0, 0.5
#: columns of 4-5 drones 2.2 m apart need 11 m, their lines 10 m
TALL = Room(-6.0, 13.0, 0.0, 16.0, 0.0, 12.0)


def closing_under_neighbour(positions, radius, half_height):
    """The rule checked independently of ``checks.stacked_closing`` would be a copy of it;
    the planner uses that function to choose between its modes, so the tests use it too and
    test it on hand-made cases (:func:`test_stacked_closing_rule`)."""
    return checks.stacked_closing(positions, radius, half_height)


def test_stacked_closing_rule():
    # drone 0 under drone 1, 2.2 m apart; 0 climbs 0.1 m: flagged; both climb, or 1 climbs
    # away: not; then 1 flies off to its goal
    column = np.array([[[0.0, 0.0, 0.5], [0.0, 0.0, 2.7]], [[0.0, 0.0, 0.6], [0.0, 0.0, 2.7]],
                       [[0.0, 0.0, 0.7], [0.0, 0.0, 2.8]], [[0.0, 0.0, 0.7], [0.0, 0.0, 2.9]],
                       [[0.0, 0.0, 0.7], [3.0, 0.0, 2.9]]])
    assert checks.stacked_closing(column, RADIUS, HALF_HEIGHT) == [(0, 0, 1)]
    # the same with stacked goals, both at them: closing in on the goal heights is allowed
    assert checks.stacked_closing(column[:4], RADIUS, HALF_HEIGHT) == []
    # 1.6 m apart horizontally: not stacked
    apart = column.copy()
    apart[:, 1, 0] = 1.6
    assert checks.stacked_closing(apart, RADIUS, HALF_HEIGHT) == []
    # 4.1 m apart vertically: out of reach
    high = column.copy()
    high[:, 1, 2] += 1.9
    assert checks.stacked_closing(high, RADIUS, HALF_HEIGHT) == []


def assert_plan_ok(result, starts, goals, radius=RADIUS, half_height=HALF_HEIGHT):
    positions = result.positions
    np.testing.assert_array_equal(positions[0], starts)
    np.testing.assert_allclose(positions[-1], goals, atol=1e-12)
    step = np.diff(positions, axis=0)
    dt = result.times[1] - result.times[0]
    assert np.max(np.hypot(step[..., 0], step[..., 1])) <= V_H * dt + 1e-3 + 1e-9
    assert np.max(np.abs(step[..., 2])) <= V_V * dt + 1e-9
    assert checks.conflicts(result.times, positions, radius, half_height) == []
    # Algorithm 3: all end together, each at its goal
    assert np.all(result.arrival_times <= result.transition_duration + 1e-9)


@pytest.mark.parametrize('n', [2, 3, 4, 5])
@pytest.mark.parametrize('case', scenarios.DOWNWASH_CASES)
def test_columns_plan_without_climbing_into_downwash(case, n):
    starts, goals = scenarios.downwash_case(case, n, half_height=HALF_HEIGHT)
    room = Room() if n <= 3 else TALL
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, V_H, V_V, room=room)
    assert_plan_ok(result, starts, goals)
    assert closing_under_neighbour(result.positions, RADIUS, HALF_HEIGHT) == []
    if case != 'line_to_column':
        # starting in a column, some drone was held at its height by a neighbour over it
        assert result.held_steps > 0
    assert np.all(room.fits(result.positions[1:], RADIUS))


def test_two_stacked_drones_swap_heights():
    starts, goals = scenarios.downwash_case('column_reversed', 2)
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, room=Room())
    assert_plan_ok(result, starts, goals)
    # they must pass each other sideways: at some time they are 2 r apart horizontally
    positions = result.positions
    gap = np.hypot(*(positions[:, 0, :2] - positions[:, 1, :2]).T)
    assert gap.max() >= 2.0 * RADIUS
    assert closing_under_neighbour(positions, RADIUS, HALF_HEIGHT) == []


def test_flat_cases_move_exactly_as_algorithm_2_prescribes():
    """Without stacked neighbours nothing is held: the vertical motion stays uniform."""
    starts, goals = scenarios.circle_to_pentagram()
    result = orca.plan_detailed(starts, goals, 1.0, HALF_HEIGHT)
    assert result.held_steps == 0
    moving = np.abs(goals[:, 2] - starts[:, 2]) > 1e-9
    z_steps = np.diff(result.positions[:, moving, 2], axis=0)
    np.testing.assert_allclose(z_steps, z_steps[:1].repeat(len(z_steps), axis=0), atol=1e-9)


def test_duration_against_the_straight_line_bound():
    starts, goals = scenarios.downwash_case('column_to_line', 3)
    result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, room=Room())
    bound = orca.straight_line_bound(starts, goals, 1.0, 1.0, 0.5, 0.5)
    assert bound > 0.0
    # the nominal plan (no acceleration limits) may undercut the bound, never by much
    assert 0.8 * bound <= result.transition_duration <= 2.0 * bound


def test_straight_line_bound_is_trapezoidal():
    starts = np.zeros((2, 3))
    goals = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.1]])
    # 5 m at 1 m/s, 1 m/s^2: 5 + 1 = 6 s; 0.1 m at 0.5 m/s^2: triangular, 2 sqrt(0.2)
    assert orca.straight_line_bound(starts, goals, 1.0, 1.0, 0.5, 0.5) == pytest.approx(6.0)
    assert orca.straight_line_bound(starts[1:], goals[1:], 1.0, 1.0, 0.5, 0.5) == \
        pytest.approx(2.0 * np.sqrt(0.2))


SEEDS = range(100)


def test_random_draws_with_stacked_points(capsys):
    """Every draw gets a checked plan, or a refusal whose reason is a true infeasibility."""
    planned = refused = 0
    reasons = []
    for seed in SEEDS:
        starts, goals = scenarios.stacked_draw(seed, n=6, radius=RADIUS + 0.15,
                                               half_height=HALF_HEIGHT)
        assert separation.is_safe(starts, RADIUS, HALF_HEIGHT)
        assert separation.is_safe(goals, RADIUS, HALF_HEIGHT)
        try:
            result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, seed=seed,
                                        room=Room())
        except orca.PlanningError as error:
            refused += 1
            reasons.append((seed, str(error)))
            continue
        assert_plan_ok(result, starts, goals)
        planned += 1
    share = planned / len(SEEDS)
    with capsys.disabled():
        print(f'\nstacked draws: {planned} of {len(SEEDS)} planned ({share:.0%})')
        for seed, reason in reasons:
            print(f'  seed {seed}: {reason}')
    # the draws are feasible (safe starts and goals inside the room, the default time limit
    # far above their straight-line times): every one must be planned (100 of 100 are)
    assert share == 1.0, reasons


def test_start_inside_the_planning_radius_of_a_wall_plans_away_from_it():
    # planning radius 0.9 m (0.75 m and a 0.15 m safety margin), home drifted to 0.8 m
    starts = np.array([[0.8, 6.0, 1.0], [3.5, 6.0, 1.0], [6.2, 6.0, 1.0]])
    goals = np.array([[2.0, 10.0, 3.0], [3.5, 12.0, 3.0], [5.0, 10.0, 3.0]])
    result = orca.plan_detailed(starts, goals, 0.9, HALF_HEIGHT, room=Room(),
                                start_radius=0.75)
    assert_plan_ok(result, starts, goals, radius=0.9)
    clearance = Room().clearance(result.positions[:, 0])
    # never closer than it started, and out of the planning radius within a few steps
    assert clearance.min() >= 0.8 - 1e-9
    assert np.all(Room().fits(result.positions[8:], 0.9))
    # inside the physical radius: refused, naming the drone
    starts[0, 0] = 0.7
    with pytest.raises(orca.PlanningError, match='drone 0.*physical radius'):
        orca.plan_detailed(starts, goals, 0.9, HALF_HEIGHT, room=Room(), start_radius=0.75)


def test_true_infeasibility_says_so():
    starts, goals = scenarios.downwash_case('column_to_line', 3)
    # goals that break the cylinder rule
    bad = goals.copy()
    bad[1, :2] = bad[0, :2] + [0.5, 0.0]
    with pytest.raises(ValueError, match='drone'):
        orca.plan_detailed(starts, bad, RADIUS, HALF_HEIGHT)
    # a time limit shorter than the straight-line time
    with pytest.raises(orca.PlanningError, match='cannot reach .* time limit'):
        orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, time_limit=2.0)
