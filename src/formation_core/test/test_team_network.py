"""The team config's ``network`` and ``controller`` sections (formation_core.team)."""

from formation_core.team import Network, parse_team, TeamConfigError
import pytest

DRONES = [{'name': 'a', 'mavlink_url': 'udpout:127.0.0.1:14600'}]


def test_the_sections_are_optional():
    team = parse_team({'drones': DRONES})
    assert team.network == Network() and team.controller == 'per_drone'


def test_a_network_section_is_read():
    team = parse_team({'drones': DRONES, 'controller': 'team', 'network': {
        'discovery_range': 'SUBNET', 'static_peers': ['10.0.0.2', 'ground-b.local'],
        'domain_id': 7}})
    assert team.controller == 'team'
    assert team.network == Network('SUBNET', ('10.0.0.2', 'ground-b.local'), 7)


@pytest.mark.parametrize(('section', 'message'), [
    ({'discovery_range': 'LAN'}, r'network.discovery_range: expected one of LOCALHOST, SUBNET'),
    ({'static_peers': '10.0.0.2'}, r'network.static_peers: expected a list'),
    ({'static_peers': ['10.0.0.2;10.0.0.3']}, r'network.static_peers\[0\]: .* is not a host'),
    ({'static_peers': ['']}, r'network.static_peers\[0\]'),
    ({'static_peers': [5]}, r'network.static_peers\[0\]'),
    ({'discovery_range': 'OFF', 'static_peers': ['10.0.0.2']}, 'OFF discovers no peer'),
    ({'domain_id': 300}, r'network.domain_id: expected an integer in 0..232'),
    ({'domain_id': True}, r'network.domain_id'),
    ({'domain': 3}, r'network: unknown field\(s\) domain'),
    ('SUBNET', 'network: expected a mapping'),
])
def test_a_bad_network_field_is_named_in_one_line(section, message):
    with pytest.raises(TeamConfigError, match=message) as error:
        parse_team({'drones': DRONES, 'network': section}, 'team.yaml')
    assert str(error.value).startswith('team.yaml: ') and '\n' not in str(error.value)


def test_a_bad_controller_is_named():
    with pytest.raises(TeamConfigError, match='controller: expected one of per_drone, team'):
        parse_team({'drones': DRONES, 'controller': 'shared'}, 'team.yaml')
