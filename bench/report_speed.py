"""Report speed: ``formation report`` on synthetic bags of several lengths and team sizes.

Each bag is a synthetic flight written straight to MCAP by the recorder's writer
(``ground_station.synthetic.write_bag``: per drone ground truth, UWB pose, setpoint and
tracking at 50 Hz, MAVLink odometry at 10 Hz, state at 1 Hz, a switch every 20 s whose paths
cross; 211 messages per drone-second), cached in ``--cache``. For every bag the script prints
the stages of the report in this process (reading the bag into arrays, the analysis, the
figures), the whole ``formation report`` command in a fresh process (what a user waits for,
imports included), and the cost per drone-second, so linearity in bag length and team size
shows as a constant last column.

With ``--before REV`` the same command of revision REV (``src/ground_station`` and
``src/formation_core`` from git, run from a temporary copy) runs on the longest bag of
``--drones`` too, in the same run: its time, the ratio, and whether ``summary.json`` is the
same (the bag path aside).

Usage: ``tools/with_env python bench/report_speed.py [--lengths 100 200 400] [--drones 3]
[--teams 3 6 12 24 --team-length 100] [--before 7fa4002] [--cache DIR]``.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time

ROOT = Path(__file__).resolve().parent.parent
#: The last commit with the report as it was before this work (one bag pass per topic, one
#: rosbags decode per message, a Python loop over instants).
BEFORE = '7fa4002'


def bag_for(cache, drones, seconds):
    from ground_station.synthetic import write_bag
    path = Path(cache) / f'synthetic_{drones}x{int(seconds)}s'
    if not (path / 'metadata.yaml').exists():
        shutil.rmtree(path, ignore_errors=True)
        began = time.perf_counter()
        count = write_bag(path, count=drones, seconds=seconds)
        print(f'  (wrote {path.name}: {count} messages in {time.perf_counter() - began:.0f} s)',
              flush=True)
    return path


def stages(path, output):
    """Seconds of reading, analysis and figures of one report, in this process."""
    from ground_station.bag import open_bag
    from ground_station.flight import load_flight
    from ground_station.report import analyze, write_figures
    began = time.perf_counter()
    with open_bag(path) as bag:
        flight = load_flight(bag)
    read = time.perf_counter()
    analysis = analyze(flight)
    analyzed = time.perf_counter()
    write_figures(flight, analysis, output)
    drawn = time.perf_counter()
    return read - began, analyzed - read, drawn - analyzed, flight


def command(path, output, pythonpath=None):
    """Wall seconds of ``formation report PATH -o OUTPUT`` in a fresh interpreter."""
    env = dict(os.environ)
    if pythonpath:
        env['PYTHONPATH'] = os.pathsep.join([*pythonpath, env.get('PYTHONPATH', '')])
    began = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'ground_station.cli', 'report', str(path),
                           '-o', str(output)], env=env, capture_output=True, text=True)
    elapsed = time.perf_counter() - began
    if done.returncode != 0:
        raise SystemExit(f'report_speed: formation report failed: {done.stderr.strip()}')
    return elapsed


def summary(output):
    data = json.loads((Path(output) / 'summary.json').read_text())
    data.pop('bag')
    return data


def checkout(revision, directory):
    """``src/ground_station`` and ``src/formation_core`` of ``revision``; their import paths."""
    Path(directory).mkdir(parents=True, exist_ok=True)
    archive = Path(directory) / 'before.tar'
    with open(archive, 'wb') as stream:
        subprocess.run(['git', '-C', str(ROOT), 'archive', revision, 'src/ground_station',
                        'src/formation_core'], check=True, stdout=stream)
    with tarfile.open(archive) as tar:
        tar.extractall(directory, filter='data')
    return [str(Path(directory) / 'src' / p) for p in ('ground_station', 'formation_core')]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--lengths', type=float, nargs='+', default=[100.0, 200.0, 400.0])
    parser.add_argument('--drones', type=int, default=3)
    parser.add_argument('--teams', type=int, nargs='+', default=[3, 6, 12, 24])
    parser.add_argument('--team-length', type=float, default=100.0)
    parser.add_argument('--before', default=BEFORE,
                        help='git revision to compare on the first bag ("" to skip)')
    parser.add_argument('--cache', default=os.path.join(tempfile.gettempdir(),
                                                        'formation_report_bench'))
    args = parser.parse_args()
    os.makedirs(args.cache, exist_ok=True)
    cases = [(args.drones, s) for s in args.lengths] + \
        [(n, args.team_length) for n in args.teams if (n, args.team_length) not in
         [(args.drones, s) for s in args.lengths]]
    print('preparing bags', flush=True)
    bags = {case: bag_for(args.cache, *case) for case in cases}

    with tempfile.TemporaryDirectory(prefix='report_speed_') as tmp:
        if args.before:
            first_case = (args.drones, max(args.lengths))
            first = bags[first_case]
            paths = checkout(args.before, Path(tmp) / 'before')
            before = command(first, Path(tmp) / 'before_out', paths)
            after = command(first, Path(tmp) / 'after_out')
            same = summary(Path(tmp) / 'before_out') == summary(Path(tmp) / 'after_out')
            print(f'formation report, {first_case[0]} drones x {first_case[1]:.0f} s, before '
                  f'({args.before}) and after in one run: {before:.1f} s -> {after:.1f} s '
                  f'({before / after:.1f} x); summary.json identical: {"yes" if same else "NO"}')
        print(f'{"drones":>6s} {"bag s":>6s} {"messages":>9s} | {"read":>6s} {"analyze":>7s} '
              f'{"figures":>7s} | {"command":>7s} | {"ms per drone-second":>19s} (read+analyze, '
              'command)')
        for (drones, seconds), path in bags.items():
            out = Path(tmp) / f'out_{drones}_{int(seconds)}'
            read, analyzed, drawn, flight = stages(path, out)
            whole = command(path, Path(tmp) / f'cmd_{drones}_{int(seconds)}')
            count = sum(flight.counts.values())
            per = 1e3 / (drones * seconds)
            print(f'{drones:6d} {seconds:6.0f} {count:9d} | {read:6.2f} {analyzed:7.2f} '
                  f'{drawn:7.2f} | {whole:7.2f} | {(read + analyzed) * per:9.3f} '
                  f'{whole * per:9.3f}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
