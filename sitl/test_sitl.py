"""Opt-in: ``formation fly`` on a real ArduCopter (SITL), flown indoors on a simulated UWB.

Not part of ``make test`` (pytest.ini's testpaths leave ``sitl/`` out; CI has no SITL).
Run it with ``make sitl-test ARDUCOPTER=/path/to/arducopter``: how to build the binary is in
``../shared/SITL.md``; without it every test here is skipped with that reason.

What it does, with nothing simulated on the ground station's side:

1. starts ArduCopter SITL (``--model +``, ``-w``: fresh parameters, its own working
   directory) configured for indoor flight: GPS off, position from external nav (MAVLink
   ``VISION_POSITION_ESTIMATE``), height from the baro, heading from the compass (the
   parameters of ``../shared/MAVLINK_NOTES.md``, loaded as defaults so that no reboot is
   needed); the fixture that launched it stays alive (SITL dies with its parent) and
   SIGTERMs it at teardown;
2. ``sitl/uwb_feeder.py`` takes SITL's own truth (``SIM_STATE``) on a link of its own,
   converts it to the room's world frame around a fixed reference, adds UWB-like noise and
   publishes it at 50 Hz as the drone's UWB pose (the truth also as ground truth, for the
   recorder and the report);
3. ``formation fly --config`` on a generated real-team config (``real: true``, an origin, the
   drone on SITL's second TCP port): the project's recorder, mavlink_bridge (forwarding the
   UWB pose, setting the origin and the failsafes), supervisor, rpt_controller,
   spline_smoother, orca_planner and pattern_server, the pre-flight check, the team takeoff,
   one switch, landing, disarm, report;
4. judges with SITL's truth: the height reached, the tracking error during the switch (peak
   and rms against the flown TrajectorySet), the end within reach of the goal, landed and
   disarmed; and from the bag that the bridge read the failsafe parameters back and that
   readiness came from the autopilot's pre-arm bit.

The figures are printed (``make sitl-test`` runs pytest with ``-s``).
"""

import math
import os
from pathlib import Path
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
import yaml

HERE = Path(__file__).resolve().parent
ARDUCOPTER = os.environ.get('ARDUCOPTER', '')
#: SITL home: lat, lon, alt AMSL, heading (deg); also the team's EKF origin
HOME = (48.137, 11.575, 520.0, 0.0)
#: where the home is in the room (world ENU, m): the centre of the default room's floor
REF = (3.5, 8.0, 0.0)
ALTITUDE = 1.0
#: one short switch: a one-drone circle is its centre, here 1.2 m west of the takeoff point
#: and 0.5 m above the takeoff height
STEP = 'circle:x=2.3,z=1.5'
#: ArduCopter indoors (MAVLINK_NOTES.md: "Indoors"), new 4.7 names
INDOOR_PARAMETERS = {
    'GPS1_TYPE': 0, 'VISO_TYPE': 1, 'EK3_SRC1_POSXY': 6, 'EK3_SRC1_VELXY': 0,
    'EK3_SRC1_POSZ': 1, 'EK3_SRC1_VELZ': 0, 'EK3_SRC1_YAW': 1,
}


def _defaults_file():
    """copter.parm of the ArduPilot tree the binary was built in (build/sitl/bin/...)."""
    given = os.environ.get('ARDUCOPTER_DEFAULTS')
    if given:
        return Path(given)
    return Path(ARDUCOPTER).resolve().parents[3] / 'Tools' / 'autotest' / 'default_params' / \
        'copter.parm'


def _skip_reason():
    if not ARDUCOPTER:
        return ('no ArduCopter SITL binary: run make sitl-test ARDUCOPTER=/path/to/arducopter '
                '(building it: ../shared/SITL.md)')
    if not os.access(ARDUCOPTER, os.X_OK):
        return f'ARDUCOPTER={ARDUCOPTER} is not an executable file'
    if not _defaults_file().is_file():
        return (f'no {_defaults_file()} next to the binary: set ARDUCOPTER_DEFAULTS to '
                "ArduPilot's Tools/autotest/default_params/copter.parm")
    return None


pytestmark = pytest.mark.skipif(_skip_reason() is not None, reason=_skip_reason() or '')


def _port_free(port):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind(('127.0.0.1', port))
        except OSError:
            return False
    return True


def _free_instance():
    """A SITL instance number whose three TCP ports are free."""
    for instance in range(0, 20):
        base = 5760 + 10 * instance
        if all(_port_free(base + k) for k in (0, 2, 3)):
            return instance
    pytest.fail('no free SITL instance ports (5760 + 10 n) on 127.0.0.1')


def _wait_port(port, process, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f'SITL exited with status {process.returncode} before port {port} '
                        'opened')
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.settimeout(0.5)
            if probe.connect_ex(('127.0.0.1', port)) == 0:
                return
        time.sleep(0.2)
    pytest.fail(f'SITL did not listen on TCP {port} within {timeout:.0f} s')


def _die_with_parent():
    from formation_testing.processes import _die_with_parent as die
    die()


def _terminate(process, timeout=10.0):
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout)


@pytest.fixture
def sitl(tmp_path):
    """ArduCopter SITL, indoors, in its own directory; yields (instance, home, directory).

    This fixture's process launched it and stays alive all test long (SITL exits when its
    parent dies); SIGTERM at teardown.
    """
    directory = tmp_path / 'sitl'
    directory.mkdir()
    indoor = directory / 'indoor.parm'
    indoor.write_text(''.join(f'{k} {v}\n' for k, v in INDOOR_PARAMETERS.items()))
    instance = _free_instance()
    command = [ARDUCOPTER, '--model', '+', '--speedup', '1',
               '--defaults', f'{_defaults_file()},{indoor}', f'-I{instance}',
               '--home', ','.join(f'{v:g}' for v in HOME), '--sysid', '1', '-w']
    with open(directory / 'arducopter.log', 'wb') as log:
        process = subprocess.Popen(command, cwd=directory, stdout=log,
                                   stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
    try:
        _wait_port(5760 + 10 * instance, process, 60.0)
        yield instance, directory, process
    finally:
        _terminate(process)


class _Lines:
    """A process's stdout, each line with the monotonic time it arrived (a reader thread)."""

    def __init__(self, process):
        self.lines = []
        self.thread = threading.Thread(target=self._read, args=(process,), daemon=True)
        self.thread.start()

    def _read(self, process):
        for line in process.stdout:
            self.lines.append((time.monotonic(), line.rstrip('\n')))

    def first(self, text):
        return next((t for t, line in self.lines if text in line), None)

    def text(self):
        return '\n'.join(line for _, line in self.lines)


def _config(path, instance):
    lat, lon, alt, _ = HOME
    path.write_text(yaml.safe_dump({
        'real': True,
        'origin': {'lat': lat, 'lon': lon, 'alt': alt},
        # the feeder holds SITL's first port (5760 + 10 n); the bridge gets the second
        'drones': [{'name': 'drone_0', 'mavlink_url': f'tcp:127.0.0.1:{5762 + 10 * instance}',
                    'sysid': 1}],
        'vehicle': {'radius': 0.75, 'half_height': 1.0, 'safety_margin': 0.15},
        'room': {'x': [0.0, 7.0], 'y': [0.0, 16.0], 'z': [0.0, 6.0]},
        'parameters': {'rpt_controller': {'pose_timeout': 0.5}},
    }))
    return path


def _truth(log):
    """The feeder's CSV: columns t, x, y, z, vx, vy, vz, armed, prearm as float arrays."""
    import numpy as np
    rows = [line.split(',') for line in log.read_text().splitlines()[1:] if line.count(',') == 8]
    data = np.array(rows, dtype=float)
    return {name: data[:, k] for k, name in enumerate('t x y z vx vy vz armed prearm'.split())}


def _states(bag_dir):
    from formation_core import topics
    from ground_station.bag import open_bag
    bag = open_bag(bag_dir)
    try:
        topic = topics.mavlink_state('drone_0')
        return [bag.typestore.deserialize_cdr(data, bag.topics[topic].msgtype)
                for _, _, data in bag.messages([topic])]
    finally:
        bag.close()


@pytest.mark.timeout(900)
def test_formation_fly_flies_arducopter_sitl_indoors_on_forwarded_uwb(sitl, tmp_path):
    import numpy as np
    from ground_station.bag import open_bag
    from ground_station.flight import load_flight
    from ground_station.report import analyze, formation_window
    instance, directory, process = sitl
    started = time.monotonic()
    truth_log = tmp_path / 'truth.csv'
    feeder = subprocess.Popen(
        [sys.executable, str(HERE / 'uwb_feeder.py'),
         '--url', f'tcp:127.0.0.1:{5760 + 10 * instance}',
         '--home', ','.join(f'{v:g}' for v in HOME[:3]), '--ref', ','.join(f'{v:g}' for v in REF),
         '--log', str(truth_log)],
        stdout=open(tmp_path / 'feeder.log', 'wb'), stderr=subprocess.STDOUT,
        preexec_fn=_die_with_parent)
    fly = None
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not (
                truth_log.exists() and truth_log.stat().st_size > 200):
            assert feeder.poll() is None, (tmp_path / 'feeder.log').read_text()
            assert process.poll() is None, 'SITL exited'
            time.sleep(0.5)
        assert truth_log.exists() and truth_log.stat().st_size > 200, \
            'no SIM_STATE from SITL within 60 s:\n' + (tmp_path / 'feeder.log').read_text()
        config = _config(tmp_path / 'sitl_team.yaml', instance)
        fly_started = time.monotonic()
        fly = subprocess.Popen(
            ['formation', 'fly', '--config', str(config), '--runs-dir', str(tmp_path / 'runs'),
             '--altitude', f'{ALTITUDE:g}', '--sequence', STEP, '--preflight-timeout', '150',
             # SITL's simulated battery reports its percent; should it not, the voltage
             '--min-voltage', '10'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            preexec_fn=_die_with_parent)
        lines = _Lines(fly)
        try:
            fly.wait(timeout=720)
        except subprocess.TimeoutExpired:
            fly.send_signal(signal.SIGINT)
            fly.wait(timeout=60)
            pytest.fail('formation fly did not finish within 720 s:\n' + lines.text())
        lines.thread.join(5.0)
        out = lines.text()
        print(out)
        assert fly.returncode == 0, out
        assert 'fly: pre-flight check passed for 1 drones' in out
        assert f'fly: team airborne at {ALTITUDE:.1f} m' in out
        assert 'fly: 1 of 1 switches flown' in out and 'fly: team landed and disarmed' in out
        time.sleep(2.0)   # the feeder's last samples: the vehicle standing disarmed
    finally:
        if fly is not None and fly.poll() is None:
            fly.send_signal(signal.SIGINT)
            try:
                fly.wait(timeout=60)
            except subprocess.TimeoutExpired:
                fly.kill()
        _terminate(feeder)

    ready_at = lines.first('fly: pre-flight check passed')
    airborne_at = lines.first('fly: team airborne')
    run_dir = next((tmp_path / 'runs').iterdir())
    # the bridge: failsafes read back as set, readiness from the autopilot's pre-arm bit
    states = _states(run_dir / 'flight')
    assert states, 'no VehicleState recorded'
    assert all(s.autopilot == s.AUTOPILOT_ARDUPILOT for s in states if s.connected)
    set_states = [s for s in states if s.failsafes_set]
    assert set_states, [s.failsafes for s in states][-5:]
    failsafes = set_states[-1].failsafes
    assert 'GUID_TIMEOUT=0.5' in failsafes and 'FS_GCS_ENABLE=5' in failsafes, failsafes
    reasons = {s.not_ready_reason for s in states if s.connected and not s.ready}
    # ArduPilot's own text while its pre-arm bit was clear
    assert any(r.startswith('PreArm:') or r.startswith('pre-arm checks failing (SYS_STATUS')
               for r in reasons), reasons
    first_ready = next(s for s in states if s.ready)
    assert first_ready.origin_set and first_ready.poses_forwarded > 0
    assert all(s.position_source == 'uwb' for s in states)
    # the feeder's own link (SITL's truth, SIM_STATE, and SYS_STATUS): the pre-arm bit went
    # from clear to set, and the bridge called the vehicle ready only once it was set
    truth = _truth(truth_log)
    known = truth['prearm'] >= 0
    assert known.any() and truth['prearm'][known][0] == 0, 'pre-arm bit never seen clear'
    assert np.any(truth['prearm'] == 1), 'SITL never reported its pre-arm checks passing'
    prearm_at = float(truth['t'][np.argmax(truth['prearm'] == 1)])
    ready_stamp = first_ready.header.stamp.sec + first_ready.header.stamp.nanosec * 1e-9
    # SYS_STATUS comes at 2 Hz on the feeder's link (the bridge's own rate may differ)
    assert ready_stamp > prearm_at - 1.0, (ready_stamp, prearm_at)
    assert truth['armed'][-1] == 0, 'still armed at the end'
    ground = float(np.median(truth['z'][:20]))
    peak_height = float(np.max(truth['z']) - ground)
    assert peak_height > ALTITUDE - 0.25, peak_height
    assert abs(truth['z'][-1] - ground) < 0.15 and abs(truth['vz'][-1]) < 0.1, \
        (truth['z'][-1], ground, truth['vz'][-1])
    # tracking: the report's reference (the flown TrajectorySet) against SITL's truth
    bag = open_bag(run_dir / 'flight')
    try:
        flight = load_flight(bag)
    finally:
        bag.close()
    analysis = analyze(flight)
    assert flight.drones['drone_0'].source == 'ground truth', flight.drones['drone_0'].source
    t = flight.drones['drone_0'].position.t
    start, end = formation_window(flight)
    inside = (t >= start) & (t <= end)
    error = np.linalg.norm(analysis.errors['drone_0'][inside], axis=1)
    assert inside.sum() > 50 * (end - start) * 0.5, (inside.sum(), end - start)
    peak, rms = float(np.max(error)), float(np.sqrt(np.mean(error ** 2)))
    final = analysis.references['drone_0'][inside][-1]
    after = (t > end) & (t < end + 1.0)
    end_error = float(np.max(np.linalg.norm(
        flight.drones['drone_0'].position.values[after] - final, axis=1))) if after.any() \
        else math.nan
    print(f'\nSITL figures: ready {ready_at - fly_started:.1f} s after formation fly started '
          f'({ready_at - started:.1f} s after SITL), airborne at {ALTITUDE:g} m '
          f'{airborne_at - fly_started:.1f} s after it; switch {end - start:.1f} s: tracking '
          f'error peak {peak:.3f} m, rms {rms:.3f} m, end {end_error:.3f} m; peak height '
          f'{peak_height:.2f} m; failsafes {failsafes}')
    assert peak < 0.6, peak
    assert rms < 0.3, rms
    assert end_error < 0.35, end_error
