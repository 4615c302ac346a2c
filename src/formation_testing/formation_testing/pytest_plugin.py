"""pytest fixtures of the workspace: per-test rclpy context, bounded spinning, processes.

Loaded for every test from the repository's top-level ``conftest.py``. At start-up the run is
isolated (:func:`formation_testing.isolation.isolate`): discovery stays on localhost and the
run gets a ROS domain id no concurrent run uses.

Fixtures
--------
ros
    A :class:`~formation_testing.harness.RosHarness`: its own context and executor, closed at
    teardown (nodes destroyed, context shut down) even when the test fails.
processes
    A :class:`~formation_testing.processes.ProcessGroup`; every process it started is stopped
    at teardown.
udp_port
    A free UDP port on 127.0.0.1.

Backstop: a test that outlives its pytest-timeout by ``timeout_backstop`` seconds (ini option,
default 120) ends the run with status 1 after faulthandler prints every thread's stack; the
signal that pytest-timeout sends cannot reach a thread stuck inside C code.
"""

import faulthandler
import os

import pytest

from formation_testing.harness import RosHarness
from formation_testing.isolation import free_udp_port, isolate
from formation_testing.processes import ProcessGroup


def pytest_configure(config):
    """Claim a free ROS domain for this run (:func:`formation_testing.isolation.isolate`).

    Also keeps the terminal's stderr for the backstop of :func:`pytest_runtest_protocol`.

    Parameters
    ----------
    config : pytest.Config
        The run's configuration; the domain id and the stderr are kept in its stash.
    """
    domain = isolate()
    config.stash[_DOMAIN_KEY] = domain
    # the terminal's stderr, kept before output capturing takes fd 2 over
    config.stash[_STDERR_KEY] = os.fdopen(os.dup(2), 'w')


def pytest_unconfigure(config):
    """Close the terminal stderr kept by :func:`pytest_configure`.

    Parameters
    ----------
    config : pytest.Config
        The run's configuration.
    """
    stderr = config.stash.get(_STDERR_KEY, None)
    if stderr is not None:
        stderr.close()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """A backstop behind pytest-timeout: end the run when one test outlives it by far.

    pytest-timeout's signal method fails a test whose Python code overruns, but a thread stuck
    inside C code (a DDS call that never returns) never gets back to Python to see the signal,
    and then the run would hang until CI kills it. ``BACKSTOP`` seconds after the test's own
    timeout, faulthandler prints every thread's stack to the terminal and exits with status 1.
    ``BACKSTOP`` is the ini option ``timeout_backstop`` (default 120 s).

    Parameters
    ----------
    item : pytest.Item
        The test about to run.
    nextitem : pytest.Item or None
        The test after it (unused).
    """
    marker = item.get_closest_marker('timeout')
    if marker and marker.args:
        timeout = float(marker.args[0])
    else:
        timeout = _ini_float(item.config, 'timeout')
    if timeout > 0:
        backstop = _ini_float(item.config, 'timeout_backstop')
        faulthandler.dump_traceback_later(timeout + backstop, exit=True,
                                          file=item.config.stash[_STDERR_KEY])
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def pytest_addoption(parser):
    """Declare the ini option ``timeout_backstop`` (s, default 120).

    Parameters
    ----------
    parser : pytest.Parser
        pytest's option parser.
    """
    parser.addini('timeout_backstop', "s beyond a test's timeout before the run is ended "
                  "with every thread's stack printed (a hang inside C code)", default='120')


def _ini_float(config, name):
    try:
        return float(config.getini(name) or 0.0)
    except (ValueError, KeyError):
        return 0.0


def pytest_report_header(config):
    """The header line naming the run's ROS domain id and discovery range.

    Parameters
    ----------
    config : pytest.Config
        The run's configuration.
    """
    return f'ROS 2 isolation: ROS_DOMAIN_ID={config.stash[_DOMAIN_KEY]}, discovery LOCALHOST'


_DOMAIN_KEY = pytest.StashKey[int]()
_STDERR_KEY = pytest.StashKey[object]()


@pytest.fixture
def ros():
    """Fixture: a :class:`~formation_testing.harness.RosHarness` (its own rclpy context), closed
    after the test.
    """
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture
def processes():
    """Fixture: a :class:`~formation_testing.processes.ProcessGroup`; every process still running
    is stopped after the test.
    """
    group = ProcessGroup()
    try:
        yield group
    finally:
        group.stop_all()


@pytest.fixture
def udp_port():
    """Fixture: a UDP port on 127.0.0.1 that nothing is bound to when the test starts."""
    return free_udp_port()
