"""The compiled core of the ORCA planner: cylinder windows, ORCA half-planes, the 2D LP.

Everything here is numba-compiled (``cache=True``: compiled once per machine, then loaded
from ``__pycache__``) and works on flat arrays, so one planner step costs O(n + P) for n
drones and P neighbour pairs, with no n x n array anywhere.

Conventions follow RVO2 (van den Berg et al., *Reciprocal n-body collision avoidance*):
a half-plane is a ``line`` ``(point, direction)``; the permitted velocities lie to the left
of the direction, i.e. ``det(direction, point - v) <= 0``. Velocities are horizontal (2-D),
m/s; positions horizontal, m, world frame.

Functions
---------
track_progress
    Per step of Algorithm 1: who is at its goal (epsilon_{g,p}), since when, and who still
    gets closer (deadlock detection).
preferred_velocities
    Algorithm 1, lines 4-9: the preferred velocity with the random vector d_i^H and the
    right-hand deadlock bias.
pair_windows
    For each neighbour pair, the part of the horizon ``[0, tau]`` in which the two cylinders
    overlap vertically (``|z_i - z_j| < h_i + h_j``), computed exactly from the prescribed
    vertical motion (Algorithm 2). Pairs that stay vertically clear get no half-plane.
orca_velocities
    ORCA half-planes (Eqs. 1-4, responsibility 1/2) of every kept pair, and per drone the
    incremental 2D LP of Eq. 6 (expected O(m) in the number m of half-planes, constraints in
    random order) inside the maximum-speed disc, with the fallback that minimises the largest
    penetration when the half-planes have no common point.
"""

import math

import numba
import numpy as np

#: Parallel-line tolerance of the LP (RVO2 uses 1e-5 in float32; this core is float64).
EPSILON = 1e-9
#: Shortest window used to build a VO, s (keeps 1 / s finite; a later cut-off is conservative).
MIN_WINDOW = 1e-6


@numba.njit(cache=True)
def _det(ax, ay, bx, by):
    return ax * by - ay * bx


@numba.njit(cache=True)
def track_progress(position, goal, z, z_goal, tolerance, best, progress_at, arrived_at, k,
                   climbing):
    """Update the arrival and progress records of every drone at step ``k`` (in place).

    Parameters
    ----------
    position, goal : float arrays, shape (n, 2)
        Horizontal positions and goals, m.
    z, z_goal : float arrays, shape (n,)
        Heights and goal heights, m.
    tolerance : float
        Goal tolerance epsilon_{g,p} (horizontal), m; a drone is at its goal when it is
        horizontally within it and at its goal height.
    best : float array, shape (n,)
        Closest horizontal distance to the goal so far (counted in steps of 1 cm), m.
    progress_at : int64 array, shape (n,)
        Last step at which the drone got 1 cm closer horizontally, moved vertically towards
        its goal height (``climbing``) or was at its goal.
    arrived_at : int64 array, shape (n,)
        Step since which the drone has been at its goal (-1: not there).
    k : int
        The step.
    climbing : bool array, shape (n,)
        Drones whose last vertical step went towards their goal height.

    Returns
    -------
    travelling : int
        How many drones are not at their goals.
    farthest : float
        Largest remaining distance (horizontal, or vertical where larger), m.
    last_progress : int
        Latest step at which a travelling drone made progress (-1 if none travels).
    """
    travelling = 0
    farthest = 0.0
    last_progress = -1
    for i in range(position.shape[0]):
        dx = goal[i, 0] - position[i, 0]
        dy = goal[i, 1] - position[i, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        dz = abs(z_goal[i] - z[i])
        if dist <= tolerance and dz == 0.0:
            if arrived_at[i] < 0:
                arrived_at[i] = k
            progress_at[i] = k
            continue
        arrived_at[i] = -1
        if dist < best[i] - 0.01:
            best[i] = dist
            progress_at[i] = k
        elif climbing[i]:
            progress_at[i] = k
        travelling += 1
        farthest = max(farthest, max(dist, dz))
        last_progress = max(last_progress, progress_at[i])
    return travelling, farthest, last_progress


@numba.njit(cache=True)
def preferred_velocities(position, goal, velocity, speeds, dt, perturbation, noise, bias,
                         stalled_speed, ki, kj, first, sidestep, leave):
    """Algorithm 1, lines 4-9: preferred horizontal velocities, m/s.

    Towards the goal at the drone's preferred speed, or exactly onto it when it is less than
    one step away. While the drone is still travelling, the small random vector ``d_i^H``
    (magnitude uniform in ``[0, perturbation]``, direction uniform, from ``noise``) that breaks
    symmetric deadlocks is added, and, when it has neighbours (a kept pair), a right-hand
    bias ``bias * speed`` perpendicular to the goal direction, doubled while the drone is
    slower than ``stalled_speed`` times its preferred speed, so that drones meeting head-on
    all turn the same way (the random vector alone leaves the symmetric swaps of four and
    more drones deadlocked, as it does RVO2). The sum is scaled back to the preferred speed:
    both only turn the preferred velocity.

    Parameters
    ----------
    position, goal, velocity : float arrays, shape (n, 2)
        Horizontal positions and goals (m), current velocities (m/s).
    speeds : float array, shape (n,)
        Preferred horizontal speeds, m/s.
    dt : float
        Step, s.
    perturbation : float
        Largest random vector, m/s.
    noise : float array, shape (n, 2)
        Uniform samples in [0, 1): direction and magnitude of the random vector.
    bias : float
        Right-hand bias, fraction of the speed.
    stalled_speed : float
        Fraction of the preferred speed below which a drone counts as stalled.
    ki, kj : int64 arrays
        The neighbour pairs of this step.
    first : bool
        First step (nobody is stalled at rest before it starts).
    sidestep : float array, shape (n, 2)
        Sidestep velocity of drones held at their height (:func:`vertical_bounds`), m/s,
        added before the result is scaled back to the preferred speed (zero: none). A drone
        within a step of its horizontal goal that must step aside gets ``(goal - p) / dt``
        plus its sidestep, at most its preferred speed.
    leave : bool array, shape (n,)
        Drones that fly along their sidestep at their preferred speed instead (they must
        get out from above or below a neighbour before they can reach their goal).
    """
    n = position.shape[0]
    crowded = np.zeros(n, dtype=np.bool_)
    for k in range(ki.shape[0]):
        crowded[ki[k]] = True
        crowded[kj[k]] = True
    pref = np.empty((n, 2))
    for i in range(n):
        dx = goal[i, 0] - position[i, 0]
        dy = goal[i, 1] - position[i, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        speed = speeds[i]
        sx = sidestep[i, 0]
        sy = sidestep[i, 1]
        if leave[i]:
            norm = math.sqrt(sx * sx + sy * sy)
            if norm > 1e-12:
                pref[i, 0] = sx * speed / norm
                pref[i, 1] = sy * speed / norm
                continue
        if dist < speed * dt:
            px = dx / dt + sx
            py = dy / dt + sy
            if sx != 0.0 or sy != 0.0:
                norm = math.sqrt(px * px + py * py)
                if norm > speed:
                    px *= speed / norm
                    py *= speed / norm
            pref[i, 0] = px
            pref[i, 1] = py
            continue
        ux = dx / dist
        uy = dy / dist
        angle = 2.0 * math.pi * noise[i, 0]
        size = perturbation * noise[i, 1]
        px = speed * ux + size * math.cos(angle) + sx
        py = speed * uy + size * math.sin(angle) + sy
        if crowded[i]:
            side = bias * speed
            vx = velocity[i, 0]
            vy = velocity[i, 1]
            if not first and math.sqrt(vx * vx + vy * vy) < stalled_speed * speed:
                side *= 2.0
            px += side * uy
            py -= side * ux
        norm = max(math.sqrt(px * px + py * py), 1e-12)
        pref[i, 0] = px * speed / norm
        pref[i, 1] = py * speed / norm
    return pref


@numba.njit(cache=True)
def _band(a, c, s_lo, s_hi, h_sum):
    """Open interval of s in ``[s_lo, s_hi]`` where ``|a + c (s - s_lo)| < h_sum``.

    Returns ``(start, stop)``; ``start >= stop`` when there is none.
    """
    if not s_lo < s_hi:
        return math.inf, -math.inf
    if abs(c) > 1e-12:
        r1 = s_lo + (-h_sum - a) / c
        r2 = s_lo + (h_sum - a) / c
        start = max(min(r1, r2), s_lo)
        stop = min(max(r1, r2), s_hi)
        if start < stop:
            return start, stop
        return math.inf, -math.inf
    if abs(a) < h_sum:
        return s_lo, s_hi
    return math.inf, -math.inf


@numba.njit(cache=True)
def pair_windows(pi, pj, ph, z, vz, t_end, tau, h_sum, r_sum, speed_sum):
    """Vertical-overlap windows of neighbour pairs over the horizon.

    Parameters
    ----------
    pi, pj : int64 arrays, shape (P,)
        Pair indices.
    ph : float array, shape (n, 2)
        Horizontal positions now, m.
    z, vz : float arrays, shape (n,)
        Heights now (m) and the vertical velocities (m/s) each drone holds for another
        ``t_end[i]`` seconds, after which it holds its height: the vertical motion planned
        this step, predicted the way ORCA predicts every motion, at constant velocity (while
        a drone follows the uniform profile of Algorithm 2 exactly, ``t_end`` is the time
        left until the team's vertical arrival).
    t_end : float array, shape (n,)
        Remaining time of each drone's vertical motion, s (0 once it holds its height).
    tau : float
        Time horizon, s.
    h_sum, r_sum : float
        ``h_i + h_j`` and ``r_i + r_j`` (with the planning margin), m.
    speed_sum : float
        Largest relative horizontal speed ``v_i^max + v_j^max``, m/s: pairs that cannot come
        within ``r_sum`` before their window closes are dropped.

    Returns
    -------
    ki, kj : int64 arrays, shape (K,)
        The pairs kept (vertical overlap within the horizon, horizontally within reach).
    lo, hi : float arrays, shape (K,)
        Start and end (s from now) of their vertical overlap inside ``[0, tau]`` (the hull
        of the overlap times when the relative motion bends inside the horizon).
    """
    count = pi.shape[0]
    ki = np.empty(count, dtype=np.int64)
    kj = np.empty(count, dtype=np.int64)
    lo = np.empty(count)
    hi = np.empty(count)
    kept = 0
    for k in range(count):
        i = pi[k]
        j = pj[k]
        a = z[j] - z[i]
        end_i = min(tau, t_end[i])
        end_j = min(tau, t_end[j])
        if end_i == end_j:
            # both move until the same time (the uniform profile): one bend at s_end
            s_end = end_i
            c = vz[j] - vz[i] if s_end > 0.0 else 0.0
            start, stop = _band(a, c, 0.0, s_end, h_sum)
            # held part s in [s_end, tau]
            if s_end < tau and abs(a + c * s_end) < h_sum:
                start = min(start, s_end)
                stop = tau
        else:
            # both move until the first end, one until the second, then both hold
            first = min(end_i, end_j)
            second = max(end_i, end_j)
            c1 = vz[j] - vz[i]
            c2 = vz[j] if end_j > end_i else -vz[i]
            start, stop = _band(a, c1, 0.0, first, h_sum)
            a1 = a + c1 * first
            s2, e2 = _band(a1, c2, first, second, h_sum)
            if s2 < e2:
                start = min(start, s2)
                stop = max(stop, e2)
            if second < tau and abs(a1 + c2 * (second - first)) < h_sum:
                start = min(start, second)
                stop = tau
        if not start < stop:
            continue
        dx = ph[j, 0] - ph[i, 0]
        dy = ph[j, 1] - ph[i, 1]
        if math.sqrt(dx * dx + dy * dy) - r_sum >= speed_sum * stop:
            continue
        ki[kept] = i
        kj[kept] = j
        lo[kept] = start
        hi[kept] = stop
        kept += 1
    return ki[:kept], kj[:kept], lo[:kept], hi[:kept]


#: How close to its horizontal goal a drone counts as at it for the stacked-goals exception
#: of :func:`vertical_velocities` (as in ``checks.stacked_closing``), m.
AT_GOAL = 1e-6
#: Gauss-Seidel sweeps of :func:`vertical_velocities` before its exact fallback.
VERTICAL_SWEEPS = 16


@numba.njit(cache=True)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True)
def vertical_velocities(pi, pj, ph, z, vz_pref, z_goal, goal, speeds, v_v, r_sum, h_sum,
                        tau, guard, side_weight, tie_x, tie_y):
    """The vertical velocities of one step: the top and bottom faces of the cylinder VOs.

    Two drones horizontally within ``r_sum + guard`` (one above the other, or nearly) whose
    vertical gap ``g = |z_j - z_i| - h_sum`` (Eq. 2) is open but within ``2 v_v tau`` (they
    could close it inside the horizon) are a stacked pair: the vertical projection of their
    velocity obstacle (Eq. 1, the top and bottom faces of Fig. 5b, enlarged to the whole
    stacked zone) forbids closing the gap. The lower drone may not climb faster than the upper
    one: each holds its height, moves away, or both move together. One exception: two drones
    both at their horizontal goals, whose goals keep their vertical order (stacked goals), may
    close in on their goal heights at ``g / tau`` (over a step the gap shrinks by at most
    ``g dt / tau``: it never shuts). Starting from the preferred vertical
    velocities, every pair that closes too fast gives up the excess half each
    (reciprocally, as ORCA does; the other takes what one cannot at its speed limit), in
    Gauss-Seidel sweeps; velocities still in conflict after ``VERTICAL_SWEEPS`` sweeps are
    scaled towards zero (which satisfies every pair) over their group of stacked drones, so
    the result always satisfies every pair exactly. A pair already overlapping vertically is
    horizontally apart (the separation rule) and kept apart by its horizontal ORCA half-plane
    instead.

    A drone whose vertical velocity is cut this way is *held*. If its goal height lies past
    the neighbour that holds it (it must cross that neighbour's layer), it steps aside: it
    *leaves* (flies straight away from the neighbour, at its preferred speed) when its own
    horizontal goal lies within ``r_sum + guard`` of both that neighbour and the
    neighbour's goal (its way to the goal would not get it out), and otherwise turns away by
    ``side_weight / 2`` of its speed on its way to the goal. Two drones exactly one above
    the other part along the line between their goals (or their ways to them; else the tie
    direction).

    Parameters
    ----------
    pi, pj : int64 arrays, shape (P,)
        Neighbour pairs.
    ph : float array, shape (n, 2)
        Horizontal positions, m.
    z, vz_pref, z_goal : float arrays, shape (n,)
        Heights (m), preferred vertical velocities (m/s, within ``v_v``) and goal heights (m).
    goal : float array, shape (n, 2)
        Horizontal goals, m.
    speeds : float array, shape (n,)
        Preferred horizontal speeds, m/s.
    v_v : float
        Vertical speed limit, m/s.
    r_sum, h_sum : float
        ``r_i + r_j`` and ``h_i + h_j`` with the planning margin, m.
    tau : float
        Time horizon, s.
    guard : float
        Horizontal distance beyond ``r_sum`` within which a pair still counts as stacked, m.
    side_weight : float
        Sidestep speed, fraction of the preferred speed.
    tie_x, tie_y : float
        Unit direction of the sidestep of the lower-numbered drone of a pair exactly above
        one another (the other goes the opposite way).

    Returns
    -------
    vz : float array, shape (n,)
        Vertical velocities, m/s, within ``[-v_v, v_v]``.
    side : float array, shape (n, 2)
        Sidestep velocities, m/s (zero for drones not stepping aside).
    leave : bool array, shape (n,)
        Drones that fly straight away (their sidestep replaces the way to the goal).
    held : bool array, shape (n,)
        Drones whose vertical velocity differs from the preferred one.
    """
    n = ph.shape[0]
    zone = r_sum + guard
    reach = 2.0 * v_v * tau
    count = pi.shape[0]
    low = np.empty(count, dtype=np.int64)
    up = np.empty(count, dtype=np.int64)
    slack = np.empty(count)
    away_x = np.empty(count)
    away_y = np.empty(count)
    m = 0
    for k in range(count):
        i = pi[k]
        j = pj[k]
        dx = ph[i, 0] - ph[j, 0]
        dy = ph[i, 1] - ph[j, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        if dist >= zone:
            continue
        a = z[j] - z[i]
        gap = abs(a) - h_sum
        if gap < 0.0 or gap >= reach:
            continue
        if dist > 1e-9:
            ux = dx / dist
            uy = dy / dist
        else:
            # exactly one above the other: part towards where they are going
            ux, uy = _parting(goal[i, 0] - goal[j, 0], goal[i, 1] - goal[j, 1], tie_x, tie_y)
            if ux == tie_x and uy == tie_y:
                ux, uy = _parting(goal[i, 0] - ph[i, 0] - goal[j, 0] + ph[j, 0],
                                  goal[i, 1] - ph[i, 1] - goal[j, 1] + ph[j, 1], tie_x, tie_y)
        # (ux, uy) points from j to i; store the direction from up to low
        if a > 0.0:
            low[m], up[m], away_x[m], away_y[m] = i, j, ux, uy
        else:
            low[m], up[m], away_x[m], away_y[m] = j, i, -ux, -uy
        # closing speed allowed: none (hold, or move away) while either still travels; two
        # drones that both sit at horizontal goals one above the other (stacked goals) and
        # keep their order may close in on their goal heights, the gap shrinking by at most
        # gap / tau (so it never shuts)
        settled = (_at_goal(ph, goal, i, AT_GOAL) and _at_goal(ph, goal, j, AT_GOAL)
                   and (z_goal[j] - z_goal[i]) * a > 0.0)
        slack[m] = gap / tau if settled else 0.0
        m += 1
    low = low[:m]
    up = up[:m]
    slack = slack[:m]
    vz = vz_pref.copy()
    side = np.zeros((n, 2))
    leave = np.zeros(n, dtype=np.bool_)
    held = np.zeros(n, dtype=np.bool_)
    if m == 0:
        return vz, side, leave, held
    active = np.ones(m, dtype=np.bool_)
    _project(vz, low, up, slack, active, v_v)
    for i in range(n):
        held[i] = vz[i] != vz_pref[i]
    # sidesteps of held drones that must cross the layer of the neighbour holding them
    for k in range(m):
        if not active[k]:
            continue
        lo_d = low[k]
        up_d = up[k]
        if held[lo_d] and vz_pref[lo_d] > vz[lo_d] and z_goal[lo_d] > z[up_d] - h_sum:
            _sidestep(lo_d, up_d, away_x[k], away_y[k], ph, goal, speeds, side_weight, zone,
                      side, leave)
        if held[up_d] and vz_pref[up_d] < vz[up_d] and z_goal[up_d] < z[lo_d] + h_sum:
            _sidestep(up_d, lo_d, -away_x[k], -away_y[k], ph, goal, speeds, side_weight,
                      zone, side, leave)
    return vz, side, leave, held


@numba.njit(cache=True)
def _at_goal(ph, goal, i, within):
    """Whether drone ``i`` is horizontally within ``within`` of its goal."""
    dx = goal[i, 0] - ph[i, 0]
    dy = goal[i, 1] - ph[i, 1]
    return dx * dx + dy * dy <= within * within


@numba.njit(cache=True)
def _project(vz, low, up, slack, active, v_v):
    """Make ``vz[low] - vz[up] <= slack`` hold for every active pair (in place).

    Gauss-Seidel sweeps that take the excess closing speed of a pair from both drones, half
    each (the other takes what one cannot at ``v_v``); if that has not converged after
    ``VERTICAL_SWEEPS`` sweeps, every group of stacked drones still in conflict is scaled
    towards zero (where every pair holds, the slacks being non-negative) until it holds.
    """
    m = low.shape[0]
    n = vz.shape[0]
    for _ in range(VERTICAL_SWEEPS):
        worst = 0.0
        for k in range(m):
            if not active[k]:
                continue
            lo_d = low[k]
            up_d = up[k]
            excess = vz[lo_d] - vz[up_d] - slack[k]
            if excess <= 0.0:
                continue
            worst = max(worst, excess)
            room_low = vz[lo_d] + v_v
            room_up = v_v - vz[up_d]
            cut_low = min(0.5 * excess, room_low)
            cut_up = min(excess - cut_low, room_up)
            cut_low = min(excess - cut_up, room_low)
            vz[lo_d] -= cut_low
            vz[up_d] += cut_up
        if worst <= 1e-12:
            return
    parent = np.arange(n)
    for k in range(m):
        if active[k]:
            a_root = _find(parent, low[k])
            b_root = _find(parent, up[k])
            if a_root != b_root:
                parent[a_root] = b_root
    scale = np.ones(n)
    for k in range(m):
        closing = vz[low[k]] - vz[up[k]]
        if active[k] and closing > slack[k]:
            root = _find(parent, low[k])
            scale[root] = min(scale[root], slack[k] / closing)
    for i in range(n):
        factor = scale[_find(parent, i)]
        if factor < 1.0:
            vz[i] *= factor


@numba.njit(cache=True)
def _parting(dx, dy, tie_x, tie_y):
    """``(dx, dy)`` as a unit vector, or the tie direction when it is (nearly) zero."""
    norm = math.sqrt(dx * dx + dy * dy)
    if norm > 1e-9:
        return dx / norm, dy / norm
    return tie_x, tie_y


@numba.njit(cache=True)
def _sidestep(drone, other, ux, uy, ph, goal, speeds, side_weight, zone, side, leave):
    """Add the sidestep of ``drone`` away from ``other`` along ``(ux, uy)`` (in place).

    The drone leaves (flies straight away) when its goal is above or below both where the
    other is and where the other is going: there its way to the goal never gets it out.
    """
    gx = goal[drone, 0] - ph[other, 0]
    gy = goal[drone, 1] - ph[other, 1]
    hx = goal[drone, 0] - goal[other, 0]
    hy = goal[drone, 1] - goal[other, 1]
    weight = side_weight * speeds[drone]
    if math.sqrt(gx * gx + gy * gy) < zone and math.sqrt(hx * hx + hy * hy) < zone:
        leave[drone] = True
    else:
        weight *= 0.5
    side[drone, 0] += weight * ux
    side[drone, 1] += weight * uy


@numba.njit(cache=True)
def _pair_line(px, py, rvx, rvy, r_sum, s_far, s_near, dt):
    """ORCA half-plane of drone i against j from the truncated horizontal VO.

    ``(px, py)`` = p_j - p_i, ``(rvx, rvy)`` = v_i - v_j. Returns ``(dir_x, dir_y, u_x, u_y)``:
    the line direction and the smallest change ``u`` of the relative velocity that leaves the
    velocity obstacle (Eq. 3); drone i's line passes through ``v_i + u / 2`` (Eq. 4), drone
    j's is the mirror image.
    """
    dist_sq = px * px + py * py
    r_sq = r_sum * r_sum
    if dist_sq > r_sq:
        # apart: VO = cone truncated at s_far (the end of the vertical overlap window)
        inv = 1.0 / max(s_far, MIN_WINDOW)
        wx = rvx - inv * px
        wy = rvy - inv * py
        w_sq = wx * wx + wy * wy
        dot = wx * px + wy * py
        if dot < 0.0 and dot * dot > r_sq * w_sq:
            # closest point on the cut-off circle
            w_len = math.sqrt(w_sq)
            ux = wx / w_len
            uy = wy / w_len
            return uy, -ux, (r_sum * inv - w_len) * ux, (r_sum * inv - w_len) * uy
        leg = math.sqrt(dist_sq - r_sq)
        if _det(px, py, wx, wy) > 0.0:
            # left leg
            dx = (px * leg - py * r_sum) / dist_sq
            dy = (px * r_sum + py * leg) / dist_sq
        else:
            # right leg
            dx = -(px * leg + py * r_sum) / dist_sq
            dy = -(-px * r_sum + py * leg) / dist_sq
        dot2 = rvx * dx + rvy * dy
        return dx, dy, dot2 * dx - rvx, dot2 * dy - rvy
    # horizontally inside each other's disc: the vertical overlap starts at s_near (> 0 while
    # one is still above the other), and the union of the VO discs over the window is the disc
    # of s_near; already overlapping in 3-D (s_near = 0): separate within one time step
    inv = 1.0 / (max(s_near, MIN_WINDOW) if s_near > 0.0 else dt)
    wx = rvx - inv * px
    wy = rvy - inv * py
    w_len = math.sqrt(wx * wx + wy * wy)
    if w_len < EPSILON:
        # coincident and at the same velocity: any direction works; take a fixed one
        ux = 1.0
        uy = 0.0
    else:
        ux = wx / w_len
        uy = wy / w_len
    return uy, -ux, (r_sum * inv - w_len) * ux, (r_sum * inv - w_len) * uy


@numba.njit(cache=True)
def _lp1(points, dirs, line_no, radius, opt_x, opt_y, direction_opt, result):
    """Optimise on line ``line_no`` subject to the lines before it and the disc (RVO2)."""
    lx = points[line_no, 0]
    ly = points[line_no, 1]
    dx = dirs[line_no, 0]
    dy = dirs[line_no, 1]
    dot = lx * dx + ly * dy
    disc = dot * dot + radius * radius - (lx * lx + ly * ly)
    if disc < 0.0:
        return False
    root = math.sqrt(disc)
    t_left = -dot - root
    t_right = -dot + root
    for i in range(line_no):
        denominator = _det(dx, dy, dirs[i, 0], dirs[i, 1])
        numerator = _det(dirs[i, 0], dirs[i, 1], lx - points[i, 0], ly - points[i, 1])
        if abs(denominator) <= EPSILON:
            if numerator < 0.0:
                return False
            continue
        t = numerator / denominator
        if denominator >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return False
    if direction_opt:
        if opt_x * dx + opt_y * dy > 0.0:
            t = t_right
        else:
            t = t_left
    else:
        t = dx * (opt_x - lx) + dy * (opt_y - ly)
        if t < t_left:
            t = t_left
        elif t > t_right:
            t = t_right
    result[0] = lx + t * dx
    result[1] = ly + t * dy
    return True


@numba.njit(cache=True)
def _lp2(points, dirs, count, radius, opt_x, opt_y, direction_opt, result):
    """Closest point to ``opt`` in the half-planes and the disc; index of the failing line."""
    if direction_opt:
        result[0] = opt_x * radius
        result[1] = opt_y * radius
    elif opt_x * opt_x + opt_y * opt_y > radius * radius:
        norm = math.sqrt(opt_x * opt_x + opt_y * opt_y)
        result[0] = opt_x / norm * radius
        result[1] = opt_y / norm * radius
    else:
        result[0] = opt_x
        result[1] = opt_y
    for i in range(count):
        if _det(dirs[i, 0], dirs[i, 1], points[i, 0] - result[0], points[i, 1] - result[1]) \
                > 0.0:
            keep_x = result[0]
            keep_y = result[1]
            if not _lp1(points, dirs, i, radius, opt_x, opt_y, direction_opt, result):
                result[0] = keep_x
                result[1] = keep_y
                return i
    return count


@numba.njit(cache=True)
def _lp3(points, dirs, count, begin, radius, result, proj_points, proj_dirs, hard=0):
    """Infeasible half-planes: the velocity in the disc that minimises the largest penetration.

    RVO2's ``linearProgram3``: a 3-D LP over (v, penetration) solved as a sequence of 2-D
    LPs on the projected lines. The first ``hard`` lines (the walls) are never relaxed: they
    are kept as they are, as RVO2 keeps its obstacle lines.
    """
    distance = 0.0
    for i in range(max(begin, hard), count):
        if _det(dirs[i, 0], dirs[i, 1], points[i, 0] - result[0], points[i, 1] - result[1]) \
                > distance:
            m = 0
            for j in range(hard):
                proj_points[m, 0] = points[j, 0]
                proj_points[m, 1] = points[j, 1]
                proj_dirs[m, 0] = dirs[j, 0]
                proj_dirs[m, 1] = dirs[j, 1]
                m += 1
            for j in range(hard, i):
                determinant = _det(dirs[i, 0], dirs[i, 1], dirs[j, 0], dirs[j, 1])
                if abs(determinant) <= EPSILON:
                    if dirs[i, 0] * dirs[j, 0] + dirs[i, 1] * dirs[j, 1] > 0.0:
                        continue
                    qx = 0.5 * (points[i, 0] + points[j, 0])
                    qy = 0.5 * (points[i, 1] + points[j, 1])
                else:
                    f = _det(dirs[j, 0], dirs[j, 1], points[i, 0] - points[j, 0],
                             points[i, 1] - points[j, 1]) / determinant
                    qx = points[i, 0] + f * dirs[i, 0]
                    qy = points[i, 1] + f * dirs[i, 1]
                ex = dirs[j, 0] - dirs[i, 0]
                ey = dirs[j, 1] - dirs[i, 1]
                norm = math.sqrt(ex * ex + ey * ey)
                proj_points[m, 0] = qx
                proj_points[m, 1] = qy
                proj_dirs[m, 0] = ex / norm
                proj_dirs[m, 1] = ey / norm
                m += 1
            keep_x = result[0]
            keep_y = result[1]
            if _lp2(proj_points, proj_dirs, m, radius, -dirs[i, 1], dirs[i, 0], True,
                    result) < m:
                # cannot happen in exact arithmetic; keep the last result
                result[0] = keep_x
                result[1] = keep_y
            distance = _det(dirs[i, 0], dirs[i, 1], points[i, 0] - result[0],
                            points[i, 1] - result[1])


@numba.njit(cache=True)
def solve_lp(points, dirs, radius, opt_x, opt_y):
    """Eq. 6 for one drone: closest velocity to ``opt`` in the half-planes and the disc.

    Parameters
    ----------
    points, dirs : float arrays, shape (m, 2)
        The half-planes (permitted side left of ``dirs``), in the order they are added.
    radius : float
        Maximum horizontal speed, m/s.
    opt_x, opt_y : float
        Preferred velocity, m/s.

    Returns
    -------
    velocity : float array, shape (2,)
    feasible : bool
        False when the fallback (least largest penetration) was used.
    """
    m = points.shape[0]
    result = np.zeros(2)
    fail = _lp2(points, dirs, m, radius, opt_x, opt_y, False, result)
    if fail < m:
        _lp3(points, dirs, m, fail, radius, result, np.empty((m, 2)), np.empty((m, 2)))
        return result, False
    return result, True


@numba.njit(cache=True)
def _next_random(state):
    # xorshift64*: a cheap reproducible stream for the constraint order
    state ^= state >> np.uint64(12)
    state ^= state << np.uint64(25)
    state ^= state >> np.uint64(27)
    return state, state * np.uint64(2685821657736338717)


@numba.njit(cache=True)
def _wall_lines(x, y, walls, tau_wall, reach, points, dirs):
    """Hard half-planes keeping a drone at (x, y) inside ``walls`` for ``tau_wall`` s.

    ``walls`` = (x_lo, x_hi, y_lo, y_hi): where the drone's centre may go, m (inf/-inf for
    none). Each near wall gives ``v . n <= (distance to the wall) / tau_wall``: from inside,
    v = 0 satisfies them all, so together with the speed disc they are always feasible, and a
    step of at most ``tau_wall`` never crosses a wall. Returns how many lines were written.
    """
    m = 0
    if x - walls[0] < reach:
        points[m, 0] = (walls[0] - x) / tau_wall       # v_x >= (x_lo - x) / tau
        points[m, 1] = 0.0
        dirs[m, 0] = 0.0
        dirs[m, 1] = -1.0
        m += 1
    if walls[1] - x < reach:
        points[m, 0] = (walls[1] - x) / tau_wall       # v_x <= (x_hi - x) / tau
        points[m, 1] = 0.0
        dirs[m, 0] = 0.0
        dirs[m, 1] = 1.0
        m += 1
    if y - walls[2] < reach:
        points[m, 0] = 0.0
        points[m, 1] = (walls[2] - y) / tau_wall       # v_y >= (y_lo - y) / tau
        dirs[m, 0] = 1.0
        dirs[m, 1] = 0.0
        m += 1
    if walls[3] - y < reach:
        points[m, 0] = 0.0
        points[m, 1] = (walls[3] - y) / tau_wall       # v_y <= (y_hi - y) / tau
        dirs[m, 0] = -1.0
        dirs[m, 1] = 0.0
        m += 1
    return m


#: No walls, for :func:`orca_velocities`.
NO_WALLS = np.array([-np.inf, np.inf, -np.inf, np.inf])


@numba.njit(cache=True)
def orca_velocities(ph, vel, pref, vmax, pi, pj, lo, hi, r_sum, dt, order_seed, walls,
                    tau_wall):
    """New horizontal velocities of every drone for one planner step (Eqs. 3-6).

    Parameters
    ----------
    ph, vel, pref : float arrays, shape (n, 2)
        Horizontal positions (m), current and preferred velocities (m/s).
    vmax : float array, shape (n,)
        Maximum horizontal speed of each drone, m/s (the disc of Eq. 5).
    pi, pj : int64 arrays, shape (P,)
        Pairs that get a half-plane (vertical overlap within the horizon).
    lo, hi : float arrays, shape (P,)
        Their vertical-overlap windows (:func:`pair_windows`), s from now.
    r_sum : float
        ``r_i + r_j`` with the planning margin, m.
    dt : float
        Planner step, s.
    order_seed : int
        Seed of the random constraint order (expected-linear incremental LP).
    walls : float array, shape (4,)
        ``(x_lo, x_hi, y_lo, y_hi)`` the drones' centres must stay within, m; infinite for
        none (:data:`NO_WALLS`). They enter every drone's LP first as hard half-planes
        (:func:`_wall_lines`): ORCA itself knows no walls, and a room is small.
    tau_wall : float
        Time horizon of the walls, s.

    Returns
    -------
    new_vel : float array, shape (n, 2)
    infeasible : int
        How many drones needed the fallback LP.
    """
    n = ph.shape[0]
    count = pi.shape[0]
    degree = np.zeros(n + 1, dtype=np.int64)
    for k in range(count):
        degree[pi[k] + 1] += 1
        degree[pj[k] + 1] += 1
    offsets = np.cumsum(degree)
    fill = offsets[:-1].copy()
    points = np.empty((2 * count, 2))
    dirs = np.empty((2 * count, 2))
    for k in range(count):
        i = pi[k]
        j = pj[k]
        dx, dy, ux, uy = _pair_line(ph[j, 0] - ph[i, 0], ph[j, 1] - ph[i, 1],
                                    vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1],
                                    r_sum, hi[k], lo[k], dt)
        a = fill[i]
        points[a, 0] = vel[i, 0] + 0.5 * ux
        points[a, 1] = vel[i, 1] + 0.5 * uy
        dirs[a, 0] = dx
        dirs[a, 1] = dy
        fill[i] += 1
        b = fill[j]
        points[b, 0] = vel[j, 0] - 0.5 * ux
        points[b, 1] = vel[j, 1] - 0.5 * uy
        dirs[b, 0] = -dx
        dirs[b, 1] = -dy
        fill[j] += 1
    max_degree = 0
    for i in range(n):
        max_degree = max(max_degree, offsets[i + 1] - offsets[i])
    line_points = np.empty((max_degree + 4, 2))
    line_dirs = np.empty((max_degree + 4, 2))
    proj_points = np.empty((max_degree + 4, 2))
    proj_dirs = np.empty((max_degree + 4, 2))
    result = np.zeros(2)
    new_vel = np.empty((n, 2))
    state = np.uint64(order_seed) * np.uint64(6364136223846793005) + np.uint64(1442695040888963407)
    infeasible = 0
    for i in range(n):
        hard = _wall_lines(ph[i, 0], ph[i, 1], walls, tau_wall, vmax[i] * tau_wall,
                           line_points, line_dirs)
        m = hard + offsets[i + 1] - offsets[i]
        for k in range(hard, m):
            line_points[k, 0] = points[offsets[i] + k - hard, 0]
            line_points[k, 1] = points[offsets[i] + k - hard, 1]
            line_dirs[k, 0] = dirs[offsets[i] + k - hard, 0]
            line_dirs[k, 1] = dirs[offsets[i] + k - hard, 1]
        # random insertion order (Fisher-Yates) of the pair lines after the walls: expected
        # O(m) incremental LP
        for k in range(m - 1, hard, -1):
            state, draw = _next_random(state)
            r = hard + np.int64(draw % np.uint64(k - hard + 1))
            for c in range(2):
                t = line_points[k, c]
                line_points[k, c] = line_points[r, c]
                line_points[r, c] = t
                t = line_dirs[k, c]
                line_dirs[k, c] = line_dirs[r, c]
                line_dirs[r, c] = t
        fail = _lp2(line_points, line_dirs, m, vmax[i], pref[i, 0], pref[i, 1], False, result)
        if fail < m:
            infeasible += 1
            _lp3(line_points, line_dirs, m, fail, vmax[i], result, proj_points, proj_dirs,
                 hard)
        new_vel[i, 0] = result[0]
        new_vel[i, 1] = result[1]
    return new_vel, infeasible
