"""The simulated autopilots behave like ArduPilot Copter / PX4 where the bridge depends on it.

Pure tests: the team physics with the autopilot logic, driven with MAVLink message objects but
no link; simulated time.
"""

import math

from flight_sim.autopilot import (ACCEPTED, AutopilotConfig, DENIED, FAILED, IN_AIR, LANDING,
                                  ON_GROUND, TAKEOFF, UNSUPPORTED)
from flight_sim.dynamics import DynamicsConfig
from flight_sim.simulator import TeamPhysics
from formation_core import mavlink as mav
from formation_core.mavlink import mavlink
from formation_core.ned import enu_euler_to_ned, enu_to_ned, wrap_angle
import numpy as np
import pytest

NAN = math.nan
CALM = DynamicsConfig(downwash_accel=0.0)


class Flight:
    """One simulated vehicle and a clock."""

    def __init__(self, kind='ardupilot', home=(1.0, 2.0, 0.0), yaw=0.0, dynamics=CALM,
                 external_nav=False, **config):
        config.setdefault('ready_delay', 0.0)
        self.physics = TeamPhysics([home], 0.0, AutopilotConfig(autopilot=kind, **config),
                                   dynamics, yaws=[yaw], max_step=0.02,
                                   external_nav=[external_nav])
        self.pilot = self.physics.autopilots[0]
        self.now = 0.0

    @property
    def position(self):
        return self.physics.position[0].copy()

    @property
    def velocity(self):
        return self.physics.velocity[0].copy()

    def run(self, seconds, dt=0.02, each=None):
        for _ in range(int(round(seconds / dt))):
            if each is not None:
                each()
            self.now += dt
            self.physics.advance(self.now)

    def command(self, command, *params):
        params = list(params) + [0.0] * (7 - len(params))
        return self.pilot.command(command, params, self.now, self.position, self.velocity)

    def mode(self, name):
        kind = self.pilot.kind
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, *mav.set_mode_params(kind, name))

    def arm(self):
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def takeoff(self, altitude):
        return self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, altitude)

    def setpoint(self, type_mask=mav.ACCELERATION_ONLY, acceleration=(0.0, 0.0, 0.0),
                 velocity=(0.0, 0.0, 0.0), position=(0.0, 0.0, 0.0),
                 frame=mavlink.MAV_FRAME_LOCAL_NED, yaw=0.0, yaw_rate=0.0):
        msg = mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, frame, type_mask, *position, *velocity, *acceleration, yaw, yaw_rate)
        return self.pilot.setpoint(msg, self.now, self.position, self.velocity)

    def fly(self, altitude=1.0):
        assert self.mode(self.pilot.setpoint_mode if self.pilot.kind == mav.AUTOPILOT_ARDUPILOT
                         else 'LOITER') == ACCEPTED
        assert self.arm() == ACCEPTED
        if self.pilot.kind == mav.AUTOPILOT_PX4:
            altitude += self.pilot.config.home_amsl
        assert self.takeoff(altitude) == ACCEPTED
        self.run(8.0)
        assert self.pilot.landed_state == IN_AIR


def test_starts_disarmed_on_the_ground():
    flight = Flight()
    flight.run(1.0)
    assert not flight.pilot.armed and flight.pilot.landed_state == ON_GROUND
    np.testing.assert_allclose(flight.position, [1.0, 2.0, 0.0])


def test_takeoff_climbs_at_limited_speed_and_holds():
    flight = Flight(takeoff_speed=0.5)
    flight.mode('GUIDED')
    flight.arm()
    assert flight.takeoff(1.5) == ACCEPTED
    assert flight.pilot.landed_state == TAKEOFF
    peak = []
    flight.run(6.0, each=lambda: peak.append(flight.velocity[2]))
    assert max(peak) <= 0.5 * 1.15
    assert flight.pilot.landed_state == IN_AIR
    flight.run(3.0)
    assert flight.position[2] == pytest.approx(1.5, abs=0.06)
    np.testing.assert_allclose(flight.position[:2], [1.0, 2.0], atol=0.01)


@pytest.mark.parametrize('prepare, why', [
    (lambda f: f.arm(), 'not GUIDED'),
    (lambda f: f.mode('GUIDED'), 'not armed'),
])
def test_ardupilot_takeoff_needs_guided_and_armed(prepare, why):
    flight = Flight()
    prepare(flight)
    assert flight.takeoff(1.0) == FAILED, why
    assert flight.pilot.messages


def test_takeoff_is_complete_when_its_target_arrives_while_the_vehicle_still_climbs():
    # ModeGuided: landed_state TAKEOFF until AC_AutoTakeoff's target reaches the height, then
    # IN_AIR with the vehicle (a slow inner loop here) not there yet
    flight = Flight(takeoff_speed=0.5, dynamics=DynamicsConfig(downwash_accel=0.0, lag=0.3))
    flight.mode('GUIDED')
    flight.arm()
    flight.takeoff(1.5)
    states = []
    flight.run(8.0, each=lambda: states.append(
        (flight.pilot.landed_state, flight.position[2], flight.velocity[2])))
    first = next(s for s in states if s[0] == IN_AIR)
    assert all(s[0] == TAKEOFF for s in states[:states.index(first)])
    assert abs(first[2]) > 0.1                                          # still moving
    assert all(s[0] == IN_AIR for s in states[states.index(first):])
    assert flight.position[2] == pytest.approx(1.5, abs=0.05)


@pytest.mark.parametrize('kind', ['ardupilot', 'px4'])
def test_a_setpoint_during_the_takeoff_overrides_it_on_ardupilot_only(kind):
    flight = Flight(kind)
    if kind == 'ardupilot':
        flight.mode('GUIDED')
    flight.arm()
    flight.takeoff(1.5 + (flight.pilot.config.home_amsl if kind == 'px4' else 0.0))
    flight.run(1.0)
    assert flight.pilot.landed_state == TAKEOFF
    taken = flight.setpoint(acceleration=(0.0, 0.0, 0.0))
    if kind == 'px4':                # TAKEOFF is not OFFBOARD: the takeoff goes on
        assert not taken and flight.pilot.landed_state == TAKEOFF
        return
    height = flight.position[2]
    assert taken and flight.pilot.landed_state == IN_AIR and flight.pilot.control == 'setpoint'
    flight.run(4.0, each=lambda: flight.setpoint(mav.VELOCITY_ONLY))     # brake: stop there
    assert flight.position[2] < height + 0.3 < 1.5


def test_takeoff_before_the_ekf_is_ready_fails_after_a_successful_arm():
    flight = Flight(ready_delay=5.0)
    flight.mode('GUIDED')
    assert not mav.ekf_ready(flight.pilot.ekf_flags(flight.now))
    assert flight.pilot.gps_fix(flight.now) < mav.GPS_FIX_REQUIRED
    assert flight.arm() == ACCEPTED
    assert flight.takeoff(1.0) == FAILED
    flight.run(5.1)
    assert mav.ekf_ready(flight.pilot.ekf_flags(flight.now))
    assert flight.takeoff(1.0) == ACCEPTED


def test_acceleration_is_integrated_into_a_velocity_target():
    flight = Flight()
    flight.fly()
    start = flight.position
    north = enu_to_ned([0.0, 0.6, 0.0])
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=north))
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=(0.0, 0.0, 0.0)))
    # zero acceleration keeps the speed reached (about 0.6 m/s north), it does not brake
    assert flight.velocity[1] == pytest.approx(0.6, abs=0.1)
    assert flight.position[1] - start[1] > 0.6
    assert abs(flight.position[0] - start[0]) < 0.02


def test_zero_vertical_acceleration_keeps_the_climb_rate():
    flight = Flight()
    flight.fly()
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=(0.0, 0.0, -0.3)))   # up
    climb = flight.velocity[2]
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=(0.0, 0.0, 0.0)))
    assert climb > 0.2 and flight.velocity[2] == pytest.approx(climb, abs=0.08)


def test_the_last_setpoint_acts_for_guid_timeout_then_brake_and_hold():
    flight = Flight(guid_timeout=3.0)
    flight.fly()
    east = enu_to_ned([0.5, 0.0, 0.0])
    flight.run(0.5, each=lambda: flight.setpoint(acceleration=east))
    flight.run(2.5)                                     # silent, < GUID_TIMEOUT
    assert flight.velocity[0] > 1.2                     # still accelerating east
    assert not any('timeout' in text for _, text in flight.pilot.messages)
    flight.run(4.0)
    assert any('timeout' in text for _, text in flight.pilot.messages)
    assert np.linalg.norm(flight.velocity) < 0.05       # braked
    held = flight.position
    flight.run(2.0)
    np.testing.assert_allclose(flight.position, held, atol=0.05)


def test_zero_velocity_target_brakes_at_once():
    flight = Flight()
    flight.fly()
    east = enu_to_ned([1.0, 0.0, 0.0])
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=east))
    assert flight.velocity[0] > 0.7
    flight.run(2.0, each=lambda: flight.setpoint(mav.VELOCITY_ONLY))
    assert np.linalg.norm(flight.velocity) < 0.05


@pytest.mark.parametrize('mask', [mav.ACCELERATION_ONLY | mav.MASK_FORCE,
                                  mav.MASK_VELOCITY | mav.MASK_YAW | mav.MASK_YAW_RATE])
def test_force_or_position_with_acceleration_is_refused_with_a_hold(mask):
    flight = Flight()
    flight.fly()
    flight.run(0.5, each=lambda: flight.setpoint(acceleration=(0.0, 1.0, 0.0)))
    assert not flight.setpoint(mask, acceleration=(0.0, 1.0, 0.0))
    assert flight.pilot.control == 'hold'
    flight.run(2.0)
    assert np.linalg.norm(flight.velocity) < 0.05


def test_setpoints_act_only_in_the_air_in_guided():
    flight = Flight()
    flight.mode('GUIDED')
    flight.arm()
    assert not flight.setpoint(acceleration=(0.0, 0.0, -3.0))          # on the ground
    flight.takeoff(1.0)
    flight.run(6.0)
    flight.mode('LOITER')
    assert not flight.setpoint(acceleration=(3.0, 0.0, 0.0))           # not GUIDED
    flight.mode('GUIDED')
    assert flight.setpoint(acceleration=(3.0, 0.0, 0.0))
    assert flight.pilot.echo.type_mask == mav.ACCELERATION_ONLY


def test_non_finite_targets_are_ignored():
    flight = Flight()
    flight.fly()
    assert not flight.setpoint(acceleration=(NAN, 0.0, 0.0))
    assert flight.pilot.control == 'hold'


def test_body_frame_acceleration_follows_the_heading():
    flight = Flight()
    flight.pilot.yaw = math.pi / 2                       # facing north
    flight.fly()
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=(0.5, 0.0, 0.0),
                                                 frame=mavlink.MAV_FRAME_BODY_NED))
    assert flight.velocity[1] > 0.35 and abs(flight.velocity[0]) < 0.05


def _ned_yaw(enu_yaw):
    return enu_euler_to_ned(0.0, 0.0, enu_yaw)[2]


@pytest.mark.parametrize('kind', ['ardupilot', 'px4'])
@pytest.mark.parametrize('start, goal', [(0.3, 1.5), (3.0, -3.0)])     # -3.0: through +-pi
def test_a_given_yaw_is_turned_to_at_a_limited_rate_and_held(kind, start, goal):
    flight = Flight(kind, yaw=start, max_yaw_rate=math.radians(60.0))
    flight.fly()
    if kind == 'px4':
        flight.setpoint(mav.VELOCITY_YAW, yaw=_ned_yaw(start))
        assert flight.mode('OFFBOARD') == ACCEPTED
    assert flight.pilot.yaw == pytest.approx(start)               # takeoff kept the heading
    headings = []
    east = enu_to_ned([0.3, 0.0, 0.0])

    def push():
        assert flight.setpoint(mav.ACCELERATION_YAW, acceleration=east, yaw=_ned_yaw(goal))
        headings.append(flight.pilot.yaw)
    flight.run(3.0, each=push)
    steps = np.abs(wrap_angle(np.diff(headings)))
    assert steps.max() <= math.radians(60.0) * 0.02 + 1e-9           # rate-limited...
    assert abs(wrap_angle(goal - headings[5])) > 0.1                  # ...so it takes time
    if abs(start) > 2.5:                                              # the short way round
        assert np.all(np.abs(headings) > 2.5)
    assert flight.pilot.yaw == pytest.approx(goal, abs=1e-6)
    assert flight.physics.attitude[0, 2] == pytest.approx(goal, abs=1e-6)   # ATTITUDE says so
    flight.run(2.0, each=lambda: flight.setpoint(mav.VELOCITY_YAW, yaw=_ned_yaw(goal)))
    assert flight.pilot.yaw == pytest.approx(goal, abs=1e-6)        # the brake keeps it


def test_ardupilot_turns_the_nose_to_the_travel_direction_when_yaw_is_ignored():
    # ArduCopter GUIDED with yaw and yaw rate ignored: WP_YAW_BEHAVIOR (default: face travel)
    flight = Flight(yaw=0.0)                          # facing east
    flight.fly()
    north = enu_to_ned([0.0, 0.8, 0.0])
    flight.run(0.3, each=lambda: flight.setpoint(acceleration=north))
    assert flight.pilot.yaw == pytest.approx(0.0)     # slower than yaw_travel_speed: kept
    flight.run(3.0, each=lambda: flight.setpoint(acceleration=north))
    assert flight.velocity[1] > 1.0
    assert flight.pilot.yaw == pytest.approx(math.pi / 2, abs=0.02)     # nose north


def test_px4_keeps_its_heading_when_yaw_is_ignored():
    flight = Flight('px4', yaw=0.4)
    flight.fly()
    flight.setpoint(mav.VELOCITY_ONLY)
    assert flight.mode('OFFBOARD') == ACCEPTED
    north = enu_to_ned([0.0, 0.8, 0.0])
    flight.run(3.0, each=lambda: flight.setpoint(acceleration=north))
    assert flight.velocity[1] > 1.0 and flight.pilot.yaw == pytest.approx(0.4)


def test_a_yaw_rate_turns_at_that_rate():
    flight = Flight(yaw=0.0)
    flight.fly()
    mask = mav.MASK_POSITION | mav.MASK_VELOCITY | mav.MASK_YAW     # acceleration + yaw rate
    flight.run(1.0, each=lambda: flight.setpoint(mask, yaw_rate=-0.5))   # NED -0.5: to the left
    assert flight.pilot.yaw == pytest.approx(0.5, abs=0.03)


def test_land_descends_touches_down_and_disarms():
    flight = Flight(land_speed=0.5, land_disarm_delay=1.0)
    flight.fly(1.0)
    assert flight.command(mavlink.MAV_CMD_NAV_LAND) == ACCEPTED
    assert flight.pilot.landed_state == LANDING and flight.pilot.mode == 'LAND'
    speeds = []
    flight.run(5.0, each=lambda: speeds.append(-flight.velocity[2]))
    assert max(speeds) <= 0.5 * 1.2
    assert flight.pilot.landed_state == ON_GROUND
    assert flight.position[2] == pytest.approx(0.0)
    assert not flight.pilot.armed


def test_disarm_in_the_air_is_refused():
    flight = Flight()
    flight.fly()
    assert flight.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0) == FAILED
    assert flight.pilot.armed


def test_an_armed_vehicle_left_on_the_ground_disarms():
    flight = Flight(disarm_delay=2.0)
    flight.mode('GUIDED')
    flight.arm()
    flight.run(2.5)
    assert not flight.pilot.armed


def test_unknown_commands_and_modes():
    flight = Flight()
    assert flight.command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500) == UNSUPPORTED
    assert flight.command(mavlink.MAV_CMD_DO_SET_MODE, 1.0, 3.0) == FAILED       # AUTO
    assert flight.pilot.mode == 'STABILIZE'


@pytest.mark.parametrize('action, mode', [(None, 'RTL'), (0, 'RTL'), (3, 'RTL'), (4, 'LAND'),
                                          (5, 'LOITER')])
def test_px4_offboard_needs_a_stream_and_on_loss_does_com_obl_rc_act(action, mode):
    flight = Flight('px4', offboard_loss_timeout=1.0, home=(1.0, 2.0, 0.0))
    if action is not None:
        assert flight.pilot.params.set('COM_OBL_RC_ACT', action) is None
    flight.fly()
    assert flight.pilot.mode == 'LOITER'
    assert flight.mode('OFFBOARD') == DENIED
    flight.setpoint(mav.VELOCITY_ONLY)
    assert flight.mode('OFFBOARD') == ACCEPTED
    east = enu_to_ned([0.4, 0.0, 0.0])
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=east))
    assert flight.velocity[0] > 0.2
    flight.run(0.9)
    assert flight.pilot.mode == 'OFFBOARD'
    flight.run(0.3)
    # Position (0, the default) needs RC: PX4 does NAV_RCL_ACT, Return (as seen on SITL)
    assert flight.pilot.mode == mode
    assert any('offboard signal lost' in text for _, text in flight.pilot.messages)
    flight.run(3.0)
    if mode == 'LOITER':
        assert np.linalg.norm(flight.velocity) < 0.05
        assert flight.pilot.landed_state == IN_AIR
    else:
        flight.run(12.0)
        assert flight.pilot.landed_state == ON_GROUND
        if mode == 'RTL':                     # home, then down
            np.testing.assert_allclose(flight.position[:2], [1.0, 2.0], atol=0.25)


def test_px4_offboard_sticks_after_landing_and_fails_the_prearm_checks():
    flight = Flight('px4')
    flight.fly()
    flight.setpoint(mav.VELOCITY_ONLY)
    assert flight.mode('OFFBOARD') == ACCEPTED
    flight.run(2.0, each=lambda: flight.setpoint(mav.VELOCITY_ONLY))
    flight.command(mavlink.MAV_CMD_NAV_LAND)
    assert flight.pilot.mode == 'LAND'
    flight.run(8.0, each=lambda: flight.setpoint(mav.VELOCITY_ONLY))
    assert not flight.pilot.armed and flight.pilot.mode == 'OFFBOARD'
    assert 'Offboard' in flight.pilot.prearm_failure(flight.now)
    assert flight.arm() == DENIED
    assert flight.mode('LOITER') == ACCEPTED
    assert flight.pilot.prearm_failure(flight.now) is None and flight.arm() == ACCEPTED


def test_px4_takeoff_altitude_is_amsl_and_arming_waits_for_the_estimator():
    flight = Flight('px4', ready_delay=1.0, home_amsl=400.0)
    assert flight.arm() == DENIED
    flight.run(1.0)
    assert flight.arm() == ACCEPTED
    assert flight.takeoff(401.2) == ACCEPTED and flight.pilot.mode == 'TAKEOFF'
    flight.run(8.0)
    assert flight.pilot.mode == 'LOITER' and flight.pilot.landed_state == IN_AIR
    # the navigator ends the takeoff within its acceptance and holds where it stops: short
    # of the height, as PX4 SITL stopped 0.3-0.5 m short
    assert 1.2 - 0.5 < flight.position[2] < 1.2 - 0.25


def test_px4_acceleration_is_fed_forward_without_feedback():
    flight = Flight('px4')
    flight.fly()
    flight.setpoint(mav.VELOCITY_ONLY)
    flight.mode('OFFBOARD')
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=(0.0, 0.0, 0.0)))
    # no velocity loop: a push is not corrected
    flight.physics.dynamics.velocity[0, 0] = 0.3
    flight.run(1.0, each=lambda: flight.setpoint(acceleration=(0.0, 0.0, 0.0)))
    assert flight.velocity[0] == pytest.approx(0.3 * math.exp(-0.1), abs=0.05)


@pytest.mark.parametrize('kwargs', [{'autopilot': 'inav'}, {'guid_timeout': 0.0},
                                    {'ready_delay': -1.0}, {'home_amsl': math.inf}])
def test_bad_autopilot_configs(kwargs):
    with pytest.raises(ValueError):
        AutopilotConfig(**kwargs)


def test_a_drone_flown_under_another_sags_in_its_downwash():
    def hover(homes, downwash):
        physics = TeamPhysics(homes, 0.0, AutopilotConfig(ready_delay=0.0, takeoff_speed=1.0),
                              DynamicsConfig(downwash_accel=downwash), max_step=0.02)
        now = 0.0
        for pilot, height in zip(physics.autopilots, (1.0, 2.5)):
            position, velocity = physics.position[pilot.index], physics.velocity[pilot.index]
            pilot.set_mode('GUIDED', now, position, velocity)
            pilot.arm(now)
            pilot.takeoff(height, now, position)
        for _ in range(400):
            now += 0.02
            physics.advance(now)
        return physics.position.copy()

    stacked = [[1.0, 1.0, 0.0], [1.2, 1.0, 0.0]]          # 0.2 m apart, 1.5 m above
    apart = [[1.0, 1.0, 0.0], [4.0, 1.0, 0.0]]
    sag = 1.0 - hover(stacked, 3.0)[0, 2]
    assert sag > 0.2
    assert abs(1.0 - hover(apart, 3.0)[0, 2]) < 0.02
    assert abs(1.0 - hover(stacked, 0.0)[0, 2]) < 0.02


# --- failsafes and the indoor position source (MAVLINK_NOTES: ArduCopter SITL, GPS disabled) --
def _push(flight, east=0.5, seconds=2.0):
    """Fly on an open-loop east acceleration, then go silent; the speed over the next 4 s."""
    push = enu_to_ned([east, 0.0, 0.0])
    flight.run(seconds, each=lambda: flight.setpoint(acceleration=push))
    speeds = []
    flight.run(4.0, each=lambda: speeds.append(np.linalg.norm(flight.velocity)))
    return np.array(speeds)


@pytest.mark.parametrize('timeout', [3.0, 0.5])
def test_guid_timeout_is_a_parameter_and_the_last_setpoint_acts_that_long(timeout):
    flight = Flight()
    flight.fly()
    assert flight.pilot.params['GUID_TIMEOUT'] == 3.0          # ArduCopter's default
    assert flight.pilot.params.set('GUID_TIMEOUT', timeout) is None
    speeds = _push(flight)
    peak = int(np.argmax(speeds)) * 0.02
    if timeout == 3.0:       # SITL: kept accelerating to 2.56 m/s
        assert speeds.max() > 2.0 and peak > 2.5
    else:                    # SITL: peak 0.7 s after the last message, about 0 at 2 s
        assert speeds.max() < 1.5 and 0.4 < peak < 1.0
        assert speeds[int(2.0 / 0.02)] < 0.15
    assert flight.pilot.mode == 'GUIDED'


def test_guid_timeout_below_0_1_s_acts_as_0_1_s():
    flight = Flight()
    assert flight.pilot.params.set('GUID_TIMEOUT', 0.0) is None
    assert flight.pilot.guid_timeout == pytest.approx(0.1)


def test_gcs_failsafe_lands_after_its_timeout_and_the_mode_stays_land():
    flight = Flight()
    params = flight.pilot.params
    assert params.set('FS_GCS_ENABLE', 5) is None and params.set('FS_GCS_TIMEOUT', 2.0) is None
    flight.fly()
    flight.run(5.0)                                 # no GCS heartbeat ever: never triggers
    assert flight.pilot.mode == 'GUIDED' and flight.pilot.landed_state == IN_AIR
    flight.pilot.gcs_heartbeat(flight.now, 9)      # not MAV_GCS_SYSID (255): ignored
    flight.run(3.0)
    assert flight.pilot.mode == 'GUIDED'
    flight.pilot.gcs_heartbeat(flight.now, 255)
    last = flight.now
    flight.run(1.9)
    assert flight.pilot.mode == 'GUIDED'
    flight.run(0.3)
    assert flight.pilot.mode == 'LAND' and flight.now - last < 2.3
    assert any('GCS Failsafe' in text for _, text in flight.pilot.messages)
    flight.pilot.gcs_heartbeat(flight.now, 255)    # the ground station is back
    flight.run(10.0, each=lambda: flight.pilot.gcs_heartbeat(flight.now, 255))
    assert flight.pilot.mode == 'LAND' and not flight.pilot.armed       # stays LAND
    assert flight.pilot.landed_state == ON_GROUND


def test_px4_link_loss_does_nav_dll_act():
    flight = Flight('px4')
    params = flight.pilot.params
    assert params.set('NAV_DLL_ACT', 3) is None and params.set('COM_DL_LOSS_T', 2) is None
    flight.fly()
    flight.pilot.gcs_heartbeat(flight.now, 255)
    flight.run(2.3)
    assert flight.pilot.mode == 'LAND'


def _indoor(kind='ardupilot', **config):
    config.setdefault('ekf_start_time', 1.0)
    return Flight(kind, external_nav=True, **config)


def _feed(flight, seconds, rate=30.0, velocity=False):
    """External positions at ``rate`` while the simulation runs."""
    state = {'next': flight.now}

    def each():
        if flight.now >= state['next'] - 1e-9:
            flight.pilot.external_position(flight.now, int(flight.now * 1e6), velocity)
            state['next'] += 1.0 / rate
    flight.run(seconds, each=each)


def test_an_indoor_vehicle_is_ready_only_with_positions_and_an_origin():
    flight = _indoor()
    flight.run(2.0)
    pilot = flight.pilot
    assert pilot.gps_fix(flight.now) == mavlink.GPS_FIX_TYPE_NO_GPS      # streamed, fix 0
    assert pilot.prearm_failure(flight.now) == 'PreArm: Need Position Estimate'
    assert mav.ekf_ready(pilot.ekf_flags(flight.now)) is False
    assert not pilot.local_position_valid(flight.now)
    assert flight.mode('GUIDED') == ACCEPTED          # GUIDED with no position at all
    assert flight.arm() == FAILED and not pilot.armed
    _feed(flight, 1.0)
    assert pilot.local_position_valid(flight.now)
    # EKF flags look ready before the origin exists: not a ready test
    assert mav.ekf_ready(pilot.ekf_flags(flight.now))
    assert pilot.prearm_failure(flight.now) == 'PreArm: AHRS: waiting for home'
    assert not pilot.prearm_passing(flight.now) and flight.arm() == FAILED
    assert not pilot.home_known(flight.now)
    assert pilot.set_origin(flight.now, 473977420, 85455940, 400000)
    assert pilot.prearm_passing(flight.now) and pilot.home_known(flight.now)
    assert flight.arm() == ACCEPTED


def test_the_origin_and_positions_are_lost_while_the_ekf_starts_and_samples_need_20_ms():
    flight = _indoor(ekf_start_time=3.0)
    pilot = flight.pilot
    flight.run(1.0)
    assert not pilot.set_origin(flight.now, 473977420, 85455940, 400000)
    assert not pilot.external_position(flight.now, 1_000_000)
    assert pilot.origin is None and pilot.counts['origin_lost'] == 1
    flight.run(2.5)
    assert pilot.set_origin(flight.now, 473977420, 85455940, 400000)
    assert not pilot.set_origin(flight.now, 1, 2, 3)           # cannot be moved
    assert pilot.external_position(flight.now, 4_000_000)
    assert not pilot.external_position(flight.now, 4_015_000)   # 15 ms later: dropped
    assert pilot.external_position(flight.now, 4_020_000)
    assert pilot.counts['ext_nav'] == 2 and pilot.counts['ext_nav_dropped'] == 2


def test_a_position_outage_triggers_the_ekf_failsafe_and_the_mode_stays_land():
    flight = _indoor(ext_nav_timeout=2.0)
    flight.run(1.2)
    flight.pilot.set_origin(flight.now, 473977420, 85455940, 400000)
    _feed(flight, 0.5)
    assert flight.mode('GUIDED') == ACCEPTED and flight.arm() == ACCEPTED
    assert flight.takeoff(1.0) == ACCEPTED
    _feed(flight, 6.0)
    assert flight.pilot.landed_state == IN_AIR
    flight.run(1.5)                                    # 1.5 s outage: nothing changes
    assert flight.pilot.mode == 'GUIDED'
    flight.run(1.6)                                    # > 2 s + ekf_failsafe_delay
    assert flight.pilot.mode == 'LAND'
    assert any('EKF Failsafe' in text for _, text in flight.pilot.messages)
    _feed(flight, 8.0)                                 # positions back: still LAND
    assert flight.pilot.mode == 'LAND' and flight.pilot.landed_state == ON_GROUND


def test_a_mode_set_while_ardupilot_boots_is_acked_then_lost():
    flight = Flight(boot_time=1.5)
    flight.run(0.5)
    assert flight.mode('GUIDED') == ACCEPTED and flight.pilot.mode == 'GUIDED'
    flight.run(1.2)
    assert flight.pilot.mode == 'STABILIZE'
    assert any('ArduPilot Ready' in text for _, text in flight.pilot.messages)
    assert flight.mode('GUIDED') == ACCEPTED
    flight.run(2.0)
    assert flight.pilot.mode == 'GUIDED'
