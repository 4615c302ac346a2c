"""What one tick of the markers node costs: drawing, conversion and serialization.

The node's way (paths sampled once per plan, Markers reused in place, the paths, goals and room
sent once a second) against the plain way (everything sampled, converted and serialized at
every 10 Hz tick), for teams flying a 30 s switch. Prints ms per tick, bytes per second and
the ratio. No DDS: what is left of a publish is the middleware's copy of the bytes.

    tools/with_env python bench/markers_cost.py [--drones 6 50] [--ticks 50]
"""

import argparse
import os
import time

from rclpy.serialization import serialize_message

from builtin_interfaces.msg import Time
from formation_core.model import Room
from ground_station.markers import marker_array, path_points, STATIC_NAMESPACES, team_markers
from ground_station.synthetic import line_curve


def team(n):
    starts = {f'drone_{i}': (0.5 + (i % 7), 1.0 + 2.0 * (i // 7) % 14, 1.5 + (i // 49))
              for i in range(n)}
    curves = {d: line_curve(p, (p[0], 15.0 - p[1], p[2]), 30.0) for d, p in starts.items()}
    goals = {d: c(30.0) for d, c in curves.items()}
    return list(starts), curves, goals


def plain(names, curves, goals, ticks):
    sent = 0
    for k in range(ticks):
        positions = {d: c(0.1 * k) for d, c in curves.items()}
        specs = team_markers(names, positions, {d: 'ok' for d in names}, 0.75, 1.0, curves,
                             goals, Room())
        sent += len(serialize_message(marker_array(specs, Time())))
    return sent


def node_way(names, curves, goals, ticks):
    paths = {d: path_points(c, 0.2) for d, c in curves.items()}
    moving_cache, static_cache, sent = {}, {}, 0
    for k in range(ticks):
        positions = {d: c(0.1 * k) for d, c in curves.items()}
        specs = team_markers(names, positions, {d: 'ok' for d in names}, 0.75, 1.0, paths,
                             goals, Room())
        array = marker_array([s for s in specs if s.ns not in STATIC_NAMESPACES], Time(),
                             cache=moving_cache)
        if k % 10 == 0:
            array.markers += marker_array([s for s in specs if s.ns in STATIC_NAMESPACES],
                                          Time(), 2.0, cache=static_cache).markers
        sent += len(serialize_message(array))
    return sent


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--drones', type=int, nargs='+', default=[6, 50])
    parser.add_argument('--ticks', type=int, default=50)
    args = parser.parse_args()
    print(f'{"drones":>6} {"plain ms/tick":>14} {"node ms/tick":>13} {"ratio":>6} '
          f'{"plain kB/s":>11} {"node kB/s":>10}')
    for n in args.drones:
        names, curves, goals = team(n)
        figures = []
        for way in (plain, node_way):
            way(names, curves, goals, 2)                       # warm up
            start = time.perf_counter()
            sent = way(names, curves, goals, args.ticks)
            figures.append(((time.perf_counter() - start) / args.ticks * 1e3,
                            sent / args.ticks * 10 / 1e3))
        (p_ms, p_kb), (n_ms, n_kb) = figures
        print(f'{n:>6} {p_ms:>14.2f} {n_ms:>13.2f} {p_ms / n_ms:>5.1f}x {p_kb:>11.0f} '
              f'{n_kb:>10.0f}')
    print('load average: ' + ' '.join(f'{v:.1f}' for v in os.getloadavg()))


if __name__ == '__main__':
    main()
