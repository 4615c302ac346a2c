"""The rclpy side shared by every node: named QoS profiles, parameter declaration, ``main()``.

The only module of ``formation_core`` that imports rclpy; the nodes import it, the algorithm
modules never do.

Named QoS profiles (one definition each):

- :data:`LATCHED`: reliable, transient-local, depth 1 (goals, plans, trajectories, health,
  holds: a late joiner gets the latest);
- :data:`STATUS`: reliable, volatile, depth 10 (``PlanStatus``, the supervisor's inputs);
- :data:`STATE`: reliable, volatile, depth 1 (``VehicleState``, tracking state);
- :data:`SENSOR`: rclpy's ``qos_profile_sensor_data`` (poses, setpoints, odometry).

:func:`run_node` is the one ``main()`` (after ros2/demos): init, construct, spin until Ctrl-C
or shutdown (``KeyboardInterrupt`` and ``ExternalShutdownException`` end it quietly), then
``destroy_node()`` and ``rclpy.try_shutdown()``.

Exit status, the same for every node:

- 0: stopped normally (Ctrl-C, SIGTERM, shutdown);
- 1 (:data:`EXIT_START_FAILED`): could not start for another reason than a parameter (a UDP
  port in use, a file that cannot be written), or ended on an error while running;
- 2 (:data:`EXIT_BAD_PARAMETER`): a bad parameter (an override out of its range or of the
  wrong type, inconsistent parameters, a bad team config or name), like a command line
  refused by ``argparse``.

Either start-up error is one line on stderr, ``<executable>: <reason>``.
"""

import contextlib
import math
import re
import signal
import sys
import threading

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile, \
    ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions


def latched(depth=1):
    """Reliable, transient-local, keep-last ``depth``: the QoS of latched topics."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reliable(depth):
    """Reliable, volatile, keep-last ``depth``."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def sensor(depth):
    """``SENSOR`` (best effort, volatile) keeping the last ``depth`` messages.

    For a subscription whose messages are taken in a timer (:func:`take_all`): the reader's
    depth is local, so a deeper queue matches the same publishers and holds what arrives
    between two takes (50 at 50 Hz: one second).
    """
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


#: Latched topics (goals, nominal plan, trajectories, health, team hold).
LATCHED = latched(1)
#: Status streams (``PlanStatus``; the supervisor's tracking and vehicle-state inputs).
STATUS = reliable(10)
#: The latest state only (``VehicleState``, ``TrackingStatus`` publishers).
STATE = reliable(1)
#: Poses, setpoints, odometry.
SENSOR = qos_profile_sensor_data

#: The upper end of a "finite, >= low" range (rclpy's ranges are closed, so inf is refused).
FINITE = sys.float_info.max
#: The smallest positive double: ``[POSITIVE_LOW, FINITE]`` holds exactly the finite doubles
#: > 0, so "> 0" is a closed rclpy range (rclpy's relative tolerance at the ends is no help
#: to 0: ``isclose(0, POSITIVE_LOW)`` is false).
POSITIVE_LOW = math.ulp(0.0)
#: Ranges for :func:`declare`: finite and > 0, finite and >= 0.
POSITIVE = (POSITIVE_LOW, FINITE)
NON_NEGATIVE = (0.0, FINITE)
#: The upper end of an integer range with no upper end (an int64 parameter's largest value).
INT_MAX = 2 ** 63 - 1

#: Exit status of a node that could not start for another reason than a parameter (a port in
#: use, an unwritable file) or that ended on an error while running.
EXIT_START_FAILED = 1
#: Exit status of a node started with a bad parameter (range, type, consistency, names).
EXIT_BAD_PARAMETER = 2

#: The errors that mean "a bad parameter": exit status :data:`EXIT_BAD_PARAMETER`.
BAD_PARAMETER_ERRORS = (ValueError, ParameterException, NameValidationException)

_START_ERRORS = (ValueError, ParameterException)


def exit_status(error):
    """The exit status of a node whose start failed with ``error``.

    Parameters
    ----------
    error : BaseException
        The error raised while the node was being constructed.

    Returns
    -------
    int
        :data:`EXIT_BAD_PARAMETER` (2) for one of :data:`BAD_PARAMETER_ERRORS`, otherwise
        :data:`EXIT_START_FAILED` (1).
    """
    return EXIT_BAD_PARAMETER if isinstance(error, BAD_PARAMETER_ERRORS) else EXIT_START_FAILED


def descriptor(description='', *, low=None, high=None, step=0, read_only=False, integer=False,
               dynamic_typing=False):
    """A ``ParameterDescriptor`` with its range (rclpy checks it on declare and on set).

    Parameters
    ----------
    description : str
        What the parameter means, with its unit.
    low, high : float or int, optional
        The closed range; both or neither.
    step : float or int, optional
        Range step (0: any value in the range).
    read_only : bool, optional
        Refuse every set after the declaration.
    integer : bool, optional
        An ``IntegerRange`` instead of a ``FloatingPointRange``.
    dynamic_typing : bool, optional
        Allow a value of another type than the default's.

    Returns
    -------
    rcl_interfaces.msg.ParameterDescriptor
    """
    result = ParameterDescriptor(description=description, read_only=read_only,
                                 dynamic_typing=dynamic_typing)
    if (low is None) != (high is None):
        raise ValueError('a parameter range needs both ends')
    if low is not None:
        if integer:
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                 step=int(step))]
        else:
            result.floating_point_range = [FloatingPointRange(
                from_value=float(low), to_value=float(high), step=float(step))]
    return result


def range_text(low, high):
    """A closed range as an operator reads it: ``'> 0'``, ``'>= 0'``, ``'in [1, 14]'``.

    Parameters
    ----------
    low, high : float or int
        The ends of the range (:data:`POSITIVE_LOW` reads as "> 0", :data:`FINITE` as no
        upper end).

    Returns
    -------
    str
    """
    low_text = '> 0' if low == POSITIVE_LOW else f'>= {low:g}'
    if high >= min(FINITE, INT_MAX):
        return low_text
    if low == POSITIVE_LOW:
        return f'in (0, {high:g}]'
    return f'in [{low:g}, {high:g}]'


def declare(node, name, default, description='', *, range=None, read_only=False, step=0):
    """Declare parameter ``name`` of ``node`` with its descriptor: description, range, access.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the parameter.
    name : str
        The parameter's name.
    default : bool, int, float, str, list or rclpy.Parameter.Type
        The default value; its type is the parameter's type.
    description : str, optional
        What it means, with its unit; the range's text is appended (``'...; > 0'``).
    range : tuple, optional
        ``(low, high)``, closed (e.g. :data:`POSITIVE`, :data:`NON_NEGATIVE`); rclpy refuses
        a value outside it at the declaration (an override) and on every set.
    read_only : bool, optional
        Refuse every set after the declaration.
    step : int or float, optional
        Range step (0: any value in the range).

    Returns
    -------
    rclpy.parameter.Parameter
        The declared parameter.
    """
    integer = isinstance(default, int) and not isinstance(default, bool)
    if range is not None:
        text = range_text(*range)
        description = f'{description}; {text}' if description else text
        low, high = range
        if integer and high >= FINITE:
            high = INT_MAX
        result = descriptor(description, low=low, high=high, step=step, read_only=read_only,
                            integer=integer)
    else:
        result = descriptor(description, read_only=read_only)
    return node.declare_parameter(name, default, result)


_RANGE_REASON = re.compile(
    r'Parameter (?P<name>\S+) out of range\.? Min: (?P<low>\S+), Max: (?P<high>\S+), '
    r'value: (?P<value>[^\s:]+)')
_STEP_REASON = re.compile(
    r'The parameter value for (?P<name>\S+) is not (?:close enough to )?a valid step\. '
    r'Min: (?P<low>[^\s,]+), max: \S+ value: (?P<value>[^\s,]+), step: (?P<step>[^\s:]+)')


def one_line(error):
    """``error`` as one line (white space folded); rclpy's range refusal read as its range.

    Parameters
    ----------
    error : BaseException or str
        The error (or message).

    Returns
    -------
    str
        E.g. ``'dt must be > 0, got -0.25'`` for rclpy's "Parameter dt out of range Min:
        4.9e-324, Max: 1.79e+308, value: -0.25".
    """
    text = ' '.join(str(error).split())
    found = _STEP_REASON.search(text)
    if found is not None:
        return (f'{found["name"]} must be {found["low"]} plus a multiple of {found["step"]}, '
                f'got {found["value"]}')
    found = _RANGE_REASON.search(text)
    if found is None:
        return text
    low, high = float(found['low']), float(found['high'].rstrip(','))
    return f'{found["name"]} must be {range_text(low, high)}, got {found["value"]}'


def spin_node(node, executor, *, rclpy_signals=False, spin=None, finish=None, name=None,
              errors=()):
    """Spin ``node`` until Ctrl-C or shutdown, then destroy it and shut down.

    Parameters
    ----------
    node : rclpy.node.Node
        The node (added to ``executor`` here; other nodes may be added before).
    executor : rclpy.executors.Executor
        The executor to spin.
    rclpy_signals : bool, optional
        rclpy's signal handlers are installed (SIGINT shuts the context down): spin with
        ``executor.spin()``. Otherwise SIGINT raises ``KeyboardInterrupt`` and the loop waits
        at most 0.1 s per turn so that it is seen even while nothing arrives.
    spin : callable, optional
        ``spin(executor)`` instead of the loop (e.g. one that stops on a signal flag).
    finish : callable, optional
        ``finish(node)`` after the spin, before ``destroy_node`` (e.g. leave the vehicles).
    name : str, optional
        The executable's name, for the line of an error in ``errors``.
    errors : tuple of exception types, optional
        Errors raised while spinning that end the node with one line on stderr and exit
        status 1 (default none: a traceback).

    Returns
    -------
    int
        0, or 1 after one of ``errors``.
    """
    status = 0
    executor.add_node(node)
    # Ctrl-C inside rclpy's C++ code (a take, a wait) can come out as its RuntimeError
    # ("Unable to convert call argument ...") rather than KeyboardInterrupt: noted here, it
    # is the interrupt. (With rclpy's own handlers, SIGINT shuts the context down instead.)
    watch = InterruptWatch()
    try:
        with contextlib.nullcontext() if rclpy_signals else watch:
            if spin is not None:
                spin(executor)
            elif rclpy_signals:
                executor.spin()
            else:
                while rclpy.ok():
                    executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        # SIGINT shuts the context down while a callback still publishes: that is the
        # shutdown, not an error (anything else is)
        if rclpy.ok():
            raise
    except errors as error:
        print(f'{name}: {one_line(error)}', file=sys.stderr, flush=True)
        status = EXIT_START_FAILED
    except RuntimeError:
        if not watch.interrupted:
            raise
    finally:
        for spun in executor.get_nodes():
            executor.remove_node(spun)
        if finish is not None:
            finish(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return status


class InterruptWatch:
    """A context that notes every SIGINT (``interrupted``) and still raises
    ``KeyboardInterrupt`` for it, as Python's own handler does.

    Installed only in the main thread and only over Python's default handler or an ignored
    SIGINT (a show started in the background of a non-interactive shell: Ctrl-C is taken
    here, and the children, started with the default action, still stop on SIGINT);
    elsewhere it notes nothing. The previous handler is restored on exit.
    """

    def __init__(self):
        self.interrupted = False
        self.previous = None

    def on_sigint(self, signum, frame):
        """Note the interrupt, then raise ``KeyboardInterrupt``.

        Parameters
        ----------
        signum : int
            The signal, SIGINT.
        frame : frame or None
            The interrupted frame.
        """
        self.interrupted = True
        signal.default_int_handler(signum, frame)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread() \
                and signal.getsignal(signal.SIGINT) in (signal.default_int_handler,
                                                        signal.SIG_IGN):
            self.previous = signal.signal(signal.SIGINT, self.on_sigint)
        return self

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
            self.previous = None
        return False


def run_node(name, make_node, args=None, *, prefix='', errors=_START_ERRORS,
             rclpy_signals=False, make_executor=None, spin=None, finish=None, spin_errors=()):
    """The ``main()`` of a node: init, construct, spin, clean up; the exit status.

    Parameters
    ----------
    name : str
        The executable's name, the first word of its error line (``name: prefix message``).
    make_node : callable
        ``make_node()`` builds the node (after ``rclpy.init``).
    args : list of str, optional
        Command-line arguments for ``rclpy.init`` (default ``sys.argv``).
    prefix : str, optional
        Put before the error message, e.g. ``'bad parameter: '``.
    errors : tuple of exception types, optional
        Start-up errors: one line on stderr and the exit status of :func:`exit_status` (2 for a
        bad parameter, 1 otherwise). Default ``ValueError`` and rclpy's
        ``ParameterException`` (a bad override or range).
    rclpy_signals : bool, optional
        Keep rclpy's signal handlers (SIGINT shuts the context down) instead of
        ``KeyboardInterrupt`` (:func:`spin_node`).
    make_executor : callable, optional
        ``make_executor(node)`` returns the executor (default a ``SingleThreadedExecutor``).
    spin, finish : callable, optional
        Passed to :func:`spin_node`.
    spin_errors : tuple of exception types, optional
        Errors while spinning that end the node with one line and exit status 1.

    Returns
    -------
    int
        0 after a normal stop (Ctrl-C, shutdown), 2 when a parameter was bad, 1 when the node
        could not start for another reason or ended on one of ``spin_errors``.
    """
    options = SignalHandlerOptions.ALL if rclpy_signals else SignalHandlerOptions.NO
    rclpy.init(args=args, signal_handler_options=options)
    try:
        node = make_node()
    except errors as error:
        print(f'{name}: {prefix}{one_line(error)}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return exit_status(error)
    except (KeyboardInterrupt, ExternalShutdownException):
        rclpy.try_shutdown()
        return 0
    executor = SingleThreadedExecutor() if make_executor is None else make_executor(node)
    return spin_node(node, executor, rclpy_signals=rclpy_signals, spin=spin, finish=finish,
                     name=name, errors=spin_errors)


def take_all(subscription, *, raw=None):
    """Every message queued on ``subscription``, oldest first, with its receipt time.

    Uses ``Subscription.handle.take_message(msg_type, raw)``, what rclpy's own executor calls
    to take a message (rclpy 7.1, Jazzy); the subscription is usually in a
    :class:`TakenInTimer` group.

    Parameters
    ----------
    subscription : rclpy.subscription.Subscription
        The subscription to drain.
    raw : bool, optional
        Take the serialized CDR bytes instead of a message object (default: as the
        subscription was made, ``create_subscription(..., raw=...)``).

    Returns
    -------
    list of (message, int)
        Each message (or its bytes) and the time the middleware received it, ns of the system
        clock (``received_timestamp``: when the sample arrived, however late it is taken).
    """
    taken = []
    handle, msg_type = subscription.handle, subscription.msg_type
    raw = subscription.raw if raw is None else raw
    with handle:
        message = handle.take_message(msg_type, raw)
        while message is not None:
            taken.append((message[0], message[1]['received_timestamp']))
            message = handle.take_message(msg_type, raw)
    return taken


def sim_time_active(clock):
    """Whether ``clock`` (a node's ``get_clock()``) runs on simulated time (``use_sim_time``).

    Asked once per take of many messages, not per message: it is a call into rcl (5 % of
    the supervisor's time at 50 drones when it was asked for each of 4 850 messages a second).
    """
    return bool(getattr(clock, 'ros_time_is_active', False))


def receipt_seconds(received_ns, now, sim_time=False):
    """A message's receipt time in the node clock's seconds, from :func:`take_all`'s stamp.

    Parameters
    ----------
    received_ns : int
        The middleware's receipt stamp, ns of the system clock (0 when it has none).
    now : float
        The take time in the node clock's seconds.
    sim_time : bool, optional
        The node runs on simulated time (:func:`sim_time_active` of its clock).

    Returns
    -------
    float
        The receipt stamp in s, at most ``now``; ``now`` itself when there is no stamp or the
        node runs on simulated time (``use_sim_time``: the stamp is on another clock).
    """
    if not received_ns or sim_time:
        return now
    return min(received_ns * 1e-9, now)


class TakenInTimer(CallbackGroup):
    """A callback group the executor never waits on nor runs: its subscriptions' messages are
    taken by their owner (``subscription.handle.take_message``), e.g. in a timer.

    (rclpy's executors build their wait set from the entities whose group ``can_execute``.
    The EventsExecutor does not look at groups: it calls the subscription's callback, so the
    callback must still do the right thing with a message.)
    """

    def can_execute(self, entity):
        return False

    def beginning_execution(self, entity):
        return False

    def ending_execution(self, entity):
        pass
