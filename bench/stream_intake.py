"""CPU of the supervisor and pattern_server taking a team's per-drone streams, old and new.

Issue 15: at 50 drones the supervisor subscribes 4 streams per drone (tracking status, UWB
pose, bridge odometry, vehicle state) and pattern_server 2 (pose, vehicle state); until
this change the executor dispatched one callback per message. Now those subscriptions are
in a :class:`formation_core.ros.TakenInTimer` group and the node's own timer takes them
(:func:`formation_core.ros.take_all`): the supervisor's 50 Hz watchdog tick, pattern_server
every 0.05 s.

This script starts, at the same time and fed by the same streams, four node processes: the
supervisor and pattern_server as they are now, and both as they were at ``--baseline`` (their
node files from git, run against the current packages), then plays ``--drones`` drones'
streams from this process for ``--seconds`` (poses at 50 Hz, tracking and odometry at 10 Hz,
vehicle states at 2 Hz), and prints each process's CPU share (user + system time over wall
time, /proc) and the new/old ratios. Side by side, the load of the machine falls on both.

With ``--setpoints`` each drone's controller setpoints are played too (50 Hz, as the team
controller publishes them) and the tracking statuses carry their count
(``TrackingStatus.setpoints``); the old supervisor is then the whole ``ground_station``
package at ``--baseline`` (its ``supervisor.py`` too, under another name), so that a
baseline from before the supervisor stopped taking setpoints (``c567ec1``) runs as it was.

Usage: ``tools/with_env python bench/stream_intake.py [--drones 50] [--seconds 10]
[--baseline 4542690] [--setpoints]``.
"""

import argparse
import os
import subprocess
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message

from formation_core import cdr, ros, topics
from formation_msgs.msg import TrackingStatus, VehicleState
from formation_testing.isolation import isolate
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry

import _baseline  # bench/, the script's own directory

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NODES = {'supervisor': 'src/ground_station/ground_station/supervisor_node.py',
         'pattern_server': 'src/pattern_server/pattern_server/pattern_server_node.py'}
INSTALLED = {'supervisor': 'install/ground_station/lib/ground_station/supervisor',
             'pattern_server': 'install/pattern_server/lib/pattern_server/pattern_server'}


def cpu_seconds(pid):
    """User + system CPU time of a process so far, s (Linux /proc)."""
    with open(f'/proc/{pid}/stat') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def baseline_file(name, ref):
    """The node file of ``name`` at git ``ref``, written under build/bench_baseline."""
    commit = subprocess.run(['git', '-C', TOP, 'rev-parse', '--short=12', ref], check=True,
                            capture_output=True, text=True).stdout.strip()
    text = subprocess.run(['git', '-C', TOP, 'show', f'{commit}:{NODES[name]}'], check=True,
                          capture_output=True, text=True).stdout
    path = os.path.join(TOP, 'build', 'bench_baseline', commit, f'{name}_node_old.py')
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write(text)
    return path


def start(name, way, drones, ref, package=False):
    env = None
    if way == 'new':
        command = [os.path.join(TOP, INSTALLED[name])]
    elif package and name == 'supervisor':
        root = _baseline.extract(ref, 'src/ground_station/ground_station', 'ground_station_old',
                                 pattern=r'\bground_station\b')
        env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get('PYTHONPATH', ''))
        command = [sys.executable, '-m', 'ground_station_old.supervisor_node']
    else:
        command = [sys.executable, baseline_file(name, ref)]
    names = '[' + ', '.join(drones) + ']'
    args = ['--ros-args', '-r', f'__node:={name}_{way}', '-p', f'drones:={names}']
    if name == 'supervisor':
        args += ['-p', 'socket:=false']
    return subprocess.Popen(command + args, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=env)


class Streams:
    """Every drone's per-drone streams, published from one node at their rates."""

    def __init__(self, node, drones, setpoints=False):
        sensor = ros.SENSOR
        self.pubs = [(node.create_publisher(PoseStamped, topics.uwb_pose(d), sensor),
                      node.create_publisher(TrackingStatus, topics.tracking(d), sensor),
                      node.create_publisher(Odometry, topics.mavlink_odom(d), sensor),
                      node.create_publisher(VehicleState, topics.mavlink_state(d), ros.STATE))
                     for d in drones]
        self.setpoint_pubs = [node.create_publisher(AccelStamped, topics.setpoint_accel(d),
                                                    sensor) for d in drones] if setpoints else []
        self.setpoint_writer = cdr.AccelStampedWriter(topics.WORLD_FRAME)
        self.accelerations = np.zeros((len(drones), 3))
        self.status_writers = [cdr.TrackingStatusWriter(topics.WORLD_FRAME, d) for d in drones]
        self.node = node
        # published serialized (bytes built once, or by formation_core.cdr): the publisher
        # must keep up with 50 drones' rates on a loaded 2-core machine
        self.poses = [(1.0 + index, 2.0, 2.0) for index in range(len(drones))]
        self.tracking = serialize_message(TrackingStatus(state=TrackingStatus.STATE_HOLD))
        self.odom = serialize_message(Odometry())
        self.state = serialize_message(VehicleState(
            connected=True, armed=True, mode='GUIDED',
            landed_state=VehicleState.LANDED_STATE_IN_AIR, accepting_setpoints=True))
        self.tick = 0
        self.sent = 0
        node.create_timer(0.02, self.on_tick)

    def on_tick(self):
        self.tick += 1
        stamp = self.node.get_clock().now()
        sec, nanosec = divmod(stamp.nanoseconds, 1_000_000_000)
        if self.setpoint_pubs:
            for publisher, data in zip(self.setpoint_pubs, self.setpoint_writer.messages(
                    sec, nanosec, self.accelerations)):
                publisher.publish(data)
            self.sent += len(self.setpoint_pubs)
        for index, (pose, tracking, odom, state) in enumerate(self.pubs):
            pose.publish(cdr.pose_stamped(sec, nanosec, topics.WORLD_FRAME, self.poses[index]))
            self.sent += 1
            if self.tick % 5 == index % 5:
                tracking.publish(self.status_writers[index].message(
                    sec, nanosec, TrackingStatus.STATE_HOLD, 0, (0.0, 0.0, 0.0), 0.0, 0.0, 1.0,
                    False, False, True, 0, 0, self.tick) if self.setpoint_pubs
                    else self.tracking)
                odom.publish(self.odom)
                self.sent += 2
            if self.tick % 25 == index % 25:
                state.publish(self.state)
                self.sent += 1


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--drones', type=int, default=50)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--baseline', default='4542690',
                        help='git ref of the per-message-callback nodes (default 4542690)')
    parser.add_argument('--setpoints', action='store_true',
                        help="play the controllers' setpoints too (50 Hz a drone); the old "
                             'supervisor is its whole package at --baseline')
    args = parser.parse_args()
    isolate()
    drones = [f'd{i}' for i in range(args.drones)]
    processes = {(name, way): start(name, way, drones, args.baseline, args.setpoints)
                 for name in NODES for way in ('old', 'new')}
    rclpy.init()
    node = rclpy.create_node('stream_intake_bench')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        settle = time.monotonic() + 8.0           # the nodes start and discover the streams
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.1)
        streams = Streams(node, drones, args.setpoints)
        warm = time.monotonic() + 3.0
        while time.monotonic() < warm:
            executor.spin_once(timeout_sec=0.05)
        before = {key: cpu_seconds(p.pid) for key, p in processes.items()}
        began, sent, tick0 = time.monotonic(), streams.sent, streams.tick
        end = began + args.seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - began
        used = {key: cpu_seconds(p.pid) - before[key] for key, p in processes.items()}
        rate = (streams.sent - sent) / wall
        ticks = (streams.tick - tick0) / wall
    finally:
        for process in processes.values():
            process.terminate()
        for process in processes.values():
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'{args.drones} drones, {rate:.0f} messages/s published ({ticks:.1f} ticks/s of 50) '
          f'for {wall:.1f} s, load '
          f'{os.getloadavg()[0]:.1f}')
    print(f'{"node":<16}{"old (cores)":>12}{"new (cores)":>12}{"new/old":>9}')
    for name in NODES:
        old, new = used[(name, 'old')] / wall, used[(name, 'new')] / wall
        print(f'{name:<16}{old:>12.3f}{new:>12.3f}{new / old if old else float("nan"):>9.2f}')


if __name__ == '__main__':
    main()
