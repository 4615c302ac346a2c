"""Link loss and reconnection: a killed simulator process, a TCP peer that comes and goes."""

import os
import signal
import time

from flight_sim.autopilot import AutopilotConfig
from flight_sim.simulator import TeamSimulator
from formation_core import topics
from formation_msgs.msg import VehicleState
from formation_msgs.srv import Takeoff
from formation_testing.isolation import free_udp_ports
from formation_testing.processes import executable
from geometry_msgs.msg import AccelStamped
from mavlink_bridge.bridge_node import MavlinkBridge, STATE_QOS
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data, QoSProfile
from std_srvs.srv import SetBool, Trigger


#: the bridge's state QoS with a deeper reader: a message replaced within one tick is kept
HISTORY = QoSProfile(depth=50, reliability=STATE_QOS.reliability,
                     durability=STATE_QOS.durability)


def _bridge(ros, url, **extra):
    parameters = {'drones': ['d0'], 'urls': [url], 'link_timeout': 1.5, **extra}
    return ros.add(MavlinkBridge(context=ros.context, parameter_overrides=[
        Parameter(k, value=v) for k, v in parameters.items()]))


def _last(states):
    return states[-1] if states else VehicleState()


def test_a_killed_simulator_is_reported_lost_and_found_again(ros, processes):
    port, = free_udp_ports(1)
    command = [executable('flight_sim', 'flight_sim'), '--ros-args', '-p', 'drones:=[d0]',
               '-p', f'ports:=[{port}]', '-p', 'uwb_rate:=5.0', '-p', 'ground_truth_rate:=5.0',
               '-p', 'ready_delay:=0.0']
    sim = processes.start(command)
    bridge = _bridge(ros, f'udpout:127.0.0.1:{port}')
    states = ros.collect(VehicleState, topics.mavlink_state('d0'), HISTORY)
    ros.wait_for(lambda: _last(states).connected, 60.0, 'the first connection')
    response = ros.call(Trigger, topics.mode_service('d0'), Trigger.Request(), 15.0)
    assert response.success, response.message
    ros.wait_for(lambda: _last(states).mode == 'GUIDED', 5.0, 'GUIDED')

    os.killpg(sim.pid, signal.SIGKILL)
    sim.wait(timeout=10)
    killed = time.monotonic()
    ros.wait_for(lambda: not _last(states).connected, 10.0, 'the link loss')
    assert 'link lost' in _last(states).message
    assert time.monotonic() - killed < 1.5 + 2.0
    response = ros.call(SetBool, topics.arm_service('d0'), SetBool.Request(data=True), 10.0)
    assert not response.success and 'not connected' in response.message

    processes.start(command)                      # the same port again: a fresh vehicle
    ros.wait_for(lambda: _last(states).connected, 60.0, 'the reconnection')
    assert _last(states).mode == 'STABILIZE' and _last(states).link_ups == 2   # link up again
    response = ros.call(Trigger, topics.mode_service('d0'), Trigger.Request(), 15.0)
    assert response.success, response.message
    assert bridge.links[0].counts['bad_data'] == 0


def test_a_tcp_link_waits_for_its_peer_and_reopens_after_a_loss(ros):
    port, = free_udp_ports(1)          # a free number is free for TCP on loopback here too
    bridge = _bridge(ros, f'tcp:127.0.0.1:{port}', reconnect_delay=0.3)
    states = ros.collect(VehicleState, topics.mavlink_state('d0'), STATE_QOS)
    started = time.monotonic()
    ros.wait_for(lambda: 'cannot open tcp' in _last(states).message, 10.0,
                 'the refused connection')
    assert time.monotonic() - started < 5.0          # reported, nothing blocked

    def simulator():
        return TeamSimulator(['d0'], [f'tcpin:127.0.0.1:{port}'], [1], [[0.0, 0.0, 0.0]],
                             time.monotonic(), autopilot=AutopilotConfig(ready_delay=0.0))

    box = {'sim': simulator()}

    def step():
        if box['sim'] is not None:
            box['sim'].step(time.monotonic())

    publisher = ros.publisher(AccelStamped, topics.setpoint_accel('d0'),
                              qos_profile_sensor_data)

    def publish():                                    # a controller at 50 Hz, all along
        msg = AccelStamped()
        msg.header.frame_id = topics.WORLD_FRAME
        publisher.publish(msg)

    timer = ros.helper.create_timer(0.01, step)
    controller = ros.helper.create_timer(0.02, publish)
    link = bridge.links[0]
    try:
        ros.wait_for(lambda: _last(states).connected, 15.0, 'the TCP connection')
        for srv_type, service, request in (
                (Trigger, topics.mode_service('d0'), Trigger.Request()),
                (SetBool, topics.arm_service('d0'), SetBool.Request(data=True)),
                (Takeoff, topics.takeoff_service('d0'), Takeoff.Request(altitude=0.3))):
            response = ros.call(srv_type, service, request, 15.0)
            assert response.success, response.message
        ros.wait_for(lambda: _last(states).accepting_setpoints, 15.0, 'accepting setpoints')
        ros.wait_for(lambda: link.counts['setpoints_sent'] > 25, 5.0, 'setpoints going out')
        dropped = link.counts['setpoints_dropped']
        box['sim'].close()                            # the peer goes away mid-flight
        box['sim'] = None
        ros.wait_for(lambda: not _last(states).connected, 10.0, 'the link loss')
        # setpoints keep coming while the link is down: dropped, and the bridge lives on
        ros.wait_for(lambda: link.counts['setpoints_dropped'] > dropped + 25, 5.0,
                     'setpoints offered during the loss')
        assert not _last(states).accepting_setpoints
        box['sim'] = simulator()                      # ... and comes back
        ros.wait_for(lambda: _last(states).connected, 15.0, 'the TCP reconnection')
        response = ros.call(Trigger, topics.mode_service('d0'), Trigger.Request(), 10.0)
        assert response.success, response.message
    finally:
        ros.helper.destroy_timer(controller)
        ros.helper.destroy_timer(timer)
        if box['sim'] is not None:
            box['sim'].close()
        bridge.links[0].close()
