"""``formation status``: the team's state as the ground station sees it right now."""

import math
import re
import time

from formation_core import topics
from formation_core.conversions import stamp_seconds
from formation_core.team import load_team
from formation_msgs.msg import TrackingStatus, TrajectorySet, VehicleState
from rclpy.qos import (DurabilityPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)

HELP = 'show the team state: link, armed, mode, tracking error, current pattern'

_STATE = re.compile(r'^/([A-Za-z][A-Za-z0-9_]*)/(mavlink/state|tracking)$')
_TRACKING_STATES = {TrackingStatus.STATE_HOLD: 'hold', TrackingStatus.STATE_TRACKING: 'tracking',
                    TrackingStatus.STATE_FINISHED: 'finished', TrackingStatus.STATE_STALE: 'STALE'}
_LANDED = {VehicleState.LANDED_STATE_ON_GROUND: 'ground', VehicleState.LANDED_STATE_IN_AIR: 'air',
           VehicleState.LANDED_STATE_TAKEOFF: 'takeoff', VehicleState.LANDED_STATE_LANDING:
           'landing'}


def add_arguments(parser):
    parser.add_argument('--config', help='team config: list every drone, even silent ones')
    parser.add_argument('--wait', type=float, default=5.0,
                        help='listen at most this long before printing (s); it prints as soon '
                        'as every drone found has reported')


def _drones(ros, configured):
    """The configured drones and every drone with a state or tracking topic in the graph."""
    found = set(configured)
    for name, _ in ros.helper.get_topic_names_and_types():
        match = _STATE.match(name)
        if match:
            found.add(match.group(1))
    return found


def _natural(name):
    """Sort key: drone_2 before drone_10."""
    return [int(t) if t.isdigit() else t for t in re.split(r'(\d+)', name)]


def run(args):
    from formation_testing.harness import RosHarness
    configured = load_team(args.config).names if args.config else []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with RosHarness() as ros:
        trajectories = ros.collect(TrajectorySet, topics.TRAJECTORIES, latched)
        states, tracking, drones = {}, {}, []
        start = time.monotonic()
        # discovery goes on for the whole wait (a loaded machine discovers late); listening
        # ends early once every drone found so far has reported on both topics and a second
        # has passed
        while time.monotonic() - start < args.wait:
            for drone in _drones(ros, configured) - set(drones):
                drones.append(drone)
                ros.helper.create_subscription(
                    VehicleState, topics.mavlink_state(drone),
                    lambda m, d=drone: states.__setitem__(d, m), 10)
                ros.helper.create_subscription(
                    TrackingStatus, topics.tracking(drone),
                    lambda m, d=drone: tracking.__setitem__(d, m), qos_profile_sensor_data)
            ros.spin_for(0.1)
            heard = drones and all(d in states and d in tracking for d in drones)
            if heard and time.monotonic() - start >= min(1.0, args.wait):
                break
        drones.sort(key=_natural)
        now = ros.helper.get_clock().now().nanoseconds * 1e-9
    if not drones:
        print('no drones heard (no /<drone>/mavlink/state or /<drone>/tracking topics)')
    else:
        print(f'{"drone":<10} {"link":<5} {"armed":<5} {"mode":<10} {"landed":<8} '
              f'{"tracking":<9} {"error m":>7}  {"s_dot":>5}')
    for drone in drones:
        state, status = states.get(drone), tracking.get(drone)
        link = '-' if state is None else ('up' if state.connected else 'LOST')
        armed = '-' if state is None else ('yes' if state.armed else 'no')
        mode = '-' if state is None else (state.mode or '?')
        landed = '-' if state is None else _LANDED.get(state.landed_state, '?')
        track = '-' if status is None else _TRACKING_STATES.get(status.state, '?')
        error = '-' if status is None else f'{status.position_error_norm:.3f}'
        s_dot = '-' if status is None else f'{status.s_dot:.2f}'
        print(f'{drone:<10} {link:<5} {armed:<5} {mode:<10} {landed:<8} {track:<9} '
              f'{error:>7}  {s_dot:>5}')
    if trajectories:
        current = max(trajectories, key=lambda t: t.switch_id)   # the newest switch
        start = stamp_seconds(current.header.stamp)
        end = start + current.duration
        phase = ('starts in %.1f s' % (start - now) if now < start else
                 'flying, %.1f s left' % (end - now) if now < end else 'done')
        separation = current.check.min_horizontal_separation
        print(f'pattern: {current.pattern} (switch {current.switch_id}, {phase}; planned '
              f'minimum separation {"inf" if math.isinf(separation) else f"{separation:.2f}"} m)')
    else:
        print('pattern: none (no trajectories published)')
    return 0
