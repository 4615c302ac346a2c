"""Replay a recorded flight: republish a bag's messages with their original timing.

The CDR bytes go out as they were recorded (rclpy publishers take serialized bytes), on
publishers with the QoS stored in the bag for each topic (what its publishers offered; the
DESIGN.md contract for a known topic when the bag has none), so goals, plans and trajectories
are latched again and a controller or report started late still gets them.

With ``clock`` (Hz) the replay also publishes ``/clock`` (rosgraph_msgs/Clock) from the bag's
time, as ``ros2 bag play --clock`` does: nodes started with ``use_sim_time:=true`` then run on
the recorded flight's time, so a controller judges the replayed poses' stamps as fresh and
starts a replayed TrajectorySet at its recorded start stamp. Bag time at a wall-clock instant
is ``start + (wall - wall at the pass start) * rate``; it holds at the window start during the
``delay`` and jumps back at each loop.

Use :class:`Replayer` (``prepare`` then ``run`` in any thread, ``stop`` from another) or the
one-call :func:`replay`.
"""

from dataclasses import dataclass, field
import math
import threading
import time

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rclpy.time_source import CLOCK_TOPIC
from rosgraph_msgs.msg import Clock

from ground_station.bag import open_bag
from ground_station.recording import known_topic, QOS_PROFILES
from ground_station.rosio import message_class, to_rclpy


#: The QoS of the ``/clock`` publisher: what ``ros2 bag play`` offers (rclcpp ``ClockQoS``) and
#: what rclpy's time source asks for.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


def publisher_qos(info):
    """The QoS to republish topic ``info`` (a :class:`ground_station.bag.TopicInfo`) with."""
    if info.qos:
        return to_rclpy(info.qos[0])
    spec = known_topic(info.name)
    return to_rclpy(spec.profile if spec else QOS_PROFILES['reliable'])


@dataclass
class ReplayResult:
    """What a replay did: messages ``published`` (per topic in ``counts``), ``loops`` run,
    wall-clock ``elapsed`` seconds, ``clock_ticks`` published on ``/clock``, and whether it
    was ``stopped`` early."""

    published: int = 0
    clock_ticks: int = 0
    counts: dict = field(default_factory=dict)
    loops: int = 0
    elapsed: float = 0.0
    stopped: bool = False


class Replayer:
    """Republishes part of a bag through publishers of ``node``.

    Parameters
    ----------
    node : rclpy.node.Node
        Owns the publishers (one per replayed topic).
    bag : ground_station.bag.Bag
        An open bag.
    rate : float
        Speed factor: 2.0 plays twice as fast (default 1.0).
    topics : iterable of str, optional
        Topics to replay (all when omitted); an unknown one raises ``BagError``.
    loop : bool
        Start over at the end until stopped.
    start : float
        Seconds into the bag to start at (default 0). Latched topics first get their last
        message from before that point.
    duration : float, optional
        Seconds of the bag to play from ``start`` (default: to the end).
    clock : float, optional
        Publish ``/clock`` from the bag's time at this rate, Hz, for nodes run with
        ``use_sim_time`` (default: no clock). A bag that recorded ``/clock`` itself must then
        leave it out of ``topics``.
    """

    def __init__(self, node, bag, rate=1.0, topics=None, loop=False, start=0.0, duration=None,
                 clock=None):
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
            raise ValueError(f'rate must be a positive number, got {rate!r}')
        if not (math.isfinite(start) and start >= 0):
            raise ValueError(f'start must be zero or more seconds, got {start!r}')
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise ValueError(f'duration must be a positive number of seconds, got {duration!r}')
        if clock is not None and not (isinstance(clock, (int, float)) and math.isfinite(clock)
                                      and clock > 0):
            raise ValueError(f'clock must be a positive rate in Hz, got {clock!r}')
        self.node = node
        self.bag = bag
        self.rate = float(rate)
        self.loop = bool(loop)
        self.topics = bag.check_topics(topics) if topics is not None else sorted(bag.topics)
        if clock is not None and CLOCK_TOPIC in self.topics:
            raise ValueError(f'the bag recorded {CLOCK_TOPIC} itself: leave it out of the '
                             'replayed topics to publish the clock from the bag time')
        self.clock_period = None if clock is None else 1.0 / float(clock)
        self.clock_publisher = None
        self._next_tick = 0.0
        self.window_start = bag.start + int(round(start * 1e9))
        self.window_stop = None if duration is None else \
            self.window_start + int(round(duration * 1e9))
        self.stop_event = threading.Event()
        self.publishers = {}
        self._thread = None
        self.result = None

    def prepare(self):
        """Create the publishers (before :meth:`run`, so subscribers can match them)."""
        for name in self.topics:
            if name not in self.publishers:
                info = self.bag.topics[name]
                self.publishers[name] = self.node.create_publisher(
                    message_class(info.msgtype), name, publisher_qos(info))
        if self.clock_period is not None and self.clock_publisher is None:
            self.clock_publisher = self.node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        return self.publishers

    def bag_time(self, wall, wall0):
        """Bag time (ns) at ``wall`` (``time.monotonic()``) of a pass that began at ``wall0``."""
        elapsed = max(0.0, wall - wall0)
        now = self.window_start + int(round(elapsed * self.rate * 1e9))
        return now if self.window_stop is None else min(now, self.window_stop)

    def _tick(self, wall0, now, result):
        self.clock_publisher.publish(
            Clock(clock=Time(nanoseconds=self.bag_time(now, wall0)).to_msg()))
        result.clock_ticks += 1
        self._next_tick += self.clock_period
        if self._next_tick <= now:
            self._next_tick = now + self.clock_period

    def _sleep_until(self, due, wall0, result):
        """Wait for wall time ``due``, publishing the clock meanwhile; False once stopped."""
        while True:
            now = time.monotonic()
            if self.clock_publisher is not None and now >= self._next_tick:
                self._tick(wall0, now, result)
            if now >= due:
                return True
            wake = due if self.clock_publisher is None else min(due, self._next_tick)
            if self.stop_event.wait(max(0.0, wake - now)):
                return False

    def _latched_before_start(self):
        if self.window_start <= self.bag.start:
            return []
        latched = [n for n in self.topics
                   if self.publishers[n].qos_profile.durability
                   == DurabilityPolicy.TRANSIENT_LOCAL]
        last = {}
        if latched:
            for topic, timestamp, data in self.bag.messages(latched, stop=self.window_start):
                last[topic] = (topic, self.window_start, data)
        return sorted(last.values(), key=lambda row: row[0])

    def _messages(self):
        if not self.publishers:
            self.prepare()
        yield from self._latched_before_start()
        yield from self.bag.messages(self.topics, self.window_start, self.window_stop)

    def run(self, delay=0.0):
        """Publish until the end (or forever with ``loop``) or :meth:`stop`; blocks.

        Parameters
        ----------
        delay : float
            Seconds to wait before the first message, so that subscribers have matched the
            new publishers.

        Returns
        -------
        ReplayResult
        """
        self.prepare()
        result = ReplayResult(counts={name: 0 for name in self.topics})
        self.result = result
        began = time.monotonic()
        self._next_tick = began
        # the clock holds at the window start while subscribers match
        if delay > 0 and not self._sleep_until(began + delay, began + delay, result):
            result.stopped = True
            return result
        while not self.stop_event.is_set():
            wall0 = time.monotonic()
            for topic, timestamp, data in self._messages():
                due = wall0 + (timestamp - self.window_start) * 1e-9 / self.rate
                if not self._sleep_until(due, wall0, result):
                    break
                self.publishers[topic].publish(data)
                result.counts[topic] += 1
                result.published += 1
            else:
                result.loops += 1
                if self.loop:
                    continue
            break
        result.stopped = self.stop_event.is_set()
        result.elapsed = time.monotonic() - began
        return result

    def start(self, delay=0.0):
        """Run in a background thread; returns it."""
        self._thread = threading.Thread(target=self.run, args=(delay,), daemon=True,
                                        name='formation_replay')
        self._thread.start()
        return self._thread

    def stop(self, timeout=5.0):
        """Stop a running replay and wait for its thread."""
        self.stop_event.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def close(self):
        """Stop and destroy the publishers."""
        self.stop()
        for publisher in self.publishers.values():
            self.node.destroy_publisher(publisher)
        self.publishers.clear()
        if self.clock_publisher is not None:
            self.node.destroy_publisher(self.clock_publisher)
            self.clock_publisher = None


def replay(node, bag, delay=1.0, **options):
    """Replay ``bag`` (an open :class:`~ground_station.bag.Bag` or a path) through ``node``.

    Blocks until the end; ``options`` are those of :class:`Replayer` (rate, topics, loop,
    start, duration, clock). Returns a :class:`ReplayResult`.
    """
    owned = not hasattr(bag, 'messages')
    bag = open_bag(bag) if owned else bag
    try:
        replayer = Replayer(node, bag, **options)
        try:
            return replayer.run(delay=delay)
        finally:
            replayer.close()
    finally:
        if owned:
            bag.close()
