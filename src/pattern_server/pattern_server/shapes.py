"""Static, shape-based formation patterns (paper Section 3.1).

n goals are spread uniformly inside a polygon with Lloyd's algorithm on the Voronoi
tessellation of the goals clipped to the polygon (a centroidal Voronoi tessellation, CVT). The
2-D pattern is then scaled, turned by a yaw about the vertical axis and tilted about the
pattern's x axis, so it becomes a (possibly tilted) plane of goals in the room, and checked for
the team: inside the room (:meth:`formation_core.model.Room.fits`) and mutually safe under the
cylinder rule (:mod:`formation_core.separation`).

Frames: the *pattern frame* is 2-D, (u, v) in metres, with the outline's area centroid at the
origin; the world frame is ENU, metres. A pattern point (u, v) goes to the world as

    p = center + Rz(yaw) @ (u, v cos(tilt), v sin(tilt))

No rclpy here (numpy, scipy, shapely only).
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
import shapely
import shapely.affinity

from formation_core import separation
from formation_core.model import HALF_HEIGHT, FLIGHT_RADIUS, Room
from formation_core.validate import finite_vector, number, positive

#: Outer radius of every built-in outline at scale 1, m: with it the six-drone show of the
#: paper (radius 0.75 m, 1.5 m horizontal safety distance) fits every built-in shape and the
#: 7 m wide room.
BASE_RADIUS = 3.5

#: Built-in shape names, in the order ListPatterns shows them.
BUILTIN_SHAPES = ('circle', 'rectangle', 'octagon', 'pentagram', 'heart')

#: Default Lloyd tolerance, as a fraction of the mean goal spacing sqrt(area / n).
RELATIVE_TOLERANCE = 1e-3

#: Number of vertices of the polygon that stands for the circle.
CIRCLE_VERTICES = 64

#: Largest number of repulsion steps of :func:`spread`.
SPREAD_STEPS = 600

#: How far :func:`spread` and :func:`lattice_packing` aim beyond the spacing asked for, as a
#: fraction of it (so that the cylinder rule, strict at the boundary, holds after rounding).
SPREAD_OVERSHOOT = 2e-3

#: Smallest ``cos(tilt)`` for which goals are spread by horizontal distance (a pattern tilted
#: nearer to vertical cannot be made safe in plan view along its v axis).
MIN_STRETCH = 0.05

_OPTIONS = ('tol', 'max_iter', 'search')


class InfeasiblePattern(ValueError):
    """A shape that cannot host the team as asked.

    Parameters
    ----------
    message : str
        Why the shape cannot host the team.
    n, scale, max_n, min_scale, max_scale
        Kept as the attributes of the same names.

    Attributes
    ----------
    n : int
        Drones asked for.
    scale : float
        Scale asked for.
    max_n : int or None
        Largest number of drones found that the shape hosts at ``scale`` (None: not searched or
        none).
    min_scale : float or None
        Smallest scale at which ``n`` drones are mutually safe and inside the room (None: no
        scale works, for example because the room is too small).
    max_scale : float or None
        Largest scale whose goals fit the room (None: no room check).
    """

    def __init__(self, message, n, scale, max_n=None, min_scale=None, max_scale=None):
        super().__init__(message)
        self.n = n
        self.scale = scale
        self.max_n = max_n
        self.min_scale = min_scale
        self.max_scale = max_scale


#: Where a pattern is placed by default: the centre of the default room, m.
ROOM_CENTER = tuple(float(c) for c in Room().center)


@dataclass(frozen=True)
class LloydResult:
    """Outcome of :func:`lloyd`.

    Attributes
    ----------
    points : numpy.ndarray, shape (n, 2)
        The goals, pattern frame, m. Each is within ``tol`` of the centroid of its clipped
        Voronoi cell (projected into the polygon where a concave cell's centroid falls outside).
    iterations : int
        Lloyd steps taken.
    residual : float
        Largest distance from a goal to its (projected) cell centroid, m.
    tol : float
        The tolerance used, m.
    converged : bool
        ``residual < tol``.
    projected : int
        Goals whose cell centroid fell outside the polygon in the last step.
    """

    points: np.ndarray
    iterations: int
    residual: float
    tol: float
    converged: bool
    projected: int


def _count(n):
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f'n must be a positive integer, got {n!r}')
    return int(n)


def _centred(vertices):
    polygon = shapely.Polygon(vertices)
    return vertices - np.asarray(polygon.centroid.coords[0])


def _unit_outline(name):
    """Built-in outline with its area centroid at the origin and outer radius 1."""
    if name == 'circle':
        angle = 2.0 * np.pi * np.arange(CIRCLE_VERTICES) / CIRCLE_VERTICES
        vertices = np.column_stack([np.cos(angle), np.sin(angle)])
    elif name == 'rectangle':
        # 3:2, long side along the pattern's u (x) axis
        vertices = np.array([[-1.5, -1.0], [1.5, -1.0], [1.5, 1.0], [-1.5, 1.0]])
    elif name == 'octagon':
        angle = np.pi / 8.0 + np.arange(8) * np.pi / 4.0
        vertices = np.column_stack([np.cos(angle), np.sin(angle)])
    elif name == 'pentagram':
        # the regular star {5/2}: outer points on the unit circle, one pointing to +v
        k = np.arange(10)
        inner = np.sin(np.pi / 10.0) / np.sin(7.0 * np.pi / 10.0)
        radius = np.where(k % 2 == 0, 1.0, inner)
        angle = np.pi / 2.0 + k * np.pi / 5.0
        vertices = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    elif name == 'heart':
        # the classic heart curve, tip towards -v
        t = 2.0 * np.pi * np.arange(120) / 120
        vertices = np.column_stack([
            16.0 * np.sin(t) ** 3,
            13.0 * np.cos(t) - 5.0 * np.cos(2 * t) - 2.0 * np.cos(3 * t) - np.cos(4 * t)])
    else:
        raise ValueError(f'unknown shape {name!r}; built-in shapes are '
                         f'{", ".join(BUILTIN_SHAPES)}, or pass an (m, 2) vertex array')
    vertices = _centred(vertices)
    return vertices / np.max(np.hypot(vertices[:, 0], vertices[:, 1]))


def check_polygon(vertices):
    """Validate a user polygon.

    Parameters
    ----------
    vertices : array_like, shape (m, 2)
        Vertices in order (either sense), m; a closing vertex equal to the first is dropped.

    Returns
    -------
    numpy.ndarray, shape (m, 2)
        The vertices as floats.

    Raises
    ------
    ValueError
        Fewer than 3 vertices, NaN or infinite coordinates, zero area, or a boundary that
        crosses or touches itself (the message names the crossing point).
    """
    vertices = np.asarray(vertices, dtype=float)
    if vertices.ndim != 2 or vertices.shape[1] != 2:
        raise ValueError(f'polygon vertices must have shape (m, 2), got {vertices.shape}')
    if not np.all(np.isfinite(vertices)):
        raise ValueError('polygon vertices contain NaN or infinite coordinates')
    if len(vertices) > 1 and np.array_equal(vertices[0], vertices[-1]):
        vertices = vertices[:-1]
    if len(vertices) < 3:
        raise ValueError(f'a polygon needs at least 3 vertices, got {len(vertices)}')
    spread = np.linalg.svd(vertices - vertices.mean(axis=0), compute_uv=False)
    if spread[-1] <= 1e-9 * max(spread[0], 1e-300):
        raise ValueError('polygon has zero area (its vertices are collinear)')
    if not shapely.LinearRing(vertices).is_simple:
        where = _self_crossing(vertices)
        raise ValueError('polygon is self-intersecting: its boundary crosses itself'
                         + (f' near ({where[0]:.3g}, {where[1]:.3g})' if where is not None
                            else '') + '; give the vertices in order around the outline')
    polygon = shapely.Polygon(vertices)
    if not polygon.is_valid:
        raise ValueError(f'polygon is not valid: {shapely.is_valid_reason(polygon)}')
    return vertices


def _self_crossing(vertices):
    """A point where two non-adjacent edges of the closed outline meet, or None."""
    m = len(vertices)
    edges = [shapely.LineString([vertices[k], vertices[(k + 1) % m]]) for k in range(m)]
    for a in range(m):
        for b in range(a + 1, m):
            if b == a + 1 or (a == 0 and b == m - 1):
                if edges[a].overlaps(edges[b]) or edges[a].equals(edges[b]):
                    return np.asarray(edges[a].intersection(edges[b]).centroid.coords[0])
                continue
            if edges[a].intersects(edges[b]):
                return np.asarray(edges[a].intersection(edges[b]).centroid.coords[0])
    return None


def outline(shape, scale=1.0):
    """The polygon of a pattern in the pattern frame.

    Parameters
    ----------
    shape : str or array_like, shape (m, 2)
        A name of :data:`BUILTIN_SHAPES` (outer radius ``BASE_RADIUS * scale``) or user vertices
        in metres (multiplied by ``scale``, checked by :func:`check_polygon`).
    scale : float
        Size multiplier, > 0.

    Returns
    -------
    numpy.ndarray, shape (m, 2)
        Vertices, m, with the area centroid at the origin.
    """
    scale = positive('scale', scale)
    if isinstance(shape, str):
        return _unit_outline(shape) * BASE_RADIUS * scale
    return _centred(check_polygon(shape)) * scale


def _hexagonal_start(polygon, n):
    """n points of a hexagonal lattice inside ``polygon``: a start close to the CVT."""
    minx, miny, maxx, maxy = polygon.bounds
    cx, cy = polygon.centroid.coords[0]
    spacing = math.sqrt(2.0 * polygon.area / (math.sqrt(3.0) * n))
    points = np.zeros((0, 2))
    for _ in range(200):
        row = spacing * math.sqrt(3.0) / 2.0
        rows = np.arange(math.floor((miny - cy) / row) - 1, math.ceil((maxy - cy) / row) + 2)
        cols = np.arange(math.floor((minx - cx) / spacing) - 2,
                         math.ceil((maxx - cx) / spacing) + 2)
        i, j = np.meshgrid(cols, rows)
        candidates = np.column_stack([(cx + spacing * (i + 0.5 * (j % 2))).ravel(),
                                      (cy + row * j).ravel()])
        points = candidates[shapely.contains_xy(polygon, candidates[:, 0], candidates[:, 1])]
        if len(points) >= n:
            break
        spacing *= 0.97
    if len(points) < n:  # a sliver no lattice fits: fall back to points on a dense grid
        grid = np.linspace(0.0, 1.0, 4 * n + 3)[1:-1]
        x, y = np.meshgrid(minx + grid * (maxx - minx), miny + grid * (maxy - miny))
        candidates = np.column_stack([x.ravel(), y.ravel()])
        points = candidates[shapely.contains_xy(polygon, candidates[:, 0], candidates[:, 1])]
        if len(points) < n:
            raise ValueError(f'the polygon is too thin to place {n} distinct points in it')
    # keep the n points farthest from the boundary, in lattice order
    depth = shapely.distance(polygon.exterior, shapely.points(points))
    keep = np.sort(np.argsort(-depth, kind='stable')[:n])
    return points[keep]


def clipped_cells(polygon, points):
    """Voronoi cells of ``points`` clipped to ``polygon``.

    Parameters
    ----------
    polygon : shapely.Polygon
        The region, pattern frame, m.
    points : numpy.ndarray, shape (n, 2)
        Distinct generators inside the region.

    Returns
    -------
    numpy.ndarray of shapely geometries, shape (n,)
        Cell i belongs to point i (Polygon, or MultiPolygon for a cell a concave region cuts).
    """
    if len(points) == 1:
        return np.array([polygon], dtype=object)
    cells = shapely.get_parts(shapely.voronoi_polygons(
        shapely.multipoints(points), extend_to=polygon, ordered=True))
    if len(cells) != len(points):
        raise ValueError('the Voronoi diagram lost generators (coincident points)')
    inside = shapely.contains(polygon, cells)
    cells[~inside] = shapely.intersection(cells[~inside], polygon)
    return cells


def lloyd(vertices, n, tol=None, max_iter=2000):
    """Spread n points uniformly in a polygon with Lloyd's algorithm (paper Section 3.1).

    Each step moves every point to the area centroid of its Voronoi cell clipped to the
    polygon (shapely/GEOS does the tessellation and the clipping); it stops when every point is
    within ``tol`` of its cell's centroid. In a concave polygon a clipped cell can have its
    centroid outside the polygon; that centroid is replaced by the nearest point strictly inside
    (the constrained CVT), so every point stays strictly inside. The start is a hexagonal
    lattice inside the polygon, which makes the result deterministic and the iteration short.

    Parameters
    ----------
    vertices : array_like, shape (m, 2)
        A simple polygon, m (see :func:`check_polygon`).
    n : int
        Number of points, >= 1.
    tol : float, optional
        Stop tolerance, m; default ``RELATIVE_TOLERANCE * sqrt(area / n)``.
    max_iter : int
        Largest number of Lloyd steps.

    Returns
    -------
    LloydResult
    """
    n = _count(n)
    polygon = shapely.Polygon(check_polygon(vertices))
    shapely.prepare(polygon)
    spacing = math.sqrt(polygon.area / n)
    tol = RELATIVE_TOLERANCE * spacing if tol is None else positive('tol', tol)
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f'max_iter must be a positive integer, got {max_iter!r}')
    inset = polygon.buffer(-1e-6 * spacing)
    if inset.geom_type != 'Polygon' or inset.is_empty:
        inset = polygon
    boundary = inset.exterior
    points = _hexagonal_start(polygon, n)
    residual = math.inf
    projected = 0
    iterations = 0
    for iterations in range(int(max_iter) + 1):
        cells = clipped_cells(polygon, points)
        centroids = shapely.get_coordinates(shapely.centroid(cells))
        outside = ~shapely.contains_xy(inset, centroids[:, 0], centroids[:, 1])
        projected = int(np.count_nonzero(outside))
        for k in np.flatnonzero(outside):
            nearest = boundary.interpolate(boundary.project(shapely.Point(centroids[k])))
            centroids[k] = nearest.coords[0]
        residual = float(np.max(np.hypot(*(centroids - points).T)))
        if residual < tol or iterations == max_iter:
            break
        points = centroids
    return LloydResult(points=points, iterations=iterations, residual=residual, tol=tol,
                       converged=residual < tol, projected=projected)


def _inside(polygon, spacing):
    """The polygon shrunk by a hair (points on it are strictly inside the outline)."""
    inset = polygon.buffer(-1e-6 * spacing)
    if inset.geom_type != 'Polygon' or inset.is_empty:
        inset = polygon
    shapely.prepare(inset)
    return inset


def _pull_inside(inset, points):
    """Points outside ``inset`` moved to the nearest point of its boundary (in place)."""
    outside = np.flatnonzero(~shapely.contains_xy(inset, points[:, 0], points[:, 1]))
    boundary = inset.exterior
    for k in outside:
        nearest = boundary.interpolate(boundary.project(shapely.Point(points[k])))
        points[k] = nearest.coords[0]
    return points


def _closest_pair(points, stretch):
    """Smallest distance ``sqrt(du^2 + (stretch dv)^2)`` between two of ``points``."""
    if len(points) < 2:
        return math.inf
    distance, _ = cKDTree(points * [1.0, stretch]).query(points * [1.0, stretch], k=2)
    return float(distance[:, 1].min())


def spread(vertices, points, spacing, stretch=1.0, max_steps=SPREAD_STEPS):
    """Push points apart inside a polygon until every pair is at least ``spacing`` apart.

    The repulsion (max-min-distance) step after Lloyd: every pair closer than ``spacing``
    (plus ``SPREAD_OVERSHOOT``) is pushed apart, half the shortfall each, and points pushed
    out of the polygon are put back on its boundary (just inside); repeated until no pair is
    too close or ``max_steps`` steps. Distances are ``sqrt(du^2 + (stretch dv)^2)``:
    with ``stretch = cos(tilt)`` they are the world horizontal distances of the tilted
    pattern (:func:`place`).

    Parameters
    ----------
    vertices : array_like, shape (m, 2)
        A simple polygon, pattern frame, m.
    points : array_like, shape (n, 2)
        Start points inside it (for example Lloyd's), m.
    spacing : float
        Distance every pair must keep, m.
    stretch : float
        Weight of the v axis in the distance, in ``(0, 1]``.
    max_steps : int
        Largest number of repulsion steps.

    Returns
    -------
    numpy.ndarray, shape (n, 2), or None
        The points, strictly inside the polygon and pairwise at least ``spacing`` apart; None
        when the repulsion did not get there.
    """
    polygon = shapely.Polygon(check_polygon(vertices))
    spacing = positive('spacing', spacing)
    stretch = positive('stretch', stretch)
    if stretch < MIN_STRETCH:
        return None
    inset = _inside(polygon, spacing)
    points = _pull_inside(inset, np.array(points, dtype=float).reshape(-1, 2))
    if len(points) < 2:
        return points
    metric = np.array([1.0, min(stretch, 1.0)])
    target = spacing * (1.0 + SPREAD_OVERSHOOT)
    rng = np.random.default_rng(0)
    for _ in range(int(max_steps)):
        warped = points * metric
        pairs = cKDTree(warped).query_pairs(target, output_type='ndarray')
        if len(pairs) == 0:
            break
        delta = warped[pairs[:, 1]] - warped[pairs[:, 0]]
        distance = np.hypot(delta[:, 0], delta[:, 1])
        coincident = distance < 1e-12 * spacing
        if np.any(coincident):
            angle = rng.uniform(0.0, 2.0 * math.pi, int(np.count_nonzero(coincident)))
            delta[coincident] = np.column_stack([np.cos(angle), np.sin(angle)])
            distance[coincident] = 1.0
        push = (0.5 * (target - np.where(coincident, 0.0, distance)) / distance)[:, None] \
            * delta
        moved = np.zeros_like(points)
        np.add.at(moved, pairs[:, 0], -push)
        np.add.at(moved, pairs[:, 1], push)
        points = _pull_inside(inset, points + moved / metric)
    if _closest_pair(points, metric[1]) < spacing:
        return None
    return points


def lattice_packing(vertices, spacing, stretch=1.0, n=None):
    """The most points of a lattice ``spacing`` apart that fit in a polygon.

    Hexagonal and square lattices, turned in steps of 7.5 degrees and shifted over a 5 x 5
    grid of offsets, are laid over the polygon (in the metric of :func:`spread`); the
    placement holding the most points strictly inside wins. This is a real packing: its
    points are pairwise at least ``spacing`` apart, so the polygon hosts at least that many.

    Parameters
    ----------
    vertices : array_like, shape (m, 2)
        A simple polygon, pattern frame, m.
    spacing : float
        Distance every pair must keep, m.
    stretch : float
        Weight of the v axis in the distance, in ``(0, 1]``.
    n : int, optional
        Points wanted: the n of the winning placement farthest from the boundary.

    Returns
    -------
    numpy.ndarray, shape (k, 2)
        All the points of the best placement (or the n deepest, when it holds at least n;
        an empty array when it holds fewer than n).
    """
    polygon = shapely.Polygon(check_polygon(vertices))
    spacing = positive('spacing', spacing)
    stretch = positive('stretch', stretch)
    if stretch < MIN_STRETCH:
        return np.zeros((0, 2))
    stretch = min(stretch, 1.0)
    warped = shapely.affinity.scale(polygon, 1.0, stretch, origin=(0.0, 0.0)) \
        if stretch != 1.0 else polygon
    inset = _inside(warped, spacing)
    pitch = spacing * (1.0 + SPREAD_OVERSHOOT)
    minx, miny, maxx, maxy = warped.bounds
    centre = np.array([0.5 * (minx + maxx), 0.5 * (miny + maxy)])
    reach = 0.5 * math.hypot(maxx - minx, maxy - miny) + 2.0 * pitch
    count = int(math.ceil(reach / pitch)) + 1
    best = np.zeros((0, 2))
    for rows in (math.sqrt(3.0) / 2.0, 1.0):        # hexagonal, square
        i, j = np.meshgrid(np.arange(-count, count + 1), np.arange(-count, count + 1))
        shift = 0.5 * (j % 2) if rows < 1.0 else 0.0
        base = np.column_stack([((i + shift) * pitch).ravel(), (j * rows * pitch).ravel()])
        for angle in np.radians(np.arange(0.0, 90.0 if rows == 1.0 else 60.0, 7.5)):
            c, s = math.cos(angle), math.sin(angle)
            turned = base @ np.array([[c, s], [-s, c]])
            for du in np.linspace(0.0, 1.0, 5, endpoint=False):
                for dv in np.linspace(0.0, 1.0, 5, endpoint=False):
                    grid = centre + turned + pitch * np.array([du, dv * rows]) @ \
                        np.array([[c, s], [-s, c]])
                    inside = grid[shapely.contains_xy(inset, grid[:, 0], grid[:, 1])]
                    if len(inside) > len(best):
                        best = inside
    points = best / [1.0, stretch]
    if n is None:
        return points
    if len(points) < n:
        return np.zeros((0, 2))
    depth = shapely.distance(polygon.exterior, shapely.points(points))
    return points[np.sort(np.argsort(-depth, kind='stable')[:n])]


def place(points, center=ROOM_CENTER, yaw=0.0, tilt=0.0):
    """Put pattern-frame points into the world.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Pattern frame (u, v), m.
    center : array_like, shape (3,)
        World position of the pattern origin, m.
    yaw : float
        Rotation about the vertical axis, rad (counter-clockwise seen from above).
    tilt : float
        Rotation of the pattern plane about its u (x) axis, rad: v goes up by ``sin(tilt)``.

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        ``center + Rz(yaw) @ (u, v cos(tilt), v sin(tilt))``, m.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    center = finite_vector('center', center, 3)
    yaw = number('yaw', yaw)
    tilt = number('tilt', tilt)
    u, v = points[:, 0], points[:, 1] * math.cos(tilt)
    z = points[:, 1] * math.sin(tilt)
    cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
    return center + np.column_stack([cos_yaw * u - sin_yaw * v, sin_yaw * u + cos_yaw * v, z])


def _bisect_scale(ok, low, high, grow):
    """Threshold of a monotone predicate of the scale: ``ok`` false at low, true at high."""
    for _ in range(60):
        if high / low - 1.0 < 1e-4:
            break
        middle = math.sqrt(low * high)
        if ok(middle) == grow:
            high = middle
        else:
            low = middle
    return high


def min_safe_scale(points, yaw=0.0, tilt=0.0, radius=FLIGHT_RADIUS, half_height=HALF_HEIGHT):
    """Smallest scale at which scaled pattern points are mutually safe (cylinder rule).

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Pattern-frame points at scale 1, m.
    yaw, tilt : float
        As in :func:`place`, rad.
    radius, half_height : float
        Vehicle cylinder, m.

    Returns
    -------
    float
        The scale, rounded up to 0.1 % (safe at the returned value; the rule is monotone in
        the scale: distances grow with it).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    origin = np.zeros(3)

    def safe(scale):
        return separation.is_safe(place(scale * points, origin, yaw, tilt), radius, half_height)

    if len(points) < 2:
        return 0.0
    high = 1.0
    while not safe(high):
        high *= 2.0
        if high > 1e9:
            raise ValueError('the points coincide: no scale separates them')
    low = high / 2.0
    while safe(low) and low > 1e-9:
        high, low = low, low / 2.0
    return _bisect_scale(safe, low, high, grow=True)


def max_room_scale(points, room, center=ROOM_CENTER, yaw=0.0, tilt=0.0,
                   radius=FLIGHT_RADIUS):
    """Largest scale whose placed points keep the vehicle inside the room (``Room.fits``).

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Pattern-frame points (u, v), m, at scale 1.
    room : formation_core.model.Room
        The room.
    center : array_like, shape (3,), optional
        World position of the pattern origin, m (default the room centre).
    yaw : float, optional
        Rotation about the vertical axis, rad.
    tilt : float, optional
        Tilt of the pattern plane about its u axis, rad.
    radius : float, optional
        Vehicle radius kept from the walls, m.

    Returns
    -------
    float or None
        The scale (rounded down to 0.1 %); ``None`` when even the centre does not fit.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)

    def fits(scale):
        return bool(np.all(room.fits(place(scale * points, center, yaw, tilt), radius)))

    if not fits(0.0):
        return None
    if np.allclose(points, 0.0):
        return math.inf
    low = 1.0
    while fits(low):
        low *= 2.0
        if low > 1e9:
            return math.inf
    high = low
    low = high / 2.0
    while not fits(low) and low > 1e-9:
        high, low = low, low / 2.0
    if not fits(low):
        return None
    # the feasible scales form an interval [0, s_max]: find s_max from below
    for _ in range(60):
        if high / low - 1.0 < 1e-4:
            break
        middle = math.sqrt(low * high)
        if fits(middle):
            low = middle
        else:
            high = middle
    return low


def _options(options):
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise ValueError(f'unknown option(s) {", ".join(unknown)}; options are '
                         f'{", ".join(_OPTIONS)}')
    tol = options.get('tol')
    max_iter = options.get('max_iter', 2000)
    search = bool(options.get('search', True))
    return tol, max_iter, search


def _pattern_points(shape_outline, n, tol, max_iter):
    result = lloyd(shape_outline, n, tol=tol, max_iter=max_iter)
    if not result.converged:
        raise ValueError(f'Lloyd did not converge in {result.iterations} steps (largest step '
                         f'{result.residual:.3g} m, tolerance {result.tol:.3g} m); raise '
                         'max_iter or tol')
    return result.points


def _spaced(unit, points, spacing, tilt):
    """Pattern points pairwise ``spacing`` apart in plan view: Lloyd's spread apart
    (:func:`spread`), else the deepest points of a lattice packing; None when neither."""
    stretch = abs(math.cos(tilt))
    spaced = spread(unit, points, spacing, stretch)
    if spaced is None:
        packed = lattice_packing(unit, spacing, stretch, len(points))
        spaced = packed if len(packed) == len(points) else None
    return spaced


def _describe(shape):
    return f'shape {shape!r}' if isinstance(shape, str) else 'the polygon'


def static_goals(shape, n, scale=1.0, center=ROOM_CENTER, yaw=0.0, tilt=0.0, radius=0.75,
                 half_height=1.0, room=None, **options):
    """Goals of a static, shape-based formation (paper Section 3.1).

    Parameters
    ----------
    shape : str or array_like, shape (m, 2)
        A name of :data:`BUILTIN_SHAPES` or the vertices of a simple polygon in metres (the
        pattern frame). Either way the outline's area centroid is put at ``center``.
    n : int
        Number of drones (goals), >= 1.
    scale : float
        Size multiplier, > 0: built-in outlines have outer radius ``BASE_RADIUS * scale`` m,
        user vertices are multiplied by it.
    center : array_like, shape (3,)
        World position of the pattern's area centroid, m (default: the default room's centre).
    yaw : float
        Rotation of the pattern about the vertical axis, rad.
    tilt : float
        Tilt of the pattern plane about its x axis, rad (the paper's tilted pentagram/heart).
    radius, half_height : float
        Vehicle cylinder of the separation rule, m.
    room : formation_core.model.Room, optional
        When given, every goal must satisfy ``room.fits(goal, radius)``; ``None`` skips it.
    **options
        ``tol`` (m, Lloyd tolerance, default 0.1 % of the spacing), ``max_iter`` (default
        2000), ``search`` (default True: on failure, search the largest n that fits).

    Returns
    -------
    numpy.ndarray, shape (n, 3)
        Goals, world frame (ENU), m, in the Lloyd order (assign them with
        :func:`pattern_server.assignment.assign`).

    Raises
    ------
    InfeasiblePattern
        The goals conflict under the cylinder rule or leave the room; the message and the
        attributes give the largest n found at this scale and the smallest scale that works.
    ValueError
        Unknown shape name, self-intersecting or degenerate polygon, bad numbers, unknown
        option.
    """
    n = _count(n)
    scale = positive('scale', scale)
    center = finite_vector('center', center, 3)
    yaw = number('yaw', yaw)
    tilt = number('tilt', tilt)
    radius = positive('radius', radius)
    half_height = positive('half_height', half_height)
    tol, max_iter, search = _options(options)
    unit = outline(shape, 1.0)
    # Lloyd commutes with scaling: compute at scale 1, scale the result
    unit_tol = None if tol is None else positive('tol', tol) / scale
    points = _pattern_points(unit, n, unit_tol, max_iter)
    goals = place(scale * points, center, yaw, tilt)
    safe = separation.is_safe(goals, radius, half_height)
    inside = True if room is None else bool(np.all(room.fits(goals, radius)))
    if safe and inside:
        return goals

    def arranged(candidate, at_scale):
        """Goals of ``candidate`` at ``at_scale`` that are safe and fit, or None."""
        placed = place(at_scale * candidate, center, yaw, tilt)
        if not separation.is_safe(placed, radius, half_height):
            spaced = _spaced(unit, candidate, 2.0 * radius / at_scale, tilt)
            if spaced is None:
                return None
            placed = place(at_scale * spaced, center, yaw, tilt)
            if not separation.is_safe(placed, radius, half_height):
                return None
        if room is not None and not np.all(room.fits(placed, radius)):
            return None
        return placed

    if not safe:
        # plain Lloyd leaves a pair too close: spread the points inside the polygon
        spread_goals = arranged(points, scale)
        if spread_goals is not None:
            return spread_goals

    def works(count, at_scale):
        candidate = points if count == n else _pattern_points(unit, count, unit_tol, max_iter)
        return arranged(candidate, at_scale) is not None

    min_scale = min_safe_scale(points, yaw, tilt, radius, half_height)
    max_scale = None if room is None else max_room_scale(points, room, center, yaw, tilt,
                                                         radius)
    if max_scale is not None and min_scale > max_scale:
        smallest = None
    else:
        smallest = math.ceil(min_scale * 1000.0 - 1e-6) / 1000.0
        if not works(n, smallest):
            smallest = None
    if smallest is not None:
        # spreading may host the team at a smaller scale than Lloyd's points need
        low = 0.5 * smallest
        for _ in range(8):
            middle = math.ceil(math.sqrt(low * smallest) * 1000.0 - 1e-6) / 1000.0
            if middle >= smallest:
                break
            if works(n, middle):
                smallest = middle
            else:
                low = middle
    if search:
        packed = len(lattice_packing(unit, 2.0 * radius / scale, abs(math.cos(tilt))))
        max_n = _largest_count(works, n, scale, min_scale, known=packed)
    else:
        max_n = None
    what = _describe(shape)
    cylinder = f'radius {radius:g} m, half-height {half_height:g} m'
    if not safe:
        closest = separation.min_horizontal_separation(goals, half_height)
        problem = (f'{what} at scale {scale:g} cannot host {n} drones ({cylinder}): the '
                   f'closest pair less than {2 * half_height:g} m apart vertically is '
                   f'{closest:.2f} m apart horizontally, {2 * radius:g} m needed')
    else:
        outside = np.flatnonzero(~room.fits(goals, radius))
        worst = goals[outside[0]]
        problem = (f'{what} at scale {scale:g} puts {len(outside)} of {n} goals outside the room '
                   f'(e.g. ({worst[0]:.2f}, {worst[1]:.2f}, {worst[2]:.2f}); x, y must stay '
                   f'{radius:g} m from the walls)')
    advice = []
    if max_n:
        advice.append(f'it hosts at most {max_n} drone{"s" if max_n > 1 else ""} at scale '
                      f'{scale:g} (the largest team a packing search placed)')
    elif search:
        advice.append(f'no number of drones fits at scale {scale:g}')
    if smallest is not None:
        if max_scale is None or math.isinf(max_scale):
            advice.append(f'{n} drones need scale {smallest:g} or more')
        else:
            advice.append(f'{n} drones fit at scales {smallest:g} to {_floor(max_scale):g}')
    elif max_scale is None:
        advice.append(f'no scale fits {n} drones in this room (the centre '
                      f'({center[0]:g}, {center[1]:g}, {center[2]:g}) is outside it)'
                      if room is not None else f'no scale separates {n} drones')
    else:
        advice.append(f'no scale fits {n} drones in this room (the room allows at most scale '
                      f'{_floor(max_scale):g}, safety needs {min_scale:.3f})')
    raise InfeasiblePattern(problem + '; ' + ', '.join(advice), n, scale, max_n=max_n or None,
                            min_scale=smallest, max_scale=max_scale)


def _floor(scale):
    """A scale rounded down to 0.001 (a displayed upper bound stays true)."""
    return math.floor(scale * 1000.0) / 1000.0


def _largest_count(works, n, scale, min_scale, runs=12, known=0):
    """Largest count below n found to work at ``scale``, with a bounded number of Lloyd runs.

    ``known`` is a count a lattice packing holds (:func:`lattice_packing`); it is verified
    first (with the room) and the search goes up from it. Otherwise the goal spacing shrinks
    as 1/sqrt(n), so the first probe is ``n (scale / min_scale)^2``; then bisection between a
    count that works and one that does not. Every count that "works" has goals that are
    safe and fit (Lloyd's, or spread apart, or a lattice): the answer is a real packing,
    not proven maximal.
    """
    if n <= 1:
        return 0
    low, high = 0, n  # works(low) (0: nothing to place), not works(high)
    known = min(n - 1, int(known))
    if known >= 1 and works(known, scale):
        low = known
    estimate = int(n * (scale / min_scale) ** 2) if min_scale > 0 else n - 1
    estimate = max(low + 1, min(n - 1, estimate))
    if estimate >= high:
        return low
    if works(estimate, scale):
        low = estimate
        if low + 1 < high and not works(low + 1, scale):
            return low
    else:
        high = estimate
    for _ in range(runs):
        if high - low <= 1:
            break
        middle = (low + high) // 2
        if works(middle, scale):
            low = middle
        else:
            high = middle
    return low
