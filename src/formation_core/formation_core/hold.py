"""The team-hold stop rule, written once: how a flying drone stops, and where.

A team hold (formation_msgs/TeamHold) stops every trajectory it covers over ``stop_time`` T
from its stamp: the rate at which the reference advances falls linearly from 1 to 0,
``r(tau) = max(0, 1 - tau / T)``, so the reference travels ``ramp_distance(tau) = tau -
tau^2 / (2 T)`` (then T / 2) seconds' worth of its motion: a constant deceleration of
``|v| / T``.

- ``MODE_PLAN`` (0) runs the ramp on the trajectory's own time: every drone stops along its
  verified trajectory at ``P(s_h + T / 2)``, ``s_h`` the trajectory time at the stamp. The
  drones share the stamp and the trajectory clock, so the team stops in a configuration of
  its verified plan.
- ``MODE_BRAKE`` (1) runs it along the tangent at the stamp: ``P(s_h) + P'(s_h) T / 2``.

``rpt_controller.tracker`` flies it; ``pattern_server`` computes where the team stopped from
the same functions, so the next switch starts from the stop points that the plan verified.
"""

import numpy as np

MODE_PLAN = 0
MODE_BRAKE = 1


def ramp_rate(tau, stop_time):
    """Rate of the stop ramp ``tau`` s after the hold stamp: 1 falling linearly to 0.

    Parameters
    ----------
    tau : float
        Time since the hold stamp, s; negative values count as 0.
    stop_time : float
        Ramp length ``T``, s, positive.
    """
    return max(0.0, 1.0 - max(0.0, tau) / stop_time)


def ramp_distance(tau, stop_time):
    """Integral of :func:`ramp_rate` from the hold stamp, s: ``tau - tau^2 / (2 T)``, then
    ``T / 2``.

    Parameters
    ----------
    tau : float
        Time since the hold stamp, s; clipped to ``[0, stop_time]``.
    stop_time : float
        Ramp length ``T``, s, positive.
    """
    tau = min(max(0.0, tau), stop_time)
    return tau - tau * tau / (2.0 * stop_time)


def stop_point(curve, start, stamp, mode, stop_time):
    """Where a drone flying ``curve`` (started at ``start``, s) stops after a hold at ``stamp``.

    Parameters
    ----------
    curve : formation_core.bspline.BSplineCurve
        Position (m) against seconds from ``start``.
    start, stamp : float
        Trajectory start and hold stamp on one clock, s.
    mode : int
        MODE_PLAN or MODE_BRAKE.
    stop_time : float
        Length of the ramp, s (> 0).

    Returns
    -------
    numpy.ndarray, shape (3,)
        m. A trajectory not started at the stamp is cancelled: the drone stays at its first
        point; one already over stays at its end.
    """
    if not stop_time > 0.0:
        raise ValueError(f'stop_time must be > 0 s, got {stop_time!r}')
    s_hold = min(max(curve.start, stamp - start), curve.end)
    if stamp <= start:
        return np.asarray(curve.evaluate(curve.start), dtype=float)
    if s_hold >= curve.end:
        return np.asarray(curve.evaluate(curve.end), dtype=float)
    if mode == MODE_BRAKE:
        return np.asarray(curve.evaluate(s_hold) + curve.evaluate(s_hold, 1) * stop_time / 2.0,
                          dtype=float)
    if mode != MODE_PLAN:
        raise ValueError(f'mode must be MODE_PLAN or MODE_BRAKE, got {mode!r}')
    return np.asarray(curve.evaluate(min(s_hold + stop_time / 2.0, curve.end)), dtype=float)


def held_reference(curve, start, t, stamp, mode, stop_time, derivative=0):
    """The reference of a trajectory stopped by a hold at ``stamp``, at times ``t``.

    Before the stamp it is the trajectory itself (``curve`` at ``t - start``, its first point
    before the start, its end after the end); from the stamp on it follows the stop ramp to
    :func:`stop_point` (reached ``stop_time`` after the stamp, then held), as the controllers
    fly it on the real-time clock.

    Parameters
    ----------
    curve : formation_core.bspline.BSplineCurve
        Position (m) against seconds from ``start``.
    start, stamp : float
        Trajectory start and hold stamp on one clock, s.
    t : array_like, shape (k,)
        Times on that clock, s.
    mode : int
        MODE_PLAN or MODE_BRAKE.
    stop_time : float
        Length of the ramp, s (> 0).
    derivative : int, optional
        0 position (m), 1 velocity (m/s), 2 acceleration (m/s^2).

    Returns
    -------
    numpy.ndarray, shape (k, 3)
    """
    if not stop_time > 0.0:
        raise ValueError(f'stop_time must be > 0 s, got {stop_time!r}')
    if mode not in (MODE_PLAN, MODE_BRAKE):
        raise ValueError(f'mode must be MODE_PLAN or MODE_BRAKE, got {mode!r}')
    if derivative not in (0, 1, 2):
        raise ValueError(f'derivative must be 0, 1 or 2, got {derivative!r}')
    t = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.array(curve.evaluate(t - start, derivative), dtype=float).reshape(len(t), -1)
    after = t > stamp
    if not np.any(after):
        return out
    s_hold = min(max(curve.start, stamp - start), curve.end)
    if stamp <= start or s_hold >= curve.end:
        # cancelled before its start (its first point) or over before the hold (its end)
        out[after] = 0.0 if derivative else curve.evaluate(s_hold)
        return out
    tau = np.minimum(t[after] - stamp, stop_time)
    rate = 1.0 - tau / stop_time                   # ramp_rate
    travelled = tau - tau * tau / (2.0 * stop_time)  # ramp_distance
    ramping = (t[after] - stamp < stop_time)[:, None]
    if mode == MODE_BRAKE:
        tangent = np.asarray(curve.evaluate(s_hold, 1), dtype=float)
        if derivative == 0:
            out[after] = curve.evaluate(s_hold) + travelled[:, None] * tangent
        elif derivative == 1:
            out[after] = rate[:, None] * tangent
        else:
            out[after] = np.where(ramping, -tangent / stop_time, 0.0)
        return out
    s_now = np.minimum(s_hold + travelled, curve.end)
    if derivative == 0:
        out[after] = curve.evaluate(s_now)
        return out
    velocity = np.asarray(curve.evaluate(s_now, 1), dtype=float).reshape(len(s_now), -1)
    if derivative == 1:
        out[after] = rate[:, None] * velocity
        return out
    acceleration = np.asarray(curve.evaluate(s_now, 2), dtype=float).reshape(len(s_now), -1)
    out[after] = np.where(ramping, rate[:, None] ** 2 * acceleration
                          - velocity / stop_time, 0.0)
    return out
