"""One switch from request fields to goals (no ROS): positions, patterns, refusals."""

import math

import numpy as np
import pytest

from formation_core import separation
from formation_core.model import Limits, Room, Vehicle
from pattern_server import shapes, switch

NAMES = [f'drone_{i}' for i in range(6)]
FLOOR = np.column_stack([np.linspace(1.0, 6.0, 6), np.full(6, 1.5), np.zeros(6)])


def plan(pattern, formation=None, settings=switch.Settings(), **fields):
    return switch.plan_switch(switch.Request(pattern, **fields), NAMES, FLOOR, formation,
                              settings)


def test_positions_prefer_fresh_poses_then_last_goals():
    poses = {'a': (9.5, (1.0, 2.0, 3.0))}
    fallback = {'a': (0.0, 0.0, 0.0), 'b': (4.0, 5.0, 6.0)}
    positions = switch.resolve_positions(['a', 'b'], poses, fallback, 10.0, 1.0)
    np.testing.assert_array_equal(positions, [[1, 2, 3], [4, 5, 6]])


def test_a_stale_pose_is_a_drop_out_even_with_old_goals():
    poses = {'a': (5.0, (1.0, 2.0, 3.0)), 'b': (9.9, (1.0, 2.0, 3.0))}
    with pytest.raises(switch.Refused, match='a \\(last pose 5.0 s ago\\) dropped out'):
        switch.resolve_positions(['a', 'b'], poses, {'a': (0, 0, 0)}, 10.0, 1.0)


def test_unknown_positions_name_the_drones():
    with pytest.raises(switch.Refused, match='no known position for b, c'):
        switch.resolve_positions(['a', 'b', 'c'], {'a': (9.9, (0, 0, 1))}, {}, 10.0, 1.0)


def test_static_switch_is_assigned_and_centred():
    hungarian = plan('octagon')
    labelled = plan('octagon', assignment='labelled')
    assert hungarian.kind == switch.KIND_STATIC and hungarian.reference is None
    np.testing.assert_allclose(np.sort(hungarian.goals, axis=0), np.sort(labelled.goals, axis=0))
    cost = np.sum((hungarian.goals - FLOOR) ** 2)
    assert cost <= np.sum((labelled.goals - FLOOR) ** 2) + 1e-9
    # centre (0, 0, 0) is the room centre at the default height
    np.testing.assert_allclose(hungarian.goals.mean(axis=0)[2], 3.0)
    assert hungarian.min_separation == pytest.approx(
        separation.min_horizontal_separation(hungarian.goals, 1.0))
    np.testing.assert_array_equal(hungarian.final, hungarian.goals)


def test_settings_carry_the_vehicle_and_room():
    small = switch.Settings(vehicle=Vehicle(0.3, 0.3), room=Room(0, 4, 0, 4, 0, 3),
                            default_scale=0.5, default_height=1.5)
    result = plan('circle', settings=small)
    assert np.all(Room(0, 4, 0, 4, 0, 3).fits(result.goals, 0.3))
    np.testing.assert_allclose(result.goals[:, 2], 1.5)
    np.testing.assert_allclose(result.goals[:, :2].mean(axis=0), [2.0, 2.0], atol=0.5)
    with pytest.raises(switch.Refused, match='cannot host 6 drones'):
        plan('circle', scale=0.4)  # the default 0.75 m vehicle


def test_user_polygon_in_the_pattern_plane():
    box = np.array([[0.0, 0.0, 9.0], [4.0, 0.0, 9.0], [4.0, 6.0, 9.0], [0.0, 6.0, 9.0]])
    result = plan('polygon', polygon=box, center=(3.5, 5.0, 2.0))
    np.testing.assert_allclose(result.goals[:, 2], 2.0)  # z of the vertices is ignored
    assert np.all(np.abs(result.goals[:, :2] - [3.5, 5.0]) < [2.0, 3.0])


def test_dynamic_patterns_move_the_last_formation():
    formation = shapes.static_goals('pentagram', 6)
    for pattern in switch.DYNAMIC:
        result = plan(pattern, formation)
        assert result.kind == switch.KIND_DYNAMIC and result.assignment == 'labelled'
        np.testing.assert_array_equal(result.goals, formation)
        np.testing.assert_array_equal(result.reference.positions[0], formation)
        np.testing.assert_array_equal(result.starts, FLOOR)
        assert result.reference.dt == 0.05
        assert np.all(Room().fits(result.reference.positions, 0.75))


def test_rotation_default_angle_and_lowered_limits():
    formation = shapes.static_goals('circle', 6)
    result = plan('rotation', formation)
    turned = result.reference.final - formation.mean(axis=0)
    start = formation - formation.mean(axis=0)
    angle = np.arctan2(turned[0, 1], turned[0, 0]) - np.arctan2(start[0, 1], start[0, 0])
    assert math.remainder(angle - math.radians(240), 2 * math.pi) == pytest.approx(0, abs=1e-9)
    assert 'rad/s^2' in result.summary
    custom = plan('rotation', formation, angle=-math.pi / 2, duration=30.0)
    assert custom.reference.duration == pytest.approx(30.0, abs=0.05)


def test_dynamic_without_last_goals_moves_the_current_positions():
    hovering = shapes.static_goals('rectangle', 6)
    result = switch.plan_switch(switch.Request('spiral'), NAMES, hovering, None,
                                switch.Settings())
    np.testing.assert_array_equal(result.goals, hovering)


def test_an_unsafe_formation_is_not_moved():
    with pytest.raises(switch.Refused, match='not safe to move: drone_0 and drone_1'):
        plan('rotation')  # from the floor line: 1 m apart


@pytest.mark.parametrize('pattern', ['rotation', 'figure_eight', 'spiral'])
def test_a_formation_against_a_wall_is_not_moved(pattern):
    formation = shapes.static_goals('circle', 6)
    formation[2, 0] = 0.5  # 0.5 m from the x = 0 wall, radius 0.75 m
    with pytest.raises(switch.Refused, match='not inside the room: drone_2 is closer than 0.75'):
        plan(pattern, formation)


def test_figure_eight_fits_the_room_by_default():
    formation = shapes.static_goals('circle', 6)
    result = plan('figure_eight', formation)
    spread = np.ptp(result.reference.positions[:, 0], axis=0)
    assert np.all(Room().fits(result.reference.positions, 0.75))
    assert spread[0] > 0.3  # it still swings across
    with pytest.raises(switch.Refused, match='largest scale that fits is'):
        plan('figure_eight', formation, scale=1.0)


def test_spiral_out_of_the_room_gives_the_largest_expansion():
    formation = shapes.static_goals('pentagram', 6)
    with pytest.raises(switch.Refused) as error:
        plan('spiral', formation, scale=2.0)
    words = str(error.value)
    assert 'out of the room' in words and 'largest scale' in words
    largest = float(words.rsplit(' ', 1)[-1])
    assert np.all(Room().fits(plan('spiral', formation, scale=largest * 0.99)
                              .reference.positions, 0.75))


def test_tight_limits_slow_the_dynamic_patterns():
    formation = shapes.static_goals('pentagram', 6)
    slow = switch.Settings(limits=Limits(0.3, 0.3, 0.2, 0.2))
    for pattern in switch.DYNAMIC:
        fast = plan(pattern, formation).reference
        result = plan(pattern, formation, settings=slow).reference
        assert result.duration > fast.duration
        assert np.max(np.hypot(*result.velocities[..., :2].transpose(2, 0, 1))) <= 0.3 + 1e-9


@pytest.mark.parametrize('fields, words', [
    ({'pattern': 'blob'}, 'unknown pattern'),
    ({'pattern': 'heart', 'center': (1.0, math.nan, 2.0)}, 'center.y'),
    ({'pattern': 'heart', 'arrival_time': math.inf}, 'arrival_time'),
    ({'pattern': 'heart', 'arrival_time': -2.0}, 'negative'),
    ({'pattern': 'polygon', 'polygon': np.array([[0, 0, 0], [1, math.nan, 0], [0, 1, 0]])},
     'vertex 1'),
    ({'pattern': 'heart', 'assignment': 'nearest'}, 'unknown assignment'),
])
def test_malformed_requests(fields, words):
    with pytest.raises(switch.Refused) as error:
        switch.validate(switch.Request(**fields))
    assert words in str(error.value)


def test_a_drone_holding_its_goal_starts_from_the_goal():
    goals = {'a': (1.0, 1.0, 3.0), 'b': (2.5, 1.0, 3.0)}
    noisy = {'a': (0.0, (1.08, 0.97, 3.02)), 'b': (0.0, (2.43, 1.05, 2.98))}
    held = switch.resolve_positions(['a', 'b'], noisy, goals, 0.1, 1.0, hold_tolerance=0.5)
    np.testing.assert_array_equal(held, [goals['a'], goals['b']])
    measured = switch.resolve_positions(['a', 'b'], noisy, goals, 0.1, 1.0)
    np.testing.assert_array_equal(measured, [noisy['a'][1], noisy['b'][1]])
    far = {'a': (0.0, (1.9, 1.0, 3.0)), 'b': noisy['b']}
    mixed = switch.resolve_positions(['a', 'b'], far, goals, 0.1, 1.0, hold_tolerance=0.5)
    np.testing.assert_array_equal(mixed, [far['a'][1], goals['b']])


def test_robust_position_ignores_an_outlier():
    samples = [(1.0 + 0.01 * k, 2.0, 3.0) for k in range(9)] + [(6.0, 9.0, 0.0)]
    np.testing.assert_allclose(switch.robust_position(samples), (1.045, 2.0, 3.0))
    with pytest.raises(ValueError, match='at least one'):
        switch.robust_position([])


def test_check_health_names_the_unhealthy_and_a_silent_supervisor():
    names = ['a', 'b', 'c']
    with pytest.raises(switch.Refused, match='no health report from the supervisor'):
        switch.check_health(names, None, 10.0, 1.0)
    good = (9.5, {n: (True, '') for n in names})
    switch.check_health(names, good, 10.0, 1.0)
    with pytest.raises(switch.Refused, match=r'2.5 s old \(is it still running\?\)'):
        switch.check_health(names, good, 12.0, 1.0)
    sick = (9.5, {'a': (True, ''), 'b': (False, 'link lost: no telemetry from the bridge for '
                                                '0.6 s'), 'c': (True, '')})
    with pytest.raises(switch.Refused, match=r'unhealthy: b \(link lost: no telemetry') as info:
        switch.check_health(names, sick, 10.0, 1.0)
    assert "'a'" not in str(info.value) and 'a (' not in str(info.value)
    with pytest.raises(switch.Refused, match=r'c \(not supervised'):
        switch.check_health(names, (9.5, {'a': (True, ''), 'b': (True, '')}), 10.0, 1.0)
