"""Operator latency: how long after it is typed each in-flight ``formation`` command acts.

A real supervisor process (``scripts/supervisor``) watches a team of 3 played by this script
over DDS (each drone's controller status, UWB pose, bridge telemetry and vehicle state, the
bridge's land services, and pattern_server's switch service). Each command runs as a real
``formation`` process, and the script times, from the process start:

- *acts*: hold: the TeamHold heard here; land / emergency: the first bridge land call here;
  switch: the SwitchFormation request at the fake pattern_server; status: the first line
  printed;
- *exits*: the command's exit.

Two runs, the peer in the same run: through the supervisor's UNIX socket (the default), and
through ROS (the supervisor started with ``socket:=false``: every command starts a ROS
context and discovers the supervisor's service, as all of them did before). Prints the median
and worst of each, and the ratio.

Usage: tools/with_env python bench/operator_latency.py [--repeat N]
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import tempfile
import threading
import time

import yaml

from formation_core import topics
from formation_msgs.msg import TeamHold, TrackingStatus, VehicleState
from formation_msgs.srv import SwitchFormation
from formation_testing.harness import latched_qos, RosHarness
from formation_testing.isolation import free_udp_ports, isolate
from formation_testing.processes import ProcessGroup
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.qos import qos_profile_sensor_data
from std_srvs.srv import Trigger

ROOT = Path(__file__).resolve().parent.parent
NAMES = ['drone_0', 'drone_1', 'drone_2']
HOVER = {'drone_0': (1.25, 6.0, 2.0), 'drone_1': (3.5, 6.0, 2.0), 'drone_2': (5.75, 6.0, 2.0)}
COMMANDS = {
    'status': ['status'],
    'hold': ['hold', '--reason', 'bench'],
    'switch': ['switch', 'circle', '--timeout', '10'],
    'land': ['land', '--timeout', '5'],
    'emergency': ['emergency', '--timeout', '5'],
}


class FakeTeam:
    """The streams and services the supervisor and the commands use, on a spinning thread."""

    def __init__(self):
        self.ros = RosHarness()
        node = self.ros.helper
        self.lock = threading.Lock()
        self.hold_id = 0
        self.events = []                       # (monotonic s, what)
        sensor = qos_profile_sensor_data
        self.publishers = {n: (node.create_publisher(TrackingStatus, topics.tracking(n), sensor),
                               node.create_publisher(PoseStamped, topics.uwb_pose(n), sensor),
                               node.create_publisher(Odometry, topics.mavlink_odom(n), sensor),
                               node.create_publisher(VehicleState, topics.mavlink_state(n), 10))
                           for n in NAMES}
        node.create_subscription(TeamHold, topics.TEAM_HOLD, self.on_hold, latched_qos())
        for name in NAMES:
            node.create_service(Trigger, topics.land_service(name),
                                lambda req, res, n=name: self.answer(f'land {n}', res))
        node.create_service(SwitchFormation, topics.SWITCH, self.on_switch)
        node.create_timer(0.02, self.tick)
        self.ticks = 0
        self.running = True
        self.thread = threading.Thread(target=self.spin, daemon=True)
        self.thread.start()

    def spin(self):
        while self.running:
            self.ros.executor.spin_once(timeout_sec=0.02)

    def event(self, what):
        with self.lock:
            self.events.append((time.monotonic(), what))

    def first(self, prefix, since):
        with self.lock:
            return next((t for t, what in self.events if t >= since
                         and what.startswith(prefix)), None)

    def on_hold(self, msg):
        self.hold_id = max(self.hold_id, msg.hold_id)
        self.event('hold')

    def answer(self, what, response):
        self.event(what)
        response.success, response.message = True, f'{what}: ACCEPTED'
        return response

    def on_switch(self, request, response):
        self.event('switch')
        response.accepted, response.message, response.switch_id = False, 'bench: refused', 0
        return response

    def tick(self):
        self.ticks += 1
        stamp = self.ros.helper.get_clock().now().to_msg()
        for name, (tracking, pose, odom, state) in self.publishers.items():
            tracking.publish(TrackingStatus(drone=name, state=TrackingStatus.STATE_HOLD,
                                            position_error_norm=0.04, s_dot=1.0, acting=True,
                                            hold_id=self.hold_id))
            msg = PoseStamped()
            msg.header.stamp, msg.header.frame_id = stamp, topics.WORLD_FRAME
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = HOVER[name]
            pose.publish(msg)
            if self.ticks % 5 == 0:
                odom.publish(Odometry())
                state.publish(VehicleState(
                    drone=name, connected=True, armed=True, mode='GUIDED', setpoint_mode=True,
                    landed_state=VehicleState.LANDED_STATE_IN_AIR, accepting_setpoints=True,
                    ready=True, battery_voltage=16.0, battery_remaining=80))

    def close(self):
        self.running = False
        self.thread.join(timeout=5.0)
        self.ros.close()


def run_command(team, name):
    """(acts, exits) of one command, s from its process start."""
    started = time.monotonic()
    process = subprocess.Popen(['formation', *COMMANDS[name]], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    acts = None
    if name == 'status':
        process.stdout.readline()
        acts = time.monotonic() - started
    process.communicate(timeout=60)
    exits = time.monotonic() - started
    if name != 'status':
        prefix = {'hold': 'hold', 'switch': 'switch'}.get(name, 'land')
        at = team.first(prefix, started)
        acts = None if at is None else at - started
    return acts, exits


def bench(team, config, params, socket, repeat):
    group = ProcessGroup()
    args = [str(ROOT / 'scripts' / 'supervisor'), str(config), '--params-dir', str(params)]
    if not socket:
        args += ['--ros-args', '-p', 'socket:=false']
    supervisor = group.start(args, log=Path(params) / f'supervisor_{socket}.log')
    results = {name: [] for name in COMMANDS}
    try:
        time.sleep(8.0)                       # start-up, discovery, a healthy team
        for _ in range(repeat):
            for name in COMMANDS:
                results[name].append(run_command(team, name))
                time.sleep(0.5)
    finally:
        group.stop(supervisor, timeout=10.0)
        group.stop_all(timeout=10.0)
    return results


def figure(values):
    values = [v for v in values if v is not None]
    if not values:
        return 'never'
    return f'{statistics.median(values):5.2f} s (worst {max(values):5.2f})'


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=5)
    options = parser.parse_args()
    isolate()
    with tempfile.TemporaryDirectory() as tmp:
        config = Path(tmp) / 'team.yaml'
        config.write_text(yaml.safe_dump({'drones': [
            {'name': n, 'mavlink_url': f'udpout:127.0.0.1:{p}'}
            for n, p in zip(NAMES, free_udp_ports(len(NAMES)))]}))
        params = Path(tmp) / 'params'
        params.mkdir()
        team = FakeTeam()
        try:
            runs = {socket: bench(team, config, params, socket, options.repeat)
                    for socket in (True, False)}
        finally:
            team.close()
    print(f'operator latency, {options.repeat} runs each, ROS_DOMAIN_ID '
          f'{os.environ["ROS_DOMAIN_ID"]}, {os.cpu_count()} cores')
    print(f'{"command":10} {"socket: acts":>26} {"exits":>22}   {"ROS: acts":>24} '
          f'{"exits":>22}   ratio (ROS/socket acts)')
    for name in COMMANDS:
        fast, slow = runs[True][name], runs[False][name]
        fast_acts = [a for a, _ in fast if a is not None]
        slow_acts = [a for a, _ in slow if a is not None]
        ratio = (statistics.median(slow_acts) / statistics.median(fast_acts)
                 if fast_acts and slow_acts else float('nan'))
        print(f'{name:10} {figure([a for a, _ in fast]):>26} {figure([e for _, e in fast]):>22}'
              f'   {figure([a for a, _ in slow]):>24} {figure([e for _, e in slow]):>22}'
              f'   {ratio:.1f}x')


if __name__ == '__main__':
    main()
