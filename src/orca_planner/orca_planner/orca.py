"""Downwash-aware 3D ORCA nominal paths with synchronized arrival (Section 4 of the paper).

Each drone is a vertical cylinder (radius r, half-height h). Every step of ``dt`` both its
vertical and its horizontal velocity are planned. Vertically, its preferred motion is
Algorithm 2's (Eqs. 7-8, modified as in the paper: uniform, ending at the team's arrival time
t^H), cut by the top and bottom faces of the cylinder velocity obstacles
(:func:`core.vertical_velocities`): a drone horizontally within ``r_i + r_j`` (plus margin) of
a neighbour above or below it, vertically within reach inside the horizon, may not close that
gap; it holds its height or moves away, and steps aside when it must cross the neighbour's
layer. Horizontally it takes the velocity of Eq. 6, the one closest to its preferred velocity
among those permitted by the ORCA half-planes of its neighbours (Eqs. 1-4, responsibility
alpha = 1/2) and the maximum-speed disc (Eq. 5). A pair gets a half-plane only while the two
cylinders would overlap vertically within the horizon tau (computed exactly from the vertical
motion chosen), so a drone never passes over or under another within ``h_i + h_j``: downwash
is kept out, and drones at clearly different heights ignore each other.

Algorithm 3 (time compensation) holds every drone that arrives early at its goal until the
last one arrives, so all paths end together; if the horizontal arrival comes later than the
vertical one (and no drone was held at its height) the plan is made again with the vertical
motion stretched to it, so that, as in the paper, ``t^V = t^H``.

Beyond the paper: symmetric deadlocks are broken by the random vector of Algorithm 1 and a
right-hand bias for drones with neighbours; a deadlocked, late or unsafe run is retried with
a stronger bias and a wider margin; every plan returned has passed the exact continuous-time
check :func:`orca_planner.checks.conflicts`. See the package README.

Units: metres, seconds, m/s; world frame (ENU, z up). Time is simulated, never read from a
clock.
"""

from dataclasses import dataclass, field
import math

import numpy as np
from scipy.spatial import cKDTree

from formation_core import separation
from formation_core.model import NOMINAL_DT, Limits, Room, Vehicle
from formation_core.validate import non_negative, positive
from orca_planner import checks, core

#: Default time horizon of the velocity obstacles, s.
DEFAULT_TAU = 2.0
#: The library's default vehicle and limits (as the nodes': ``formation_core.model``).
VEHICLE, LIMITS = Vehicle(), Limits()
#: Default extra clearance the planner keeps on top of ``2 r`` and ``2 h``, m.
DEFAULT_MARGIN = 0.01
#: Default largest magnitude of the random perturbation of the preferred velocity, m/s.
DEFAULT_PERTURBATION = 0.01
#: Default right-hand bias of the preferred velocity near neighbours, fraction of its speed.
DEFAULT_BIAS = 0.25
#: Default goal tolerance epsilon_{g,p} of Algorithm 1, m.
DEFAULT_GOAL_TOLERANCE = 1e-3
#: How often the plan is made again to synchronize the vertical arrival with the horizontal.
MAX_ROUNDS = 4
#: A drone slower than this fraction of its preferred speed near neighbours is stalled and
#: gets twice the bias.
STALLED_SPEED = 0.5
#: Plan time without any travelling drone getting 1 cm closer to its goal that ends an
#: attempt as deadlocked, s.
STALL_TIME = 20.0
#: The attempts: (bias factor, extra margin as a fraction of r, horizon factor, slowdown).
#: A later attempt runs only when the one before deadlocked, hit the time limit or failed
#: the conflict check. The first three turn harder with a wider margin; the last ones look
#: less far ahead (tau / 2, no shorter than dt) or fly slower (every drone's preferred speed
#: set so that it arrives at ``slowdown`` times the straight-line time, the vertical profile
#: stretched the same), which untangles crowds at walls that the first ones cannot.
ATTEMPTS = ((1.0, 0.0, 1.0, 1.0), (2.0, 0.05, 1.0, 1.0), (4.0, 0.2, 1.0, 1.0),
            (1.0, 0.0, 0.5, 1.0), (1.0, 0.0, 1.0, 1.5), (2.0, 0.05, 0.5, 1.5),
            (1.0, 0.0, 1.0, 2.0))
#: Horizontal distance beyond ``r_i + r_j`` (with the margin) within which two drones still
#: count as one above the other for the vertical constraints, as a fraction of r.
STACK_GUARD = 0.05
#: Sidestep speed of a drone held at its height by a neighbour above or below it, as a
#: fraction of its preferred speed (half when its way to the goal already leads out).
SIDESTEP = 1.0


class PlanningError(RuntimeError):
    """The planner could not make a safe plan in time; the message names the drones.

    Parameters
    ----------
    message : str
        What went wrong, naming the drones.
    drones : iterable of int
        Indices of the drones concerned (kept as :attr:`drones`).
    time : float, optional
        Plan time of the conflict, s; None for a time-limit failure.

    Attributes
    ----------
    drones : list of int
        Indices of the drones concerned: those that did not reach their goals within the
        time limit, or the pair that still conflicted after every attempt.
    time : float or None
        Plan time of the conflict, s (None for a time-limit failure).
    """

    def __init__(self, message, drones, time=None):
        super().__init__(message)
        self.drones = [int(i) for i in drones]
        self.time = time


@dataclass
class PlanResult:
    """A plan and how it was made.

    Parameters
    ----------
    times : numpy.ndarray, shape (T,)
        Sample times ``k * dt``, s (Eq. 9).
    positions : numpy.ndarray, shape (T, n, 3)
        Waypoints, m; the last sample is exactly the goals.
    transition_duration : float
        Time at which every drone is at its goal, s (``times[-1]``).
    vertical_duration : float
        Time at which the uniform vertical motion ends, s (equal to the transition duration
        once the arrival is synchronized).
    arrival_times : numpy.ndarray, shape (n,)
        Horizontal arrival time t_i^H of each drone, s (from then on it holds its goal).
    rounds : int
        Which run of the vertical/horizontal synchronization the plan is (1: the first).
    steps : int
        Planner steps simulated, over every run and attempt.
    agent_steps : int
        ``steps * n``: the unit of the per-agent-step cost.
    fallback_steps : int
        Drone-steps in which the half-planes had no common velocity and the least-penetration
        fallback was used.
    margin : float
        Clearance kept on top of ``2 r`` and ``2 h`` by the plan returned, m.
    held_steps : int
        Drone-steps of the plan returned in which a drone was held at its height (or moved
        away) because a neighbour was above or below it (:func:`core.vertical_velocities`).
    """

    times: np.ndarray
    positions: np.ndarray
    transition_duration: float
    vertical_duration: float
    arrival_times: np.ndarray
    rounds: int
    steps: int
    agent_steps: int
    fallback_steps: int
    margin: float
    held_steps: int = 0


@dataclass
class _Settings:
    dt: float
    tau: float
    r_sum: float
    h_sum: float
    vmax: np.ndarray
    speeds: np.ndarray
    bias: float
    perturbation: float
    tolerance: float
    seed: int
    time_limit: float
    names: list
    walls: np.ndarray = field(default_factory=core.NO_WALLS.copy)
    v_v: float = math.inf
    guard: float = 0.0
    vertical: bool = True    # plan the vertical motion (False: Algorithm 2's profile alone)
    start_radius: float = None   # physical radius of close start pairs (checks.conflicts)
    steps: int = 0           # counters over every run made with these settings
    fallback_steps: int = 0


def _drone_list(names, indices):
    shown = [names[i] for i in indices[:10]]
    more = f' and {len(indices) - 10} more' if len(indices) > 10 else ''
    return ', '.join(shown) + more


def _trapezoid(distance, v_max, a_max):
    """Shortest time over ``distance`` from rest to rest at speed and acceleration limits."""
    distance = np.abs(distance)
    ramp = v_max * v_max / a_max
    return np.where(distance >= ramp, distance / v_max + v_max / a_max,
                    2.0 * np.sqrt(distance / a_max))


def straight_line_bound(starts, goals, v_h, a_h, v_v, a_v):
    """The straight-line lower bound of a switch's duration, s.

    Each drone flies its straight leg, the horizontal and the vertical part each from rest
    to rest with a trapezoidal speed profile at the limits (triangular when too short to
    reach the speed limit); the slowest drone sets the bound. No plan that keeps the limits
    can be shorter (a smoothed plan, which keeps the acceleration limits too, is at least
    this long).

    Parameters
    ----------
    starts, goals : array_like, shape (n, 3)
        m, world frame.
    v_h, a_h, v_v, a_v : float
        Horizontal and vertical speed (m/s) and acceleration (m/s^2) limits.

    Returns
    -------
    float
    """
    delta = np.asarray(goals, dtype=float) - np.asarray(starts, dtype=float)
    times = np.maximum(_trapezoid(np.hypot(delta[:, 0], delta[:, 1]), v_h, a_h),
                       _trapezoid(delta[:, 2], v_v, a_v))
    return float(times.max()) if len(times) else 0.0


def minimum_times(starts, goals, v_h, v_v):
    """Shortest straight-line transition time of each drone, s (Eq. 8 with separate limits).

    ``max(|g^H - p^H| / v_h, |g^V - p^V| / v_v)``.

    Parameters
    ----------
    starts, goals : array_like, shape (n, 3)
        Start and goal positions, m, world ENU.
    v_h : float
        Horizontal speed limit, m/s.
    v_v : float
        Vertical speed limit, m/s.

    Returns
    -------
    numpy.ndarray, shape (n,)
        s.
    """
    delta = np.asarray(goals, dtype=float) - np.asarray(starts, dtype=float)
    return np.maximum(np.hypot(delta[:, 0], delta[:, 1]) / v_h, np.abs(delta[:, 2]) / v_v)


def endpoint_slack(points, radius, half_height, reach, exclude=None):
    """Largest planning margin a configuration allows, m (``inf`` when no pair is near).

    The planner keeps ``2 r + margin`` horizontally or ``2 h + margin`` vertically between
    drones; at their starts and goals they cannot be farther apart than they are, so the
    margin may not exceed ``max(d_h - 2 r, d_v - 2 h)`` of any pair there. Pairs more than
    ``2 r + reach`` apart horizontally, and the pairs ``exclude = (i, j)`` (close start
    pairs), are not examined.

    Parameters
    ----------
    points : numpy.ndarray, shape (n, 3)
        The configuration (starts or goals), m, world ENU.
    radius : float
        Cylinder radius r, m.
    half_height : float
        Cylinder half-height h, m.
    reach : float
        Margin up to which pairs are examined, m: pairs farther than ``2 r + reach``
        horizontally are skipped.
    exclude : tuple of two int arrays, optional
        Pairs ``(i, j)`` left out (close start pairs); None: none.

    Returns
    -------
    float
        m.
    """
    i, j = separation.candidate_pairs(points, 2.0 * radius + reach)
    if exclude is not None and len(exclude[0]):
        n = len(points)
        keep = ~np.isin(i * n + j, np.asarray(exclude[0]) * n + np.asarray(exclude[1]))
        i, j = i[keep], j[keep]
    if len(i) == 0:
        return math.inf
    dh, dv = separation.pair_distances(points, (i, j))
    return float(np.min(np.maximum(dh - 2.0 * radius, dv - 2.0 * half_height)))


def vertical_profile(z_start, z_goal, steps, total):
    """Algorithm 2 (modified to the team arrival): heights at steps ``0 .. total``, m.

    Uniform motion from ``z_start`` to ``z_goal`` over ``steps`` steps, then holding.

    Parameters
    ----------
    z_start : numpy.ndarray, shape (n,)
        Start heights, m.
    z_goal : numpy.ndarray, shape (n,)
        Goal heights, m.
    steps : int or numpy.ndarray of int, shape (n,)
        Steps each drone takes to reach its goal height (at least 1).
    total : int
        Last step of the profile.

    Returns
    -------
    numpy.ndarray, shape (total + 1, n)
    """
    k = np.minimum(np.arange(total + 1), steps)[:, None]
    heights = z_start + (z_goal - z_start) * (k / steps)
    heights[k[:, 0] >= steps] = z_goal
    return heights


def _tie_direction(seed):
    """Sidestep direction of two drones exactly above one another (deterministic in seed)."""
    angle = 2.0 * math.pi * ((seed * 0.6180339887498949) % 1.0)
    return math.cos(angle), math.sin(angle)


def _simulate(start_h, goal_h, z_start, z_goal, steps_v, cfg):
    """One ORCA run (Algorithm 1 for all drones, the vertical motion planned with it).

    Every step each drone's preferred vertical velocity follows Algorithm 2's uniform
    profile ending at step ``steps_v`` (a drone held back catches up at ``v_v``); the
    vertical constraints of :func:`core.vertical_velocities` cut it; the horizontal ORCA step
    then sees the vertical motion chosen (:func:`core.pair_windows`). A drone that is never
    held moves exactly as Algorithm 2 prescribes.

    Returns the horizontal positions (K + 1, n, 2), the heights (K + 1, n), K, the arrival
    times (s), how many drone-steps were held and the last step at which a height changed.
    """
    n = len(start_h)
    dt = cfg.dt
    rng = np.random.default_rng(cfg.seed)
    vz_u = (z_goal - z_start) / (steps_v * dt)
    speed_sum = 2.0 * float(cfg.vmax.max())
    reach = cfg.r_sum + speed_sum * cfg.tau
    tie_x, tie_y = _tie_direction(cfg.seed)
    position = start_h.copy()
    velocity = np.zeros((n, 2))
    history = [position.copy()]
    z = z_start.copy()
    heights = [z.copy()]
    on_profile = np.ones(n, dtype=bool)      # still exactly on Algorithm 2's profile
    climbing = np.zeros(n, dtype=bool)
    arrived_at = np.full(n, -1, dtype=np.int64)
    best = np.hypot(*(goal_h - position).T)
    progress_at = np.zeros(n, dtype=np.int64)
    stall_steps = math.ceil(STALL_TIME / dt)
    held_steps = 0
    last_change = 0
    k = 0
    while True:
        travelling, farthest, last_progress = core.track_progress(
            position, goal_h, z, z_goal, cfg.tolerance, best, progress_at, arrived_at, k,
            climbing)
        if k >= steps_v and travelling == 0:
            break
        if travelling and (k * dt >= cfg.time_limit - 1e-9 or k - last_progress >= stall_steps):
            late = np.flatnonzero(arrived_at < 0)
            if k * dt >= cfg.time_limit - 1e-9:
                reason = f'within the time limit of {cfg.time_limit:g} s'
            else:
                reason = (f'(deadlocked: no progress for {STALL_TIME:g} s of plan time at '
                          f't = {k * dt:.2f} s)')
            raise PlanningError(
                f'{_drone_list(cfg.names, late)} did not reach '
                f'{"its goal" if len(late) == 1 else "their goals"} {reason}, still up to '
                f'{farthest:.2f} m away', late)
        pairs = cKDTree(position).query_pairs(reach, output_type='ndarray')
        pi = np.ascontiguousarray(pairs[:, 0], dtype=np.int64)
        pj = np.ascontiguousarray(pairs[:, 1], dtype=np.int64)
        # vertical: Algorithm 2's profile is the preferred motion ...
        after = min(k + 1, steps_v)
        target = z_goal if after >= steps_v else z_start + (z_goal - z_start) * (after / steps_v)
        vz_pref = np.where(on_profile, vz_u if k < steps_v else 0.0,
                           np.clip((target - z) / dt, -cfg.v_v, cfg.v_v))
        # ... cut by the top and bottom faces of the cylinder VOs
        vz, side, leave, cut = (vz_pref, np.zeros((n, 2)), np.zeros(n, dtype=bool),
                                np.zeros(n, dtype=bool)) if not cfg.vertical else \
            core.vertical_velocities(
            pi, pj, position, z, vz_pref, z_goal, goal_h, cfg.speeds, cfg.v_v, cfg.r_sum,
            cfg.h_sum, cfg.tau, cfg.guard, SIDESTEP, tie_x, tie_y)
        held_steps += int(np.count_nonzero(cut))
        on_profile &= ~cut
        # a drone that is not held reaches its target exactly (on the profile, or back on it)
        reached = ~cut & (np.abs(target - z) <= cfg.v_v * dt + 1e-12)
        z_next = np.where(on_profile | reached, target, z + vz * dt)
        # the horizontal step sees the vertical motion chosen: on the profile exactly as
        # Algorithm 2 prescribes it, otherwise this step's velocity held to the goal height
        z_window = np.where(on_profile, z_start + vz_u * (min(k, steps_v) * dt), z)
        vz_window = np.where(on_profile, vz_u, vz)
        with np.errstate(divide='ignore', invalid='ignore'):
            t_off = np.where(vz != 0.0, np.abs(z_goal - z) / np.abs(vz), 0.0)
        t_end = np.where(on_profile, max(steps_v - k, 0) * dt, t_off)
        ki, kj, lo, hi = core.pair_windows(pi, pj, position, z_window, vz_window, t_end,
                                           cfg.tau, cfg.h_sum, cfg.r_sum, speed_sum)
        pref = core.preferred_velocities(position, goal_h, velocity, cfg.speeds, dt,
                                         cfg.perturbation, rng.random((n, 2)), cfg.bias,
                                         STALLED_SPEED, ki, kj, k == 0, side, leave)
        velocity, infeasible = core.orca_velocities(position, velocity, pref, cfg.vmax, ki, kj,
                                                    lo, hi, cfg.r_sum, dt,
                                                    cfg.seed * 1_000_003 + k, cfg.walls,
                                                    cfg.tau)
        cfg.fallback_steps += infeasible
        cfg.steps += 1
        position = position + velocity * dt
        history.append(position)
        climbing = np.abs(z_goal - z_next) < np.abs(z_goal - z)
        if np.any(z_next != z):
            last_change = k + 1
        z = z_next
        heights.append(z)
        k += 1
    return np.array(history), np.array(heights), k, arrived_at * dt, held_steps, last_change


def _unsafe(found, names, margin):
    first = found[0]
    i, j, t, dh, dv = first.i, first.j, first.t, first.horizontal, first.vertical
    return PlanningError(
        f'no collision-free plan: {names[i]} and {names[j]} still come {dh:.3f} m apart '
        f'horizontally and {dv:.3f} m vertically at t = {t:.2f} s with a margin of '
        f'{margin:.3f} m (the goals or starts are too crowded for ORCA; spread them or give '
        'the drones different heights)', [i, j], t)


def _better(end, vertical_end, best_end, best_vertical_end):
    """Whether a run ending at step ``end`` beats the best so far: shorter, then better
    synchronized."""
    return (end, end - vertical_end) < (best_end, best_end - best_vertical_end)


def _synchronized(starts, goals, target, cfg, radius, half_height, margin):
    """Algorithms 1-3 with t^V = t^H where the vertical motion is Algorithm 2's, checked.

    ORCA runs until the vertical and horizontal arrivals agree: while no drone is held at
    its height, the vertical motion is Algorithm 2's uniform profile, and a run whose
    horizontal arrival lags it is made again with the profile stretched to that arrival.
    A run in which some drone was held plans its vertical motion itself (the held drones
    catch up at ``v_v``): stretching the profile cannot make it earlier, so it is the last.
    Every run is a consistent plan (it was simulated with exactly its heights), so the run
    kept is the best-synchronized one that passes :func:`checks.conflicts`. Returns its
    positions, last step, vertical steps, arrival times, number of runs and held
    drone-steps; raises the last failure when no run was safe.
    """
    start_h, goal_h = starts[:, :2].copy(), goals[:, :2].copy()
    steps_v = max(1, math.ceil(target / cfg.dt - 1e-9))
    flat = np.all(goals[:, 2] == starts[:, 2])
    best = failure = None
    for rounds in range(1, MAX_ROUNDS + 1):
        try:
            horizontal, heights, end, arrivals, held, last_change = _simulate(
                start_h, goal_h, starts[:, 2], goals[:, 2], steps_v, cfg)
        except PlanningError as error:
            failure = error
            break
        if flat:
            # no vertical motion: the heights do not depend on t^V, this run is the plan
            steps_v = end
        horizontal[-1] = goal_h
        positions = np.concatenate([horizontal, heights[:, :, None]], axis=2)
        vertical_end = max(steps_v, last_change)
        # ORCA is collision-free while every drone's half-planes have a common point; the
        # least-penetration fallback can cut into the margin: never keep an unsafe run
        found = checks.conflicts(cfg.dt * np.arange(end + 1), positions, radius, half_height,
                                 cfg.start_radius)
        if found:
            failure = _unsafe(found, cfg.names, margin)
        elif best is None or _better(end, vertical_end, best[1], best[2]):
            best = (positions, end, vertical_end, arrivals, rounds, held)
        if end == steps_v or held:
            break
        # horizontal arrival later than the vertical one: stretch the vertical motion to it
        # (if it never catches up, the best run has a vertical motion that ends earlier)
        stretched = min(end if rounds == 1 else math.ceil(end * 1.05),
                        math.floor(cfg.time_limit / cfg.dt + 1e-9))
        if stretched <= steps_v:
            break  # the time limit leaves no room to stretch it further
        steps_v = stretched
    if best is None:
        raise failure
    return best


#: How far inside ``Room.fits`` the walls keep the drones' centres, m (rounding).
WALL_CLEARANCE = 0.005


def _walls(room, radius, starts, goals, names, start_radius):
    """The wall box of :func:`core.orca_velocities` for ``room`` (None: no walls).

    Goals must keep ``radius`` from the walls; starts only ``start_radius`` (a drone that has
    drifted inside the planning radius of a wall, but not into its physical radius, flies
    away from it: its wall half-planes demand it, at ``(radius - distance) / tau``). The box
    keeps the drones' centres ``WALL_CLEARANCE`` inside ``radius``, but always reaches the
    goals.
    """
    if room is None:
        return core.NO_WALLS
    if not isinstance(room, Room):
        room = Room.from_bounds(room)
    inset = radius + WALL_CLEARANCE
    walls = np.array([room.x_min + inset, room.x_max - inset,
                      room.y_min + inset, room.y_max - inset])
    if walls[0] >= walls[1] or walls[2] >= walls[3]:
        raise ValueError(f'the room {list(room.bounds)} is too small for drones of radius '
                         f'{radius} m')
    for label, points, keep in (('start', starts, start_radius), ('goal', goals, radius)):
        outside = ~room.fits(points, keep)
        if np.any(outside):
            i = int(np.flatnonzero(outside)[0])
            raise PlanningError(f'the {label} of {names[i]} {points[i].round(3).tolist()} is '
                                f'not inside the room {list(room.bounds)} less '
                                + (f'the radius {radius:g} m' if keep == radius else
                                   f'{keep:g} m (the physical radius)')
                                + ' from the walls', [i])
    walls[0] = min(walls[0], goals[:, 0].min())
    walls[1] = max(walls[1], goals[:, 0].max())
    walls[2] = min(walls[2], goals[:, 1].min())
    walls[3] = max(walls[3], goals[:, 1].max())
    return walls


def plan_detailed(starts, goals, radius=VEHICLE.radius, half_height=VEHICLE.half_height,
                  v_h=LIMITS.v_h, v_v=LIMITS.v_v, dt=NOMINAL_DT, tau=DEFAULT_TAU, seed=0, *,
                  time_limit=None, arrival_time=0.0, pref_speed=None, margin=DEFAULT_MARGIN,
                  perturbation=DEFAULT_PERTURBATION, bias=DEFAULT_BIAS,
                  goal_tolerance=DEFAULT_GOAL_TOLERANCE, names=None, room=None,
                  start_radius=None):
    """:func:`plan`, returning a :class:`PlanResult` (the plan and how it was made).

    Parameters
    ----------
    starts : array_like, shape (n, 3)
        Current positions, m, world frame (ENU).
    goals : array_like, shape (n, 3)
        Assigned goals, m; drone i flies from ``starts[i]`` to ``goals[i]``.
    radius : float
        Cylinder radius r, m (default ``formation_core.model.Vehicle().radius``).
    half_height : float
        Cylinder half-height h, m (default ``Vehicle().half_height``).
    v_h : float
        Horizontal speed norm limit, m/s (default ``Limits().v_h``).
    v_v : float
        Vertical speed limit, m/s (default ``Limits().v_v``).
    dt : float
        Planner step and sample spacing, s.
    tau : float
        Time horizon of the velocity obstacles, s.
    seed : int
        Seed of the preferred-velocity perturbation.
    time_limit : float, optional
        s of plan time (default ``3 T + 30``, T the straight-line time).
    arrival_time : float
        Requested transition time, s (0: as fast as the limits allow).
    pref_speed : float, optional
        Preferred horizontal speed, m/s (default ``v_h``).
    margin : float
        Clearance kept on top of ``2 r`` and ``2 h``, m.
    perturbation : float
        Largest random vector added to the preferred velocity, m/s.
    bias : float
        Right-hand bias near neighbours, fraction of the speed.
    goal_tolerance : float
        Distance at which a goal counts as reached, m.
    names : sequence of str, optional
        Drone names for error messages only (default ``drone <i>``).
    room : formation_core.model.Room or sequence of 6 floats, optional
        Walls the cylinders stay inside (default none).
    start_radius : float, optional
        How close to a wall or (``2 start_radius``) to each other starts may be, m
        (default ``radius``).

    Returns
    -------
    PlanResult
    """
    radius = positive('radius', radius)
    half_height = positive('half_height', half_height)
    v_h = positive('v_h', v_h)
    v_v = positive('v_v', v_v)
    dt = positive('dt', dt)
    tau = positive('tau', tau)
    if tau < dt:
        raise ValueError(f'tau ({tau} s) must be at least dt ({dt} s): the velocity obstacles '
                         'must cover a whole step')
    margin = non_negative('margin', margin)
    perturbation = non_negative('perturbation', perturbation)
    bias = non_negative('bias', bias)
    goal_tolerance = positive('goal_tolerance', goal_tolerance)
    arrival_time = non_negative('arrival_time', arrival_time)
    pref_speed = v_h if pref_speed is None else positive('pref_speed', pref_speed)
    if pref_speed > v_h:
        raise ValueError(f'pref_speed {pref_speed} exceeds the horizontal limit v_h {v_h}')
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f'seed must be a non-negative integer, got {seed!r}')
    start_radius = radius if start_radius is None else min(
        positive('start_radius', start_radius), radius)
    starts, goals = checks.check_endpoints(starts, goals, radius, half_height, names,
                                           start_radius)
    n = len(starts)
    names = [f'drone {i}' for i in range(n)] if names is None else list(names)
    walls = _walls(room, radius, starts, goals, names, start_radius)
    dist_h = np.hypot(*(goals[:, :2] - starts[:, :2]).T)
    fastest = minimum_times(starts, goals, pref_speed, v_v)
    target = max(float(fastest.max()), arrival_time)
    if time_limit is None:
        time_limit = 3.0 * target + 30.0
    time_limit = positive('time_limit', time_limit)
    if target > time_limit:
        late = np.flatnonzero(np.maximum(fastest, arrival_time) > time_limit)
        raise PlanningError(
            f'{_drone_list(names, late)} cannot reach '
            f'{"its goal" if len(late) == 1 else "their goals"} within the time limit of '
            f'{time_limit:g} s (needs {target:.2f} s at the speed limits)', late)
    widest = margin + max(attempt[1] for attempt in ATTEMPTS) * radius
    # close start pairs (inside the planning distance) leave no margin at the start; they
    # separate first, so they do not limit the margin kept once they are clear
    close = separation.close_starts(starts, radius, half_height, start_radius)[:2]
    slack = max(0.0, min(endpoint_slack(starts, radius, half_height, widest, close),
                         endpoint_slack(goals, radius, half_height, widest)))
    shared = (starts, goals, radius, half_height, v_h, v_v, dt, tau, seed, time_limit,
              arrival_time, pref_speed, margin, perturbation, bias, goal_tolerance, names,
              walls, target, dist_h, slack, start_radius)
    try:
        result, failure = _attempts(*shared, True), None
    except PlanningError as error:
        result, failure = None, error
    if result is not None and not result.held_steps:
        return result    # nobody held: exactly the motion of the paper's Algorithm 2
    # some drone was held at its height (or no plan): the paper's prescribed vertical motion
    # may give a plan that is as short, safe, and never closes a gap to a stacked neighbour
    # (checks.stacked_closing); if so, it is kept (flat and random sets plan as before)
    try:
        prescribed = _attempts(*shared, False)
    except PlanningError:
        prescribed = None
    if (prescribed is not None
            and (result is None or prescribed.transition_duration <= result.transition_duration)
            and not checks.stacked_closing(prescribed.positions, radius, half_height)):
        return prescribed
    if result is None:
        raise failure
    return result


def _attempts(starts, goals, radius, half_height, v_h, v_v, dt, tau, seed, time_limit,
              arrival_time, pref_speed, margin, perturbation, bias, goal_tolerance, names,
              walls, target, dist_h, slack, start_radius, vertical):
    """The attempts of :func:`plan_detailed`, with the vertical motion planned or not."""
    n = len(starts)
    total_steps = total_fallback = 0
    failure = None
    for bias_factor, extra, tau_factor, slowdown in ATTEMPTS:
        # at most half the margin the goals and starts leave: drones must reach them
        used = min(margin + extra * radius, 0.5 * slack)
        arrival = (min(max(arrival_time, slowdown * target), time_limit) if slowdown > 1.0
                   else arrival_time)
        attempt_target = min(max(target, arrival), time_limit)
        speeds = np.full(n, pref_speed)
        if arrival > 0.0:
            speeds = np.minimum(pref_speed, np.maximum(dist_h / arrival, 1e-3))
        cfg = _Settings(dt, max(dt, tau * tau_factor), 2.0 * radius + used,
                        2.0 * half_height + used, np.full(n, v_h), speeds, bias * bias_factor,
                        perturbation, goal_tolerance, int(seed), time_limit, names, walls, v_v,
                        STACK_GUARD * radius, vertical, start_radius)
        try:
            positions, end, steps_v, arrivals, rounds, held = _synchronized(
                starts, goals, attempt_target, cfg, radius, half_height, used)
        except PlanningError as error:
            # deadlocked, out of time or unsafe: try again turning harder, with more margin,
            # looking less far ahead or flying slower
            failure = error
            continue
        finally:
            total_steps += cfg.steps
            total_fallback += cfg.fallback_steps
        times = dt * np.arange(end + 1)
        return PlanResult(times, positions, float(times[-1]), steps_v * dt, arrivals, rounds,
                          total_steps, total_steps * n, total_fallback, used, held)
    raise PlanningError(f'{failure} (after {len(ATTEMPTS)} attempts: turning harder with a '
                        'wider margin, looking less far ahead, flying slower)', failure.drones,
                        failure.time)


def plan(starts, goals, radius=VEHICLE.radius, half_height=VEHICLE.half_height,
         v_h=LIMITS.v_h, v_v=LIMITS.v_v, dt=NOMINAL_DT, tau=DEFAULT_TAU, seed=0, **options):
    """Collision-free nominal paths from ``starts`` to ``goals`` (Algorithms 1-3, Eq. 9).

    Parameters
    ----------
    starts, goals : array_like, shape (n, 3)
        Current positions and assigned goals, m, world frame (ENU); drone i flies from
        ``starts[i]`` to ``goals[i]``. Starts must be distinct and neither set may break the
        cylinder rule.
    radius : float
        Cylinder radius r of every drone, m (default ``formation_core.model.Vehicle()``:
        0.75 m, the radius flown in the room; the paper's studies use 1 m).
    half_height : float
        Cylinder half-height h (downwash), m: two drones need ``2 h`` of vertical clearance to
        pass over each other.
    v_h, v_v : float
        Horizontal speed norm and vertical speed limits, m/s.
    dt : float
        Planner step and sample spacing, s.
    tau : float
        Time horizon of the velocity obstacles, s.
    seed : int
        Seed of the preferred-velocity perturbation: the same inputs and seed give the same
        plan.
    **options : keyword arguments
        Keyword-only refinements: ``time_limit`` (s of plan time; default ``3 T + 30`` with T
        the straight-line time), ``arrival_time`` (s, requested transition time, 0 = as fast
        as the limits allow), ``pref_speed`` (m/s, Algorithm 1's preferred horizontal speed,
        default ``v_h``), ``margin`` (m of clearance kept on top of ``2 r`` and ``2 h``),
        ``perturbation`` (m/s, largest random vector d_i^H), ``bias`` (right-hand bias near
        neighbours, fraction of the speed), ``goal_tolerance`` (m, epsilon_{g,p}), ``names``
        (drone names for messages), ``room`` (a ``formation_core.model.Room`` or its six
        bounds: walls the drones' cylinders stay inside, as hard half-planes in every drone's
        LP; default none), ``start_radius`` (m, default ``radius``: how close to a wall a
        start may be; a drone starting between ``start_radius`` and ``radius`` from a wall,
        for example one that drifted while hovering, flies away from it first).

    Returns
    -------
    times : numpy.ndarray, shape (T,)
        ``k * dt``, s.
    positions : numpy.ndarray, shape (T, n, 3)
        Waypoints, m: ``positions[0]`` are the starts, ``positions[-1]`` exactly the goals,
        and every drone moves on straight segments at constant velocity between samples.

    Raises
    ------
    ValueError
        Bad inputs (shapes, non-finite values, coincident starts, starts or goals closer than
        the vehicles allow, non-positive parameters).
    PlanningError
        Some drones did not reach their goals within the time limit, or the plan still broke
        the cylinder rule after the attempts with wider margins (named in the message). A
        plan that is returned has passed :func:`orca_planner.checks.conflicts`.
    """
    result = plan_detailed(starts, goals, radius, half_height, v_h, v_v, dt, tau, seed,
                           **options)
    return result.times, result.positions
