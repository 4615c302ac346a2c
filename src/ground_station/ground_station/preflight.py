"""The pre-flight check of ``formation fly``: may this team of real vehicles take off?

Plain rules (no rclpy; the caller passes each drone's last ``VehicleState`` and UWB position,
and the ages of both). A drone passes when:

1. its bridge state is there and says ``connected`` (a heartbeat within the link timeout);
2. it is not armed yet (the fly arms it; an armed vehicle is someone else's flight);
3. its battery is charged above the threshold: ``battery_remaining`` (percent) at least
   ``min_battery``; with ``min_voltage`` > 0 also ``battery_voltage`` at least that. A battery
   whose charge is unknown (``battery_remaining`` -1) passes only on its voltage: with
   ``min_voltage`` given and a voltage reported at least that; otherwise it is refused (an
   unknown charge is never taken as a full one). Checked before readiness: a low battery is
   the plainer reason when the autopilot's own prearm check refuses it too;
4. ``ready``: the autopilot's own prearm state as the bridge reads it (``not_ready_reason``
   says why not);
5. its UWB position (what its controller flies by) is fresh and inside the room (up to
   :data:`FLOOR_TOLERANCE` under the floor: UWB noise on a drone standing there).

The first rule a drone breaks is its reason.
"""

from dataclasses import dataclass
import math

#: Default threshold of ``formation fly --min-battery``, percent.
MIN_BATTERY = 50.0
#: Default maximum age of the UWB position and the bridge state, s.
MAX_AGE = 2.0
#: How far below the room's floor a UWB position still counts as inside, m (UWB noise).
FLOOR_TOLERANCE = 0.3


@dataclass(frozen=True)
class Problem:
    """Why one drone may not take off.

    Attributes
    ----------
    drone : str
        The drone.
    reason : str
        Why it may not take off.
    """

    drone: str
    reason: str

    def __str__(self):
        return f'{self.drone}: {self.reason}'


def check_drone(name, state, position, room, min_battery=MIN_BATTERY, min_voltage=0.0,
                state_age=0.0, position_age=0.0, max_age=MAX_AGE):
    """The reason ``name`` may not take off, or None when it may.

    Parameters
    ----------
    name : str
        The drone.
    state : formation_msgs/VehicleState or None
        Its last bridge state (any object with the same fields); None: none received.
    position : sequence of 3 floats or None
        Its last UWB position, m, world ENU; None: none received.
    room : formation_core.model.Room
        The flight volume.
    min_battery : float
        Lowest charge to take off with, percent.
    min_voltage : float
        Lowest pack voltage, V; 0: not checked (and an unknown charge is refused).
    state_age, position_age : float
        How old ``state`` and ``position`` are, s.
    max_age : float
        Oldest state or position that counts, s.
    """
    if state is None:
        return 'not connected (no state from mavlink_bridge)'
    if not state.connected:
        return f'not connected ({state.message or "no heartbeat"})'
    if state_age > max_age:
        return f'not connected (last bridge state {state_age:.1f} s old)'
    if state.armed:
        return 'already armed'
    remaining, voltage = int(state.battery_remaining), float(state.battery_voltage)
    if remaining >= 0 and remaining < min_battery:
        return f'battery {remaining} % < {min_battery:g} % (--min-battery)'
    if min_voltage > 0.0 and math.isfinite(voltage) and voltage < min_voltage:
        return f'battery {voltage:.2f} V < {min_voltage:g} V (--min-voltage)'
    if remaining < 0 and not (min_voltage > 0.0 and math.isfinite(voltage)):
        what = (f'{voltage:.2f} V reported, no --min-voltage to judge it'
                if math.isfinite(voltage) else 'neither percent nor voltage reported')
        return f'battery charge unknown ({what})'
    if not state.ready:
        return f'not ready: {state.not_ready_reason or "the autopilot gives no reason"}'
    if position is None:
        return 'no UWB position'
    if position_age > max_age:
        return f'UWB position {position_age:.1f} s old'
    if not inside(position, room):
        where = ', '.join(f'{v:.2f}' for v in position)
        return f'outside the room: UWB position ({where}) m, room {list(room.bounds)}'
    return None


def inside(position, room, floor=FLOOR_TOLERANCE):
    """Whether ``position`` (m, world ENU) is in ``room``, up to ``floor`` below its floor
    (a drone standing on the floor reads a few centimetres under it through UWB noise).

    Parameters
    ----------
    position : sequence of 3 floats
        Position, m, world ENU.
    room : formation_core.model.Room
        The flight volume.
    floor : float, optional
        How far below the floor still counts as inside, m.
    """
    x, y, z = (float(v) for v in position)
    if not all(math.isfinite(v) for v in (x, y, z)):
        return False
    return (room.x_min <= x <= room.x_max and room.y_min <= y <= room.y_max
            and room.z_min - floor <= z <= room.z_max)


def check_team(names, states, positions, room, min_battery=MIN_BATTERY, min_voltage=0.0,
               state_ages=None, position_ages=None, max_age=MAX_AGE):
    """Every :class:`Problem` of the team, in team order (empty: it may take off).

    ``states`` and ``positions`` (and the ages) are dicts by drone name; a missing entry is
    "none received".

    Parameters
    ----------
    names : sequence of str
        The drones, in team order.
    states : dict
        Drone name -> last bridge state (formation_msgs/VehicleState).
    positions : dict
        Drone name -> last UWB position, m, world ENU.
    room : formation_core.model.Room
        The flight volume.
    min_battery : float, optional
        Lowest charge to take off with, percent.
    min_voltage : float, optional
        Lowest pack voltage, V; 0: not checked.
    state_ages, position_ages : dict, optional
        Drone name -> age of its state and position, s (missing: 0).
    max_age : float, optional
        Oldest state or position that counts, s.
    """
    state_ages, position_ages = state_ages or {}, position_ages or {}
    problems = []
    for name in names:
        reason = check_drone(name, states.get(name), positions.get(name), room, min_battery,
                             min_voltage, state_ages.get(name, 0.0),
                             position_ages.get(name, 0.0), max_age)
        if reason is not None:
            problems.append(Problem(name, reason))
    return problems


def summary(problems):
    """One line for the operator: every drone that may not take off and why.

    Parameters
    ----------
    problems : sequence of Problem
        The problems of :func:`check_team`.
    """
    return 'pre-flight check failed: ' + '; '.join(str(p) for p in problems)
