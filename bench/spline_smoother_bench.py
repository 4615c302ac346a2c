"""Time smoothing plus checking (spline_smoother) for 6, 50 and 1000 drones.

Scenario per team size: a hexagonal lattice (3 m spacing, radius 1 m vehicles, half-height
1 m) turned about its centre (the outermost drone moves at most 8 m), shifted 8 m along x and
lifted 1 m. ``--planner orca`` (default): the nominal paths are ``orca_planner.orca.plan``
from the lattice to its moved copy (10-20 s transitions). ``--planner synthetic``: the rigid
motion itself over 15 s, sampled at 0.25 s with the velocity switched on at the first step
and off at the last, as ORCA hands over.

Printed per n: the nominal and smoothed durations, the wall time of ``smooth_plan`` (fit of
every drone on one shared OSQP setup, limitation of maneuver, local refinement, continuous
check), of the fit alone and of the check alone, and two peers run in the same script:

* fit peer: ``cnubs.fit`` per drone (a fresh QP and OSQP setup for each drone, no sharing,
  no warm start); ratio = peer / ours;
* check peer: fixed-step sampling at 1 ms of every pair (cylinder rule at samples only, not
  rigorous); ratio = peer / ours (skipped above ``--peer-max`` drones).

Usage: tools/with_env python bench/spline_smoother_bench.py [--counts 6 50 1000]
       [--planner synthetic|orca] [--peer-max 50]
"""

import argparse
import math
import time

import numpy as np

from formation_core.bspline import BSplineCurve
from formation_core.model import Limits
from formation_core.separation import pair_indices, pair_distances
from spline_smoother import checks, cnubs
from spline_smoother.smoother import SmootherOptions, _Team, smooth_plan

RADIUS, HALF_HEIGHT, SPACING, DT = 1.0, 1.0, 3.0, 0.25


def lattice(n):
    """n points of a hexagonal lattice, closest to its centre first, centred at 0."""
    side = int(math.ceil(math.sqrt(n))) + 2
    u, v = np.meshgrid(np.arange(-side, side + 1), np.arange(-side, side + 1))
    points = np.column_stack([(u + 0.5 * (v % 2)).ravel() * SPACING,
                              v.ravel() * SPACING * math.sqrt(3) / 2])
    order = np.argsort(np.hypot(points[:, 0], points[:, 1]), kind='stable')
    points = points[order[:n]]
    return points - points.mean(axis=0)


def motion(n):
    """Turn (outermost drone moves at most 8 m), shift 8 m along x, climb 1 m."""
    flat = lattice(n)
    reach = max(float(np.max(np.hypot(flat[:, 0], flat[:, 1]))), SPACING)
    return min(8.0 / reach, math.pi / 3), np.array([8.0, 0.0, 1.0])


def rigid(flat, angle, shift, height=3.0):
    """The lattice turned by ``angle`` and moved by ``shift``: (n, 3)."""
    cos, sin = math.cos(angle), math.sin(angle)
    return np.column_stack([cos * flat[:, 0] - sin * flat[:, 1],
                            sin * flat[:, 0] + cos * flat[:, 1],
                            np.full(len(flat), height)]) + shift


def synthetic(n):
    """The rigid motion itself, sampled every 0.25 s over 15 s at constant rates."""
    flat = lattice(n)
    angle, shift = motion(n)
    times = np.arange(0.0, 15.0 + 1e-9, DT)
    return times, np.stack([rigid(flat, angle * t / 15.0, shift * t / 15.0) for t in times])


def from_orca(n):
    """ORCA nominal paths from the lattice to its turned and shifted copy."""
    from orca_planner.orca import plan
    flat = lattice(n)
    angle, shift = motion(n)
    return plan(rigid(flat, 0.0, np.zeros(3)), rigid(flat, angle, shift), radius=RADIUS,
                half_height=HALF_HEIGHT, dt=DT)


def fit_peer(times, positions, limits, plan_times):
    started = time.perf_counter()
    for drone in range(positions.shape[1]):
        cnubs.fit(plan_times, positions[:, drone], limits.v_h, limits.a_h, limits.v_v,
                  limits.a_v)
    return time.perf_counter() - started


def fit_ours(times, positions, limits, rate):
    team = _Team(times, positions, limits, SmootherOptions(), None)
    team.rate[:] = rate
    started = time.perf_counter()
    team.fit_all()
    return time.perf_counter() - started


def check_peer(curves, step=0.001):
    """Cylinder rule at 1 ms samples for every pair (the naive, sample-only check)."""
    started = time.perf_counter()
    end = max(c.end for c in curves)
    pairs = pair_indices(len(curves))
    worst = math.inf
    for chunk in np.array_split(np.arange(0.0, end + step / 2, step), max(1, int(end))):
        positions = np.stack([c(chunk) for c in curves], axis=1)
        horizontal, vertical = pair_distances(positions, pairs)
        overlap = vertical < 2 * HALF_HEIGHT
        if np.any(overlap):
            worst = min(worst, float(np.min(horizontal[overlap])))
    return time.perf_counter() - started, worst


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--counts', type=int, nargs='+', default=[6, 50, 1000])
    parser.add_argument('--planner', choices=('synthetic', 'orca'), default='orca')
    parser.add_argument('--peer-max', type=int, default=50,
                        help='largest team for the 1 ms sampling peer (default 50)')
    args = parser.parse_args()
    limits = Limits()
    print(f'planner: {args.planner}; radius {RADIUS} m, half-height {HALF_HEIGHT} m, '
          f'limits {limits}')
    header = ('n', 'nominal s', 'smoothed s', 'smooth_plan s', 'fit s', 'fit peer s',
              'ratio', 'check s', 'check peer s', 'ratio', 'min sep m', 'rounds')
    print(' | '.join(header))
    for n in args.counts:
        times, positions = (from_orca if args.planner == 'orca' else synthetic)(n)
        started = time.perf_counter()
        result = smooth_plan(times, positions, limits, RADIUS, HALF_HEIGHT)
        total = time.perf_counter() - started
        rate = np.diff(result.plan_times) / np.diff(times)
        ours = fit_ours(times, positions, limits, rate)
        peer = fit_peer(times, positions, limits, result.plan_times)
        curves = [BSplineCurve(c.knots, c.control_points) for c in result.curves]
        started = time.perf_counter()
        report = checks.check_plan(curves, RADIUS, HALF_HEIGHT, limits)
        checking = time.perf_counter() - started
        if n <= args.peer_max:
            sampled, worst = check_peer(curves)
            peer_check = f'{sampled:.3f} | {sampled / checking:.1f}'
            assert worst >= report.min_horizontal_separation - checks.TOLERANCE - 1e-9
        else:
            peer_check = '- | -'
        print(f'{n} | {times[-1]:.2f} | {result.duration:.2f} | {total:.3f} | {ours:.3f} | '
              f'{peer:.3f} | {peer / ours:.1f} | {checking:.3f} | {peer_check} | '
              f'{report.min_horizontal_separation:.3f} | {result.rounds}')


if __name__ == '__main__':
    main()
