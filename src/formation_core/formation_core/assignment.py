"""Goal assignment: which drone goes to which goal.

- ``hungarian``: the assignment minimising the sum of squared distances from starts to goals,
  the choice of CAPT (Turpin et al.): straight-line paths of such an assignment do not cross
  for drones of equal size. Solved with ``scipy.optimize.linear_sum_assignment``.
- ``labelled``: goal i to drone i (the caller has already ordered the goals).

The one implementation: ``pattern_server.assignment`` (public API) and the CAPT baseline of
``orca_planner`` import it from here.
"""

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

#: Assignment methods, as in SwitchFormation / FormationGoals.
METHODS = ('hungarian', 'labelled')


def _positions(array, name):
    array = np.asarray(array, dtype=float)
    if array.ndim != 2 or array.shape[1] not in (2, 3):
        raise ValueError(f'{name} must have shape (n, 3) (or (n, 2)), got {array.shape}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} contain NaN or infinite coordinates')
    return array


def assign(starts, goals, method='hungarian'):
    """Match every drone to one goal.

    Parameters
    ----------
    starts : array_like, shape (n, 3)
        Current positions of drones 0..n-1, m (world frame).
    goals : array_like, shape (n, 3)
        Goals, m, same frame.
    method : {'hungarian', 'labelled'}
        ``hungarian`` minimises the sum of squared distances; ``labelled`` keeps the order.

    Returns
    -------
    numpy.ndarray of int, shape (n,)
        A permutation: ``goals[result[i]]`` is the goal of drone i.
    """
    starts = _positions(starts, 'starts')
    goals = _positions(goals, 'goals')
    if starts.shape != goals.shape:
        raise ValueError(f'starts and goals must have the same shape, got {starts.shape} and '
                         f'{goals.shape}')
    if method == 'labelled':
        return np.arange(len(starts))
    if method != 'hungarian':
        raise ValueError(f'unknown assignment method {method!r}; use one of '
                         f'{", ".join(METHODS)}')
    if len(starts) == 0:
        return np.zeros(0, dtype=int)
    rows, cols = linear_sum_assignment(cdist(starts, goals, 'sqeuclidean'))
    result = np.empty(len(starts), dtype=int)
    result[rows] = cols
    return result


def total_cost(starts, goals, result):
    """Sum of squared distances of an assignment, m^2.

    Parameters
    ----------
    starts : array_like, shape (n, 3)
        Start positions, m, world ENU.
    goals : array_like, shape (n, 3)
        Goal positions, m, world ENU.
    result : array_like of int, shape (n,)
        The assignment: drone ``i`` goes to ``goals[result[i]]``.
    """
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    return float(np.sum((goals[np.asarray(result)] - starts) ** 2))
