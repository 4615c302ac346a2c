"""Robust Perfect Tracking (RPT) outer loop per axis: paper Section 6.1, Eqs. 19-25.

Each axis of the translational dynamics is the double integrator of Eq. 19 (``p' = v``,
``v' = u``, ``u`` the commanded kinematic acceleration, m/s^2). Eq. 23 augments it with the
integral of the tracking error and the reference chain, state
``x_a = [int p_e, p_r, v_r, a_r, p, v]`` with ``p_e = p_r - p``, and Eq. 24 closes the loop
with ``u = F_a x_a``. With the gains of :func:`gains` the loop is

    u = a_r + K_p (p_r - p) + K_d (v_r - v) + K_i int (p_r - p)

and the error ``e = p_r - p`` obeys ``e''' + K_d e'' + K_p e' + K_i e = 0``, whose
characteristic polynomial is Eq. 25, ``(s + k_i)(s^2 + 2 zeta omega_n s + omega_n^2)``
(with ``s`` scaled by ``eps``).

Two things in the printed equations are corrected here, and the package README says why:

* the first row of the matrix in Eq. 23 reads ``d/dt x_1 = p - p_r``, the opposite sign of
  the state it names (``int p_e``); with that row and the positive ``k_i omega_n^2`` of Eq. 24
  the integral loop is unstable. The row used here is ``d/dt x_1 = p_r - p``;
* Eq. 24 as printed scales only the ``p`` and ``v`` gains by ``eps``. Then for ``eps != 1``
  the reference and feedback gains differ (a constant reference is tracked only through the
  integrator) and the poles land nowhere in particular. :func:`gains` uses the consistent RPT
  scaling ``[k_i w^2 / eps^3, (w^2 + 2 zeta w k_i) / eps^2, (2 zeta w + k_i) / eps, 1, ...]``,
  which places the poles at the roots of Eq. 25 divided by ``eps`` and is exactly the printed
  row for the paper's ``eps = 1``.

The loop runs in discrete time at the control rate: :func:`discrete_gains` places the poles
of the zero-order-hold discretization of the error system (integral state included, exactly:
``int`` over one step of a ZOH-driven double integrator is a cubic in the step) at
``exp(lambda dt)`` of the continuous design, and :class:`AxisRpt` runs it with output limits
and anti-windup. Frequency response (:func:`loop_transfer`, :func:`margins`,
:func:`discrete_margins`) uses python-control.

No rclpy, no clock: times and steps are passed in.
"""

from dataclasses import dataclass
import math

import control
import numpy as np
import scipy.linalg

from formation_core.flatness import ActuatorLimits, feasible, limit_acceleration
from formation_core.validate import non_negative, positive


# ---------------------------------------------------------------------------------------------
# design parameters


def check_design(omega_n, zeta, eps, k_i):
    """Raise ``ValueError`` unless every design parameter is a positive finite number.

    Parameters
    ----------
    omega_n, zeta, eps, k_i : float
        The design, as :func:`gains`: natural frequency (rad/s), damping ratio,
        settling-time scale and integral pole (rad/s).
    """
    for name, value in (('omega_n', omega_n), ('zeta', zeta), ('eps', eps), ('k_i', k_i)):
        positive(name, value)


def _check_dt(dt):
    positive('dt', dt, ' of seconds')


def _check_lag(inner_lag):
    non_negative('inner_lag', inner_lag, ' (a time constant in s)')


@dataclass(frozen=True)
class RptGains:
    """The four design parameters of one channel (Eqs. 24-25).

    Parameters
    ----------
    omega_n : float
        Natural frequency of the complex pole pair, rad/s.
    zeta : float
        Damping ratio of the pair.
    eps : float
        Settling-time scale: the poles move to ``roots / eps``.
    k_i : float
        Real pole of the integral action, rad/s.
    """

    omega_n: float
    zeta: float
    eps: float
    k_i: float

    def __post_init__(self):
        check_design(self.omega_n, self.zeta, self.eps, self.k_i)

    def as_tuple(self):
        """``(omega_n, zeta, eps, k_i)``."""
        return (self.omega_n, self.zeta, self.eps, self.k_i)


#: Paper defaults (Section 8): x and y.
HORIZONTAL = RptGains(omega_n=0.8, zeta=0.8, eps=1.0, k_i=0.9)
#: Paper defaults (Section 8): z (height).
VERTICAL = RptGains(omega_n=1.0, zeta=0.8, eps=1.0, k_i=0.55)


# ---------------------------------------------------------------------------------------------
# continuous design (Eqs. 23-25)


def characteristic_polynomial(omega_n, zeta, eps, k_i):
    """Monic closed-loop error polynomial of Eq. 25 with ``s`` scaled by ``eps``.

    ``eps^-3 p_i(eps s) = s^3 + (2 zeta w + k_i)/eps s^2 + (w^2 + 2 zeta w k_i)/eps^2 s
    + k_i w^2/eps^3``.

    Parameters
    ----------
    omega_n, zeta, eps, k_i : float
        The design, as :func:`gains`: natural frequency (rad/s), damping ratio,
        settling-time scale and integral pole (rad/s).

    Returns
    -------
    numpy.ndarray, shape (4,)
        Coefficients, highest power first.
    """
    check_design(omega_n, zeta, eps, k_i)
    w = float(omega_n)
    return np.array([1.0, (2.0 * zeta * w + k_i) / eps, (w * w + 2.0 * zeta * w * k_i) / eps ** 2,
                     k_i * w * w / eps ** 3])


def desired_poles(omega_n, zeta, eps, k_i):
    """The three closed-loop poles of Eq. 25 (scaled by ``1/eps``), rad/s, complex array.

    Parameters
    ----------
    omega_n, zeta, eps, k_i : float
        The design, as :func:`gains`: natural frequency (rad/s), damping ratio,
        settling-time scale and integral pole (rad/s).
    """
    check_design(omega_n, zeta, eps, k_i)
    pair = np.roots([1.0, 2.0 * zeta * omega_n, omega_n ** 2]).astype(complex)
    return np.concatenate([[-complex(k_i)], pair]) / eps


def gains(omega_n, zeta, eps, k_i):
    """The feedback row ``F_a`` of Eq. 24.

    Parameters
    ----------
    omega_n : float
        Natural frequency, rad/s.
    zeta : float
        Damping ratio.
    eps : float
        Settling-time scale (the paper flies ``eps = 1``).
    k_i : float
        Integral pole, rad/s.

    Returns
    -------
    numpy.ndarray, shape (6,)
        ``F_a`` acting on ``x_a = [int p_e (m s), p_r (m), v_r (m/s), a_r (m/s^2), p (m),
        v (m/s)]``; ``u = F_a x_a`` is the commanded acceleration, m/s^2. Equal to the printed
        row for ``eps = 1``; for other ``eps`` the integral and reference terms carry the
        ``1/eps^3``, ``1/eps^2``, ``1/eps`` of the RPT design (module docstring).
    """
    k_int, k_p, k_d = _error_gains(omega_n, zeta, eps, k_i)
    return np.array([k_int, k_p, k_d, 1.0, -k_p, -k_d])


def _error_gains(omega_n, zeta, eps, k_i):
    coefficients = characteristic_polynomial(omega_n, zeta, eps, k_i)
    return coefficients[3], coefficients[2], coefficients[1]


def augmented_system():
    """Eq. 23 with the sign of its first row corrected (module docstring).

    Returns
    -------
    a : numpy.ndarray, shape (6, 6)
    b : numpy.ndarray, shape (6, 1)
        Input: ``u_a``, the commanded acceleration (m/s^2); the reference chain is driven by
        nothing (its jerk is zero over a control step).
    c2 : numpy.ndarray, shape (1, 6)
        Controlled output ``h_a = int p_e``.
    """
    a = np.zeros((6, 6))
    a[0, 1], a[0, 4] = 1.0, -1.0          # d/dt int p_e = p_r - p
    a[1, 2] = a[2, 3] = 1.0               # p_r' = v_r, v_r' = a_r
    a[4, 5] = 1.0                         # p' = v
    b = np.zeros((6, 1))
    b[5, 0] = 1.0                         # v' = u
    c2 = np.zeros((1, 6))
    c2[0, 0] = 1.0
    return a, b, c2


def error_system():
    """The error system ``xi = [int e, e, e']`` driven by ``w = u - a_r``: ``xi' = A xi - B w``.

    Returns
    -------
    a : numpy.ndarray, shape (3, 3)
    b : numpy.ndarray, shape (3, 1)
    """
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    b = np.array([[0.0], [0.0], [1.0]])
    return a, b


def discrete_error_system(dt):
    """Zero-order-hold discretization of :func:`error_system` over ``dt`` seconds.

    The integral row is exact: over one step with ``w`` held,
    ``int e += dt e + dt^2/2 e' - dt^3/6 w``.

    Parameters
    ----------
    dt : float
        Sample time, s, positive.

    Returns
    -------
    phi : numpy.ndarray, shape (3, 3)
    gamma : numpy.ndarray, shape (3, 1)
        ``xi[k+1] = phi xi[k] - gamma w[k]``.
    """
    _check_dt(dt)
    a, b = error_system()
    block = np.zeros((4, 4))
    block[:3, :3], block[:3, 3:] = a * dt, b * dt
    exponential = scipy.linalg.expm(block)
    return exponential[:3, :3], exponential[:3, 3:]


def discrete_gains(omega_n, zeta, eps, k_i, dt):
    """The F_a row for a loop sampled every ``dt`` seconds.

    Poles of ``phi - gamma K`` (see :func:`discrete_error_system`) are placed at
    ``exp(lambda dt)`` for the continuous poles ``lambda`` of :func:`desired_poles`
    (Ackermann's formula, python-control); as ``dt -> 0`` this tends to :func:`gains`.

    Parameters
    ----------
    omega_n, zeta, eps, k_i : float
        The design, as :func:`gains`: natural frequency (rad/s), damping ratio,
        settling-time scale and integral pole (rad/s).
    dt : float
        Sample time, s.

    Returns
    -------
    numpy.ndarray, shape (6,)
        Same layout as :func:`gains`.
    """
    phi, gamma = discrete_error_system(dt)
    poles = np.exp(desired_poles(omega_n, zeta, eps, k_i) * dt)
    k = np.real(np.asarray(control.acker(phi, gamma, poles), dtype=complex)).ravel()
    return np.array([k[0], k[1], k[2], 1.0, -k[1], -k[2]])


# ---------------------------------------------------------------------------------------------
# frequency response


def loop_transfer(omega_n, zeta, eps, k_i, inner_lag=0.0):
    """Loop transfer function of one channel broken at the plant input.

    ``L(s) = (K_d s^2 + K_p s + K_i) / (s^3 (tau s + 1))``: the RPT feedback (integral,
    position and velocity gains of :func:`gains`) times the plant, a double integrator behind
    a first-order inner loop of time constant ``tau = inner_lag`` s (0: none). Negative
    feedback convention: the closed loop is ``L / (1 + L)``.

    Parameters
    ----------
    omega_n, zeta, eps, k_i : float
        The design, as :func:`gains`: natural frequency (rad/s), damping ratio,
        settling-time scale and integral pole (rad/s).
    inner_lag : float, optional
        Inner-loop time constant ``tau``, s, non-negative (0: no inner loop).

    Returns
    -------
    control.TransferFunction
    """
    _check_lag(inner_lag)
    k_int, k_p, k_d = _error_gains(omega_n, zeta, eps, k_i)
    controller = control.tf([k_d, k_p, k_int], [1.0, 0.0])
    plant = control.tf([1.0], np.polymul([inner_lag, 1.0], [1.0, 0.0, 0.0]))
    return controller * plant


def _margin_dict(loop):
    if loop.isdtime(strict=True):
        # the polynomial method is ill-conditioned with poles clustered at z = 1: evaluate the
        # frequency response on a dense grid up to the Nyquist frequency instead
        nyquist = math.pi / loop.dt
        data = control.frd(loop, np.logspace(-3.0, math.log10(nyquist * 0.999), 4000))
        method = 'frd'
    else:
        data, method = loop, 'poly'
    gm, pm, _, wg, wc, _ = control.stability_margins(data, method=method)
    all_gm = np.atleast_1d(np.asarray(
        control.stability_margins(data, returnall=True, method=method)[0], dtype=float))
    upper, lower = all_gm[all_gm > 1.0], all_gm[all_gm < 1.0]
    pm, wc = float(pm), float(wc)
    poles = control.poles(control.feedback(loop))
    stable = np.all(np.abs(poles) < 1.0) if loop.isdtime(strict=True) \
        else np.all(np.real(poles) < 0.0)
    return {
        'gain_margin_db': float(20.0 * np.log10(gm)) if np.isfinite(gm) else math.inf,
        'phase_margin_deg': pm,
        'crossover_rad_s': wc,
        'phase_crossover_rad_s': float(wg),
        'gain_margin_upper_db': float(20.0 * np.log10(upper.min())) if len(upper)
        else math.inf,
        'gain_margin_lower_db': float(20.0 * np.log10(lower.max())) if len(lower)
        else -math.inf,
        'delay_margin_s': math.radians(pm) / wc if wc > 0 and math.isfinite(pm) else math.inf,
        'stable': bool(stable),
    }


def margins(omega_n, zeta, eps, k_i, inner_lag=0.0):
    """Gain and phase margins of one channel (python-control ``stability_margins``).

    Parameters
    ----------
    omega_n, zeta, eps, k_i : float
        Design parameters (Eq. 25).
    inner_lag : float
        Time constant of the first-order inner (attitude/thrust) loop, s; 0 for the bare
        double integrator.

    Returns
    -------
    dict
        ``gain_margin_db``: ``20 log10`` of the gain margin python-control reports, dB. The loop
        is conditionally stable (type 3, phase -270 deg at low frequency): the phase crosses
        -180 deg once, at low frequency, where ``|L| > 1``, so this margin is a gain
        *reduction* and comes out negative (the loop tolerates the gain falling by that many
        dB); ``gain_margin_upper_db`` is the margin for a gain increase (``inf`` when the phase
        never returns to -180 deg, as for these plants) and ``gain_margin_lower_db`` the
        reduction; ``phase_margin_deg``, deg; ``crossover_rad_s``, the gain crossover
        ``|L| = 1``, rad/s; ``phase_crossover_rad_s``, rad/s; ``delay_margin_s``, the pure delay
        the loop tolerates, s; ``stable``: the closed loop is stable.
    """
    return _margin_dict(loop_transfer(omega_n, zeta, eps, k_i, inner_lag))


def discrete_loop(omega_n, zeta, eps, k_i, dt, inner_lag=0.0, estimator_gain=None,
                  command_input=True, delay_steps=0):
    """Loop transfer function of the sampled channel as :class:`AxisRpt` runs it.

    The plant (double integrator behind the first-order inner loop) under zero-order hold, and
    the controller of :func:`discrete_gains` with its exact integral update, fed either with
    the true position and velocity or through the steady-state Kalman filter of the pose
    estimator. Broken at the plant input, negative feedback convention; the filter's copy of
    the command (``command_input``) is the controller's own output, as in the node.

    Parameters
    ----------
    dt : float
        Sample time, s.
    inner_lag : float
        Inner-loop time constant, s.
    estimator_gain : array_like, shape (2,), optional
        Steady-state gain of the constant-velocity pose filter
        (:func:`rpt_controller.estimator.steady_state_gain`); None: position and velocity
        measured exactly.
    command_input : bool
        The filter propagates with the commanded acceleration (as
        :class:`rpt_controller.estimator.PoseFilter` does when given the commands).
    delay_steps : int
        Whole samples of transport delay between the plant and the controller.
    omega_n, zeta, eps, k_i : float
        The design, as :func:`gains`: natural frequency (rad/s), damping ratio,
        settling-time scale and integral pole (rad/s).

    Returns
    -------
    control.StateSpace
        Discrete time, sample time ``dt``.
    """
    _check_dt(dt)
    _check_lag(inner_lag)
    if isinstance(delay_steps, bool) or int(delay_steps) != delay_steps or delay_steps < 0:
        raise ValueError(f'delay_steps must be a non-negative integer, got {delay_steps!r}')
    if inner_lag > 0.0:
        plant_c = control.ss([[0, 1, 0], [0, 0, 1], [0, 0, -1.0 / inner_lag]],
                             [[0], [0], [1.0 / inner_lag]], [[1, 0, 0], [0, 1, 0]], 0)
    else:
        plant_c = control.ss([[0, 1], [0, 0]], [[0], [1]], np.eye(2), 0)
    plant = control.c2d(plant_c, dt, 'zoh')          # u -> [p, v]
    k = discrete_gains(omega_n, zeta, eps, k_i, dt)
    k_int, k_p, k_d = k[0], k[1], k[2]
    feedback = np.array([[-k_p, -k_d]])
    c3 = dt ** 3 / 6.0
    integral_in = np.array([[-dt, -dt * dt / 2.0]])      # int += dt e + dt^2/2 e', e = -p
    if estimator_gain is None:
        # measured [p, v] -> u; state: the integral, int' = int + integral_in x - c3 u
        measured = plant
        controller = control.ss([[1.0 - c3 * k_int]], integral_in - c3 * feedback, [[k_int]],
                                feedback, dt)
    else:
        measured = plant[0, 0]
        gain = np.asarray(estimator_gain, dtype=float).reshape(2, 1)
        f = np.array([[1.0, dt], [0.0, 1.0]])
        g = np.array([[dt * dt / 2.0], [dt]]) if command_input else np.zeros((2, 1))
        update = np.eye(2) - gain @ np.array([[1.0, 0.0]])
        # state z = [x_hat(k-1) (2), u(k-1), int(k)]; input y(k), the sampled position
        # x_hat(k) = update (f x_hat(k-1) + g u(k-1)) + gain y(k)
        # u(k) = feedback x_hat(k) + k_int int(k)
        # int(k+1) = int(k) + integral_in x_hat(k) - c3 u(k)
        x_z = np.hstack([update @ f, update @ g, np.zeros((2, 1))])
        x_y = gain
        u_z = feedback @ x_z + np.array([[0.0, 0.0, 0.0, k_int]])
        u_y = feedback @ x_y
        int_z = np.array([[0.0, 0.0, 0.0, 1.0]]) + integral_in @ x_z - c3 * u_z
        int_y = integral_in @ x_y - c3 * u_y
        controller = control.ss(np.vstack([x_z, u_z, int_z]), np.vstack([x_y, u_y, int_y]),
                                u_z, u_y, dt)
    loop = -control.series(measured, controller)
    if delay_steps:
        delay = control.tf([1.0], [1.0] + [0.0] * int(delay_steps), dt)
        loop = control.series(control.ss(delay), loop)
    return control.ss(loop)


def discrete_margins(omega_n, zeta, eps, k_i, dt, inner_lag=0.0, estimator_gain=None,
                     command_input=True, delay_steps=0):
    """:func:`margins` of the sampled loop of :func:`discrete_loop`; same keys.

    Parameters
    ----------
    omega_n, zeta, eps, k_i : float
        The design, as :func:`gains`: rad/s, damping ratio, settling-time scale, rad/s.
    dt : float
        Sample time, s.
    inner_lag : float, optional
        Inner-loop time constant, s.
    estimator_gain : array_like, shape (2,), optional
        Steady-state Kalman gain of the pose filter, as :func:`discrete_loop`; None: true
        state.
    command_input : bool, optional
        The filter propagates with the commanded acceleration.
    delay_steps : int, optional
        Whole samples of transport delay between the plant and the controller.
    """
    return _margin_dict(discrete_loop(omega_n, zeta, eps, k_i, dt, inner_lag, estimator_gain,
                                      command_input, delay_steps))


# ---------------------------------------------------------------------------------------------
# the discrete controller with limits


@dataclass(frozen=True)
class CommandLimits:
    """Limits on the commanded acceleration.

    Parameters
    ----------
    accel_h : float
        Largest horizontal norm, m/s^2.
    accel_v : float
        Largest vertical magnitude, m/s^2.
    actuator : formation_core.flatness.ActuatorLimits
        Tilt and thrust range of the airframe, applied after the acceleration limits.
    """

    accel_h: float = 2.0
    accel_v: float = 1.0
    actuator: ActuatorLimits = ActuatorLimits()

    def __post_init__(self):
        for name in ('accel_h', 'accel_v'):
            positive(name, getattr(self, name), ' (m/s^2)')
        # tilt grows with |a_h| and falls with a_z, thrust grows with both: when the corners of
        # the acceleration box are feasible, the actuator limits can never bind inside it
        corners = np.array([[self.accel_h, 0.0, -self.accel_v], [self.accel_h, 0.0, self.accel_v],
                            [0.0, 0.0, -self.accel_v]])
        object.__setattr__(self, 'actuator_can_bind',
                           not bool(np.all(feasible(corners, self.actuator))))

    def apply(self, acceleration):
        """Clip a kinematic ENU acceleration (m/s^2): horizontal norm (direction kept),
        vertical magnitude, then tilt and thrust by ``formation_core.flatness``.

        Parameters
        ----------
        acceleration : array_like, shape (3,)
            Kinematic acceleration command, m/s^2, world ENU.

        Returns
        -------
        limited : numpy.ndarray, shape (3,)
        saturated : bool
        """
        acceleration = np.asarray(acceleration, dtype=float)
        limited = acceleration.copy()
        horizontal = math.hypot(limited[0], limited[1])
        if horizontal > self.accel_h:
            limited[:2] *= self.accel_h / horizontal
        limited[2] = min(max(limited[2], -self.accel_v), self.accel_v)
        if self.actuator_can_bind:
            limited, _ = limit_acceleration(limited, self.actuator)
        return limited, bool(np.any(np.abs(limited - acceleration) > 1e-9))


class AxisRpt:
    """The three-axis RPT loop in discrete time with output limits and anti-windup.

    Parameters
    ----------
    dt : float
        Control step, s (1 / rate).
    horizontal, vertical : RptGains
        Design of the x/y channels and of the z channel.
    limits : CommandLimits
    anti_windup : bool
        Freeze an axis's integral while its command is clipped and integrating would push
        further into the limit (conditional integration). False only for comparisons.
    blend_time : float
        Time constant, s, with which a hand-over offset (:meth:`bumpless`) fades out.
    """

    def __init__(self, dt, horizontal=HORIZONTAL, vertical=VERTICAL, limits=CommandLimits(),
                 anti_windup=True, blend_time=0.5):
        _check_dt(dt)
        self.blend_time = positive('blend_time', blend_time, ' of seconds')
        self.dt = float(dt)
        self.horizontal = horizontal
        self.vertical = vertical
        self.limits = limits
        self.anti_windup = bool(anti_windup)
        rows = [discrete_gains(*horizontal.as_tuple(), dt)] * 2 \
            + [discrete_gains(*vertical.as_tuple(), dt)]
        #: per-axis [K_i, K_p, K_d] of the discrete design, shape (3, 3)
        self.k = np.array([[row[0], row[1], row[2]] for row in rows])
        #: integral of the position error per axis, m s
        self.integral = np.zeros(3)
        #: hand-over offset added to the command, fading with ``blend_time``, m/s^2
        self.offset = np.zeros(3)

    def reset(self, integral=None):
        """Set the integral state (zero by default), m s, and drop any hand-over offset.

        Parameters
        ----------
        integral : array_like, shape (3,), optional
            Integral of the position error per axis, m s; zero when None.
        """
        self.integral = np.zeros(3) if integral is None else np.array(integral, dtype=float)
        self.offset = np.zeros(3)

    def command(self, error, error_rate, feedforward):
        """The unlimited RPT command ``a_r + K_i int e + K_p e + K_d e'``, m/s^2, shape (3,)
        (without the hand-over offset).

        Parameters
        ----------
        error : array_like, shape (3,)
            Position error ``p_r - p``, m, world ENU.
        error_rate : array_like, shape (3,)
            Velocity error ``v_r - v``, m/s.
        feedforward : array_like, shape (3,)
            Reference acceleration ``a_r``, m/s^2.
        """
        return (np.asarray(feedforward, dtype=float) + self.k[:, 0] * self.integral
                + self.k[:, 1] * error + self.k[:, 2] * error_rate)

    def bumpless(self, error, error_rate, feedforward, target):
        """Hand over without a jump: the next command starts at ``target`` (m/s^2).

        The difference between ``target`` (the last setpoint) and the RPT command for the new
        reference becomes an offset that fades out with time constant ``blend_time``; the
        integral state is left alone, so the loop keeps its designed response to the new
        error instead of hiding it in the integrator.

        Parameters
        ----------
        error : array_like, shape (3,)
            Position error to the new reference, m, world ENU.
        error_rate : array_like, shape (3,)
            Velocity error to the new reference, m/s.
        feedforward : array_like, shape (3,)
            Acceleration of the new reference, m/s^2.
        target : array_like, shape (3,)
            The command to start from (the last setpoint), m/s^2.
        """
        self.offset = np.asarray(target, dtype=float) - self.command(error, error_rate,
                                                                     feedforward)

    def step(self, error, error_rate, feedforward, integrate=True, dt=None):
        """One control step.

        Parameters
        ----------
        error : array_like, shape (3,)
            ``p_r - p``, m, world ENU.
        error_rate : array_like, shape (3,)
            ``v_r - v``, m/s.
        feedforward : array_like, shape (3,)
            Reference acceleration ``a_r``, m/s^2.
        integrate : bool
            Advance the integral state (False: frozen, e.g. stale pose).
        dt : float, optional
            Length of this step, s, for the integral update (default: the design step).

        Returns
        -------
        command : numpy.ndarray, shape (3,)
            Limited kinematic acceleration, m/s^2.
        saturated : bool
            The limits changed the command.
        """
        error = np.asarray(error, dtype=float)
        error_rate = np.asarray(error_rate, dtype=float)
        feedforward = np.asarray(feedforward, dtype=float)
        h = self.dt if dt is None else float(dt)
        raw = self.command(error, error_rate, feedforward) + self.offset
        self.offset = self.offset * math.exp(-h / self.blend_time)
        limited, saturated = self.limits.apply(raw)
        if integrate:
            c_e, c_rate, c_u = h, h * h / 2.0, h ** 3 / 6.0
            # exact ZOH update with the command actually applied (w = u - a_r)
            increment = c_e * error + c_rate * error_rate - c_u * (limited - feedforward)
            if self.anti_windup and saturated:
                excess = raw - limited
                pushing = (np.abs(excess) > 1e-9) & (excess * self.k[:, 0] * increment > 0)
                increment = np.where(pushing, 0.0, increment)
            self.integral = self.integral + increment
        return limited, saturated
