"""The operator console's state: what the page shows and which commands it offers (no rclpy).

The console (``formation console``, :mod:`ground_station.console_server`) is a thin client of
the supervisor and pattern_server: it shows the supervisor's status (the dict ``formation
status`` prints, :meth:`ground_station.supervisor_node.Supervisor.status`), the current
TrajectorySet sampled with :mod:`formation_core.bspline`, the current goals and the switch
history, and calls the same services as the ``formation`` commands. This module holds that
state for every browser tab at once (:class:`ConsoleState`) and says which command would be
refused right now (:func:`controls`), from the supervisor's own status, so the page can
disable its button and say why. The services still decide: a command the page sends anyway
is answered with the service's own reason.
"""

import math
import threading
import time

import numpy as np

#: the commands the page offers, in its order
COMMANDS = ('takeoff', 'switch', 'hold', 'land', 'emergency')
#: how many points each planned path is drawn with
PATH_SAMPLES = 60
#: how many entries the switch history and the command log keep
HISTORY_LENGTH = 50


def airborne(row):
    """True when the supervisor's row says the vehicle is off the ground (or unknown).

    Parameters
    ----------
    row : dict
        One drone's row of the supervisor's status (its ``landed`` field).
    """
    return row.get('landed') not in (None, 'ground')


def controls(status, pending=(), now=None):
    """Which command the page offers now: op -> '' (enabled) or why it would be refused.

    The reasons mirror the services' own refusals, read from the supervisor's status:

    - ``takeoff``: the supervisor refuses it while a drone is unhealthy; offered only while
      every drone is on the ground (a takeoff of a flying team would only end its plan);
    - ``switch``: pattern_server refuses it while a drone is unhealthy or does not accept
      setpoints (landed, another mode), and while the last switch is still being planned or
      flown (unless a team hold ended it);
    - ``hold`` and ``land``: offered while a drone is off the ground;
    - ``emergency``: always offered (it never waits for a rule; with no supervisor the
      command lands through the bridge).

    Parameters
    ----------
    status : dict or None
        The supervisor's status, None when no supervisor answers.
    pending : iterable of str
        Commands sent and not answered yet (a second one would be refused or repeat it).
    now : float, optional
        Wall time, s (default: the status's ``now``).

    Returns
    -------
    dict
        One entry per name of :data:`COMMANDS`.
    """
    pending = set(pending)
    if status is None:
        why = 'no supervisor answers on this machine (start scripts/supervisor CONFIG)'
        return {op: ('' if op == 'emergency' else why) for op in COMMANDS}
    drones = status.get('drones') or []
    now = status.get('now', time.time()) if now is None else now
    sick = [row['drone'] for row in drones if not row.get('healthy')]
    sick_reason = ('unhealthy: ' + '; '.join(
        f'{row["drone"]} ({row.get("problem") or "?"})' for row in drones
        if not row.get('healthy'))) if sick else ''
    flying = [row['drone'] for row in drones if airborne(row)]
    result = {}
    if 'takeoff' in pending:
        result['takeoff'] = 'a takeoff is under way'
    elif sick:
        result['takeoff'] = sick_reason
    elif flying:
        result['takeoff'] = f'in the air: {", ".join(flying)}'
    else:
        result['takeoff'] = ''
    not_accepting = [row['drone'] for row in drones if not row.get('accepting')]
    pattern = status.get('pattern')
    if 'switch' in pending:
        result['switch'] = 'a switch is being planned'
    elif sick:
        result['switch'] = sick_reason
    elif not_accepting:
        result['switch'] = (f'not accepting setpoints (not airborne and holding): '
                            f'{", ".join(not_accepting)}')
    elif 'takeoff' in pending:
        result['switch'] = 'a takeoff is under way'
    elif pattern is not None and not pattern.get('held') and \
            now < pattern['start'] + pattern['duration']:
        result['switch'] = (f'switch {pattern["switch_id"]} ({pattern.get("pattern") or "?"}) '
                            f'is still flying ({pattern["start"] + pattern["duration"] - now:.1f}'
                            ' s left)')
    else:
        result['switch'] = ''
    grounded = '' if flying else 'every drone is on the ground'
    result['hold'] = grounded
    result['land'] = 'a landing is under way' if 'land' in pending else grounded
    result['emergency'] = ''
    return result


def sample_curves(curves, count=PATH_SAMPLES):
    """Each curve sampled at ``count`` evenly spaced times of its domain.

    Parameters
    ----------
    curves : dict
        drone -> :class:`formation_core.bspline.BSplineCurve` (world ENU, m).
    count : int, optional
        Samples per curve.

    Returns
    -------
    dict
        drone -> list of [x, y, z] (m), rounded to mm.
    """
    paths = {}
    for name, curve in curves.items():
        times = np.linspace(curve.start, curve.end, max(2, int(count)))
        points = np.asarray(curve.evaluate(times), dtype=float).reshape(len(times), -1)
        paths[name] = np.round(points[:, :3], 3).tolist()
    return paths


def _finite(value):
    return None if value is None or not math.isfinite(value) else float(value)


def json_safe(value):
    """``value`` with every non-finite float replaced by None (JSON has no inf or NaN, and a
    browser's ``JSON.parse`` refuses Python's ``Infinity``: a plan with no overlapping pair
    has an infinite minimum separation).

    Parameters
    ----------
    value : object
        A float, dict, list or tuple of these (converted recursively), or anything else
        (kept).
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


class ConsoleState:
    """What every tab of the console shows; thread-safe (ROS thread, web loop, workers).

    Parameters
    ----------
    team : formation_core.team.Team
        The team config: names, vehicle size, room.
    """

    def __init__(self, team):
        self.team = team
        self.lock = threading.Lock()
        self.status = None
        self.status_error = 'waiting for the supervisor'
        self.plan = None
        self.goals = None
        self.history = []
        self.events = []
        self.pending = {}
        self.patterns = []
        self.event_id = 0

    # inputs --------------------------------------------------------------------------------
    def set_status(self, status, error=''):
        """Keep the supervisor's latest status, or why there is none.

        Parameters
        ----------
        status : dict or None
            The supervisor's status (as ``formation status`` gets it); None when
            unavailable.
        error : str, optional
            Why there is no status, shown on the page.
        """
        with self.lock:
            self.status, self.status_error = status, error

    def set_plan(self, switch_id, pattern, start, duration, min_separation, safe, curves):
        """A TrajectorySet arrived (``curves``: drone -> BSplineCurve).

        Parameters
        ----------
        switch_id : int
            The switch the plan answers.
        pattern : str
            Its pattern name.
        start : float
            Start time of the plan, s.
        duration : float
            Its length, s.
        min_separation : float
            Minimum horizontal separation of the plan, m (inf: no overlapping pair).
        safe : bool
            The plan check passed.
        curves : dict
            Drone name -> :class:`formation_core.bspline.BSplineCurve` (m, world ENU).
        """
        paths = sample_curves(curves)
        entry = {'switch_id': int(switch_id), 'pattern': pattern, 'start': float(start),
                 'duration': float(duration), 'min_separation': _finite(min_separation),
                 'safe': bool(safe)}
        with self.lock:
            self.plan = dict(entry, paths=paths)
            self.history = [h for h in self.history if h['switch_id'] != entry['switch_id']]
            self.history.append(entry)
            self.history.sort(key=lambda h: h['switch_id'])
            del self.history[:-HISTORY_LENGTH]

    def set_goals(self, switch_id, pattern, goals):
        """A FormationGoals arrived (``goals``: drone -> (x, y, z)).

        Parameters
        ----------
        switch_id : int
            The switch the goals are for.
        pattern : str
            Its pattern name.
        goals : dict
            Drone name -> goal (x, y, z), m, world ENU.
        """
        with self.lock:
            self.goals = {'switch_id': int(switch_id), 'pattern': pattern,
                          'goals': {n: [round(float(v), 3) for v in g]
                                    for n, g in goals.items()}}

    def set_patterns(self, patterns):
        """pattern_server's patterns: list of (name, kind, description).

        Parameters
        ----------
        patterns : iterable of (str, str, str)
            Name, kind (static or dynamic) and description of each pattern.
        """
        with self.lock:
            self.patterns = [{'name': n, 'kind': k, 'description': d} for n, k, d in patterns]

    def begin(self, op):
        """Note that command ``op`` was sent (the page shows it as waiting).

        Parameters
        ----------
        op : str
            The command, e.g. ``'switch'``.
        """
        with self.lock:
            self.pending[op] = time.time()

    def end(self, op, request, answer):
        """A command was answered: log it for every tab; returns the log entry.

        Parameters
        ----------
        op : str
            The command.
        request : dict
            Its request fields.
        answer : dict
            The answer (``ok``, ``message``, ``failed`` and the switch fields).
        """
        with self.lock:
            self.pending.pop(op, None)
            self.event_id += 1
            event = {'id': self.event_id, 'time': time.time(), 'op': op, 'request': request,
                     'ok': bool(answer.get('ok')), 'message': str(answer.get('message', '')),
                     'failed': list(answer.get('failed') or [])}
            for key in ('switch_id', 'duration', 'min_separation'):
                if key in answer:
                    event[key] = answer[key]
            self.events.append(event)
            del self.events[:-HISTORY_LENGTH]
            return event

    # output --------------------------------------------------------------------------------
    def snapshot(self):
        """The whole state as one JSON-able dict (what the page receives 10 times a second)."""
        team = self.team
        with self.lock:
            status, plan, goals = self.status, self.plan, self.goals
            history = [dict(h) for h in self.history]
            events, pending = list(self.events), dict(self.pending)
            patterns, error = list(self.patterns), self.status_error
        now = time.time() if status is None else status['now']
        hold = None if status is None else status.get('hold')
        for entry in history:
            entry['held'] = bool(hold and entry['switch_id'] <= hold['switch_id']
                                 and hold['stamp'] < entry['start'] + entry['duration'])
            entry['flying'] = entry['start'] <= now < entry['start'] + entry['duration'] \
                and not entry['held']
        return json_safe({
            'now': now,
            'team': {'drones': team.names, 'radius': team.vehicle.radius,
                     'half_height': team.vehicle.half_height,
                     'room': list(team.room.bounds)},
            'status': status, 'status_error': '' if status is not None else error,
            'plan': plan, 'goals': goals, 'history': history, 'events': events,
            'pending': sorted(pending), 'patterns': patterns,
            'controls': controls(status, pending, now),
        })
