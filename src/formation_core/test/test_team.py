import textwrap

from formation_core.model import Limits, Room, Vehicle
from formation_core.team import default_team, load_team, parse_team, TeamConfigError
import pytest

GOOD = textwrap.dedent("""\
    drones:
      - {name: drone_0, mavlink_url: 'udpout:127.0.0.1:14600', home: [1.0, 2.0, 0.0]}
      - {name: drone_1, mavlink_url: 'udpout:127.0.0.1:14601', sysid: 7}
    vehicle: {radius: 1.0}
    limits: {v_h: 0.8}
    room: {x: [0, 10]}
    parameters:
      rpt_controller: {k_s: 50.0}
    """)


def test_load_good_file(tmp_path):
    path = tmp_path / 'team.yaml'
    path.write_text(GOOD)
    team = load_team(path)
    assert team.names == ['drone_0', 'drone_1']
    assert team.drone('drone_0').home == (1.0, 2.0, 0.0)
    assert [d.sysid for d in team.drones] == [1, 7]
    assert team.vehicle == Vehicle(radius=1.0, half_height=1.0)
    assert team.limits == Limits(v_h=0.8)
    assert team.room == Room(x_max=10.0)
    assert team.parameters == {'rpt_controller': {'k_s': 50.0}}
    with pytest.raises(KeyError, match='drone_9'):
        team.drone('drone_9')


def test_defaults_when_sections_are_missing():
    team = parse_team({'drones': [{'name': 'a', 'mavlink_url': 'tcp:127.0.0.1:5760'}]})
    assert (team.vehicle, team.limits, team.room) == (Vehicle(), Limits(), Room())


def test_default_team():
    team = default_team(3)
    assert team.names == ['drone_0', 'drone_1', 'drone_2']
    assert team.drones[2].mavlink_url == 'udpout:127.0.0.1:14602'
    assert team.drones[2].sysid == 3


@pytest.mark.parametrize(('data', 'message'), [
    ({}, "missing field 'drones'"),
    ({'drones': []}, 'non-empty list'),
    ({'drones': [{'mavlink_url': 'x'}]}, r"drones\[0\]: missing field 'name'"),
    ({'drones': [{'name': 'a'}]}, r"drones\[0\]: missing field 'mavlink_url'"),
    ({'drones': [{'name': '0bad', 'mavlink_url': 'x'}]}, 'not a valid drone name'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'sysid': 300}]}, r'sysid: expected an integer'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x'}, {'name': 'a', 'mavlink_url': 'y'}]},
     r'drones\[1\].name: .a. is also used by'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'home': [50, 1, 0]}]}, 'outside the room'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'colour': 'red'}]}, 'unknown field'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x'}], 'vehicle': {'radius': -1}}, 'vehicle'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x'}], 'limits': {'v_h': 'fast'}},
     'limits.v_h: expected a finite number'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x'}], 'room': {'z': [6, 0]}}, 'room'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x'}], 'teem': {}}, 'unknown section'),
])
def test_bad_configs_name_the_field(data, message):
    with pytest.raises(TeamConfigError, match=message):
        parse_team(data, 'team.yaml')


def test_unreadable_files(tmp_path):
    with pytest.raises(TeamConfigError, match='cannot read team config'):
        load_team(tmp_path / 'missing.yaml')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('drones: [\n')
    with pytest.raises(TeamConfigError, match='not valid YAML'):
        load_team(broken)


def test_safety_margin_extends_the_planning_radius():
    team = parse_team({'drones': [{'name': 'a', 'mavlink_url': 'x'}],
                       'vehicle': {'radius': 0.75, 'safety_margin': 0.15}})
    assert team.vehicle == Vehicle(0.75, 1.0)
    assert team.planning_vehicle.radius == pytest.approx(0.9)
    assert parse_team({'drones': [{'name': 'a', 'mavlink_url': 'x'}]}).planning_vehicle == \
        Vehicle()
    with pytest.raises(TeamConfigError, match='safety_margin must be >= 0'):
        parse_team({'drones': [{'name': 'a', 'mavlink_url': 'x'}],
                    'vehicle': {'safety_margin': -0.1}})


def _team(*drones, vehicle=None):
    data = {'drones': [dict(d) for d in drones]}
    if vehicle:
        data['vehicle'] = vehicle
    return data


@pytest.mark.parametrize(('data', 'message'), [
    # homes closer than the safety distance: 2 x (0.75 + 0.15) = 1.80 m
    (_team({'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14600', 'home': [1.0, 2.0, 0.0]},
           {'name': 'b', 'mavlink_url': 'udpout:127.0.0.1:14601', 'home': [1.8, 2.0, 0.0]},
           vehicle={'radius': 0.75, 'safety_margin': 0.15}),
     r'drones\[1\].home: 0.80 m from drones\[0\].home, closer than the safety distance 1.80 m'),
    # the same port on this machine, whatever the direction or the spelling of the host
    (_team({'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14600'},
           {'name': 'b', 'mavlink_url': 'udpout:127.0.0.1:14600'}),
     r'drones\[1\].mavlink_url: udpout:127.0.0.1:14600 uses the port 14600 on this machine of '
     r'drones\[0\]'),
    (_team({'name': 'a', 'mavlink_url': 'udpout:localhost:14600'},
           {'name': 'b', 'mavlink_url': 'udpin:0.0.0.0:14600'}),
     'uses the port 14600 on this machine'),
    (_team({'name': 'a', 'mavlink_url': 'serial:/dev/ttyACM0:921600'},
           {'name': 'b', 'mavlink_url': '/dev/ttyACM0:57600'}),
     'uses the serial device /dev/ttyACM0'),
    (_team({'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14600', 'sysid': 4},
           {'name': 'b', 'mavlink_url': 'udpout:127.0.0.1:14601', 'sysid': 4}),
     r'drones\[1\].sysid: 4 is also used by drones\[0\]'),
])
def test_the_team_as_a_whole_is_checked_at_load_time(tmp_path, data, message):
    import yaml
    with pytest.raises(TeamConfigError, match=message):
        parse_team(data)
    path = tmp_path / 'team.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(TeamConfigError) as caught:
        load_team(path)
    text = str(caught.value)
    assert text.startswith(str(path)) and '\n' not in text


def test_separate_endpoints_and_homes_far_enough_apart_are_accepted():
    team = parse_team(_team(
        {'name': 'a', 'mavlink_url': 'udpout:192.168.1.11:14550', 'home': [1.0, 2.0, 0.0]},
        {'name': 'b', 'mavlink_url': 'udpout:192.168.1.12:14550', 'home': [2.8, 2.0, 0.0]},
        # stacked 2 m apart vertically: the cylinder rule allows it
        {'name': 'c', 'mavlink_url': 'tcp:127.0.0.1:5760', 'home': [1.0, 2.0, 2.0]},
        vehicle={'radius': 0.75, 'safety_margin': 0.15}))
    assert team.names == ['a', 'b', 'c']


def test_a_real_team_takes_origin_sources_and_uwb_topics():
    team = parse_team({
        'real': True, 'origin': {'lat': 48.1, 'lon': 11.5, 'alt': 520.0},
        'drones': [{'name': 'a', 'mavlink_url': 'udpin:0.0.0.0:14550'},
                   {'name': 'b', 'mavlink_url': 'udpin:0.0.0.0:14551',
                    'position_source': 'vehicle', 'uwb_topic': '/lab/uwb/tag_7'}]})
    assert team.real and team.origin == (48.1, 11.5, 520.0)
    # a real team's drones default to uwb (indoors); the topic defaults to /<name>/uwb/pose
    assert [d.position_source for d in team.drones] == ['uwb', 'vehicle']
    assert [d.uwb_topic for d in team.drones] == ['/a/uwb/pose', '/lab/uwb/tag_7']
    assert parse_team({'origin': [1.0, 2.0, 3.0], 'drones': [
        {'name': 'a', 'mavlink_url': 'x'}]}).origin == (1.0, 2.0, 3.0)


def test_a_drone_may_forward_odometry_from_a_topic_of_its_own():
    team = parse_team({'real': True, 'drones': [
        {'name': 'a', 'mavlink_url': 'udpin:0.0.0.0:14550', 'position_source': 'odometry'},
        {'name': 'b', 'mavlink_url': 'udpin:0.0.0.0:14551', 'position_source': 'odometry',
         'odometry_topic': '/lab/fusion/b'},
        {'name': 'c', 'mavlink_url': 'udpin:0.0.0.0:14552'},
        {'name': 'd', 'mavlink_url': 'udpin:0.0.0.0:14553', 'position_source': 'vehicle'}]})
    assert [d.position_source for d in team.drones] == ['odometry', 'odometry', 'uwb',
                                                        'vehicle']
    assert [d.odometry_topic for d in team.drones] == [
        '/a/external_nav/odom', '/lab/fusion/b', '/c/external_nav/odom', '/d/external_nav/odom']
    # what the bridge forwards: the Odometry, the UWB pose, or nothing
    assert [d.forwarded_topic for d in team.drones] == [
        '/a/external_nav/odom', '/lab/fusion/b', '/c/uwb/pose', '']
    assert default_team(1).drones[0].odometry_topic == '/drone_0/external_nav/odom'


def test_a_simulated_team_defaults_to_the_vehicles_own_position():
    team = parse_team({'drones': [{'name': 'a', 'mavlink_url': 'x'}]})
    assert not team.real and team.origin is None
    assert team.drones[0].position_source == 'vehicle'
    assert team.drones[0].uwb_topic == '/a/uwb/pose'
    assert default_team(1).drones[0].uwb_topic == '/drone_0/uwb/pose'


ONE = [{'name': 'a', 'mavlink_url': 'x'}]


@pytest.mark.parametrize(('data', 'message'), [
    ({'drones': ONE, 'real': 'yes'}, 'real: expected true or false'),
    ({'drones': ONE, 'origin': [1.0, 2.0]}, r'origin: expected \{lat, lon, alt\}'),
    ({'drones': ONE, 'origin': {'lat': 1.0, 'lon': 2.0}}, 'origin: expected lat, lon, alt'),
    ({'drones': ONE, 'origin': {'lat': 91.0, 'lon': 2.0, 'alt': 0.0}}, r'origin.lat: 91'),
    ({'drones': ONE, 'origin': [1.0, 'x', 0.0]}, 'origin: expected a finite number'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'position_source': 'gps'}]},
     r'drones\[0\].position_source: expected one of uwb, odometry, vehicle, got .gps.'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'odometry_topic': 'odom'}]},
     r'drones\[0\].odometry_topic: expected an absolute ROS topic'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'odometry_topic': '/a/uwb/pose'}]},
     r'drones\[0\].odometry_topic: ./a/uwb/pose. is also its uwb_topic'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'odometry_topic': '/o'},
                 {'name': 'b', 'mavlink_url': 'y', 'odometry_topic': '/o'}]},
     r'drones\[1\].odometry_topic: ./o. is also used by'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'uwb_topic': 'uwb/a'}]},
     r'drones\[0\].uwb_topic: expected an absolute ROS topic'),
    ({'drones': [{'name': 'a', 'mavlink_url': 'x', 'uwb_topic': '/u'},
                 {'name': 'b', 'mavlink_url': 'y', 'uwb_topic': '/u'}]},
     r'drones\[1\].uwb_topic: ./u. is also used by'),
])
def test_bad_real_team_fields_name_the_field(data, message):
    with pytest.raises(TeamConfigError, match=message):
        parse_team(data, 'team.yaml')
