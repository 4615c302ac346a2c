"""The cylinder separation rule of DESIGN.md, vectorized over pairs and times.

Each drone is a vertical cylinder of radius r and half-height h centred on its position. Two
drones i and j *conflict* when their horizontal distance is below ``r_i + r_j`` while their
vertical distance is below ``h_i + h_j``: side by side too close, or one in the other's
downwash. Positions are in metres, world frame (ENU, z up).

This module is the one implementation of that rule; planners, checkers and the pattern server
import it.
"""

import numpy as np
from scipy.spatial import cKDTree


def pair_indices(n):
    """All unordered pairs ``i < j`` of ``n`` drones.

    Returns
    -------
    i, j : numpy.ndarray of int, shape (n * (n - 1) / 2,)
    """
    if int(n) != n or n < 0:
        raise ValueError(f'n must be a non-negative integer, got {n!r}')
    return np.triu_indices(int(n), k=1)


def candidate_pairs(points, reach):
    """Pairs whose horizontal distance is at most ``reach``, found with a k-d tree.

    Use it to avoid the O(n^2) pair list for large teams: pairs farther apart than the largest
    ``r_i + r_j`` cannot conflict.

    Parameters
    ----------
    points : array_like, shape (n, 2) or (n, 3)
        Positions, m; only x and y are used.
    reach : float
        Horizontal search radius, m.

    Returns
    -------
    i, j : numpy.ndarray of int, with ``i < j``, sorted
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ValueError(f'points must have shape (n, 2) or (n, 3), got {points.shape}')
    if not np.all(np.isfinite(points[:, :2])):
        raise ValueError('points contain NaN or infinite coordinates')
    if len(points) < 2:
        empty = np.zeros(0, dtype=int)
        return empty, empty.copy()
    pairs = cKDTree(points[:, :2]).query_pairs(float(reach), output_type='ndarray')
    if len(pairs) == 0:
        empty = np.zeros(0, dtype=int)
        return empty, empty.copy()
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return pairs[:, 0], pairs[:, 1]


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
    horizontal, vertical : array_like
        Horizontal and vertical distances, m.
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


def conflicts(positions, radius, half_height, pairs=None):
    """Evaluate the cylinder rule for drone pairs at every leading index (time).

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
    """True when no pair of one configuration (n, 3) conflicts; uses a k-d tree for large n."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must have shape (n, 3), got {points.shape}')
    reach = 2.0 * float(np.max(radius))
    pairs = candidate_pairs(points, reach)
    conflict, _, _ = conflicts(points, radius, half_height, pairs)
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
    radius, half_height : float
        Planning cylinder, m.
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
    """
    return np.asarray(start_horizontal, dtype=float) - float(slack) - START_TOLERANCE
