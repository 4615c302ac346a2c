"""Ctrl-C during a show: whatever rclpy turns it into, the show ends as interrupted.

A SIGINT that arrives while rclpy is in its C++ code (a take) can come out of the spin as
``RuntimeError: Unable to convert call argument '0' to Python object`` instead of
``KeyboardInterrupt`` (seen on a fresh clone in ``test_end_to_end``). These tests send the real
signal to this process; no ROS is started.
"""

import os
import signal
import threading

import pytest

from formation_core.ros import InterruptWatch
from formation_testing.interrupts import lost_interrupt
from ground_station.show import Show, ShowError


def _interrupted_in_cpp():
    """A SIGINT lost inside rclpy's C++ code, then the RuntimeError rclpy raises instead."""
    lost_interrupt()
    raise RuntimeError("Unable to convert call argument '0' to Python object")


class _Show(Show):
    """A show whose flight is the given function (no nodes, no ROS)."""

    def __init__(self, flight, run_dir):
        self.flight = flight
        self.run_dir = run_dir

    def fly_show(self, result):
        self.flight()


@pytest.fixture
def default_sigint():
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_watch_notes_the_interrupt_and_still_raises_it(default_sigint):
    watch = InterruptWatch()
    with pytest.raises(KeyboardInterrupt):
        with watch:
            assert not watch.interrupted
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass
    assert watch.interrupted
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_watch_over_an_ignored_sigint_restores_it():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        watch = InterruptWatch()
        with pytest.raises(KeyboardInterrupt):
            with watch:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):
                    pass
        assert watch.interrupted
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_watch_leaves_another_handler_and_threads_alone(default_sigint):
    def custom(signum, frame):
        pass

    signal.signal(signal.SIGINT, custom)
    with InterruptWatch() as watch:
        assert signal.getsignal(signal.SIGINT) is custom
    assert not watch.interrupted
    signal.signal(signal.SIGINT, signal.default_int_handler)
    seen = []

    def in_thread():
        with InterruptWatch() as inner:
            seen.append(inner.previous)

    thread = threading.Thread(target=in_thread)
    thread.start()
    thread.join(5.0)
    assert seen == [None]


def test_a_runtime_error_after_ctrl_c_is_the_interrupt(default_sigint, tmp_path):
    with pytest.raises(KeyboardInterrupt) as caught:
        _Show(_interrupted_in_cpp, tmp_path).run()
    assert isinstance(caught.value.__cause__, RuntimeError)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_runtime_error_without_ctrl_c_stays_an_error(default_sigint, tmp_path):
    def broken():
        raise RuntimeError('something else broke')

    with pytest.raises(RuntimeError, match='something else broke'):
        _Show(broken, tmp_path).run()


def test_a_show_error_after_ctrl_c_is_not_rewritten(default_sigint, tmp_path):
    def refused():
        lost_interrupt()
        raise ShowError('the planner refused')

    with pytest.raises(ShowError, match='the planner refused'):
        _Show(refused, tmp_path).run()
