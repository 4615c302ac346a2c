"""The installed pattern_server executable: serves a switch from another process, and exits
with one line when a parameter is bad."""

import numpy as np

from rclpy.qos import qos_profile_sensor_data

from geometry_msgs.msg import Point, PoseStamped
from std_msgs.msg import Header

from formation_msgs.srv import SwitchFormation

from formation_core import topics
from formation_testing.processes import executable

NAMES = ['alpha', 'bravo', 'charlie']


def test_switch_served_by_the_executable(ros, processes):
    server = processes.start([executable('pattern_server', 'pattern_server'), '--ros-args',
                              '-p', f'drones:=[{",".join(NAMES)}]',
                              '-p', 'wait_for_trajectories:=false',
                              '-p', 'pose_timeout:=30.0', '-p', 'require_health:=false'])
    publishers = [ros.publisher(PoseStamped, topics.uwb_pose(name), qos_profile_sensor_data)
                  for name in NAMES]
    client = ros.helper.create_client(SwitchFormation, topics.SWITCH)

    def ready():
        assert server.poll() is None, server.communicate(timeout=5.0)
        return client.service_is_ready()

    ros.wait_for(ready, 60.0, 'the pattern_server process')
    # poses are best effort: keep sending until a switch finds them all
    response = None
    for _ in range(50):
        for k, publisher in enumerate(publishers):
            msg = PoseStamped(header=Header(frame_id='world'))
            msg.pose.position = Point(x=2.0 + k, y=2.0, z=0.0)
            publisher.publish(msg)
        ros.spin_for(0.2)
        future = client.call_async(SwitchFormation.Request(pattern='circle', tilt=0.2))
        ros.wait_for(future.done, 30.0, 'the switch response')
        response = future.result()
        if response.accepted or 'no known position' not in response.message:
            break
    assert response.accepted, response.message
    assert response.switch_id == 1
    assert np.isfinite(response.min_separation) and response.min_separation >= 1.5
    out, err = processes.stop(server)
    assert 'serving /formation/switch for 3 drones' in out + err


def test_bad_parameter_exits_with_one_line(processes):
    process = processes.start([executable('pattern_server', 'pattern_server'), '--ros-args',
                               '-p', 'room:=[0.0, 7.0, 16.0, 0.0, 0.0, 6.0]'])
    out, err = process.communicate(timeout=60.0)
    assert process.returncode == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines and lines[-1].startswith('pattern_server: bad parameter:')
    assert 'room' in lines[-1]
