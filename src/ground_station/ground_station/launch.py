"""Start one node with its parameters from the team config: what ``scripts/<node>`` runs.

The team config (:mod:`formation_core.team`) describes the team once; this module turns it
into each node's ROS parameters, writes them to a parameters file (``/**: ros__parameters``)
and replaces itself with the node process: ``ros2 run <package> <executable>`` where a
``ros2`` command exists, else the same installed executable directly.

Usage::

    python -m ground_station.launch NODE CONFIG [--drone D] [--output BAG]
                                    [--params-dir DIR] [--dry-run] [--ros-args ...]

The config's ``network`` section (``formation_core.team.Network``) becomes the DDS discovery
environment of the node (:func:`network_environment`): what the config sets wins over the
environment, what it leaves out is inherited, and the discovery range is LOCALHOST when
neither says otherwise.
"""

import argparse
import os
import shutil
import sys
import tempfile

import yaml

from formation_core import topics
from formation_core.paths import executable
from formation_core.team import load_team, TeamConfigError

#: node name -> (package, executable)
NODES = {
    'pattern_server': ('pattern_server', 'pattern_server'),
    'orca_planner': ('orca_planner', 'orca_planner'),
    'spline_smoother': ('spline_smoother', 'spline_smoother'),
    'rpt_controller': ('rpt_controller', 'rpt_controller'),
    'mavlink_bridge': ('mavlink_bridge', 'mavlink_bridge'),
    'flight_sim': ('flight_sim', 'flight_sim'),
    'recorder': ('ground_station', 'recorder'),
}

#: which team-derived parameters each node declares
TEAM_PARAMETERS = {
    'pattern_server': ('drones', 'radius', 'half_height', 'room', 'v_h', 'a_h', 'v_v', 'a_v'),
    'orca_planner': ('radius', 'half_height', 'v_h', 'v_v', 'room', 'start_radius'),
    'spline_smoother': ('v_h', 'a_h', 'v_v', 'a_v', 'room', 'start_radius'),
    'rpt_controller': ('drone',),
    'mavlink_bridge': ('drones', 'urls', 'sysids', 'position_sources', 'position_topics',
                       'origin'),
    'flight_sim': ('drones', 'ports', 'sysids', 'homes'),
    'recorder': ('drones',),
}

# the supervisor (health watchdog, team hold, team commands), in a block of its own
NODES['supervisor'] = ('ground_station', 'supervisor')
TEAM_PARAMETERS['supervisor'] = ('drones', 'radius', 'half_height')

# every drone's controller in one process (rpt_controller package); it takes the config's
# parameters.rpt_controller section (shared by all drones), then parameters.team_controller
NODES['team_controller'] = ('rpt_controller', 'team_controller')
TEAM_PARAMETERS['team_controller'] = ('drones',)

# the live view (visualization_msgs/MarkerArray for RViz2 and Foxglove); its radius is the
# vehicles' own (node_parameters), not the planning radius
NODES['markers'] = ('ground_station', 'markers')
TEAM_PARAMETERS['markers'] = ('drones', 'radius', 'half_height', 'room')

#: nodes that subscribe ``topics.uwb_pose(drone)``: a drone's ``uwb_topic`` of the config, when
#: it is another, is remapped onto it (``-r /<drone>/uwb/pose:=<uwb_topic>``)
UWB_SUBSCRIBERS = ('rpt_controller', 'team_controller', 'supervisor', 'recorder', 'markers')


def sim_port(url):
    """The UDP port of a bridge URL (``udpout:HOST:PORT`` / ``udpin:HOST:PORT``).

    Parsed by ``formation_core.mavlink.parse_url`` (``ValueError`` naming a bad URL).

    Parameters
    ----------
    url : str
        The bridge's MAVLink URL.
    """
    from formation_core.mavlink import parse_url    # pymavlink: only when a team is launched
    link = parse_url(url)
    if link.kind not in ('udpout', 'udpin'):
        raise ValueError(f'{url}: the simulator needs udpout:/udpin: MAVLink URLs')
    return link.port


def team_values(team, drone=None):
    """Every team-derived parameter value, by parameter name (None: not given).

    Parameters
    ----------
    team : formation_core.team.Team
        The team config.
    drone : str, optional
        The drone of a per-drone node (rpt_controller): adds its ``drone`` value.
    """
    forwarded = any(d.position_source != 'vehicle' for d in team.drones)
    values = {
        'drones': team.names,
        # planners keep the radius plus the safety margin (formation_core.team)
        'radius': team.planning_vehicle.radius,
        'half_height': team.planning_vehicle.half_height,
        # the physical radius: how close a start may be to a wall or to another drone's start
        # (after a fault) and still be planned away from it
        'start_radius': team.vehicle.radius,
        'room': [float(v) for v in team.room.bounds],
        'v_h': team.limits.v_h, 'a_h': team.limits.a_h,
        'v_v': team.limits.v_v, 'a_v': team.limits.a_v,
        'urls': [d.mavlink_url for d in team.drones],
        'sysids': [d.sysid for d in team.drones],
        # None (the bridge's defaults) when every drone has its own position
        'position_sources': ([d.position_source for d in team.drones] if forwarded else None),
        # per drone the topic forwarded: its uwb_topic (PoseStamped) or odometry_topic
        # (Odometry); '' for a drone with its own position (the bridge reads none)
        'position_topics': [d.forwarded_topic for d in team.drones] if forwarded else None,
        # the team's EKF origin, [lat deg, lon deg, alt m AMSL]; None: the bridge sets none
        'origin': None if team.origin is None else [float(v) for v in team.origin],
    }
    if drone is not None:
        values['drone'] = team.drone(drone).name
    return values


def node_parameters(node, team, drone=None, extra=None):
    """The ROS parameters of ``node`` for ``team``.

    Team-derived values first, then the config's ``parameters.<node>`` section, then
    ``extra`` (what the caller passes on the command line).

    Parameters
    ----------
    node : str
        One of :data:`NODES`.
    team : formation_core.team.Team
        The team config.
    drone : str, optional
        The drone, required for rpt_controller.
    extra : dict, optional
        Parameters given by the caller; they win.
    """
    if node not in NODES:
        raise ValueError(f'unknown node {node!r} (known: {", ".join(NODES)})')
    if node == 'rpt_controller' and drone is None:
        raise ValueError('rpt_controller needs --drone NAME (one controller per drone)')
    values = team_values(team, drone)
    if node == 'markers':
        # the drones are drawn as they are: their own cylinder, and the red segment marks a
        # pair inside the safety distance of the vehicles themselves (DESIGN.md: 1.5 m)
        values['radius'] = team.vehicle.radius
    wanted = TEAM_PARAMETERS[node]
    if 'ports' in wanted:
        values['ports'] = [sim_port(d.mavlink_url) for d in team.drones]
    if 'homes' in wanted:
        missing = [d.name for d in team.drones if d.home is None]
        if missing:
            raise ValueError(f'the simulator needs drones[].home for every drone; missing for '
                             f'{", ".join(missing)}')
        values['homes'] = [float(v) for d in team.drones for v in d.home]
    parameters = {name: values[name] for name in wanted if values[name] is not None}
    if node == 'team_controller':
        parameters.update({name: value for name, value in
                           team.parameters.get('rpt_controller', {}).items() if name != 'drone'})
    parameters.update(team.parameters.get(node, {}))
    parameters.update(extra or {})
    return parameters


#: the discovery range when neither the config nor the environment sets one
DEFAULT_DISCOVERY_RANGE = 'LOCALHOST'


def network_environment(team, environ=None):
    """The DDS discovery environment variables of every process started for ``team``.

    Parameters
    ----------
    team : formation_core.team.Team
        Its ``network`` section: a field it sets wins over ``environ``.
    environ : mapping, optional
        The inherited environment (default ``os.environ``): used for what the config leaves
        out.

    Returns
    -------
    dict
        ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (always: the config's, else the environment's, else
        LOCALHOST), ``ROS_STATIC_PEERS`` (``;``-separated) and ``ROS_DOMAIN_ID`` where the
        config or the environment has them; ``ROS_LOCALHOST_ONLY`` (deprecated, it would
        contradict the range) maps to None: to be removed.
    """
    environ = os.environ if environ is None else environ
    network = team.network
    values = {'ROS_AUTOMATIC_DISCOVERY_RANGE': network.discovery_range
              or environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or DEFAULT_DISCOVERY_RANGE,
              'ROS_LOCALHOST_ONLY': None}
    if network.static_peers is not None:
        values['ROS_STATIC_PEERS'] = ';'.join(network.static_peers)
    elif 'ROS_STATIC_PEERS' in environ:
        values['ROS_STATIC_PEERS'] = environ['ROS_STATIC_PEERS']
    if network.domain_id is not None:
        values['ROS_DOMAIN_ID'] = str(network.domain_id)
    elif 'ROS_DOMAIN_ID' in environ:
        values['ROS_DOMAIN_ID'] = environ['ROS_DOMAIN_ID']
    return values


def apply_network(team, environ=None, values=None):
    """Set :func:`network_environment` (or ``values``, one it returned) in ``environ``
    (default ``os.environ``); return ``environ``.

    Parameters
    ----------
    team : formation_core.team.Team
        The team config (its ``network`` section).
    environ : dict, optional
        The environment to change; ``os.environ`` by default.
    values : dict, optional
        What :func:`network_environment` returned (None values are removed).
    """
    environ = os.environ if environ is None else environ
    values = network_environment(team, environ) if values is None else values
    for name, value in values.items():
        if value is None:
            environ.pop(name, None)
        else:
            environ[name] = value
    return environ


def write_parameters_file(directory, node, parameters, tag=''):
    """Write ``parameters`` as a ROS 2 parameters file; return its path.

    Parameters
    ----------
    directory : str
        Where the file goes (created if needed).
    node : str
        The node; the file is ``<node>[_<tag>].yaml``.
    parameters : dict
        Parameter name -> value.
    tag : str, optional
        Suffix of the file name (the drone of a per-drone node).
    """
    os.makedirs(directory, exist_ok=True)
    path = os.path.join(directory, f'{node}{"_" + tag if tag else ""}.yaml')
    with open(path, 'w', encoding='utf-8') as stream:
        yaml.safe_dump({'/**': {'ros__parameters': parameters}}, stream, sort_keys=True)
    return path


def command(node, parameters_file, ros_args=()):
    """The command that starts ``node``: ``ros2 run`` where it exists, else the executable.

    Parameters
    ----------
    node : str
        One of :data:`NODES`.
    parameters_file : str
        Its parameters file.
    ros_args : sequence of str, optional
        More ``--ros-args`` arguments.
    """
    package, name = NODES[node]
    tail = ['--ros-args', '--params-file', parameters_file, *ros_args]
    if shutil.which('ros2'):
        return ['ros2', 'run', package, name, *tail]
    return [executable(package, name), *tail]


def prepare(node, config, drone=None, output=None, parameters_dir=None, ros_args=()):
    """Load the config, write the parameters file and return the command to run.

    Parameters
    ----------
    node : str
        One of :data:`NODES`.
    config : str or os.PathLike
        The team config YAML.
    drone : str, optional
        The drone, for rpt_controller.
    output : str, optional
        Bag directory, for the recorder.
    parameters_dir : str, optional
        Where the parameters file goes (default a per-user directory under the temp
        directory).
    ros_args : sequence of str, optional
        More ``--ros-args`` arguments.
    """
    team = load_team(config)
    extra = {'output': output} if output else {}
    parameters = node_parameters(node, team, drone, extra)
    directory = parameters_dir or os.path.join(tempfile.gettempdir(),
                                               f'formation-params-{os.getuid()}')
    path = write_parameters_file(directory, node, parameters, drone or '')
    if drone is not None:
        # the controller names itself after its drone before it reads any parameters file
        ros_args = ['-p', f'drone:={drone}', *ros_args]
    return command(node, path, [*uwb_remaps(node, team, drone), *ros_args])


def uwb_remaps(node, team, drone=None):
    """``-r`` arguments that point ``node``'s UWB subscriptions at the config's ``uwb_topic``
    (only for drones whose topic is not the default ``/<drone>/uwb/pose``).

    Parameters
    ----------
    node : str
        One of :data:`NODES`.
    team : formation_core.team.Team
        The team config.
    drone : str, optional
        Only this drone's remap (a per-drone node).
    """
    if node not in UWB_SUBSCRIBERS:
        return []
    remaps = []
    for entry in team.drones:
        default = topics.uwb_pose(entry.name)
        if (drone is None or entry.name == drone) and entry.uwb_topic != default:
            remaps += ['-r', f'{default}:={entry.uwb_topic}']
    return remaps


def build_parser():
    """The ``launch`` parser: ``NODE CONFIG [--drone] [--output] [--params-dir] [--dry-run]``."""
    parser = argparse.ArgumentParser(
        prog='launch', description='Start one ground-station node from the team config.')
    parser.add_argument('node', help=f'one of: {", ".join(NODES)}')
    parser.add_argument('config', help='team config YAML (see formation_core.team)')
    parser.add_argument('--drone', help='the drone, for rpt_controller')
    parser.add_argument('--output', help='bag directory, for recorder')
    parser.add_argument('--params-dir', help='where to write the parameters file')
    parser.add_argument('--dry-run', action='store_true',
                        help='print the command instead of running it')
    return parser


def main(argv=None):
    """Start one node from the team config: exec it with its parameters file and network.

    Returns 1 with one line on stderr for a bad config or node, 0 after ``--dry-run`` (the
    command and environment printed); otherwise the process becomes the node.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (``--ros-args`` and what follows go to the node);
        ``sys.argv[1:]`` when None.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if '--ros-args' in argv:
        index = argv.index('--ros-args')
        argv, ros_args = argv[:index], argv[index + 1:]
    args = build_parser().parse_args(argv)
    try:
        cmd = prepare(args.node, args.config, args.drone, args.output, args.params_dir,
                      ros_args)
        team = load_team(args.config)
        network = network_environment(team)
    except (TeamConfigError, ValueError, KeyError, FileNotFoundError) as error:
        message = error.args[0] if isinstance(error, KeyError) else error
        print(f'{args.node}: error: {message}', file=sys.stderr)
        return 1
    if args.dry_run:
        print(' '.join(cmd))
        print('environment: ' + ' '.join(f'{name}={value}' for name, value in network.items()
                                         if value is not None))
        return 0
    apply_network(team, values=network)   # the node inherits it through exec
    sys.stdout.flush()
    os.execvp(cmd[0], cmd)


if __name__ == '__main__':
    sys.exit(main())
