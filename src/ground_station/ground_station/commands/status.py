"""``formation status``: the team's state as the ground station sees it right now.

From the supervisor when one runs on this machine (its socket: it has heard every stream all
along, so the answer is immediate and complete), else through ROS: listen until every drone
found has reported and the latched plan and health have arrived (at least 1 s, at most
``--wait``). Either way the same table: per drone its health, position, battery, link, armed,
mode, landed state, tracking state, tracking error (only while the vehicle acts on the
setpoints: a landed drone has no tracking error) and virtual-time rate; then what is wrong,
the current pattern and the last team hold.
"""

import math
import re
import time

HELP = ('show the team: health, position, battery, link, mode, tracking, the current pattern '
        'and the last team hold')

_STATE = re.compile(r'^/([A-Za-z][A-Za-z0-9_]*)/(mavlink/state|tracking)$')


def add_arguments(parser):
    """Add the options of ``formation status`` to its parser.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument('--config', help='team config: list every drone, even silent ones')
    parser.add_argument('--wait', type=float, default=5.0,
                        help='without a supervisor: listen at most this long (s); it prints '
                             'as soon as every drone found and the latched plan have arrived')
    parser.add_argument('--ros', action='store_true',
                        help='listen through ROS even when a supervisor runs here')


def _natural(name):
    """Sort key: drone_2 before drone_10."""
    return [int(t) if t.isdigit() else t for t in re.split(r'(\d+)', name)]


# printing ---------------------------------------------------------------------------------
def _cell(value, form='{}', missing='-'):
    return missing if value is None else form.format(value)


def _battery(row):
    volts, percent = row.get('battery_voltage'), row.get('battery_remaining')
    parts = ([f'{volts:.1f}V'] if volts is not None else []) + \
        ([f'{percent:d}%'] if percent is not None else [])
    return ' '.join(parts) or '-'


def _clock(stamp):
    return time.strftime('%H:%M:%S', time.localtime(stamp)) + f'.{int(stamp * 10) % 10}'


def format_status(status):
    """The lines ``formation status`` prints for a status dict (the supervisor's form).

    Parameters
    ----------
    status : dict
        The status: ``drones`` (one dict per drone) and the plan and hold fields.
    """
    lines = []
    drones = status['drones']
    if not drones:
        return ['no drones heard (no /<drone>/mavlink/state or /<drone>/tracking topics)']
    lines.append(f'{"drone":<10} {"health":<7} {"x":>6} {"y":>6} {"z":>5}  {"battery":<10} '
                 f'{"link":<5} {"armed":<5} {"mode":<10} {"landed":<8} {"tracking":<9} '
                 f'{"error m":>7}  {"s_dot":>5}')
    for row in drones:
        health = row.get('healthy')
        health = '?' if health is None else ('ok' if health else 'FAULT')
        position = row.get('position')
        x, y, z = ('-', '-', '-') if position is None else (f'{v:.2f}' for v in position)
        link = row.get('link')
        link = '-' if link is None else ('up' if link == 'up' else 'LOST')
        armed = row.get('armed')
        armed = '-' if armed is None else ('yes' if armed else 'no')
        lines.append(
            f'{row["drone"]:<10} {health:<7} {x:>6} {y:>6} {z:>5}  {_battery(row):<10} '
            f'{link:<5} {armed:<5} {_cell(row.get("mode")) or "?":<10} '
            f'{_cell(row.get("landed")):<8} {_cell(row.get("tracking")):<9} '
            f'{_cell(row.get("error"), "{:.3f}"):>7}  {_cell(row.get("s_dot"), "{:.2f}"):>5}')
    for row in drones:
        if row.get('problem'):
            lines.append(f'{row["drone"]}: {row["problem"]}')
        if row.get('ready') is False and row.get('not_ready_reason') and \
                row.get('landed') == 'ground':
            lines.append(f'{row["drone"]}: not ready to arm: {row["not_ready_reason"]}')
    pattern, now = status.get('pattern'), status['now']
    if pattern is None:
        lines.append('pattern: none (no trajectories published)')
    else:
        start, end = pattern['start'], pattern['start'] + pattern['duration']
        if pattern.get('held'):
            phase = 'stopped by a team hold'
        elif now < start:
            phase = f'starts in {start - now:.1f} s'
        elif now < end:
            phase = f'flying, {end - now:.1f} s left'
        else:
            phase = 'done'
        separation = pattern['min_separation']
        separation = 'inf' if separation is None or math.isinf(separation) \
            else f'{separation:.2f}'
        lines.append(f'pattern: {pattern["pattern"] or "?"} (switch {pattern["switch_id"]}, '
                     f'{phase}; planned minimum separation {separation} m)')
    hold = status.get('hold')
    if hold is not None:
        lines.append(f'last team hold: {hold["hold_id"]} at {_clock(hold["stamp"])} '
                     f'(switches up to {hold["switch_id"]}): {hold["reason"]}')
    if status.get('source') == 'ros':
        lines.append('(no supervisor on this machine: heard through ROS'
                     + ('' if status.get('health_heard') else ', no health report') + ')')
    return lines


# the ROS way ------------------------------------------------------------------------------
def _drones(ros, configured):
    """The configured drones and every drone with a state or tracking topic in the graph."""
    found = set(configured)
    for name, _ in ros.helper.get_topic_names_and_types():
        match = _STATE.match(name)
        if match:
            found.add(match.group(1))
    return found


def _latched_pending(subscription, received):
    """True while a publisher of a latched topic is matched but its message has not come."""
    return subscription.get_publisher_count() > 0 and not received


def listen(configured, wait):
    """The status dict from ROS topics (no supervisor on this machine).

    Parameters
    ----------
    configured : sequence of str
        Drones of the team config, listed even when silent.
    wait : float
        Longest time to listen, s.
    """
    from formation_core import topics
    from formation_core.conversions import stamp_seconds
    from formation_msgs.msg import (TeamHealth, TeamHold, TrackingStatus, TrajectorySet,
                                    VehicleState)
    from formation_testing.harness import latched_qos, RosHarness
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import qos_profile_sensor_data
    landed = {VehicleState.LANDED_STATE_ON_GROUND: 'ground',
              VehicleState.LANDED_STATE_IN_AIR: 'air',
              VehicleState.LANDED_STATE_TAKEOFF: 'takeoff',
              VehicleState.LANDED_STATE_LANDING: 'landing'}
    tracking_states = {TrackingStatus.STATE_HOLD: 'hold',
                       TrackingStatus.STATE_TRACKING: 'tracking',
                       TrackingStatus.STATE_FINISHED: 'finished',
                       TrackingStatus.STATE_STALE: 'stale'}
    with RosHarness() as ros:
        trajectories, health, holds = [], [], []
        subscriptions = [
            (ros.helper.create_subscription(TrajectorySet, topics.TRAJECTORIES,
                                            trajectories.append, latched_qos()), trajectories),
            (ros.helper.create_subscription(TeamHealth, topics.HEALTH, health.append,
                                            latched_qos()), health),
            (ros.helper.create_subscription(TeamHold, topics.TEAM_HOLD, holds.append,
                                            latched_qos()), holds)]
        states, tracking, poses, drones = {}, {}, {}, []
        start = time.monotonic()
        # discovery goes on for the whole wait (a loaded machine discovers late); listening
        # ends once every drone found has reported on both topics, every latched topic with
        # a publisher has delivered, and a second has passed
        while time.monotonic() - start < wait:
            for drone in _drones(ros, configured) - set(drones):
                drones.append(drone)
                ros.helper.create_subscription(
                    VehicleState, topics.mavlink_state(drone),
                    lambda m, d=drone: states.__setitem__(d, m), 10)
                ros.helper.create_subscription(
                    TrackingStatus, topics.tracking(drone),
                    lambda m, d=drone: tracking.__setitem__(d, m), qos_profile_sensor_data)
                ros.helper.create_subscription(
                    PoseStamped, topics.uwb_pose(drone),
                    lambda m, d=drone: poses.__setitem__(d, m), qos_profile_sensor_data)
            ros.spin_for(0.1)
            heard = drones and all(d in states and d in tracking for d in drones)
            latched = not any(_latched_pending(s, got) for s, got in subscriptions)
            if heard and latched and time.monotonic() - start >= min(1.0, wait):
                break
        now = ros.helper.get_clock().now().nanoseconds * 1e-9
    drones.sort(key=_natural)
    judged = {}
    if health:
        judged = {d.drone: d for d in health[-1].drones}
    rows = []
    for name in drones:
        state, status, pose = states.get(name), tracking.get(name), poses.get(name)
        verdict = judged.get(name)
        row = {'drone': name, 'healthy': None if verdict is None else verdict.healthy,
               'problem': '' if verdict is None else verdict.problem}
        if pose is not None:
            p = pose.pose.position
            row['position'] = [p.x, p.y, p.z]
        if state is not None:
            row.update(link='up' if state.connected else 'lost', armed=state.armed,
                       mode=state.mode, landed=landed.get(state.landed_state, '?'),
                       ready=state.ready, not_ready_reason=state.not_ready_reason,
                       battery_voltage=None if not math.isfinite(state.battery_voltage)
                       else state.battery_voltage,
                       battery_remaining=None if state.battery_remaining < 0
                       else state.battery_remaining)
            if not state.connected and not row['problem']:
                row['problem'] = 'link lost' + (f' ({state.message})' if state.message else '')
        elif not row['problem']:
            row['problem'] = 'link lost: no vehicle state heard (is mavlink_bridge running?)'
            row['link'] = 'lost'
        if status is not None:
            row.update(tracking=tracking_states.get(status.state, '?'), acting=status.acting,
                       s_dot=status.s_dot,
                       error=status.position_error_norm if status.acting else None)
        rows.append(row)
    pattern = None
    if trajectories:
        current = max(trajectories, key=lambda t: t.switch_id)   # the newest switch
        hold = holds[-1] if holds else None
        pattern = {'switch_id': current.switch_id, 'pattern': current.pattern,
                   'start': stamp_seconds(current.header.stamp), 'duration': current.duration,
                   'min_separation': current.check.min_horizontal_separation,
                   'held': hold is not None and current.switch_id <= hold.switch_id
                   and stamp_seconds(hold.header.stamp) < stamp_seconds(current.header.stamp)
                   + current.duration}
    hold = None
    if holds:
        last = holds[-1]
        hold = {'hold_id': last.hold_id, 'stamp': stamp_seconds(last.header.stamp),
                'reason': last.reason, 'switch_id': last.switch_id}
    return {'now': now, 'source': 'ros', 'drones': rows, 'pattern': pattern, 'hold': hold,
            'health_heard': bool(health)}


def run(args):
    """``formation status``: print the team status (from the supervisor, else from ROS topics);
    returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options: ``config``, ``wait`` (s) and ``ros``.
    """
    from ground_station.operator import NoSupervisor, request
    configured = []
    if args.config:
        from formation_core.team import load_team
        configured = load_team(args.config).names
    status = None
    if not args.ros:
        try:
            status = request('status', wait=5.0)['status']
        except (NoSupervisor, TimeoutError):
            status = None
    if status is None:
        status = listen(configured, args.wait)
    elif configured:
        known = {row['drone'] for row in status['drones']}
        status['drones'] += [{'drone': name, 'problem': 'not supervised (not in the '
                              "supervisor's team)"} for name in configured if name not in known]
    for line in format_status(status):
        print(line)
    return 0
