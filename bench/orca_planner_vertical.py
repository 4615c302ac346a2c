"""The planner with its vertical motion planned (issue 12) against the one before, on flat and
stacked switches.

    tools/with_env python bench/orca_planner_vertical.py [--baseline 7fa4002] [--seeds 50]
        [--big 1000] [--draws 40]
    tools/with_env python bench/orca_planner_vertical.py --smooth 5

For each case: planning time (s, the whole ``plan_detailed`` call, compiled core loaded),
transition duration (s) of this planner and of the baseline (the planner at git ``--baseline``,
loaded beside it by ``bench/_baseline.py``; "refused" when it raises), and the ratio of the
duration to the straight-line lower bound (``orca.straight_line_bound``: each drone's straight
leg, horizontal and vertical each at the limits with trapezoidal profiles, the slowest drone).
The nominal ORCA plan has no acceleration limit, so its ratio can be below 1; the flown
(smoothed) plan is longer: ``--smooth SEEDS`` prints instead the duration of the plan that
``formation plan`` writes (``spline_smoother.smoother.smooth_plan`` with ``Limits()`` and
``ActuatorLimits()``) and its ratio to the bound, for both planners.

Cases: flat swaps of 2-8 drones (r = h = 1 m), the paper's six drones to the tilted pentagram,
``--seeds`` random 50-drone cubes and one ``--big``-drone cube (the paper's study setup), the
downwash cases of 2-5 stacked drones at the show's r = 0.75 m, h = 1 m (a 12 m tall room for
the taller columns), and ``--draws`` random draws with stacked points in the show's room.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _baseline  # noqa: E402
from formation_core.model import Room  # noqa: E402
from orca_planner import orca, scenarios  # noqa: E402

LIMITS = (1.0, 1.0, 0.5, 0.5)   # v_h, a_h, v_v, a_v
TALL = Room(-6.0, 13.0, 0.0, 16.0, 0.0, 12.0)


def timed(module, starts, goals, **kwargs):
    began = time.perf_counter()
    try:
        result = module.plan_detailed(starts, goals, **kwargs)
    except module.PlanningError:
        return None, time.perf_counter() - began
    return result, time.perf_counter() - began


def row(label, starts, goals, old, **kwargs):
    new, seconds = timed(orca, starts, goals, **kwargs)
    base, _ = timed(old, starts, goals, **kwargs)
    bound = orca.straight_line_bound(starts, goals, *LIMITS)
    ours = f'{new.transition_duration:.2f}' if new else 'refused'
    theirs = f'{base.transition_duration:.2f}' if base else 'refused'
    ratio = f'{new.transition_duration / bound:.2f}' if new and bound > 0 else '-'
    print(f'| {label} | {seconds:.3f} | {ours} | {theirs} | {bound:.2f} | {ratio} |',
          flush=True)
    return new, base, bound


def flown(result, radius, half_height, room):
    """Duration of the smoothed plan (``spline_smoother.smoother.smooth_plan``, the one
    ``formation plan`` flies), s, or None when smoothing fails."""
    from formation_core.flatness import ActuatorLimits
    from formation_core.model import Limits
    from spline_smoother.smoother import SmoothingError, smooth_plan
    if result is None:
        return None
    try:
        return smooth_plan(result.times, result.positions, Limits(), radius, half_height,
                           ActuatorLimits(), room).duration
    except SmoothingError:
        return None


def smoothed(old, seeds):
    """The flown (smoothed) durations and their ratio to the bound, both planners."""
    def text(value, bound):
        return 'refused' if value is None else f'{value:.2f} ({value / bound:.2f})'

    print('\n| case | flown (s) (ratio) | baseline flown (s) (ratio) | bound (s) |')
    print('| --- | --- | --- | --- |')
    cases = [(f'flat swap {n}', *scenarios.swap(n, radius=5.0 if n <= 4 else 6.0), 1.0, None)
             for n in (2, 4)]
    cases.append(('six drones to the tilted pentagram', *scenarios.circle_to_pentagram(), 1.0,
                  None))
    cases += [(f'random 50 seed {seed}', *scenarios.random_cube(50, seed), 1.0, None)
              for seed in range(seeds)]
    cases += [(f'{case} {n}', *scenarios.downwash_case(case, n), 0.75,
               Room() if n <= 3 else TALL)
              for case in scenarios.DOWNWASH_CASES for n in (2, 3, 4, 5)]
    for label, starts, goals, radius, room in cases:
        bound = orca.straight_line_bound(starts, goals, *LIMITS)
        values = []
        for module in (orca, old):
            result, _ = timed(module, starts, goals, radius=radius, half_height=1.0,
                              room=room)
            values.append(flown(result, radius, 1.0, room))
        print(f'| {label} | {text(values[0], bound)} | {text(values[1], bound)} | '
              f'{bound:.2f} |', flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--baseline', default='7fa4002')
    parser.add_argument('--seeds', type=int, default=50)
    parser.add_argument('--big', type=int, default=1000)
    parser.add_argument('--draws', type=int, default=40)
    parser.add_argument('--smooth', type=int, default=None, metavar='SEEDS',
                        help='only the flown (smoothed) durations, with SEEDS random cubes')
    args = parser.parse_args()
    old = _baseline.load(args.baseline)
    if args.smooth is not None:
        smoothed(old, args.smooth)
        return
    # load (or compile) both cores before timing
    s, g = scenarios.swap(2)
    orca.plan_detailed(s, g)
    old.plan_detailed(s, g)
    print('| case | plan (s) | duration (s) | baseline (s) | bound (s) | ratio |')
    print('| --- | --- | --- | --- | --- | --- |')
    for n in (2, 4, 6, 8):
        starts, goals = scenarios.swap(n, radius=5.0 if n <= 4 else 6.0, height=2.0)
        row(f'flat swap {n}', starts, goals, old, radius=1.0, half_height=1.0)
    starts, goals = scenarios.circle_to_pentagram()
    row('six drones to the tilted pentagram', starts, goals, old, radius=1.0, half_height=1.0)
    ratios, worse, better, plan_times = [], 0, 0, []
    for seed in range(args.seeds):
        starts, goals = scenarios.random_cube(50, seed)
        new, seconds = timed(orca, starts, goals, seed=seed)
        base, _ = timed(old, starts, goals, seed=seed)
        plan_times.append(seconds)
        bound = orca.straight_line_bound(starts, goals, *LIMITS)
        ratios.append(new.transition_duration / bound)
        worse += new.transition_duration > base.transition_duration + 1e-9
        better += new.transition_duration < base.transition_duration - 1e-9
    print(f'| random 50 x {args.seeds} seeds | median {np.median(plan_times):.3f}, max '
          f'{max(plan_times):.3f} | {better} shorter, {worse} longer, '
          f'{args.seeds - better - worse} equal | | | median {np.median(ratios):.2f}, max '
          f'{max(ratios):.2f} |', flush=True)
    if args.big:
        side = 30.0 * (args.big / 50.0) ** (1.0 / 3.0)
        starts, goals = scenarios.random_cube(args.big, 0, side=side)
        row(f'random {args.big}', starts, goals, old)
    for case in scenarios.DOWNWASH_CASES:
        for n in (2, 3, 4, 5):
            starts, goals = scenarios.downwash_case(case, n)
            row(f'{case} {n}', starts, goals, old, radius=0.75, half_height=1.0,
                room=Room() if n <= 3 else TALL)
    planned, old_planned, ratios, plan_times = 0, 0, [], []
    for seed in range(args.draws):
        starts, goals = scenarios.stacked_draw(seed, n=6, radius=0.9)
        new, seconds = timed(orca, starts, goals, radius=0.75, half_height=1.0, seed=seed,
                             room=Room())
        base, _ = timed(old, starts, goals, radius=0.75, half_height=1.0, seed=seed,
                        room=Room())
        old_planned += base is not None
        if new is not None:
            planned += 1
            plan_times.append(seconds)
            bound = orca.straight_line_bound(starts, goals, *LIMITS)
            ratios.append(new.transition_duration / bound)
    print(f'| stacked draws, 6 drones x {args.draws} | median {np.median(plan_times):.3f}, '
          f'max {max(plan_times):.3f} | {planned} of {args.draws} planned | {old_planned} '
          f'planned | | median {np.median(ratios):.2f}, max {max(ratios):.2f} |')


if __name__ == '__main__':
    main()
