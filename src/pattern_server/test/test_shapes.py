"""Static shapes: Lloyd/Voronoi goals inside (concave) polygons, placement, feasibility."""

import math

import numpy as np
import pytest
import shapely
from scipy.spatial import Voronoi

from formation_core import separation
from formation_core.model import Room
from pattern_server import shapes


def independent_centroids(vertices, points):
    """Centroids of the Voronoi cells clipped to the polygon, via scipy (not the module's path).

    Far-away mirror generators make every real cell bounded; each cell is intersected with the
    polygon by shapely.
    """
    polygon = shapely.Polygon(vertices)
    reach = 100.0 * float(np.ptp(vertices, axis=0).max())
    far = reach * np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, -1], [1, -1],
                            [-1, 1]], dtype=float)
    diagram = Voronoi(np.vstack([points, far]))
    centroids = []
    for k in range(len(points)):
        region = diagram.regions[diagram.point_region[k]]
        assert -1 not in region
        cell = shapely.Polygon(diagram.vertices[region]).intersection(polygon)
        centroids.append(cell.centroid.coords[0])
    return np.array(centroids)


@pytest.mark.parametrize('shape', shapes.BUILTIN_SHAPES)
@pytest.mark.parametrize('n', [3, 6, 17, 40])
def test_lloyd_goals_are_inside_and_centroidal(shape, n):
    vertices = shapes.outline(shape)
    result = shapes.lloyd(vertices, n)
    assert result.converged
    assert result.points.shape == (n, 2)
    polygon = shapely.Polygon(vertices)
    # strictly inside: contains() is false on the boundary
    assert np.all(shapely.contains_xy(polygon, result.points[:, 0], result.points[:, 1]))
    # every built-in shape, the concave pentagram and heart included, gives true centroids
    assert result.projected == 0
    centroids = independent_centroids(vertices, result.points)
    distance = np.hypot(*(centroids - result.points).T)
    assert np.max(distance) < result.tol * (1 + 1e-6)
    # distinct and spread: no two goals closer than a third of the mean spacing
    spacing = math.sqrt(polygon.area / n)
    gaps = np.hypot(*(result.points[:, None] - result.points[None]).transpose(2, 0, 1))
    assert np.min(gaps[np.triu_indices(n, 1)]) > spacing / 3


def test_lloyd_single_goal_is_the_area_centroid():
    result = shapes.lloyd(shapes.outline('octagon'), 1)
    np.testing.assert_allclose(result.points, [[0.0, 0.0]], atol=1e-9)


def test_a_concave_cell_centroid_outside_is_pulled_inside():
    # a thin U: the one cell of a single goal has its centroid in the gap between the arms
    u_shape = np.array([[0, 0], [5, 0], [5, 4], [4, 4], [4, 1], [1, 1], [1, 4], [0, 4]],
                       dtype=float)
    for n in (1, 2, 3, 7):
        result = shapes.lloyd(u_shape, n)
        polygon = shapely.Polygon(u_shape)
        assert np.all(shapely.contains_xy(polygon, *result.points.T)), n
    assert shapes.lloyd(u_shape, 1).projected == 1


def test_static_goals_for_the_paper_show_are_feasible():
    room = Room()
    for shape in shapes.BUILTIN_SHAPES:
        goals = shapes.static_goals(shape, 6, room=room)
        assert goals.shape == (6, 3)
        assert np.all(room.fits(goals, 0.75))
        assert separation.is_safe(goals, 0.75, 1.0)
        np.testing.assert_allclose(goals[:, 2], 3.0)


@pytest.mark.parametrize('yaw', [0.0, 0.7, -2.0])
@pytest.mark.parametrize('tilt', [0.0, 0.35, -0.5])
def test_goals_lie_on_the_tilted_plane(yaw, tilt):
    center = np.array([3.5, 8.0, 3.0])
    goals = shapes.static_goals('pentagram', 5, scale=1.0, center=center, yaw=yaw, tilt=tilt)
    normal = np.array([math.sin(yaw) * math.sin(tilt), -math.cos(yaw) * math.sin(tilt),
                       math.cos(tilt)])
    np.testing.assert_allclose((goals - center) @ normal, 0.0, atol=1e-9)
    # the same goals as the flat pattern, rigidly moved: pairwise 3-D distances kept
    flat = shapes.static_goals('pentagram', 5, scale=1.0, center=center)
    gaps = np.linalg.norm(goals[:, None] - goals[None], axis=-1)
    flat_gaps = np.linalg.norm(flat[:, None] - flat[None], axis=-1)
    np.testing.assert_allclose(gaps, flat_gaps, atol=1e-9)


def test_goals_are_deterministic():
    first = shapes.static_goals('heart', 9, scale=1.3)
    np.testing.assert_array_equal(first, shapes.static_goals('heart', 9, scale=1.3))


def test_user_polygon_is_centred_and_scaled():
    triangle = np.array([[0.0, 0.0], [9.0, 0.0], [0.0, 6.0]])
    goals = shapes.static_goals(triangle, 3, scale=1.0, center=(3.5, 8.0, 2.0))
    np.testing.assert_allclose(goals.mean(axis=0)[2], 2.0)
    placed = shapes.outline(triangle, 2.0)
    np.testing.assert_allclose(shapely.Polygon(placed).centroid.coords[0], [0.0, 0.0],
                               atol=1e-12)
    np.testing.assert_allclose(shapely.Polygon(placed).area, 4 * 27.0)
    # a closing vertex repeated at the end is the same polygon
    closed = np.vstack([triangle, triangle[:1]])
    np.testing.assert_array_equal(shapes.static_goals(closed, 3), shapes.static_goals(triangle, 3))


@pytest.mark.parametrize('vertices, words', [
    ([[0, 0], [4, 4], [4, 0], [0, 4]], 'self-intersecting'),
    ([[0, 0], [4, 0], [4, 4], [2, -1], [0, 4]], 'self-intersecting'),
    ([[0, 0], [4, 0]], 'at least 3'),
    ([[0, 0], [1, 1], [2, 2]], 'zero area'),
    ([[0, 0], [1, math.nan], [0, 1]], 'NaN'),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], 'shape (m, 2)'),
])
def test_bad_polygons_are_refused(vertices, words):
    with pytest.raises(ValueError, match=None) as error:
        shapes.static_goals(np.array(vertices, dtype=float), 3)
    assert words in str(error.value)


@pytest.mark.parametrize('kwargs, words', [
    ({'shape': 'hexagram'}, 'unknown shape'),
    ({'n': 0}, 'positive integer'),
    ({'scale': -1.0}, 'scale'),
    ({'scale': math.inf}, 'scale'),
    ({'center': (1.0, 2.0)}, 'center'),
    ({'tilt': math.nan}, 'tilt'),
    ({'radius': 0.0}, 'radius'),
    ({'colour': 'red'}, 'unknown option'),
])
def test_bad_arguments_are_refused(kwargs, words):
    arguments = {'shape': 'circle', 'n': 4, **kwargs}
    shape, n = arguments.pop('shape'), arguments.pop('n')
    with pytest.raises(ValueError) as error:
        shapes.static_goals(shape, n, **arguments)
    assert words in str(error.value)


def test_too_many_drones_reports_what_works():
    # (the tilted pentagram with 6 drones, refused before goals were spread apart after
    # Lloyd, now fits; a steeply tilted rectangle with 8 does not)
    room = Room()
    assert separation.is_safe(shapes.static_goals('pentagram', 6, tilt=0.6, room=room),
                              0.75, 1.0)
    with pytest.raises(shapes.InfeasiblePattern) as error:
        shapes.static_goals('rectangle', 8, tilt=1.3, room=room)
    found = error.value
    assert 'cannot host 8 drones' in str(found)
    assert found.max_n is not None and 1 <= found.max_n < 8
    assert f'at most {found.max_n}' in str(found)
    # both answers work
    fewer = shapes.static_goals('rectangle', found.max_n, tilt=1.3, room=room)
    assert separation.is_safe(fewer, 0.75, 1.0)
    # the room allows no larger scale; without it one is found
    assert found.min_scale is None and 'no scale fits 8 drones in this room' in str(found)
    with pytest.raises(shapes.InfeasiblePattern) as error:
        shapes.static_goals('rectangle', 8, tilt=1.3)
    found = error.value
    assert found.min_scale is not None and found.min_scale > 1.0
    larger = shapes.static_goals('rectangle', 8, scale=found.min_scale, tilt=1.3)
    assert separation.is_safe(larger, 0.75, 1.0)
    # and it is (close to) the smallest: 5 % less is not safe
    with pytest.raises(shapes.InfeasiblePattern):
        shapes.static_goals('rectangle', 8, scale=0.95 * found.min_scale, tilt=1.3)


def test_tilted_stacking_is_a_downwash_conflict():
    # steeply tilted, goals a row apart in the plane are almost stacked in plan view
    with pytest.raises(shapes.InfeasiblePattern) as error:
        shapes.static_goals('rectangle', 6, scale=1.0, tilt=1.5)
    flat = shapes.static_goals('rectangle', 6, scale=1.0)
    assert separation.is_safe(flat, 0.75, 1.0)
    tilted = shapes.place(shapes.lloyd(shapes.outline('rectangle'), 6).points,
                          (3.5, 8.0, 3.0), 0.0, 1.5)
    horizontal, vertical = separation.pair_distances(tilted)
    stacked = (horizontal < 1.5) & (vertical < 2.0)
    assert np.any(stacked)
    assert np.any(vertical[stacked] > 0.5)  # not side by side: one above the other
    assert error.value.min_scale is not None


def test_room_limits_are_reported():
    room = Room()
    with pytest.raises(shapes.InfeasiblePattern) as error:
        shapes.static_goals('circle', 6, scale=1.5, room=room)
    found = error.value
    assert 'outside the room' in str(found)
    assert found.max_scale is not None and found.max_scale < 1.5
    fits = shapes.static_goals('circle', 6, scale=0.999 * found.max_scale, room=room)
    assert np.all(room.fits(fits, 0.75))
    # without a room the same request is fine
    assert shapes.static_goals('circle', 6, scale=1.5).shape == (6, 3)


def test_no_scale_fits_a_crowd_in_the_room():
    with pytest.raises(shapes.InfeasiblePattern) as error:
        shapes.static_goals('heart', 40, room=Room())
    assert error.value.min_scale is None
    assert 'no scale fits 40 drones in this room' in str(error.value)


def test_min_safe_scale_is_a_threshold():
    points = shapes.lloyd(shapes.outline('octagon'), 10).points / shapes.BASE_RADIUS
    threshold = shapes.min_safe_scale(points, tilt=0.4)
    center = np.zeros(3)
    assert separation.is_safe(shapes.place(threshold * points, center, 0.0, 0.4), 0.75, 1.0)
    assert not separation.is_safe(shapes.place(0.995 * threshold * points, center, 0.0, 0.4),
                                  0.75, 1.0)


L_SHAPE = np.array([[0, 0], [6, 0], [6, 2], [2, 2], [2, 6], [0, 6]], dtype=float)


def test_concave_l_hosts_eight_flight_vehicles():
    # 20 m^2; a 1.5 m grid alone fits 10; plain Lloyd leaves a pair too close
    assert shapely.Polygon(L_SHAPE).area == pytest.approx(20.0)
    lloyd = shapes.place(shapes.lloyd(shapes.outline(L_SHAPE), 8).points, (3.5, 8.0, 3.0))
    assert not separation.is_safe(lloyd, 0.75, 1.0)
    goals = shapes.static_goals(L_SHAPE, 8, radius=0.75)
    assert goals.shape == (8, 3)
    assert separation.is_safe(goals, 0.75, 1.0)
    # inside the L (centred on the pattern centre)
    outline = shapely.Polygon(shapes.outline(L_SHAPE) + [3.5, 8.0])
    assert np.all(shapely.contains_xy(outline, goals[:, 0], goals[:, 1]))


def test_hosts_at_most_is_a_real_packing():
    with pytest.raises(shapes.InfeasiblePattern) as error:
        shapes.static_goals(L_SHAPE, 20, radius=0.75)
    found = error.value
    assert found.max_n is not None and 10 <= found.max_n < 20
    assert f'hosts at most {found.max_n}' in str(found)
    goals = shapes.static_goals(L_SHAPE, found.max_n, radius=0.75)
    assert separation.is_safe(goals, 0.75, 1.0)


@pytest.mark.parametrize('seed', range(12))
def test_spread_separates_random_points_inside_random_polygons(seed):
    """Property: from any start inside, the repulsion step gives points inside the polygon,
    pairwise at least the spacing apart, whenever a lattice holds that many."""
    rng = np.random.default_rng(seed)
    # a random star-shaped polygon (concave in general), 8-12 vertices, 2-4 m radius
    m = int(rng.integers(8, 13))
    angle = np.sort(rng.uniform(0.0, 2.0 * math.pi, m))
    vertices = np.column_stack([np.cos(angle), np.sin(angle)]) * rng.uniform(2.0, 4.0, (m, 1))
    polygon = shapely.Polygon(vertices)
    if not polygon.is_valid or polygon.area < 4.0:
        pytest.skip('degenerate draw')
    spacing = 1.5
    capacity = len(shapes.lattice_packing(vertices, spacing))
    packed = shapes.lattice_packing(vertices, spacing)
    if capacity >= 2:
        gaps = np.hypot(*(packed[:, None] - packed[None]).transpose(2, 0, 1))
        assert np.min(gaps[np.triu_indices(capacity, 1)]) >= spacing
    assert np.all(shapely.contains_xy(polygon, packed[:, 0], packed[:, 1]))
    n = max(2, int(0.8 * capacity))
    start = shapes.lloyd(vertices, n).points
    spread = shapes.spread(vertices, start, spacing)
    if spread is None:
        # the repulsion may give up; static_goals then falls back on the lattice
        return
    assert np.all(shapely.contains_xy(polygon, spread[:, 0], spread[:, 1]))
    gaps = np.hypot(*(spread[:, None] - spread[None]).transpose(2, 0, 1))
    assert np.min(gaps[np.triu_indices(n, 1)]) >= spacing
