"""Benchmark: the team controller (one node, N drones) against N rpt_controller nodes.

The same set-up as ``bench/rpt_controller_bench.py`` (its pose publisher runs as a second
process: 49.75 Hz UWB-like poses with 0.1 m noise for every drone and one TrajectorySet with
a slow 120 s circle per drone, so every drone is tracking while it is measured). For each team
size, first one ``team_controller`` node flies all N drones, then N ``rpt_controller`` nodes
in one process on one single-threaded executor (the peer), and the script prints:

* CPU share of the controller process (CPU seconds per wall second; 1.0 = one core) and CPU
  per drone (that divided by N), in thousandths of a core;
* the achieved setpoint rate per drone (50 Hz when the process keeps up);
* the pose-to-setpoint latency: from a pose's stamp (taken by the publisher right before it
  publishes) to the publication of the first setpoint computed with it, median and p99, ms
  (about 10 ms of the median is the wait for the next 50 Hz tick: the timer is not
  synchronized to the poses);
* the ratios per-drone nodes / team controller of CPU per drone and of p99 latency;
* without ROS: one tick of N tracking drones, each with a new pose fix (``TeamTracker.on_poses``
  and ``TeamTracker.step`` against N ``Tracker.on_pose`` and ``Tracker.step`` calls),
  microseconds per drone.

With ``--baseline`` the team controller is also run with ``serialized false`` (poses taken and
setpoints and statuses published as rclpy message objects, the implementation before the CDR
codec ``formation_core.cdr``) right before the default (serialized), in the same run, with the
ratios; with ``--callbacks`` also the former way of ``take_in_timer false`` (the executor
calls one pose callback per message, message objects). ``--before REF`` adds, the same way,
the team controller of git ``REF`` (the ``rpt_controller`` package at that commit, loaded
beside this tree by ``bench/_baseline.py``; ``formation_core`` is this tree's), and with
``--tick-costs`` compares the CPU of its tick with this tree's instead of ``serialized
false``. ``--repeat K`` measures the
sequence K times (the ratios of each round printed, so the machine's load, which moves the
absolute figures, shows). ``load avg`` is the 1-minute load average at the start of each run.

Usage: ``tools/with_env python bench/team_controller.py [--seconds 10] [--sizes 10 50 100]
[--no-peer] [--baseline] [--callbacks] [--before REF] [--repeat 1] [--no-step-costs]
[--tick-costs]``. Figures depend on the machine and its load; the rpt_controller README
records runs.
"""

import argparse
import importlib
import os
import subprocess
import sys
import time

import numpy as np

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from formation_core import cdr, ros, topics
from formation_core.conversions import curve_to_msg, seconds_stamp
from formation_msgs.msg import TrackingStatus, TrajectorySet
from formation_testing.isolation import isolate
from geometry_msgs.msg import AccelStamped, PoseStamped
from rpt_controller.team import TeamTracker
from rpt_controller.team_controller_node import TeamController
from rpt_controller.tracker import STATE_TRACKING, Tracker

import _baseline
import rpt_controller_bench as peer
from rpt_controller_bench import circle, cpu_seconds, drone_names, Instrumented, quantile, \
    remove_nodes, stop_publisher


class Recording:
    """Mixed into a team node class (:func:`instrumented`): records when each drone's new
    pose first reaches a setpoint, and the CPU of each tick."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.latencies = []
        self.tick_cpu = []
        self.setpoints = 0
        self.previous = [None] * len(self.drones)
        self.recording = False

    def on_timer(self):
        cpu = time.thread_time()
        super().on_timer()
        done = time.time()
        if not self.recording:
            return
        self.tick_cpu.append(time.thread_time() - cpu)
        self.setpoints += len(self.drones)
        for index, fix in enumerate(self.last_fix_stamps):
            if fix is not None and fix != self.previous[index]:
                self.latencies.append(done - fix)
            self.previous[index] = fix


def instrumented(base):
    """The team node class ``base`` with :class:`Recording`."""
    return type(f'Instrumented{base.__name__}', (Recording, base), {})


def node_class(before=None):
    """The team node class: this tree's, or (``before``, a git ref) the ``rpt_controller``
    package at that ref, loaded beside it (``bench/_baseline.py``)."""
    if before is None:
        return TeamController
    root = _baseline.extract(before, 'src/rpt_controller/rpt_controller', 'rpt_baseline',
                             pattern=r'\brpt_controller\b')
    if root not in sys.path:
        sys.path.insert(0, root)
    return importlib.import_module('rpt_baseline.team_controller_node').TeamController


def spin_while(executor, seconds, predicate=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end and (predicate is None or predicate()):
        executor.spin_once(timeout_sec=0.05)


#: the team controller's variants: label, take_in_timer, serialized
VARIANTS = {'team': ('team_controller', True, True),
            'objects': ('team_controller, serialized false', True, False),
            'callbacks': ('team_controller, take_in_timer false, serialized false', False,
                          False)}


def measure(count, seconds, kind, executor_kind='single', take_in_timer=True,
            serialized=True, before=None):
    """Run ``kind`` ('team' or 'nodes') for ``count`` drones on a single-threaded or events
    executor (the team node taking its poses in the timer or one callback per message,
    serialized or as message objects; ``before``: the team node of that git ref); return
    the figures."""
    publisher = subprocess.Popen([sys.executable, peer.__file__, '--publisher', str(count)],
                                 env=os.environ.copy())
    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '--log-level', 'warn'], context=context)
    try:
        if executor_kind == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor(context=context)
        else:
            executor = SingleThreadedExecutor(context=context)
        names = drone_names(count)
        if kind == 'team':
            nodes = [instrumented(node_class(before))(context=context, parameter_overrides=[
                Parameter('drones', value=names),
                Parameter('take_in_timer', value=take_in_timer),
                Parameter('serialized', value=serialized)])]
            trackers = nodes[0].team.trackers
        else:
            nodes = [Instrumented(drone=name, context=context) for name in names]
            trackers = [node.tracker for node in nodes]
        for node in nodes:
            executor.add_node(node)
        # warm up until every drone tracks its trajectory, at most 120 s
        spin_while(executor, 120.0, lambda: not all(
            t.active is not None and t.filter.initialized for t in trackers))
        spin_while(executor, 1.0)
        for node in nodes:
            node.recording = True
        wall0, cpu0 = time.monotonic(), cpu_seconds()
        spin_while(executor, seconds)
        wall, cpu = time.monotonic() - wall0, cpu_seconds() - cpu0
        latencies = np.concatenate([n.latencies for n in nodes] + [[]]) * 1e3
        setpoints = sum(n.setpoints for n in nodes)
        ticks = [c for n in nodes for c in getattr(n, 'tick_cpu', [])]
        tracking = sum(t.active is not None for t in trackers)
        remove_nodes(executor, nodes)
    finally:
        stop_publisher(context, publisher)
    return {'cpu': cpu / wall, 'rate': setpoints / count / wall,
            'median': quantile(latencies, 50), 'p99': quantile(latencies, 99),
            'samples': len(latencies), 'tracking': tracking,
            'tick_cpu': 1e3 * float(np.mean(ticks)) if ticks else float('nan')}


def tick_costs(count, ticks=200, period=0.08, before=None):
    """CPU of one tick of the team node, serialized and not (or this tree's and the one at
    git ref ``before``, both serialized), in this process (ms).

    Both team nodes subscribe the same pose topics; a
    publisher node here publishes one pose per drone per tick (serialized, so that it costs
    little), a sink node subscribes every setpoint and status topic (so that the publishers
    have a matched reader, as with the bridge), and the script calls each node's
    ``on_timer`` itself (its timer cancelled), alternately, measuring the thread's CPU time
    (``time.thread_time``: the tick itself, not DDS's threads). One pose per drone per tick,
    every drone tracking; the ticks are ``period`` s apart (longer than 20 ms, so that two
    nodes' ticks and the pose publishing fit on a loaded machine), and the status rate is
    scaled so that a tick sends as many statuses as at 50 Hz with 10 Hz statuses (a fifth of
    the drones): the work of a tick at 50 Hz. Less sensitive to the machine's load than the
    rates (the process does not need the CPU on time). Returns {serialized: ms}, or with
    ``before`` {True: this tree's ms, False: ``before``'s ms}.
    """
    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '--log-level', 'warn'], context=context)
    try:
        executor = SingleThreadedExecutor(context=context)
        names = drone_names(count)
        status_rate = 10.0 * (1.0 / peer.RATE) / period
        classes = {True: TeamController,
                   False: TeamController if before is None else node_class(before)}
        teams = {flag: classes[flag](context=context, parameter_overrides=[
            Parameter('drones', value=names),
            Parameter('serialized', value=flag or before is not None),
            Parameter('status_rate', value=status_rate)])
            for flag in (True, False)}
        source = rclpy.create_node('bench_tick_source', context=context)
        rng = np.random.default_rng(3)
        centers = rng.uniform([1, 1, 1], [6, 15, 5], (count, 3))
        curves = [circle(c) for c in centers]
        start = source.get_clock().now().nanoseconds * 1e-9 + 0.5
        plan = TrajectorySet(switch_id=1, pattern='bench', duration=120.0)
        plan.header.stamp = seconds_stamp(start)
        plan.header.frame_id = topics.WORLD_FRAME
        plan.check.safe = True
        plan.trajectories = [curve_to_msg(n, c) for n, c in zip(names, curves)]
        source.create_publisher(TrajectorySet, topics.TRAJECTORIES, ros.LATCHED).publish(plan)
        poses = [source.create_publisher(PoseStamped, topics.uwb_pose(n), ros.SENSOR)
                 for n in names]
        sink_group = ros.TakenInTimer()
        for n in names:
            source.create_subscription(AccelStamped, topics.setpoint_accel(n), len, ros.SENSOR,
                                       raw=True, callback_group=sink_group)
            source.create_subscription(TrackingStatus, topics.tracking(n), len, ros.SENSOR,
                                       raw=True, callback_group=sink_group)
        for node in list(teams.values()) + [source]:
            executor.add_node(node)
        for team in teams.values():
            team.timer.cancel()
        costs = {True: [], False: []}
        order = [True, False]
        due = time.monotonic()
        for k in range(ticks + 100):
            due += period
            now_ns = source.get_clock().now().nanoseconds
            t = now_ns * 1e-9 - start
            for publisher, curve in zip(poses, curves):
                position = (curve.evaluate(min(max(t, 0.0), 119.0))
                            + 0.1 * rng.standard_normal(3)).tolist()
                sec, nanosec = divmod(source.get_clock().now().nanoseconds, 1_000_000_000)
                publisher.publish(cdr.pose_stamped(sec, nanosec, topics.WORLD_FRAME, position))
            end = time.monotonic() + 0.01
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.002)
            order.reverse()
            for flag in order:
                cpu = time.thread_time()
                teams[flag].on_timer()
                if k >= 100:           # warmed up: every filter started, every drone tracking
                    costs[flag].append(time.thread_time() - cpu)
            while (wait := due - time.monotonic()) > 0.0:
                executor.spin_once(timeout_sec=wait)
        assert all(tr.active is not None for team in teams.values() for tr in team.team.trackers)
        remove_nodes(executor, list(teams.values()) + [source])
    finally:
        rclpy.try_shutdown(context=context)
    return {flag: 1e3 * float(np.mean(values)) for flag, values in costs.items()}


def step_costs(count, steps=300):
    """Microseconds per drone of a tracking step: TeamTracker vs N Trackers (no ROS)."""
    rng = np.random.default_rng(2)
    centers = rng.uniform([1, 1, 1], [6, 15, 5], (count, 3))
    curves = [circle(c) for c in centers]
    team = TeamTracker(drone_names(count))
    single = [Tracker() for _ in range(count)]
    for trackers in (team.trackers, single):
        for tracker, curve in zip(trackers, curves):
            tracker.on_trajectory(curve, 0.0, 1)
    costs = {}

    def team_tick(t, fixes):
        team.on_poses([[fix] for fix in fixes])
        team.step(t)

    def single_tick(t, fixes):
        for tracker, fix in zip(single, fixes):
            tracker.on_pose(*fix)
            tracker.step(t)

    for name, trackers, tick in (('team', team.trackers, team_tick),
                                 ('single', single, single_tick)):
        elapsed = 0.0
        for k in range(steps):
            t = k / peer.RATE
            fixes = [(t - 0.005, curve.evaluate(t) + 0.1 * rng.standard_normal(3))
                     for curve in curves]
            start = time.perf_counter()
            tick(t, fixes)
            elapsed += time.perf_counter() - start
        assert all(tracker.step(steps / peer.RATE).state == STATE_TRACKING
                   for tracker in trackers[:1])
        costs[name] = elapsed / steps / count * 1e6
    return costs


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='measured wall time')
    parser.add_argument('--sizes', type=int, nargs='+', default=[10, 50, 100])
    parser.add_argument('--no-peer', action='store_true',
                        help='only the team controller (no N per-drone nodes)')
    parser.add_argument('--executor', choices=['single', 'events'], default='single',
                        help='the executor of the measured process (both runs)')
    parser.add_argument('--callbacks', action='store_true',
                        help='also the team controller with take_in_timer false (one pose '
                             'callback per message through the executor, the former way)')
    parser.add_argument('--baseline', action='store_true',
                        help='also the team controller with serialized false (message '
                             'objects, the implementation before formation_core.cdr)')
    parser.add_argument('--repeat', type=int, default=1, help='rounds of the whole sequence')
    parser.add_argument('--no-step-costs', action='store_true',
                        help='skip the cost of a tick without ROS')
    parser.add_argument('--tick-costs', action='store_true',
                        help='only the CPU of one tick in this process, serialized and not '
                             '(tick_costs), at every size')
    parser.add_argument('--before', metavar='REF',
                        help='also the team controller of git REF (rpt_controller loaded '
                             'from git beside this tree, bench/_baseline.py), right before '
                             "this tree's, with the ratios; with --tick-costs: it against "
                             "this tree's instead of serialized false")
    args = parser.parse_args(argv)
    domain = isolate()
    print(f'ROS_DOMAIN_ID={domain}, discovery LOCALHOST')
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}, '
          f'{args.executor} executor')
    if args.tick_costs:
        old = 'serialized false' if args.before is None else f'at {args.before}'
        print(f'| drones | CPU of one tick, {old} (ms) | this tree (ms) | ratio | load avg |')
        print('| --- | --- | --- | --- | --- |')
        for count in args.sizes:
            costs = tick_costs(count, before=args.before)
            print(f'| {count} | {costs[False]:.2f} | {costs[True]:.2f} | '
                  f'{costs[False] / costs[True]:.2f} | {os.getloadavg()[0]:.1f} |', flush=True)
        return 0
    print('| drones | pose fix + step without ROS, team / N Trackers (us per drone) | ratio |')
    print('| --- | --- | --- |')
    for count in [] if args.no_step_costs else args.sizes:
        costs = step_costs(count)
        print(f'| {count} | {costs["team"]:.0f} / {costs["single"]:.0f} | '
              f'{costs["single"] / costs["team"]:.1f} |', flush=True)
    print()
    print('| drones | controller | load avg | CPU share (cores) | CPU per drone (1/1000 core) | '
          'setpoint rate per drone (Hz) | pose-to-setpoint median / p99 (ms) | samples | '
          'tracking | CPU of one tick (ms) |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    ratios, against = [], []
    kinds = (['callbacks'] if args.callbacks else []) + (['objects'] if args.baseline else []) \
        + (['before'] if args.before else []) + ['team'] + ([] if args.no_peer else ['nodes'])
    if args.before:
        VARIANTS['before'] = (f'team_controller at {args.before}', True, True)
    for round_ in range(args.repeat):
        for count in args.sizes:
            results = {}
            for kind in kinds:
                load = os.getloadavg()[0]
                if kind == 'nodes':
                    label = f'{count} rpt_controller nodes'
                    result = measure(count, args.seconds, 'nodes', args.executor)
                else:
                    label, take_in_timer, serialized = VARIANTS[kind]
                    result = measure(count, args.seconds, 'team', args.executor,
                                     take_in_timer=take_in_timer, serialized=serialized,
                                     before=args.before if kind == 'before' else None)
                results[kind] = result
                print(f'| {count} | {label} | {load:.1f} | {result["cpu"]:.2f} | '
                      f'{1000 * result["cpu"] / count:.1f} | {result["rate"]:.1f} | '
                      f'{result["median"]:.1f} / {result["p99"]:.1f} | {result["samples"]} | '
                      f'{result["tracking"]}/{count} | {result["tick_cpu"]:.1f} |', flush=True)
            team = results['team']
            if 'nodes' in results:
                nodes = results['nodes']
                ratios.append((count, nodes['cpu'] / nodes['rate'] / (team['cpu'] / team['rate']),
                               nodes['p99'] / team['p99'], team['rate'] / nodes['rate']))
            for kind in ('callbacks', 'objects', 'before'):
                if kind in results:
                    old = results[kind]
                    against.append((round_ + 1, count, VARIANTS[kind][0],
                                    old['tick_cpu'] / team['tick_cpu'],
                                    old['cpu'] / old['rate'] / (team['cpu'] / team['rate']),
                                    old['median'] / team['median'], old['p99'] / team['p99'],
                                    team['rate'] / old['rate']))
    if against:
        print()
        print('| round | drones | against | CPU of one tick, it / team_controller | '
              'process CPU per setpoint, it / team_controller | '
              'median latency, it / team_controller | p99 latency, it / team_controller | '
              'setpoint rate, team_controller / it |')
        print('| --- | --- | --- | --- | --- | --- | --- | --- |')
        for round_, count, label, tick, cpu, median, p99, rate in against:
            print(f'| {round_} | {count} | {label} | {tick:.2f} | {cpu:.2f} | {median:.2f} | '
                  f'{p99:.2f} | {rate:.2f} |')
    if ratios:
        print()
        print('| drones | CPU per setpoint, nodes / team | p99 latency, nodes / team | '
              'setpoint rate, team / nodes |')
        print('| --- | --- | --- | --- |')
        for count, cpu, p99, rate in ratios:
            print(f'| {count} | {cpu:.1f} | {p99:.1f} | {rate:.1f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
