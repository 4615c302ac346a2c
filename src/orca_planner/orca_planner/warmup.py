"""Compile the planner core ahead of its first use: ``python -m orca_planner.warmup``.

:mod:`orca_planner.core` is numba-compiled with ``cache=True``: the first call of each
function on a machine compiles it (about 30 s for the whole core on the 2-core machine) and
stores the machine code in numba's cache, which later processes load in about a second.
``make setup`` runs this module once after the build (``tools/setup.sh``), so that the first
switch after setup plans as fast as the rest. It plans two small switches that reach every
compiled function with the argument types the planner uses: a column of stacked drones
fanning out to a line inside a room (the vertical constraints, the sidesteps, the walls) and a
flat swap (the horizontal ORCA with its fallback).

Prints one line: the compiled functions loaded from the cache and those compiled now.
"""

import sys
import time

import numpy as np

from orca_planner import core, orca, scenarios


def dispatchers():
    """The numba dispatchers of :mod:`orca_planner.core`, by name."""
    return {name: value for name, value in vars(core).items()
            if hasattr(value, 'stats') and hasattr(value, 'py_func')}


def cache_counts():
    """``(hits, misses)``: signatures loaded from numba's cache and compiled in this process."""
    hits = misses = 0
    for dispatcher in dispatchers().values():
        hits += sum(dispatcher.stats.cache_hits.values())
        misses += sum(dispatcher.stats.cache_misses.values())
    return hits, misses


def warm():
    """Plan the two warm-up switches (compiling or loading the core). Returns the seconds."""
    began = time.perf_counter()
    starts, goals = scenarios.downwash_case('column_to_line', 3, half_height=1.0)
    orca.plan_detailed(starts, goals, radius=0.75, half_height=1.0, room=(0, 7, 0, 16, 0, 10))
    starts, goals = scenarios.swap(4, radius=2.5, height=2.0)
    orca.plan_detailed(starts, goals, radius=0.75, half_height=1.0)
    return time.perf_counter() - began


def main(argv=None):
    """Plan the warm-up switches and print the time taken and the compile-cache counts.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments; none are used.
    """
    seconds = warm()
    hits, misses = cache_counts()
    print(f'orca_planner warm-up: {seconds:.1f} s, {hits} compiled functions loaded from the '
          f'cache, {misses} compiled now')
    return 0


if __name__ == '__main__':
    np.seterr(all='ignore')
    sys.exit(main())
