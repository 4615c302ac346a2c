"""The cylinder separation rule of DESIGN.md, vectorized over pairs and times.

Each drone is a vertical cylinder of radius r and half-height h centred on its position. Two
drones i and j *conflict* when their horizontal distance is below ``r_i + r_j`` while their
vertical distance is below ``h_i + h_j``: side by side too close, or one in the other's
downwash. Positions are in metres, world frame (ENU, z up).

This module is the one implementation of that rule and of the pieces its evaluators share;
planners, checkers and the pattern server import it:

* the rule itself (:func:`in_conflict`, :func:`conflict_mask` at samples) and the record of a
  broken rule (:class:`Conflict`: a pair, its time, its horizontal and vertical distance);
* the one pair search (:func:`candidate_pairs`, a k-d tree over points, and
  :func:`box_pairs` over the bounding boxes of motion segments);
* the one root solver (:func:`quadratic_roots`, :func:`cubic_roots`) and the open intervals
  where a quadratic or a linear distance is below a threshold (:func:`quadratic_below`,
  :func:`linear_abs_below`), with which the continuous-time evaluators find when a pair
  crosses ``r_i + r_j`` or ``h_i + h_j``.

The continuous-time evaluators are ``orca_planner.checks`` (piecewise-linear paths, exact)
and ``spline_smoother.checks`` (B-splines, branch and bound on proven bounds); both return
:class:`Conflict` records from ``conflicts(...)`` and a float from
``min_horizontal_separation(...)``, like the sampled functions here.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class Conflict:
    """A pair of drones breaking the cylinder rule at one instant.

    Parameters
    ----------
    i : int
        First drone of the pair (index into the team), ``i < j``.
    j : int
        Second drone of the pair.
    t : float
        When, s.
    horizontal : float
        Horizontal distance of the pair at ``t``, m.
    vertical : float
        Vertical distance of the pair at ``t``, m.
    """

    i: int
    j: int
    t: float
    horizontal: float
    vertical: float

    @property
    def pair(self):
        """The pair ``(i, j)``."""
        return (self.i, self.j)


def pair_indices(n):
    """All unordered pairs ``i < j`` of ``n`` drones.

    Parameters
    ----------
    n : int
        Number of drones.

    Returns
    -------
    i, j : numpy.ndarray of int, shape (n * (n - 1) / 2,)
    """
    if int(n) != n or n < 0:
        raise ValueError(f'n must be a non-negative integer, got {n!r}')
    return np.triu_indices(int(n), k=1)


def candidate_pairs(points, reach, vertical_reach=None):
    """Pairs that may be within ``reach`` horizontally, found with a k-d tree.

    The one pair search of the project. Use it to avoid the O(n^2) pair list for large
    teams: pairs farther apart than the largest ``r_i + r_j`` cannot conflict.

    Parameters
    ----------
    points : array_like, shape (n, 2) or (n, 3)
        Positions, m.
    reach : float
        Horizontal search radius, m. Without ``vertical_reach`` the pairs are exactly those
        at most ``reach`` apart horizontally (only x and y are used).
    vertical_reach : float, optional
        Vertical search distance, m (needs ``points`` of shape (n, 3)). The pairs are then
        those with ``|dx|, |dy| <= reach`` and ``|dz| <= vertical_reach`` (a box, so a
        superset of the pairs within ``reach`` horizontally and ``vertical_reach``
        vertically).

    Returns
    -------
    i, j : numpy.ndarray of int, with ``i < j``, sorted
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ValueError(f'points must have shape (n, 2) or (n, 3), got {points.shape}')
    if vertical_reach is None:
        points = points[:, :2]
    elif points.shape[1] != 3:
        raise ValueError('a vertical reach needs points of shape (n, 3)')
    if not np.isfinite(points).all():
        raise ValueError('points contain NaN or infinite coordinates')
    return _query(points, float(reach), None if vertical_reach is None
                  else float(reach) / float(vertical_reach))


def _query(points, reach, z_scale):
    """The k-d tree query of :func:`candidate_pairs` on validated points."""
    n = len(points)
    if n < 2:
        empty = np.zeros(0, dtype=int)
        return empty, empty.copy()
    if z_scale is None:
        pairs = cKDTree(points).query_pairs(reach, output_type='ndarray')
    else:
        scaled = points.copy()
        scaled[:, 2] *= z_scale
        pairs = cKDTree(scaled).query_pairs(reach, p=np.inf, output_type='ndarray')
    if len(pairs) == 0:
        empty = np.zeros(0, dtype=int)
        return empty, empty.copy()
    # query_pairs gives i < j; sort by (i, j)
    code = pairs[:, 0].astype(np.int64) * n + pairs[:, 1]
    code.sort()
    return np.divmod(code, n)


def sample_pairs(positions, reach, vertical_reach):
    """:func:`candidate_pairs` with a vertical reach at every sample of a plan.

    Parameters
    ----------
    positions : array_like, shape (T, n, 3)
        Positions at T samples, m.
    reach : float
        Horizontal search radius, m.
    vertical_reach : float
        Vertical search distance, m.

    Returns
    -------
    list of (i, j)
        One pair of int arrays per sample, as :func:`candidate_pairs` returns them.
    """
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise ValueError(f'positions must have shape (T, n, 3), got {positions.shape}')
    if not np.isfinite(positions).all():
        raise ValueError('positions contain NaN or infinite coordinates')
    z_scale = float(reach) / float(vertical_reach)
    return [_query(points, float(reach), z_scale) for points in positions]


def box_pairs(low, high, reach, vertical_reach):
    """Pairs whose axis-aligned boxes may come within ``reach`` and ``vertical_reach``.

    The pair search over motion segments: each drone's box bounds where it is over a time
    window (for straight segments the box of their end points). One k-d tree query
    (:func:`candidate_pairs`) on the box centres, widened by the largest horizontal
    half-diagonal, then the exact vertical gap of the boxes.

    Parameters
    ----------
    low : array_like, shape (n, 3)
        Lower corners of the boxes, m.
    high : array_like, shape (n, 3)
        Upper corners of the boxes, m.
    reach : float
        Horizontal distance of interest, m: no pair left out comes within it.
    vertical_reach : float
        Vertical distance of interest, m: no pair left out comes closer than it vertically.

    Returns
    -------
    i, j : numpy.ndarray of int, with ``i < j``, sorted
    """
    low = np.asarray(low, dtype=float)
    high = np.asarray(high, dtype=float)
    centre, half = 0.5 * (low + high), 0.5 * (high - low)
    extent = np.hypot(half[:, 0], half[:, 1])
    widen = 2.0 * float(extent.max()) if len(extent) else 0.0
    i, j = candidate_pairs(centre, float(reach) + widen)
    near = np.abs(centre[i, 2] - centre[j, 2]) < float(vertical_reach) + half[i, 2] + half[j, 2]
    return i[near], j[near]


def pair_distances(positions, pairs=None):
    """Horizontal and vertical distances of drone pairs.

    Parameters
    ----------
    positions : array_like, shape (..., n, 3)
        Positions, m; leading axes (for example time) are kept.
    pairs : tuple of two int arrays, optional
        ``(i, j)`` pair indices; all pairs ``i < j`` when omitted.

    Returns
    -------
    horizontal, vertical : numpy.ndarray, shape (..., P)
        ``|p_i^H - p_j^H|`` and ``|z_i - z_j|`` per pair, m.
    """
    positions = np.asarray(positions, dtype=float)
    if positions.ndim < 2 or positions.shape[-1] != 3:
        raise ValueError(f'positions must have shape (..., n, 3), got {positions.shape}')
    i, j = pair_indices(positions.shape[-2]) if pairs is None else map(np.asarray, pairs)
    delta = positions[..., i, :] - positions[..., j, :]
    horizontal = np.hypot(delta[..., 0], delta[..., 1])
    vertical = np.abs(delta[..., 2])
    return horizontal, vertical


def in_conflict(horizontal, vertical, radius_sum, half_height_sum):
    """The cylinder rule: True where a pair is closer than allowed.

    Parameters
    ----------
    horizontal : array_like
        Horizontal distances, m.
    vertical : array_like
        Vertical distances, m.
    radius_sum : float or array_like
        ``r_i + r_j``, m (broadcast against the distances).
    half_height_sum : float or array_like
        ``h_i + h_j``, m.

    Returns
    -------
    numpy.ndarray of bool
        ``horizontal < radius_sum and vertical < half_height_sum``. A pair exactly at the
        boundary is safe.
    """
    horizontal = np.asarray(horizontal, dtype=float)
    vertical = np.asarray(vertical, dtype=float)
    return (horizontal < radius_sum) & (vertical < half_height_sum)


def conflict_depth(horizontal, vertical, radius_sum, half_height_sum):
    """How deep a pair is in conflict: larger deeper (an order, not the rule itself).

    ``min(a, b) + 1e-3 (a + b)`` with the relative penetrations
    ``a = (radius_sum - horizontal) / radius_sum`` and
    ``b = (half_height_sum - vertical) / half_height_sum`` (the small sum picks the closest
    approach where the smaller penetration is constant). The evaluators report a conflict at
    the instant where it is deepest; whether a pair conflicts is :func:`in_conflict`'s to
    say (near the boundary the small sum can make the depth positive outside).

    Parameters
    ----------
    horizontal : array_like
        Horizontal distances, m.
    vertical : array_like
        Vertical distances, m.
    radius_sum : float
        ``r_i + r_j``, m.
    half_height_sum : float
        ``h_i + h_j``, m.

    Returns
    -------
    numpy.ndarray or float
    """
    a = (radius_sum - horizontal) / radius_sum
    b = (half_height_sum - vertical) / half_height_sum
    return np.minimum(a, b) + 1e-3 * (a + b)


def quadratic_roots(a, b, c, rtol=1e-12):
    """Real roots of ``a u^2 + b u + c``, row-wise, numerically stable.

    The project's one quadratic solver (with :func:`cubic_roots`, which falls back on it).

    Parameters
    ----------
    a : array_like, shape (N,)
        Coefficients of ``u^2``.
    b : array_like, shape (N,)
        Coefficients of ``u``.
    c : array_like, shape (N,)
        Constant terms.
    rtol : float
        A row with ``|a| <= rtol * max(|a|, |b|, |c|)`` is solved as linear.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        The roots, NaN where there is none; a linear row has its one root in column 0, a
        quadratic row with a double root has it twice.
    """
    a, b, c = (np.asarray(x, dtype=float) for x in (a, b, c))
    roots = np.full(a.shape + (2,), np.nan)
    linear = _linear_rows(a, b, c, rtol)
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        lin = linear & (np.abs(b) > 0)
        roots[lin, 0] = -c[lin] / b[lin]
        disc = b * b - 4 * a * c
        ok = ~linear & (disc >= 0)
        r1, r2 = _stable_roots(a, b, c, np.where(ok, disc, 0.0))
        roots[ok, 0] = r1[ok]
        roots[ok, 1] = r2[ok]
    return roots


def _linear_rows(a, b, c, rtol):
    scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), np.abs(c))
    return np.abs(a) <= rtol * np.maximum(scale, 1e-300)


def _stable_roots(a, b, c, disc):
    """The two roots of ``a u^2 + b u + c`` from ``disc >= 0``, without cancellation."""
    qq = -0.5 * (b + np.copysign(np.sqrt(disc), b))
    r1 = np.where(qq != 0, qq / np.where(a != 0, a, 1.0), 0.0)
    r2 = np.where(qq != 0, c / np.where(qq != 0, qq, 1.0), 0.0)
    return r1, r2


def cubic_roots(c3, c2, c1, c0):
    """Real roots of ``c3 u^3 + c2 u^2 + c1 u + c0``, row-wise (companion eigenvalues).

    Parameters
    ----------
    c3 : array_like, shape (N,)
        Coefficients of ``u^3``; rows where it is negligible go to :func:`quadratic_roots`.
    c2 : array_like, shape (N,)
        Coefficients of ``u^2``.
    c1 : array_like, shape (N,)
        Coefficients of ``u``.
    c0 : array_like, shape (N,)
        Constant terms.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        The real roots, NaN where there is none.
    """
    c3, c2, c1, c0 = (np.asarray(x, dtype=float) for x in (c3, c2, c1, c0))
    n = len(c3)
    roots = np.full((n, 3), np.nan)
    scale = np.max(np.abs(np.stack([c3, c2, c1, c0])), axis=0)
    cubic = np.abs(c3) > 1e-9 * np.maximum(scale, 1e-300)
    if np.any(cubic):
        idx = np.flatnonzero(cubic)
        companion = np.zeros((len(idx), 3, 3))
        companion[:, 0, :] = -np.stack([c2[idx], c1[idx], c0[idx]], axis=1) / c3[idx, None]
        companion[:, 1, 0] = 1.0
        companion[:, 2, 1] = 1.0
        values = np.linalg.eigvals(companion)
        real = np.abs(values.imag) <= 1e-7 * np.maximum(1.0, np.abs(values.real))
        roots[idx] = np.where(real, values.real, np.nan)
    if np.any(~cubic):
        idx = np.flatnonzero(~cubic)
        roots[idx, :2] = quadratic_roots(c2[idx], c1[idx], c0[idx])
    return roots


def quadratic_below(a, b, c, limit):
    """Open interval of s in [0, 1] where ``a s^2 + b s + c < limit`` (``a >= 0``), row-wise.

    With ``a, b, c`` the squared horizontal distance of a pair moving linearly over an
    interval (s its fraction) and ``limit = (r_i + r_j)^2``: where the pair breaks the
    horizontal part of the rule. The roots are :func:`quadratic_roots`' (the same stable
    formula, without its NaN bookkeeping).

    Parameters
    ----------
    a : array_like, shape (N,)
        Coefficients of ``s^2``, >= 0.
    b : array_like, shape (N,)
        Coefficients of ``s``.
    c : array_like, shape (N,)
        Constant terms.
    limit : float
        The threshold.

    Returns
    -------
    lo, hi : numpy.ndarray, shape (N,)
        The interval, clipped to [0, 1]; ``lo >= hi`` where there is none.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    c = np.asarray(c, dtype=float) - limit
    linear = _linear_rows(a, b, c, 1e-15)
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        disc = b * b - 4.0 * a * c
        found = ~linear & (disc > 0.0)
        r1, r2 = _stable_roots(a, b, c, np.where(found, disc, 0.0))
        cross = -c / np.where(b != 0.0, b, 1.0)
    lo = np.where(found, np.minimum(r1, r2), np.inf)
    hi = np.where(found, np.maximum(r1, r2), -np.inf)
    # (nearly) constant relative horizontal motion: linear b s + c < 0
    lo = np.where(linear & (b > 0.0), -np.inf, lo)
    hi = np.where(linear & (b > 0.0), cross, hi)
    lo = np.where(linear & (b < 0.0), cross, lo)
    hi = np.where(linear & (b < 0.0), np.inf, hi)
    always = linear & (b == 0.0) & (c < 0.0)
    lo = np.where(always, -np.inf, lo)
    hi = np.where(always, np.inf, hi)
    return np.maximum(lo, 0.0), np.minimum(hi, 1.0)


def linear_abs_below(e, f, limit):
    """Open interval of s in [0, 1] where ``|e + f s| < limit``, row-wise.

    With ``e + f s`` the vertical offset of a pair moving linearly and
    ``limit = h_i + h_j``: where the pair breaks the vertical part of the rule.

    Parameters
    ----------
    e : array_like, shape (N,)
        Offsets at s = 0.
    f : array_like, shape (N,)
        Their change over the interval.
    limit : float
        The threshold, > 0.

    Returns
    -------
    lo, hi : numpy.ndarray, shape (N,)
        The interval, clipped to [0, 1]; ``lo >= hi`` where there is none.
    """
    e, f = np.asarray(e, dtype=float), np.asarray(f, dtype=float)
    with np.errstate(divide='ignore', invalid='ignore'):
        r1 = (-limit - e) / f
        r2 = (limit - e) / f
    moving = f != 0.0
    inside = np.abs(e) < limit
    lo = np.where(moving, np.minimum(r1, r2), np.where(inside, -np.inf, np.inf))
    hi = np.where(moving, np.maximum(r1, r2), np.where(inside, np.inf, -np.inf))
    return np.maximum(lo, 0.0), np.minimum(hi, 1.0)


def _pair_sums(values, name, n, i, j):
    values = np.asarray(values, dtype=float)
    if values.ndim == 0:
        if not np.isfinite(values) or values <= 0:
            raise ValueError(f'{name} must be positive and finite, got {values}')
        return 2.0 * float(values)
    if values.shape != (n,):
        raise ValueError(f'{name} must be a scalar or have shape ({n},), got {values.shape}')
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise ValueError(f'{name} must be positive and finite for every drone')
    return values[i] + values[j]


def conflict_mask(positions, radius, half_height, pairs=None):
    """Evaluate the cylinder rule for drone pairs at every leading index (time), at samples.

    Between samples nothing is claimed: the continuous-time evaluators are
    ``orca_planner.checks.conflicts`` and ``spline_smoother.checks.conflicts``.

    Parameters
    ----------
    positions : array_like, shape (..., n, 3)
        Positions, m.
    radius : float or array_like of shape (n,)
        Cylinder radius of every drone, m.
    half_height : float or array_like of shape (n,)
        Cylinder half-height of every drone, m.
    pairs : tuple of two int arrays, optional
        Pairs to test; all pairs when omitted.

    Returns
    -------
    conflict : numpy.ndarray of bool, shape (..., P)
    i, j : numpy.ndarray of int, shape (P,)
        The pair each column refers to.
    """
    positions = np.asarray(positions, dtype=float)
    if positions.ndim < 2 or positions.shape[-1] != 3:
        raise ValueError(f'positions must have shape (..., n, 3), got {positions.shape}')
    n = positions.shape[-2]
    i, j = pair_indices(n) if pairs is None else (np.asarray(pairs[0]), np.asarray(pairs[1]))
    horizontal, vertical = pair_distances(positions, (i, j))
    conflict = in_conflict(horizontal, vertical, _pair_sums(radius, 'radius', n, i, j),
                           _pair_sums(half_height, 'half_height', n, i, j))
    return conflict, i, j


def min_horizontal_separation(positions, half_height, pairs=None):
    """Smallest horizontal distance among pairs that overlap vertically.

    Parameters
    ----------
    positions : array_like, shape (..., n, 3)
        Positions, m.
    half_height : float or array_like of shape (n,)
        Cylinder half-heights, m. Pairs with vertical distance at least ``h_i + h_j`` are
        ignored: they cannot conflict however close they are in plan view.
    pairs : tuple of two int arrays, optional
        Pairs to examine; all pairs when omitted.

    Returns
    -------
    float
        The minimum, m; ``inf`` when no pair ever overlaps vertically.
    """
    positions = np.asarray(positions, dtype=float)
    n = positions.shape[-2]
    i, j = pair_indices(n) if pairs is None else (np.asarray(pairs[0]), np.asarray(pairs[1]))
    if len(i) == 0:
        return float('inf')
    horizontal, vertical = pair_distances(positions, (i, j))
    overlapping = vertical < _pair_sums(half_height, 'half_height', n, i, j)
    if not np.any(overlapping):
        return float('inf')
    return float(np.min(horizontal[overlapping]))


def is_safe(points, radius, half_height):
    """True when no pair of one configuration conflicts; uses a k-d tree for large n.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Positions, m.
    radius : float or array_like of shape (n,)
        Cylinder radius of every drone, m.
    half_height : float or array_like of shape (n,)
        Cylinder half-height of every drone, m.

    Returns
    -------
    bool
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must have shape (n, 3), got {points.shape}')
    reach = 2.0 * float(np.max(radius))
    pairs = candidate_pairs(points, reach)
    conflict, _, _ = conflict_mask(points, radius, half_height, pairs)
    return not bool(np.any(conflict))


def close_starts(points, radius, half_height, start_radius):
    """Pairs of a start configuration inside the planning distance but outside the physical.

    The start rule of a formation switch (issue 13, as ``start_radius`` is for the walls): a
    pair closer than ``2 radius`` horizontally while closer than ``2 half_height`` vertically
    breaks the planning rule, but when it is at least ``2 start_radius`` apart horizontally
    (the vehicles' physical cylinders do not touch) it may start there. Such a pair must then
    never come closer horizontally than it started (:func:`start_allowance`) while it overlaps
    vertically, until it is clear of the planning distance; from then on the normal rule
    holds. Every planner and checker takes the pairs from here.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Start positions, m.
    radius : float
        Planning cylinder radius, m.
    half_height : float
        Planning cylinder half-height, m.
    start_radius : float
        Physical radius, m (at most ``radius``).

    Returns
    -------
    i, j : numpy.ndarray of int
        The pairs, ``i < j``, sorted.
    horizontal : numpy.ndarray
        Their horizontal distance at the start, m.
    """
    points = np.asarray(points, dtype=float)
    i, j = candidate_pairs(points, 2.0 * float(radius))
    horizontal, vertical = pair_distances(points, (i, j))
    close = (in_conflict(horizontal, vertical, 2.0 * float(radius), 2.0 * float(half_height))
             & (horizontal >= 2.0 * float(start_radius)))
    return i[close], j[close], horizontal[close]


#: How much closer than it started a close pair (:func:`close_starts`) may come, m (rounding).
START_TOLERANCE = 1e-9


def start_allowance(start_horizontal, slack=0.0):
    """The horizontal distance a close start pair must keep until it is clear, m.

    Its start distance, less ``slack`` (a checker's tolerance) and :data:`START_TOLERANCE`.

    Parameters
    ----------
    start_horizontal : array_like
        Horizontal distance of the pair at the start, m.
    slack : float
        The checker's tolerance, m.

    Returns
    -------
    numpy.ndarray
        m.
    """
    return np.asarray(start_horizontal, dtype=float) - float(slack) - START_TOLERANCE
