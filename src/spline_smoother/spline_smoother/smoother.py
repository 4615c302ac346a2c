"""Smooth a team's nominal paths into checked trajectories (Section 5 and Algorithm 4).

:func:`smooth_plan` runs the whole stage:

1. Fit every drone's CNUBS (:mod:`spline_smoother.cnubs`) over the nominal times. Drones that
   share the time grid share one QP setup (OSQP is set up once, then only q, l, u change).
2. Limitation of maneuver: if no spline meets the speed/acceleration bounds with hover ends
   in the nominal time (the QP is infeasible), or the flatness check (thrust and tilt from
   the acceleration with a fixed yaw, :mod:`formation_core.flatness`) fails somewhere, that
   part of the plan is slowed down for the WHOLE team by a time warp (nominal time ->
   plan time, piecewise linear, shared by every drone) and the team is re-fitted. A warp shared
   by everyone keeps the sequence of configurations of the nominal plan, hence its
   separation; only the speed changes.
3. Local refinement (Algorithm 4): the plan checker (:mod:`spline_smoother.checks`) is run over
   continuous time. For every conflicting pair, the conflict window (padded) of both drones is
   pulled toward the nominal path: their fit weights there are multiplied by ``refine_gain``
   and the window gets knots twice as dense, and only the control points whose support meets
   the window are re-solved; the rest of the trajectory is kept exactly. A pair that keeps
   conflicting after ``local_rounds`` such pulls has its window slowed down team-wide (as in
   2). Everything is bounded by ``refine_rounds``.
4. If the plan still fails the check, :class:`SmoothingError` is raised with the checker's
   report: an unsafe plan is never returned.

Times are seconds, positions metres (world ENU). No clock is read.
"""

from dataclasses import dataclass, field
import math

import numpy as np

from formation_core.bspline import BSplineCurve
from formation_core.flatness import GRAVITY, ActuatorLimits
from formation_core.model import Limits, Room, Vehicle

from spline_smoother import checks as checker
from spline_smoother.cnubs import (DEGREE, JERK_WEIGHT, KNOT_INTERVAL, POLYGON_SIDES,
                                   CnubsProblem, InfeasibleError, cnubs_knots)


#: Drones whose nominal paths come this much closer than the cylinder rule's distances to a
#: refined drone inside its window get side-keeping constraints too, m.
NEIGHBOUR_REACH = 0.5
#: Rounds of the limitation of maneuver (thrust and tilt) before the checker decides.
MANEUVER_ROUNDS = 4


class SmoothingError(ValueError):
    """The plan could not be made safe and flyable; ``check`` holds the last report.

    Parameters
    ----------
    message : str
        Why the plan was refused.
    check : spline_smoother.checks.PlanReport, optional
        The plan checker's last report (kept as :attr:`check`).
    notes : iterable of str, optional
        What the smoother tried (slow-downs), kept as the list :attr:`notes`.
    """

    def __init__(self, message, check=None, notes=()):
        super().__init__(message)
        self.check = check
        self.notes = list(notes)


@dataclass(frozen=True)
class SmootherOptions:
    """Tuning of :func:`smooth_plan`.

    Parameters
    ----------
    jerk_weight : float
        w of Eq. 14 (s^5).
    fit_weight : float
        Weight of each squared waypoint residual.
    knot_interval : float
        Spacing of the uniform knots, s.
    polygon_sides : int
        Sides of the polygon inscribed in the horizontal bound discs.
    refine_rounds : int
        Largest number of check-and-refine rounds (Algorithm 4's iterations).
    local_rounds : int
        Pulls of one pair toward the nominal before its window is slowed down instead.
    refine_gain : float
        Factor on the fit weights of a conflict window per pull.
    refine_pad : float
        Time added on each side of a conflict window, s.
    separation_margin : float
        Clearance beyond the cylinder rule that refinement's side-keeping constraints ask
        for, m.
    min_knot_interval : float
        Densest knot spacing local refinement may reach, s.
    time_scale_step : float
        Slow-down factor applied per limitation-of-maneuver step.
    max_time_scale : float
        Largest total slow-down of any part of the plan.
    check_dt : float
        Initial sampling step of the separation check, s.
    tolerance : float
        Accuracy of the reported minimum separation, m.
    """

    jerk_weight: float = JERK_WEIGHT
    fit_weight: float = 1.0
    knot_interval: float = KNOT_INTERVAL
    polygon_sides: int = POLYGON_SIDES
    refine_rounds: int = 12
    local_rounds: int = 3
    refine_gain: float = 10.0
    refine_pad: float = 1.0
    separation_margin: float = 0.01
    min_knot_interval: float = 0.125
    time_scale_step: float = 1.15
    max_time_scale: float = 4.0
    check_dt: float = checker.CHECK_DT
    tolerance: float = checker.TOLERANCE

    def __post_init__(self):
        for name in ('knot_interval', 'refine_gain', 'min_knot_interval', 'check_dt',
                     'tolerance'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f'{name} must be positive, got {value!r}')
        for name in ('jerk_weight', 'fit_weight', 'refine_pad', 'separation_margin'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f'{name} must be >= 0, got {value!r}')
        if self.fit_weight == 0:
            raise ValueError('fit_weight must be positive')
        if not self.time_scale_step > 1 or not self.max_time_scale >= 1:
            raise ValueError('time_scale_step must be > 1 and max_time_scale >= 1')
        for name in ('refine_rounds', 'local_rounds'):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 0:
                raise ValueError(f'{name} must be a non-negative integer, got {value!r}')


@dataclass
class SmoothResult:
    """What :func:`smooth_plan` produced.

    Parameters
    ----------
    curves : list of BSplineCurve
        One checked trajectory per drone (times from 0 s at the plan start).
    check : spline_smoother.checks.PlanReport
        The plan checker's report (``check.safe`` is True).
    plan_times : numpy.ndarray, shape (l,)
        Plan time of every nominal sample, s (the time warp; ``nominal_times`` scaled where
        maneuvers were slowed down).
    time_scale : float
        Largest local slow-down applied (1: none).
    rounds : int
        Refinement rounds used.
    notes : list of str
        What was done, in order (infeasible fits slowed down, pulls, warps).
    """

    curves: list
    check: dict
    plan_times: np.ndarray
    time_scale: float = 1.0
    rounds: int = 0
    notes: list = field(default_factory=list)

    @property
    def duration(self):
        """Length of the plan, s: the last plan time minus the first."""
        return float(self.plan_times[-1] - self.plan_times[0])


def _validate(times, positions):
    times = np.asarray(times, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if times.ndim != 1 or len(times) < 2:
        raise ValueError('the nominal plan needs at least 2 samples')
    if positions.ndim != 3 or positions.shape[0] != len(times) or positions.shape[2] != 3:
        raise ValueError(f'positions must have shape ({len(times)}, n, 3), got '
                         f'{positions.shape}')
    if positions.shape[1] < 1:
        raise ValueError('the nominal plan has no drone')
    if not np.all(np.isfinite(times)) or not np.all(np.isfinite(positions)):
        raise ValueError('the nominal plan contains NaN or infinite values')
    if np.any(np.diff(times) <= 0):
        raise ValueError('nominal times must be strictly increasing')
    return times, positions


def _window_mask(times, window):
    return (times >= window[0]) & (times <= window[1])


def _refined_knots(knots, window, min_interval):
    """``knots`` with the spans that meet ``window`` halved (not below ``min_interval``)."""
    inner = np.unique(knots)
    added = []
    for left, right in zip(inner[:-1], inner[1:]):
        if right > window[0] and left < window[1] and (right - left) / 2 >= min_interval - 1e-12:
            added.append(0.5 * (left + right))
    if not added:
        return knots, []
    return np.sort(np.concatenate([knots, added])), added


def insert_knots(curve, new_knots):
    """The same curve on a finer knot vector (Boehm's knot insertion), exactly.

    Parameters
    ----------
    curve : BSplineCurve
    new_knots : sequence of float
        Knots to insert, s, inside the domain.

    Returns
    -------
    BSplineCurve
    """
    knots, points, p = curve.knots.copy(), curve.control_points.copy(), curve.degree
    for u in sorted(new_knots):
        k = int(np.searchsorted(knots, u, side='right') - 1)
        new_points = np.empty((len(points) + 1, points.shape[1]))
        new_points[:k - p + 1] = points[:k - p + 1]
        for i in range(k - p + 1, k + 1):
            alpha = (u - knots[i]) / (knots[i + p] - knots[i])
            new_points[i] = (1 - alpha) * points[i - 1] + alpha * points[i]
        new_points[k + 1:] = points[k:]
        knots = np.insert(knots, k + 1, u)
        points = new_points
    return BSplineCurve(knots, points, p)


def _support_free(knots, window):
    """Control points whose support meets ``window``, hover ends excluded."""
    m = len(knots) - DEGREE - 1
    index = np.arange(m)
    left, right = knots[index], knots[index + DEGREE + 1]
    free = (right > window[0]) & (left < window[1])
    free[:DEGREE] = False
    free[m - DEGREE:] = False
    return free


class _Team:
    """The mutable state of one smoothing run."""

    def __init__(self, times, positions, limits, options, progress):
        self.nominal_times = times
        self.positions = positions
        self.limits = limits
        self.options = options
        self.progress = progress
        self.n = positions.shape[1]
        self.rate = np.ones(len(times) - 1)
        self.weights = np.full((self.n, len(times)), options.fit_weight)
        self.custom = np.zeros(self.n, dtype=bool)       # has weights of its own
        self.curves = [None] * self.n
        self.pulls = {}
        self.notes = []
        self.cap_windows = []           # nominal-time windows with actuator acceleration caps
        self.caps = (math.inf, math.inf)

    @property
    def plan_times(self):
        steps = np.diff(self.nominal_times) * self.rate
        return np.concatenate([[0.0], np.cumsum(steps)])

    def _problem(self, times, knots, weights, free=None, halfplanes=None):
        lim = self.limits
        caps = None
        if self.cap_windows:
            m = len(knots) - DEGREE - 1
            at = np.interp(knots[3:m + 1], times, self.nominal_times)   # accel CP times
            capped = np.zeros(m - 2, dtype=bool)
            for start, end in self.cap_windows:
                capped |= (at >= start) & (at <= end)
            caps = (np.where(capped, self.caps[0], np.inf), np.where(capped, self.caps[1], np.inf))
        return CnubsProblem(times, knots, lim.v_h, lim.a_h, lim.v_v, lim.a_v,
                            self.options.jerk_weight, weights, free,
                            self.options.polygon_sides, halfplanes=halfplanes,
                            accel_caps=caps)

    def to_nominal_time(self, window):
        """A plan-time window in nominal time (through the current warp)."""
        return tuple(np.interp(window, self.plan_times, self.nominal_times,
                               left=-math.inf, right=math.inf))

    def fit_all(self):
        """Fit every drone from scratch on the current time warp (drops local knots)."""
        times = self.plan_times
        uniform = cnubs_knots(times[-1], self.options.knot_interval)
        shared = None
        for drone in range(self.n):
            knots = uniform
            if self.custom[drone]:
                problem = self._problem(times, knots, self.weights[drone])
            else:
                if shared is None:
                    shared = self._problem(times, knots, self.weights[drone])
                problem = shared
            try:
                control = problem.solve(self.positions[:, drone])
            except InfeasibleError as error:
                error.drone = drone
                raise
            self.curves[drone] = BSplineCurve(knots, control)
            if self.progress is not None:
                self.progress('fit', drone + 1, self.n)

    def nominal_at(self, drone, at):
        """The nominal path of ``drone`` (linear between samples) at plan times ``at``."""
        times = self.plan_times
        path = self.positions[:, drone]
        return np.column_stack([np.interp(at, times, path[:, axis]) for axis in range(3)])

    def halfplanes(self, drone, window, partners, radius, half_height):
        """Side-keeping constraints of ``drone`` against each partner inside ``window``.

        At every check step of the window where the nominal pair overlaps vertically, the
        drone must stay at least ``2 radius + separation_margin`` beyond the partner's CURRENT
        position along the NOMINAL horizontal direction between them (the nominal is
        collision-free, so that side is the right one); where the nominal pair is vertically
        clear it must keep the nominal vertical order with ``2 half_height`` of clearance.
        """
        duration = self.plan_times[-1]
        lo, hi = max(window[0], 0.0), min(window[1], duration)
        if hi <= lo:
            return None
        at = np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / self.options.check_dt)) + 1))
        margin = self.options.separation_margin
        rows_t, rows_n, rows_b = [], [], []
        own = self.nominal_at(drone, at)
        for partner in partners:
            other = self.nominal_at(partner, at)
            current = self.curves[partner](at)
            delta = own - other
            dh = np.hypot(delta[:, 0], delta[:, 1])
            overlap = np.abs(delta[:, 2]) < 2 * half_height
            side = overlap & (dh > 1e-6)
            normal = np.zeros((len(at), 3))
            normal[side, :2] = delta[side, :2] / dh[side, None]
            offset = np.sum(normal * current, axis=1) + 2 * radius + margin
            rows_t.append(at[side])
            rows_n.append(normal[side])
            rows_b.append(offset[side])
            clear = ~overlap
            vertical = np.zeros((len(at), 3))
            vertical[clear, 2] = np.sign(delta[clear, 2])
            rows_t.append(at[clear])
            rows_n.append(vertical[clear])
            rows_b.append(vertical[clear, 2] * current[clear, 2] + 2 * half_height + margin)
        if not rows_t or sum(len(t) for t in rows_t) == 0:
            return None
        at = np.concatenate(rows_t)
        return at, np.concatenate(rows_n), np.concatenate(rows_b)

    def neighbours(self, drone, window, radius, half_height):
        """Drones whose nominal path comes near ``drone``'s inside ``window``."""
        times = self.plan_times
        inside = _window_mask(times, window)
        if not np.any(inside):
            return set()
        own = self.positions[inside, drone]                      # (s, 3)
        others = self.positions[inside]                          # (s, n, 3)
        delta = others - own[:, None, :]
        near = (np.hypot(delta[..., 0], delta[..., 1]) < 2 * radius + NEIGHBOUR_REACH) \
            & (np.abs(delta[..., 2]) < 2 * half_height + NEIGHBOUR_REACH)
        found = set(np.flatnonzero(np.any(near, axis=0)).tolist())
        found.discard(drone)
        return found

    def refit_window(self, drone, window, partners, radius, half_height):
        """Algorithm 4 for one drone: pull ``window`` (plan time) toward the nominal path.

        The fit weights of the window grow by ``refine_gain``, its knot spans are halved
        (down to ``min_knot_interval``; the current curve is carried over exactly by knot
        insertion), the drone keeps its nominal side of every partner (:meth:`halfplanes`),
        and only the control points whose support meets the window are re-solved.
        """
        times = self.plan_times
        options = self.options
        self.custom[drone] = True
        self.weights[drone, _window_mask(times, window)] *= options.refine_gain
        curve = self.curves[drone]
        _, added = _refined_knots(curve.knots, window, options.min_knot_interval)
        if added:
            curve = insert_knots(curve, added)
        free = _support_free(curve.knots, window)
        if not np.any(free):
            return False
        partners = sorted(set(partners) | self.neighbours(drone, window, radius, half_height))
        problem = self._problem(times, curve.knots, self.weights[drone], free,
                                self.halfplanes(drone, window, partners, radius, half_height))
        control = problem.solve(self.positions[:, drone], fixed_values=curve.control_points,
                                warm_start=curve.control_points)
        self.curves[drone] = BSplineCurve(curve.knots, control)
        return True

    def slow_down(self, window, factor=None):
        """Limitation of maneuver: stretch plan time by ``factor`` in ``window``.

        ``factor`` defaults to ``time_scale_step``; False when that would exceed
        ``max_time_scale`` somewhere (nothing is changed then).
        """
        factor = self.options.time_scale_step if factor is None else factor
        times = self.plan_times
        inside = (times[1:] > window[0]) & (times[:-1] < window[1])
        if not np.any(inside):
            inside[:] = True
        if np.max(self.rate[inside]) * factor > self.options.max_time_scale + 1e-9:
            return False
        self.rate[inside] *= factor
        return True


def _actuator_windows(curves, actuator, pad):
    """Plan-time windows where thrust or tilt leaves the actuator limits (exact)."""
    windows = []
    for curve in curves:
        stats = checker.actuator_extremes(curve)
        t = stats['vertex_times']
        bad = (stats['vertex_tilt'] > actuator.max_tilt) \
            | (stats['vertex_thrust'] > actuator.thrust_max)
        bad_segment = stats['segment_min_thrust'] < actuator.thrust_min
        for k in np.flatnonzero(bad):
            windows.append((t[k] - pad, t[k] + pad))
        for k in np.flatnonzero(bad_segment):
            windows.append((t[k] - pad, t[min(k + 1, len(t) - 1)] + pad))
    return windows


def minimum_time_scale(times, positions, limits, polygon_sides=POLYGON_SIDES):
    """Smallest uniform slow-down that hover ends can possibly need (a necessary condition).

    From rest to rest over a distance D with speed at most v and acceleration at most a
    takes at least ``D / v + v / a`` (the trapezoid), and the polygon bound lets the speed
    reach only ``v cos(pi / sides)`` in some directions. A nominal plan flown at full speed
    from its first step (what ORCA does) is shorter than that: it is slowed before fitting
    instead of after an infeasible QP.

    Parameters
    ----------
    times : numpy.ndarray, shape (l,)
        Nominal sample times, s.
    positions : numpy.ndarray, shape (l, n, 3)
        Nominal positions, m, world ENU.
    limits : formation_core.model.Limits
        Horizontal and vertical speed (m/s) and acceleration (m/s^2) limits.
    polygon_sides : int, optional
        Sides of the polygon that bounds the horizontal speed and acceleration.

    Returns
    -------
    float
        >= 1.
    """
    duration = float(times[-1] - times[0])
    delta = positions[-1] - positions[0]
    horizontal = float(np.max(np.hypot(delta[:, 0], delta[:, 1])))
    vertical = float(np.max(np.abs(delta[:, 2])))
    speed_h = limits.v_h * math.cos(math.pi / polygon_sides)
    need = 0.0
    if horizontal > 0:
        need = max(need, horizontal / speed_h + speed_h / limits.a_h)
    if vertical > 0:
        need = max(need, vertical / limits.v_v + limits.v_v / limits.a_v)
    return max(1.0, need / duration)


def actuator_caps(limits, actuator, gravity=GRAVITY):
    """Acceleration bounds that keep thrust and tilt inside ``actuator`` (the maneuver limits).

    With ``|a_z| <= a_v`` and ``|a_xy| <= a_h`` the tilt is at most ``atan(a_h / (g - a_v))``
    and the specific thrust within ``[g - a_v, hypot(a_h, g + a_v)]``.

    Parameters
    ----------
    limits : formation_core.model.Limits
        Horizontal and vertical speed (m/s) and acceleration (m/s^2) limits.
    actuator : formation_core.flatness.ActuatorLimits
        Tilt (rad) and specific thrust (m/s^2) limits of the airframe.
    gravity : float, optional
        Gravitational acceleration, m/s^2.

    Returns
    -------
    a_h, a_v : float
        m/s^2, never above ``limits.a_h`` and ``limits.a_v``.
    """
    a_v = min(limits.a_v, actuator.thrust_max - gravity, gravity - actuator.thrust_min)
    a_h = min(limits.a_h, (gravity - a_v) * math.tan(actuator.max_tilt),
              math.sqrt(max(actuator.thrust_max ** 2 - (gravity + a_v) ** 2, 0.0)))
    return a_h, a_v


def actuator_implied(limits, actuator, gravity=GRAVITY):
    """True when the acceleration bounds alone keep tilt and thrust inside ``actuator``.

    Parameters
    ----------
    limits, actuator, gravity
        As :func:`actuator_caps`.

    Returns
    -------
    bool
    """
    return actuator_caps(limits, actuator, gravity) == (limits.a_h, limits.a_v)


#: The library's default vehicle (as the nodes': ``formation_core.model.Vehicle()``).
VEHICLE = Vehicle()


def smooth_plan(times, positions, limits=Limits(), radius=VEHICLE.radius,
                half_height=VEHICLE.half_height,
                actuator=ActuatorLimits(), room=None, names=None, options=SmootherOptions(),
                progress=None, start_radius=None):
    """Smooth, check and refine a team's nominal plan.

    Parameters
    ----------
    times : array_like, shape (l,)
        Nominal sample times, s (the ORCA time list of Eq. 9).
    positions : array_like, shape (l, n, 3)
        Nominal waypoints of every drone, m, world ENU.
    limits : formation_core.model.Limits
        Speed and acceleration bounds (horizontal norm, vertical magnitude).
    radius : float
        Cylinder radius the plan must keep apart, m (default
        ``formation_core.model.Vehicle().radius``, 0.75 m).
    half_height : float
        Cylinder half-height, m (default ``Vehicle().half_height``).
    actuator : formation_core.flatness.ActuatorLimits or None
        Tilt and thrust limits checked with a fixed yaw; None skips the flatness check.
    room : formation_core.model.Room, optional
        Flight volume the trajectories must stay in.
    names : sequence of str, optional
        Drone names for messages.
    options : SmootherOptions
        Tuning.
    progress : callable, optional
        ``progress(stage, done, total)``, for a progress bar.
    start_radius : float, optional
        Physical radius, m: a pair starting inside the planning distance but at least
        ``2 start_radius`` apart horizontally must keep its start distance until it is clear
        of the planning distance (:func:`spline_smoother.checks.separation`); default none.

    Returns
    -------
    SmoothResult
        Trajectories start at t = 0 s and all end at ``result.duration``.

    Raises
    ------
    ValueError
        Malformed input.
    SmoothingError
        No safe, flyable plan within the bounded rounds (``error.check`` has the report).
    """
    times, positions = _validate(times, positions)
    if not isinstance(limits, Limits):
        limits = checker.as_limits(limits)
    n = positions.shape[1]
    names = [f'drone_{i}' for i in range(n)] if names is None else list(names)
    if len(names) != n:
        raise ValueError(f'{len(names)} drone names for {n} nominal paths')
    if room is not None and not isinstance(room, Room):
        room = Room.from_bounds(room)
    # the nominal plan was checked by its owner (orca_planner.checks, exact); what is checked
    # here, and only published when it passes, is the B-spline plan that will be flown
    team = _Team(times, positions, limits, options, progress)

    def check():
        return checker.check_plan(team.curves, radius, half_height, limits, room, names,
                                  positions[0], positions[-1], actuator, options.check_dt,
                                  options.tolerance, require_hover=True,
                                  start_radius=start_radius)

    def fit_feasible():
        """Fit everyone, slowing the whole plan while the QP is infeasible."""
        while True:
            try:
                team.fit_all()
                return
            except InfeasibleError as error:
                if not team.slow_down((-math.inf, math.inf)):
                    raise SmoothingError(
                        f'{names[error.drone]}: no trajectory within the speed and '
                        f'acceleration limits even {options.max_time_scale:g} times slower'
                    ) from None
                team.notes.append(f'{names[error.drone]} infeasible: whole plan slowed to '
                                  f'x{np.max(team.rate):.3g}')

    scale = minimum_time_scale(times, positions, limits, options.polygon_sides)
    if scale > 1.0:
        if not team.slow_down((-math.inf, math.inf), scale):
            raise SmoothingError(f'plan refused: hovering at both ends needs the plan '
                                 f'{scale:.3g} times slower, more than max_time_scale '
                                 f'{options.max_time_scale:g}')
        team.notes.append(f'hover ends need x{scale:.3g} the nominal time: whole plan slowed')
    fit_feasible()
    if actuator is not None and not actuator_implied(limits, actuator):
        team.caps = actuator_caps(limits, actuator)
        for _ in range(MANEUVER_ROUNDS):
            windows = _actuator_windows(team.curves, actuator, options.refine_pad)
            if not windows:
                break
            team.cap_windows.extend(team.to_nominal_time(window) for window in windows)
            for window in windows:
                team.slow_down(window)
            team.notes.append(f'{len(windows)} maneuvers beyond the thrust/tilt limits: '
                              f'acceleration capped at {team.caps[0]:.3g}/{team.caps[1]:.3g} '
                              f'm/s^2 there and slowed to x{np.max(team.rate):.3g}')
            fit_feasible()

    report = None
    for round_index in range(options.refine_rounds + 1):
        report = check()
        if progress is not None:
            total = options.refine_rounds + 1
            progress('check', total if report.safe else round_index + 1, total)
        if report.safe:
            return SmoothResult(list(team.curves), report, team.plan_times,
                                float(np.max(team.rate)), round_index, team.notes)
        if round_index == options.refine_rounds:
            break
        work = _refinement_work(report, options.refine_pad)
        if not work:
            break       # not a separation or room problem: refinement cannot help
        warp = []
        for drone, window, partners, pairs in work:
            if any(team.pulls.get(pair, 0) >= options.local_rounds for pair in pairs):
                warp.append(window)
                continue
            try:
                team.refit_window(drone, window, partners, radius, half_height)
            except InfeasibleError:
                warp.append(window)
        for pair in {pair for *_, pairs in work for pair in pairs}:
            team.pulls[pair] = team.pulls.get(pair, 0) + 1
        team.notes.append(f'round {round_index + 1}: pulled {len(work)} windows toward the '
                          'nominal paths')
        if warp:
            slowed = [team.slow_down(window) for window in warp]
            if not any(slowed):
                break
            team.pulls.clear()
            team.notes.append(f'round {round_index + 1}: slowed {sum(slowed)} conflict '
                              f'windows to x{np.max(team.rate):.3g}')
            fit_feasible()
    raise SmoothingError(f'plan refused: {report.message}', report, team.notes)


def _merge(windows):
    """Union of overlapping (start, end, partners, pairs) windows."""
    merged = []
    for start, end, partners, pairs in sorted(windows, key=lambda w: w[0]):
        if merged and start <= merged[-1][1]:
            last = merged[-1]
            merged[-1] = (last[0], max(last[1], end), last[2] | partners, last[3] | pairs)
        else:
            merged.append((start, end, set(partners), set(pairs)))
    return merged


def _refinement_work(report, pad):
    """(drone, plan-time window, partners, pairs) to refine, from a failed check."""
    per_drone = {}
    for window in report.windows:
        a, b = window.pair
        start, end = window.start - pad, window.end + pad
        for drone, partner in ((a, b), (b, a)):
            per_drone.setdefault(drone, []).append((start, end, {partner}, {(a, b)}))
    for drone in report.outside_room:
        per_drone.setdefault(drone, []).append((-math.inf, math.inf, set(), {('room', drone)}))
    work = []
    for drone in sorted(per_drone):
        for start, end, partners, pairs in _merge(per_drone[drone]):
            work.append((drone, (start, end), sorted(partners), pairs))
    return work
