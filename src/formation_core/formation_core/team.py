"""The team description, read once from one YAML file by every node and tool.

Format (every section but ``drones`` is optional and takes the DESIGN.md defaults)::

    drones:                       # required, one entry per drone
      - name: drone_0             # required: letters, digits, underscores; unique
        mavlink_url: udpout:127.0.0.1:14600   # required: the bridge's link to this vehicle
        sysid: 1                  # optional, default index + 1; unique, 1..255
        home: [1.0, 2.0, 0.0]     # optional, m, world ENU: where it sits before takeoff
        position_source: uwb      # optional: uwb (the bridge forwards the UWB pose to the
                                  # autopilot), odometry (it forwards a position with
                                  # velocity, nav_msgs/Odometry, as MAVLink ODOMETRY) or
                                  # vehicle (its own: GPS, companion computer);
                                  # default uwb in a real team, vehicle otherwise
        uwb_topic: /drone_0/uwb/pose   # optional, default /<name>/uwb/pose: where this
                                  # drone's UWB pose (geometry_msgs/PoseStamped) is published
        odometry_topic: /drone_0/external_nav/odom   # optional, that default: the Odometry
                                  # forwarded with position_source odometry
    real: false                   # optional: true = real vehicles (no flight_sim is started)
    origin: {lat: 48.0, lon: 11.0, alt: 500.0}   # optional: the EKF origin the bridge sets,
                                  # deg, deg, m AMSL (needed for uwb drones on ArduPilot)
    vehicle: {radius: 0.75, half_height: 1.0, safety_margin: 0.0}   # m
    limits: {v_h: 1.0, a_h: 1.0, v_v: 0.5, a_v: 0.5}    # m/s, m/s^2
    room: {x: [0.0, 7.0], y: [0.0, 16.0], z: [0.0, 6.0]}  # m
    parameters:                   # optional: extra ROS parameters per node name
      rpt_controller: {k_s: 50.0}
    controller: per_drone         # optional: per_drone (one rpt_controller process per
                                  # drone, the default) or team (one team_controller process)
    network:                      # optional: DDS discovery of every node started from here
      discovery_range: SUBNET     # LOCALHOST (default), SUBNET, SYSTEM_DEFAULT or OFF
      static_peers: [10.0.0.2]    # hosts (IP or name) always contacted, unicast
      domain_id: 7                # ROS_DOMAIN_ID, 0..232
    show:                         # optional: what `formation show` / `fly` fly by default
      sequence: [circle, 'rectangle:scale=1.2']   # steps NAME[:key=value,...]
      skip: [markers]             # nodes it does not start (as its --skip)

``vehicle.safety_margin`` is the paper's "safety threshold": planners work with the radius
extended by it (:attr:`Team.planning_vehicle`), so tracking errors of up to about that much per
drone keep the flown separation above ``2 * radius``, which is what a flight is checked against.

Errors raise :class:`TeamConfigError` naming the file and the field. Beyond each field, the
team as a whole is checked at load time (:func:`check_layout`): homes closer than the safety
distance (the cylinder rule with the planning vehicle: a team standing there could take off
but never switch), two drones on one MAVLink endpoint (the same URL, or the same host and port,
or one serial device), and duplicate sysids are refused with one line.

A real team (``real: true``) is flown by ``formation fly``: every node starts from this file
but no simulator does; the bridge gets the URLs, sysids, ``origin`` and each drone's position
source and UWB topic from here (:mod:`ground_station.launch`).
"""

from dataclasses import dataclass, field
import math
import re

import yaml

from formation_core import topics, validate
from formation_core.model import Limits, Room, Vehicle

_SECTIONS = ('drones', 'vehicle', 'limits', 'room', 'parameters', 'real', 'origin',
             'controller', 'network', 'show')
_DRONE_FIELDS = ('name', 'mavlink_url', 'sysid', 'home', 'position_source', 'uwb_topic',
                 'odometry_topic')
#: Where a drone's position comes from (the bridge's ``position_sources`` values).
POSITION_SOURCES = ('uwb', 'odometry', 'vehicle')
#: How the team's controllers run: one ``rpt_controller`` process per drone, or one
#: ``team_controller`` process for every drone.
CONTROLLERS = ('per_drone', 'team')
#: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` values (ROS 2 Jazzy).
DISCOVERY_RANGES = ('LOCALHOST', 'SUBNET', 'SYSTEM_DEFAULT', 'OFF')
#: Highest ``ROS_DOMAIN_ID`` (Linux; ids above 101 share ports with ephemeral ones up to 232).
MAX_DOMAIN_ID = 232
_PEER = re.compile(r'^[A-Za-z0-9_.:\-\[\]]+$')
_TOPIC = re.compile(r'^/[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$')


class TeamConfigError(ValueError):
    """A team config that cannot be used; the message names the file and field."""


def check_drone_names(names):
    """Raise ``ValueError`` unless ``names`` is a non-empty list of unique, valid drone names.

    A drone name is a letter, then letters, digits or underscores: it becomes the
    ``/<drone>/`` namespace of the drone's topics (the rule of the team config, for nodes that
    take the names as a parameter; :func:`formation_core.validate.drone_names`).

    Parameters
    ----------
    names : iterable of str
        The drone names, in order.
    """
    validate.drone_names('drones', names)


@dataclass(frozen=True)
class Drone:
    """One drone of the team.

    Parameters
    ----------
    name : str
        ROS name of the drone; its topics live under ``/<name>/``.
    mavlink_url : str
        pymavlink connection URL of its link (``udpin:``, ``udpout:``, ``tcp:``, serial).
    sysid : int
        MAVLink system id of the vehicle, 1..255.
    home : tuple of 3 floats or None
        Where it stands before takeoff, m, world ENU.
    position_source : str
        ``'uwb'`` (the bridge forwards its UWB pose to the autopilot), ``'odometry'`` (the
        bridge forwards ``odometry_topic``, a position with velocity, as MAVLink ``ODOMETRY``)
        or ``'vehicle'`` (it has its own position).
    uwb_topic : str
        Absolute topic of its UWB pose (geometry_msgs/PoseStamped).
    odometry_topic : str
        Absolute topic of the nav_msgs/Odometry forwarded with ``position_source``
        ``'odometry'`` (default ``topics.external_nav_odom(name)``).
    """

    name: str
    mavlink_url: str
    sysid: int
    home: tuple = None
    position_source: str = 'vehicle'
    uwb_topic: str = ''
    odometry_topic: str = ''

    def __post_init__(self):
        if not self.uwb_topic:
            object.__setattr__(self, 'uwb_topic', topics.uwb_pose(self.name))
        if not self.odometry_topic:
            object.__setattr__(self, 'odometry_topic', topics.external_nav_odom(self.name))

    @property
    def forwarded_topic(self):
        """The topic the bridge forwards to the vehicle (``''``: none, ``'vehicle'``)."""
        return {'uwb': self.uwb_topic, 'odometry': self.odometry_topic}.get(
            self.position_source, '')


@dataclass(frozen=True)
class Network:
    """The team config's ``network`` section: how the nodes find each other over DDS.

    ``None`` fields are not set by the config (the environment's value, or ROS's default,
    stays); :func:`ground_station.launch.network_environment` turns this into environment
    variables for every process started from the config.

    Parameters
    ----------
    discovery_range : str or None
        ``ROS_AUTOMATIC_DISCOVERY_RANGE``: one of :data:`DISCOVERY_RANGES`.
    static_peers : tuple of str or None
        ``ROS_STATIC_PEERS``: hosts (IP addresses or names) contacted by unicast.
    domain_id : int or None
        ``ROS_DOMAIN_ID``, 0..:data:`MAX_DOMAIN_ID`.
    """

    discovery_range: str = None
    static_peers: tuple = None
    domain_id: int = None


@dataclass(frozen=True)
class Team:
    """The team: drones, vehicle size, limits, room, and per-node extra parameters.

    Attributes
    ----------
    drones : tuple of Drone
        The drones, in team order.
    vehicle : Vehicle
        Collision cylinder of one drone (radius, half-height), m.
    limits : Limits
        Horizontal and vertical speed (m/s) and acceleration (m/s^2) limits.
    room : Room
        Flight volume, m, world ENU.
    parameters : dict
        Extra ROS parameters per node name: ``{node: {parameter: value}}``.
    safety_margin : float
        Added to the vehicle radius for planning, m (see :attr:`planning_vehicle`).
    real : bool
        True for real vehicles (no flight_sim is started).
    origin : tuple of 3 floats or None
        Geodetic origin of the world frame (lat deg, lon deg, alt m AMSL), or None.
    controller : str
        One of :data:`CONTROLLERS`: ``'per_drone'`` or ``'team'``.
    network : Network
        How the nodes find each other over DDS.
    sequence : tuple of str or None
        The show's default steps (``show.sequence``), or None.
    show_skip : tuple of str
        Nodes (or ``<node>_<drone>`` labels) ``formation show`` / ``fly`` do not start
        (``show.skip``), as with their ``--skip``.
    """

    drones: tuple
    vehicle: Vehicle = Vehicle()
    limits: Limits = Limits()
    room: Room = Room()
    parameters: dict = field(default_factory=dict)
    safety_margin: float = 0.0
    real: bool = False
    origin: tuple = None   # (lat deg, lon deg, alt m AMSL) or None
    controller: str = 'per_drone'   # one of CONTROLLERS
    network: Network = Network()
    sequence: tuple = None   # the show's default steps (``show.sequence``), or None
    show_skip: tuple = ()   # nodes the show does not start (``show.skip``)

    @property
    def planning_vehicle(self):
        """The vehicle planners use: radius extended by ``safety_margin``, m."""
        return Vehicle(self.vehicle.radius + self.safety_margin, self.vehicle.half_height)

    @property
    def names(self):
        """Drone names in team order."""
        return [drone.name for drone in self.drones]

    def drone(self, name):
        """The :class:`Drone` called ``name``; ``KeyError`` if there is none.

        Parameters
        ----------
        name : str
            Drone name.
        """
        for drone in self.drones:
            if drone.name == name:
                return drone
        raise KeyError(f'no drone named {name!r} in the team ({", ".join(self.names)})')


def _number(value, where):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TeamConfigError(f'{where}: expected a finite number, got {value!r}')
    return float(value)


def _mapping(value, where):
    if not isinstance(value, dict):
        raise TeamConfigError(f'{where}: expected a mapping, got {type(value).__name__}')
    return value


def _dataclass_section(cls, data, where, fields):
    data = _mapping(data, where)
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise TeamConfigError(f'{where}: unknown field(s) {", ".join(unknown)} '
                              f'(known: {", ".join(fields)})')
    values = {key: _number(data[key], f'{where}.{key}') for key in fields if key in data}
    try:
        return cls(**values)
    except ValueError as error:
        raise TeamConfigError(f'{where}: {error}') from None


def _room(data, where):
    data = _mapping(data, where)
    unknown = sorted(set(data) - {'x', 'y', 'z'})
    if unknown:
        raise TeamConfigError(f'{where}: unknown field(s) {", ".join(unknown)} (known: x, y, z)')
    default = Room()
    bounds = []
    for axis in 'xyz':
        if axis not in data:
            bounds += [getattr(default, axis + '_min'), getattr(default, axis + '_max')]
            continue
        pair = data[axis]
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise TeamConfigError(f'{where}.{axis}: expected [min, max], got {pair!r}')
        bounds += [_number(v, f'{where}.{axis}') for v in pair]
    try:
        return Room.from_bounds(bounds)
    except ValueError as error:
        raise TeamConfigError(f'{where}: {error}') from None


def _origin(data, where):
    """``origin``: ``{lat, lon, alt}`` or ``[lat, lon, alt]`` (deg, deg, m AMSL)."""
    if isinstance(data, dict):
        unknown = sorted(set(data) - {'lat', 'lon', 'alt'})
        missing = [key for key in ('lat', 'lon', 'alt') if key not in data]
        if unknown or missing:
            raise TeamConfigError(f'{where}: expected lat, lon, alt (deg, deg, m AMSL), got '
                                  f'{", ".join(sorted(data)) or "nothing"}')
        data = [data['lat'], data['lon'], data['alt']]
    if not isinstance(data, (list, tuple)) or len(data) != 3:
        raise TeamConfigError(f'{where}: expected {{lat, lon, alt}} or [lat, lon, alt], got '
                              f'{data!r}')
    lat, lon, alt = (_number(v, where) for v in data)
    for what, value, low, high in (('lat', lat, -90.0, 90.0), ('lon', lon, -180.0, 180.0),
                                   ('alt', alt, -1000.0, 10000.0)):
        if not low <= value <= high:
            raise TeamConfigError(f'{where}.{what}: {value:g} is outside [{low:g}, {high:g}]')
    return (lat, lon, alt)


def _network(data, where):
    """``network``: ``{discovery_range, static_peers, domain_id}``, each optional."""
    data = _mapping(data, where)
    fields = ('discovery_range', 'static_peers', 'domain_id')
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise TeamConfigError(f'{where}: unknown field(s) {", ".join(unknown)} '
                              f'(known: {", ".join(fields)})')
    reach = data.get('discovery_range')
    if reach is not None and reach not in DISCOVERY_RANGES:
        raise TeamConfigError(f'{where}.discovery_range: expected one of '
                              f'{", ".join(DISCOVERY_RANGES)}, got {reach!r}')
    peers = data.get('static_peers')
    if peers is not None:
        if not isinstance(peers, (list, tuple)):
            raise TeamConfigError(f'{where}.static_peers: expected a list of hosts (IP '
                                  f'addresses or names), got {peers!r}')
        for index, peer in enumerate(peers):
            if not isinstance(peer, str) or not _PEER.match(peer):
                raise TeamConfigError(f'{where}.static_peers[{index}]: {peer!r} is not a host '
                                      '(an IP address or a name, no spaces or semicolons)')
        if reach == 'OFF' and peers:
            raise TeamConfigError(f'{where}.static_peers: discovery_range OFF discovers no '
                                  'peer, static or not: remove one of the two')
        peers = tuple(peers)
    domain = data.get('domain_id')
    if domain is not None and (isinstance(domain, bool) or not isinstance(domain, int)
                               or not 0 <= domain <= MAX_DOMAIN_ID):
        raise TeamConfigError(f'{where}.domain_id: expected an integer in 0..{MAX_DOMAIN_ID}, '
                              f'got {domain!r}')
    return Network(reach, peers, domain)


def _show(data, where):
    """``show``: ``{sequence: [STEP, ...], skip: [NODE, ...]}`` (the steps' syntax and the
    node names are checked by the show). Returns ``(sequence or None, skip)``."""
    data = _mapping(data, where)
    unknown = sorted(set(data) - {'sequence', 'skip'})
    if unknown:
        raise TeamConfigError(f'{where}: unknown field(s) {", ".join(unknown)} '
                              '(known: sequence, skip)')
    sequence = None
    if 'sequence' in data:
        steps = data['sequence']
        if not isinstance(steps, list) or not steps \
                or not all(isinstance(step, str) and step.strip() for step in steps):
            raise TeamConfigError(f'{where}.sequence: expected a non-empty list of steps '
                                  f'(NAME[:key=value,...]), got {steps!r}')
        sequence = tuple(step.strip() for step in steps)
    skip = data.get('skip', [])
    if not isinstance(skip, list) \
            or not all(isinstance(node, str) and node.strip() for node in skip):
        raise TeamConfigError(f'{where}.skip: expected a list of node names, got {skip!r}')
    return sequence, tuple(node.strip() for node in skip)


def _drones(data, where, room, real=False):
    if not isinstance(data, list) or not data:
        raise TeamConfigError(f'{where}: expected a non-empty list of drones')
    drones = []
    for index, entry in enumerate(data):
        here = f'{where}[{index}]'
        entry = _mapping(entry, here)
        for key in ('name', 'mavlink_url'):
            if key not in entry:
                raise TeamConfigError(f'{here}: missing field {key!r}')
        unknown = sorted(set(entry) - set(_DRONE_FIELDS))
        if unknown:
            raise TeamConfigError(f'{here}: unknown field(s) {", ".join(unknown)} '
                                  f'(known: {", ".join(_DRONE_FIELDS)})')
        name = entry['name']
        if not isinstance(name, str) or not validate.DRONE_NAME.match(name):
            raise TeamConfigError(f'{here}.name: {name!r} is not a valid drone name '
                                  '(a letter, then letters, digits or underscores)')
        url = entry['mavlink_url']
        if not isinstance(url, str) or not url.strip():
            raise TeamConfigError(f'{here}.mavlink_url: expected a connection URL string')
        sysid = entry.get('sysid', index + 1)
        if isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 255:
            raise TeamConfigError(f'{here}.sysid: expected an integer in 1..255, got {sysid!r}')
        home = entry.get('home')
        if home is not None:
            if not isinstance(home, (list, tuple)) or len(home) != 3:
                raise TeamConfigError(f'{here}.home: expected [x, y, z], got {home!r}')
            home = tuple(_number(v, f'{here}.home') for v in home)
            if not room.contains(home):
                raise TeamConfigError(f'{here}.home: {list(home)} is outside the room '
                                      f'{list(room.bounds)}')
        source = entry.get('position_source', 'uwb' if real else 'vehicle')
        if source not in POSITION_SOURCES:
            raise TeamConfigError(f'{here}.position_source: expected one of '
                                  f'{", ".join(POSITION_SOURCES)}, got {source!r}')
        named = {}
        for key, default in (('uwb_topic', topics.uwb_pose(name)),
                             ('odometry_topic', topics.external_nav_odom(name))):
            topic = entry.get(key, default)
            if not isinstance(topic, str) or not _TOPIC.match(topic):
                raise TeamConfigError(f'{here}.{key}: expected an absolute ROS topic name '
                                      f'(/a/b), got {topic!r}')
            named[key] = topic
        if named['uwb_topic'] == named['odometry_topic']:
            raise TeamConfigError(f'{here}.odometry_topic: {named["odometry_topic"]!r} is '
                                  'also its uwb_topic (a PoseStamped and an Odometry cannot '
                                  'share a topic)')
        drones.append(Drone(name, url.strip(), sysid, home, source, **named))
    for key in ('name', 'sysid', 'uwb_topic', 'odometry_topic'):
        seen = {}
        for index, drone in enumerate(drones):
            value = getattr(drone, key)
            if value in seen:
                raise TeamConfigError(f'{where}[{index}].{key}: {value!r} is also used by '
                                      f'drones[{seen[value]}]')
            seen[value] = index
    return tuple(drones)


def parse_team(data, source='team config'):
    """Build a :class:`Team` from the parsed YAML mapping ``data``.

    Parameters
    ----------
    data : dict
        The document, as ``yaml.safe_load`` returns it.
    source : str
        What to call the document in error messages (usually its path).

    Raises
    ------
    TeamConfigError
        On a missing or malformed field; the message names it.
    """
    if not isinstance(data, dict):
        raise TeamConfigError(f'{source}: expected a mapping with a drones list at the top')
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise TeamConfigError(f'{source}: unknown section(s) {", ".join(unknown)} '
                              f'(known: {", ".join(_SECTIONS)})')
    if 'drones' not in data:
        raise TeamConfigError(f"{source}: missing field 'drones'")
    room = _room(data['room'], f'{source}: room') if 'room' in data else Room()
    vehicle_data = dict(_mapping(data.get('vehicle', {}), f'{source}: vehicle'))
    margin = 0.0
    if 'safety_margin' in vehicle_data:
        margin = _number(vehicle_data.pop('safety_margin'), f'{source}: vehicle.safety_margin')
        if margin < 0:
            raise TeamConfigError(f'{source}: vehicle.safety_margin must be >= 0, got {margin}')
    vehicle = _dataclass_section(Vehicle, vehicle_data, f'{source}: vehicle',
                                 ('radius', 'half_height'))
    limits = (_dataclass_section(Limits, data['limits'], f'{source}: limits',
                                 ('v_h', 'a_h', 'v_v', 'a_v'))
              if 'limits' in data else Limits())
    parameters = data.get('parameters') or {}
    parameters = _mapping(parameters, f'{source}: parameters')
    for node, values in parameters.items():
        _mapping(values, f'{source}: parameters.{node}')
    real = data.get('real', False)
    if not isinstance(real, bool):
        raise TeamConfigError(f'{source}: real: expected true or false, got {real!r}')
    origin = _origin(data['origin'], f'{source}: origin') if data.get('origin') is not None \
        else None
    controller = data.get('controller', 'per_drone')
    if controller not in CONTROLLERS:
        raise TeamConfigError(f'{source}: controller: expected one of {", ".join(CONTROLLERS)}, '
                              f'got {controller!r}')
    network = _network(data['network'], f'{source}: network') \
        if data.get('network') is not None else Network()
    sequence, show_skip = _show(data['show'], f'{source}: show') \
        if data.get('show') is not None else (None, ())
    drones = _drones(data['drones'], f'{source}: drones', room, real)
    team = Team(drones, vehicle, limits, room, dict(parameters), margin, real, origin,
                controller, network, sequence, show_skip)
    check_layout(team, source)
    return team


# --- the team as a whole (load-time validation) -------------------------------------------
#: Host names that all mean this machine for a MAVLink endpoint.
_THIS_MACHINE = ('localhost', '127.0.0.1', '0.0.0.0', '::1', '::', '')


def _endpoint(url):
    """What a MAVLink URL occupies: ('net', host, port), ('serial', device), or the URL
    itself when it does not parse (the bridge refuses it when it starts)."""
    from formation_core.mavlink import parse_url   # pymavlink: only when a team is loaded
    try:
        link = parse_url(url)
    except ValueError:
        return ('url', url)
    if link.kind == 'serial':
        return ('serial', link.device)
    host = link.host.strip('[]').lower()
    return ('net', 'this machine' if host in _THIS_MACHINE else host, link.port)


def check_layout(team, source='team config'):
    """Refuse a team whose drones share an endpoint or stand too close (``TeamConfigError``).

    - MAVLink: two drones with the same URL, the same host and port (whatever the direction:
      ``udpout:127.0.0.1:14600`` and ``udpin:0.0.0.0:14600`` meet on one port of this machine),
      or the same serial device.
    - (two drones with the same name or sysid are refused with the fields, above.)
    - homes: two homes that break the cylinder rule for the planning vehicle (radius plus
      ``safety_margin``, half-height): closer than ``2 (radius + safety_margin)`` horizontally
      while within ``2 half_height`` vertically. The planners refuse every switch from such a
      start, so the team would take off and then be stuck until it lands.

    Parameters
    ----------
    team : Team
        The parsed team.
    source : str, optional
        Where the team came from, to prefix the error messages.
    """
    drones, where = team.drones, 'drones'
    seen = {}
    for index, drone in enumerate(drones):
        here = f'{where}[{index}]'
        key = _endpoint(drone.mavlink_url)
        if key in seen:
            other = seen[key]
            what = {'serial': lambda: f'serial device {key[1]}',
                    'net': lambda: f'port {key[2]} on {key[1]}',
                    'url': lambda: 'URL'}[key[0]]()
            raise TeamConfigError(f'{source}: {here}.mavlink_url: {drone.mavlink_url} uses the '
                                  f'{what} of {where}[{other}] ({drones[other].mavlink_url}): '
                                  'every drone needs a MAVLink endpoint of its own')
        seen[key] = index
    vehicle = team.planning_vehicle
    homes = [(index, drone.home) for index, drone in enumerate(drones) if drone.home is not None]
    for a, (i, home_i) in enumerate(homes):
        for j, home_j in homes[a + 1:]:
            horizontal = math.hypot(home_i[0] - home_j[0], home_i[1] - home_j[1])
            vertical = abs(home_i[2] - home_j[2])
            if horizontal < 2.0 * vehicle.radius - 1e-9 \
                    and vertical < 2.0 * vehicle.half_height - 1e-9:
                raise TeamConfigError(
                    f'{source}: {where}[{j}].home: {horizontal:.2f} m from {where}[{i}].home, '
                    f'closer than the safety distance {2.0 * vehicle.radius:.2f} m (2 x (radius '
                    f'{team.vehicle.radius:g} + safety_margin {team.safety_margin:g})): the '
                    'planners would refuse every switch of a team standing there')


def load_team(path):
    """Read and validate the team config at ``path``; see :func:`parse_team`.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML team config.
    """
    try:
        with open(path, encoding='utf-8') as stream:
            data = yaml.safe_load(stream)
    except OSError as error:
        raise TeamConfigError(f'{path}: cannot read team config: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise TeamConfigError(f'{path}: not valid YAML: {error}') from None
    return parse_team(data, str(path))


def default_team(n, base_port=14600):
    """A team of ``n`` drones named ``drone_0 .. drone_{n-1}`` with default settings.

    Drone i links over ``udpout:127.0.0.1:<base_port + i>`` with sysid ``i + 1``.

    Parameters
    ----------
    n : int
        Number of drones, at least 1.
    base_port : int, optional
        UDP port of drone 0; drone ``i`` uses ``base_port + i``.
    """
    if int(n) != n or n < 1:
        raise ValueError(f'n must be a positive integer, got {n!r}')
    drones = tuple(Drone(f'drone_{i}', f'udpout:127.0.0.1:{base_port + i}', i + 1)
                   for i in range(int(n)))
    return Team(drones)
