"""The plan checker: is a set of trajectories safe and flyable over CONTINUOUS time?

Everything here is exact or a proven bound, never a sample-only verdict:

* peaks: on every knot span a cubic's velocity is a quadratic and its acceleration is linear,
  so the peak horizontal speed (critical points of a quartic), vertical speed (vertex of a
  parabola) and accelerations (at the knots) are computed exactly;
* room: the extreme x, y and z of each trajectory (critical points of the cubic) go through
  :meth:`formation_core.model.Room.fits`, the project's one room rule;
* separation (the cylinder rule of :mod:`formation_core.separation`): the trajectories are
  sampled at ``dt`` and every sample interval of every pair that can come close is bounded
  from below with the pair's exact peak relative speeds (a horizontal distance cannot shrink
  faster than ``v_i + v_j``). Intervals whose bound does not clear ``2 r`` (or ``2 h``
  vertically) are bisected, branch-and-bound style, until they are cleared or an instant of
  conflict is found. The reported ``min_horizontal_separation`` is attained at
  ``worst_time`` and is within ``tolerance`` of the true minimum over continuous time;
  ``safe`` is decided from the rigorous lower bound, never from samples alone. The pair
  search and the root solver are :mod:`formation_core.separation`'s, and conflicts are
  reported as its :class:`~formation_core.separation.Conflict` records (the deepest instant
  of each conflicting pair the search evaluated);
* thrust and tilt (optional): the acceleration is linear between knots, so the peak tilt and
  thrust are at the knots and the minimum thrust is the distance of a segment to the origin.

The piecewise-linear nominal plan is checked, exactly, by its owner (``orca_planner.checks``);
this module checks the flown B-splines. Times are seconds from the trajectory start, distances
metres, world ENU. No clock is read.
"""

from dataclasses import asdict, dataclass, fields
import math

import numpy as np

from formation_core import flatness
from formation_core.bspline import BSplineCurve
from formation_core.model import Limits, Room
from formation_core.planfile import curve_from_dict
from formation_core.separation import (Conflict, close_starts, conflict_depth, cubic_roots,
                                       in_conflict, pair_distances, quadratic_roots,
                                       sample_pairs, start_allowance)

#: Sampling step of the separation check before bisection, s (the smoothed-trajectory rate).
CHECK_DT = 0.05
#: The reported minimum separation is within this of the true minimum, m.
TOLERANCE = 1e-3
#: Distances this close to a threshold count as meeting it (floating point), m.
EPS = 1e-9
#: Positions within this of the requested start or goal count as reached, m.
POSITION_TOLERANCE = 1e-6
#: Largest number of bisections of a sample interval.
MAX_DEPTH = 48
#: Beyond this many open (pair, interval) items only safety is refined, not the minimum.
MAX_ITEMS = 200_000


@dataclass(frozen=True)
class PairWindow:
    """The time window of one pair's conflict, or of a pair the search could not decide.

    Parameters
    ----------
    i : int
        First drone of the pair (team index), ``i < j``.
    j : int
        Second drone of the pair.
    start : float
        Start of the window, s.
    end : float
        End of the window, s.
    undecided : bool
        True when no instant of conflict was found but separation could not be proven
        either (within :data:`EPS` of the boundary after :data:`MAX_DEPTH` bisections).
    """

    i: int
    j: int
    start: float
    end: float
    undecided: bool = False

    @property
    def pair(self):
        """The pair ``(i, j)``."""
        return (self.i, self.j)


@dataclass(frozen=True)
class SeparationReport:
    """The cylinder-rule part of a plan check (:func:`separation`).

    Parameters
    ----------
    separation_ok : bool
        The rule is proven to hold over continuous time.
    min_horizontal_separation : float
        Smallest horizontal distance of a vertically overlapping pair, m (inf when no pair
        ever overlaps vertically), within ``tolerance`` of the true minimum when sharpened.
    separation_bound : float
        A proven lower bound of it, m.
    worst_pair : list of str or None
        Names of the pair attaining the minimum.
    worst_pair_index : list of int or None
        Its indices.
    worst_time : float
        When it is attained, s (nan when none).
    worst_vertical : float
        The pair's vertical distance then, m.
    conflicts : list of formation_core.separation.Conflict
        One per conflicting pair: the deepest instant of conflict the search evaluated.
    windows : list of PairWindow
        The time window of every conflicting or undecided pair.
    message : str
        Empty when the rule holds, else why not.
    names : list of str
        The drone names the indices refer to.
    """

    separation_ok: bool
    min_horizontal_separation: float
    separation_bound: float
    worst_pair: list
    worst_pair_index: list
    worst_time: float
    worst_vertical: float
    conflicts: list
    windows: list
    message: str
    names: list


@dataclass(frozen=True)
class PlanReport(SeparationReport):
    """What :func:`check_plan` found: the verdict and every figure behind it.

    The :class:`SeparationReport` of the plan, its ``message`` the first failure of any
    check, and the other checks' figures.

    Parameters
    ----------
    safe : bool
        Every check passed.
    message : str
        Empty when safe, else the first failure.
    failures : list of str
        All of them.
    separation_ok : bool
        The cylinder rule holds over continuous time (:class:`SeparationReport`).
    min_horizontal_separation : float
        m, over instants where the pair overlaps vertically; inf when no pair ever does.
    separation_bound : float
        A proven lower bound of it, m.
    worst_pair : list of str or None
        Names of the pair attaining the minimum.
    worst_pair_index : list of int or None
        Its indices.
    worst_time : float
        When, s.
    worst_vertical : float
        The pair's vertical distance then, m.
    conflicts : list of formation_core.separation.Conflict
        The deepest instant found of every conflicting pair.
    windows : list of PairWindow
        The time windows of the conflicting and undecided pairs (what refinement works on).
    names : list of str
        Drone names, in trajectory order.
    max_speed_h : float
        Exact peak horizontal speed norm, m/s.
    max_speed_v : float
        Exact peak vertical speed magnitude, m/s.
    max_accel_h : float
        Exact peak horizontal acceleration norm, m/s^2.
    max_accel_v : float
        Exact peak vertical acceleration magnitude, m/s^2.
    limits_ok : bool
        The four peaks are within the limits.
    room_ok : bool or None
        Every trajectory stays in the room (None without a room).
    outside_room : list of int
        Indices of the trajectories that leave it.
    start_reached : bool or None
        Every trajectory starts at its start (None when not given).
    goal_reached : bool or None
        Every trajectory ends at its goal (None when not given).
    hover_ends : bool
        Every trajectory starts and ends at rest.
    hover_required : bool
        Whether ``hover_ends`` counts toward ``safe``.
    synchronized : bool
        All trajectories share one start and end time.
    duration : float
        s.
    radius : float
        The cylinder radius checked, m.
    half_height : float
        The cylinder half-height checked, m.
    max_tilt : float or None
        Peak tilt, rad (with an actuator only).
    min_thrust : float or None
        Minimum specific thrust, m/s^2 (with an actuator only).
    max_thrust : float or None
        Maximum specific thrust, m/s^2 (with an actuator only).
    actuator_ok : bool or None
        Tilt and thrust within the actuator limits (None without an actuator).
    """

    safe: bool
    failures: list
    max_speed_h: float
    max_speed_v: float
    max_accel_h: float
    max_accel_v: float
    limits_ok: bool
    room_ok: bool
    outside_room: list
    start_reached: bool
    goal_reached: bool
    hover_ends: bool
    hover_required: bool
    synchronized: bool
    duration: float
    radius: float
    half_height: float
    max_tilt: float = None
    min_thrust: float = None
    max_thrust: float = None
    actuator_ok: bool = None

    def as_dict(self):
        """The report as the plan file's ``check`` mapping (plain JSON-able values).

        The conflicts are listed per pair as ``pair`` (names), ``pair_index``, ``start`` and
        ``end`` (s), with ``undecided`` where so; the actuator figures only when checked.

        Returns
        -------
        dict
        """
        out = {key: value for key, value in asdict(self).items()
               if key not in ('conflicts', 'windows', 'names')}
        out['conflicts'] = [
            dict({'pair': [self.names[w.i], self.names[w.j]], 'pair_index': [w.i, w.j],
                  'start': float(w.start), 'end': float(w.end)},
                 **({'undecided': True} if w.undecided else {}))
            for w in self.windows]
        if self.actuator_ok is None:
            for key in ('max_tilt', 'min_thrust', 'max_thrust', 'actuator_ok'):
                del out[key]
        return out


def _as_curve(item):
    """One trajectory as a BSplineCurve (see :func:`as_curves` for the accepted forms)."""
    if isinstance(item, BSplineCurve):
        return item
    if isinstance(item, dict):
        return curve_from_dict(item, degree=3)
    if all(hasattr(item, name) for name in ('t', 'c', 'k')):
        # scipy.interpolate.BSpline: c may hold more rows than len(t) - k - 1 (ignored)
        knots, degree = np.asarray(item.t, dtype=float), item.k
        control = np.asarray(item.c, dtype=float)
        count = len(knots) - int(degree) - 1
        if control.ndim >= 1 and count >= 0:
            control = control[:count]
        return BSplineCurve(knots, control, degree)
    return BSplineCurve(*item)


def as_curves(trajectories):
    """BSplineCurve list from the trajectory forms :func:`check_plan` accepts.

    Each item is a :class:`formation_core.bspline.BSplineCurve`; an object with ``t``, ``c``
    and ``k`` (``scipy.interpolate.BSpline`` with vector-valued ``c`` of shape (m, 3)); a dict
    with ``knots``, ``control_points`` and ``degree`` (default 3; the plan-file trajectory
    form, other keys such as ``drone`` ignored); or a ``(knots, control_points[, degree])``
    tuple.

    Parameters
    ----------
    trajectories : sequence
        One trajectory per drone, in any of those forms.

    Returns
    -------
    list of BSplineCurve
    """
    if isinstance(trajectories, dict) or all(hasattr(trajectories, n) for n in ('t', 'c', 'k')):
        raise ValueError('trajectories must be a sequence with one trajectory per drone')
    curves = []
    for index, item in enumerate(trajectories):
        try:
            curve = _as_curve(item)
        except (TypeError, ValueError) as error:
            raise ValueError(f'trajectory {index}: {error}') from None
        if curve.dimension != 3:
            raise ValueError(f'trajectory {index}: control points must be [x, y, z]')
        if curve.degree > 3:
            raise ValueError(f'trajectory {index}: degree {curve.degree} > 3 is not supported')
        curves.append(curve)
    if not curves:
        raise ValueError('no trajectories to check')
    return curves


def _inside(roots, lengths):
    """Roots clipped to their span ``[0, length]`` (outside ones become 0, a valid candidate)."""
    ok = np.isfinite(roots) & (roots > 0) & (roots < lengths[:, None])
    return np.where(ok, roots, 0.0)


def _taylor(u, p, v, a, j):
    u = u[..., None]
    return p[:, None] + v[:, None] * u + a[:, None] * u ** 2 / 2 + j[:, None] * u ** 3 / 6


def _argmax_rows(values, times):
    flat = int(np.argmax(values))
    return float(values.flat[flat]), float(times.flat[flat])


def _stacked(curves):
    """Groups of curves sharing degree and knots, each as ONE curve of 3 k coordinates.

    Yields
    ------
    indices : list of int
    curve : BSplineCurve
        Control points of the group side by side, so one de Boor pass evaluates them all.
    """
    groups = {}
    for index, curve in enumerate(curves):
        groups.setdefault((curve.degree, curve.knots.tobytes()), []).append(index)
    for indices in groups.values():
        first = curves[indices[0]]
        yield indices, BSplineCurve(
            first.knots, np.concatenate([curves[i].control_points for i in indices], 1),
            first.degree)


def _grouped_pieces(curves):
    """Taylor form of many curves on every knot span, one de Boor pass per group of curves
    sharing knots: on a span ``x(t0 + u) = p + v u + a u^2 / 2 + j u^3 / 6``.

    Yields
    ------
    indices : list of int
    starts, lengths : numpy.ndarray, shape (S,)
    p, v, a, j : numpy.ndarray, shape (len(indices), S, 3)
    """
    for indices, stacked in _stacked(curves):
        first = curves[indices[0]]
        breaks = np.unique(first.knots[first.degree:len(first.control_points) + 1])
        starts, lengths = breaks[:-1], np.diff(breaks)
        state = [x.reshape(len(starts), len(indices), 3).transpose(1, 0, 2)
                 for x in stacked.state(starts, 3)]
        yield (indices, starts, lengths, *state)


def _row_extremes(lengths, p, v, a, j):
    """Candidate instants and values of the peaks on every span row (see curve_extremes)."""
    zeros = np.zeros_like(lengths)
    # vertical speed: ends and the vertex of the parabola v + a u + j u^2 / 2
    vertex = _inside(quadratic_roots(zeros, j[:, 2], a[:, 2])[:, :1], lengths)
    # horizontal speed^2: derivative is the cubic (A u^2 + B u + C) . (2 A u + B)
    big_a, big_b, big_c = j[:, :2] / 2, a[:, :2], v[:, :2]
    crit = _inside(cubic_roots(2 * np.sum(big_a * big_a, 1), 3 * np.sum(big_a * big_b, 1),
                               np.sum(big_b * big_b, 1) + 2 * np.sum(big_a * big_c, 1),
                               np.sum(big_b * big_c, 1)), lengths)
    cand_h = np.column_stack([zeros, lengths, crit])
    vel_h = (big_c[:, None] + big_b[:, None] * cand_h[..., None]
             + big_a[:, None] * cand_h[..., None] ** 2)
    cand_v = np.column_stack([zeros, lengths, vertex])
    # acceleration is linear on a span: ends only
    cand_a = np.column_stack([zeros, lengths])
    acc = a[:, None] + j[:, None] * cand_a[..., None]
    rows = {'speed_h': (np.hypot(vel_h[..., 0], vel_h[..., 1]), cand_h),
            'speed_v': (np.abs(v[:, None, 2] + a[:, None, 2] * cand_v
                               + j[:, None, 2] * cand_v ** 2 / 2), cand_v),
            'accel_h': (np.hypot(acc[..., 0], acc[..., 1]), cand_a),
            'accel_v': (np.abs(acc[..., 2]), cand_a)}
    # position extremes per axis: ends and the roots of the velocity
    low, high = np.empty((len(lengths), 3)), np.empty((len(lengths), 3))
    for axis in range(3):
        crit_p = _inside(quadratic_roots(j[:, axis] / 2, a[:, axis], v[:, axis]), lengths)
        cand = np.column_stack([zeros, lengths, crit_p])
        pos = (p[:, None, axis] + v[:, None, axis] * cand + a[:, None, axis] * cand ** 2 / 2
               + j[:, None, axis] * cand ** 3 / 6)
        low[:, axis], high[:, axis] = pos.min(axis=1), pos.max(axis=1)
    return rows, low, high


def extremes_many(curves):
    """:func:`curve_extremes` of every curve, vectorized over curves sharing their knots.

    Parameters
    ----------
    curves : list of BSplineCurve
        The trajectories (degree 3 at most).

    Returns
    -------
    list of dict
        One :func:`curve_extremes` dict per curve.
    """
    results = [None] * len(curves)
    for indices, starts, lengths, p, v, a, j in _grouped_pieces(curves):
        count, spans = len(indices), len(starts)
        rows, low, high = _row_extremes(np.tile(lengths, count), *(x.reshape(-1, 3)
                                                                   for x in (p, v, a, j)))
        for k, index in enumerate(indices):
            part = slice(k * spans, (k + 1) * spans)
            result = {}
            for name, (values, cand) in rows.items():
                result[name], result[name + '_time'] = _argmax_rows(
                    values[part], starts[:, None] + cand[part])
            result['lower'], result['upper'] = low[part].min(axis=0), high[part].max(axis=0)
            result['span_starts'] = starts
            result['span_speed_h'] = rows['speed_h'][0][part].max(axis=1)
            result['span_speed_v'] = rows['speed_v'][0][part].max(axis=1)
            results[index] = result
    return results


def curve_extremes(curve):
    """Exact peaks of one trajectory over its whole domain.

    Parameters
    ----------
    curve : BSplineCurve
        The trajectory (degree 3 at most), m over s.

    Returns
    -------
    dict
        ``speed_h``, ``speed_v``, ``accel_h``, ``accel_v`` (peak horizontal norm and vertical
        magnitude, m/s and m/s^2) with the time of each (``*_time``), and ``lower`` and
        ``upper``: the per-axis minimum and maximum position, m; ``span_starts``,
        ``span_speed_h`` and ``span_speed_v``: the peak speeds on every knot span.
    """
    return extremes_many([curve])[0]


def _local_speeds(extremes, times):
    """Peak speeds of every drone on every sample interval: (intervals, n) arrays."""
    count = len(times) - 1
    local_h = np.empty((count, len(extremes)))
    local_v = np.empty((count, len(extremes)))
    for drone, e in enumerate(extremes):
        starts = e['span_starts']
        first = np.clip(np.searchsorted(starts, times[:-1], side='right') - 1, 0, None)
        last = np.clip(np.searchsorted(starts, times[1:], side='left') - 1, 0, None)
        last = np.maximum(last, first)
        for target, spans in ((local_h, e['span_speed_h']), (local_v, e['span_speed_v'])):
            value = spans[first]
            for offset in range(1, int(np.max(last - first)) + 1):
                value = np.maximum(value, spans[np.minimum(first + offset, last)])
            # before the start or after the end the drone hovers: speed 0 is covered
            target[:, drone] = value
    return local_h, local_v


def actuator_extremes(curve, gravity=flatness.GRAVITY):
    """Exact peak tilt and thrust range of a cubic trajectory (fixed yaw).

    The acceleration is piecewise linear with its vertices at the knots: tilt is
    quasi-convex and thrust ``|a + g e_z|`` convex, so their maxima are at the vertices; the
    minimum thrust is the distance from the origin to the thrust polyline.

    Parameters
    ----------
    curve : BSplineCurve
        A cubic trajectory, m over s.
    gravity : float
        m/s^2.

    Returns
    -------
    dict
        ``max_tilt`` (rad), ``min_thrust``, ``max_thrust`` (m/s^2), and ``vertex_times`` with
        ``vertex_tilt``, ``vertex_thrust`` and ``segment_min_thrust`` per vertex/segment.
    """
    acc_curve = curve.derivative_curve(2)
    knots = acc_curve.knots
    count = len(acc_curve.control_points)
    times = knots[1:count + 1] if acc_curve.degree == 1 else np.array([curve.start])
    vertices = acc_curve.control_points if acc_curve.degree == 1 \
        else acc_curve.evaluate(times)
    force = vertices + np.array([0.0, 0.0, gravity])
    tilt = flatness.tilt(vertices, gravity)
    thrust = np.linalg.norm(force, axis=1)
    # minimum of |f| on each segment [f_k, f_k+1]
    if len(force) > 1:
        start, step = force[:-1], np.diff(force, axis=0)
        denom = np.sum(step * step, axis=1)
        u = np.clip(np.divide(-np.sum(start * step, axis=1), denom,
                              out=np.zeros_like(denom), where=denom > 0), 0.0, 1.0)
        segment_min = np.linalg.norm(start + u[:, None] * step, axis=1)
    else:
        segment_min = thrust.copy()
    return {'max_tilt': float(np.max(tilt)), 'min_thrust': float(np.min(segment_min)),
            'max_thrust': float(np.max(thrust)), 'vertex_times': times,
            'vertex_tilt': tilt, 'vertex_thrust': thrust, 'segment_min_thrust': segment_min}


# ----------------------------------------------------------------------------------------
# separation

def _sample(curves, times):
    """Positions (len(times), n, 3), one de Boor pass per group of curves sharing knots."""
    positions = np.empty((len(times), len(curves), 3))
    for indices, stacked in _stacked(curves):
        positions[:, indices] = stacked.evaluate(times).reshape(len(times), len(indices), 3)
    return positions


def _evaluate_pairs(curves, drones, times):
    """Positions of ``drones[k]`` at ``times[k]`` (grouped per drone)."""
    out = np.empty((len(drones), 3))
    order = np.argsort(drones, kind='stable')
    sorted_drones = drones[order]
    bounds = np.flatnonzero(np.diff(sorted_drones)) + 1
    for group in np.split(order, bounds):
        if len(group):
            out[group] = curves[drones[group[0]]].evaluate(times[group])
    return out


def _candidates(positions, reach_h, reach_z):
    """(interval, i, j) of every pair within reach at either end of each sample interval."""
    samples, n = positions.shape[:2]
    codes = [first.astype(np.int64) * n + second
             for first, second in sample_pairs(positions, reach_h, reach_z)]
    found = []
    for k in range(samples - 1):
        both = np.union1d(codes[k], codes[k + 1])
        if len(both):
            found.append(np.column_stack([np.full(len(both), k), *np.divmod(both, n)]))
    if not found:
        return np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(found)


def _separation(curves, times, positions, local_h, local_v, r_sum, h_sum, reach, tolerance,
                sharpen=True, exclude=()):
    """Branch and bound over (pair, time interval); see the module docstring.

    Pairs ``(i, j)`` in ``exclude`` are not examined.
    """
    step = np.max(np.diff(times))
    items = _candidates(positions, reach + 2 * np.max(local_h) * step,
                        h_sum + 2 * np.max(local_v) * step)
    if len(exclude) and len(items):
        n = positions.shape[1]
        codes = np.array([a * n + b for a, b in exclude])
        items = items[~np.isin(items[:, 1] * n + items[:, 2], codes)]
    best = {'value': math.inf, 'pair': None, 'time': math.nan, 'vertical': math.nan}
    conflicts = {}
    undecided = []
    if len(items) == 0:
        return best, conflicts, undecided, math.inf
    k, i, j = items.T
    ta, tb = times[k], times[k + 1]
    dh_a, dz_a = _pair_dist(positions[k, i], positions[k, j])
    dh_b, dz_b = _pair_dist(positions[k + 1, i], positions[k + 1, j])
    vh = local_h[k, i] + local_h[k, j]
    vz = local_v[k, i] + local_v[k, j]

    def consider(dh, dz, t, ii, jj):
        overlap = dz < h_sum
        if np.any(overlap):
            idx = np.flatnonzero(overlap)
            pick = idx[np.argmin(dh[idx])]
            if dh[pick] < best['value']:
                best.update(value=float(dh[pick]), pair=(int(ii[pick]), int(jj[pick])),
                            time=float(t[pick]), vertical=float(dz[pick]))

    consider(dh_a, dz_a, ta, i, j)
    consider(dh_b, dz_b, tb, i, j)
    lower_bound = math.inf
    for depth in range(MAX_DEPTH + 1):
        width = tb - ta
        low_h = np.maximum(0.5 * (dh_a + dh_b - vh * width), 0.0)
        low_z = np.maximum(0.5 * (dz_a + dz_b - vz * width), 0.0)
        hit_a = in_conflict(dh_a, dz_a, r_sum, h_sum)
        hit_b = in_conflict(dh_b, dz_b, r_sum, h_sum)
        hit = hit_a | hit_b
        if np.any(hit):
            deep_a = np.where(hit_a, conflict_depth(dh_a, dz_a, r_sum, h_sum), -np.inf)
            deep_b = np.where(hit_b, conflict_depth(dh_b, dz_b, r_sum, h_sum), -np.inf)
        for index in np.flatnonzero(hit):
            key = (int(i[index]), int(j[index]))
            window = conflicts.setdefault(key, [ta[index], tb[index], None])
            window[0] = min(window[0], ta[index])
            window[1] = max(window[1], tb[index])
            at_b = deep_b[index] > deep_a[index]
            deepest = (float(deep_b[index] if at_b else deep_a[index]),
                       float(tb[index] if at_b else ta[index]),
                       float(dh_b[index] if at_b else dh_a[index]),
                       float(dz_b[index] if at_b else dz_a[index]))
            if window[2] is None or deepest[0] > window[2][0]:
                window[2] = deepest
        relevant = low_z < h_sum - EPS
        unsafe_maybe = relevant & ~hit & (low_h < r_sum - EPS)
        improve = relevant & (low_h < best['value'] - tolerance)
        if len(ta) > MAX_ITEMS or not sharpen:
            improve[:] = False      # only prove safety, do not sharpen the minimum
        keep = unsafe_maybe | improve
        if not np.any(keep):
            break
        if depth == MAX_DEPTH:
            for index in np.flatnonzero(unsafe_maybe):
                undecided.append((int(i[index]), int(j[index]), float(ta[index]),
                                  float(tb[index]), float(low_h[index])))
            lower_bound = float(np.min(low_h[keep]))
            break
        ta, tb, i, j = ta[keep], tb[keep], i[keep], j[keep]
        dh_a, dz_a, dh_b, dz_b = dh_a[keep], dz_a[keep], dh_b[keep], dz_b[keep]
        vh, vz = vh[keep], vz[keep]
        tm = 0.5 * (ta + tb)
        pi = _evaluate_pairs(curves, i, tm)
        pj = _evaluate_pairs(curves, j, tm)
        dh_m, dz_m = _pair_dist(pi, pj)
        consider(dh_m, dz_m, tm, i, j)
        ta, tb = np.concatenate([ta, tm]), np.concatenate([tm, tb])
        dh_a, dh_b = np.concatenate([dh_a, dh_m]), np.concatenate([dh_m, dh_b])
        dz_a, dz_b = np.concatenate([dz_a, dz_m]), np.concatenate([dz_m, dz_b])
        i, j = np.concatenate([i, i]), np.concatenate([j, j])
        vh, vz = np.concatenate([vh, vh]), np.concatenate([vz, vz])
    return best, conflicts, undecided, min(lower_bound, best['value'])


_FIRST, _SECOND = np.array([0]), np.array([1])


def _pair_dist(a, b):
    """Horizontal and vertical distance of ``a[k]`` and ``b[k]`` (the separation module's)."""
    horizontal, vertical = pair_distances(np.stack([a, b], axis=1), (_FIRST, _SECOND))
    return horizontal[:, 0], vertical[:, 0]


def as_limits(limits):
    """``limits`` as ``formation_core.model.Limits``.

    Parameters
    ----------
    limits : Limits, dict or sequence of 4 floats
        ``v_h, a_h, v_v, a_v`` (m/s, m/s^2) in any of these forms.

    Returns
    -------
    formation_core.model.Limits
    """
    if isinstance(limits, Limits):
        return limits
    if isinstance(limits, dict):
        return Limits(**{key: float(limits[key]) for key in ('v_h', 'a_h', 'v_v', 'a_v')})
    return Limits(*(float(x) for x in limits))


def _endpoints(curves, names, targets, when, label, failures):
    if targets is None:
        return None
    targets = np.asarray(targets, dtype=float)
    if targets.shape != (len(curves), 3) or not np.all(np.isfinite(targets)):
        raise ValueError(f'{label} must be finite with shape ({len(curves)}, 3)')
    reached = True
    for index, curve in enumerate(curves):
        at = curve.start if when == 'start' else curve.end
        error = float(np.linalg.norm(curve(at) - targets[index]))
        if error > POSITION_TOLERANCE:
            reached = False
            failures.append(f'{names[index]} is {error:.3g} m from its {label[:-1]} at the '
                            f'{when}')
    return reached


def check_plan(trajectories, radius, half_height, limits, room=None, names=None, starts=None,
               goals=None, actuator=None, dt=CHECK_DT, tolerance=TOLERANCE,
               require_hover=False, start_radius=None):
    """Check a team's trajectories over continuous time.

    Parameters
    ----------
    trajectories : sequence
        One trajectory per drone, times in s from the plan start, positions m (world ENU):
        each a BSplineCurve, a ``scipy.interpolate.BSpline`` (``c`` of shape (m, 3)), a
        plan-file dict (``knots``, ``control_points``, ``degree``) or a ``(knots,
        control_points[, degree])`` tuple (:func:`as_curves`).
    radius, half_height : float
        The vehicle cylinder, m: a pair conflicts when closer than ``2 radius`` horizontally
        while closer than ``2 half_height`` vertically (:mod:`formation_core.separation`).
    limits : formation_core.model.Limits or dict or (v_h, a_h, v_v, a_v)
        Speed (m/s) and acceleration (m/s^2) bounds: horizontal norm, vertical magnitude.
    room : formation_core.model.Room, optional
        Flight volume (checked with ``Room.fits``); not checked when None.
    names : sequence of str, optional
        Drone names for the report (default: the ``drone`` of plan-file dicts when every
        trajectory has one, else ``drone_<i>``).
    starts, goals : array_like, shape (n, 3), optional
        Where each trajectory must start and end (m); checked when given.
    actuator : formation_core.flatness.ActuatorLimits, optional
        Tilt and thrust limits (fixed yaw); checked when given.
    dt : float
        Initial sampling step of the separation search, s (the result does not depend on it
        beyond ``tolerance``; only the run time does).
    tolerance : float
        Accuracy of the reported minimum separation, m.
    require_hover : bool
        Also require every trajectory to start and end hovering (zero velocity and
        acceleration), as the trajectories flown between formations must. Off by default:
        ``hover_ends`` is always reported, but counts toward ``safe`` only when required.
    start_radius : float, optional
        Physical radius, m (default none): the start rule of close start pairs
        (:func:`separation`).

    Returns
    -------
    PlanReport
    """
    curves = as_curves(trajectories)
    n = len(curves)
    if isinstance(radius, bool) or not np.isfinite(radius) or radius <= 0:
        raise ValueError(f'radius must be positive and finite, got {radius!r}')
    if isinstance(half_height, bool) or not np.isfinite(half_height) or half_height <= 0:
        raise ValueError(f'half_height must be positive and finite, got {half_height!r}')
    if not np.isfinite(dt) or dt <= 0 or not np.isfinite(tolerance) or tolerance <= 0:
        raise ValueError('dt and tolerance must be positive')
    limits = as_limits(limits)
    if names is None and isinstance(trajectories, (list, tuple)) and all(
            isinstance(item, dict) and isinstance(item.get('drone'), str)
            for item in trajectories):
        names = [item['drone'] for item in trajectories]
    names = [f'drone_{index}' for index in range(n)] if names is None else list(names)
    if len(names) != n:
        raise ValueError(f'{len(names)} names for {n} trajectories')
    failures = []

    # timing ---------------------------------------------------------------------------
    begin = min(c.start for c in curves)
    end = max(c.end for c in curves)
    synchronized = all(abs(c.start - begin) <= 1e-6 and abs(c.end - end) <= 1e-6
                       for c in curves)
    if not synchronized:
        failures.append('the trajectories do not share one start and end time')
    hover = True
    for name, curve in zip(names, curves):
        rates = np.concatenate([curve.evaluate([curve.start, curve.end], order)
                                for order in (1, 2)])
        if np.max(np.abs(rates)) > 1e-6:
            hover = False
            if require_hover:
                failures.append(f'{name} does not start and end hovering')
    start_reached = _endpoints(curves, names, starts, 'start', 'starts', failures)
    goal_reached = _endpoints(curves, names, goals, 'end', 'goals', failures)

    # peaks and room -------------------------------------------------------------------
    extremes = extremes_many(curves)
    report = {}
    limits_ok = True
    for key, bound, unit in (('speed_h', limits.v_h, 'm/s'), ('speed_v', limits.v_v, 'm/s'),
                             ('accel_h', limits.a_h, 'm/s^2'),
                             ('accel_v', limits.a_v, 'm/s^2')):
        values = np.array([e[key] for e in extremes])
        worst = int(np.argmax(values))
        name = 'max_' + key
        report[name] = float(values[worst])
        if values[worst] > bound * (1 + 1e-9) + 1e-12:
            limits_ok = False
            failures.append(f'{names[worst]} reaches {key.replace("_", " ")} '
                            f'{values[worst]:.3f} {unit} > {bound:g} at t = '
                            f'{extremes[worst][key + "_time"]:.2f} s')
    room_ok = None
    outside = []
    if room is not None:
        if not isinstance(room, Room):
            room = Room.from_bounds(room)
        room_ok = True
        for index, (name, e) in enumerate(zip(names, extremes)):
            inside = room.fits(np.stack([e['lower'], e['upper']]), radius)
            if not np.all(inside):
                room_ok = False
                outside.append(index)
                failures.append(f'{name} leaves the room (extent {np.round(e["lower"], 2)} to '
                                f'{np.round(e["upper"], 2)} m with radius {radius:g} m)')

    # separation -----------------------------------------------------------------------
    sep = separation(curves, radius, half_height, names, dt, tolerance, extremes,
                     start_radius=start_radius)
    if not sep.separation_ok:
        failures.insert(0, sep.message)

    actuator_figures = {}
    if actuator is not None:
        stats = [actuator_extremes(curve) for curve in curves]
        actuator_figures = dict(max_tilt=max(s['max_tilt'] for s in stats),
                                min_thrust=min(s['min_thrust'] for s in stats),
                                max_thrust=max(s['max_thrust'] for s in stats))
        ok = (actuator_figures['max_tilt'] <= actuator.max_tilt + 1e-12
              and actuator_figures['min_thrust'] >= actuator.thrust_min - 1e-12
              and actuator_figures['max_thrust'] <= actuator.thrust_max + 1e-12)
        actuator_figures['actuator_ok'] = ok
        if not ok:
            failures.append(f'tilt {math.degrees(actuator_figures["max_tilt"]):.1f} deg or '
                            f'thrust [{actuator_figures["min_thrust"]:.2f}, '
                            f'{actuator_figures["max_thrust"]:.2f}] m/s^2 '
                            'outside the actuator limits')
    return PlanReport(
        **dict({f.name: getattr(sep, f.name) for f in fields(sep)},
               message=failures[0] if failures else ''),
        safe=not failures, failures=failures, **report,
        limits_ok=limits_ok, room_ok=room_ok, outside_room=outside,
        start_reached=start_reached, goal_reached=goal_reached, hover_ends=hover,
        hover_required=bool(require_hover), synchronized=synchronized,
        duration=float(end - begin), radius=float(radius), half_height=float(half_height),
        **actuator_figures)


def _grid(begin, end, dt):
    return np.linspace(begin, end, max(1, int(math.ceil((end - begin) / dt))) + 1)


def _clear_time(curves, times, positions, r_sum, h_sum):
    """When a close start pair first clears the planning distance, s (None: never).

    The first sample at which the pair is clear, and the sample before it (in conflict), are
    bisected to 1e-12 s: the time returned is a clear instant.
    """
    dh, dz = _pair_dist(positions[:, 0], positions[:, 1])
    clear = np.flatnonzero(~in_conflict(dh, dz, r_sum, h_sum))
    if len(clear) == 0:
        return None
    k = int(clear[0])
    if k == 0:
        return float(times[0])
    low, high = float(times[k - 1]), float(times[k])
    for _ in range(60):
        if high - low <= 1e-12:
            break
        middle = 0.5 * (low + high)
        a, b = curves[0](middle), curves[1](middle)
        dh_m, dz_m = _pair_dist(a[None], b[None])
        if in_conflict(dh_m, dz_m, r_sum, h_sum)[0]:
            low = middle
        else:
            high = middle
    return high


def _close_pair(curves, extremes, pair, start_h, r_sum, h_sum, begin, end, dt, tolerance,
                sharpen, slack):
    """The start rule of one close start pair: its parts before and after it clears.

    Returns ``(best, conflicts, undecided, bound, ok, message)`` with ``best`` and the
    conflicts in the team's indices.
    """
    a, b = pair
    two, ends = [curves[a], curves[b]], [extremes[a], extremes[b]]
    times = _grid(begin, end, dt)
    clear = _clear_time(two, times, _sample(two, times), r_sum, h_sum)
    allowed = float(start_allowance(start_h, slack))
    parts = [] if clear is None else [(begin, clear, allowed), (clear, end, r_sum)]
    best = {'value': math.inf, 'pair': None, 'time': math.nan, 'vertical': math.nan}
    conflicts, undecided, bound, message = {}, [], math.inf, ''
    if clear is None:
        dh, dz = _pair_dist(curves[a](begin)[None], curves[b](begin)[None])
        conflicts[pair] = [begin, end, (0.0, float(begin), float(dh[0]), float(dz[0]))]
        message = (f'start inside the planning distance ({start_h:.3f} m apart horizontally) '
                   'and never clear it')
    for first, last, need in parts:
        if last - first <= 0.0:
            continue
        grid = _grid(first, last, dt)
        local_h, local_v = _local_speeds(ends, grid)
        part_best, part_conflicts, part_undecided, part_bound = _separation(
            two, grid, _sample(two, grid), local_h, local_v, need, h_sum, need + 1.0,
            tolerance, sharpen)
        if part_best['value'] < best['value']:
            best = dict(part_best, pair=pair)
        for (t0, t1, deepest) in part_conflicts.values():
            window = conflicts.setdefault(pair, [t0, t1, deepest])
            window[0], window[1] = min(window[0], t0), max(window[1], t1)
            if deepest[0] > window[2][0]:
                window[2] = deepest
        undecided += [(a, b, t0, t1, low) for _, _, t0, t1, low in part_undecided]
        bound = min(bound, part_bound)
        if not message and (part_conflicts or part_undecided or part_bound < need - EPS):
            if part_best['value'] < need:
                planning = f'{r_sum + slack:g} m'
                message = (f'{part_best["value"]:.3f} m apart horizontally (need '
                           + (f'{start_h:.3f} m, their start distance, until clear of '
                              f'{planning}' if need == allowed else planning)
                           + f') with {part_best["vertical"]:.3f} m vertically at t = '
                           f'{part_best["time"]:.3f} s')
            else:
                message = ('separation could not be proven (within '
                           f'{EPS:g} m of the boundary)')
    return best, conflicts, undecided, bound, not message, message


def separation(trajectories, radius, half_height, names=None, dt=CHECK_DT, tolerance=TOLERANCE,
               extremes=None, slack=0.0, sharpen=True, start_radius=None):
    """The cylinder-rule part of :func:`check_plan`, over continuous time.

    Parameters
    ----------
    trajectories : sequence
        Any form :func:`as_curves` accepts, of degree 1 (a nominal path, linear between
        samples) to 3.
    radius, half_height : float
        Vehicle cylinder, m.
    names : sequence of str, optional
    dt, tolerance : float
        Initial sampling step (s) and accuracy of the reported minimum (m).
    extremes : list of dict, optional
        :func:`curve_extremes` of every trajectory, when already computed.
    slack : float
        Conflicts shallower than this are tolerated, m (0 for trajectories).
    sharpen : bool
        Compute the minimum separation to ``tolerance``; when False only safety is proven
        and the reported minimum is the smallest one seen (an upper bound).
    start_radius : float, optional
        Physical radius, m (at most ``radius``; default none). A pair that starts inside the
        planning distance but at least ``2 start_radius`` apart horizontally
        (:func:`formation_core.separation.close_starts`) must keep its start distance
        (:func:`formation_core.separation.start_allowance`) while it overlaps vertically,
        until it first clears the planning distance, and the normal rule after that; one
        that never clears fails.

    Returns
    -------
    SeparationReport
    """
    curves = as_curves(trajectories)
    n = len(curves)
    names = [f'drone_{index}' for index in range(n)] if names is None else list(names)
    if extremes is None:
        extremes = extremes_many(curves)
    begin = min(c.start for c in curves)
    end = max(c.end for c in curves)
    need = 2.0 * float(radius)
    r_sum, h_sum = need - slack, 2.0 * float(half_height)
    steps = max(1, int(math.ceil((end - begin) / dt)))
    times = np.linspace(begin, end, steps + 1)
    positions = _sample(curves, times)
    local_h, local_v = _local_speeds(extremes, times)
    spread = float(np.hypot(*np.ptp(positions[..., :2].reshape(-1, 2), axis=0)))
    reach = r_sum + 1.0
    best, conflicts, undecided, bound = {'value': math.inf, 'pair': None, 'time': math.nan,
                                         'vertical': math.nan}, {}, [], math.inf
    close = {}
    if start_radius is not None and n > 1:
        ci, cj, start_h = close_starts(positions[0], radius, half_height,
                                       min(float(start_radius), float(radius)))
        close = {(a, b): d for a, b, d in zip(ci.tolist(), cj.tolist(), start_h.tolist())}
    if n > 1:
        while True:
            best, conflicts, undecided, bound = _separation(
                curves, times, positions, local_h, local_v, r_sum, h_sum, reach, tolerance,
                sharpen, tuple(close))
            if best['value'] <= reach or reach > spread or not sharpen:
                break
            reach *= 2.0
    ok = not conflicts and not undecided and bound >= r_sum - EPS
    main_best, close_message = dict(best), ''
    for pair, start_h in close.items():
        pair_best, pair_conflicts, pair_undecided, pair_bound, pair_ok, pair_message = \
            _close_pair(curves, extremes, pair, start_h, r_sum, h_sum, begin, end, dt,
                        tolerance, sharpen, slack)
        if pair_best['value'] < best['value']:
            best = pair_best
        conflicts.update(pair_conflicts)
        undecided += pair_undecided
        bound = min(bound, pair_bound)
        if not pair_ok and ok:
            close_message = f'{names[pair[0]]} and {names[pair[1]]} {pair_message}'
        ok = ok and pair_ok
    windows, records = [], []
    for (a, b), (t0, t1, deepest) in sorted(conflicts.items(), key=lambda item: item[1][0]):
        windows.append(PairWindow(a, b, float(t0), float(t1)))
        records.append(Conflict(a, b, deepest[1], deepest[2], deepest[3]))
    for a, b, t0, t1, _ in undecided:
        if (a, b) not in conflicts:
            windows.append(PairWindow(a, b, t0, t1, undecided=True))
    message = close_message
    if not ok and not message:
        if main_best['pair'] is not None and main_best['value'] < r_sum:
            a, b = main_best['pair']
            message = (f'{names[a]} and {names[b]} are {main_best["value"]:.3f} m apart '
                       f'horizontally (need {need:g} m) with {main_best["vertical"]:.3f} m '
                       f'vertically at t = {main_best["time"]:.3f} s')
        else:
            message = ('separation could not be proven (a pair stays within '
                       f'{EPS:g} m of the cylinder boundary)')
    return SeparationReport(
        separation_ok=ok, min_horizontal_separation=float(best['value']),
        separation_bound=float(bound),
        worst_pair=None if best['pair'] is None else [names[k] for k in best['pair']],
        worst_pair_index=None if best['pair'] is None else list(best['pair']),
        worst_time=float(best['time']), worst_vertical=float(best['vertical']),
        conflicts=sorted(records, key=lambda c: (c.t, c.pair)), windows=windows,
        message=message, names=names)


def conflicts(trajectories, radius, half_height, start_radius=None, dt=CHECK_DT):
    """Every pair of B-spline trajectories that breaks the cylinder rule, over continuous time.

    The B-spline counterpart of ``orca_planner.checks.conflicts`` (same rule, same record):
    the branch and bound of :func:`separation`, safety only (the minimum is not sharpened).

    Parameters
    ----------
    trajectories : sequence
        Any form :func:`as_curves` accepts, one per drone.
    radius : float
        Cylinder radius r of every drone, m.
    half_height : float
        Cylinder half-height h of every drone, m.
    start_radius : float, optional
        Physical radius, m: the start rule of close start pairs (:func:`separation`).
    dt : float
        Initial sampling step of the search, s.

    Returns
    -------
    list of formation_core.separation.Conflict
        One per conflicting pair, at the deepest instant of conflict the search evaluated,
        sorted by time; empty when the rule is proven to hold. A pair the search can neither
        clear nor catch in conflict (within :data:`EPS` of the boundary) is listed at the
        start of its window with the distances there.
    """
    curves = as_curves(trajectories)
    report = separation(curves, radius, half_height, dt=dt, sharpen=False,
                        start_radius=start_radius)
    found = list(report.conflicts)
    listed = {c.pair for c in found}
    for window in report.windows:
        if window.undecided and window.pair not in listed:
            dh, dz = _pair_dist(curves[window.i](window.start)[None],
                                curves[window.j](window.start)[None])
            found.append(Conflict(window.i, window.j, window.start, float(dh[0]),
                                  float(dz[0])))
            listed.add(window.pair)
    return sorted(found, key=lambda c: (c.t, c.pair))


def min_horizontal_separation(trajectories, half_height, dt=CHECK_DT, tolerance=TOLERANCE):
    """Smallest horizontal distance, over continuous time, of vertically overlapping pairs.

    The B-spline counterpart of ``orca_planner.checks.min_horizontal_separation`` and of the
    sampled :func:`formation_core.separation.min_horizontal_separation`.

    Parameters
    ----------
    trajectories : sequence
        Any form :func:`as_curves` accepts, one per drone.
    half_height : float
        Cylinder half-height h of every drone, m: pairs at least ``2 h`` apart vertically
        do not count.
    dt : float
        Initial sampling step of the search, s.
    tolerance : float
        Accuracy of the result, m.

    Returns
    -------
    float
        m, within ``tolerance``; inf when no pair ever overlaps vertically.
    """
    report = separation(trajectories, EPS, half_height, dt=dt, tolerance=tolerance)
    return report.min_horizontal_separation


def nominal_curves(times, positions):
    """Nominal paths (linear between samples) as degree-1 BSplineCurves, one per drone.

    Parameters
    ----------
    times : array_like, shape (T,)
        Sample times, s.
    positions : array_like, shape (T, n, 3)
        Positions, m.

    Returns
    -------
    list of BSplineCurve
    """
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    knots = np.concatenate([[times[0]], times, [times[-1]]])
    return [BSplineCurve(knots, positions[:, drone], 1) for drone in range(positions.shape[1])]
