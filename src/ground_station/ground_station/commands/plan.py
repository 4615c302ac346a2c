"""``formation plan``: goals, assignment, ORCA nominal paths and smoothing, offline.

Writes the plan file of DESIGN.md (``formation-plan/1``) only when the continuous-time check
passes; otherwise exits 1 with the reason in one line and writes nothing.
"""

import argparse
import math
import os
import sys

import numpy as np

from formation_core.flatness import ActuatorLimits
from formation_core.model import HALF_HEIGHT, Limits, NOMINAL_DT, Room, Vehicle
from formation_core.planfile import NominalPath, Plan, write_plan

from ground_station.cli import CommandError
from ground_station.positions import read_positions
from ground_station.progress import ProgressBar

HELP = 'plan a formation switch offline (goals, assignment, ORCA, smoothing) into a plan file'

#: Keys of a pattern spec ``NAME[:key=value,...]``; angles in degrees, lengths in metres.
PATTERN_KEYS = ('scale', 'tilt', 'yaw', 'x', 'y', 'z')


def parse_room(text):
    """``x0,x1,y0,y1,z0,z1`` (m) as a Room, for argparse.

    Parameters
    ----------
    text : str
        ``x0,x1,y0,y1,z0,z1``, m, world ENU.
    """
    try:
        values = [float(v) for v in text.split(',')]
        return Room.from_bounds(values)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f'expected x0,x1,y0,y1,z0,z1: {error}') from None


def _positive(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f'must be positive, got {text}')
    return value


def _count(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be at least 1, got {text}')
    return value


def add_arguments(parser):
    """Add the options of ``formation plan`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    limits, vehicle, room = Limits(), Vehicle(), Room()
    source = parser.add_argument_group('where from and where to (CSV files or patterns)')
    source.add_argument('--starts', metavar='S.csv',
                        help='start positions, one drone a line: x,y,z or name,x,y,z')
    source.add_argument('--goals', metavar='G.csv', help='goal positions, same format')
    source.add_argument('--from', dest='from_pattern', metavar='PATTERN',
                        help='start formation, e.g. circle or circle:scale=2.5,z=2 (keys: '
                        + ', '.join(PATTERN_KEYS) + '; tilt and yaw in degrees)')
    source.add_argument('--to', dest='to_pattern', metavar='PATTERN',
                        help='goal formation, e.g. pentagram:tilt=30')
    source.add_argument('--drones', type=_count, metavar='N', help='team size for patterns')
    parser.add_argument('--assign', choices=('hungarian', 'labelled'), default='hungarian',
                        help='goal assignment (default hungarian: least total squared '
                        'distance; labelled: goal i to drone i)')
    parser.add_argument('--radius', type=_positive, default=vehicle.radius,
                        help=f'vehicle radius, m (default {vehicle.radius:g})')
    parser.add_argument('--half-height', type=_positive, default=HALF_HEIGHT,
                        help=f'vehicle half-height (downwash), m (default {HALF_HEIGHT:g})')
    parser.add_argument('--v-h', type=_positive, default=limits.v_h,
                        help=f'horizontal speed limit, m/s (default {limits.v_h:g})')
    parser.add_argument('--a-h', type=_positive, default=limits.a_h,
                        help=f'horizontal acceleration limit, m/s^2 (default {limits.a_h:g})')
    parser.add_argument('--v-v', type=_positive, default=limits.v_v,
                        help=f'vertical speed limit, m/s (default {limits.v_v:g})')
    parser.add_argument('--a-v', type=_positive, default=limits.a_v,
                        help=f'vertical acceleration limit, m/s^2 (default {limits.a_v:g})')
    parser.add_argument('--room', type=parse_room, default=room, metavar='x0,x1,y0,y1,z0,z1',
                        help='flight volume, m (default '
                        + ','.join(f'{v:g}' for v in room.bounds) + ')')
    parser.add_argument('--dt', type=_positive, default=NOMINAL_DT,
                        help=f'nominal (ORCA) time step, s (default {NOMINAL_DT:g})')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the symmetry-breaking perturbation of the planner '
                        '(default 0)')
    parser.add_argument('--out', default='plan.json', metavar='PLAN.json',
                        help='plan file to write (default plan.json)')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bar on stderr (default: when stderr is a terminal)')


def parse_pattern(text, keys=PATTERN_KEYS):
    """``NAME[:key=value,...]`` as ``(name, {key: number})`` for ``key`` in ``keys``.

    Parameters
    ----------
    text : str
        The pattern spec.
    keys : iterable of str, optional
        The keys allowed.
    """
    name, _, rest = text.partition(':')
    name = name.strip()
    if not name:
        raise CommandError(f'pattern {text!r}: missing name')
    values = {}
    for item in filter(None, (part.strip() for part in rest.split(','))):
        key, equals, value = item.partition('=')
        key = key.strip()
        if not equals or key not in keys:
            raise CommandError(f'pattern {text!r}: expected key=value with key one of '
                               + ', '.join(keys) + f', got {item!r}')
        try:
            number = float(value)
        except ValueError:
            raise CommandError(f'pattern {text!r}: {value!r} is not a number') from None
        if not math.isfinite(number):
            raise CommandError(f'pattern {text!r}: {key} must be finite')
        values[key] = number
    return name, values


def pattern_goals(text, n, radius, half_height, room):
    """Positions of pattern ``text`` for ``n`` drones (pattern_server.shapes.static_goals).

    Parameters
    ----------
    text : str
        The pattern spec ``NAME[:key=value,...]`` (angles in degrees, lengths in m).
    n : int
        Number of drones.
    radius : float
        Vehicle radius, m.
    half_height : float
        Vehicle half-height, m.
    room : formation_core.model.Room
        The room the goals must fit in.
    """
    try:
        from pattern_server.shapes import static_goals
    except ImportError:
        raise CommandError('patterns need the pattern_server package, which is not installed; '
                           'use --starts/--goals') from None
    name, values = parse_pattern(text)
    center = [values.get(axis, default) for axis, default in zip('xyz', Room().center.tolist())]
    try:
        goals = static_goals(name, n, scale=values.get('scale', 1.0), center=tuple(center),
                             yaw=math.radians(values.get('yaw', 0.0)),
                             tilt=math.radians(values.get('tilt', 0.0)), radius=radius,
                             half_height=half_height, room=room)
    except (ValueError, KeyError, TypeError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        raise CommandError(f'pattern {text!r}: {message}') from None
    return np.asarray(goals, dtype=float)


def _sources(args):
    files = args.starts is not None or args.goals is not None
    patterns = args.from_pattern is not None or args.to_pattern is not None
    if files and patterns:
        raise CommandError('give either --starts/--goals or --from/--to/--drones, not both')
    if files:
        if args.starts is None or args.goals is None:
            raise CommandError('--starts and --goals go together')
        if args.drones is not None:
            raise CommandError('--drones is for patterns; the CSV files give the team size')
        start_names, starts = read_positions(args.starts)
        goal_names, goals = read_positions(args.goals)
        if len(starts) != len(goals):
            raise CommandError(f'{len(starts)} starts in {args.starts} but {len(goals)} goals '
                               f'in {args.goals}')
        names = start_names or goal_names or [f'drone_{i}' for i in range(len(starts))]
        if start_names and goal_names:
            if set(start_names) != set(goal_names):
                missing = sorted(set(start_names) ^ set(goal_names))
                raise CommandError(f'the start and goal files name different drones: '
                                   f'{", ".join(missing)}')
            goals = goals[[goal_names.index(name) for name in start_names]]
        return names, starts, goals, {'starts': str(args.starts), 'goals': str(args.goals)}
    if args.from_pattern is None or args.to_pattern is None or args.drones is None:
        raise CommandError('give --starts S.csv --goals G.csv, or --from PATTERN --to PATTERN '
                           '--drones N')
    starts = pattern_goals(args.from_pattern, args.drones, args.radius, args.half_height,
                           args.room)
    goals = pattern_goals(args.to_pattern, args.drones, args.radius, args.half_height,
                          args.room)
    return ([f'drone_{i}' for i in range(args.drones)], starts, goals,
            {'from': args.from_pattern, 'to': args.to_pattern, 'drones': args.drones})


def assign_goals(starts, goals, method):
    """Goals reordered so that drone i flies to row i (pattern_server.assignment.assign).

    Parameters
    ----------
    starts : numpy.ndarray, shape (n, 3)
        Start positions, m, world ENU.
    goals : numpy.ndarray, shape (n, 3)
        Goal positions, m, world ENU.
    method : str
        ``'labelled'`` (keep the order) or an assignment method of pattern_server, e.g.
        ``'hungarian'``.
    """
    if method == 'labelled':
        return goals
    try:
        from pattern_server.assignment import assign
    except ImportError:
        raise CommandError('--assign hungarian needs the pattern_server package, which is not '
                           'installed; use --assign labelled') from None
    order = np.asarray(assign(starts, goals, method=method), dtype=int)
    return goals[order]


def nominal_paths(starts, goals, names, args):
    """The ORCA nominal plan: ``(times, positions (l, n, 3))``.

    Parameters
    ----------
    starts : numpy.ndarray, shape (n, 3)
        Start positions, m, world ENU.
    goals : numpy.ndarray, shape (n, 3)
        Assigned goal positions, m, world ENU.
    names : sequence of str
        Drone names, for the planner's messages.
    args : argparse.Namespace
        The options (vehicle, limits, ``dt``, ``seed``, room).
    """
    try:
        from orca_planner.orca import plan as orca_plan
    except ImportError:
        raise CommandError('the orca_planner package is not installed: no nominal paths') \
            from None
    try:
        times, positions = orca_plan(starts, goals, radius=args.radius,
                                     half_height=args.half_height, v_h=args.v_h, v_v=args.v_v,
                                     dt=args.dt, seed=args.seed, names=names,
                                     room=args.room)
    except (ValueError, RuntimeError, ArithmeticError) as error:
        raise CommandError(f'planner: {error}') from None
    return np.asarray(times, dtype=float), np.asarray(positions, dtype=float)


def run(args):
    """``formation plan``: plan a switch offline and write the plan file; returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: the starts and goals (CSV files or patterns), ``drones``,
        ``assign``, the vehicle (m), the limits (m/s, m/s^2), ``room``, ``dt`` (s),
        ``seed``, ``out`` and ``progress``.
    """
    from spline_smoother.smoother import SmoothingError, smooth_plan

    names, starts, goals, info = _sources(args)
    limits = Limits(args.v_h, args.a_h, args.v_v, args.a_v)
    vehicle = Vehicle(args.radius, args.half_height)
    for label, points in (('start', starts), ('goal', goals)):
        inside = args.room.fits(points, args.radius)
        if not np.all(inside):
            drone = int(np.flatnonzero(~inside)[0])
            raise CommandError(f'the {label} of {names[drone]} '
                               f'{np.round(points[drone], 3).tolist()} is outside the room '
                               f'(with radius {args.radius:g} m)')
    goals = assign_goals(starts, goals, args.assign)
    show = sys.stderr.isatty() if args.progress is None else args.progress
    bar = ProgressBar(show)
    bar('planning', 0, 1)
    times, positions = nominal_paths(starts, goals, names, args)
    bar('planning', 1, 1)
    actuator = ActuatorLimits()
    try:
        result = smooth_plan(times, positions, limits, args.radius, args.half_height, actuator,
                             args.room, names, progress=bar)
    except SmoothingError as error:
        raise CommandError(str(error)) from None
    finally:
        bar.close()
    info.update({'assign': args.assign, 'seed': args.seed, 'planner': 'orca_planner.orca',
                 'nominal_dt': args.dt, 'nominal_duration': float(times[-1] - times[0]),
                 'time_scale': result.time_scale, 'refinement_rounds': result.rounds,
                 'notes': result.notes, 'nominal_plan_times': result.plan_times})
    plan = Plan(names, result.curves, vehicle, limits, result.duration,
                [NominalPath(name, args.dt, positions[:, i]) for i, name in enumerate(names)],
                result.check.as_dict(), args.room, actuator, info)
    directory = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(directory):
        raise CommandError(f'cannot write {args.out}: no directory {directory}')
    write_plan(args.out, plan)
    check = result.check
    print(f'wrote {args.out}: {len(names)} drones, {result.duration:.2f} s '
          f'(nominal {times[-1] - times[0]:.2f} s), min horizontal separation '
          f'{check.min_horizontal_separation:.3f} m, peak speed {check.max_speed_h:.2f} '
          f'm/s horizontal, {check.max_speed_v:.2f} m/s vertical')
    return 0
