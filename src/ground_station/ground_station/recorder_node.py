"""The flight recorder: every topic of the show into one rosbag2 bag (MCAP or sqlite3).

Subscribes with ``raw=True`` and writes the CDR bytes as they came, stamped with their
receive time (the middleware's reception timestamp); each subscription asks for the QoS its
publishers offer (the DESIGN.md contracts: goals, plans and trajectories transient-local, so a
recorder started late still gets the current plan).

The subscriptions belong to a second node, ``<name>_reader``, that no executor spins: a timer
drains them every ``drain_period`` s (:func:`formation_core.ros.take_all`, serialized, with
the middleware's reception time), and writes what each holds with one
:meth:`ground_station.recording.BagWriter.write_many`. One wake-up per period instead of one
executor pass per message (an executor rebuilds its wait set over every subscription, 600 of
them at 100 drones, for each message); rclpy's EventsExecutor, ``executor:=events``, measured
worse: it falls seconds behind at 100 drones. Every take of an empty subscription costs about
as much as a message taken, so the drain runs at 10 Hz (bench/recorder_throughput.py). Every
``flush_period`` seconds the bag is pushed to disk, so a killed recorder loses at most that
much; a clean stop (SIGINT, SIGTERM) finishes the bag with its summary and ``metadata.yaml``.
Before ``rclpy.init`` the process gives its Fast DDS participant a deep shared-memory port
(:func:`deep_shm_profile`): the default one overflows, losing samples, whenever the DDS
thread is kept from running for 30 ms at 100 drones.

Parameters
----------
output : str
    Bag directory to create; empty: ``flight_<YYYYmmdd_HHMMSS>`` in the working directory.
storage : str
    ``mcap`` (default) or ``sqlite3``.
drones : string array
    Team whose per-drone topics are recorded (default drone_0 .. drone_5).
default_topics : bool
    Record the default set (:func:`ground_station.recording.default_topics`); default true.
topics : string array
    Extra ``TOPIC:TYPE[:QOS]`` entries (unset by default); QOS is latched, sensor, status,
    state, reliable, best_effort or auto (default: adopt what the publishers offer once one
    appears). On the command line: ``-p "topics:=['/chatter:std_msgs/String']"``.
flush_period : float
    Seconds between flushes (default 1.0; may be changed while recording).
queue_depth : int
    Subscription queue depth (default 100).
executor : str
    ``drain`` (default: the drain timer above) or ``events`` (rclpy's experimental
    EventsExecutor spins the reader node, one callback per message, stamped with the
    callback's time: its callbacks get no message info). For comparison in the bench.
drain_period : float
    Seconds between drains (default 0.1, at most 1). It adds nothing to the recorded times
    (the middleware's reception times), only to when a message is written (the period and
    the drain's own time, logged at close); shorter costs more CPU in polls of empty
    subscriptions. It must stay well below ``queue_depth`` periods of the fastest topic.
"""

from array import array
import atexit
from datetime import datetime
from functools import partial
import gc
import os
import signal
import sys
import tempfile
import time

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidHandle, NameValidationException, ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from formation_core import ros, validate
from ground_station.bag import formation_typestore
from ground_station.recording import BagWriter, DEFAULT_DRONES, default_topics, merge_topics, \
    parse_topic_entry, STORAGES
from ground_station.rosio import adapted, message_class, to_rclpy

RCLError = _rclpy.RCLError

#: Seconds between drains of the subscriptions: a 50 Hz topic gives 5 samples, a 10 Hz one 1,
#: for each take that finds its queue empty (the one that ends a subscription's drain).
DRAIN_PERIOD = 0.1
#: Samples the recorder's shared-memory port holds for its DDS thread (Fast DDS: 512).
SHM_PORT_QUEUE = 8192
#: What :func:`deep_shm_profile` gives Fast DDS: its default transports (shared memory, UDPv4)
#: with a deeper shared-memory port.
_FASTDDS_PROFILE = f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>recorder_shm</transport_id>
      <type>SHM</type>
      <port_queue_capacity>{SHM_PORT_QUEUE}</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>recorder_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="recorder" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>recorder_shm</transport_id>
        <transport_id>recorder_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""
#: Set, any of these means the user chose the middleware's settings: no profile is added.
_USER_DDS_SETTINGS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                      'FASTDDS_BUILTIN_TRANSPORTS')
#: How messages are taken: ``drain`` (a timer takes everything waiting, see the module
#: docstring) or ``events`` (rclpy's EventsExecutor calls back once per message).
EXECUTORS = ('drain', 'events')


def _check(name, value):
    """The reason ``value`` is not acceptable for parameter ``name``, or ``None``.

    Choices, names and topic entries (the numbers' ranges are in their descriptors).
    """
    if name == 'storage' and value not in STORAGES:
        return f'storage must be one of {", ".join(STORAGES)}, got {value!r}'
    if name == 'executor' and value not in EXECUTORS:
        return f'executor must be one of {", ".join(EXECUTORS)}, got {value!r}'
    if name == 'drones' and value:
        try:
            validate.drone_names('drones', value)     # the team config's rule
        except ValueError as error:
            return str(error)
    if name == 'topics':
        for entry in value or []:
            try:
                parse_topic_entry(entry)
            except ValueError as error:
                return str(error)
    return None


class RecorderNode(Node):

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.add_post_set_parameters_callback(self.on_parameters_set)
        fixed = ParameterDescriptor(read_only=True)
        self.declare_parameter('output', '', fixed)
        self.declare_parameter('storage', 'mcap', fixed)
        self.declare_parameter('drones', list(DEFAULT_DRONES), fixed)
        self.declare_parameter('default_topics', True, fixed)
        self.declare_parameter('topics', Parameter.Type.STRING_ARRAY, fixed)
        ros.declare(self, 'flush_period', 1.0, 'how often the bag is flushed, s',
                    range=ros.POSITIVE)
        ros.declare(self, 'queue_depth', 100, 'subscription depth per topic',
                    range=(1, ros.INT_MAX), read_only=True)
        self.declare_parameter('executor', 'drain', fixed)
        ros.declare(self, 'drain_period', DRAIN_PERIOD, 'period of the drain timer, s',
                    range=(ros.POSITIVE_LOW, 1.0), read_only=True)
        self.executor_kind = self.get_parameter('executor').value

        specs = default_topics(self.get_parameter('drones').value or []) \
            if self.get_parameter('default_topics').value else []
        extra = self.get_parameter_or('topics', Parameter('topics', value=[])).value
        specs += [parse_topic_entry(e) for e in extra]
        self.specs = merge_topics(specs)
        if not self.specs:
            raise ValueError('nothing to record: no drones, default_topics false and no topics')
        self.classes = {spec.name: message_class(spec.msgtype) for spec in self.specs}
        self.depth = self.get_parameter('queue_depth').value

        output = self.get_parameter('output').value or \
            datetime.now().strftime('flight_%Y%m%d_%H%M%S')
        self.bag = BagWriter(output, formation_typestore(), self.get_parameter('storage').value)
        self.reader = Node(f'{self.get_name()}_reader', context=self.context,
                           start_parameter_services=False)
        self.subscriptions_by_topic = {}
        self.pending = []
        for spec in self.specs:
            if spec.profile is None:
                self.pending.append(spec)
            else:
                self.subscribe(spec.name, spec.msgtype, spec.profile)
        self.drain_timer = None
        #: how long each drain took, s (logged at close: the write delay's share)
        self.drain_seconds = array('d')
        if self.executor_kind == 'drain':
            self.drain_timer = self.create_timer(self.get_parameter('drain_period').value,
                                                 self.drain)
        self.flush_timer = self.create_timer(self.get_parameter('flush_period').value,
                                             self.on_flush)
        self.get_logger().info(
            f'recording {len(self.specs)} topics to {self.bag.path} '
            f'({self.bag.storage}), flushing every {self.flush_timer.timer_period_ns * 1e-9:g} s')

    # parameters ------------------------------------------------------------------------
    def on_set_parameters(self, parameters):
        """Validate a change (applied by :meth:`on_parameters_set`)."""
        for parameter in parameters:
            reason = _check(parameter.name, parameter.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def on_parameters_set(self, parameters):
        """Post-set: a new ``flush_period`` re-times the flush timer."""
        for parameter in parameters:
            if parameter.name == 'flush_period' and hasattr(self, 'flush_timer'):
                self.destroy_timer(self.flush_timer)
                self.flush_timer = self.create_timer(parameter.value, self.on_flush)

    # recording -------------------------------------------------------------------------
    def subscribe(self, name, msgtype, qos):
        self.bag.add_topic(name, msgtype, qos)
        self.subscriptions_by_topic[name] = self.reader.create_subscription(
            self.classes[name], name, partial(self.on_message, name),
            to_rclpy(qos, depth=max(self.depth, qos.depth)), raw=True)

    def on_message(self, name, data):
        # only when an executor spins the reader node (executor:=events, whose callbacks get
        # no message info: stamped with the time of the callback); the drain timer otherwise
        # takes everything, stamped with the middleware's reception time
        if self.bag.is_open:
            self.bag.write(name, time.time_ns(), data)

    def drain(self):
        """Write every message waiting on the subscriptions."""
        if not self.bag.is_open:
            return
        began = time.perf_counter()
        write = self.bag.write_many
        for name, subscription in self.subscriptions_by_topic.items():
            write(name, ros.take_all(subscription, raw=True))
        self.drain_seconds.append(time.perf_counter() - began)

    def drain_summary(self):
        """The drains' line for the log: period, p95 and longest drain, ms (or ``''``)."""
        if self.drain_timer is None or not self.drain_seconds:
            return ''
        times = sorted(self.drain_seconds)
        p95 = times[min(len(times) - 1, int(0.95 * len(times)))]
        return (f'; drained every {self.drain_timer.timer_period_ns * 1e-6:g} ms: '
                f'p95 {p95 * 1e3:.1f} ms, max {times[-1] * 1e3:.1f} ms ({len(times)} drains)')

    def adopt_pending(self):
        """Subscribe to ``auto`` topics whose first publisher has appeared."""
        for spec in list(self.pending):
            endpoints = self.get_publishers_info_by_topic(spec.name)
            if not endpoints:
                continue
            types = {e.topic_type for e in endpoints}
            if types != {spec.msgtype}:
                self.get_logger().error(
                    f'not recording {spec.name}: its publishers send {", ".join(sorted(types))}, '
                    f'not {spec.msgtype}')
                self.pending.remove(spec)
                continue
            self.pending.remove(spec)
            self.subscribe(spec.name, spec.msgtype, adapted(endpoints))

    def on_flush(self):
        self.adopt_pending()
        self.drain()
        self.bag.flush()

    @property
    def counts(self):
        """Messages written per topic."""
        return dict(self.bag.counts)

    def close_bag(self):
        """Finish the bag (idempotent)."""
        if self.bag.is_open:
            try:
                self.drain()  # what arrived since the last drain
            except (InvalidHandle, RCLError):
                pass  # stopped by a signal: the context is gone, so are those messages
            self.bag.close()
            line = (f'closed {self.bag.path}: {self.bag.message_count} messages on '
                    f'{sum(1 for n in self.bag.counts.values() if n)} of {len(self.specs)} topics'
                    f'{self.drain_summary()}')
            if self.context.ok():
                self.get_logger().info(line)
            else:  # stopped by a signal: rosout is gone, say it on stderr
                print(f'[recorder] {line}', file=sys.stderr, flush=True)

    def destroy_node(self):
        if hasattr(self, 'bag'):
            self.close_bag()
        if hasattr(self, 'reader'):
            self.reader.destroy_node()
        return super().destroy_node()


def spin_until_stopped(executor, deadline=None):
    """Spin ``executor`` until SIGINT or SIGTERM (or the ``time.monotonic()`` deadline).

    The signals only set a flag: a KeyboardInterrupt raised in the middle of a bag write would
    leave a half-written record for the close to finish. The previous handlers are restored.
    """
    stop = []

    def request_stop(signum, frame):
        stop.append(signum)

    previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not stop and executor.context.ok() and \
                (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.1)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return bool(stop)


def deep_shm_profile(environ=None):
    """Give this process's Fast DDS participant a shared-memory port of :data:`SHM_PORT_QUEUE`
    samples, before ``rclpy.init``; returns the profile file written, or ``None``.

    Publishers on this machine hand their samples to the recorder's port (Fast DDS's shared
    memory transport, 512 samples by default); when the recorder's DDS thread does not run
    for a while (two cores shared with a show), the port overflows and best-effort samples are
    lost: at 100 drones (17 000 samples/s) 512 last 30 ms. The profile is Fast DDS's default
    transports (shared memory and UDPv4) with the deeper port, written to a temporary file
    named by ``FASTRTPS_DEFAULT_PROFILES_FILE``; Fast DDS reads it when the first node makes
    the participant, and :func:`main` removes it then (or at exit). Nothing is changed when
    another middleware is chosen or the user set Fast DDS's profile files or transports
    (:data:`_USER_DDS_SETTINGS`); one of those set empty is removed, so that an empty value
    asks for Fast DDS's own defaults.
    """
    environ = os.environ if environ is None else environ
    if any(name in environ for name in _USER_DDS_SETTINGS):
        for name in _USER_DDS_SETTINGS:
            if name in environ and not environ[name]:
                del environ[name]
        return None
    if environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    descriptor, path = tempfile.mkstemp(prefix='recorder_fastdds_', suffix='.xml')
    with os.fdopen(descriptor, 'w', encoding='utf-8') as stream:
        stream.write(_FASTDDS_PROFILE)
    atexit.register(_remove, path)
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
    return path


def _remove(path):
    try:
        os.unlink(path)
    except OSError:
        pass


def _executor(node):
    # what the start made (typestore, 600 subscriptions) stays: the collector need not walk it
    # again at each of the drains' collections (a few % of the recorder at 100 drones)
    gc.freeze()
    if node.executor_kind == 'events':
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
        executor.add_node(node.reader)
        return executor
    return SingleThreadedExecutor()


def main(args=None):
    profile = deep_shm_profile()

    def make_executor(node):
        if profile:  # the participant is made: Fast DDS has read its profile
            _remove(profile)
        return _executor(node)

    # rclpy's own signal handlers would raise KeyboardInterrupt anywhere, even in a bag write
    return ros.run_node('recorder', RecorderNode, args, prefix='error: ',
                        errors=(ValueError, OSError, ParameterException, NameValidationException),
                        make_executor=make_executor, spin=spin_until_stopped)


if __name__ == '__main__':
    raise SystemExit(main())
