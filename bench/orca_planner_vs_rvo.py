"""Per-agent-step cost of the ORCA planner against RVO2-3D and RVO2 on the same scenarios.

Random starts and goals in a cube at the paper's density (50 drones in 30 m x 30 m x 30 m,
CAPT's separation condition, Hungarian assignment) for n = 50, 200, 1000: each scenario is
planned by ``orca_planner.orca.plan_detailed`` and the same starts, goals, radius, time step,
horizon, neighbour distance and speed go through RVO2-3D (``rvo23d``, the C++ reference, 3-D
spheres) and RVO2 (``pyrvo``, 2-D discs, the horizontal projection) for as many steps, all in
this one run. Costs are wall time per agent and step, best of ``--repeats``; the ratio is ours
over theirs (below 1: ours is cheaper). Then the many-seed safety study of Fig. 9 (no
conflict, synchronized arrival, and how often CAPT's straight lines conflict) and the peak
memory of a plan against n (tracemalloc, and the peak RSS growth in a fresh process as a
cross-check: tracemalloc does not see arrays allocated inside numba-compiled code).

Run: ``tools/with_env python bench/orca_planner_vs_rvo.py`` (well under a minute).
"""

import argparse
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pyrvo
import rvo23d

from orca_planner import capt, checks, orca, scenarios

RADIUS = 1.0
HALF_HEIGHT = 1.0
V_H = 1.0
V_V = 0.5
DT = 0.25
TAU = orca.DEFAULT_TAU
#: The planner's neighbour search radius: pairs farther apart cannot meet within tau.
NEIGHBOR_DIST = 2 * RADIUS + 2 * V_H * TAU


def timed_plan(starts, goals):
    """Plan and return (result, total seconds, seconds inside the ORCA simulation)."""
    inner = orca._simulate
    spent = [0.0]

    def simulate(*args):
        start = time.perf_counter()
        try:
            return inner(*args)
        finally:
            spent[0] += time.perf_counter() - start

    orca._simulate = simulate
    try:
        start = time.perf_counter()
        result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, V_H, V_V, DT, TAU)
        total = time.perf_counter() - start
    finally:
        orca._simulate = inner
    return result, total, spent[0]


def preferred(position, goal):
    delta = goal - position
    dist = np.linalg.norm(delta, axis=1)
    far = dist >= V_H * DT
    return np.where(far[:, None], delta / np.maximum(dist, 1e-12)[:, None] * V_H, delta / DT)


def run_rvo2_3d(starts, goals, steps, max_neighbors):
    """RVO2-3D for ``steps``: (seconds per agent-step with the Python loop, in doStep only)."""
    n = len(starts)
    sim = rvo23d.PyRVOSimulator(DT, NEIGHBOR_DIST, max_neighbors, TAU, RADIUS, V_H)
    for p in starts:
        sim.addAgent(tuple(float(v) for v in p))
    in_step = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        position = np.array([sim.getAgentPosition(i) for i in range(n)])
        for i, v in enumerate(preferred(position, goals)):
            sim.setAgentPrefVelocity(i, (float(v[0]), float(v[1]), float(v[2])))
        step_start = time.perf_counter()
        sim.doStep()
        in_step += time.perf_counter() - step_start
    total = time.perf_counter() - start
    return total / (n * steps), in_step / (n * steps)


def run_rvo2_2d(starts, goals, steps, max_neighbors):
    """RVO2 on the horizontal projection: (per agent-step with the loop, in do_step only)."""
    n = len(starts)
    sim = pyrvo.RVOSimulator(DT, NEIGHBOR_DIST, max_neighbors, TAU, TAU, RADIUS, V_H)
    for p in starts:
        sim.add_agent((float(p[0]), float(p[1])))
    in_step = 0.0
    start = time.perf_counter()
    for _ in range(steps):
        position = np.array([sim.get_agent_position(i).to_tuple() for i in range(n)])
        for i, v in enumerate(preferred(position, goals[:, :2])):
            sim.set_agent_pref_velocity(i, (float(v[0]), float(v[1])))
        step_start = time.perf_counter()
        sim.do_step()
        in_step += time.perf_counter() - step_start
    total = time.perf_counter() - start
    return total / (n * steps), in_step / (n * steps)


def cost_table(sizes, repeats, max_neighbors):
    print(f'Per-agent-step cost, us (best of {repeats}); ratio = ours total / theirs')
    print(f'{"n":>5} {"side m":>7} {"steps":>6} {"plan s":>7} {"ours":>7} {"core":>7} '
          f'{"3D step":>8} {"3D loop":>8} {"2D step":>8} {"2D loop":>8} '
          f'{"vs 3D step":>10} {"vs 3D loop":>10} {"vs 2D step":>10}')
    for n in sizes:
        starts, goals = scenarios.random_cube(n, 1)
        side = 30.0 * (n / 50.0) ** (1.0 / 3.0)
        best = r3 = r2 = None
        # the three interleaved in every repeat, so a change of the machine's load between
        # them biases the ratios less; best of the repeats for each
        for _ in range(repeats):
            result, total, core = timed_plan(starts, goals)
            if best is None or total < best[1]:
                best = (result, total, core)
            steps = len(result.times) - 1
            r3 = min(filter(None, (r3, run_rvo2_3d(starts, goals, steps, max_neighbors))),
                     key=lambda c: c[1])
            r2 = min(filter(None, (r2, run_rvo2_2d(starts, goals, steps, max_neighbors))),
                     key=lambda c: c[1])
        result, total, core = best
        assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == []
        ours = total / result.agent_steps
        ours_core = core / result.agent_steps
        us = 1e6
        print(f'{n:5d} {side:7.1f} {result.steps:6d} {total:7.3f} {ours * us:7.2f} '
              f'{ours_core * us:7.2f} {r3[1] * us:8.2f} {r3[0] * us:8.2f} {r2[1] * us:8.2f} '
              f'{r2[0] * us:8.2f} {ours / r3[1]:10.2f} {ours / r3[0]:10.2f} '
              f'{ours / r2[1]:10.2f}')


def safety_study(seeds):
    durations, plan_seconds, capt_conflicts = [], [], 0
    for seed in range(seeds):
        starts, goals = scenarios.random_cube(50, seed)
        start = time.perf_counter()
        result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, V_H, V_V, DT, TAU,
                                    seed=seed)
        plan_seconds.append(time.perf_counter() - start)
        assert checks.conflicts(result.times, result.positions, RADIUS, HALF_HEIGHT) == [], seed
        assert result.vertical_duration == result.transition_duration, seed
        durations.append(result.transition_duration)
        times, positions = capt.plan(starts, goals, RADIUS, HALF_HEIGHT, V_H, V_V, DT)
        capt_conflicts += bool(checks.conflicts(times, positions, RADIUS, HALF_HEIGHT))
    print(f'\n50 drones in a 30 m cube, {seeds} seeds: ORCA conflict-free and synchronized in '
          f'all; transition {min(durations):.2f} / {np.median(durations):.2f} / '
          f'{max(durations):.2f} s (min / median / max); plan time median '
          f'{1e3 * np.median(plan_seconds):.1f} ms, max {1e3 * max(plan_seconds):.1f} ms; '
          f'CAPT straight lines conflict in {capt_conflicts} of {seeds}')


#: Run in a fresh interpreter per size: peak RSS growth of one plan (Linux /proc).
RSS_CHILD = """
import sys
from orca_planner import orca, scenarios
n = int(sys.argv[1])
orca.plan(*scenarios.swap(4))                      # imports and compiled code loaded
starts, goals = scenarios.random_cube(n, 1)


def status(key):
    with open('/proc/self/status') as stream:
        for line in stream:
            if line.startswith(key + ':'):
                return int(line.split()[1]) * 1024


with open('/proc/self/clear_refs', 'w') as stream:
    stream.write('5')                              # reset the peak RSS (VmHWM) to now
before = status('VmRSS')
orca.plan_detailed(starts, goals, {radius}, {half_height}, {v_h}, {v_v}, {dt}, {tau})
print(status('VmHWM') - before)
"""


def rss_growth(n):
    """Peak resident-set growth (bytes) of one plan in a fresh process; None if unavailable.

    Unlike tracemalloc this sees every allocation, including the arrays numba-compiled code
    allocates (numba's runtime allocates them with its own malloc, which tracemalloc does not
    trace), but it counts whole pages and whatever the C allocator keeps.
    """
    code = RSS_CHILD.format(radius=RADIUS, half_height=HALF_HEIGHT, v_h=V_H, v_v=V_V, dt=DT,
                            tau=TAU)
    try:
        done = subprocess.run([sys.executable, '-c', code, str(n)], capture_output=True,
                              text=True, timeout=300, check=True)
        return int(done.stdout.split()[-1])
    except (OSError, ValueError, IndexError, subprocess.SubprocessError):
        return None


def memory_study(sizes):
    print('\nPeak memory of one plan: tracemalloc (Python and numpy allocations; not the arrays '
          'allocated inside numba-compiled code) and, as a cross-check, the peak RSS growth '
          'of the same plan in a fresh process (all allocations, page granular)')
    for n in sizes:
        starts, goals = scenarios.random_cube(n, 1)
        tracemalloc.start()
        result = orca.plan_detailed(starts, goals, RADIUS, HALF_HEIGHT, V_H, V_V, DT, TAU)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        samples = len(result.times)
        rss = rss_growth(n)
        rss_text = 'n/a' if rss is None else f'{rss / 1e6:.2f} MB'
        print(f'{n:5d} drones: {peak / 1e6:7.2f} MB peak, {peak / n / 1e3:6.1f} kB per drone, '
              f'{peak / (n * samples):6.1f} B per drone-sample ({samples} samples); '
              f'peak RSS growth {rss_text}')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[50, 200, 1000])
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--seeds', type=int, default=200)
    parser.add_argument('--max-neighbors', type=int, default=10,
                        help='RVO2 max_neighbors (the planner has no cap)')
    args = parser.parse_args()
    start = time.perf_counter()
    orca.plan(*scenarios.swap(4))  # numba: compile or load the cached machine code
    print(f'ORCA planner vs RVO2-3D (rvo23d) vs RVO2 (pyrvo): r = {RADIUS} m, h = '
          f'{HALF_HEIGHT} m, v_h = {V_H} m/s, v_v = {V_V} m/s, dt = {DT} s, tau = {TAU} s, '
          f'neighbour distance {NEIGHBOR_DIST} m, RVO max_neighbors {args.max_neighbors}')
    print(f'(numba compile/load before timing: {time.perf_counter() - start:.2f} s)\n')
    cost_table(args.sizes, args.repeats, args.max_neighbors)
    safety_study(args.seeds)
    memory_study(args.sizes)


if __name__ == '__main__':
    main()
