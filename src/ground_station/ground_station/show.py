"""The simulated formation show: every node as its own process, flown by service calls.

What ``formation show`` (and ``make demo``) runs:

1. starts the recorder, flight_sim, mavlink_bridge, the supervisor, the markers node (the
   live view for RViz2 / Foxglove), one rpt_controller per drone (or one team_controller:
   the config's ``controller: team``), spline_smoother, orca_planner and pattern_server,
   each through its run script's launch layer (:mod:`ground_station.launch`) with parameters
   from the team config and its ``network`` environment, logs in ``runs/<timestamp>/logs/``;
   ``skip`` leaves out nodes another host runs;
2. waits for every vehicle's MAVLink link and the supervisor's word that every drone is
   healthy, then takes the team off with the supervisor's ``/formation/takeoff`` (setpoint
   mode, arm and takeoff of every drone through the bridge);
3. switches the team through the sequence (``SwitchFormation`` calls), waiting for each
   switch to be flown;
4. lands the team (``/formation/land``) and disarms it, stops every process (the recorder
   last, so the bag is closed cleanly), and writes the report of the bag.

Ctrl-C at any point still stops every process it started.
"""

from dataclasses import dataclass, field
import datetime
import math
import os
from pathlib import Path
import signal
import threading
import time

from formation_core import topics
from formation_core.conversions import stamp_seconds
from formation_core.team import load_team

#: The show of ``make demo``: ``NAME[:key=value,...]`` with the keys of :data:`STEP_KEYS`
#: (angles in degrees, lengths in metres). The room is 7 m wide: the heart lies along it and
#: the rectangle is tilted 30 degrees (the paper's tilted rectangle), which is what lets six
#: drones keep 1.8 m (radius 0.75 m + 0.15 m safety margin, both sides) through the rotation.
SEQUENCE = ('circle', 'heart:scale=1.2,yaw=90', 'rectangle:scale=1.2,tilt=30', 'rotation',
            'figure_eight', 'circle')
#: Node processes that only show the team: the show goes on when one of them exits.
VIEWERS = ('markers',)
#: Keys of a show step: where and how big (x, y, z is the centre), and the dynamic patterns'
#: angle and duration.
STEP_KEYS = ('scale', 'tilt', 'yaw', 'x', 'y', 'z', 'angle', 'duration', 'arrival_time')


class ShowError(RuntimeError):
    """The show could not go on; the message says where it stopped."""


class PreflightError(ShowError):
    """``formation fly`` refused to take off: the one-line pre-flight summary."""


#: After the takeoff the show lets the hover settle this long before the first switch, s (a
#: test of the state does not do: at 50 drones some autopilot's estimate is always 0.15 m or
#: 0.2 m/s off in a steady hover).
HOVER_SETTLE = 3.0
#: The team must have been reported healthy this long before the show asks for its takeoff, s.
STEADY = 5.0


@dataclass
class StepResult:
    """One switch of the show.

    Attributes
    ----------
    pattern : str
        The step's pattern name.
    accepted : bool
        The switch was accepted.
    message : str
        pattern_server's answer.
    switch_id : int
        Id of the switch (0: refused before one was given).
    duration : float
        Planned length of the switch, s.
    min_separation : float
        Planned minimum horizontal separation, m.
    flown : bool
        The switch was flown to its end.
    held : str
        The team hold that stopped or cancelled it (``team hold N: reason``); empty when none
        did.
    """

    pattern: str
    accepted: bool
    message: str
    switch_id: int = 0
    duration: float = 0.0
    min_separation: float = math.nan
    flown: bool = False
    held: str = ''


def cutting_hold(holds, switch_id, ended):
    """The first team hold that cut switch ``switch_id`` short, or None.

    A hold covers every switch up to its ``switch_id``; one stamped before the switch's
    trajectories ended stopped them (or cancelled them, before their start). The show's own
    landing hold comes after the end.

    Parameters
    ----------
    holds : sequence of formation_msgs.msg.TeamHold
        The holds heard, in order.
    switch_id : int
        The switch.
    ended : float
        When its trajectories end (start + duration), s, on the holds' clock.
    """
    for hold in holds:
        if hold.switch_id >= switch_id and stamp_seconds(hold.header.stamp) < ended:
            return hold
    return None


@dataclass
class ShowResult:
    """What the show did.

    Attributes
    ----------
    run_dir : pathlib.Path
        The run's directory (``<runs_dir>/<timestamp>``).
    bag : pathlib.Path
        The recorded bag.
    steps : list of StepResult
        The switches, in order.
    report : str
        The report's text summary (empty when none was made).
    error : str
        Why the run stopped early; empty when it did not.
    refused : bool
        The pre-flight check refused the flight: nothing took off.
    """

    run_dir: Path
    bag: Path
    steps: list = field(default_factory=list)
    report: str = ''
    error: str = ''
    refused: bool = False   # the pre-flight check refused the flight: nothing took off


def _timestamp():
    return datetime.datetime.now().strftime('%Y%m%d-%H%M%S')


def _say(line):
    print(line, flush=True)   # progress shows as it happens, also through a pipe


class Show:
    """Run the simulated show for the team in ``config``.

    Parameters
    ----------
    config : str
        Team config YAML (needs ``home`` for every drone: the simulator starts them there).
    runs_dir : str
        Where ``<timestamp>/`` is created.
    altitude : float
        Takeoff height above home, m.
    sequence : sequence of str, optional
        Steps to switch through (default: the config's ``show.sequence``, else
        :data:`SEQUENCE`).
    say : callable
        Where progress lines go (default: printed and flushed).
    skip : sequence of str
        Nodes not to start (they run on another host, started there with their run scripts):
        node names of :meth:`nodes` (``rpt_controller`` is every drone's) or labels
        (``rpt_controller_drone_3``). The show still waits for them over DDS.

    :class:`Fly` is the same run on a real team: no simulator, a pre-flight check.
    settle : float
        Time to wait after a switch's trajectories end before the next step, s.
    """

    #: the prefix of the progress lines
    name = 'show'
    #: whether the run starts flight_sim for the team
    simulated = True
    #: the steps flown when neither the caller nor the config's ``show.sequence`` gives any
    default_sequence = SEQUENCE

    def __init__(self, config, runs_dir='runs', altitude=2.0, sequence=None, say=_say,
                 settle=1.0, skip=()):
        self.config = str(config)
        self.team = load_team(config)
        if self.team.real:
            raise ShowError(f'{config} is a real team (real: true): fly it with formation fly')
        missing = [d.name for d in self.team.drones if d.home is None]
        if missing:
            raise ShowError(f'{config}: drones[].home is needed for the simulator '
                            f'(missing for {", ".join(missing)})')
        self._init(runs_dir, altitude, sequence, say, settle, skip)

    def _init(self, runs_dir, altitude, sequence, say, settle, skip=()):
        self.run_dir = Path(runs_dir) / _timestamp()
        self.altitude = float(altitude)
        if sequence is None:   # the config's show.sequence, else the class default
            sequence = self.team.sequence or self.default_sequence
        self.sequence = list(sequence)
        for step in self.sequence:
            self.request(step)   # a typo fails here, before anything flies
        self.say = say
        self.settle = float(settle)
        self.processes = None
        self.ros = None
        self.viewers_gone = set()
        every = {name for pair in self.nodes() for name in (pair[0], self.label(*pair))}
        for given, where in ((skip, '--skip'), (self.team.show_skip, 'show.skip')):
            unknown = sorted(set(given) - every)
            if unknown:
                raise ShowError(f'{where}: {", ".join(unknown)} is not a node of this '
                                f'{self.name} (its nodes: '
                                f'{", ".join(self.label(*pair) for pair in self.nodes())})')
        self.skip = set(skip) | set(self.team.show_skip)

    # processes -------------------------------------------------------------------------
    @staticmethod
    def script(node):
        """``$FORMATION_ROOT/scripts/<node>``, the node's run script (it may be missing).

        Parameters
        ----------
        node : str
            Node name.
        """
        return Path(os.environ.get('FORMATION_ROOT', '.')) / 'scripts' / node

    def command(self, node, drone, parameters):
        """How to start ``node``: its run script (``scripts/<node>``), as an operator would.

        Without an executable run script (installed without the repository), the command
        the script would end in, from the same launch layer (:func:`ground_station.launch.
        prepare`); :meth:`start_processes` says which one each process got.

        Parameters
        ----------
        node : str
            Node name.
        drone : str or None
            Its drone, for a per-drone node.
        parameters : str
            Directory for the parameters file (launch layer only).
        """
        from ground_station.launch import prepare
        script = self.script(node)
        if not os.access(script, os.X_OK):
            return prepare(node, self.config, drone=drone,
                           output=str(self.bag) if node == 'recorder' else None,
                           parameters_dir=parameters)
        middle = [drone] if drone else [str(self.bag)] if node == 'recorder' else []
        return [str(script), self.config, *middle, '--params-dir', parameters]

    def nodes(self):
        """The (node, drone or None) pairs the run starts, in start order."""
        nodes = [('recorder', None)] + [('flight_sim', None)] * self.simulated
        nodes += [('mavlink_bridge', None), ('supervisor', None), ('markers', None)]
        if self.team.controller == 'team':
            nodes += [('team_controller', None)]
        else:
            nodes += [('rpt_controller', name) for name in self.team.names]
        nodes += [('spline_smoother', None), ('orca_planner', None), ('pattern_server', None)]
        return nodes

    @staticmethod
    def label(node, drone):
        """The process label of ``node``: ``<node>_<drone>`` for a per-drone node, else the
        node.

        Parameters
        ----------
        node : str
            Node name.
        drone : str or None
            Its drone.
        """
        return f'{node}_{drone}' if drone else node

    def start_processes(self):
        """Start every node of :meth:`nodes` not skipped, each logging to ``<run_dir>/logs``.

        The config's network section is applied to this process and its children first.
        """
        from formation_testing.processes import ProcessGroup
        from ground_station.launch import apply_network
        # the config's network section: this process's own ROS session and every child
        apply_network(self.team)
        if signal.getsignal(signal.SIGINT) == signal.SIG_IGN \
                and threading.current_thread() is threading.main_thread():
            # the nodes are stopped with SIGINT, and a child inherits an ignored SIGINT (a show
            # started in the background of a non-interactive shell): take it as Ctrl-C here,
            # so that the children start with the default action
            signal.signal(signal.SIGINT, signal.default_int_handler)
        self.run_dir.mkdir(parents=True, exist_ok=False)
        logs = self.run_dir / 'logs'
        logs.mkdir()
        parameters = str(self.run_dir / 'params')
        self.processes = ProcessGroup()
        self.bag = self.run_dir / 'flight'
        nodes = [(node, drone) for node, drone in self.nodes()
                 if node not in self.skip and self.label(node, drone) not in self.skip]
        configured = set(self.team.show_skip)
        left = [pair for pair in self.nodes() if pair not in nodes]
        by_config = [self.label(*pair) for pair in left
                     if pair[0] in configured or self.label(*pair) in configured]
        if by_config:
            self.say(f'{self.name}: not starting {", ".join(by_config)} (show.skip in the '
                     'config)')
        left = [self.label(*pair) for pair in left if self.label(*pair) not in by_config]
        if left:
            self.say(f'{self.name}: not starting {", ".join(left)} (--skip: started on '
                     'another host with their run scripts)')
        self.named = {}
        scripted = 0
        for node, drone in nodes:
            label = self.label(node, drone)
            command = self.command(node, drone, parameters)
            process = self.processes.start(command, log=logs / f'{label}.log')
            self.named[label] = process
            if command[0] == str(self.script(node)):
                scripted += 1
                how = command[0]
            else:
                how = (f'no executable {self.script(node)}: the launch layer directly, '
                       f'{command[0]}')
            self.say(f'{self.name}: started {label} (pid {process.pid}) with {how}')
        self.say(f'{self.name}: started {len(nodes)} node processes, {scripted} of them with '
                 f'their scripts/ run script (logs in {logs})')

    def check_processes(self):
        """Raise :class:`ShowError` when a node process has exited (a viewer's exit is only
        reported).
        """
        dead = [label for label, p in self.named.items() if p.poll() is not None]
        for label in [label for label in dead if label in VIEWERS]:
            # a view of the team only: its end must not end a flight (said once)
            dead.remove(label)
            if label not in self.viewers_gone:
                self.viewers_gone.add(label)
                self.say(f'{self.name}: warning: {label} exited (the flight goes on without '
                         f'it); see {self.run_dir / "logs" / (label + ".log")}')
        if dead:
            raise ShowError(f'node process(es) {", ".join(dead)} exited; see '
                            f'{self.run_dir / "logs"}')

    def stop_processes(self):
        """Stop every node process, the recorder last (its bag closes cleanly).

        A Ctrl-C while stopping does not cut it short: the process being stopped gets SIGINT
        again and the rest are still stopped; the interrupt is raised once all are gone.
        """
        if self.processes is None:
            return
        recorder = self.named.get('recorder')
        order = [(p, 10.0) for p in self.named.values() if p is not recorder]
        if recorder is not None:
            order.append((recorder, 20.0))
        interrupted = False
        for process, timeout in order + [(None, 5.0)]:
            while True:
                try:
                    if process is None:
                        self.processes.stop_all(timeout)
                    else:
                        self.processes.stop(process, timeout=timeout)
                    break
                except KeyboardInterrupt:
                    interrupted = True
                    self.say(f'{self.name}: still stopping the node processes')
        self.say(f'{self.name}: every node process stopped')
        if interrupted:
            raise KeyboardInterrupt

    def close_ros(self):
        """Close the show's ROS session; a failure is said, never raised (after Ctrl-C the
        context may be shut down already), so the processes are still stopped."""
        ros, self.ros = self.ros, None
        if ros is None:
            return
        try:
            ros.close()
        except Exception as error:   # whatever rclpy raises: the nodes are stopped next
            self.say(f'{self.name}: closing the ROS session failed: {error}')

    # ROS side --------------------------------------------------------------------------
    def connect(self):
        """Open the ROS session: subscriptions to every drone's vehicle state, ground truth,
        the trajectories, the team health and the team holds.
        """
        from formation_msgs.msg import TeamHealth, TeamHold, TrajectorySet, VehicleState
        from formation_testing.harness import RosHarness
        from nav_msgs.msg import Odometry
        from formation_core.ros import latched, LATCHED, sensor, TakenInTimer
        from rclpy.event_handler import SubscriptionEventCallbacks
        self.ros = RosHarness()
        self.states, self.truth = {}, {}
        # no QoS event handlers: one waitable less per subscription in every executor wake
        # (two per drone here), as the supervisor
        quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
        # the autopilot's own telemetry (10 Hz) is enough to see the takeoff height, and far
        # lighter than the simulator's 50 Hz ground truth; only its latest sample counts, so
        # the middleware keeps one per drone and the show takes it when it looks at the height
        # (never in the executor: 500 messages a second at 50 drones)
        latest = sensor(1)
        taken = TakenInTimer()
        self.odometry = {}
        for name in self.team.names:
            self.ros.helper.create_subscription(
                VehicleState, topics.mavlink_state(name),
                lambda m, d=name: self.states.__setitem__(d, m), 10, event_callbacks=quiet)
            self.odometry[name] = self.ros.helper.create_subscription(
                Odometry, topics.mavlink_odom(name),
                lambda m, d=name: self.truth.__setitem__(d, m), latest,
                event_callbacks=quiet, callback_group=taken)
        self.trajectories = self.ros.collect(TrajectorySet, topics.TRAJECTORIES, LATCHED)
        self.health = self.ros.collect(TeamHealth, topics.HEALTH, LATCHED)
        # every hold (a switch cut short is held, not flown): a deeper queue than latched
        # topics keep, so that two holds in a row are both seen
        self.holds = self.ros.collect(TeamHold, topics.TEAM_HOLD, latched(10))

    def wait(self, predicate, timeout, what):
        """Spin until ``predicate()`` holds, checking the node processes every second.

        :class:`ShowError` after ``timeout`` s, or when a node exits.

        Parameters
        ----------
        predicate : callable
            Called without arguments; True ends the wait.
        timeout : float
            Longest wait, s.
        what : str
            What is waited for, for the error message.
        """
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.ros.spin_until(predicate, timeout=min(1.0, deadline - time.monotonic())):
                return
            self.check_processes()
        raise ShowError(f'timed out after {timeout:.0f} s waiting for {what}')

    def call(self, srv_type, name, request, timeout):
        """Call a ROS service; :class:`ShowError` when it does not answer.

        Parameters
        ----------
        srv_type : type
            The service type.
        name : str
            The service name.
        request : object
            The request message.
        timeout : float
            Longest wait for the answer, s.
        """
        try:
            return self.ros.call(srv_type, name, request, timeout=timeout)
        except AssertionError as error:
            raise ShowError(str(error)) from None

    def _all(self, test):
        return all(name in self.states and test(self.states[name], name)
                   for name in self.team.names)

    def _latest_odometry(self, name):
        """Drone ``name``'s latest autopilot Odometry (taken now), or None before the first."""
        from formation_core.ros import take_all
        taken = take_all(self.odometry[name])
        if taken:
            self.truth[name] = taken[-1][0]
        return self.truth.get(name)

    def _height(self, name):
        odom = self._latest_odometry(name)
        return math.nan if odom is None else odom.pose.pose.position.z - self.ground[name]

    def _ground(self):
        """Each drone's ground height, m: its home (the simulator starts it there)."""
        return {drone.name: drone.home[2] for drone in self.team.drones}

    def before_takeoff(self):
        """Wait until the team may take off (the show: connected, the supervisor's health)."""
        self.wait(lambda: self._all(lambda s, _: s.connected), 90.0,
                  "every vehicle's MAVLink heartbeat")
        self.say(f'{self.name}: {len(self.team.names)} vehicles connected')
        self.wait(self.steadily_healthy(), 90.0,
                  f'the supervisor to report every drone healthy for {STEADY:g} s')

    def steadily_healthy(self):
        """A predicate: the supervisor's reports have said every drone is healthy for the last
        :data:`STEADY` s (a team whose start-up still starves its streams flickers between
        healthy and not, and a takeoff asked at a healthy instant is refused at the next)."""
        since = []

        def steady():
            if not (self.health and self.health[-1].healthy):
                since.clear()
                return False
            if not since:
                since.append(time.monotonic())
            return time.monotonic() - since[0] >= STEADY
        return steady

    def take_off(self):
        """Take the team off to ``altitude`` and wait until every drone hovers accepting
        setpoints.
        """
        from formation_msgs.msg import VehicleState
        from formation_msgs.srv import TeamTakeoff
        self.before_takeoff()
        self.ground = self._ground()
        response = self.call(TeamTakeoff, topics.TAKEOFF,
                             TeamTakeoff.Request(altitude=self.altitude, timeout=120.0), 180.0)
        if not response.success:
            raise ShowError(f'{topics.TAKEOFF} refused: {response.message}')
        self.wait(lambda: self._all(
            lambda s, n: s.landed_state == VehicleState.LANDED_STATE_IN_AIR
            and s.accepting_setpoints and abs(self._height(n) - self.altitude) < 0.25),
            120.0, f'every drone hovering at {self.altitude:.1f} m')
        self.say(f'{self.name}: team airborne at {self.altitude:.1f} m')
        # the first switch is planned from where the drones are when it is asked for: a
        # hover still settling from the autopilots' takeoff starts it off its plan
        settled = time.monotonic() + HOVER_SETTLE
        self.wait(lambda: time.monotonic() >= settled, HOVER_SETTLE + 10.0, 'the hover to settle')

    def request(self, step):
        """The SwitchFormation request of a show step ``NAME[:key=value,...]``.

        Parameters
        ----------
        step : str
            The step, e.g. ``'circle:scale=1.2'`` (angles in degrees, lengths in m).
        """
        from formation_msgs.srv import SwitchFormation
        from geometry_msgs.msg import Point
        from ground_station.commands.plan import parse_pattern
        pattern, values = parse_pattern(step, STEP_KEYS)
        request = SwitchFormation.Request(
            pattern=pattern, scale=values.get('scale', 0.0),
            yaw=math.radians(values.get('yaw', 0.0)), tilt=math.radians(values.get('tilt', 0.0)),
            angle=math.radians(values.get('angle', 0.0)), duration=values.get('duration', 0.0),
            arrival_time=values.get('arrival_time', 0.0))
        if any(axis in values for axis in 'xyz'):
            center = self.team.room.center
            request.center = Point(**{axis: values.get(axis, float(c))
                                      for axis, c in zip('xyz', center)})
        return request

    def switch(self, step):
        """Ask for the switch of ``step`` and wait until it is flown; returns its
        :class:`StepResult`.

        Parameters
        ----------
        step : str
            The step, ``NAME[:key=value,...]``.
        """
        from formation_msgs.srv import SwitchFormation
        pattern = step.partition(':')[0]
        request = self.request(step)
        response = self.call(SwitchFormation, topics.SWITCH, request, 180.0)
        step = StepResult(pattern, response.accepted, response.message, response.switch_id,
                          response.duration, response.min_separation)
        if not response.accepted:
            self.say(f'{self.name}: switch to {pattern} REFUSED: {response.message}')
            return step
        self.say(f'{self.name}: switch {step.switch_id} to {pattern}: {step.duration:.1f} s, '
                 f'planned minimum separation {step.min_separation:.2f} m')
        self.wait(lambda: any(t.switch_id == step.switch_id for t in self.trajectories), 30.0,
                  f'the trajectories of switch {step.switch_id}')
        flown = next(t for t in self.trajectories if t.switch_id == step.switch_id)
        end = stamp_seconds(flown.header.stamp) + flown.duration + self.settle
        clock = self.ros.helper.get_clock()
        self.wait(lambda: clock.now().nanoseconds * 1e-9 >= end,
                  flown.duration + self.settle + 60.0, f'switch {step.switch_id} to be flown')
        hold = cutting_hold(self.holds, step.switch_id,
                            stamp_seconds(flown.header.stamp) + flown.duration)
        if hold is not None:
            step.held = f'team hold {hold.hold_id}: {hold.reason}'
            self.say(f'{self.name}: switch {step.switch_id} to {pattern} HELD: {step.held}')
            return step
        step.flown = True
        return step

    def land(self):
        """Land the team, wait until every drone is on the ground, then disarm each."""
        from formation_msgs.msg import VehicleState
        from formation_msgs.srv import TeamCommand
        from std_srvs.srv import SetBool
        response = self.call(TeamCommand, topics.LAND, TeamCommand.Request(reason='show over'),
                             60.0)
        if not response.success:
            raise ShowError(f'{topics.LAND} refused: {response.message}')
        self.wait(lambda: self._all(
            lambda s, _: s.landed_state == VehicleState.LANDED_STATE_ON_GROUND), 120.0,
            'every drone on the ground')
        for name in self.team.names:
            self.call(SetBool, topics.arm_service(name), SetBool.Request(data=False), 30.0)
        self.say(f'{self.name}: team landed and disarmed')

    # the whole show ----------------------------------------------------------------------
    def fly_show(self, result):
        """Start the nodes, take off, switch through ``sequence`` and land, noting each step
        and a :class:`ShowError` in ``result``; the nodes are stopped whatever happens.

        Parameters
        ----------
        result : ShowResult
            Filled in place.
        """
        try:
            self.start_processes()
            self.connect()
            self.take_off()
            for pattern in self.sequence:
                result.steps.append(self.switch(pattern))
            self.land()
        except ShowError as error:
            result.error = str(error)
            result.refused = isinstance(error, PreflightError)
            self.say(f'{self.name}: {"REFUSED" if result.refused else "STOPPED"}: {error}')
        finally:
            try:
                self.close_ros()
            finally:   # whatever happened above (Ctrl-C included), no node outlives the show
                self.stop_processes()

    def run(self):
        """Run the show: start the nodes, take off, switch through ``sequence``, land, report.

        Returns the :class:`ShowResult`; a :class:`ShowError` on the way ends the run early
        (in ``error``). The nodes are stopped whatever happens; the report is written
        unless the pre-flight check refused the flight.
        """
        from ground_station.report import make_report
        from formation_core.ros import InterruptWatch
        result = ShowResult(self.run_dir, self.run_dir / 'flight')
        watch = InterruptWatch()
        with watch:
            try:
                self.fly_show(result)
            except RuntimeError as error:
                if not watch.interrupted or isinstance(error, ShowError):
                    raise
                # Ctrl-C inside rclpy's C++ code (a take, a wait) can surface as its
                # RuntimeError ("Unable to convert call argument ...") instead of
                # KeyboardInterrupt
                raise KeyboardInterrupt from error
        if result.refused:
            return result   # nothing flew: no report
        link = self.run_dir / 'flight.mcap'
        if (self.run_dir / 'flight' / 'flight.mcap').exists() and not link.exists():
            os.symlink(Path('flight') / 'flight.mcap', link)
        # the flown separation is checked against the vehicle itself, not the planning radius
        _, _, files = make_report(result.bag, self.run_dir / 'report',
                                  radius=self.team.vehicle.radius,
                                  half_height=self.team.vehicle.half_height,
                                  limits=self.team.limits)
        result.report = (self.run_dir / 'report' / 'summary.txt').read_text()
        self.say(f'{self.name}: report in {self.run_dir / "report"} ({len(files)} files)')
        return result


class Fly(Show):
    """Fly the team of real vehicles in ``config`` (``real: true``): what ``formation fly`` runs.

    The show's run without the simulator: the ground-station nodes start from the config (the
    bridge with its URLs, sysids, origin and each drone's position source and UWB topic),
    and before the team takeoff the pre-flight check (:mod:`ground_station.preflight`) must
    pass for every drone within ``preflight_timeout``; else nothing is armed and the run
    ends with :class:`PreflightError`, one line naming each drone and its reason.

    Parameters
    ----------
    config, runs_dir, altitude, sequence, say, settle, skip
        As for :class:`Show` (homes are optional: ``altitude`` is above where each
        autopilot reads its height before takeoff).
    min_battery : float
        Lowest charge to take off with, percent.
    min_voltage : float
        Lowest pack voltage, V (0: not checked; an unknown charge is then refused).
    preflight_timeout : float
        How long the check may wait for every drone to pass (links coming up, the autopilots'
        prearm checks), s, from the bridge's first vehicle state (waited for up to 60 s).
    """

    name = 'fly'
    simulated = False
    default_sequence = ('circle',)

    def __init__(self, config, runs_dir='runs', altitude=1.5, sequence=None, say=_say,
                 settle=1.0, min_battery=None, min_voltage=0.0, preflight_timeout=30.0,
                 skip=()):
        from ground_station import preflight
        self.config = str(config)
        self.team = load_team(config)
        if not self.team.real:
            raise ShowError(f'{config} is not a real team (no real: true): fly the simulation '
                            'with formation show')
        self.min_battery = preflight.MIN_BATTERY if min_battery is None else float(min_battery)
        self.min_voltage = float(min_voltage)
        if not 0.0 <= self.min_battery <= 100.0:
            raise ShowError(f'--min-battery must be in [0, 100] %, got {self.min_battery:g}')
        if not (math.isfinite(self.min_voltage) and self.min_voltage >= 0.0):
            raise ShowError(f'--min-voltage must be >= 0 V, got {self.min_voltage:g}')
        self.preflight_timeout = float(preflight_timeout)
        if not (math.isfinite(self.preflight_timeout) and self.preflight_timeout > 0.0):
            raise ShowError(f'--preflight-timeout must be > 0 s, got {preflight_timeout}')
        self._init(runs_dir, altitude, sequence, say, settle, skip)

    def connect(self):
        """The show's ROS session, plus each drone's UWB pose and the arrival times of its
        vehicle states (for the pre-flight check).
        """
        from formation_msgs.msg import VehicleState
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import qos_profile_sensor_data
        super().connect()
        self.seen, self.poses = {}, {}   # name -> monotonic time of the last state / pose
        for drone in self.team.drones:
            name = drone.name
            self.ros.helper.create_subscription(
                PoseStamped, drone.uwb_topic,
                lambda m, d=name: self.poses.__setitem__(
                    d, ((m.pose.position.x, m.pose.position.y, m.pose.position.z),
                        time.monotonic())),
                qos_profile_sensor_data)
        for name in self.team.names:   # when each state arrived (the show keeps the message)
            self.ros.helper.create_subscription(
                VehicleState, topics.mavlink_state(name),
                lambda m, d=name: self.seen.__setitem__(d, time.monotonic()), 10)

    def _ground(self):
        """Each drone's ground height, m: where its autopilot reads it before takeoff (a real
        vehicle's local frame need not put its home where the config does)."""
        latest = {name: self._latest_odometry(name) for name in self.team.names}
        missing = [name for name, odom in latest.items() if odom is None]
        if missing:
            raise ShowError(f'no position from the autopilot of {", ".join(missing)} '
                            f'({topics.mavlink_odom(missing[0])}) to take off from')
        return {name: odom.pose.pose.position.z for name, odom in latest.items()}

    def problems(self):
        """The pre-flight problems of the team now (empty: it may take off)."""
        from ground_station.preflight import check_team
        now = time.monotonic()
        return check_team(
            self.team.names, self.states, {d: p for d, (p, _) in self.poses.items()},
            self.team.room, self.min_battery, self.min_voltage,
            state_ages={d: now - t for d, t in self.seen.items()},
            position_ages={d: now - t for d, (_, t) in self.poses.items()})

    def before_takeoff(self):
        """The pre-flight check, then the supervisor's health (it gates the takeoff too)."""
        from ground_station.preflight import summary
        # the timeout counts from the bridge's first vehicle state: node start-up is not the
        # vehicles' time to get ready
        self.wait(lambda: bool(self.states), 60.0, "mavlink_bridge's first vehicle state")
        deadline = time.monotonic() + self.preflight_timeout
        problems, said = self.problems(), None
        while problems and time.monotonic() < deadline:
            waiting = '; '.join(str(p) for p in problems)
            if waiting != said:   # what it waits for, each time that changes
                self.say(f'fly: pre-flight: waiting for {waiting}')
                said = waiting
            self.ros.spin_until(lambda: False, timeout=min(0.5, deadline - time.monotonic()))
            self.check_processes()
            problems = self.problems()
        if problems:
            raise PreflightError(summary(problems))
        self.say(f'fly: pre-flight check passed for {len(self.team.names)} drones '
                 f'(connected, ready, in the room, battery >= {self.min_battery:g} %)')
        self.wait(self.steadily_healthy(), 60.0,
                  f'the supervisor to report every drone healthy for {STEADY:g} s')
