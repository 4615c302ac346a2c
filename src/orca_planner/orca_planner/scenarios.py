"""The start and goal sets of the paper's studies (Section 7), for tests and benchmarks.

Units: metres; world frame (ENU). Every function is deterministic in its arguments.
"""

import math

import numpy as np

from orca_planner import capt


def circle(n, radius, height, phase=0.0, center=(0.0, 0.0)):
    """``n`` points evenly on a horizontal circle, shape (n, 3).

    Parameters
    ----------
    n : int
        Number of points.
    radius : float
        Circle radius, m.
    height : float
        Height of the circle, m.
    phase : float, optional
        Angle of the first point, rad, counter-clockwise from +x.
    center : tuple of 2 floats, optional
        Circle centre (x, y), m.
    """
    angle = phase + 2.0 * math.pi * np.arange(n) / n
    return np.stack([center[0] + radius * np.cos(angle), center[1] + radius * np.sin(angle),
                     np.full(n, float(height))], axis=1)


def swap(n, radius=5.0, height=2.0):
    """``n`` drones on a circle at one altitude, each flying to the opposite point.

    Parameters
    ----------
    n : int
        Number of drones.
    radius : float, optional
        Circle radius, m.
    height : float, optional
        Flight height, m.

    Returns
    -------
    starts, goals : numpy.ndarray, shape (n, 3)
    """
    starts = circle(n, radius, height)
    return starts, np.roll(starts, n // 2, axis=0)


def circle_to_pentagram(radius=6.0, star_radius=5.0, height=2.0, center_height=4.0,
                        tilt=math.radians(30.0)):
    """Six drones from a flat circle to a tilted regular pentagram (Fig. 7).

    The pentagram's six goals are its five tips and its centre, tilted by ``tilt`` about the
    x axis; goals are assigned by CAPT's Hungarian assignment, as in the paper.

    Parameters
    ----------
    radius : float, optional
        Radius of the start circle, m.
    star_radius : float, optional
        Radius of the pentagram's tips, m.
    height : float, optional
        Height of the start circle, m.
    center_height : float, optional
        Height of the pentagram's centre, m.
    tilt : float, optional
        Tilt of the pentagram plane about the x axis, rad.

    Returns
    -------
    starts, goals : numpy.ndarray, shape (6, 3)
    """
    flat = np.vstack([circle(5, star_radius, 0.0, math.pi / 2.0), [[0.0, 0.0, 0.0]]])
    c, s = math.cos(tilt), math.sin(tilt)
    rotation = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    goals = flat @ rotation.T + [0.0, 0.0, center_height]
    starts = circle(6, radius, height)
    return starts, goals[capt.assignment(starts, goals)]


def _spread(rng, n, side, spacing):
    """``n`` uniform points in the cube ``[0, side]^3``, pairwise more than ``spacing``."""
    points = np.empty((0, 3))
    for _ in range(1000):
        for candidate in rng.uniform(0.0, side, (4 * n, 3)):
            if len(points) == n:
                return points
            if len(points) == 0 or \
                    np.min(np.sum((points - candidate) ** 2, axis=1)) > spacing ** 2:
                points = np.vstack([points, candidate])
    raise ValueError(f'could not place {n} points {spacing} m apart in a {side} m cube')


def random_cube(n, seed, side=None, radius=1.0):
    """Random starts and goals in a cube under CAPT's separation condition (Fig. 9).

    Starts and goals are pairwise more than ``2 sqrt(2) radius`` apart and goals are assigned
    by CAPT's Hungarian assignment. The default side keeps the paper's density: 30 m for 50
    drones, ``30 (n / 50)^(1/3)`` m for n.

    Parameters
    ----------
    n : int
        Number of drones.
    seed : int
        Seeds the draw.
    side : float, optional
        Cube side, m (default: the paper's density).
    radius : float, optional
        Vehicle radius, m: points are more than ``2 sqrt(2) radius`` apart.

    Returns
    -------
    starts, goals : numpy.ndarray, shape (n, 3)
    """
    side = 30.0 * (n / 50.0) ** (1.0 / 3.0) if side is None else float(side)
    rng = np.random.default_rng(seed)
    spacing = 2.0 * math.sqrt(2.0) * radius
    starts = _spread(rng, n, side, spacing)
    goals = _spread(rng, n, side, spacing)
    return starts, goals[capt.assignment(starts, goals)]


#: Vertical spacing of drones stacked in a column in the downwash cases: 2 h + 0.2 m for
#: the show's half-height of 1 m (a column just clear of the downwash rule).
STACK_GAP = 0.2


def column(n, center=(3.5, 8.0), bottom=0.5, half_height=1.0, gap=STACK_GAP):
    """``n`` drones one above the other, ``2 half_height + gap`` apart, shape (n, 3).

    Parameters
    ----------
    n : int
        Number of drones.
    center : tuple of 2 floats, optional
        (x, y) of the column, m.
    bottom : float, optional
        Height of the lowest drone, m.
    half_height : float, optional
        Cylinder half-height h, m.
    gap : float, optional
        Vertical gap between neighbouring cylinders, m.
    """
    heights = bottom + (2.0 * half_height + gap) * np.arange(n)
    return np.column_stack([np.full(n, float(center[0])), np.full(n, float(center[1])),
                            heights])


def line(n, center=(3.5, 8.0), height=3.0, spacing=2.0):
    """``n`` drones on a line along x at one height, ``spacing`` apart, shape (n, 3).

    Parameters
    ----------
    n : int
        Number of drones.
    center : tuple of 2 floats, optional
        (x, y) of the middle of the line, m.
    height : float, optional
        Height, m.
    spacing : float, optional
        Distance between neighbours, m.
    """
    x = center[0] + spacing * (np.arange(n) - (n - 1) / 2.0)
    return np.column_stack([x, np.full(n, float(center[1])), np.full(n, float(height))])


def ring(n, center=(3.5, 8.0), height=3.0, spacing=2.0):
    """``n`` drones on a horizontal circle at one height, neighbours ``spacing`` apart.

    Parameters
    ----------
    n : int
        Number of drones (fewer than 3: a :func:`line`).
    center : tuple of 2 floats, optional
        (x, y) of the ring's centre, m.
    height : float, optional
        Height, m.
    spacing : float, optional
        Distance between neighbours, m.
    """
    if n < 3:
        return line(n, center, height, spacing)
    radius = spacing / (2.0 * math.sin(math.pi / n))
    return circle(n, radius, height, center=center)


def downwash_case(name, n, half_height=1.0):
    """The downwash cases of the planner's issue 12: starts and goals, shape (n, 3) each.

    ``name`` is one of ``column_to_line``, ``column_to_ring`` (a column of ``n`` stacked
    drones flying out to a line or a ring at one height, Hungarian assignment),
    ``line_to_column`` (the way back), ``column_reversed`` (the column turned upside down in
    place: every drone crosses every other; for n = 2 the two stacked drones swap heights)
    and ``column_rotated`` (every drone one place up, the top one to the bottom). The column
    stands at (3.5, 8) in the show's room, its drones ``2 h + 0.2`` m apart from 0.5 m up.

    Parameters
    ----------
    name : str
        The case, one of the names above.
    n : int
        Number of drones.
    half_height : float, optional
        Cylinder half-height h, m.
    """
    stack = column(n, half_height=half_height)
    if name in ('column_to_line', 'column_to_ring', 'line_to_column'):
        flat = (line if name != 'column_to_ring' else ring)(n)
        assigned = flat[capt.assignment(stack, flat)]
        return (assigned, stack) if name == 'line_to_column' else (stack, assigned)
    if name == 'column_reversed':
        return stack, stack[::-1].copy()
    if name == 'column_rotated':
        return stack, np.roll(stack, 1, axis=0)
    raise ValueError(f'unknown downwash case {name!r}')


#: The names :func:`downwash_case` knows.
DOWNWASH_CASES = ('column_to_line', 'column_to_ring', 'line_to_column', 'column_reversed',
                  'column_rotated')


def _stacked_set(rng, n, low, high, radius, half_height, stacked, gap):
    """``n`` points in the box ``[low, high]``, safe under the cylinder rule, about
    ``stacked`` of them in columns (same x, y; ``2 h + gap`` apart vertically)."""
    from formation_core import separation
    spacing = 2.0 * half_height + gap
    points = np.empty((0, 3))
    for _ in range(200 * n):
        if len(points) == n:
            return points
        if len(points) and rng.random() < stacked:
            # one above or below a point already placed
            base = points[rng.integers(len(points))]
            candidate = base + [0.0, 0.0, spacing * rng.choice([-1.0, 1.0])]
        else:
            candidate = rng.uniform(low, high)
        if np.any(candidate < low) or np.any(candidate > high):
            continue
        trial = np.vstack([points, candidate])
        if separation.is_safe(trial, radius, half_height) and \
                np.min(np.hypot(*(points[:, :2] - candidate[:2]).T) + 1e3 *
                       (np.abs(points[:, 2] - candidate[2]) < 1e-9), initial=np.inf) > 1e-6:
            points = trial
    raise ValueError(f'could not place {n} points in the box {low.tolist()}-{high.tolist()}')


def stacked_draw(seed, n=6, room=None, radius=0.9, half_height=1.0, stacked=0.5,
                 gap=STACK_GAP):
    """A random switch with drones stacked at the start and at the goals (property tests).

    Starts and goals are drawn independently in the room (every drone's cylinder inside
    the walls: ``room`` less ``radius`` horizontally, heights from 0.3 m to 0.3 m below the
    ceiling), each set safe under the cylinder rule; about ``stacked`` of the points are put
    directly above or below a point drawn before (same x, y; ``2 h + gap`` apart), the rest
    uniformly. Goals are assigned by Hungarian assignment (least total squared distance).

    Parameters
    ----------
    seed : int
        Seeds the draw.
    n : int, optional
        Number of drones.
    room : formation_core.model.Room, optional
        The room (default ``Room()``).
    radius : float, optional
        Cylinder radius r, m.
    half_height : float, optional
        Cylinder half-height h, m.
    stacked : float, optional
        Fraction of the points put above or below an earlier one.
    gap : float, optional
        Vertical gap between stacked cylinders, m.

    Returns
    -------
    starts, goals : numpy.ndarray, shape (n, 3)
    """
    from formation_core.model import Room
    room = Room() if room is None else room
    rng = np.random.default_rng(seed)
    low = np.array([room.x_min + radius, room.y_min + radius, room.z_min + 0.3])
    high = np.array([room.x_max - radius, room.y_max - radius, room.z_max - 0.3])
    starts = _stacked_set(rng, n, low, high, radius, half_height, stacked, gap)
    goals = _stacked_set(rng, n, low, high, radius, half_height, stacked, gap)
    return starts, goals[capt.assignment(starts, goals)]
