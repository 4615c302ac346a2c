"""Opt-in: ``formation fly`` on real autopilots (SITL), flown indoors on a simulated UWB.

Not part of ``make test`` (pytest.ini's testpaths leave ``sitl/`` out; CI has no SITL).
Run it with ``make sitl-test ARDUCOPTER=/path/to/arducopter PX4=/path/to/px4`` (either or
both): how to build the binaries is in ``../shared/SITL.md``; a case whose binary is not given
is skipped with that reason.

What each case does, with nothing simulated on the ground station's side:

1. starts the SITL in its own working directory with fresh parameters, configured for indoor
   flight: GPS off, position from external nav (MAVLink ``VISION_POSITION_ESTIMATE``);
   the fixture that launched it stays alive (SITL dies with its parent) and SIGTERMs it at
   teardown.

   - ArduCopter (``--model +``, ``-w``): height from the baro, heading from the compass (the
     parameters of ``../shared/MAVLINK_NOTES.md``, loaded as defaults so that no reboot is
     needed);
   - PX4 (SIH quadrotor, airframe 10040, ``HEADLESS=1``): SIH's simulated GPS off
     (``SENS_EN_GPSSIM 0``), EKF2 on external vision for position and height
     (``EKF2_EV_CTRL 3``, ``EKF2_HGT_REF 3``, ``EKF2_GPS_CTRL 0``), heading from SIH's
     magnetometer, the takeoff's altitude acceptance ``NAV_MC_ALT_RAD 0.1``; set as
     ``PX4_PARAM_*`` at start-up (``PX4_INDOOR``);
2. ``sitl/uwb_feeder.py`` takes the simulator's own truth on a link of its own (ArduPilot
   ``SIM_STATE``; PX4 ``HIL_STATE_QUATERNION``, SIH's ground truth, not its EKF), converts it
   to the room's world frame around a fixed reference, adds UWB-like noise and publishes it
   at 50 Hz as the drone's UWB pose (the truth also as ground truth, for the recorder and the
   report);
3. ``formation fly --config`` on a generated real-team config (``real: true``, an origin, the
   drone on the SITL's GCS link): the project's recorder, mavlink_bridge (forwarding the UWB
   pose, setting the origin and the failsafes), supervisor, rpt_controller, spline_smoother,
   orca_planner and pattern_server, the pre-flight check, the team takeoff, one switch,
   landing, disarm, report;
4. judges with the simulator's truth: the height reached, the tracking error during the
   switch (peak and rms against the flown TrajectorySet), the end within reach of the goal,
   landed and disarmed; and from the bag that the bridge read the failsafe parameters back
   and that readiness came from the autopilot's pre-arm bit. PX4 also: put in Hold
   (AUTO.LOITER) after landing (its heartbeat read on the test's own MAVLink link) and its
   pre-arm bit set again, so that it would arm again.

The figures are printed (``make sitl-test`` runs pytest with ``-s``). ``PX4_SETPOINTS``
(``velocity``, the bridge's default, or ``acceleration``) sets the bridge's ``px4_setpoints``
for a comparison run.
"""

import math
import os
from pathlib import Path
import shutil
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
PX4 = os.environ.get('PX4', '')
#: the bridge's ``px4_setpoints`` for the PX4 case (a comparison run sets ``acceleration``)
PX4_SETPOINTS = os.environ.get('PX4_SETPOINTS', '')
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
#: PX4 indoors: no GPS at all (SIH's simulated receiver off), EKF2 on external vision for
#: horizontal position and height, heading from the magnetometer (EV yaw not fused: the
#: bridge sends the vehicle's own attitude with a UWB pose); its takeoff ends within
#: NAV_MC_ALT_RAD of the height (default 0.8 m: a 1 m takeoff ended at 0.16-0.5 m)
PX4_INDOOR = {
    'SENS_EN_GPSSIM': 0, 'EKF2_GPS_CTRL': 0, 'EKF2_EV_CTRL': 3, 'EKF2_HGT_REF': 3,
    'NAV_MC_ALT_RAD': 0.1,
}


def _defaults_file():
    """copter.parm of the ArduPilot tree the binary was built in (build/sitl/bin/...)."""
    given = os.environ.get('ARDUCOPTER_DEFAULTS')
    if given:
        return Path(given)
    return Path(ARDUCOPTER).resolve().parents[3] / 'Tools' / 'autotest' / 'default_params' / \
        'copter.parm'


def _arducopter_skip():
    if not ARDUCOPTER:
        return ('no ArduCopter SITL binary: run make sitl-test ARDUCOPTER=/path/to/arducopter '
                '(building it: ../shared/SITL.md)')
    if not os.access(ARDUCOPTER, os.X_OK):
        return f'ARDUCOPTER={ARDUCOPTER} is not an executable file'
    if not _defaults_file().is_file():
        return (f'no {_defaults_file()} next to the binary: set ARDUCOPTER_DEFAULTS to '
                "ArduPilot's Tools/autotest/default_params/copter.parm")
    return None


def _px4_etc():
    """The ROMFS of the PX4 build the binary is in (build/px4_sitl_default/bin/px4)."""
    return Path(PX4).resolve().parents[1] / 'etc'


def _px4_skip():
    if not PX4:
        return ('no PX4 SITL binary: run make sitl-test '
                'PX4=/path/to/build/px4_sitl_default/bin/px4 (building it: ../shared/SITL.md)')
    if not os.access(PX4, os.X_OK):
        return f'PX4={PX4} is not an executable file'
    if not (_px4_etc() / 'init.d-posix' / 'rcS').is_file():
        return f'no {_px4_etc()}/init.d-posix/rcS next to the binary (a PX4 SITL build?)'
    if PX4_SETPOINTS not in ('', 'velocity', 'acceleration'):
        return f'PX4_SETPOINTS={PX4_SETPOINTS!r}: expected velocity or acceleration'
    return None


def _port_free(port, kind=socket.SOCK_STREAM):
    with socket.socket(socket.AF_INET, kind) as probe:
        try:
            probe.bind(('127.0.0.1', port))
        except OSError:
            return False
    return True


def _free_instance():
    """An ArduPilot SITL instance number whose three TCP ports are free."""
    for instance in range(0, 20):
        base = 5760 + 10 * instance
        if all(_port_free(base + k) for k in (0, 2, 3)):
            return instance
    pytest.fail('no free SITL instance ports (5760 + 10 n) on 127.0.0.1')


#: UDP ports PX4 instance n binds (init.d-posix/px4-rc.mavlink): GCS, offboard, payload,
#: gimbal, SIH display
PX4_PORTS = (18570, 14580, 14280, 13030, 19450)


def _free_px4_instance():
    """A PX4 instance number (0..9) whose UDP ports are free."""
    for instance in range(0, 10):
        if all(_port_free(base + instance, socket.SOCK_DGRAM) for base in PX4_PORTS):
            return instance
    pytest.fail('no free PX4 instance ports (18570 + n, 14580 + n, ...) on 127.0.0.1')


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


class Sitl:
    """A started SITL: what the feeder, the config and the judge need of it."""

    def __init__(self, kind, process, directory, feeder_url, bridge_url, sysid, extra=None):
        self.kind = kind
        self.process = process
        self.directory = directory
        self.feeder_url = feeder_url
        self.bridge_url = bridge_url
        self.sysid = sysid
        self.extra = extra or {}


@pytest.fixture
def arducopter(tmp_path):
    """ArduCopter SITL, indoors, in its own directory.

    This fixture's process launched it and stays alive all test long (SITL exits when its
    parent dies); SIGTERM at teardown.
    """
    reason = _arducopter_skip()
    if reason:
        pytest.skip(reason)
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
        # the feeder holds SITL's first port (5760 + 10 n); the bridge gets the second
        yield Sitl('arducopter', process, directory, f'tcp:127.0.0.1:{5760 + 10 * instance}',
                   f'tcp:127.0.0.1:{5762 + 10 * instance}', 1)
    finally:
        _terminate(process)


@pytest.fixture
def px4(tmp_path):
    """PX4 SITL with its SIH quadrotor, indoors, instance n in a fresh directory of its own.

    ``PX4_SYS_AUTOSTART=10040 PX4_SIMULATOR=sihsim PX4_SIM_MODEL=sihsim_quadx HEADLESS=1
    px4 -i n -d <build>/etc`` (``../shared/SITL.md``), the home and the indoor parameters as
    PX4's environment variables; SIGTERM at teardown.
    """
    reason = _px4_skip()
    if reason:
        pytest.skip(reason)
    instance = _free_px4_instance()
    directory = tmp_path / f'px4_instance_{instance}'
    shutil.rmtree(directory, ignore_errors=True)   # fresh parameters
    directory.mkdir()
    lat, lon, alt, _ = HOME
    env = dict(os.environ, PX4_SYS_AUTOSTART='10040', PX4_SIMULATOR='sihsim',
               PX4_SIM_MODEL='sihsim_quadx', HEADLESS='1', PX4_HOME_LAT=f'{lat:.7f}',
               PX4_HOME_LON=f'{lon:.7f}', PX4_HOME_ALT=f'{alt:g}',
               **{f'PX4_PARAM_{k}': str(v) for k, v in PX4_INDOOR.items()})
    command = [str(Path(PX4).resolve()), '-i', str(instance), '-d', str(_px4_etc())]
    with open(directory / 'px4.log', 'wb') as log:
        process = subprocess.Popen(command, cwd=directory, env=env, stdout=log,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   preexec_fn=_die_with_parent)
    try:
        time.sleep(1.0)
        if process.poll() is not None:
            pytest.fail(f'PX4 exited with status {process.returncode}:\n'
                        + (directory / 'px4.log').read_text(errors='replace')[-3000:])
        # PX4 takes the first sender on a UDP link as its partner: the feeder on the
        # offboard link, the bridge on the GCS link, the test's mode check on the payload
        # link
        yield Sitl('px4', process, directory, f'udpout:127.0.0.1:{14580 + instance}',
                   f'udpout:127.0.0.1:{18570 + instance}', instance + 1,
                   {'spare_url': f'udpout:127.0.0.1:{14280 + instance}'})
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


def _config(path, sitl, bridge=None):
    lat, lon, alt, _ = HOME
    parameters = {'rpt_controller': {'pose_timeout': 0.5}}
    if bridge:
        parameters['mavlink_bridge'] = bridge
    path.write_text(yaml.safe_dump({
        'real': True,
        'origin': {'lat': lat, 'lon': lon, 'alt': alt},
        'drones': [{'name': 'drone_0', 'mavlink_url': sitl.bridge_url, 'sysid': sitl.sysid}],
        'vehicle': {'radius': 0.75, 'half_height': 1.0, 'safety_margin': 0.15},
        'room': {'x': [0.0, 7.0], 'y': [0.0, 16.0], 'z': [0.0, 6.0]},
        'parameters': parameters,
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


def _fly(sitl, tmp_path, bridge=None, after=None):
    """Feeder and ``formation fly`` on ``sitl``; returns the figures and what to judge.

    ``after()`` runs at once when ``formation fly`` has exited (its result is ``run['after']``).
    """
    started = time.monotonic()
    truth_log = tmp_path / 'truth.csv'
    feeder = subprocess.Popen(
        [sys.executable, str(HERE / 'uwb_feeder.py'), '--url', sitl.feeder_url,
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
            assert sitl.process.poll() is None, 'SITL exited'
            time.sleep(0.5)
        assert truth_log.exists() and truth_log.stat().st_size > 200, \
            'no truth from SITL within 60 s:\n' + (tmp_path / 'feeder.log').read_text()
        config = _config(tmp_path / 'sitl_team.yaml', sitl, bridge)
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
        done = after() if after is not None else None
        time.sleep(2.0)   # the feeder's last samples: the vehicle standing disarmed
    finally:
        if fly is not None and fly.poll() is None:
            fly.send_signal(signal.SIGINT)
            try:
                fly.wait(timeout=60)
            except subprocess.TimeoutExpired:
                fly.kill()
        _terminate(feeder)
    return {'started': started, 'fly_started': fly_started,
            'ready_at': lines.first('fly: pre-flight check passed'),
            'airborne_at': lines.first('fly: team airborne'),
            'run_dir': next((tmp_path / 'runs').iterdir()), 'truth': _truth(truth_log),
            'after': done}


def _judge(run, autopilot):
    """What holds for every autopilot: readiness from the pre-arm bit, the height, landed and
    disarmed, the tracking figures; returns (states, figures)."""
    import numpy as np
    from ground_station.bag import open_bag
    from ground_station.flight import load_flight
    from ground_station.report import analyze, formation_window
    states = _states(run['run_dir'] / 'flight')
    assert states, 'no VehicleState recorded'
    assert all(s.autopilot == autopilot for s in states if s.connected)
    set_states = [s for s in states if s.failsafes_set]
    assert set_states, [s.failsafes for s in states][-5:]
    first_ready = next(s for s in states if s.ready)
    assert first_ready.origin_set and first_ready.poses_forwarded > 0
    assert all(s.position_source == 'uwb' for s in states)
    # the feeder's own link (the truth, and SYS_STATUS): the pre-arm bit went from clear to
    # set, and the bridge called the vehicle ready only once it was set
    truth = run['truth']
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
    bag = open_bag(run['run_dir'] / 'flight')
    try:
        flight = load_flight(bag)
    finally:
        bag.close()
    analysis = analyze(flight)
    assert flight.drones['drone_0'].source == 'ground truth', flight.drones['drone_0'].source
    t = flight.drones['drone_0'].position.t
    start, end = formation_window(flight)
    inside = (t >= start) & (t <= end)
    errors = analysis.errors['drone_0'][inside]
    error = np.linalg.norm(errors, axis=1)
    assert inside.sum() > 50 * (end - start) * 0.5, (inside.sum(), end - start)
    final = analysis.references['drone_0'][inside][-1]
    after = (t > end) & (t < end + 1.0)
    end_error = float(np.max(np.linalg.norm(
        flight.drones['drone_0'].position.values[after] - final, axis=1))) if after.any() \
        else math.nan
    figures = {
        'ready': run['ready_at'] - run['fly_started'],
        'ready_sitl': run['ready_at'] - run['started'],
        'airborne': run['airborne_at'] - run['fly_started'], 'switch': end - start,
        'peak': float(np.max(error)), 'rms': float(np.sqrt(np.mean(error ** 2))),
        'peak_z': float(np.max(np.abs(errors[:, 2]))),
        'rms_z': float(np.sqrt(np.mean(errors[:, 2] ** 2))),
        'end': end_error, 'height': peak_height, 'failsafes': set_states[-1].failsafes}
    print(f'\nSITL figures ({autopilot_name(autopilot)}): ready {figures["ready"]:.1f} s after '
          f'formation fly started ({figures["ready_sitl"]:.1f} s after SITL), airborne at '
          f'{ALTITUDE:g} m {figures["airborne"]:.1f} s after it; switch '
          f'{figures["switch"]:.1f} s: tracking error peak {figures["peak"]:.3f} m, rms '
          f'{figures["rms"]:.3f} m (vertical peak {figures["peak_z"]:.3f} m, rms '
          f'{figures["rms_z"]:.3f} m), end {end_error:.3f} m; peak height '
          f'{peak_height:.2f} m; failsafes {figures["failsafes"]}')
    return states, figures


def autopilot_name(autopilot):
    from formation_msgs.msg import VehicleState
    return {VehicleState.AUTOPILOT_ARDUPILOT: 'ArduCopter',
            VehicleState.AUTOPILOT_PX4: 'PX4'}.get(autopilot, str(autopilot))


@pytest.mark.timeout(900)
def test_formation_fly_flies_arducopter_sitl_indoors_on_forwarded_uwb(arducopter, tmp_path):
    from formation_msgs.msg import VehicleState
    run = _fly(arducopter, tmp_path)
    states, figures = _judge(run, VehicleState.AUTOPILOT_ARDUPILOT)
    failsafes = figures['failsafes']
    assert 'GUID_TIMEOUT=0.5' in failsafes and 'FS_GCS_ENABLE=5' in failsafes, failsafes
    reasons = {s.not_ready_reason for s in states if s.connected and not s.ready}
    # ArduPilot's own text while its pre-arm bit was clear
    assert any(r.startswith('PreArm:') or r.startswith('pre-arm checks failing (SYS_STATUS')
               for r in reasons), reasons
    assert figures['peak'] < 0.6, figures['peak']
    assert figures['rms'] < 0.3, figures['rms']
    assert figures['end'] < 0.35, figures['end']


def _px4_mode(url, sysid, timeout=10.0):
    """PX4's mode from its HEARTBEAT on a link of the test's own (the bridge has exited)."""
    from formation_core import mavlink as mav
    from pymavlink import mavutil
    link = mavutil.mavlink_connection(url, source_system=254, source_component=190,
                                      dialect='common')
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            msg = link.recv_match(type='HEARTBEAT', blocking=True, timeout=1.0)
            if msg is not None and msg.get_srcSystem() == sysid and msg.get_srcComponent() == 1:
                return mav.mode_name(msg.autopilot, msg.type, msg.base_mode, msg.custom_mode)
        return None
    finally:
        link.close()


@pytest.mark.timeout(900)
def test_formation_fly_flies_px4_sih_indoors_on_forwarded_uwb(px4, tmp_path):
    import numpy as np
    from formation_msgs.msg import VehicleState
    bridge = {'px4_setpoints': PX4_SETPOINTS} if PX4_SETPOINTS else None
    run = _fly(px4, tmp_path, bridge, after=lambda: _px4_mode(px4.extra['spare_url'], px4.sysid))
    states, figures = _judge(run, VehicleState.AUTOPILOT_PX4)
    failsafes = figures['failsafes']
    assert 'COM_OF_LOSS_T=0.5' in failsafes and 'COM_OBL_RC_ACT=5' in failsafes, failsafes
    assert 'NAV_DLL_ACT=3' in failsafes, failsafes
    # PX4 sends no EKF_STATUS_REPORT: readiness is its pre-arm bit, never "not checked"
    reasons = {s.not_ready_reason for s in states if s.connected and not s.ready}
    assert any(r.startswith('pre-arm checks failing (SYS_STATUS') or r.startswith('PreArm')
               for r in reasons), reasons
    # after landing the bridge put it in Hold (PX4 keeps OFFBOARD and will not arm in it)
    assert any('AUTO.LOITER after landing: DO_SET_MODE: ACCEPTED' in s.message
               for s in states), [s.message for s in states][-5:]
    # ... and its pre-arm bit set again after the disarm, while the bridge still forwarded
    # its position: PX4 sets it only where it would arm in the current mode (in OFFBOARD it
    # stays clear). A second arming from the test itself is no test: ``formation fly`` has
    # exited with the bridge, and without its position PX4 refuses ("Resolve system health
    # failures first")
    truth = run['truth']
    landed = np.flatnonzero(truth['armed'] == 1)[-1] + 1
    after = truth['prearm'][landed:] == 1
    assert np.any(after), 'pre-arm bit clear after landing'
    mode = run['after']
    assert mode == 'LOITER', mode
    print(f'PX4 after landing: mode {mode}, pre-arm bit set again '
          f'(px4_setpoints {PX4_SETPOINTS or "velocity (default)"})')
    assert figures['peak'] < 0.6, figures['peak']
    assert figures['rms'] < 0.3, figures['rms']
    assert figures['end'] < 0.35, figures['end']
