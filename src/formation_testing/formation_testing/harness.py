"""Run ROS 2 nodes in one process without launch, with bounded waits.

A :class:`RosHarness` owns one rclpy context and one ``SingleThreadedExecutor``. Nodes made
with :meth:`RosHarness.node` (or built by the caller with ``context=harness.context`` and
handed to :meth:`RosHarness.add`) spin only when the test asks, and every wait has a timeout,
so a missing message fails the test instead of hanging it.
"""

import gc
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from formation_core import ros


class RosHarness:
    """One rclpy context, one executor, and the nodes spun on it.

    Parameters
    ----------
    args : list of str, optional
        ROS arguments for the context (``rclpy.init(args=...)``).
    """

    def __init__(self, args=None):
        self.context = rclpy.context.Context()
        rclpy.init(args=args, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self._helper = None

    # nodes -----------------------------------------------------------------------------
    def add(self, node):
        """Spin ``node`` (created with ``context=self.context``) on this executor."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def node(self, name, **kwargs):
        """Make a plain rclpy node in this context and spin it here."""
        return self.add(Node(name, context=self.context, **kwargs))

    @property
    def helper(self):
        """A node of the harness's own for ad-hoc publishers, subscriptions and clients."""
        if self._helper is None:
            self._helper = self.node(f'harness_{id(self):x}')
        return self._helper

    # spinning --------------------------------------------------------------------------
    def spin_until(self, predicate, timeout=5.0, step=0.02):
        """Spin until ``predicate()`` is true or ``timeout`` seconds pass.

        Returns
        -------
        bool
            The last value of the predicate.
        """
        deadline = time.monotonic() + timeout
        step = min(step, timeout) if timeout > 0 else step
        while True:
            if predicate():
                return True
            if deadline - time.monotonic() <= 0:
                return bool(predicate())
            # the same timeout on every call: rclpy's executor starts its ready-callback
            # generator anew whenever the spin_once arguments change, and then runs only a
            # pending coroutine (an async service callback awaiting a future) on each call,
            # starving every timer and subscription
            self.executor.spin_once(timeout_sec=step)

    def wait_for(self, predicate, timeout=5.0, what='the condition'):
        """Like :meth:`spin_until`, but fail with ``AssertionError`` naming ``what``."""
        if not self.spin_until(predicate, timeout):
            raise AssertionError(f'timed out after {timeout:.1f} s waiting for {what}')

    def spin_for(self, seconds, step=0.02):
        """Spin for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        step = min(step, seconds) if seconds > 0 else step
        while deadline - time.monotonic() > 0:
            self.executor.spin_once(timeout_sec=step)   # constant: see spin_until

    # conveniences ----------------------------------------------------------------------
    def collect(self, msg_type, topic, qos=10):
        """Subscribe to ``topic`` and return the list its messages are appended to."""
        messages = []
        self.helper.create_subscription(msg_type, topic, messages.append, qos)
        return messages

    def publisher(self, msg_type, topic, qos=10):
        """A publisher on the helper node."""
        return self.helper.create_publisher(msg_type, topic, qos)

    def call(self, srv_type, name, request, timeout=5.0):
        """Call service ``name`` and return its response; ``AssertionError`` on timeout."""
        client = self.helper.create_client(srv_type, name)
        try:
            self.wait_for(client.service_is_ready, timeout, f'service {name}')
            future = client.call_async(request)
            self.wait_for(future.done, timeout, f'the response of {name}')
            return future.result()
        finally:
            self.helper.destroy_client(client)

    # teardown --------------------------------------------------------------------------
    def close(self):
        """Destroy every node, shut the executor and the context down.

        A node whose constructor raised (a refused parameter) was never added, but its rcl
        handles live until it is collected; collecting now destroys it while its context is
        still valid, instead of inside some later test, after the context has gone.
        """
        gc.collect()
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.nodes.clear()
        self._helper = None
        self.executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def latched_qos(depth=1):
    """Reliable + transient-local: the QoS of goals, plans and trajectories."""
    return ros.latched(depth)
