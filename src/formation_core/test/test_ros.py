"""formation_core.ros: exit statuses of run_node, descriptors and QoS profiles."""

import errno
import math
import os
import signal

import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.exceptions import InvalidParameterValueException, InvalidTopicNameException

from formation_core import ros


@pytest.mark.parametrize('error, status', [
    (ValueError('v_h must be > 0'), ros.EXIT_BAD_PARAMETER),
    (InvalidParameterValueException('k_s', -1.0, 'out of range'), ros.EXIT_BAD_PARAMETER),
    (InvalidTopicNameException('/a b', 'contains a space', 2), ros.EXIT_BAD_PARAMETER),
    (OSError(errno.EADDRINUSE, 'address in use'), ros.EXIT_START_FAILED),
    (RuntimeError('no such bag directory'), ros.EXIT_START_FAILED),
])
def test_exit_status_is_2_for_a_bad_parameter_and_1_otherwise(error, status):
    assert ros.exit_status(error) == status


def test_the_two_statuses_differ_from_success_and_each_other():
    assert len({0, ros.EXIT_START_FAILED, ros.EXIT_BAD_PARAMETER}) == 3
    assert ros.EXIT_BAD_PARAMETER == 2


def _raising(error):
    def make_node():
        raise error
    return make_node


@pytest.mark.parametrize('error, errors, status, line', [
    (ValueError('dt must be > 0'), ros.BAD_PARAMETER_ERRORS, 2, 'node_x: bad: dt must be > 0'),
    (OSError(errno.EADDRINUSE, 'in use'), (OSError,), 1, 'node_x: bad: [Errno 98] in use'),
])
def test_run_node_prints_one_line_and_returns_the_status(error, errors, status, line, capsys):
    assert ros.run_node('node_x', _raising(error), [], prefix='bad: ', errors=errors) == status
    assert capsys.readouterr().err.splitlines() == [line]


def test_an_error_run_node_does_not_expect_is_not_swallowed():
    try:
        with pytest.raises(KeyError):
            ros.run_node('node_x', _raising(KeyError('x')), [])
    finally:
        rclpy.try_shutdown()


def _spin_raising(interrupt):
    """A ``spin`` for run_node: SIGINT to this process inside the spin when ``interrupt`` (the
    KeyboardInterrupt swallowed, as pybind11 does inside rclpy's C++ code), then rclpy's
    RuntimeError. (formation_testing.interrupts.lost_interrupt does the same; formation_core
    does not depend on formation_testing, which depends on it.)"""
    def spin(executor):
        if interrupt:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):
                    pass
            except KeyboardInterrupt:
                pass
        raise RuntimeError("Unable to convert call argument '0' to Python object")
    return spin


def test_a_runtime_error_after_ctrl_c_ends_the_node_as_interrupted():
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        status = ros.run_node('node_x', lambda: rclpy.create_node('node_x'), [],
                              spin=_spin_raising(True))
        assert status == 0
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with pytest.raises(RuntimeError, match='Unable to convert'):   # no Ctrl-C: an error
            ros.run_node('node_x', lambda: rclpy.create_node('node_x'), [],
                         spin=_spin_raising(False))
    finally:
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize('kwargs', [{'low': 0.0}, {'high': 1.0}])
def test_a_range_needs_both_ends(kwargs):
    with pytest.raises(ValueError, match='both ends'):
        ros.descriptor('x', **kwargs)


def test_descriptor_ranges():
    fp = ros.descriptor('speed (m/s)', low=0.0, high=ros.FINITE)
    assert fp.floating_point_range[0].from_value == 0.0
    assert fp.floating_point_range[0].to_value == ros.FINITE and not fp.integer_range
    count = ros.descriptor('count', low=1, high=10, integer=True, read_only=True)
    assert count.integer_range[0].from_value == 1 and count.integer_range[0].to_value == 10
    assert count.read_only and not count.floating_point_range


@pytest.mark.parametrize('low, high, text', [
    (ros.POSITIVE_LOW, ros.FINITE, '> 0'), (0.0, ros.FINITE, '>= 0'), (1, 14, 'in [1, 14]'),
    (ros.POSITIVE_LOW, 90.0, 'in (0, 90]'), (1.0, ros.FINITE, '>= 1'),
])
def test_range_text(low, high, text):
    assert ros.range_text(low, high) == text


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    made = rclpy.create_node('declare_test', context=context)
    try:
        yield made
    finally:
        made.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('value', [0.0, -1.0, -0.0, math.inf, math.nan])
def test_a_positive_parameter_refuses_zero_negative_and_non_finite(node, value):
    ros.declare(node, 'rate', 50.0, 'rate, Hz', range=ros.POSITIVE)
    result = node.set_parameters([Parameter('rate', value=value)])[0]
    assert not result.successful
    assert node.get_parameter('rate').value == 50.0


@pytest.mark.parametrize('value', [ros.POSITIVE_LOW, 1e-12, 1e300])
def test_a_positive_parameter_takes_any_positive_finite_value(node, value):
    ros.declare(node, 'rate', 50.0, 'rate, Hz', range=ros.POSITIVE)
    assert node.set_parameters([Parameter('rate', value=value)])[0].successful


def test_declare_puts_the_range_in_the_description_and_keeps_read_only(node):
    ros.declare(node, 'cells', 4, 'battery cells', range=(1, 14), read_only=True)
    ros.declare(node, 'gain', 1.0, 'gain', range=ros.NON_NEGATIVE)
    cells, gain = node.describe_parameters(['cells', 'gain'])
    assert cells.description == 'battery cells; in [1, 14]' and cells.read_only
    assert cells.integer_range[0].to_value == 14
    assert gain.description == 'gain; >= 0' and not gain.read_only


def test_a_refused_override_reads_as_its_range():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        made = rclpy.create_node('declare_test', context=context,
                                 parameter_overrides=[Parameter('dt', value=-0.25)])
        with pytest.raises(InvalidParameterValueException) as raised:
            ros.declare(made, 'dt', 0.25, 'step, s', range=ros.POSITIVE)
        assert ros.one_line(raised.value) == 'dt must be > 0, got -0.25'
        assert ros.exit_status(raised.value) == ros.EXIT_BAD_PARAMETER
        made.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_receipt_seconds_take_the_middleware_stamp_unless_none_or_sim_time(node):
    assert ros.receipt_seconds(1_500_000_000, 2.0) == 1.5
    assert ros.receipt_seconds(3_000_000_000, 2.0) == 2.0     # never after the take
    assert ros.receipt_seconds(0, 2.0) == 2.0                 # no stamp
    assert ros.receipt_seconds(1_500_000_000, 2.0, sim_time=True) == 2.0
    assert not ros.sim_time_active(node.get_clock())
    node.set_parameters([Parameter('use_sim_time', value=True)])
    assert ros.sim_time_active(node.get_clock())
