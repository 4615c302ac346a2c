"""The operator console's ROS side: the plan topics it draws, and pattern_server's patterns.

:class:`ConsoleNode` listens to what ``formation status`` and the report read for the plan:
``/formation/trajectories`` (TrajectorySet) and ``/formation/goals`` (FormationGoals), both
reliable and transient-local (the contract QoS: a console started mid-flight gets the current
plan), and asks ``/formation/list_patterns`` for the pattern picker. It writes into a
:class:`ground_station.console.ConsoleState`; :class:`RosThread` spins it on an executor of
its own context in a background thread, beside the web server's asyncio loop.
"""

import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from formation_core import ros, topics
from formation_core.conversions import curves_from_set, stamp_seconds
from formation_msgs.msg import FormationGoals, TrajectorySet
from formation_msgs.srv import ListPatterns

LATCHED = ros.LATCHED
_KINDS = {ListPatterns.Response.KIND_STATIC: 'static',
          ListPatterns.Response.KIND_DYNAMIC: 'dynamic'}


class ConsoleNode(Node):
    """Subscriptions and the pattern list of the console (see the module docstring)."""

    def __init__(self, state, **kwargs):
        super().__init__('formation_console', **kwargs)
        self.declare_parameter('patterns_period', 2.0)
        self.state = state
        self.create_subscription(TrajectorySet, topics.TRAJECTORIES, self.on_trajectories,
                                 LATCHED)
        self.create_subscription(FormationGoals, topics.GOALS, self.on_goals, LATCHED)
        self.patterns_client = self.create_client(ListPatterns, topics.LIST_PATTERNS)
        self.patterns_future = None
        self.create_timer(self.get_parameter('patterns_period').value, self.ask_patterns)

    def on_trajectories(self, msg):
        curves, problems = curves_from_set(msg)
        for drone, error in problems.items():
            self.get_logger().warning(f'switch {msg.switch_id}: {drone}: '
                                      f'cannot draw its trajectory: {error}')
        self.state.set_plan(msg.switch_id, msg.pattern, stamp_seconds(msg.header.stamp),
                            msg.duration, msg.check.min_horizontal_separation, msg.check.safe,
                            curves)

    def on_goals(self, msg):
        goals = {name: (p.x, p.y, p.z) for name, p in zip(msg.drone_names, msg.goals)}
        self.state.set_goals(msg.switch_id, msg.pattern, goals)

    def ask_patterns(self):
        """Ask pattern_server for its patterns until it has answered once."""
        if self.state.patterns or not self.patterns_client.service_is_ready():
            return
        if self.patterns_future is not None and not self.patterns_future.done():
            return
        self.patterns_future = self.patterns_client.call_async(ListPatterns.Request())
        self.patterns_future.add_done_callback(self.on_patterns)

    def on_patterns(self, future):
        response = future.result()
        if response is not None:
            self.state.set_patterns(
                [(n, _KINDS.get(k, '?'), d) for n, k, d in
                 zip(response.names, response.kinds, response.descriptions)])


class RosThread:
    """A :class:`ConsoleNode` in a context of its own, spun by a background thread."""

    def __init__(self, state, args=None):
        self.context = rclpy.context.Context()
        rclpy.init(args=args, context=self.context)
        self.node = ConsoleNode(state, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, name='console-ros', daemon=True)
        self.thread.start()

    def _spin(self):
        while self.running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except ExternalShutdownException:
                return

    def close(self, timeout=5.0):
        self.running = False
        deadline = time.monotonic() + timeout
        self.thread.join(timeout=max(0.1, deadline - time.monotonic()))
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=self.context)
