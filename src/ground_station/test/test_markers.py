"""The team's markers without ROS (ground_station.markers): content against a team state."""

import itertools

import numpy as np
import pytest
from scipy.interpolate import BSpline

from builtin_interfaces.msg import Time
from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.model import Room
from visualization_msgs.msg import Marker

from ground_station.markers import (CONFLICT_COLOUR, drone_health, HEALTH_COLOURS, keys,
                                    marker_array, MAX_PATH_POINTS, path_points, path_times,
                                    plan_held, room_edges, team_markers)

NAMES = ['a', 'b', 'c', 'd', 'e', 'f', 'g']
# radius 0.75, half-height 1: a pair conflicts when < 1.5 m apart horizontally while < 2 m
# apart vertically
POSITIONS = {
    'a': (1.0, 1.0, 2.0),
    'b': (2.4, 1.0, 2.0),      # a-b 1.4 m, same height: conflict
    'c': (4.0, 1.0, 2.0),      # b-c 1.6 m: none
    'd': (1.5, 1.0, 4.1),      # above a by 2.1 m, 0.5 m aside: none (clear of its downwash)
    'e': (1.0, 2.5, 2.0),      # a-e exactly 1.5 m: none (the boundary is safe)
    'f': (4.0, 2.0, 3.9),      # c-f 1.0 m aside, 1.9 m above: conflict
    'g': None,                 # no pose yet: nothing drawn, no conflict
}
CONFLICTS = {('a', 'b'), ('c', 'f')}
HEALTH = {'a': 'ok', 'b': 'holding', 'c': 'lost', 'd': 'unknown', 'e': 'ok', 'f': 'ok'}


def by_key(specs):
    return {spec.key: spec for spec in specs}


def curve(offset, duration=6.0):
    """A cubic trajectory from ``offset`` with wiggles (7 control points)."""
    rng = np.random.default_rng(int(offset[0] * 10))
    points = np.asarray(offset) + np.cumsum(rng.uniform(-0.5, 0.5, size=(7, 3)), axis=0)
    return BSplineCurve(clamped_uniform_knots(4, duration), points, 3)


def test_each_drone_is_its_own_cylinder_coloured_by_health_with_its_name():
    specs = team_markers(NAMES, POSITIONS, HEALTH, radius=0.75, half_height=1.0)
    drawn = by_key(specs)
    for index, name in enumerate(NAMES):
        if POSITIONS[name] is None:
            assert ('drones', index) not in drawn and ('names', index) not in drawn
            continue
        cylinder = drawn[('drones', index)]
        assert cylinder.kind == 'cylinder' and cylinder.drone == name
        assert cylinder.position == pytest.approx(POSITIONS[name])
        assert cylinder.scale == pytest.approx((1.5, 1.5, 2.0))   # diameter, full height
        assert cylinder.colour == HEALTH_COLOURS[HEALTH[name]]
        label = drawn[('names', index)]
        assert label.kind == 'text'
        assert label.text == (name if HEALTH[name] == 'ok' else f'{name} ({HEALTH[name]})')
        assert label.position[2] > POSITIONS[name][2] + 1.0       # above the cylinder
    colours = {HEALTH_COLOURS[state] for state in HEALTH_COLOURS}
    assert len(colours) == 4                                      # four distinct colours


def test_per_drone_sizes_and_missing_health_is_unknown():
    specs = team_markers(['a', 'b'], {'a': (1, 1, 1), 'b': (5, 5, 1)}, {'a': 'ok'},
                         radius=[0.5, 1.0], half_height=[0.3, 0.8])
    drawn = by_key(specs)
    assert drawn[('drones', 0)].scale == pytest.approx((1.0, 1.0, 0.6))
    assert drawn[('drones', 1)].scale == pytest.approx((2.0, 2.0, 1.6))
    assert drawn[('drones', 1)].colour == HEALTH_COLOURS['unknown']


def test_a_red_segment_exactly_for_the_pairs_inside_the_safety_distance():
    specs = team_markers(NAMES, POSITIONS, HEALTH, radius=0.75, half_height=1.0)
    conflicts = by_key(specs)[('conflicts', 0)]
    assert conflicts.kind == 'line_list' and conflicts.colour == CONFLICT_COLOUR
    segments = conflicts.points.reshape(-1, 2, 3)
    where = {tuple(np.round(p, 9)): name for name, p in POSITIONS.items() if p is not None}
    found = {tuple(sorted(where[tuple(np.round(p, 9))] for p in segment))
             for segment in segments}
    assert found == CONFLICTS and len(segments) == len(CONFLICTS)
    # brute force over every pair, the rule written out here
    for x, y in itertools.combinations([n for n in NAMES if POSITIONS[n] is not None], 2):
        p, q = np.array(POSITIONS[x]), np.array(POSITIONS[y])
        close = np.hypot(*(p - q)[:2]) < 1.5 and abs(p[2] - q[2]) < 2.0
        assert close == ((x, y) in CONFLICTS)


def test_no_conflict_no_red_marker_and_it_is_deleted_from_the_array():
    apart = {'a': (1, 1, 2), 'b': (5, 5, 2)}
    close = {'a': (1, 1, 2), 'b': (1.5, 1, 2)}
    first = team_markers(['a', 'b'], close, {}, 0.75, 1.0)
    assert ('conflicts', 0) in keys(first)
    second = team_markers(['a', 'b'], apart, {}, 0.75, 1.0)
    assert ('conflicts', 0) not in keys(second)
    array = marker_array(second, Time(sec=5), lifetime=1.0, previous=keys(first))
    deleted = [(m.ns, m.id) for m in array.markers if m.action == Marker.DELETE]
    assert deleted == [('conflicts', 0)]


def test_the_path_is_the_trajectory_sampled_with_the_shared_evaluator():
    trajectory = curve((1.0, 2.0, 2.0))
    specs = team_markers(['a'], {}, {}, trajectories={'a': trajectory}, path_dt=0.25)
    path = by_key(specs)[('paths', 0)]
    assert path.kind == 'line_strip' and path.drone == 'a'
    times = np.arange(0.0, 6.0 + 1e-9, 0.25)
    assert len(path.points) == len(times)
    # against scipy's BSpline (an independent evaluator): the curve itself, start to end
    reference = BSpline(trajectory.knots, trajectory.control_points, 3)(times)
    np.testing.assert_allclose(path.points, reference, atol=1e-9)
    np.testing.assert_allclose(path.points[0], trajectory.control_points[0], atol=1e-12)
    np.testing.assert_allclose(path.points[-1], trajectory.control_points[-1], atol=1e-12)
    # a tuple (knots, control points, degree) is the same path
    again = team_markers(['a'], {}, {}, trajectories={
        'a': (trajectory.knots, trajectory.control_points, 3)}, path_dt=0.25)
    np.testing.assert_array_equal(by_key(again)[('paths', 0)].points, path.points)


def test_path_times_end_at_the_end_and_are_bounded():
    trajectory = curve((1.0, 2.0, 2.0), duration=6.1)
    times = path_times(trajectory, 0.25)
    assert times[0] == 0.0 and times[-1] == pytest.approx(6.1) and len(times) == 26
    long = curve((1.0, 2.0, 2.0), duration=5000.0)
    times = path_times(long, 0.05)
    assert len(times) <= MAX_PATH_POINTS and times[-1] == pytest.approx(5000.0)
    with pytest.raises(ValueError, match='path_dt'):
        path_times(trajectory, 0.0)


def test_goals_and_room():
    room = Room(0, 7, 0, 16, 0, 6)
    specs = team_markers(['a', 'b'], {}, {}, goals={'b': (3.0, 4.0, 2.0)}, room=room)
    drawn = by_key(specs)
    assert ('goals', 0) not in drawn
    assert drawn[('goals', 1)].kind == 'sphere'
    assert drawn[('goals', 1)].position == pytest.approx((3.0, 4.0, 2.0))
    edges = drawn[('room', 0)].points.reshape(-1, 2, 3)
    assert len(edges) == 12
    lengths = sorted(np.linalg.norm(e[1] - e[0]) for e in edges)
    assert lengths == pytest.approx([6] * 4 + [7] * 4 + [16] * 4)
    for point in edges.reshape(-1, 3):           # every end is a corner
        assert point[0] in (0, 7) and point[1] in (0, 16) and point[2] in (0, 6)
    np.testing.assert_array_equal(room_edges(room), drawn[('room', 0)].points)
    # bounds work as well as a Room
    again = team_markers(['a'], {}, {}, room=room.bounds)
    np.testing.assert_array_equal(by_key(again)[('room', 0)].points, room_edges(room))


def test_the_marker_array_in_the_world_frame():
    trajectory = curve((1.0, 2.0, 2.0))
    specs = team_markers(NAMES, POSITIONS, HEALTH, 0.75, 1.0, {'a': trajectory},
                         {'a': (2, 2, 2)}, Room())
    array = marker_array(specs, Time(sec=12, nanosec=5), lifetime=1.5, delete_all=True)
    first, markers = array.markers[0], array.markers[1:]
    assert first.action == Marker.DELETEALL
    assert len(markers) == len(specs)
    types = {'drones': Marker.CYLINDER, 'names': Marker.TEXT_VIEW_FACING,
             'paths': Marker.LINE_STRIP, 'goals': Marker.SPHERE, 'room': Marker.LINE_LIST,
             'conflicts': Marker.LINE_LIST}
    for spec, marker in zip(specs, markers):
        assert marker.header.frame_id == 'world'
        assert (marker.header.stamp.sec, marker.header.stamp.nanosec) == (12, 5)
        assert (marker.lifetime.sec, marker.lifetime.nanosec) == (1, 500_000_000)
        assert marker.action == Marker.ADD and marker.type == types[spec.ns]
        assert (marker.ns, marker.id) == spec.key
        assert marker.pose.orientation.w == 1.0
        assert (marker.scale.x, marker.scale.y, marker.scale.z) == pytest.approx(spec.scale)
        assert (marker.color.r, marker.color.g, marker.color.b, marker.color.a) == \
            pytest.approx(spec.colour)
        if spec.points is not None:
            np.testing.assert_allclose([[p.x, p.y, p.z] for p in marker.points], spec.points)
    cylinder = next(m for m in markers if (m.ns, m.id) == ('drones', 2))   # c: lost
    assert (cylinder.pose.position.x, cylinder.pose.position.y, cylinder.pose.position.z) == \
        pytest.approx(POSITIONS['c'])
    assert (cylinder.color.r, cylinder.color.g) == pytest.approx(HEALTH_COLOURS['lost'][:2])


def test_vanished_drones_and_goals_are_deleted():
    before = team_markers(['a', 'b'], {'a': (1, 1, 1), 'b': (5, 5, 1)}, {},
                          goals={'a': (1, 2, 1), 'b': (5, 6, 1)})
    after = team_markers(['a', 'b'], {'a': (1, 1, 1)}, {}, goals={'a': (1, 2, 1)})
    array = marker_array(after, Time(), previous=keys(before))
    deleted = sorted((m.ns, m.id) for m in array.markers if m.action == Marker.DELETE)
    assert deleted == [('drones', 1), ('goals', 1), ('names', 1)]


def test_health_rules():
    assert drone_health(None) == 'unknown' and drone_health(None, held=True) == 'unknown'
    assert drone_health(False, held=True) == 'lost'
    assert drone_health(True, held=True) == 'holding'
    assert drone_health(True) == 'ok'
    # a hold stops the plans up to its switch id, unless they had ended
    assert plan_held(3, 20.0, 3, 10.0, 15.0)
    assert not plan_held(3, 30.0, 3, 10.0, 15.0)        # after the plan ended
    assert not plan_held(3, 20.0, 4, 18.0, 15.0)        # a later switch flies
    assert not plan_held(None, None, 3, 10.0, 15.0) and not plan_held(3, 20.0, None, 0, 0)


@pytest.mark.parametrize(('kwargs', 'words'), [
    (dict(health={'a': 'fine'}), 'health of a must be one of'),
    (dict(radius=0.0), 'radius must be a positive'),
    (dict(half_height=[1.0]), 'half_height needs one value per drone'),
    (dict(positions={'a': (1, 2)}), 'position of a must be 3 coordinates'),
    (dict(goals={'b': (1, 2, 3, 4)}), 'goal of b must be 3 coordinates'),
    (dict(trajectories={'a': ([0, 1], [[0, 0, 0]], 3)}), 'control points'),
    (dict(room=(0, 1, 0, 1, 1, 0)), 'room z range'),
])
def test_bad_input_is_refused_with_a_reason(kwargs, words):
    arguments = dict(names=['a', 'b'], positions={})
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=words):
        team_markers(**arguments)


def test_duplicate_names_are_refused():
    with pytest.raises(ValueError, match='unique'):
        team_markers(['a', 'a'], {})


def test_a_cache_gives_the_same_arrays_and_reuses_unchanged_points():
    trajectory, other = curve((1.0, 2.0, 2.0)), curve((3.0, 2.0, 2.0))
    cache = {}
    states = [({'a': (1, 1, 2), 'b': (1.5, 1, 2)}, {'a': trajectory}),
              ({'a': (1, 1, 3), 'b': (5, 5, 2)}, {'a': trajectory}),     # moved, same path
              ({'a': (1, 1, 3), 'b': (5, 5, 2)}, {'a': other, 'b': trajectory})]
    previous_points = None
    for positions, paths in states:
        specs = team_markers(['a', 'b'], positions, {'a': 'ok'}, 0.75, 1.0,
                             {n: path_points(c, 0.2) for n, c in paths.items()}, room=Room())
        plain = marker_array(specs, Time(sec=1), cache=None)
        cached = marker_array(specs, Time(sec=1), cache=cache)
        assert cached == plain                                  # message equality, every field
        assert set(cache) == keys(specs)
        path = next(m for m in cached.markers if (m.ns, m.id) == ('paths', 0))
        if previous_points is not None:
            assert (path.points is previous_points) == (paths['a'] is trajectory)
        previous_points = path.points
    assert ('conflicts', 0) not in cache                        # gone with its marker


def test_sampled_paths_are_drawn_as_given():
    points = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.5]])
    specs = team_markers(['a'], {}, {}, trajectories={'a': points})
    np.testing.assert_array_equal(by_key(specs)[('paths', 0)].points, points)
    with pytest.raises(ValueError, match=r'the path of a must be \(k >= 2, 3\) points'):
        team_markers(['a'], {}, {}, trajectories={'a': points[:, :2]})
