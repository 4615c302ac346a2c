"""Continuous-time conflict checks of sampled plans, and checks of start and goal sets.

A plan is a list of times and the positions of every drone at those times; between samples a
drone moves on the straight segment at constant velocity (the nominal path of Eq. 9, and
exactly the motion the ORCA planner simulated). Over one interval the relative motion of two
drones is then linear in t, so their squared horizontal distance is a quadratic and their
vertical distance the absolute value of a linear function: the times at which the cylinder
rule of :mod:`formation_core.separation` is broken are found exactly by solving those, not by
sampling.

Units: metres, seconds; world frame (ENU, z up).
"""

import math

import numpy as np

from formation_core import separation
from formation_core.validate import positive

#: Intervals examined together for one k-d tree query in :func:`conflicts`.
_CHUNK = 8
#: Rows (pair x interval) evaluated at once.
_BLOCK = 200_000
#: Golden-section iterations to locate the deepest point of a conflict (relative error 1e-13).
_SEARCH_ITERATIONS = 64


def check_plan_arrays(times, positions):
    """Validate a sampled plan and return it as float arrays.

    Parameters
    ----------
    times : array_like, shape (T,)
        Sample times, s, strictly increasing.
    positions : array_like, shape (T, n, 3)
        Positions of the n drones at those times, m.

    Returns
    -------
    times, positions : numpy.ndarray
    """
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if times.ndim != 1 or len(times) == 0:
        raise ValueError(f'times must be a non-empty 1-D array, got shape {times.shape}')
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise ValueError(f'positions must have shape (T, n, 3), got {positions.shape}')
    if positions.shape[0] != len(times):
        raise ValueError(f'positions has {positions.shape[0]} samples but times has '
                         f'{len(times)}')
    if not np.all(np.isfinite(times)) or not np.all(np.isfinite(positions)):
        raise ValueError('times and positions must be finite (no NaN or infinity)')
    if np.any(np.diff(times) <= 0.0):
        raise ValueError('times must be strictly increasing')
    return times, positions


def _deepest(d0, dd, lo, hi, r_sum, h_sum):
    """Where in ``[lo, hi]`` the pair is deepest in conflict, vectorized.

    The depth is :func:`formation_core.separation.conflict_depth`. It is concave in s, the
    distances being norms of affine functions of s, so a golden-section search finds its
    maximum, which lies inside the conflict (both penetrations positive).
    """
    golden = 0.5 * (math.sqrt(5.0) - 1.0)

    def depth(s):
        d = d0 + dd * s[:, None]
        return separation.conflict_depth(np.hypot(d[:, 0], d[:, 1]), np.abs(d[:, 2]), r_sum,
                                         h_sum)

    a, b = lo.copy(), hi.copy()
    x1, x2 = b - golden * (b - a), a + golden * (b - a)
    f1, f2 = depth(x1), depth(x2)
    for _ in range(_SEARCH_ITERATIONS):
        left = f1 >= f2
        a = np.where(left, a, x1)
        b = np.where(left, x2, b)
        new_x1 = np.where(left, b - golden * (b - a), x2)
        new_x2 = np.where(left, x1, a + golden * (b - a))
        probe = depth(np.where(left, new_x1, new_x2))
        f1, f2 = np.where(left, probe, f2), np.where(left, f1, probe)
        x1, x2 = new_x1, new_x2
    return 0.5 * (a + b)


def conflicts(times, positions, radius, half_height, start_radius=None):
    """Every pair and time at which a sampled plan breaks the cylinder rule.

    Between samples each drone moves on a straight line at constant velocity, so the check is
    exact over continuous time: in each interval the open set of times where the horizontal
    distance is below ``2 * radius`` (a quadratic inequality) and the vertical distance below
    ``2 * half_height`` (a linear one) is solved for, and the times found are confirmed with
    :func:`formation_core.separation.in_conflict`. A conflict that runs across samples is
    reported once.

    Parameters
    ----------
    times : array_like, shape (T,)
        Sample times, s, strictly increasing.
    positions : array_like, shape (T, n, 3)
        Positions, m, world frame.
    radius : float
        Cylinder radius r of every drone, m.
    half_height : float
        Cylinder half-height h of every drone, m.
    start_radius : float, optional
        Physical radius, m (at most ``radius``; default: no close starts). A pair that starts
        inside the planning distance but at least ``2 start_radius`` apart horizontally
        (:func:`formation_core.separation.close_starts`) is held to its start distance
        instead (:func:`formation_core.separation.start_allowance`) until it first clears the
        planning distance, to the normal rule afterwards; one that never clears conflicts at
        the end of the plan.

    Returns
    -------
    list of formation_core.separation.Conflict
        One per pair and continuous conflict, with ``i < j``, at the time ``t`` (s) where that
        conflict is deepest (:func:`formation_core.separation.conflict_depth`: the smaller of
        the relative penetrations ``(2 r - d_h) / 2 r`` and ``(2 h - d_v) / 2 h`` largest),
        with the distances (m) at that time; sorted by time. Empty means the plan is safe.
    """
    times, positions = check_plan_arrays(times, positions)
    r_sum = 2.0 * positive('radius', radius)
    h_sum = 2.0 * positive('half_height', half_height)
    count, n = positions.shape[:2]
    if n < 2:
        return []
    if count == 1:
        return point_conflicts(positions[0], radius, half_height, float(times[0]))
    found = []
    for start in range(0, count - 1, _CHUNK):
        stop = min(start + _CHUNK, count - 1)
        found.extend(_chunk_conflicts(positions, start, stop, r_sum, h_sum))
    episodes = _merge(found, times, positions, r_sum, h_sum)
    if start_radius is None:
        return _listed(episodes)
    return _listed(_start_rule(episodes, times, positions, radius, half_height,
                               min(positive('start_radius', start_radius), radius)))


def _listed(episodes):
    episodes = sorted(episodes, key=lambda e: (e['t'], e['pair']))
    return [separation.Conflict(e['pair'][0], e['pair'][1], float(e['t']), e['dh'], e['dv'])
            for e in episodes]


def _start_rule(episodes, times, positions, radius, half_height, start_radius):
    """The conflict episodes under the start rule of close start pairs (see conflicts)."""
    ci, cj, start_h = separation.close_starts(positions[0], radius, half_height, start_radius)
    close = {(a, b): d for a, b, d in zip(ci.tolist(), cj.tolist(), start_h.tolist())}
    if not close:
        return episodes
    kept = []
    for episode in episodes:
        pair = episode['pair']
        if pair not in close or not episode['from_start']:
            kept.append(episode)
            continue
        if episode['open_end'] and episode['k_end'] == len(times) - 2:
            # never clear of the planning distance: a conflict at the end
            dh, dv = separation.pair_distances(positions[-1], ([pair[0]], [pair[1]]))
            kept.append(dict(pair=pair, t=float(times[-1]), dh=float(dh[0]), dv=float(dv[0])))
            continue
        # until it clears (within interval k_end, after which the normal rule is checked by
        # the other episodes), the pair keeps its start distance: whole intervals 0 .. k_end
        # are checked, the rule held there being weaker than the normal one
        last = episode['k_end'] + 2
        allowed = float(separation.start_allowance(close[pair]))
        for found in conflicts(times[:last], positions[:last, list(pair)], 0.5 * allowed,
                               half_height):
            kept.append(dict(pair=pair, t=found.t, dh=found.horizontal, dv=found.vertical))
    return kept


def _chunk_pairs(positions, start, stop, reach_h, reach_v):
    """Pairs that may come within ``reach_h`` horizontally and ``reach_v`` vertically.

    Over the intervals ``start .. stop - 1``, found with one query of
    :func:`formation_core.separation.box_pairs` on the drones' bounding boxes over those
    intervals. Yields blocks ``(i, j, k, d0, dd)`` of at
    most about ``_BLOCK`` rows (memory stays bounded when drones move far between samples):
    pair, interval, relative position ``p_j - p_i`` at its start and its change over it.
    """
    window = positions[start:stop + 1]
    i, j = separation.box_pairs(window.min(axis=0), window.max(axis=0), reach_h, reach_v)
    step = max(1, _BLOCK // (stop - start))
    for first in range(0, len(i), step):
        bi, bj = i[first:first + step], j[first:first + step]
        k = np.repeat(np.arange(start, stop), len(bi))
        bi, bj = np.tile(bi, stop - start), np.tile(bj, stop - start)
        d0 = positions[k, bj] - positions[k, bi]
        dd = positions[k + 1, bj] - positions[k + 1, bi] - d0
        yield bi, bj, k, d0, dd


def _chunk_conflicts(positions, start, stop, r_sum, h_sum):
    """Conflicts in intervals ``start .. stop - 1``: (i, j, k, s_lo, s_hi, s_worst)."""
    found = []
    for block in _chunk_pairs(positions, start, stop, r_sum, h_sum):
        found.extend(_block_conflicts(*block, r_sum, h_sum))
    return found


def _block_conflicts(i, j, k, d0, dd, r_sum, h_sum):
    a = dd[:, 0] ** 2 + dd[:, 1] ** 2
    b = 2.0 * (d0[:, 0] * dd[:, 0] + d0[:, 1] * dd[:, 1])
    c = d0[:, 0] ** 2 + d0[:, 1] ** 2
    lo_h, hi_h = separation.quadratic_below(a, b, c, r_sum * r_sum)
    lo_v, hi_v = separation.linear_abs_below(d0[:, 2], dd[:, 2], h_sum)
    lo, hi = np.maximum(lo_h, lo_v), np.minimum(hi_h, hi_v)
    hit = lo < hi
    if not np.any(hit):
        return []
    i, j, k, d0, dd, lo, hi = i[hit], j[hit], k[hit], d0[hit], dd[hit], lo[hit], hi[hit]
    worst = _deepest(d0, dd, lo, hi, r_sum, h_sum)
    return list(zip(i.tolist(), j.tolist(), k.tolist(), lo.tolist(), hi.tolist(),
                    worst.tolist()))


def _merge(found, times, positions, r_sum, h_sum):
    """One episode (dict) per pair and continuous conflict, confirmed with the separation
    rule."""
    found.sort(key=lambda item: (item[0], item[1], item[2]))
    episodes = []
    for i, j, k, lo, hi, worst in found:
        t = times[k] + worst * (times[k + 1] - times[k])
        point = positions[k] + worst * (positions[k + 1] - positions[k])
        dh, dv = separation.pair_distances(point, ([i], [j]))
        dh, dv = float(dh[0]), float(dv[0])
        depth = separation.conflict_depth(dh, dv, r_sum, h_sum)
        last = episodes[-1] if episodes else None
        if last is not None and last['pair'] == (i, j) and last['k_end'] == k - 1 \
                and last['open_end'] and lo <= 0.0:
            # the conflict runs on across the sample: keep the deeper point
            if depth > last['depth']:
                last.update(t=t, dh=dh, dv=dv, depth=depth)
            last.update(k_end=k, open_end=hi >= 1.0)
            continue
        episodes.append(dict(pair=(i, j), k_end=k, open_end=hi >= 1.0, t=t, dh=dh, dv=dv,
                             depth=depth, from_start=k == 0 and lo <= 0.0))
    return [e for e in episodes if bool(separation.in_conflict(e['dh'], e['dv'], r_sum, h_sum))]


def point_conflicts(points, radius, half_height, t=0.0):
    """Pairs of one configuration that break the cylinder rule (k-d tree, O(n log n)).

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Positions, m.
    radius : float
        Cylinder radius of every drone, m.
    half_height : float
        Cylinder half-height of every drone, m.
    t : float
        The time of the configuration, s (copied into the records).

    Returns
    -------
    list of formation_core.separation.Conflict
        With ``i < j``, sorted by pair.
    """
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must have shape (n, 3), got {points.shape}')
    r = positive('radius', radius)
    positive('half_height', half_height)
    pairs = separation.candidate_pairs(points, 2.0 * r)
    conflict, i, j = separation.conflict_mask(points, radius, half_height, pairs)
    dh, dv = separation.pair_distances(points, (i[conflict], j[conflict]))
    return [separation.Conflict(a, b, float(t), h, v) for a, b, h, v in
            zip(i[conflict].tolist(), j[conflict].tolist(), dh.tolist(), dv.tolist())]


def min_horizontal_separation(times, positions, half_height, reach=math.inf):
    """Smallest horizontal distance, over continuous time, of vertically overlapping pairs.

    Exact for piecewise-linear motion, like :func:`conflicts`: in every interval the
    horizontal distance is minimised over the times at which the pair overlaps vertically
    (``|z_i - z_j| < 2 * half_height``). Only pairs that come within ``reach`` are examined
    (k-d tree), so the answer is exact when it is at most ``reach``. The sampled
    counterpart is :func:`formation_core.separation.min_horizontal_separation`; use
    :func:`closest_approach` for the pair and the time.

    Parameters
    ----------
    times : array_like, shape (T,)
        Sample times, s.
    positions : array_like, shape (T, n, 3)
        Positions, m.
    half_height : float
        Cylinder half-height h of every drone, m.
    reach : float
        Horizontal distance beyond which pairs are not examined, m (default: all pairs).

    Returns
    -------
    float
        m; ``inf`` when no vertically overlapping pair comes within ``reach``.
    """
    found = closest_approach(times, positions, half_height, reach)
    return math.inf if found is None else found.horizontal


def closest_approach(times, positions, half_height, reach=math.inf):
    """Where :func:`min_horizontal_separation` is attained: the pair, the time, the distances.

    Parameters
    ----------
    times : array_like, shape (T,)
        Sample times, s.
    positions : array_like, shape (T, n, 3)
        Positions, m.
    half_height : float
        Cylinder half-height h of every drone, m.
    reach : float
        Horizontal distance beyond which pairs are not examined, m (default: all pairs).

    Returns
    -------
    formation_core.separation.Conflict or None
        The closest vertically overlapping pair at that instant (a record of the same form
        as a conflict, whether or not it breaks the rule), None when no vertically
        overlapping pair comes within ``reach``.
    """
    times, positions = check_plan_arrays(times, positions)
    h_sum = 2.0 * positive('half_height', half_height)
    if reach == math.inf:
        # every pair: no two drones are farther apart than the plan's horizontal extent
        reach = float(np.hypot(*np.ptp(positions[..., :2].reshape(-1, 2), axis=0))) + 1.0
    reach = positive('reach', reach)
    best = (math.inf, -1, -1, math.nan, math.nan)
    if positions.shape[1] < 2:
        return None
    if len(times) == 1:
        times = np.array([times[0], times[0] + 1.0])
        positions = np.concatenate([positions, positions])
    for start in range(0, len(times) - 1, _CHUNK):
        stop = min(start + _CHUNK, len(times) - 1)
        for i, j, k, d0, dd in _chunk_pairs(positions, start, stop, reach, h_sum):
            lo, hi = separation.linear_abs_below(d0[:, 2], dd[:, 2], h_sum)
            a = dd[:, 0] ** 2 + dd[:, 1] ** 2
            b = 2.0 * (d0[:, 0] * dd[:, 0] + d0[:, 1] * dd[:, 1])
            vertex = -b / (2.0 * np.where(a > 0.0, a, 1.0))
            # pairs that never overlap vertically (lo = inf) are masked out below
            s = np.clip(np.where(a > 0.0, vertex, 0.0), lo, np.maximum(lo, hi))
            s = np.where(lo < hi, s, 0.0)
            d = d0 + dd * s[:, None]
            dist = np.where(lo < hi, np.hypot(d[:, 0], d[:, 1]), np.inf)
            p = int(np.argmin(dist))
            if dist[p] < best[0] and dist[p] <= reach:
                t = times[k[p]] + s[p] * (times[k[p] + 1] - times[k[p]])
                best = (float(dist[p]), int(i[p]), int(j[p]), float(t), abs(float(d[p, 2])))
    if best[1] < 0:
        return None
    return separation.Conflict(best[1], best[2], best[3], best[0], best[4])


def check_endpoints(starts, goals, radius, half_height, names=None, start_radius=None):
    """Validate the starts and goals of a formation switch; return them as (n, 3) arrays.

    Parameters
    ----------
    starts, goals : array_like, shape (n, 3)
        Current positions and assigned goals, m, world frame; drone i goes from ``starts[i]``
        to ``goals[i]``.
    radius, half_height : float
        Vehicle cylinder, m.
    names : sequence of str, optional
        Drone names for the messages (default ``drone <i>``).
    start_radius : float, optional
        Physical radius, m (at most ``radius``): starts need only ``2 start_radius``
        horizontally or ``2 half_height`` vertically (a pair inside the planning distance
        but outside that is a close start pair, :func:`conflicts`). Goals always need the
        full cylinder. Default: ``radius``.

    Raises
    ------
    ValueError
        With a message that names the drones concerned: empty or mismatched sets, non-finite
        coordinates, coincident starts, starts or goals that break the cylinder rule.
    """
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    for label, points in (('starts', starts), ('goals', goals)):
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f'{label} must have shape (n, 3), got {points.shape}')
    if len(starts) != len(goals):
        raise ValueError(f'{len(starts)} starts but {len(goals)} goals: every drone needs '
                         'one of each')
    if len(starts) == 0:
        raise ValueError('no drones: starts and goals are empty')
    if names is None:
        names = [f'drone {i}' for i in range(len(starts))]
    elif len(names) != len(starts):
        raise ValueError(f'{len(names)} drone names for {len(starts)} drones')
    for label, points in (('start', starts), ('goal', goals)):
        bad = np.flatnonzero(~np.all(np.isfinite(points), axis=1))
        if len(bad):
            i = int(bad[0])
            raise ValueError(f'{label} of {names[i]} is not finite: {points[i].tolist()}')
    same_i, same_j = separation.candidate_pairs(starts, 1e-6)
    for i, j in zip(same_i.tolist(), same_j.tolist()):
        if abs(starts[i, 2] - starts[j, 2]) <= 1e-6:
            x, y, z = starts[i]
            raise ValueError(f'{names[i]} and {names[j]} start at the same point '
                             f'({x:.3f}, {y:.3f}, {z:.3f})')
    keep = radius if start_radius is None else min(positive('start_radius', start_radius),
                                                   radius)
    for label, points, r in (('starts', starts, keep), ('goals', goals, radius)):
        found = point_conflicts(points, r, half_height)
        if found:
            i, j, dh, dv = found[0].i, found[0].j, found[0].horizontal, found[0].vertical
            raise ValueError(
                f'{label} of {names[i]} and {names[j]} are closer than the vehicles allow: '
                f'{dh:.3f} m apart horizontally (needs {2 * r:.3f} m) while '
                f'{dv:.3f} m apart vertically (needs {2 * half_height:.3f} m)'
                + (f'; {len(found) - 1} more pairs' if len(found) > 1 else ''))
    return starts, goals


def stacked_closing(positions, radius, half_height):
    """Steps in which a drone closes in vertically on a neighbour stacked over or under it.

    The rule of the planner's vertical constraints (issue 12): no drone changes its height
    towards a neighbour that, when the step starts, is horizontally within ``2 r`` and whose
    cylinder is within ``2 h`` of its own vertically (centres within ``4 h``). Holding the
    height, moving away, or moving together (the gap unchanged within 1 µm) is allowed; so
    is closing in on stacked goals (goals horizontally within ``2 r``, in the same vertical
    order as now) when both drones are already at their horizontal goals.

    Parameters
    ----------
    positions : array_like, shape (T, n, 3)
        Waypoints, m; the last sample holds the goals.
    radius, half_height : float
        Cylinder radius and half-height, m.

    Returns
    -------
    list of (k, i, j)
        Step ``k`` (from sample k to k + 1) in which drone i closes in on drone j.
    """
    positions = np.asarray(positions, dtype=float)
    goals = positions[-1]
    found = []
    for k in range(len(positions) - 1):
        now, after = positions[k], positions[k + 1]
        moved = np.abs(after[:, 2] - now[:, 2]) > 1e-9
        if not np.any(moved):
            continue
        first, second = separation.candidate_pairs(now, 2.0 * radius)
        if len(first) == 0:
            continue
        # both orders: (i, j) is i closing in on j
        i = np.concatenate([first, second])
        j = np.concatenate([second, first])
        horizontal = np.hypot(*(now[i, :2] - now[j, :2]).T)
        before = np.abs(now[i, 2] - now[j, 2])
        later = np.abs(after[i, 2] - after[j, 2])
        at_goal = np.hypot(*(now[:, :2] - goals[:, :2]).T) < 1e-6
        settled = ((np.hypot(*(goals[i, :2] - goals[j, :2]).T) < 2.0 * radius)
                   & (np.sign(now[i, 2] - now[j, 2]) == np.sign(goals[i, 2] - goals[j, 2]))
                   & at_goal[i] & at_goal[j])
        bad = ((horizontal < 2.0 * radius) & (before < 4.0 * half_height)
               & (later < before - 1e-6) & moved[i] & ~settled)
        found += [(k, int(a), int(b)) for a, b in zip(i[bad], j[bad])]
    return sorted(found)
