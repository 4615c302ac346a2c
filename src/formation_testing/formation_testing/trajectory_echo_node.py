"""A node that republishes every TrajectorySet it receives: the other end of DDS tests.

Subscribes ``input`` (default ``/echo/in``), republishes each message unchanged on ``output``
(default ``/echo/out``), both reliable + transient-local. After ``count`` messages it keeps
spinning ``linger`` seconds, so late subscribers still get the last one, then exits; it gives
up after ``timeout`` seconds without them.
"""

import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from formation_core import ros
from formation_msgs.msg import TrajectorySet


class TrajectoryEcho(Node):

    def __init__(self, **kwargs):
        super().__init__('trajectory_echo', **kwargs)
        self.declare_parameter('input', '/echo/in')
        self.declare_parameter('output', '/echo/out')
        self.declare_parameter('count', 1)
        self.declare_parameter('linger', 2.0)
        self.declare_parameter('timeout', 30.0)
        latched = ros.LATCHED
        self.received = 0
        self.publisher = self.create_publisher(
            TrajectorySet, self.get_parameter('output').value, latched)
        self.subscription = self.create_subscription(
            TrajectorySet, self.get_parameter('input').value, self.on_trajectories, latched)

    def on_trajectories(self, msg):
        self.received += 1
        self.publisher.publish(msg)
        self.get_logger().info(
            f'echoed TrajectorySet switch_id={msg.switch_id} with {len(msg.trajectories)} '
            f'trajectories ({sum(len(t.control_points) for t in msg.trajectories)} control '
            'points)')

    @property
    def done(self):
        return self.received >= self.get_parameter('count').value


def main(args=None):
    rclpy.init(args=args)
    node = TrajectoryEcho()
    status = 1
    try:
        deadline = time.monotonic() + node.get_parameter('timeout').value
        while rclpy.ok() and not node.done and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        if node.done:
            status = 0
            linger_end = time.monotonic() + node.get_parameter('linger').value
            while rclpy.ok() and time.monotonic() < linger_end:
                rclpy.spin_once(node, timeout_sec=0.1)
        else:
            node.get_logger().error('timed out before receiving the expected messages')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    raise SystemExit(main())
