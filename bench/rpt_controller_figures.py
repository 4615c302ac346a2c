"""The deterministic closed-loop figures of src/rpt_controller/README.md (not timings).

``tools/with_env python bench/rpt_controller_figures.py`` prints, from the current code:

* the discrete F_a rows at 50 Hz against the continuous Eq. 24 rows, and what ``rpt.gains``
  gives for ``eps = 2`` against the printed row (which is unstable);
* the pose filter's effect: hover command noise and the phase margin as run (50 Hz, Kalman
  filter in the loop, 0.1 s inner loop) with and without the command as a known input and for
  several ``accel_noise``;
* the closed loop of ``test_tracks_a_trajectory_through_noise_lag_and_wind`` for four seeds
  (demonstration trajectory, 0.1 m UWB noise, 5 % drops, 4 ms jitter, seeded wind, 0.1 s
  inner loop): peak and rms tracking error, peak command against the limits;
* the real plan of ``test_real_plan.py`` (six drones, circle to tilted pentagram, radius
  1 m) flown by every drone: duration, planned and flown separation, tracking errors.

The margins table and the k_s = 0 / 50 table are ``python -m rpt_controller.margins_report``.
Everything is seeded: the same code prints the same figures.
"""

import argparse
import math
import sys

import numpy as np

from formation_core.flatness import feasible, tilt
from formation_core.model import Limits
from formation_core.separation import min_horizontal_separation
from rpt_controller import closed_loop, rpt
from rpt_controller.estimator import steady_state_gain
from rpt_controller.margins_report import demo_curve
from rpt_controller.tracker import TrackerConfig

DT = 0.02
SENSOR = closed_loop.Sensor(noise=0.1, drop=0.05, jitter=0.004)


def _row(values):
    return '[' + ', '.join(f'{v:.4g}' for v in values) + ']'


def gains_figures():
    print('## F_a rows')
    for name, design in (('x/y', rpt.HORIZONTAL), ('z', rpt.VERTICAL)):
        print(f'- {name}: continuous {_row(rpt.gains(*design.as_tuple()))}, '
              f'{1 / DT:g} Hz {_row(rpt.discrete_gains(*design.as_tuple(), DT))}')
    eps = 2.0
    for name, design in (('x/y', rpt.HORIZONTAL), ('z', rpt.VERTICAL)):
        w, zeta, _, k_i = design.as_tuple()
        k_p, k_d = w ** 2 + 2 * zeta * w * k_i, 2 * zeta * w + k_i
        printed = np.array([k_i * w ** 2, k_p, k_d, 1.0, -k_p / eps ** 2, -k_d / eps])
        for label, row in (('printed Eq. 24', printed),
                           ('rpt.gains', rpt.gains(w, zeta, eps, k_i))):
            # the feedback loop of [int p_e, p, v] (reference at rest): int p_e' = -p,
            # p' = v, v' = u = F_a[0] int p_e + F_a[4] p + F_a[5] v
            loop = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [row[0], row[4], row[5]]])
            poles = np.linalg.eigvals(loop)
            print(f'- {name} eps = 2, {label}: {_row(row)}, closed-loop poles '
                  + ', '.join(f'{p.real:.3f}{p.imag:+.3f}j' for p in poles)
                  + (' (unstable)' if np.max(poles.real) > 0 else ' (stable)'))


def _hover_noise(command_input, accel_noise=1.0, seed=0, duration=20.0):
    config = TrackerConfig(accel_noise=(accel_noise,) * 3, command_input=command_input)
    log = closed_loop.simulate(duration, [3.0, 8.0, 2.0], None, 0.0, config, inner_lag=0.1,
                               sensor=closed_loop.Sensor(noise=0.1), seed=seed)
    settled = log['time'] >= 2.0
    return float(np.sqrt(np.mean(log['command'][settled, :2] ** 2)))


def filter_figures():
    print('## Pose filter (0.1 m fixes at 50 Hz, 0.1 s inner loop, x/y)')
    print('| accel_noise | command input | hover command rms per axis (m/s^2) | '
          'PM as run (deg) |')
    print('| --- | --- | --- | --- |')
    for accel_noise, command_input in ((1.0, False), (1.0, True), (0.3, True), (2.0, True)):
        gain = steady_state_gain(0.1, accel_noise, DT)
        margin = rpt.discrete_margins(*rpt.HORIZONTAL.as_tuple(), DT, inner_lag=0.1,
                                      estimator_gain=gain, command_input=command_input)
        print(f'| {accel_noise:g} | {"yes" if command_input else "no"} | '
              f'{_hover_noise(command_input, accel_noise):.2f} | '
              f'{margin["phase_margin_deg"]:.1f} |')


def _errors(log):
    error = np.linalg.norm(log['error'][log['time'] >= 1.0], axis=1)
    return float(error.max()), float(math.sqrt(np.mean(error ** 2)))


def _command_ok(log, limits):
    command = log['command']
    return bool(np.hypot(command[:, 0], command[:, 1]).max() <= limits.accel_h + 1e-9
                and np.abs(command[:, 2]).max() <= limits.accel_v + 1e-9
                and np.all(feasible(command, limits.actuator)))


def closed_loop_figures(seeds=range(4)):
    print('## Closed loop, demonstration trajectory (as the tracking test, four seeds)')
    print('| seed | peak error (m) | rms error (m) | peak a_h (m/s^2) | peak tilt (deg) | '
          'within limits |')
    print('| --- | --- | --- | --- | --- | --- |')
    curve = demo_curve()
    config = TrackerConfig()
    for seed in seeds:
        log = closed_loop.simulate(14.0, curve.evaluate(0.0), curve, 1.0, config,
                                   inner_lag=0.1, sensor=SENSOR,
                                   disturbance=closed_loop.random_wind(seed + 10, sigma=0.1),
                                   seed=seed)
        peak, rms = _errors(log)
        command = log['command']
        print(f'| {seed} | {peak:.2f} | {rms:.2f} | '
              f'{np.hypot(command[:, 0], command[:, 1]).max():.2f} | '
              f'{np.degrees(tilt(command)).max():.1f} | '
              f'{"yes" if _command_ok(log, config.limits) else "NO"} |')


def real_plan_figures():
    from orca_planner import orca, scenarios
    from spline_smoother.smoother import smooth_plan

    print('## Real plan (test_real_plan.py: six drones, circle to tilted pentagram, r = 1 m)')
    starts, goals = scenarios.circle_to_pentagram()
    times, positions = orca.plan(starts, goals, radius=1.0, half_height=1.0)
    result = smooth_plan(times, positions, Limits(), radius=1.0, half_height=1.0)
    config = TrackerConfig()
    logs = [closed_loop.simulate(result.duration + 4.0, curve.evaluate(0.0), curve, 1.0,
                                 config, inner_lag=0.1, sensor=SENSOR,
                                 disturbance=closed_loop.random_wind(100 + index, sigma=0.1),
                                 seed=index)
            for index, curve in enumerate(result.curves)]
    errors = np.array([_errors(log) for log in logs])
    flown = min_horizontal_separation(np.stack([log['position'] for log in logs], axis=1),
                                      1.0)
    print(f'- duration {result.duration:.1f} s, safe {result.check.safe}, planned minimum '
          f'horizontal separation {result.check.min_horizontal_separation:.2f} m')
    print(f'- tracking error per drone: peak {errors[:, 0].min():.2f}-{errors[:, 0].max():.2f}'
          f' m, rms {errors[:, 1].min():.2f}-{errors[:, 1].max():.2f} m; commands within '
          f'limits: {all(_command_ok(log, config.limits) for log in logs)}')
    print(f'- flown minimum horizontal separation (vertically overlapping pairs) {flown:.2f} m')


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--skip-real-plan', action='store_true',
                        help='leave out the six-drone plan (planning takes a few seconds)')
    args = parser.parse_args(argv)
    gains_figures()
    print()
    filter_figures()
    print()
    closed_loop_figures()
    if not args.skip_real_plan:
        print()
        real_plan_figures()
    return 0


if __name__ == '__main__':
    sys.exit(main())
