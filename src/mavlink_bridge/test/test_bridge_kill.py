"""Bridge loss with real processes (issue 13): SIGKILL the bridge while flight_sim vehicles fly
on setpoints; judged from flight_sim's ground truth.

The bridge set GUID_TIMEOUT to 0.5 s on connection, so each vehicle brakes and hovers by itself
about 0.5 s after the last setpoint instead of acting on it for ArduCopter's default 3 s. A
restarted bridge takes the hovering vehicles over without moving them, and stops cleanly.
"""

import os
import signal
import time

from formation_core import topics
from formation_msgs.msg import VehicleState
from formation_msgs.srv import Takeoff
from formation_testing.isolation import free_udp_ports
from formation_testing.processes import executable
from geometry_msgs.msg import AccelStamped
from mavlink_bridge.bridge_node import STATE_QOS
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.qos import qos_profile_sensor_data
from std_srvs.srv import SetBool, Trigger
import yaml

DRONES = ['d0', 'd1']
#: the push each drone flies on when the bridge dies: east, and down (issue 13: one drone fell
#: from 3 m to the floor, another flew 4.4 m towards a wall)
PUSH = {'d0': (0.5, 0.0, 0.0), 'd1': (0.0, 0.0, -0.5)}
HEIGHT = 1.5


def _write(path, parameters):
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': parameters}}))
    return str(path)


class Truth:
    """Ground truth samples (receipt time, position, velocity) per drone."""

    def __init__(self, ros):
        self.samples = {d: [] for d in DRONES}
        for drone in DRONES:
            ros.helper.create_subscription(
                Odometry, topics.ground_truth(drone),
                lambda msg, d=drone: self.samples[d].append(
                    (time.monotonic(), np.array([msg.pose.pose.position.x,
                                                 msg.pose.pose.position.y,
                                                 msg.pose.pose.position.z]),
                     np.array([msg.twist.twist.linear.x, msg.twist.twist.linear.y,
                               msg.twist.twist.linear.z]))),
                qos_profile_sensor_data)

    def between(self, drone, start, end=float('inf')):
        return [s for s in self.samples[drone] if start <= s[0] <= end]


def test_a_killed_bridge_leaves_hovering_vehicles_and_a_restarted_one_takes_over(
        ros, processes, tmp_path):
    ports = free_udp_ports(len(DRONES))
    sim_file = _write(tmp_path / 'sim.yaml', {
        'drones': DRONES, 'ports': ports, 'homes': [1.0, 2.0, 0.0, 3.0, 2.0, 0.0],
        'ready_delay': 0.5, 'uwb_rate': 5.0, 'ground_truth_rate': 50.0, 'takeoff_speed': 1.0,
        'downwash_accel': 0.0})
    bridge_file = _write(tmp_path / 'bridge.yaml', {
        'drones': DRONES, 'urls': [f'udpout:127.0.0.1:{p}' for p in ports]})
    processes.start([executable('flight_sim', 'flight_sim'), '--ros-args', '--params-file',
                     sim_file], log=str(tmp_path / 'sim.log'))
    bridge_command = [executable('mavlink_bridge', 'mavlink_bridge'), '--ros-args',
                      '--params-file', bridge_file]
    bridge = processes.start(bridge_command, log=str(tmp_path / 'bridge.log'))

    states = {d: ros.collect(VehicleState, topics.mavlink_state(d), STATE_QOS) for d in DRONES}
    publishers = {d: ros.publisher(AccelStamped, topics.setpoint_accel(d),
                                   qos_profile_sensor_data) for d in DRONES}
    truth = Truth(ros)

    def state(drone):
        return states[drone][-1] if states[drone] else VehicleState()

    def call(srv_type, name, request):
        response = ros.call(srv_type, name, request, 20.0)
        assert response.success, response.message
        return response

    for drone in DRONES:
        ros.wait_for(lambda: state(drone).ready, 60.0, f'{drone} ready')
        assert 'GUID_TIMEOUT=0.5 (was 3)' in state(drone).failsafes
        call(Trigger, topics.mode_service(drone), Trigger.Request())
        call(SetBool, topics.arm_service(drone), SetBool.Request(data=True))
        call(Takeoff, topics.takeoff_service(drone), Takeoff.Request(altitude=HEIGHT))
    for drone in DRONES:
        ros.wait_for(lambda: state(drone).accepting_setpoints, 20.0, f'{drone} accepting')
    first_start = state('d0').bridge_start

    def publish(values):
        for drone in DRONES:
            msg = AccelStamped()
            msg.header.frame_id = topics.WORLD_FRAME
            msg.header.stamp = ros.helper.get_clock().now().to_msg()
            msg.accel.linear.x, msg.accel.linear.y, msg.accel.linear.z = values[drone]
            publishers[drone].publish(msg)

    end = time.monotonic() + 1.0                   # the push, at 50 Hz
    while time.monotonic() < end:
        publish(PUSH)
        ros.spin_for(0.02)
    os.killpg(bridge.pid, signal.SIGKILL)          # mid-push: no brake, no goodbye
    bridge.wait(timeout=10)
    killed = time.monotonic()
    ros.spin_for(3.0)

    figures = []
    for drone in DRONES:
        after = truth.between(drone, killed)
        assert len(after) > 50, f'{drone}: no ground truth after the kill'
        t = np.array([s[0] for s in after]) - killed
        p = np.array([s[1] for s in after])
        v = np.linalg.norm([s[2] for s in after], axis=1)
        hover = next(ti for ti, vi in zip(t, v) if ti > 0.3 and vi < 0.1)
        drift = float(np.max(np.linalg.norm(p - p[0], axis=1)))
        figures.append(f'{drone}: peak {v.max():.2f} m/s, hover (< 0.1 m/s) after {hover:.2f} s, '
                       f'drift {drift:.2f} m, lowest {p[:, 2].min():.2f} m')
        # ArduCopter's default 3 s would have reached about 2 m/s and moved 3-4 m
        assert hover < 1.5 and v.max() < 1.0 and drift < 0.8, figures[-1]
        # no fall: it lost little height after the kill (the push before it is the test's)
        assert p[:, 2].min() > max(0.5, p[0, 2] - 0.6), figures[-1]
        assert np.all(v[t > 2.0] < 0.1), figures[-1]
    print('; '.join(figures))

    restart = time.monotonic()
    second = processes.start(bridge_command, log=str(tmp_path / 'bridge2.log'))
    for drone in DRONES:
        ros.wait_for(lambda: state(drone).connected and state(drone).bridge_start != first_start
                     and state(drone).accepting_setpoints, 60.0, f'{drone} taken over')
        assert state(drone).mode == 'GUIDED' and state(drone).armed
    taken_over = time.monotonic()
    publish({d: (0.0, 0.0, 0.0) for d in DRONES})
    ros.spin_for(1.0)
    for drone in DRONES:
        samples = truth.between(drone, restart)
        p = np.array([s[1] for s in samples])
        moved = float(np.max(np.linalg.norm(p - p[0], axis=1)))
        assert moved < 0.05, f'{drone} moved {moved:.3f} m while the bridge came back'
        assert state(drone).failsafes_set
    assert taken_over - restart < 60.0

    # land, then stop the second bridge with SIGINT: the vehicles are on the ground, so it sets
    # back what it changed (nothing: it found GUID_TIMEOUT 0.5 already) and exits cleanly
    for drone in DRONES:
        call(Trigger, topics.land_service(drone), Trigger.Request())
    for drone in DRONES:
        ros.wait_for(lambda: not state(drone).armed and state(drone).landed_state ==
                     VehicleState.LANDED_STATE_ON_GROUND, 30.0, f'{drone} landed')
    os.killpg(second.pid, signal.SIGINT)
    assert second.wait(timeout=15) == 0
    log = (tmp_path / 'bridge2.log').read_text()
    assert 'Traceback' not in log, log
