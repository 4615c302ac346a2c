"""The team config's network section as the launcher's environment, and ``--skip``."""

import os
import subprocess
import textwrap

from formation_core.team import parse_team
from ground_station.launch import apply_network, network_environment
from ground_station.show import Show, ShowError
import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..', '..', '..'))
DRONES = [{'name': 'drone_0', 'mavlink_url': 'udpout:127.0.0.1:14600', 'home': [2, 4, 0]},
          {'name': 'drone_1', 'mavlink_url': 'udpout:127.0.0.1:14601', 'home': [5, 4, 0]}]


def _team(network=None, **more):
    return parse_team({'drones': DRONES, **({'network': network} if network else {}), **more})


def test_without_a_network_section_discovery_stays_on_this_machine():
    assert network_environment(_team(), {}) == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                                                'ROS_LOCALHOST_ONLY': None}


def test_what_the_config_leaves_out_is_inherited_from_the_environment():
    environ = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': '10.0.0.9',
               'ROS_DOMAIN_ID': '12'}
    assert network_environment(_team(), environ) == dict(environ, ROS_LOCALHOST_ONLY=None)


def test_what_the_config_sets_wins_over_the_environment():
    environ = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.9',
               'ROS_DOMAIN_ID': '12', 'ROS_LOCALHOST_ONLY': '1'}
    team = _team({'discovery_range': 'SUBNET', 'static_peers': ['10.0.0.2', 'host-b'],
                  'domain_id': 7})
    apply_network(team, environ)
    assert environ == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                       'ROS_STATIC_PEERS': '10.0.0.2;host-b', 'ROS_DOMAIN_ID': '7'}
    # an empty list says: no static peers, whatever the environment has
    assert network_environment(_team({'static_peers': []}), environ)['ROS_STATIC_PEERS'] == ''


def test_a_run_script_prints_and_passes_the_network_environment(tmp_path):
    config = tmp_path / 'team.yaml'
    config.write_text(textwrap.dedent("""\
        drones:
          - {name: drone_0, mavlink_url: 'udpout:127.0.0.1:14600', home: [2.0, 4.0, 0.0]}
        network: {discovery_range: SUBNET, static_peers: [10.0.0.2], domain_id: 9}
        """))
    result = subprocess.run([os.path.join(ROOT, 'scripts', 'pattern_server'), str(config),
                             '--params-dir', str(tmp_path), '--dry-run'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[1] == ('environment: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET '
                        'ROS_STATIC_PEERS=10.0.0.2 ROS_DOMAIN_ID=9')
    config.write_text(config.read_text().replace('SUBNET', 'LAN'))
    result = subprocess.run([os.path.join(ROOT, 'scripts', 'pattern_server'), str(config),
                             '--dry-run'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'network.discovery_range: expected one of' in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def _config(tmp_path, **more):
    import yaml
    path = tmp_path / 'team.yaml'
    path.write_text(yaml.safe_dump({'drones': DRONES, **more}))
    return str(path)


def test_the_show_starts_the_controller_the_config_names_and_skips_what_it_is_told(tmp_path):
    per_drone = Show(_config(tmp_path), tmp_path / 'runs', skip=['rpt_controller_drone_1'])
    assert ('rpt_controller', 'drone_1') in per_drone.nodes()
    assert per_drone.skip == {'rpt_controller_drone_1'}
    team = Show(_config(tmp_path, controller='team'), tmp_path / 'runs',
                skip=['team_controller', 'mavlink_bridge'])
    assert ('team_controller', None) in team.nodes()
    assert not any(node == 'rpt_controller' for node, _ in team.nodes())
    with pytest.raises(ShowError, match=r'--skip: planner is not a node of this show \(its '
                       r'nodes: recorder, flight_sim'):
        Show(_config(tmp_path), tmp_path / 'runs', skip=['planner'])


def test_the_config_sequence_is_the_default_and_an_option_overrides_it(tmp_path):
    config = _config(tmp_path, show={'sequence': ['circle', 'heart:scale=1.2']})
    assert Show(config, tmp_path / 'runs').sequence == ['circle', 'heart:scale=1.2']
    assert Show(config, tmp_path / 'runs', sequence=['octagon']).sequence == ['octagon']
    from ground_station.cli import CommandError
    with pytest.raises(CommandError, match='sclae'):   # as a --sequence typo, before flying
        Show(_config(tmp_path, show={'sequence': ['circle:sclae=2']}), tmp_path / 'runs')


def test_the_config_show_skip_leaves_nodes_out(tmp_path):
    show = Show(_config(tmp_path, show={'skip': ['markers']}), tmp_path / 'runs',
                skip=['rpt_controller_drone_1'])
    assert show.skip == {'markers', 'rpt_controller_drone_1'}
    assert show.sequence == list(show.default_sequence)   # no sequence given: the default
    with pytest.raises(ShowError, match=r'show.skip: viewer is not a node of this show'):
        Show(_config(tmp_path, show={'skip': ['viewer']}), tmp_path / 'runs')
    from formation_core.team import TeamConfigError
    for bad in ('markers', [''], [3]):
        with pytest.raises(TeamConfigError, match=r'show.skip: expected a list of node names'):
            _team(show={'skip': bad})
    with pytest.raises(TeamConfigError, match=r'show: unknown field\(s\) skp '
                       r'\(known: sequence, skip\)'):
        _team(show={'skp': ['markers']})
