"""The 50-drone show: CPU share and rate of every process of ``formation show``.

Runs ``formation show --config CONFIG`` (default ``config/show50.yaml``) as a child, samples
``/proc/<pid>/stat`` of every process under it once a second (user + system time of all its
threads), and after the show reads its bag. Prints, for the formation flight (from "team
airborne" to "team landed" in the show's output):

- per process: its CPU share (cores, user + system time over wall time);
- per per-drone stream, the rate the recorder got, as the lowest drone's mean rate and the
  worst gap between two messages of one drone: UWB poses and ground truth (flight_sim),
  MAVLink odometry and vehicle state (mavlink_bridge), setpoints and tracking status (the
  controllers); team health (supervisor) when the bag has it;
- per switch: request to checked trajectories (pattern_server, orca_planner, spline_smoother:
  goals, nominal plan and trajectories as recorded);
- the report's worst tracking error, minimum separation, conflicts and violations;
- the load average before, during and after.

Usage: ``tools/with_env python bench/show50.py [--config config/show50.yaml]
[--runs-dir runs] [-- SHOW OPTIONS]``.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

import numpy as np

TOP = Path(__file__).resolve().parent.parent
TICK = os.sysconf('SC_CLK_TCK')


def _children():
    """pid -> parent pid of every process."""
    parents = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat', encoding='utf-8') as stream:
                    text = stream.read()
            except OSError:
                continue
            parents[int(entry)] = int(text.rpartition(')')[2].split()[1])
    return parents


def _cpu(pid):
    """User + system CPU seconds of ``pid`` (all threads), or None when it is gone."""
    try:
        with open(f'/proc/{pid}/stat', encoding='utf-8') as stream:
            fields = stream.read().rpartition(')')[2].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICK


def _label(pid):
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as stream:
            argv = stream.read().decode(errors='replace').split('\0')
    except OSError:
        return None
    for arg in argv:
        if '/lib/' in arg and '/install/' in arg:
            return os.path.basename(arg)
    if 'formation' in ' '.join(argv[:2]) and 'show' in argv:
        return 'formation show'
    return None   # the run scripts' shells and the launch layer before it execs


class Sampler(threading.Thread):
    """Samples the CPU time of every labelled process under ``root`` once a ``period``."""

    def __init__(self, root, period=1.0):
        super().__init__(daemon=True)
        self.root, self.period = root, period
        self.samples = []   # (wall time, {label: cpu seconds}, load average)
        self.done = threading.Event()

    def run(self):
        while not self.done.is_set():
            self.samples.append((time.time(), self.snapshot(), os.getloadavg()[0]))
            self.done.wait(self.period)

    def snapshot(self):
        parents = _children()
        under = {self.root}
        for _ in range(6):   # the show -> run script -> node (a few levels at most)
            under |= {pid for pid, parent in parents.items() if parent in under}
        cpu = {}
        for pid in under:
            label = _label(pid)
            seconds = _cpu(pid)
            if label and seconds is not None:
                cpu[label] = cpu.get(label, 0.0) + seconds
        return cpu

    def at(self, t):
        """The sample closest to wall time ``t``."""
        return min(self.samples, key=lambda sample: abs(sample[0] - t))


def _rates(mcap_path, start, stop):
    """log times (s) per topic within [start, stop] (wall clock)."""
    from mcap.reader import make_reader
    times = {}
    with open(mcap_path, 'rb') as stream:
        reader = make_reader(stream)
        for _, channel, message in reader.iter_messages(
                start_time=int(start * 1e9), end_time=int(stop * 1e9)):
            times.setdefault(channel.topic, []).append(message.log_time * 1e-9)
    return {topic: np.asarray(t) for topic, t in times.items()}


def _stream(times, drones, suffix, window):
    """Lowest per-drone mean rate (Hz) and worst gap (s) of ``/<drone><suffix>``."""
    rates, gaps = [], []
    for drone in drones:
        t = times.get(f'/{drone}{suffix}', np.empty(0))
        rates.append(len(t) / window)
        gaps.append(float(np.max(np.diff(t))) if len(t) > 1 else window)
    return min(rates), float(np.median(rates)), max(gaps)


def _switches(mcap_path):
    """(goals time, trajectories time) per switch, wall clock s."""
    from mcap.reader import make_reader
    goals, sets = [], []
    with open(mcap_path, 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(
                topics=['/formation/goals', '/formation/trajectories']):
            (goals if channel.topic == '/formation/goals' else sets).append(
                message.log_time * 1e-9)
    pairs = []
    for t in goals:
        later = [s for s in sets if s >= t]
        pairs.append((t, later[0] if later else float('nan')))
    return pairs


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', default=str(TOP / 'config' / 'show50.yaml'))
    parser.add_argument('--runs-dir', default=str(TOP / 'runs'))
    parser.add_argument('show_args', nargs='*', help='more formation show options (after --)')
    args = parser.parse_args(argv)
    from formation_core.team import load_team
    team = load_team(args.config)
    drones = team.names
    load_before = os.getloadavg()
    # a ROS domain of its own (and the supervisor's socket with it): other shows on this
    # machine must not mix with this one
    from formation_testing.isolation import claim_domain_id
    env = dict(os.environ, ROS_DOMAIN_ID=str(claim_domain_id()))
    command = ['formation', 'show', '--config', args.config, '--runs-dir', args.runs_dir,
               *args.show_args]
    print(f'bench: ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} ' + ' '.join(command), flush=True)
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, cwd=TOP, env=env)
    sampler = Sampler(process.pid)
    sampler.start()
    marks, run_dir = {}, None
    for line in process.stdout:
        sys.stdout.write(line)
        sys.stdout.flush()
        if 'team airborne' in line:
            marks['airborne'] = time.time()
        elif 'team landed' in line:
            marks['landed'] = time.time()
        elif ' run ' in line and 'switches flown' in line:
            run_dir = Path(line.rsplit(' run ', 1)[1].strip())
    status = process.wait()
    sampler.done.set()
    sampler.join(timeout=5)
    if 'airborne' not in marks or 'landed' not in marks or run_dir is None:
        # what each process used while it ran (the last samples before the stop), to see
        # where the CPU went
        print(f'bench: the show did not fly to the end (exit status {status}); CPU over the '
              'run until the processes were stopped:')
        most = max(len(sample[1]) for sample in sampler.samples)
        ran = [sample for sample in sampler.samples if len(sample[1]) == most]
        first, last = ran[0], ran[-1]
        span = max(last[0] - first[0], 1e-9)
        for label in sorted(last[1], key=lambda k: -(last[1][k] - first[1].get(k, 0.0))):
            share = (last[1][label] - first[1].get(label, 0.0)) / span
            print(f'| {label} | {share:.2f} |')
        print(f'load average during: {min(s[2] for s in ran):.1f}..{max(s[2] for s in ran):.1f}')
        return 1
    start, stop = marks['airborne'], marks['landed']
    window = stop - start
    first, last = sampler.at(start), sampler.at(stop)
    span = last[0] - first[0]
    loads = [s[2] for s in sampler.samples if start <= s[0] <= stop]
    print(f'\nbench: formation flight {window:.0f} s; load average (1 min) before '
          f'{load_before[0]:.1f}, during {min(loads):.1f}..{max(loads):.1f} (mean '
          f'{np.mean(loads):.1f}), after {os.getloadavg()[0]:.1f}; {os.cpu_count()} cores')
    print('\n| process | CPU share (cores) |\n| --- | --- |')
    total = 0.0
    for label in sorted(last[1], key=lambda k: -(last[1][k] - first[1].get(k, 0.0))):
        share = (last[1][label] - first[1].get(label, 0.0)) / span
        total += share
        print(f'| {label} | {share:.2f} |')
    print(f'| all | {total:.2f} |')
    mcap_path = run_dir / 'flight' / 'flight.mcap'
    times = _rates(mcap_path, start, stop)
    print('\n| stream (process) | nominal | lowest drone | median drone | worst gap |\n'
          '| --- | --- | --- | --- | --- |')
    sim = team.parameters.get('flight_sim', {})
    for suffix, who, nominal in (('/uwb/pose', 'flight_sim', sim.get('uwb_rate', 50)),
                                 ('/ground_truth/odom', 'flight_sim',
                                  sim.get('ground_truth_rate', 50)),
                                 ('/mavlink/odom', 'mavlink_bridge', 10),
                                 ('/mavlink/state', 'mavlink_bridge', 1),
                                 ('/setpoint/accel', 'controller', 50),
                                 ('/tracking', 'controller', 10)):
        if not any(topic.endswith(suffix) for topic in times):
            continue
        low, median, gap = _stream(times, drones, suffix, window)
        print(f'| {suffix} ({who}) | {nominal:g} Hz | {low:.1f} Hz | {median:.1f} Hz | '
              f'{gap * 1000:.0f} ms |')
    if '/formation/health' in times:   # the recorder's default topics leave it out
        health = times['/formation/health']
        print(f'| /formation/health (supervisor) | 5 Hz | {len(health) / window:.1f} Hz | | '
              f'{(np.max(np.diff(health)) if len(health) > 1 else window) * 1000:.0f} ms |')
    print('\n| switch | goals -> checked trajectories (s) |\n| --- | --- |')
    for index, (goals, trajectories) in enumerate(_switches(mcap_path), 1):
        print(f'| {index} | {trajectories - goals:.1f} |')
    summary = json.loads((run_dir / 'report' / 'summary.json').read_text())
    worst = summary['worst_tracking_error']
    print(f'\nbench: worst tracking error {worst["error"]:.3f} m ({worst["drone"]}), minimum '
          f'separation flown {summary["min_separation"]["distance"]:.3f} m, '
          f'{len(summary["conflicts"])} conflicts, {len(summary["violations"])} violations, '
          f'exit status {status}; run {run_dir}')
    return status


if __name__ == '__main__':
    sys.exit(main())
