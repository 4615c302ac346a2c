"""B-spline evaluation: the fast path of formation_core.bspline against the evaluator before it.

The *before* evaluator is the module as it was at ``--before`` (a git revision; default the
commit before the fast path), loaded from git into this process, so both run side by side in
one run on the same curve; ``scipy.interpolate.BSpline`` (compiled) is the peer. Printed, each
the median of interleaved repeats, with the ratios before/after and scipy/after:

* scalar: one time (the controllers' case): ``evaluate(s)``; position, velocity and
  acceleration as a controller needs them (before: three ``evaluate`` calls; after:
  ``state(s, 2)``, one span lookup), microseconds per call;
* vectorised: n times at once (the checker's, the report's case): position, and position,
  velocity and acceleration, for n = 10 .. 100 000, microseconds per call;
* a Tracker control step (rpt_controller, no ROS), tracking a trajectory whose curve is the
  before or the after class: what the fast path saves in every controller's step;
* the largest difference between before and after over the whole curve (it must be
  rounding only).

Usage: ``tools/with_env python bench/bspline_bench.py [--repeats 7] [--before REV]``.
"""

import argparse
import importlib.util
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.interpolate import BSpline

from formation_core import bspline as after_module
from formation_core.bspline import clamped_uniform_knots

ROOT = Path(__file__).resolve().parent.parent
MODULE = 'src/formation_core/formation_core/bspline.py'
#: The last commit with the de Boor evaluator (one de Boor pass per derivative order).
BEFORE = '7fa4002'


def load_before(revision):
    """The bspline module as it was at ``revision`` (from git), as a module object."""
    try:
        source = subprocess.run(['git', '-C', str(ROOT), 'show', f'{revision}:{MODULE}'],
                                check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        raise SystemExit(f'bspline_bench: cannot read {MODULE} at {revision} from git: '
                         f'{getattr(error, "stderr", "") or error}'.strip())
    directory = tempfile.mkdtemp(prefix='bspline_before_')
    path = Path(directory) / 'bspline_before.py'
    path.write_text(source)
    spec = importlib.util.spec_from_file_location('bspline_before', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def median_time(functions, repeats, number):
    """Median seconds per call of each function, repeats interleaved (noise hits all alike)."""
    samples = [[] for _ in functions]
    for _ in range(repeats):
        for i, function in enumerate(functions):
            began = time.perf_counter()
            for _ in range(number):
                function()
            samples[i].append((time.perf_counter() - began) / number)
    return [statistics.median(s) for s in samples]


def row(label, before, after, peer):
    return (f'  {label:34s} {before * 1e6:10.1f} {after * 1e6:10.1f} {peer * 1e6:10.1f}'
            f'   {before / after:6.1f} x  {peer / after:6.2f} x')


HEADER = (f'  {"":34s} {"before us":>10s} {"after us":>10s} {"scipy us":>10s}'
          f'   {"before/after":>8s} {"scipy/after":>8s}')


def tracker_step_cost(curve_class, knots, points, steps=2000):
    """Microseconds of a Tracker pose fix + control step, tracking a curve of that class."""
    from rpt_controller.tracker import STATE_TRACKING, Tracker
    curve = curve_class(knots, points, 3)
    tracker = Tracker()
    rng = np.random.default_rng(0)
    truth = curve.evaluate(np.arange(steps) / 50.0)
    noise = 0.1 * rng.standard_normal((steps, 3))
    tracker.on_trajectory(curve, 0.0, 1)
    began = time.perf_counter()
    for k in range(steps):
        t = k / 50.0
        tracker.on_pose(t - 0.005, truth[k] + noise[k])
        result = tracker.step(t)
    elapsed = time.perf_counter() - began
    assert result.state == STATE_TRACKING
    return elapsed / steps


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--before', default=BEFORE, help='git revision of the before module')
    args = parser.parse_args()
    before_module = load_before(args.before)

    # a CNUBS-like trajectory: cubic, 3-D, 60 uniform spans over 60 s (what the smoother fits)
    rng = np.random.default_rng(1)
    knots = clamped_uniform_knots(60, 60.0)
    points = np.cumsum(rng.normal(0.0, 0.3, (63, 3)), axis=0)
    before = before_module.BSplineCurve(knots, points, 3)
    after = after_module.BSplineCurve(knots, points, 3)
    peer = BSpline(knots, points, 3)

    grid = np.linspace(-1.0, 61.0, 20001)
    worst = max(float(np.max(np.abs(after.evaluate(grid, r) - before.evaluate(grid, r))))
                for r in range(5))
    worst_scalar = max(float(np.max(np.abs(after.evaluate(float(s), r)
                                           - before.evaluate(float(s), r))))
                       for s in grid[::50] for r in range(4))
    print(f'B-spline evaluation (cubic, 3-D, 60 spans; before = {args.before}, after = this '
          f'tree); median of {args.repeats} interleaved repeats')
    print(f'  largest |after - before| over 20 001 times, orders 0-4: {worst:.1e} (vectorised), '
          f'{worst_scalar:.1e} (scalar, orders 0-3)')

    print('scalar (one time per call):')
    print(HEADER)
    s = 23.456
    cases = [
        ('position evaluate(s)', lambda: before.evaluate(s), lambda: after.evaluate(s),
         lambda: peer(s)),
        ('velocity evaluate(s, 1)', lambda: before.evaluate(s, 1),
         lambda: after.evaluate(s, 1), lambda: peer(s, nu=1)),
        ('p, v, a (before: 3 calls; state)',
         lambda: (before.evaluate(s), before.evaluate(s, 1), before.evaluate(s, 2)),
         lambda: after.state(s, 2), lambda: (peer(s), peer(s, nu=1), peer(s, nu=2))),
    ]
    for label, b, a, p in cases:
        print(row(label, *median_time([b, a, p], args.repeats, 2000)))

    print('vectorised (n times per call):')
    print(HEADER)
    for n in (10, 100, 1000, 10_000, 100_000):
        times = np.linspace(0.0, 60.0, n)
        number = max(3, 20_000 // n)
        print(row(f'position, n = {n}', *median_time(
            [lambda: before.evaluate(times), lambda: after.evaluate(times),
             lambda: peer(times)], args.repeats, number)))
        print(row(f'p, v, a, n = {n}', *median_time(
            [lambda: [before.evaluate(times, r) for r in range(3)],
             lambda: after.state(times, 2),
             lambda: [peer(times, nu=r) for r in range(3)]], args.repeats, number)))

    print('Tracker pose fix + control step, tracking (rpt_controller, no ROS):')
    steps = [[], []]
    for _ in range(max(3, args.repeats // 2)):
        for i, cls in enumerate((before_module.BSplineCurve, after_module.BSplineCurve)):
            steps[i].append(tracker_step_cost(cls, knots, points))
    b, a = (statistics.median(x) for x in steps)
    print(f'  before {b * 1e6:.0f} us, after {a * 1e6:.0f} us per step ({b / a:.2f} x)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
