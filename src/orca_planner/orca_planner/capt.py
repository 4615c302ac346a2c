"""The 3D straight-line CAPT baseline (Turpin et al., Concurrent Assignment and Planning).

CAPT assigns goals to minimise the sum of squared distances and flies every drone on the
straight line to its goal, all starting and arriving together. For spheres of radius R this is
collision-free when every two starts and every two goals are more than ``2 sqrt(2) R`` apart
(the separation condition). For the cylinder model it is not: two straight lines whose
horizontal projections cross can pass one drone directly above another inside its downwash
(Fig. 4b of the paper), which is why the ORCA planner exists. This module is the baseline the
ORCA planner is compared with; it does no collision avoidance of its own.

Units: metres, seconds; world frame (ENU, z up).
"""

import math

import numpy as np
from scipy.spatial import cKDTree

from formation_core.assignment import assign
from formation_core.model import NOMINAL_DT
from formation_core.validate import positive
from orca_planner import checks, orca


def assignment(starts, goals):
    """CAPT's goal assignment: minimum sum of squared distances (Hungarian algorithm).

    ``goals[result[i]]`` is drone i's goal; see :func:`formation_core.assignment.assign`.

    Parameters
    ----------
    starts : array_like, shape (n, 3)
        Start positions, m, world ENU.
    goals : array_like, shape (n, 3)
        Goal positions, m, world ENU.

    Returns
    -------
    numpy.ndarray of int, shape (n,)
    """
    return assign(starts, goals, 'hungarian')


def separation_condition(starts, goals, radius):
    """CAPT's sufficient condition: starts and goals pairwise farther apart than 2 sqrt(2) R.

    Parameters
    ----------
    starts, goals : array_like, shape (n, 3)
        m (3-D distances).
    radius : float
        Sphere radius R, m.
    """
    limit = 2.0 * math.sqrt(2.0) * float(radius)
    for points in (np.asarray(starts, dtype=float), np.asarray(goals, dtype=float)):
        if len(points) > 1 and cKDTree(points).query_pairs(limit):
            return False
    return True


def plan(starts, goals, radius=orca.VEHICLE.radius,
         half_height=orca.VEHICLE.half_height, v_h=orca.LIMITS.v_h, v_v=orca.LIMITS.v_v,
         dt=NOMINAL_DT):
    """Synchronized straight lines from ``starts`` to ``goals`` (no collision avoidance).

    Every drone moves at constant velocity ``(g_i - p_i) / T`` and all arrive at
    ``T = max_i max(|g_i^H - p_i^H| / v_h, |g_i^V - p_i^V| / v_v)`` rounded up to a multiple
    of ``dt``. The assignment is taken as given (use :func:`assignment` for CAPT's).

    Parameters
    ----------
    starts, goals : array_like, shape (n, 3)
        m, world frame.
    radius, half_height : float
        Vehicle cylinder, m (checked against the starts and goals only; default
        ``formation_core.model.Vehicle()``).
    v_h, v_v : float
        Horizontal and vertical speed limits, m/s.
    dt : float
        Sample spacing, s.

    Returns
    -------
    times : numpy.ndarray, shape (T,)
        s.
    positions : numpy.ndarray, shape (T, n, 3)
        m.
    """
    v_h, v_v, dt = (positive(name, value)
                    for name, value in (('v_h', v_h), ('v_v', v_v), ('dt', dt)))
    starts, goals = checks.check_endpoints(starts, goals, radius, half_height)
    delta = goals - starts
    duration = max(float(np.max(orca.minimum_times(starts, goals, v_h, v_v))), dt)
    steps = math.ceil(duration / dt - 1e-9)
    fraction = np.arange(steps + 1) / steps
    positions = starts[None] + fraction[:, None, None] * delta[None]
    positions[-1] = goals
    return dt * np.arange(steps + 1), positions
