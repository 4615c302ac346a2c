"""The pre-flight rules of ``formation fly`` (plain module, no ROS)."""

from dataclasses import dataclass, replace
import math

from formation_core.model import Room
from ground_station.preflight import check_drone, check_team, inside, MIN_BATTERY, summary
import pytest

ROOM = Room()   # 7 x 16 x 6 m
HOME = (1.0, 2.0, 0.0)


@dataclass(frozen=True)
class State:
    """The VehicleState fields the rules read."""

    connected: bool = True
    armed: bool = False
    ready: bool = True
    not_ready_reason: str = ''
    battery_remaining: int = 90
    battery_voltage: float = 16.4
    message: str = ''


def test_a_connected_ready_charged_drone_in_the_room_passes():
    assert check_drone('d', State(), HOME, ROOM) is None
    assert check_drone('d', State(battery_remaining=MIN_BATTERY), HOME, ROOM) is None


@pytest.mark.parametrize(('state', 'position', 'kwargs', 'reason'), [
    (None, HOME, {}, 'not connected (no state from mavlink_bridge)'),
    (State(connected=False, message='link lost'), HOME, {}, 'not connected (link lost)'),
    (State(), HOME, {'state_age': 5.0}, 'not connected (last bridge state 5.0 s old)'),
    (State(armed=True), HOME, {}, 'already armed'),
    (State(ready=False, not_ready_reason='PreArm: EKF3 waiting for GPS config data'), HOME, {},
     'not ready: PreArm: EKF3 waiting for GPS config data'),
    (State(ready=False), HOME, {}, 'not ready: the autopilot gives no reason'),
    # a low battery is the plainer reason when the autopilot's prearm check refuses it too
    (State(ready=False, not_ready_reason='PreArm: Battery 1 below minimum arming voltage',
           battery_remaining=10), HOME, {}, 'battery 10 % < 50 %'),
    (State(), None, {}, 'no UWB position'),
    (State(), HOME, {'position_age': 3.0}, 'UWB position 3.0 s old'),
    (State(), (7.5, 2.0, 0.0), {}, 'outside the room: UWB position (7.50, 2.00, 0.00) m'),
    (State(), (1.0, 2.0, -0.5), {}, 'outside the room'),
    (State(), (1.0, math.nan, 0.0), {}, 'outside the room'),
    (State(battery_remaining=20), HOME, {}, 'battery 20 % < 50 % (--min-battery)'),
    (State(battery_remaining=60), HOME, {'min_battery': 70.0}, 'battery 60 % < 70 %'),
    (State(battery_voltage=14.0), HOME, {'min_voltage': 14.8},
     'battery 14.00 V < 14.8 V (--min-voltage)'),
    (State(battery_remaining=-1), HOME, {},
     'battery charge unknown (16.40 V reported, no --min-voltage to judge it)'),
    (State(battery_remaining=-1, battery_voltage=math.nan), HOME, {'min_voltage': 14.8},
     'battery charge unknown (neither percent nor voltage reported)'),
])
def test_each_rule_refuses_with_its_reason(state, position, kwargs, reason):
    assert reason in check_drone('d', state, position, ROOM, **kwargs)


def test_an_unknown_charge_passes_on_its_voltage_only():
    state = State(battery_remaining=-1, battery_voltage=15.2)
    assert check_drone('d', state, HOME, ROOM, min_voltage=14.8) is None
    assert 'battery 15.20 V < 15.5 V' in check_drone('d', state, HOME, ROOM, min_voltage=15.5)


def test_uwb_noise_under_the_floor_is_inside_but_not_beyond_the_walls():
    assert inside((1.0, 2.0, -0.1), ROOM)
    assert not inside((1.0, 2.0, -0.4), ROOM)
    assert not inside((-0.01, 2.0, 0.0), ROOM)
    assert not inside((1.0, 2.0, 6.1), ROOM)


def test_the_team_check_names_every_drone_that_may_not_fly_in_one_line():
    names = ['a', 'b', 'c']
    states = {'a': State(), 'b': replace(State(), battery_remaining=10)}
    positions = {'a': HOME, 'b': HOME, 'c': HOME}
    problems = check_team(names, states, positions, ROOM)
    assert [p.drone for p in problems] == ['b', 'c']
    line = summary(problems)
    assert line == ('pre-flight check failed: b: battery 10 % < 50 % (--min-battery); '
                    'c: not connected (no state from mavlink_bridge)')
    assert '\n' not in line
    assert check_team(['a'], states, positions, ROOM) == []
    assert check_team(['a'], states, positions, ROOM, position_ages={'a': 9.0})[0].reason \
        == 'UWB position 9.0 s old'
