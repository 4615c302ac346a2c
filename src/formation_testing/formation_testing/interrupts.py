"""Ctrl-C as rclpy's C++ code can lose it, for tests of what a process does then."""

import os
import signal


def lost_interrupt():
    """Send SIGINT to this process and swallow its ``KeyboardInterrupt``, as pybind11 does
    when the signal arrives inside rclpy's C++ code (which then raises a ``RuntimeError``).

    Python's default SIGINT handler (or one that raises ``KeyboardInterrupt``) must be
    installed.
    """
    try:
        os.kill(os.getpid(), signal.SIGINT)
        # the handler runs at the next bytecode boundary of the main thread
        for _ in range(1000):
            pass
    except KeyboardInterrupt:
        pass
