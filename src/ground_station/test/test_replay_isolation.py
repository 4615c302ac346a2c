"""Replay isolation: ``formation replay`` publishes into a ROS domain of its own by default.

A recorded TrajectorySet replayed into the live domain is re-planned and flown by the live
nodes; so the live domain is used only with ``--live``, and then only while no drone there
is armed. The ``formation`` command runs as a real process; the test listens in the live
domain (its own, ``ROS_DOMAIN_ID``) and in the replay domain.
"""

import subprocess

from formation_msgs.msg import VehicleState
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message

from formation_core import topics
from formation_core.conversions import seconds_stamp
from ground_station.bag import formation_typestore
from ground_station.commands.replay import REPLAY_DOMAIN
from ground_station.operator import domain_id
from ground_station.markers import marker_array, team_markers
from ground_station.recording import BagWriter, QOS_PROFILES

DRONE = 'drone_0'
POSES = 40
MARKER_ARRAYS = 3


@pytest.fixture
def bag(tmp_path):
    path = tmp_path / 'flight'
    writer = BagWriter(path, formation_typestore())
    writer.add_topic(topics.uwb_pose(DRONE), 'geometry_msgs/msg/PoseStamped',
                     QOS_PROFILES['sensor'])
    t0 = 1.7e9
    for k, t in enumerate(t0 + np.arange(POSES) * 0.02):
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = seconds_stamp(t), topics.WORLD_FRAME
        pose.pose.position.x, pose.pose.orientation.w = 1.0 + 0.01 * k, 1.0
        writer.write(topics.uwb_pose(DRONE), int(round(t * 1e9)), serialize_message(pose))
    # the markers node's view of that flight
    writer.add_topic(topics.MARKERS, 'visualization_msgs/msg/MarkerArray',
                     QOS_PROFILES['reliable'])
    for k in range(MARKER_ARRAYS):
        specs = team_markers([DRONE], {DRONE: (1.0 + 0.01 * k, 0.0, 0.0)}, {DRONE: 'ok'})
        writer.write(topics.MARKERS, int(round((t0 + 0.3 * k) * 1e9)),
                     serialize_message(marker_array(specs, seconds_stamp(t0 + 0.3 * k))))
    writer.close()
    return path


class Listener:
    """Poses of the bag's topic heard in one ROS domain."""

    def __init__(self, domain):
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('replay_listener', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.heard = []
        self.node.create_subscription(PoseStamped, topics.uwb_pose(DRONE), self.heard.append,
                                      qos_profile_sensor_data)

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def replay(ros, listeners, *args, timeout=60.0):
    """Run ``formation replay ARGS`` while spinning the test's nodes and the listeners."""
    process = subprocess.Popen(['formation', 'replay', *args], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)

    def done():
        for listener in listeners:
            listener.executor.spin_once(timeout_sec=0.01)
        return process.poll() is not None

    ros.wait_for(done, timeout, f'formation replay {" ".join(map(str, args))}')
    for _ in range(20):
        done()
    out, err = process.communicate()
    return process.returncode, out, err


@pytest.fixture
def listeners():
    live, isolated = Listener(domain_id()), Listener(REPLAY_DOMAIN)
    yield live, isolated
    live.close()
    isolated.close()


def test_a_replay_publishes_into_its_own_domain_by_default(ros, bag, listeners):
    live, isolated = listeners
    code, out, err = replay(ros, listeners, str(bag), '--delay', '3.0')
    assert code == 0, err
    assert f'into ROS domain {REPLAY_DOMAIN} (its own domain)' in out
    assert f'published {POSES + MARKER_ARRAYS} messages' in out    # the markers too
    assert not live.heard, f'{len(live.heard)} replayed poses reached the live domain'
    assert isolated.heard, 'nothing heard in the replay domain'


def test_the_live_domain_takes_live_and_is_refused_while_a_drone_is_armed(ros, bag, listeners):
    live, _ = listeners
    code, _, err = replay(ros, listeners, str(bag), '--domain', str(domain_id()))
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert 'is the live ROS domain' in err and '--live' in err
    armed = {'value': True}
    state = ros.publisher(VehicleState, topics.mavlink_state(DRONE))
    ros.helper.create_timer(0.1, lambda: state.publish(VehicleState(
        drone=DRONE, connected=True, armed=armed['value'])))
    ros.spin_for(0.5)
    code, out, err = replay(ros, listeners, str(bag), '--live', '--delay', '0.5')
    assert code == 1 and len(err.strip().splitlines()) == 1, out + err
    assert '--live refused: drones armed in the live ROS domain' in err
    assert f'{DRONE} (armed)' in err
    assert not live.heard
    armed['value'] = False
    ros.spin_for(0.3)
    code, out, err = replay(ros, listeners, str(bag), '--live', '--delay', '3.0')
    assert code == 0, err
    assert f'into ROS domain {domain_id()} (the LIVE domain)' in out
    assert live.heard, 'the --live replay was not heard in the live domain'
    # the recorded markers would be drawn over the live team's: left out, and said so
    assert f'leaving out {topics.MARKERS} in the live domain' in err
    assert f'published {POSES} messages' in out
