"""The two continuous-time checkers against their versions at an earlier commit (issue 17).

Loads ``orca_planner/checks.py`` and ``spline_smoother/check.py`` (or ``checks.py``) as they
were at ``--ref`` beside the current ones (they run on the current ``formation_core``; only
what they call of it must still exist) and times, interleaved, CPU time (``process_time``: the
2-core machine is shared, wall time moves by tens of percent): ``conflicts`` and
``min_horizontal_separation`` of ORCA plans of ``scenarios.random_cube`` (radius 1 m,
half-height 1 m), and ``check_plan`` of the same plans smoothed. Prints a Markdown table:
before/after minimum and median, ratio after / before.

Usage: tools/with_env python bench/separation_checks.py [--ref 4542690] [--repeats 21]
"""

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time

from formation_core.model import Limits
from orca_planner import checks as orca_checks, orca, scenarios
from spline_smoother import checks as spline_checks
from spline_smoother.smoother import smooth_plan

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _old(ref, paths, name, folder):
    """The first of ``paths`` that exists at ``ref``, imported as module ``name``."""
    for path in paths:
        shown = subprocess.run(['git', '-C', TOP, 'show', f'{ref}:{path}'],
                               capture_output=True, text=True)
        if shown.returncode == 0:
            file = os.path.join(folder, name + '.py')
            with open(file, 'w', encoding='utf-8') as stream:
                stream.write(shown.stdout)
            spec = importlib.util.spec_from_file_location(name, file)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            return module
    raise SystemExit(f'none of {paths} at {ref}')


def _pair(label, before, after, repeats):
    a, b = [], []
    for _ in range(repeats):
        start = time.process_time()
        before()
        a.append(time.process_time() - start)
        start = time.process_time()
        after()
        b.append(time.process_time() - start)
    a.sort()
    b.sort()
    m = repeats // 2
    print(f'| {label} | {a[0] * 1e3:.1f} | {b[0] * 1e3:.1f} | {b[0] / a[0]:.2f} | '
          f'{a[m] * 1e3:.1f} | {b[m] * 1e3:.1f} | {b[m] / a[m]:.2f} |')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ref', default='4542690')
    parser.add_argument('--repeats', type=int, default=21)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        old_orca = _old(args.ref, ['src/orca_planner/orca_planner/checks.py'],
                        'old_orca_checks', folder)
        old_spline = _old(args.ref, ['src/spline_smoother/spline_smoother/check.py',
                                     'src/spline_smoother/spline_smoother/checks.py'],
                          'old_spline_checks', folder)
    print(f'checks at {args.ref} (before) and now (after), CPU ms, {args.repeats} interleaved '
          'runs (fewer for the larger check_plan cases)')
    print('| case | before min | after min | ratio | before median | after median | ratio |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    for n in (200, 1000):
        starts, goals = scenarios.random_cube(n, 0)
        plan = orca.plan_detailed(starts, goals, 1.0, 1.0)
        times, positions = plan.times, plan.positions
        _pair(f'orca_planner `conflicts`, {n} drones',
              lambda: old_orca.conflicts(times, positions, 1.0, 1.0),
              lambda: orca_checks.conflicts(times, positions, 1.0, 1.0), args.repeats)
        _pair(f'orca_planner `min_horizontal_separation`, {n} drones',
              lambda: old_orca.min_horizontal_separation(times, positions, 1.0, 4.0),
              lambda: orca_checks.min_horizontal_separation(times, positions, 1.0, 4.0),
              args.repeats)
    for n in (6, 50, 200):
        starts, goals = scenarios.random_cube(n, 1)
        times, positions = orca.plan(starts, goals, 1.0, 1.0)
        curves = smooth_plan(times, positions, Limits(), 1.0, 1.0).curves
        _pair(f'spline_smoother `check_plan`, {n} drones',
              lambda: old_spline.check_plan(curves, 1.0, 1.0, Limits()),
              lambda: spline_checks.check_plan(curves, 1.0, 1.0, Limits()),
              max(3, args.repeats // (3 if n < 200 else 5)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
