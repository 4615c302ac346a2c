"""B-spline evaluation: the one evaluator of the project.

A trajectory is a clamped B-spline of degree p over knots ``t`` (seconds from the trajectory
start) with control points ``c`` (m, world ENU): exactly what ``scipy.interpolate.BSpline(t,
c, p)`` takes. Derivatives are evaluated from the derivative control points, so position,
velocity, acceleration and jerk come out at any rate with no finite differences, all of them
from one knot-span lookup per time (:meth:`BSplineCurve.state`).

Outside ``[t[p], t[-p-1]]`` the curve is held: the position is the end value and every
derivative is zero, which is what a drone hovering before the start or after the end does.
"""

import bisect
import math

import numpy as np


def validate(knots, control_points, degree):
    """Check and convert a spline description.

    Parameters
    ----------
    knots : array_like, shape (m + p + 1,)
        Non-decreasing knot vector, s.
    control_points : array_like, shape (m,) or (m, d)
        Control points, m.
    degree : int
        Spline degree p >= 0.

    Returns
    -------
    knots : numpy.ndarray, shape (m + p + 1,)
    control_points : numpy.ndarray, shape (m, d)
    degree : int

    Raises
    ------
    ValueError
        When the sizes do not fit together, a value is not finite, the knots decrease, or the
        domain is empty.
    """
    if isinstance(degree, bool) or int(degree) != degree or degree < 0:
        raise ValueError(f'degree must be a non-negative integer, got {degree!r}')
    degree = int(degree)
    knots = np.asarray(knots, dtype=float)
    control_points = np.asarray(control_points, dtype=float)
    if control_points.ndim == 1:
        control_points = control_points[:, None]
    if knots.ndim != 1 or control_points.ndim != 2:
        raise ValueError('knots must be 1-D and control_points 1-D or 2-D')
    m = len(control_points)
    if m < degree + 1:
        raise ValueError(f'a degree-{degree} spline needs at least {degree + 1} control points, '
                         f'got {m}')
    if len(knots) != m + degree + 1:
        raise ValueError(f'{m} control points of degree {degree} need {m + degree + 1} knots, '
                         f'got {len(knots)}')
    if not np.all(np.isfinite(knots)) or not np.all(np.isfinite(control_points)):
        raise ValueError('knots and control points must be finite')
    if np.any(np.diff(knots) < 0):
        raise ValueError('knots must be non-decreasing')
    if knots[degree] >= knots[m]:
        raise ValueError('the spline domain [t[p], t[m]] is empty')
    return knots, control_points, degree


def derivative_control_points(knots, control_points, degree):
    """Control points of the derivative spline (degree p - 1, knots ``t[1:-1]``).

    ``Q_i = p (P_{i+1} - P_i) / (t_{i+p+1} - t_{i+1})``, with 0 where the knot span is empty.

    Parameters
    ----------
    knots : numpy.ndarray, shape (m + p + 1,)
        Knot vector ``t`` of the spline, s.
    control_points : numpy.ndarray, shape (m, d)
        Control points ``P`` of the spline.
    degree : int
        Degree ``p`` of the spline, at least 1.

    Returns
    -------
    knots : numpy.ndarray, shape (len(t) - 2,)
    control_points : numpy.ndarray, shape (m - 1, d)
    degree : int
    """
    if degree < 1:
        raise ValueError('a degree-0 spline has no derivative spline')
    span = knots[degree + 1:degree + len(control_points)] - knots[1:len(control_points)]
    scale = np.divide(degree, span, out=np.zeros_like(span), where=span > 0)
    return knots[1:-1], scale[:, None] * np.diff(control_points, axis=0), degree - 1


def _last_span(knots, m):
    """Index of the last non-empty knot span ``t[k] < t[k+1]`` with ``p <= k <= m - 1``."""
    k = m - 1
    while knots[k] >= knots[k + 1]:
        k -= 1
    return k


def _basis(knots, degree, k, x, lowest):
    """The non-zero B-spline basis functions at ``x`` in span ``k``, degrees ``lowest..p``.

    The Cox-de Boor triangle (Piegl and Tiller, *The NURBS Book*, A2.2), kept level by level:
    the degree-q level holds ``N_{k-q, q}(x) .. N_{k, q}(x)``, which are also the basis
    functions of the derivative spline of order ``p - q`` (knots ``t[p-q : len(t)-p+q]``).
    One span lookup thus gives position and every derivative.

    The same arithmetic serves both paths: ``knots`` a list, ``k`` an int and ``x`` a float
    (the scalar path, plain Python floats), or ``knots`` an array, ``k`` an int array and
    ``x`` a float array (the vectorised path, numpy arrays). Every denominator is a knot
    difference that spans the non-empty span ``[t[k], t[k+1]]``, so it is positive.

    Returns
    -------
    dict
        degree q -> list of ``q + 1`` basis values (floats or arrays).
    """
    levels = {}
    level = [1.0 if isinstance(x, float) else np.ones_like(x)]
    if lowest == 0:
        levels[0] = level
    left, right = [None], [None]
    for j in range(1, degree + 1):
        left.append(x - knots[k + 1 - j])
        right.append(knots[k + j] - x)
        saved = 0.0
        nxt = []
        for r in range(j):
            temp = level[r] / (right[r + 1] + left[j - r])
            nxt.append(saved + right[r + 1] * temp)
            saved = left[j - r] * temp
        nxt.append(saved)
        level = nxt
        if j >= lowest:
            levels[j] = level
    return levels


class BSplineCurve:
    """A clamped B-spline trajectory with its derivative splines precomputed.

    Parameters
    ----------
    knots : array_like, shape (m + p + 1,)
        Knot vector in seconds from the trajectory start.
    control_points : array_like, shape (m, d)
        Control points, m (d = 3 for a trajectory in world ENU).
    degree : int
        Spline degree p (3 for the cubic CNUBS).

    Notes
    -----
    Evaluation looks the knot span up once per time and builds from it the basis functions
    of every degree it needs (:func:`_basis`): the derivative of order r is the degree-(p - r)
    basis against the derivative control points. :meth:`state` gives position, velocity,
    acceleration, ... from that one lookup. A scalar time takes a plain-Python path (no numpy
    call but the final weighted sum); an array of times runs the same arithmetic on arrays.
    """

    def __init__(self, knots, control_points, degree=3):
        self.knots, self.control_points, self.degree = validate(knots, control_points, degree)
        self._splines = [(self.knots, self.control_points, self.degree)]
        while self._splines[-1][2] > 0:
            self._splines.append(derivative_control_points(*self._splines[-1]))
        # what evaluation reads: the control points of each derivative, the knots as floats
        self._points = [points for _, points, _ in self._splines]
        self._knot_list = self.knots.tolist()
        m = len(self.control_points)
        self._span_end = _last_span(self._knot_list, m)
        self._start = float(self.knots[self.degree])
        self._end = float(self.knots[m])

    @property
    def start(self):
        """First time of the domain, s."""
        return self._start

    @property
    def end(self):
        """Last time of the domain, s."""
        return self._end

    @property
    def duration(self):
        """Length of the domain, s."""
        return self.end - self.start

    @property
    def dimension(self):
        """Number of coordinates per point."""
        return self.control_points.shape[1]

    def derivative_curve(self, order=1):
        """The ``order``-th derivative as a :class:`BSplineCurve` (its control points bound it).

        Parameters
        ----------
        order : int, optional
            Derivative order, 0 (the curve itself) up to the degree.
        """
        if not 0 <= order <= self.degree:
            raise ValueError(f'derivative order must be in 0..{self.degree}, got {order}')
        return BSplineCurve(*self._splines[order])

    def evaluate(self, t, derivative=0):
        """Position (``derivative=0``) or a derivative at times ``t``.

        Parameters
        ----------
        t : float or array_like
            Times, s from the trajectory start.
        derivative : int
            0 position (m), 1 velocity (m/s), 2 acceleration (m/s^2), 3 jerk (m/s^3), ...

        Returns
        -------
        numpy.ndarray, shape (d,) for scalar ``t`` or (len(t), d)
        """
        return self._orders(t, (_order(derivative, 'derivative'),))[0]

    def state(self, t, order=3):
        """Position and its derivatives up to ``order`` at ``t``, from one span lookup.

        Parameters
        ----------
        t : float or array_like
            Times, s from the trajectory start.
        order : int
            Highest derivative (2: position, velocity and acceleration).

        Returns
        -------
        list of ``order + 1`` numpy.ndarray
            ``evaluate(t, 0), ..., evaluate(t, order)``, each of shape (d,) for scalar ``t``
            or (len(t), d).
        """
        return self._orders(t, tuple(range(_order(order, 'order') + 1)))

    def __call__(self, t):
        """Position at ``t``; same as ``evaluate(t)``."""
        return self.evaluate(t)

    # evaluation ----------------------------------------------------------------------------
    def _orders(self, t, orders):
        """``[evaluate(t, r) for r in orders]`` from one span lookup (``orders`` ascending)."""
        if type(t) is float or np.ndim(t) == 0:
            return self._scalar(float(t), orders)
        times = np.asarray(t, dtype=float)
        if times.ndim != 1:
            raise ValueError('t must be a scalar or a 1-D array')
        if not np.all(np.isfinite(times)):
            raise ValueError('t must be finite')
        p, n, d = self.degree, len(times), self.dimension
        inside = np.clip(times, self._start, self._end)
        k = np.searchsorted(self.knots, inside, side='right') - 1
        np.minimum(k, self._span_end, out=k)
        needed = [r for r in orders if r <= p]
        levels = _basis(self.knots, p, k, inside, p - needed[-1]) if needed else {}
        outside = (times < self._start) | (times > self._end)
        out = []
        for r in orders:
            if r > p:
                out.append(np.zeros((n, d)))
                continue
            points, first = self._points[r], k - p
            weights = levels[p - r]
            values = weights[0][:, None] * np.take(points, first, axis=0)
            for j in range(1, len(weights)):
                values += weights[j][:, None] * np.take(points, first + j, axis=0)
            if r > 0:
                values[outside] = 0.0
            out.append(values)
        return out

    def _scalar(self, x, orders):
        """:meth:`_orders` at one time: the same basis, in plain floats."""
        if not math.isfinite(x):
            raise ValueError('t must be finite')
        p = self.degree
        held = x < self._start or x > self._end  # outside the domain: derivatives are zero
        x = min(max(x, self._start), self._end)
        k = min(bisect.bisect_right(self._knot_list, x) - 1, self._span_end)
        needed = [r for r in orders if r <= p and not (r > 0 and held)]
        levels = _basis(self._knot_list, p, k, x, p - needed[-1]) if needed else {}
        return [np.dot(levels[p - r], self._points[r][k - p:k - r + 1]) if r in needed
                else np.zeros(self.dimension) for r in orders]


def _order(value, name):
    if isinstance(value, bool) or int(value) != value or value < 0:
        raise ValueError(f'{name} must be a non-negative integer, got {value!r}')
    return int(value)


def clamped_uniform_knots(segments, duration, degree=3, start=0.0):
    """Knot vector of a clamped uniform B-spline, in seconds.

    ``[0]*(p+1) + [1, ..., segments-1] + [segments]*(p+1)`` scaled so the domain is
    ``[start, start + duration]``: the CNUBS knot vector of the paper.

    Parameters
    ----------
    segments : int
        Number of polynomial pieces (m - p for m control points), >= 1.
    duration : float
        Length of the domain, s, > 0.
    degree : int
        Spline degree p.
    start : float
        Start of the domain, s.

    Returns
    -------
    numpy.ndarray, shape (segments + 2 p + 1,)
    """
    if int(segments) != segments or segments < 1:
        raise ValueError(f'segments must be a positive integer, got {segments!r}')
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f'duration must be positive and finite, got {duration!r}')
    inner = np.arange(1, int(segments)) / float(segments)
    unit = np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])
    return start + duration * unit
