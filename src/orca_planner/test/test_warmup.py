"""First use: after the warm-up of ``make setup`` no switch compiles the planner core."""

import json
import os
import subprocess
import sys

import pytest

#: Switches of every kind the planner meets, planned in a fresh process after the warm-up;
#: prints the cache hits and misses of the compiled core.
PLANS = """
import json
import numpy as np
from formation_core.model import Room
from orca_planner import orca, scenarios, warmup
cases = [scenarios.swap(6, radius=3.0, height=2.0), scenarios.circle_to_pentagram(),
         scenarios.random_cube(50, 3), scenarios.downwash_case('column_reversed', 3),
         scenarios.downwash_case('column_to_ring', 2)]
for k, (starts, goals) in enumerate(cases):
    room = Room() if k >= 3 else None
    orca.plan_detailed(starts, goals, 0.75 if room else 1.0, 1.0, seed=k, room=room,
                       arrival_time=12.0 if k == 1 else 0.0)
hits, misses = warmup.cache_counts()
print(json.dumps({'hits': hits, 'misses': misses}))
"""


def run(code, cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    done = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


@pytest.mark.timeout(1800)
def test_after_the_warm_up_nothing_compiles(tmp_path):
    cache = tmp_path / 'numba_cache'
    # a fresh cache: the warm-up compiles the core (what make setup does on a fresh clone)
    line = run('from orca_planner import warmup; warmup.main()', cache)
    assert 'compiled now' in line and ' 0 compiled now' not in line
    assert any(cache.rglob('*.nbi'))
    # a later process plans every kind of switch from the cache alone
    counts = json.loads(run(PLANS, cache).strip().splitlines()[-1])
    assert counts['misses'] == 0
    assert counts['hits'] >= 5
