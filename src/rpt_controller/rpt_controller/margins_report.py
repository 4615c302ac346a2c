"""The figures of the package README: frequency-response margins and the virtual vehicle.

``rpt_margins`` (``install/rpt_controller/lib/rpt_controller/rpt_margins``) prints, as Markdown:

* the gain and phase margins of every channel with the paper's gains, loop broken at the plant
  input: the continuous double integrator, with first-order inner-loop lags, sampled at the
  control rate, and as the node runs it (sampled, with the pose Kalman filter in the loop);
* the virtual vehicle of Section 6.2 with ``k_s = 0`` and ``k_s = 50`` on the same disturbance
  (closed-loop simulation, :mod:`rpt_controller.closed_loop`).
"""

import argparse
import math
import sys

import numpy as np

from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.flatness import tilt
from rpt_controller import closed_loop, rpt
from rpt_controller.estimator import steady_state_gain
from rpt_controller.tracker import STATE_FINISHED, TrackerConfig


def margin_rows(inner_lags=(0.0, 0.05, 0.1, 0.2), dt=0.02, position_noise=0.1,
                accel_noise=1.0):
    """Margins per channel and loop model: a list of dicts (see :func:`rpt.margins`).

    Parameters
    ----------
    inner_lags : sequence of float, optional
        Inner-loop time constants of the continuous models, s.
    dt : float, optional
        Sample time of the discrete models, s.
    position_noise : float, optional
        Standard deviation of a fix, m (for the Kalman filter's gain).
    accel_noise : float, optional
        Square root of the acceleration noise spectral density, m/s^2/sqrt(Hz).
    """
    rows = []
    gain = steady_state_gain(position_noise, accel_noise, dt)
    for channel, design in (('x/y', rpt.HORIZONTAL), ('z', rpt.VERTICAL)):
        args = design.as_tuple()
        for lag in inner_lags:
            rows.append(dict(channel=channel, model=f'continuous, inner lag {lag:g} s',
                             **rpt.margins(*args, inner_lag=lag)))
        for lag in (0.0, 0.1):
            rows.append(dict(channel=channel, model=f'{1 / dt:g} Hz ZOH, inner lag {lag:g} s',
                             **rpt.discrete_margins(*args, dt, inner_lag=lag)))
            rows.append(dict(channel=channel,
                             model=f'{1 / dt:g} Hz ZOH + Kalman filter, inner lag {lag:g} s',
                             **rpt.discrete_margins(*args, dt, inner_lag=lag,
                                                    estimator_gain=gain)))
    return rows


def demo_curve():
    """The demonstration trajectory: 4 m in x, 3 m in y, 1 m up in 10 s, rest to rest."""
    points = np.array([[1, 1, 1.5], [1, 1, 1.5], [1, 1, 1.5], [2, 1.5, 1.8], [3.5, 3, 2.3],
                       [5, 4, 2.5], [5, 4, 2.5], [5, 4, 2.5]], dtype=float)
    return BSplineCurve(clamped_uniform_knots(len(points) - 3, 10.0), points, 3)


#: The demonstration disturbance: a 2 s head wind against the motion while it accelerates.
GUST = dict(start=2.0, duration=2.0, acceleration=(-1.0, -0.8, 0.0))


def virtual_vehicle(k_s, noise=0.001, seed=1, duration=16.0):
    """Fly :func:`demo_curve` into :data:`GUST` with virtual-vehicle gain ``k_s``.

    Parameters
    ----------
    k_s : float
        1/m.
    noise : float
        UWB noise standard deviation, m (the filter is told the same, at least 1 cm).
    seed : int
        Seeds the fix noise.
    duration : float
        Simulated time, s.

    Returns
    -------
    dict
        ``peak_accel_h`` (m/s^2), ``peak_tilt_deg``, ``saturated_steps``,
        ``peak_reference_error`` (m, from the slowed reference), ``peak_plan_error`` (m, from
        the plan at real time), ``mean_s_dot``, ``final_virtual_time`` (s, of 10 s) and
        ``finished`` at the end of ``duration``.
    """
    curve = demo_curve()
    config = TrackerConfig(k_s=k_s, position_noise=(max(noise, 0.01),) * 3)
    log = closed_loop.simulate(duration, curve.evaluate(0.0), curve, 1.0, config,
                               inner_lag=0.1, sensor=closed_loop.Sensor(noise=noise),
                               disturbance=closed_loop.gust(**GUST), seed=seed)
    command = log['command']
    flying = log['time'] >= 1.0
    return {
        'peak_accel_h': float(np.max(np.hypot(command[:, 0], command[:, 1]))),
        'peak_tilt_deg': float(np.degrees(np.max(tilt(command)))),
        'saturated_steps': int(np.sum(log['saturated'])),
        'peak_reference_error': float(np.max(np.linalg.norm(
            log['reference'][flying] - log['position'][flying], axis=1))),
        'peak_plan_error': float(np.max(np.linalg.norm(log['error'][flying], axis=1))),
        'mean_s_dot': float(np.mean(log['s_dot'][flying])),
        'final_virtual_time': float(log['s'][-1]),
        'finished': bool(log['state'][-1] == STATE_FINISHED),
    }


def _db(value):
    return '-' if math.isinf(value) else f'{value:+.1f}'


def main(argv=None):
    """Print the margin table, then the virtual-vehicle table, as Markdown (the package README's).

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``--skip-virtual-vehicle``); ``sys.argv[1:]`` when None.
    """
    parser = argparse.ArgumentParser(prog='rpt_margins', description=__doc__.split('\n')[0])
    parser.add_argument('--skip-virtual-vehicle', action='store_true',
                        help='print the margins only')
    args = parser.parse_args(argv)
    print('| channel | loop | GM down (dB) | GM up (dB) | PM (deg) | crossover (rad/s) |')
    print('| --- | --- | --- | --- | --- | --- |')
    for row in margin_rows():
        print(f'| {row["channel"]} | {row["model"]} | {_db(row["gain_margin_lower_db"])} | '
              f'{_db(row["gain_margin_upper_db"])} | {row["phase_margin_deg"]:.1f} | '
              f'{row["crossover_rad_s"]:.2f} |')
    if args.skip_virtual_vehicle:
        return 0
    print()
    print('| UWB noise (m) | k_s | peak a_h (m/s^2) | peak tilt (deg) | saturated steps | '
          'peak error to reference (m) | peak error to plan (m) | mean ds/dt | s at 16 s (s) |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    for noise in (0.001, 0.1):
        for k_s in (0.0, 50.0):
            result = virtual_vehicle(k_s, noise)
            print(f'| {noise:g} | {k_s:g} | {result["peak_accel_h"]:.2f} | '
                  f'{result["peak_tilt_deg"]:.1f} | {result["saturated_steps"]} | '
                  f'{result["peak_reference_error"]:.2f} | {result["peak_plan_error"]:.2f} | '
                  f'{result["mean_s_dot"]:.2f} | {result["final_virtual_time"]:.1f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
