"""Benchmark: 1, 10 and 100 rpt_controller nodes in one process at 50 Hz against simulated poses.

The controllers run in this process on one executor; a second process (this script with
``--publisher``) publishes 50 Hz UWB-like poses (0.1 m noise) for every drone over loopback
DDS, so its cost is not counted, and one TrajectorySet with a slow 120 s circle per drone, so
every controller is tracking (evaluating its B-spline) while it is measured. For every team
size and executor the script prints:

* CPU share of the controller process: CPU seconds per wall second (1.0 = one full core);
* the achieved setpoint rate per drone (50 Hz when the process keeps up);
* CPU time per published setpoint (all of the process's CPU divided by the setpoints it
  published: pose handling, control step, publishing, executor), microseconds;
* the pose delivery time (pose stamp to the controller's pose callback) and the
  pose-to-setpoint latency: from a pose's stamp (taken by the publisher right before it
  publishes) to the publication of the first setpoint computed with it, median and p99, ms.
  The latter includes the wait for the next 50 Hz tick: the timer is not synchronized to the
  poses (the pose source runs at 49.75 Hz so the phase sweeps), so about 10 ms of the median
  is that wait;
* as the peer figures, the cost of one Tracker step without ROS (holding, and tracking a
  B-spline), and of the three B-spline evaluations a tracking step makes, in microseconds.

Usage: ``tools/with_env python bench/rpt_controller_bench.py [--seconds 10] [--sizes 1 10 100]``.
Figures depend on the machine and its load; the package README records one run.
"""

import argparse
import os
import resource
import signal
import subprocess
import sys
import time

import numpy as np

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from formation_core import cdr, ros, topics
from formation_core.bspline import BSplineCurve, clamped_uniform_knots
from formation_core.conversions import curve_to_msg, seconds_stamp
from formation_msgs.msg import TrajectorySet
from formation_testing.isolation import isolate
from geometry_msgs.msg import PoseStamped
from rpt_controller.rpt_controller_node import RptController
from rpt_controller.tracker import STATE_TRACKING, Tracker

RATE = 50.0
#: The pose source runs a little slower than the controllers so that the phase between a pose
#: and the next control tick sweeps the whole period during a run (two free-running 50 Hz
#: clocks); at exactly 50 Hz the latency would be whatever phase the run happened to start at.
POSE_RATE = 49.75


def drone_names(count):
    return [f'bench_{i}' for i in range(count)]


def circle(center, duration=120.0, radius=0.5, period=20.0):
    """A clamped cubic B-spline through a slow circle (one control point per second)."""
    times = np.linspace(0.0, duration, int(duration) + 1)
    angle = 2.0 * np.pi * times / period
    points = np.asarray(center) + radius * np.stack(
        [np.cos(angle) - 1.0, np.sin(angle), 0.0 * angle], axis=1)
    return BSplineCurve(clamped_uniform_knots(len(points) - 3, duration), points, 3)


class Publisher(Node):
    """Poses for every drone at 50 Hz, hovering with 0.1 m noise."""

    def __init__(self, count, **kwargs):
        super().__init__('bench_pose_publisher', **kwargs)
        self.rng = np.random.default_rng(0)
        self.publishers_ = [self.create_publisher(PoseStamped, topics.uwb_pose(name),
                                                  qos_profile_sensor_data)
                            for name in drone_names(count)]
        self.positions = self.rng.uniform([1, 1, 1], [6, 15, 5], (count, 3))
        self.curves = [circle(p) for p in self.positions]
        latched = ros.LATCHED
        self.start = self.get_clock().now().nanoseconds * 1e-9 + 3.0
        plan = TrajectorySet(switch_id=1, pattern='bench', duration=120.0)
        plan.header.stamp = seconds_stamp(self.start)
        plan.header.frame_id = topics.WORLD_FRAME
        plan.check.safe = True          # slow, far-apart circles (the controllers require it)
        plan.trajectories = [curve_to_msg(name, curve)
                             for name, curve in zip(drone_names(count), self.curves)]
        self.plan_publisher = self.create_publisher(TrajectorySet, topics.TRAJECTORIES, latched)
        self.plan_publisher.publish(plan)
        # the truth on a 10 ms grid, evaluated once (vectorized), looked up per tick
        grid = np.arange(0.0, 130.0, 0.01)
        self.truth = np.stack([curve.evaluate(grid) for curve in self.curves], axis=1)
        self.create_timer(1.0 / POSE_RATE, self.tick)

    def tick(self):
        clock = self.get_clock()
        t = clock.now().nanoseconds * 1e-9 - self.start
        truth = self.truth[min(max(int(t / 0.01), 0), len(self.truth) - 1)]
        noisy = truth + 0.1 * self.rng.standard_normal(truth.shape)
        for publisher, position in zip(self.publishers_, noisy.tolist()):
            # serialized (formation_core.cdr): a Python PoseStamped per pose would make this
            # process, on the same cores, cost as much as the controllers it feeds
            sec, nanosec = divmod(clock.now().nanoseconds, 1_000_000_000)
            publisher.publish(cdr.pose_stamped(sec, nanosec, topics.WORLD_FRAME, position))


def run_publisher(count):
    rclpy.init(args=['--ros-args', '--log-level', 'warn'])
    node = Publisher(count)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    except Exception:          # publishing while SIGINT shuts the context down
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


class Instrumented(RptController):
    """The real node; records when each new pose first reaches a published setpoint."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.latencies = []
        self.deliveries = []
        self.setpoints = 0
        self.previous_fix = None
        self.recording = False

    def on_pose(self, msg):
        if self.recording:
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            self.deliveries.append(time.time() - stamp)
        super().on_pose(msg)

    def on_timer(self):
        super().on_timer()
        done = time.time()
        if not self.recording:
            return
        self.setpoints += 1
        fix = self.tracker.filter.stamp
        if fix is not None and fix != self.previous_fix:
            self.latencies.append(done - fix)
        self.previous_fix = fix


def quantile(values, q):
    return float(np.percentile(values, q)) if len(values) else float('nan')


def cpu_seconds():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def remove_nodes(executor, nodes):
    """Remove and destroy ``nodes``, then shut ``executor`` down."""
    for node in nodes:
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown(timeout_sec=1.0)


def stop_publisher(context, publisher):
    """Shut the benchmark's context down and stop the pose publisher process."""
    rclpy.try_shutdown(context=context)
    publisher.send_signal(signal.SIGINT)
    try:
        publisher.wait(timeout=10.0)
    except subprocess.TimeoutExpired:
        publisher.kill()
        publisher.wait()


def measure(count, seconds, executor_kind):
    publisher = subprocess.Popen([sys.executable, __file__, '--publisher', str(count)],
                                 env=os.environ.copy())
    context = rclpy.context.Context()
    rclpy.init(args=['--ros-args', '--log-level', 'warn'], context=context)
    try:
        if executor_kind == 'events':
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor(context=context)
        else:
            executor = SingleThreadedExecutor(context=context)
        nodes = [Instrumented(drone=name, context=context) for name in drone_names(count)]
        for node in nodes:
            executor.add_node(node)
        # warm up until every controller tracks its trajectory, at most 120 s
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and not all(
                n.tracker.active is not None and n.tracker.filter.initialized for n in nodes):
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for node in nodes:
            node.recording = True
        wall0, cpu0 = time.monotonic(), cpu_seconds()
        end = wall0 + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        wall, cpu = time.monotonic() - wall0, cpu_seconds() - cpu0
        latencies = np.concatenate([n.latencies for n in nodes] + [[]]) * 1e3
        deliveries = np.concatenate([n.deliveries for n in nodes] + [[]]) * 1e3
        setpoints = sum(n.setpoints for n in nodes)
        rate = setpoints / count / wall
        tracking = sum(n.tracker.active is not None for n in nodes)
        remove_nodes(executor, nodes)
    finally:
        stop_publisher(context, publisher)
    return {
        'cpu': cpu / wall, 'rate': rate,
        'cpu_per_step': cpu / max(setpoints, 1) * 1e6,
        'median': quantile(latencies, 50), 'p99': quantile(latencies, 99),
        'delivery_median': quantile(deliveries, 50), 'delivery_p99': quantile(deliveries, 99),
        'samples': len(latencies),
        'tracking': tracking,
    }


def step_cost(trajectory, steps=3000):
    """Microseconds per pose fix + control step of a Tracker, holding or tracking."""
    tracker = Tracker()
    curve = circle([3.0, 4.0, 2.0])
    if trajectory:
        tracker.on_trajectory(curve, 0.0, 1)
    rng = np.random.default_rng(1)
    start = time.perf_counter()
    for k in range(steps):
        t = k / RATE
        tracker.on_pose(t - 0.005, curve.evaluate(t) + 0.1 * rng.standard_normal(3))
        tracker.step(t)
    elapsed = time.perf_counter() - start
    if trajectory:
        assert tracker.step(steps / RATE).state == STATE_TRACKING
    # the simulated pose costs one evaluation too: take it out
    evaluate = time.perf_counter()
    for k in range(steps):
        curve.evaluate(k / RATE)
    elapsed -= time.perf_counter() - evaluate
    return elapsed / steps * 1e6


def spline_cost(steps=3000):
    """Microseconds of the three BSplineCurve evaluations (p, v, a) of one tracking step."""
    curve = circle([3.0, 4.0, 2.0])
    start = time.perf_counter()
    for k in range(steps):
        s = k / RATE
        curve.evaluate(s)
        curve.evaluate(s, 1)
        curve.evaluate(s, 2)
    return (time.perf_counter() - start) / steps * 1e6


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='measured wall time')
    parser.add_argument('--sizes', type=int, nargs='+', default=[1, 10, 100])
    parser.add_argument('--executors', nargs='+', default=['single', 'events'],
                        choices=['single', 'events'])
    parser.add_argument('--publisher', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.publisher:
        run_publisher(args.publisher)
        return 0
    # a private ROS domain on localhost (the publisher process inherits it)
    domain = isolate()
    print(f'ROS_DOMAIN_ID={domain}, discovery LOCALHOST')
    print(f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}')
    print(f'Tracker step without ROS (pose fix + control step): holding '
          f'{step_cost(False):.0f} us, tracking {step_cost(True):.0f} us, of which the three '
          f'B-spline evaluations {spline_cost():.0f} us', flush=True)
    print('| controllers | executor | load avg | CPU share (cores) | CPU per setpoint (us) | '
          'setpoint rate per drone (Hz) | pose delivery median / p99 (ms) | '
          'pose-to-setpoint median / p99 (ms) | samples | tracking |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    for count in args.sizes:
        for kind in args.executors:
            load = os.getloadavg()[0]
            result = measure(count, args.seconds, kind)
            print(f'| {count} | {kind} | {load:.1f} | {result["cpu"]:.2f} | '
                  f'{result["cpu_per_step"]:.0f} | {result["rate"]:.1f} | '
                  f'{result["delivery_median"]:.1f} / {result["delivery_p99"]:.1f} | '
                  f'{result["median"]:.1f} / {result["p99"]:.1f} | {result["samples"]} | '
                  f'{result["tracking"]}/{count} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
