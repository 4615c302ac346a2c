"""Fault injection: a process of the running system dies (SIGKILL) while the team is flying.

Three simulated drones fly from the run scripts (every node its own process, as an operator
runs them: the recorder, flight_sim, mavlink_bridge, the supervisor, three rpt_controllers,
spline_smoother, orca_planner, pattern_server) and take off with ``formation takeoff``. One
airborne team serves every case, in turn (each case starts from a healthy hovering team and
leaves one):

- one controller killed mid-rotation: the team holds, status names the drone, switches are
  refused, the controller restarted by its run script holds where its drone is;
- the planner killed while a switch is being planned (frozen with SIGSTOP before the switch
  is asked for, SIGKILLed once its goals are out): nothing flies meanwhile; the planner
  restarted by its run script plans the waiting switch, which is flown from where the team is;
- the smoother killed the same way (frozen before the switch, SIGKILLed once the planner's
  nominal plan is out): nothing flies; the restarted smoother smooths the latched nominal
  plan, which is flown;
- the recorder killed mid-rotation: the flight goes on untouched (no hold); the bag it left is
  readable; a new recorder records the next switch;
- the bridge killed mid-rotation: the supervisor holds the team and status says "link lost";
  the bridge restarted by its run script resumes, the controllers start from where each drone
  is;
- last, on a second team whose controllers are one ``team_controller`` process (team config
  ``controller: team``): that process killed mid-rotation, so every drone loses its
  controller at once: the bridge brakes each one, the team holds naming all three, and the
  restarted team controller holds where the drones are and flies the next switch.

Each case judges the stamp-aligned ground truth of the simulator (the test's own
subscriptions, resampled on one 50 Hz grid with ``report.grid_positions``) over the whole
case: no pair below the safety distance (the cylinder rule with the vehicle's own radius), no
drone near the floor, no drone more than 0.3 m outside the room margin (its radius from the
walls); and after the restart a new switch flies normally (every drone reaches its goal). The
time from the kill to the hold and to the whole team at rest is printed (``-s``) and recorded
in the ground_station README.
"""

import math
import os
from pathlib import Path
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
import yaml

from formation_core import topics
from formation_core.conversions import points_array, stamp_seconds
from formation_core.model import Room
from formation_core.separation import conflict_mask
from formation_msgs.msg import (FormationGoals, NominalPlan, TeamHealth, TeamHold,
                                TrajectorySet)
from formation_testing.harness import latched_qos
from formation_testing.isolation import free_udp_ports
from formation_testing.processes import ProcessGroup
from ground_station.flight import DroneFlight, Flight, Series
from ground_station.report import grid_positions
from nav_msgs.msg import Odometry

NAMES = ['drone_0', 'drone_1', 'drone_2']
HOMES = [[1.25, 6.0, 0.0], [3.5, 6.0, 0.0], [5.75, 6.0, 0.0]]
#: the planners keep 2 (RADIUS + MARGIN) = 2.0 m; the rule judged is 2 RADIUS = 1.5 m. The
#: margin is above the show's 0.15 m: with four test runs sharing 2 cores the hover noise of
#: two neighbours reached +-0.15 m each (one 1.49 m pair while hovering at a planned 1.80 m)
RADIUS, MARGIN, HALF_HEIGHT = 0.75, 0.25, 1.0
ALTITUDE = 2.0
#: how far outside the room margin (radius from the walls) a drone may get, m
ROOM_SLACK = 0.3
#: lowest height a flying drone may reach, m (it hovers at 2 m; the floor is 0)
FLOOR_CLEARANCE = 0.5
GOAL_TOLERANCE = 0.35
#: the rotation every case interrupts: short, so each case stays short
ROTATION = ['rotation', '--angle', '120']
ROOT = Path(os.environ.get('FORMATION_ROOT', '.'))


class GroundTruth:
    """The simulator's ground truth, heard all the time by a thread of its own."""

    def __init__(self, names):
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('fault_ground_truth', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.samples = {name: [] for name in names}
        self.holds, self.health, self.goals, self.trajectories = [], [], [], []
        self.nominal = []
        for name in names:
            self.node.create_subscription(Odometry, topics.ground_truth(name),
                                          lambda m, d=name: self._truth(d, m),
                                          qos_profile_sensor_data)
        for msg_type, topic, store in ((TeamHold, topics.TEAM_HOLD, self.holds),
                                       (TeamHealth, topics.HEALTH, self.health),
                                       (FormationGoals, topics.GOALS, self.goals),
                                       (NominalPlan, topics.NOMINAL, self.nominal),
                                       (TrajectorySet, topics.TRAJECTORIES, self.trajectories)):
            self.node.create_subscription(msg_type, topic,
                                          lambda m, s=store: self._keep(s, m), latched_qos())
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _truth(self, name, msg):
        p = msg.pose.pose.position
        with self.lock:
            self.samples[name].append((stamp_seconds(msg.header.stamp), p.x, p.y, p.z))

    def _keep(self, store, msg):
        with self.lock:
            store.append((time.time(), msg))

    def _spin(self):
        while self.running and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def latest(self, store):
        with self.lock:
            return store[-1][1] if store else None

    def since(self, store, t):
        with self.lock:
            return [m for received, m in store if received >= t]

    def flight(self, start, end=math.inf):
        """Ground truth between two wall-clock times as the report's Flight."""
        drones = {}
        with self.lock:
            for name, rows in self.samples.items():
                rows = [r for r in rows if start <= r[0] <= end]
                drones[name] = DroneFlight(name, 'ground truth', Series.build(
                    [r[0] for r in rows], [r[1:] for r in rows], 3))
        return Flight('', 0, 0.0, True, [], {}, drones=drones)

    def positions(self):
        with self.lock:
            return np.array([self.samples[n][-1][1:] for n in NAMES])

    def speeds(self, window=0.2):
        """Each drone's ground speed over the last ``window`` s, m/s."""
        speeds = []
        with self.lock:
            for name in NAMES:
                rows = self.samples[name]
                last = rows[-1]
                first = next((r for r in reversed(rows) if r[0] <= last[0] - window), rows[0])
                dt = max(last[0] - first[0], 1e-3)
                speeds.append(math.dist(last[1:], first[1:]) / dt)
        return np.array(speeds)

    def close(self):
        self.running = False
        self.thread.join(timeout=5.0)
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=self.context)


class FaultTeam:
    """The node processes of the team, started and restarted through their run scripts."""

    def __init__(self, directory, controller='per_drone'):
        self.directory = Path(directory)
        self.controller = controller
        self.logs = self.directory / 'logs'
        self.logs.mkdir(parents=True)
        self.params = str(self.directory / 'params')
        ports = free_udp_ports(len(NAMES))
        self.config = self.directory / 'team.yaml'
        self.config.write_text(yaml.safe_dump({
            'drones': [{'name': n, 'mavlink_url': f'udpout:127.0.0.1:{p}', 'home': h}
                       for n, p, h in zip(NAMES, ports, HOMES)],
            'vehicle': {'radius': RADIUS, 'half_height': HALF_HEIGHT, 'safety_margin': MARGIN},
            'controller': controller,
            # link_timeout 1 s and controller_timeout 0.5 s, not 0.5 and 0.3: under the load
            # of four test runs on 2 cores the bridge's 10 Hz telemetry paused past 0.5 s for
            # all drones at once, and a controller's 50 Hz status past 0.3 s: false (safe)
            # team holds that cut the very switch a case wanted to see flown
            # fs_gcs_timeout 20 s, not 10: a bridge restarted under that load can take longer
            # than 10 s to reconnect, and the GCS failsafe then lands the team (by design)
            'parameters': {'rpt_controller': {'pose_timeout': 0.5},   # (the team controller's too)
                           'supervisor': {'link_timeout': 1.0, 'controller_timeout': 0.5},
                           'mavlink_bridge': {'fs_gcs_timeout': 20.0}},
        }))
        self.group = ProcessGroup()
        self.processes = {}
        self.bags = 0
        self.truth = GroundTruth(NAMES)

    def command(self, label):
        node, _, drone = label.partition(':')
        script = str(ROOT / 'scripts' / node)
        if node == 'rpt_controller':
            return [script, str(self.config), drone, '--params-dir', self.params]
        if node == 'recorder':
            self.bags += 1
            self.bag = self.directory / f'flight_{self.bags}'
            return [script, str(self.config), str(self.bag), '--params-dir', self.params]
        return [script, str(self.config), '--params-dir', self.params]

    def start(self, label):
        log = self.logs / f'{label.replace(":", "_")}.log'
        self.processes[label] = self.group.start(self.command(label), log=log)
        return self.processes[label]

    def kill(self, label):
        """SIGKILL the process (its whole process group: the run script execs the node)."""
        process = self.processes[label]
        killed = time.time()
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=10.0)
        return killed

    def dead(self):
        return [label for label, p in self.processes.items() if p.poll() is not None]

    def formation(self, *args, timeout=120.0):
        """Run ``formation ARGS`` (a real process); return (code, out, err)."""
        result = subprocess.run(['formation', *args], capture_output=True, text=True,
                                timeout=timeout)
        return result.returncode, result.stdout, result.stderr

    def healthy(self):
        health = self.truth.latest(self.truth.health)
        return health is not None and health.healthy \
            and time.time() - stamp_seconds(health.header.stamp) < 1.0

    def wait(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            dead = self.dead()
            assert not dead or dead == getattr(self, 'killed', []), \
                f'{dead} exited; logs in {self.logs}'
            time.sleep(0.05)
        raise AssertionError(f'timed out after {timeout:.0f} s waiting for {what} (logs in '
                             f'{self.logs})')

    def close(self):
        try:
            self.formation('land', '--timeout', '20', timeout=60.0)
        except subprocess.TimeoutExpired:
            pass
        for label in list(self.processes):
            if label != 'recorder':
                self.group.stop(self.processes[label], timeout=10.0)
        self.group.stop_all(timeout=20.0)
        self.truth.close()


@pytest.fixture(scope='module')
def team(request, tmp_path_factory):
    """The airborne team; ``controller`` (indirect parameter) ``per_drone`` or ``team``.

    Module scope with a parameter: pytest stops one team before it starts the other.
    """
    controller = getattr(request, 'param', 'per_drone')
    team = FaultTeam(tmp_path_factory.mktemp('faults'), controller)
    controllers = [f'rpt_controller:{n}' for n in NAMES] if controller == 'per_drone' \
        else ['team_controller']
    try:
        for label in ['recorder', 'flight_sim', 'mavlink_bridge', 'supervisor', *controllers,
                      'spline_smoother', 'orca_planner', 'pattern_server']:
            team.start(label)
        team.wait(team.healthy, 120.0, 'the supervisor to report every drone healthy')
        code, out, err = team.formation('takeoff', '--height', str(ALTITUDE), '--timeout', '120')
        assert code == 0, out + err
        assert 'takeoff to 2 m' in out and '3 of 3 drones hovering' in out, out
        code, out, err = team.formation('switch', 'circle')
        assert code == 0, out + err
        fly_to_the_end(team)
        yield team
    finally:
        team.close()


@pytest.fixture(autouse=True)
def revive(request, team):
    """After each case, no node is left dead or frozen for the next one: a case that failed
    half-way (a loaded machine's false hold, say) would fail every case after it."""
    yield
    if request.node.name.startswith('test_sigint'):
        return
    for process in team.processes.values():
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGCONT)
    for label in team.dead():
        team.start(label)
    team.killed = []


def latest_switch(team):
    return team.truth.latest(team.truth.trajectories)


def fly_to_the_end(team, switch_id=None, settle=1.0):
    """Wait until the newest trajectory set (or ``switch_id``'s) has been flown."""
    team.wait(lambda: latest_switch(team) is not None and (
        switch_id is None or latest_switch(team).switch_id >= switch_id), 60.0,
        f'the trajectories of switch {switch_id}')
    flown = latest_switch(team)
    end = stamp_seconds(flown.header.stamp) + flown.duration + settle
    team.wait(lambda: time.time() >= end, flown.duration + 60.0, 'the end of the switch')
    return flown


def start_switch(team, *args):
    """``formation switch ARGS`` in the background; returns (process, its switch id)."""
    before = latest_switch(team).switch_id if latest_switch(team) else 0
    process = subprocess.Popen(['formation', 'switch', *args, '--timeout', '90'],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return process, before + 1


def mid_switch(team, switch_id, fraction=0.4):
    """Wait until switch ``switch_id`` is ``fraction`` of the way through its flight."""
    team.wait(lambda: latest_switch(team) is not None
              and latest_switch(team).switch_id == switch_id, 60.0,
              f'the trajectories of switch {switch_id}')
    flown = latest_switch(team)
    at = stamp_seconds(flown.header.stamp) + fraction * flown.duration
    team.wait(lambda: time.time() >= at, flown.duration + 30.0, f'{fraction:.0%} of the switch')
    return flown


def kill_mid_switch(team, label, switch=ROTATION, fraction=0.4):
    """Ask for ``switch``, SIGKILL ``label`` once ``fraction`` of it is flown.

    Returns (the ``formation switch`` process, its switch id, its TrajectorySet, kill time).
    """
    process, switch_id = start_switch(team, *switch)
    flying = mid_switch(team, switch_id, fraction)
    team.killed = [label]
    return process, switch_id, flying, team.kill(label)


def judge(team, start, what):
    """The safety rules of the issue over the ground truth since ``start``."""
    grid, positions = grid_positions(team.truth.flight(start), NAMES)
    assert len(grid) > 50, f'{what}: too little ground truth ({len(grid)} samples)'
    conflict, i, j = conflict_mask(positions, RADIUS, HALF_HEIGHT)
    if conflict.any():
        k, pair = np.argwhere(conflict)[0]
        a, b = NAMES[i[pair]], NAMES[j[pair]]
        gap = np.hypot(*(positions[k, i[pair], :2] - positions[k, j[pair], :2]))
        raise AssertionError(f'{what}: {a} and {b} {gap:.2f} m apart horizontally at '
                             f'{grid[k] - start:.1f} s (safety distance {2 * RADIUS:.2f} m)')
    lowest = positions[:, :, 2].min()
    assert lowest > FLOOR_CLEARANCE, f'{what}: a drone came down to {lowest:.2f} m'
    inside = Room().fits(positions, RADIUS - ROOM_SLACK)
    assert inside.all(), f'{what}: a drone went more than {ROOM_SLACK} m past the room margin'
    return grid, positions


def at_rest_after(team, since, timeout=10.0):
    """Seconds from ``since`` until every drone's ground speed is below 0.1 m/s."""
    team.wait(lambda: np.all(team.truth.speeds() < 0.1), timeout, 'the team at rest')
    return time.time() - since


def hold_after(team, since, drones=None, timeout=5.0):
    """The first team hold ordered after ``since`` (naming one of ``drones``)."""
    def found():
        for hold in team.truth.since(team.truth.holds, since):
            if drones is None or set(drones) & set(hold.drones):
                return hold
        return None

    team.wait(lambda: found() is not None, timeout, 'a team hold')
    return found()


def recover_and_switch(team, start, what, takeoff=True):
    """After the restart: healthy, hovering and accepting, then a new switch flies normally.

    ``takeoff`` False: the switch is asked for at once, with no team command before it (the
    team must be flying as it is).
    """
    team.wait(team.healthy, 60.0, 'every drone healthy again')
    if takeoff:
        code, out, err = team.formation('takeoff', '--height', str(ALTITUDE), '--timeout',
                                        '60')
        assert code == 0, f'{what}: the team does not hover and accept setpoints: {out}{err}'
    # pattern_server has been seen to hear a restarted bridge's vehicle states seconds after
    # the supervisor does (DDS matching; 2 runs in 6), and a restarted pattern_server to hear
    # no pose for seconds under CI load (the open late-hearing defect, ground_station README):
    # such a refusal is asked again, for at most 20 s, and any other refusal fails at once
    asked = time.monotonic()
    while True:
        code, out, err = team.formation('switch', 'circle', '--scale', '1.1')
        late = 'no vehicle state for' in out + err or 'no known position for' in out + err
        if code == 0 or not late or time.monotonic() > asked + 20.0:
            break
        time.sleep(1.0)
    assert code == 0, f'{what}: the new switch was refused: {out}{err}'
    report(what, asked_to_accepted=time.monotonic() - asked)
    switch_id = int(out.split()[1])
    flown = fly_to_the_end(team, switch_id)
    goals = next(m for m in reversed(team.truth.since(team.truth.goals, 0))
                 if m.switch_id == switch_id)
    reached = team.truth.positions()
    order = [list(goals.drone_names).index(n) for n in NAMES]
    missed = np.linalg.norm(reached - points_array(goals.goals)[order], axis=1)
    assert np.all(missed < GOAL_TOLERANCE), f'{what}: goals missed by {missed} m'
    judge(team, start, what)
    return flown


def report(what, **figures):
    print(f'\nfault {what}: ' + ', '.join(f'{k} {v:.2f} s' for k, v in figures.items()),
          flush=True)


def kill_controller_and_restart(team, label, drones, what):
    """Kill controller process ``label`` mid-rotation: ``drones`` brake, the team holds naming
    them, status says FAULT, switches are refused; restarted, it flies the next switch."""
    start = time.time()
    process, switch_id = start_switch(team, *ROTATION)
    mid_switch(team, switch_id)
    team.killed = [label]
    killed = team.kill(label)
    hold = hold_after(team, killed, drones)
    # the first hold names the drones silent at that watchdog tick (the team controller's
    # statuses are staggered, so the others may fall a tick later): status names them all
    assert 'controller silent' in hold.reason and hold.switch_id >= switch_id
    rest = at_rest_after(team, killed)
    report(what, kill_to_hold=stamp_seconds(hold.header.stamp) - killed, kill_to_rest=rest)
    code, out, _ = team.formation('status')
    assert code == 0
    rows = {line.split()[0]: line for line in out.splitlines() if line.split()[:1]
            and line.split()[0] in NAMES}
    assert all(rows[d].split()[1] == 'FAULT' and f'{d}: controller silent' in out
               for d in drones), out
    assert 'stopped by a team hold' in out
    code, _, err = team.formation('switch', 'octagon')
    assert code == 1 and f'{drones[0]} (controller silent' in err, err
    process.communicate(timeout=30)
    judge(team, start, f'{what} killed')
    team.start(label)
    team.killed = []
    recover_and_switch(team, start, f'{what} killed')


def test_a_killed_controller_holds_the_team_and_its_restart_flies_on(team):
    kill_controller_and_restart(team, 'rpt_controller:drone_1', ['drone_1'], 'controller')


def kill_mid_switch_and_restart(team, node, label, published, waited_for, timeout, figure):
    """Kill pipeline stage ``node`` mid-switch: the team hovers; restarted, it serves the switch.

    Planning 3 drones takes well under a second: to die surely mid-switch the stage is frozen
    (SIGSTOP) before the switch is asked for, and killed once ``published()`` (its input,
    delivered) has grown; nothing of the switch may be published until it is restarted.
    """
    start = time.time()
    before = len(published())
    team.killed = [node]
    os.killpg(team.processes[node].pid, signal.SIGSTOP)
    process, switch_id = start_switch(team, *ROTATION)
    team.wait(lambda: len(published()) > before, timeout, waited_for)
    time.sleep(0.5)
    killed = team.kill(node)
    time.sleep(3.0)
    assert latest_switch(team).switch_id < switch_id, f'the killed {label} still published'
    assert np.all(team.truth.speeds() < 0.3), 'the team moved without a plan'
    assert team.healthy()
    team.start(node)
    team.killed = []
    flown = fly_to_the_end(team, switch_id)
    assert flown.switch_id == switch_id
    out, err = process.communicate(timeout=60)
    assert process.returncode == 0, out + err
    report(label, **{figure: stamp_seconds(flown.header.stamp) - killed})
    judge(team, start, f'{label} killed')
    recover_and_switch(team, start, f'{label} killed')


def test_a_killed_planner_leaves_the_team_hovering_and_its_restart_plans_the_switch(team):
    kill_mid_switch_and_restart(team, 'orca_planner', 'planner', lambda: team.truth.goals,
                                'the goals of the switch', 30.0, 'kill_to_planned')


def test_a_killed_smoother_leaves_the_team_hovering_and_its_restart_smooths_the_switch(team):
    kill_mid_switch_and_restart(team, 'spline_smoother', 'smoother', lambda: team.truth.nominal,
                                'the nominal plan of the switch', 60.0, 'kill_to_smoothed')


def test_a_killed_recorder_changes_nothing_in_flight_and_leaves_a_readable_bag(team):
    from ground_station.bag import open_bag
    start = time.time()
    holds = len(team.truth.holds)
    process, switch_id, _, killed = kill_mid_switch(team, 'recorder')
    bag = team.bag
    flown = fly_to_the_end(team, switch_id)
    out, err = process.communicate(timeout=30)
    assert process.returncode == 0, out + err
    assert len(team.truth.holds) == holds, 'the recorder is not a flight process'
    judge(team, start, 'recorder killed')
    with open_bag(bag) as recorded:
        truth = recorded.topics[topics.ground_truth('drone_0')]
        assert truth.count > 0
        last = max(t for _, t, _ in recorded.messages([topics.ground_truth('drone_0')])) * 1e-9
        assert last > killed - 2.5, f'the bag ends {killed - last:.1f} s before the kill'
    team.start('recorder')
    team.killed = []
    recover_and_switch(team, start, 'recorder killed')
    del flown


def test_a_killed_bridge_holds_the_team_and_its_restart_resumes(team):
    start = time.time()
    process, switch_id = start_switch(team, *ROTATION)
    mid_switch(team, switch_id)
    team.killed = ['mavlink_bridge']
    killed = team.kill('mavlink_bridge')
    hold = hold_after(team, killed)
    assert 'link lost' in hold.reason
    code, out, _ = team.formation('status')
    assert 'link lost' in out and 'LOST' in out, out
    rest = at_rest_after(team, killed, timeout=15.0)
    report('bridge', kill_to_hold=stamp_seconds(hold.header.stamp) - killed, kill_to_rest=rest)
    team.start('mavlink_bridge')         # at once: the GCS failsafe lands a team left alone
    team.killed = []
    process.communicate(timeout=30)
    judge(team, start, 'bridge killed')
    # the vehicles' own brake may leave a pair inside the planning distance (never inside
    # the physical cylinders): the planner moves it apart first (start_radius)
    recover_and_switch(team, start, 'bridge killed')


def airborne_rows(team):
    """``formation status`` rows of the drones shown healthy, armed and in the air."""
    code, out, err = team.formation('status')
    assert code == 0, out + err
    return [line.split()[0] for line in out.splitlines() if line.split()[:1]
            and line.split()[0] in NAMES and line.split()[1] == 'ok'
            and ' yes ' in line and ' air ' in line], out


def test_a_killed_supervisor_refuses_switches_and_its_restart_takes_the_team_as_it_is(team):
    """Without its supervisor the team flies the verified switch it has to its end and hovers
    there (nothing holds: no watchdog is left to order one); pattern_server refuses switches
    (no fresh health report). The restarted supervisor judges the team as it is: airborne,
    no hold, no land, no command; then a switch flies with no team command before it."""
    start = time.time()
    holds = len(team.truth.holds)
    process, switch_id, _, killed = kill_mid_switch(team, 'supervisor')
    out, err = process.communicate(timeout=30)      # answered when its trajectories came
    assert process.returncode == 0, out + err
    fly_to_the_end(team, switch_id, settle=0.0)
    rest = at_rest_after(team, killed)
    report('supervisor', kill_to_rest=rest)
    assert latest_switch(team).switch_id == switch_id
    goals = len(team.truth.goals)
    code, out, err = team.formation('switch', 'octagon', '--timeout', '20')
    # without a supervisor the command asks pattern_server through ROS; the refusal can be
    # lost on the way (a fresh client's response reader not yet matched by the server: seen
    # once, "no answer within 20 s"), so the reason is also looked for in the server's log
    log = (team.logs / 'pattern_server.log').read_text()
    assert code == 1 and ("the supervisor's last health report is" in out + err + log
                          or 'no health report from the supervisor' in out + err + log), \
        out + err
    assert len(team.truth.goals) == goals, 'a switch was served without a supervisor'
    assert len(team.truth.holds) == holds, 'a hold without a supervisor'
    judge(team, start, 'supervisor killed')
    restarted = time.time()
    team.start('supervisor')
    team.killed = []
    team.wait(team.healthy, 60.0, 'the restarted supervisor to judge every drone healthy')
    time.sleep(3.0)                                 # past its start-up grace (2 s)
    airborne, out = airborne_rows(team)
    assert airborne == NAMES, f'not every drone healthy, armed and in the air:\n{out}'
    assert not team.truth.since(team.truth.holds, restarted), \
        f'the restarted supervisor ordered {team.truth.since(team.truth.holds, restarted)}'
    assert np.all(team.truth.positions()[:, 2] > ALTITUDE - 0.3)
    flown = recover_and_switch(team, start, 'supervisor killed', takeoff=False)
    assert flown.switch_id > switch_id


def test_a_killed_pattern_server_leaves_the_flight_alone_and_its_restart_serves_switches(team):
    """The switch flying when pattern_server dies is flown to its end (its trajectories are
    the smoother's, latched; nothing holds); a switch asked for meanwhile is refused; the
    restarted pattern_server publishes nothing of its own, hears the flying switch (busy
    until its end, switch ids go on above it), and serves the next switch."""
    start = time.time()
    holds = len(team.truth.holds)
    # a longer rotation than the other cases': still flying when the restarted server is up
    goals, sets = len(team.truth.goals) + 1, len(team.truth.trajectories) + 1
    process, switch_id, flying, killed = kill_mid_switch(
        team, 'pattern_server', ['rotation', '--angle', '300'], fraction=0.1)
    restarted = time.time()
    team.start('pattern_server')          # at once: it takes seconds to come up
    # asked meanwhile: DDS still shows the dead server's service (until its lease ends), so
    # the supervisor's call goes unanswered: refused after the request's timeout
    code, out, err = team.formation('switch', 'octagon', '--timeout', '3')
    asked = time.time() - killed
    assert code == 1 and 'is pattern_server running?' in out + err, out + err
    team.killed = []
    out, err = process.communicate(timeout=30)      # answered before the kill
    assert process.returncode == 0, out + err
    # the restarted server knows the flying switch: a request now waits for its end
    deadline = time.monotonic() + 60.0
    while True:
        code, out, err = team.formation('switch', 'octagon', '--timeout', '3')
        text = out + err
        if 'is pattern_server running?' not in text or time.monotonic() > deadline:
            break
        time.sleep(1.0)
    ended = stamp_seconds(flying.header.stamp) + flying.duration
    assert code == 1, f'a switch was accepted {time.time() - ended:.1f} s after the end of ' \
                      f'the flying one: {text}'
    if time.time() < ended - 1.0:
        assert f'switch {switch_id} (rotation) is still flying' in text, text
    served = time.time() - restarted
    fly_to_the_end(team, switch_id, settle=0.0)
    rest = at_rest_after(team, killed)
    report('pattern_server', kill_to_rest=rest, kill_to_refused=asked,
           restart_to_served=served)
    assert latest_switch(team).switch_id == switch_id
    assert latest_switch(team).header.stamp == flying.header.stamp, 'the flying switch changed'
    assert len(team.truth.goals) == goals and len(team.truth.trajectories) == sets, \
        'something was published again'
    assert len(team.truth.holds) == holds, 'the flight was held'
    judge(team, start, 'pattern_server killed')
    flown = recover_and_switch(team, start, 'pattern_server killed', takeoff=False)
    assert flown.switch_id == switch_id + 1


def test_sigint_stops_every_node_without_a_traceback(team):
    """Last: Ctrl-C (SIGINT to its process group) ends each node with status 0, no trace."""
    for label in team.dead():                  # a case that failed left its node dead
        team.start(label)
    team.killed = []
    time.sleep(5.0)
    team.formation('land', '--timeout', '30', timeout=60.0)
    time.sleep(1.0)
    results = {}
    # the recorder last, as the show stops it (the bag closes cleanly)
    for label in sorted(team.processes, key=lambda label: label == 'recorder'):
        process = team.processes[label]
        team.killed = list(team.processes)
        os.killpg(process.pid, signal.SIGINT)
        try:
            process.wait(timeout=20.0)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10.0)
        results[label] = process.returncode
    traced = [label for label in results if 'Traceback' in
              (team.logs / f'{label.replace(":", "_")}.log').read_text()]
    assert not traced, f'tracebacks in the logs of {traced} (logs in {team.logs})'
    assert all(code == 0 for code in results.values()), results


@pytest.mark.parametrize('team', ['team'], indirect=True)
def test_a_killed_team_controller_holds_the_team_and_its_restart_flies_on(team):
    """Every drone's controller dies at once: each drone brakes, none collides or falls."""
    kill_controller_and_restart(team, 'team_controller', NAMES, 'team controller')
