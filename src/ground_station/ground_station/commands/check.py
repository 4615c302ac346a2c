"""``formation check PLAN``: run the plan checker on a plan file and print a short table.

Exit status 0 when the plan is safe, 1 when it is not (or the file is unusable). The room is
``--room`` when given, else the plan file's ``room``, else ``formation_core.model.Room()``
(the DESIGN.md default); the output says which. Starts and goals are the first and last
points of the ``nominal`` paths, which must then name exactly the drones of
``trajectories``.
"""

import argparse
import json
import math
import sys

from formation_core.model import Room
from formation_core.planfile import json_value, read_plan

from ground_station.cli import CommandError
from ground_station.commands.plan import parse_room
from spline_smoother.checks import check_plan

HELP = 'check a plan file over continuous time (exit status 1 when unsafe)'


def add_arguments(parser):
    """Add the options of ``formation check`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('plan', metavar='PLAN', help='plan file (formation-plan/1 JSON)')
    parser.add_argument('--dt', type=float, default=0.05,
                        help='initial sampling step of the separation search, s (default '
                        '0.05; the verdict is over continuous time either way)')
    parser.add_argument('--room', type=parse_room, default=None, metavar='x0,x1,y0,y1,z0,z1',
                        help='flight volume, m (default: the room in the plan file, else '
                        + ','.join(f'{v:g}' for v in Room().bounds) + ')')
    parser.add_argument('--require-hover', action=argparse.BooleanOptionalAction,
                        default=True,
                        help='count trajectories that do not start and end hovering as unsafe '
                        '(default: yes, a plan is flown from a hover to a hover)')
    parser.add_argument('--json', action='store_true',
                        help='print the full report as JSON instead of the table')


def plan_room(plan, room=None):
    """``(room, source)``: ``room`` when given, else the plan file's, else ``Room()``.

    Parameters
    ----------
    plan : formation_core.planfile.Plan
        The loaded plan.
    room : formation_core.model.Room, optional
        The room given on the command line (``--room``).
    """
    if room is not None:
        return room, '--room'
    if plan.room is not None:
        return plan.room, 'the plan file'
    return Room(), 'default, the plan file has none'


def endpoints(plan):
    """``(starts, goals)`` from the nominal paths in ``plan.drones`` order, or ``(None, None)``
    when the file has none; :class:`CommandError` when they do not match the trajectories.

    Parameters
    ----------
    plan : formation_core.planfile.Plan
        The loaded plan.
    """
    if not plan.nominal:
        return None, None
    names = [path.drone for path in plan.nominal]
    if len(names) != len(plan.drones) or set(names) != set(plan.drones):
        extra = sorted(set(names) - set(plan.drones))
        missing = sorted(set(plan.drones) - set(names))
        detail = '; '.join(part for part in (
            f'no trajectory for {", ".join(extra)}' if extra else '',
            f'no nominal path for {", ".join(missing)}' if missing else '') if part)
        raise CommandError(f'nominal lists {len(names)} drones, trajectories '
                           f'{len(plan.drones)} '
                           + (f'({detail})' if detail else '(a name appears twice)')
                           + ': starts and goals cannot be checked')
    by_name = {path.drone: path for path in plan.nominal}
    return ([by_name[name].points[0] for name in plan.drones],
            [by_name[name].points[-1] for name in plan.drones])


def check_plan_file(plan, dt=0.05, room=None, require_hover=True):
    """The checker's report for a loaded :class:`formation_core.planfile.Plan`.

    ``room`` overrides the plan file's (see :func:`plan_room`). The report is the plan-file
    form of :class:`spline_smoother.checks.PlanReport` (``PlanReport.as_dict``) and also holds
    ``room`` (the bounds checked, m) and ``room_source``.

    Parameters
    ----------
    plan : formation_core.planfile.Plan
        The loaded plan.
    dt : float, optional
        Initial sampling step of the separation search, s.
    room : formation_core.model.Room, optional
        Overrides the plan file's room.
    require_hover : bool, optional
        Count trajectories that do not start and end hovering as unsafe.
    """
    starts, goals = endpoints(plan)
    room, source = plan_room(plan, room)
    report = check_plan(plan.trajectories, plan.vehicle.radius, plan.vehicle.half_height,
                        plan.limits, room, plan.drones, starts, goals, plan.actuator, dt,
                        require_hover=require_hover).as_dict()
    report['room'] = list(room.bounds)
    report['room_source'] = source
    end = max(curve.end for curve in plan.trajectories)
    if abs(end - plan.duration) > 1e-6:
        message = f'the file says duration {plan.duration:g} s, the trajectories end at {end:g} s'
        report['failures'].append(message)
        report['safe'] = False
        report['message'] = report['message'] or message
    return report


def _yes(flag):
    return '-' if flag is None else ('yes' if flag else 'NO')


def table(plan, report, source):
    """The report as lines of text.

    Parameters
    ----------
    plan : formation_core.planfile.Plan
        The loaded plan.
    report : dict
        Its report from :func:`check_plan_file`.
    source : str
        The plan file's name, for the first line.
    """
    radius, half = plan.vehicle.radius, plan.vehicle.half_height
    limits = plan.limits
    x0, x1, y0, y1, z0, z1 = report['room']
    lines = [f'{source}: {len(plan.drones)} drones, {report["duration"]:.2f} s, radius '
             f'{radius:g} m, half-height {half:g} m',
             f'room: x {x0:g}..{x1:g}, y {y0:g}..{y1:g}, z {z0:g}..{z1:g} m '
             f'({report["room_source"]})']
    rows = [('check', 'value', 'limit', 'ok', '')]
    separation = report['min_horizontal_separation']
    where = ''
    if report['worst_pair']:
        where = (f'{report["worst_pair"][0]}/{report["worst_pair"][1]} at '
                 f'{report["worst_time"]:.2f} s')
    rows.append(('min horizontal separation (m)',
                 'inf' if math.isinf(separation) else f'{separation:.3f}',
                 f'>= {2 * radius:g}', _yes(report['separation_ok']), where))
    for key, label, bound in (('max_speed_h', 'max horizontal speed (m/s)', limits.v_h),
                              ('max_speed_v', 'max vertical speed (m/s)', limits.v_v),
                              ('max_accel_h', 'max horizontal accel (m/s^2)', limits.a_h),
                              ('max_accel_v', 'max vertical accel (m/s^2)', limits.a_v)):
        rows.append((label, f'{report[key]:.3f}', f'<= {bound:g}',
                     _yes(report[key] <= bound * (1 + 1e-9) + 1e-12), ''))
    if 'max_tilt' in report:
        rows.append(('max tilt (deg)', f'{math.degrees(report["max_tilt"]):.2f}',
                     f'<= {math.degrees(plan.actuator.max_tilt):.3g}',
                     _yes(report['max_tilt'] <= plan.actuator.max_tilt + 1e-12), ''))
        rows.append(('specific thrust (m/s^2)',
                     f'{report["min_thrust"]:.2f}..{report["max_thrust"]:.2f}',
                     f'{plan.actuator.thrust_min:.3g}..{plan.actuator.thrust_max:.3g}',
                     _yes(report['actuator_ok']), ''))
    rows.append(('inside the room', '', '', _yes(report['room_ok']), ''))
    rows.append(('starts and goals reached', '', '',
                 _yes(None if report['start_reached'] is None
                      else report['start_reached'] and report['goal_reached']), ''))
    rows.append(('hover at both ends', '', '', _yes(report['hover_ends']),
                 '' if report['hover_required'] else '(not required)'))
    rows.append(('synchronized arrival', '', '', _yes(report['synchronized']), ''))
    widths = [max(len(row[k]) for row in rows) for k in range(4)]
    for row in rows:
        lines.append('  '.join(cell.ljust(width) for cell, width in zip(row[:4], widths))
                     + ('  ' + row[4] if row[4] else ''))
    lines.append('SAFE' if report['safe'] else f'UNSAFE: {report["message"]}')
    return lines


def run(args):
    """``formation check``: check a plan file: print its report; exit status 0 when the plan is
    safe, 1 when not.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: PLAN (the plan file), ``dt`` (s), ``room``, ``require_hover`` and
        ``json``.
    """
    plan = read_plan(args.plan)
    if not math.isfinite(args.dt) or args.dt <= 0:
        raise ValueError(f'--dt must be positive, got {args.dt}')
    report = check_plan_file(plan, args.dt, args.room, args.require_hover)
    if args.json:
        json.dump(json_value(report), sys.stdout, indent=1)
        sys.stdout.write('\n')
    else:
        print('\n'.join(table(plan, report, args.plan)))
    return 0 if report['safe'] else 1
