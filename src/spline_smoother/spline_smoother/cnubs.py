"""Min-jerk clamped normalized uniform cubic B-spline (CNUBS) fit: the QP of Eqs. 14-18.

One drone's trajectory is a clamped cubic B-spline ``p(t) = sum_k c_k N_k(t)`` over the knot
vector ``[0, 0, 0, 0, 1, ..., m, m, m, m]`` scaled to seconds. Its control points minimise

    w_j * integral |p'''(t)|^2 dt + sum_k w_k |p(t_k) - p_k|^2                (Eq. 14/16)

over the nominal waypoints ``p_k`` at times ``t_k``, where the jerk Gram matrix
``G = D3^T diag(span lengths) D3`` is exact (the jerk of a cubic is constant on every knot span,
so the integral is a finite sum; no quadrature), subject to

* the hover boundary conditions of Eq. 18: the first and the last three control points equal
  the start and end positions (position reached, velocity and acceleration zero). They are
  eliminated from the QP, so they hold exactly rather than to the solver tolerance;
* the derivative bounds of Eq. 17, on the control points of the velocity and acceleration
  curves (``K1 c`` and ``K2 c``). By the convex hull property a bound on the derivative control
  points is a bound on the continuous derivative curve. Horizontally the derivative control
  points are kept inside a regular polygon inscribed in the disc of radius v_h (a_h), so the
  horizontal speed (acceleration) NORM is bounded at every instant, not only each axis;
  vertically each component is kept in [-v_v, v_v] ([-a_v, a_v]).

The QP is solved with OSQP on sparse matrices. Drones sharing the nominal times share P and A:
:class:`CnubsProblem` sets OSQP up once and only updates q, l and u per drone, warm-started from
the unconstrained optimum (which is returned as is, exactly optimal, when it is feasible).

Units: seconds, metres, world ENU. No clock is read here.
"""

import math

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from formation_core.bspline import BSplineCurve, clamped_uniform_knots, derivative_control_points
from formation_core.validate import positive

DEGREE = 3
#: Default weight of the jerk energy against the squared fit error (s^5 per unit weight).
JERK_WEIGHT = 0.02
#: Default spacing of the uniform knots, s (two nominal steps of 0.25 s).
KNOT_INTERVAL = 0.5
#: Default number of sides of the polygon inscribed in the horizontal disc bounds.
POLYGON_SIDES = 16
#: Relative shrink of every bound inside the solver, so solver tolerance never breaks a limit.
MARGIN = 1e-3
#: OSQP absolute and relative tolerance (well inside MARGIN of any bound).
EPS = 3e-5


class CnubsError(ValueError):
    """The fit cannot be computed (solver failure); the message says why."""


class InfeasibleError(CnubsError):
    """No spline with these knots, ends and bounds exists (the time is too short)."""


def cnubs_knots(duration, knot_interval=KNOT_INTERVAL, segments=None, start=0.0):
    """The CNUBS knot vector over ``[start, start + duration]``.

    Parameters
    ----------
    duration : float
        Trajectory length, s.
    knot_interval : float
        Wanted spacing of the inner knots, s; the number of segments is
        ``max(4, round(duration / knot_interval))``.
    segments : int, optional
        Number of polynomial pieces, overriding ``knot_interval`` (>= 4: the hover ends fix
        six control points and at least one must stay free).
    start : float
        Start of the domain, s.

    Returns
    -------
    numpy.ndarray, shape (segments + 7,)
    """
    if segments is None:
        if not np.isfinite(knot_interval) or knot_interval <= 0:
            raise ValueError(f'knot_interval must be positive, got {knot_interval!r}')
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f'duration must be positive and finite, got {duration!r}')
        segments = max(4, int(round(duration / knot_interval)))
    if int(segments) != segments or segments < 4:
        raise ValueError(f'a hovering CNUBS needs at least 4 segments, got {segments!r}')
    return clamped_uniform_knots(int(segments), duration, DEGREE, start)


def derivative_matrices(knots):
    """Linear maps from control points to derivative control points (``K1``, ``K2``, ``K3``).

    Parameters
    ----------
    knots : array_like, shape (m + 4,)
        Cubic knot vector, s.

    Returns
    -------
    d1, d2, d3 : numpy.ndarray, shapes (m - 1, m), (m - 2, m), (m - 3, m)
        Velocity, acceleration and jerk control points are ``d1 @ c``, ``d2 @ c``, ``d3 @ c``
        (the K1 and K2 of Eq. 17 for uniform knots).
    spans : numpy.ndarray, shape (m - 3,)
        Length of the knot span on which jerk control point k is the (constant) jerk, s.
    """
    knots = np.asarray(knots, dtype=float)
    m = len(knots) - DEGREE - 1
    k1, d1, _ = derivative_control_points(knots, np.eye(m), DEGREE)
    k2, d2, _ = derivative_control_points(k1, d1, DEGREE - 1)
    k3, d3, _ = derivative_control_points(k2, d2, DEGREE - 2)
    return d1, d2, d3, np.diff(k3)


def jerk_gram(knots):
    """Exact jerk Gram matrix ``G[i, j] = integral N_i'''(t) N_j'''(t) dt`` (s^-5).

    ``c^T G c`` is the jerk energy of the spline with control points ``c`` on one axis.

    Parameters
    ----------
    knots : array_like
        Knot vector of the cubic spline, s.
    """
    _, _, d3, spans = derivative_matrices(knots)
    return d3.T @ (spans[:, None] * d3)


def basis_matrix(knots, times):
    """``H[k, i] = N_i(t_k)``: the B-spline basis at the fit times (Eq. 16's H).

    Parameters
    ----------
    knots : array_like
        Knot vector of the cubic spline, s.
    times : array_like, shape (k,)
        Fit times ``t_k``, s.
    """
    knots = np.asarray(knots, dtype=float)
    m = len(knots) - DEGREE - 1
    return BSplineCurve(knots, np.eye(m), DEGREE).evaluate(np.asarray(times, dtype=float))


def polygon_normals(sides):
    """Unit normals of half of the sides of a regular ``sides``-gon (opposite sides pair up).

    The polygon ``{v : |n_k . v| <= rho cos(pi / sides)}`` is inscribed in the disc of radius
    rho: its vertices lie on the circle, so staying inside it keeps the norm below rho.

    Parameters
    ----------
    sides : int
        Number of sides of the polygon, even and at least 4.
    """
    if int(sides) != sides or sides < 4 or sides % 2:
        raise ValueError(f'polygon_sides must be an even integer >= 4, got {sides!r}')
    angles = 2.0 * np.pi * np.arange(sides // 2) / sides
    return np.column_stack([np.cos(angles), np.sin(angles)])


def _check_times_points(times, points):
    times = np.asarray(times, dtype=float)
    points = np.asarray(points, dtype=float)
    if times.ndim != 1 or len(times) < 2:
        raise ValueError(f'times must be a 1-D array of at least 2 samples, got shape '
                         f'{times.shape}')
    if points.shape != (len(times), 3):
        raise ValueError(f'points must have shape ({len(times)}, 3) to match times, got '
                         f'{points.shape}')
    if not np.all(np.isfinite(times)) or not np.all(np.isfinite(points)):
        raise ValueError('times and points must be finite (no NaN or inf)')
    if np.any(np.diff(times) <= 0):
        raise ValueError('times must be strictly increasing')
    return times, points


class CnubsProblem:
    """The QP of one time grid and knot vector, reusable for every drone flying that grid.

    Parameters
    ----------
    times : array_like, shape (l,)
        Fit times t_k, s (strictly increasing, inside the knot domain).
    knots : array_like, shape (m + 4,)
        Cubic knot vector, s (clamped; :func:`cnubs_knots` for the CNUBS one).
    v_h, a_h : float
        Horizontal speed (m/s) and acceleration (m/s^2) norm bounds.
    v_v, a_v : float
        Vertical speed (m/s) and acceleration (m/s^2) bounds.
    jerk_weight : float
        w of Eq. 14, >= 0.
    fit_weight : float or array_like, shape (l,)
        Weight of each squared fit residual, >= 0.
    free : array_like of bool, shape (m,), optional
        Control points the QP may move; the others are given to :meth:`solve`. Default: all but
        the three at each end (the hover conditions of Eq. 18).
    polygon_sides : int
        Sides of the inscribed polygon of the horizontal bounds (even, >= 4).
    margin : float
        Relative shrink of the bounds inside the solver (the returned control points are
        verified against the unshrunk bounds).
    halfplanes : tuple (times, normals, offsets), optional
        Extra constraints ``normals[k] . p(times[k]) >= offsets[k]`` (shapes (r,), (r, 3),
        (r,)); local refinement uses them to keep a drone on its side of a neighbour it
        conflicted with.
    accel_caps : tuple (a_h, a_v) of arrays, shape (m - 2,), optional
        Per acceleration control point bounds (m/s^2) replacing ``a_h`` and ``a_v`` where
        smaller: the limitation of maneuver keeps thrust and tilt inside the actuator limits
        with them.
    """

    def __init__(self, times, knots, v_h, a_h, v_v, a_v, jerk_weight=JERK_WEIGHT,
                 fit_weight=1.0, free=None, polygon_sides=POLYGON_SIDES, margin=MARGIN,
                 halfplanes=None, accel_caps=None):
        self.times = np.asarray(times, dtype=float)
        self.knots = np.asarray(knots, dtype=float)
        self.limits = tuple(positive(name, value) for name, value in
                            (('v_h', v_h), ('a_h', a_h), ('v_v', v_v), ('a_v', a_v)))
        if not math.isfinite(jerk_weight) or jerk_weight < 0:
            raise ValueError(f'jerk_weight must be finite and >= 0, got {jerk_weight!r}')
        if not 0 <= margin < 0.5:
            raise ValueError(f'margin must be in [0, 0.5), got {margin!r}')
        m = len(self.knots) - DEGREE - 1
        if m < 7:
            raise ValueError(f'{m} control points: a hovering CNUBS needs at least 7')
        weights = np.broadcast_to(np.asarray(fit_weight, dtype=float), self.times.shape)
        if not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise ValueError('fit_weight must be finite and >= 0')
        if free is None:
            free = np.zeros(m, dtype=bool)
            free[DEGREE:m - DEGREE] = True
        self.free = np.asarray(free, dtype=bool)
        if self.free.shape != (m,) or not np.any(self.free):
            raise ValueError(f'free must be a boolean array of {m} with at least one True')
        self.count = m
        self.normals = polygon_normals(polygon_sides)
        self.margin = float(margin)

        d1, d2, _, _ = derivative_matrices(self.knots)
        self.d1, self.d2 = d1, d2
        self.accel_h = np.full(m - 2, self.limits[1])
        self.accel_v = np.full(m - 2, self.limits[3])
        if accel_caps is not None:
            caps_h, caps_v = (np.broadcast_to(np.asarray(c, dtype=float), (m - 2,))
                              for c in accel_caps)
            if np.any(~(caps_h > 0)) or np.any(~(caps_v > 0)):
                raise ValueError('acceleration caps must be positive')
            self.accel_h = np.minimum(self.accel_h, caps_h)
            self.accel_v = np.minimum(self.accel_v, caps_v)
        self.basis = basis_matrix(self.knots, self.times)
        hessian = 2.0 * (jerk_weight * jerk_gram(self.knots)
                         + self.basis.T @ (weights[:, None] * self.basis))
        self.weights = weights
        free_idx = np.flatnonzero(self.free)
        fixed_idx = np.flatnonzero(~self.free)
        self._free_idx, self._fixed_idx = free_idx, fixed_idx
        self._h_ff = hessian[np.ix_(free_idx, free_idx)]
        self._h_fx = hessian[np.ix_(free_idx, fixed_idx)]
        self._fit_rhs = 2.0 * (weights[:, None] * self.basis).T[free_idx]   # (nf, l)

        # constraint rows: [velocity polygon, acceleration polygon, vz box, az box]
        blocks, self._rows = [], []
        for matrix in (d1, d2):
            keep = np.any(matrix[:, free_idx] != 0, axis=1)
            self._rows.append((matrix[keep][:, fixed_idx], keep))
            f = sp.csr_matrix(matrix[keep][:, free_idx])
            blocks.append(sp.hstack([sp.kron(self.normals[:, :1], f),
                                     sp.kron(self.normals[:, 1:], f),
                                     sp.csr_matrix((len(self.normals) * f.shape[0],
                                                    f.shape[1]))]))
        for matrix in (d1, d2):
            keep = np.any(matrix[:, free_idx] != 0, axis=1)
            f = sp.csr_matrix(matrix[keep][:, free_idx])
            zero = sp.csr_matrix(f.shape)
            blocks.append(sp.hstack([zero, zero, f]))
        self._halfplanes = None
        if halfplanes is not None:
            at, normals, offsets = (np.asarray(x, dtype=float) for x in halfplanes)
            rows = basis_matrix(self.knots, at)
            f = sp.csr_matrix(rows[:, free_idx])
            blocks.append(sp.hstack([sp.diags(normals[:, axis]) @ f for axis in range(3)]))
            self._halfplanes = (rows[:, fixed_idx], normals, offsets)
        self._a = sp.vstack(blocks).tocsc()
        nf = len(free_idx)
        self._p = sp.kron(sp.identity(3), sp.csc_matrix(self._h_ff)).tocsc()
        self._p_upper = sp.triu(self._p).tocsc()
        try:
            self._lu = splu(self._p)
        except RuntimeError:
            self._lu = None     # singular (jerk_weight 0 with too few samples): OSQP only
        self._nf = nf
        self._solver = None

    # ------------------------------------------------------------------------------------
    def _linear_term(self, points, fixed_values):
        fixed = fixed_values[self._fixed_idx]                       # (nx, 3)
        q = self._h_fx @ fixed - self._fit_rhs @ points             # (nf, 3)
        return q.T.reshape(-1)

    def _bounds(self, fixed_values, shrink):
        v_h, _, v_v, _ = self.limits
        fixed = fixed_values[self._fixed_idx]
        cos = math.cos(math.pi / (2 * len(self.normals)))
        lower, upper = [], []
        horizontal = (np.full(len(self.d1), v_h), self.accel_h)
        vertical = (np.full(len(self.d1), v_v), self.accel_v)
        for (matrix, keep), bound in zip(self._rows, horizontal):
            const = matrix @ fixed                                   # (rows, 3)
            rho = np.tile(bound[keep] * cos * (1.0 - shrink), len(self.normals))
            offset = (self.normals @ const[:, :2].T).reshape(-1)     # normal-major, as in A
            lower.append(-rho - offset)
            upper.append(rho - offset)
        for (matrix, keep), bound in zip(self._rows, vertical):
            const = (matrix @ fixed)[:, 2]
            limit = bound[keep] * (1.0 - shrink)
            lower.append(-limit - const)
            upper.append(limit - const)
        if self._halfplanes is not None:
            rows, normals, offsets = self._halfplanes
            const = rows @ fixed
            lower.append(offsets - np.sum(normals * const, axis=1))
            upper.append(np.full(len(offsets), np.inf))
        lower, upper = np.concatenate(lower), np.concatenate(upper)
        if np.any(lower > upper):
            raise InfeasibleError('the fixed control points alone break a bound')
        return lower, upper

    def _feasible(self, x, lower, upper):
        value = self._a @ x
        return bool(np.all(value >= lower) and np.all(value <= upper))

    def _assemble(self, x, fixed_values):
        control = np.array(fixed_values, dtype=float, copy=True)
        control[self._free_idx] = x.reshape(3, -1).T
        return control

    def violation(self, control_points):
        """Largest excess of the derivative control points over the TRUE (unshrunk) bounds.

        Parameters
        ----------
        control_points : numpy.ndarray, shape (m, 3)
            Control points of the fitted spline, m, world ENU.

        Returns
        -------
        float
            ``max(|v_h| - v_h, |v_z| - v_v, |a_h| - a_h, |a_z| - a_v)`` over the derivative
            control points, in the units of each bound; <= 0 when every bound holds.
        """
        v_h, _, v_v, _ = self.limits
        vel = self.d1 @ control_points
        acc = self.d2 @ control_points
        return float(max(np.max(np.hypot(vel[:, 0], vel[:, 1])) - v_h,
                         np.max(np.abs(vel[:, 2])) - v_v,
                         np.max(np.hypot(acc[:, 0], acc[:, 1]) - self.accel_h),
                         np.max(np.abs(acc[:, 2]) - self.accel_v)))

    def solve(self, points, fixed_values=None, warm_start=None):
        """Control points of the best spline through ``points``.

        Parameters
        ----------
        points : array_like, shape (l, 3)
            Nominal waypoints at ``times``, m.
        fixed_values : array_like, shape (m, 3), optional
            Values of the control points that are not free (only those rows are read).
            Default: the first three at ``points[0]``, the last three at ``points[-1]``.
        warm_start : array_like, shape (m, 3), optional
            A previous solution to start OSQP from (refinement rounds).

        Returns
        -------
        numpy.ndarray, shape (m, 3)

        Raises
        ------
        InfeasibleError
            No spline meets the bounds with these ends and knots.
        CnubsError
            The solver failed otherwise.
        """
        points = np.asarray(points, dtype=float)
        if points.shape != (len(self.times), 3) or not np.all(np.isfinite(points)):
            raise ValueError(f'points must be finite with shape ({len(self.times)}, 3)')
        if fixed_values is None:
            fixed_values = np.empty((self.count, 3))
            fixed_values[:DEGREE] = points[0]
            fixed_values[-DEGREE:] = points[-1]
        fixed_values = np.asarray(fixed_values, dtype=float)
        q = self._linear_term(points, fixed_values)
        shrink = self.margin
        lower, upper = self._bounds(fixed_values, shrink)
        start = None
        if self._lu is not None:
            start = -self._lu.solve(q)
            if self._feasible(start, lower, upper):
                return self._assemble(start, fixed_values)      # exact, no bound active
        if warm_start is not None:
            start = np.asarray(warm_start, dtype=float)[self._free_idx].T.reshape(-1)
        for _ in range(3):
            x = self._osqp(q, lower, upper, start)
            control = self._assemble(x, fixed_values)
            if self.violation(control) <= 0.0:
                return control
            shrink = min(10.0 * shrink + 1e-6, 0.1)      # solver tolerance ate the margin
            lower, upper = self._bounds(fixed_values, shrink)
            start = x
        raise CnubsError('the QP solution keeps breaking the bounds by '
                         f'{self.violation(control):.3g}')

    def _osqp(self, q, lower, upper, start):
        if self._solver is None:
            self._solver = osqp.OSQP()
            self._solver.setup(self._p_upper, q, self._a, lower, upper, verbose=False,
                               eps_abs=EPS, eps_rel=EPS, max_iter=20000, polishing=False,
                               warm_starting=True)
        else:
            self._solver.update(q=q, l=lower, u=upper)
        if start is not None:
            self._solver.warm_start(x=start)
        result = self._solver.solve(raise_error=False)
        status = result.info.status_val
        if status in (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                      osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
            raise InfeasibleError('no spline meets the speed and acceleration bounds with '
                                  'hover ends in this time')
        if status not in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
                          osqp.SolverStatus.OSQP_MAX_ITER_REACHED) or result.x is None \
                or not np.all(np.isfinite(result.x)):
            raise CnubsError(f'OSQP failed: {result.info.status}')
        return np.asarray(result.x, dtype=float)


def fit(times, points, v_h, a_h, v_v, a_v, jerk_weight=JERK_WEIGHT, fit_weight=1.0,
        knot_interval=KNOT_INTERVAL, segments=None, knots=None, polygon_sides=POLYGON_SIDES):
    """Fit one drone's min-jerk CNUBS to its nominal waypoints (Eqs. 14-18).

    Parameters
    ----------
    times : array_like, shape (l,)
        Waypoint times, s, strictly increasing; the trajectory spans ``[times[0], times[-1]]``.
    points : array_like, shape (l, 3)
        Nominal waypoints, m, world ENU. The trajectory starts hovering at ``points[0]`` and
        ends hovering at ``points[-1]`` exactly.
    v_h, a_h : float
        Horizontal speed (m/s) and acceleration (m/s^2) norm bounds, held at every instant.
    v_v, a_v : float
        Vertical speed (m/s) and acceleration (m/s^2) bounds, held at every instant.
    jerk_weight : float
        Weight w of the jerk energy (Eq. 14), >= 0.
    fit_weight : float or array_like, shape (l,)
        Weight of each squared waypoint residual.
    knot_interval : float
        Spacing of the uniform knots, s (ignored when ``segments`` or ``knots`` is given).
    segments : int, optional
        Number of spline segments (>= 4).
    knots : array_like, optional
        An explicit cubic knot vector over ``[times[0], times[-1]]`` (refinement).
    polygon_sides : int
        Sides of the polygon inscribed in the horizontal bound discs.

    Returns
    -------
    knots : numpy.ndarray, shape (m + 4,)
        Knot vector, s.
    control_points : numpy.ndarray, shape (m, 3)
        Control points, m: ``scipy.interpolate.BSpline(knots, control_points, 3)`` is the
        trajectory.

    Raises
    ------
    ValueError
        Malformed input.
    InfeasibleError
        The bounds cannot be met with hover ends in ``times[-1] - times[0]`` seconds.
    """
    times, points = _check_times_points(times, points)
    if knots is None:
        knots = cnubs_knots(times[-1] - times[0], knot_interval, segments, times[0])
    else:
        knots = np.asarray(knots, dtype=float)
        if knots.ndim != 1 or len(knots) < 11 or abs(knots[0] - times[0]) > 1e-9 \
                or abs(knots[-1] - times[-1]) > 1e-9:
            raise ValueError('knots must be a cubic knot vector over [times[0], times[-1]]')
    problem = CnubsProblem(times, knots, v_h, a_h, v_v, a_v, jerk_weight, fit_weight,
                           polygon_sides=polygon_sides)
    return knots, problem.solve(points)
