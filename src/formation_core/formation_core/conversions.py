"""Conversions between ROS messages and numpy arrays, written once for every node.

Imports message classes only (no rclpy). Positions are metres in the world frame (ENU).
"""

import numpy as np

from builtin_interfaces.msg import Time
from formation_msgs.msg import BSplineTrajectory, PlanStatus
from geometry_msgs.msg import Point, Vector3
from std_msgs.msg import Header

from formation_core.bspline import BSplineCurve


def points_array(points):
    """A list of geometry_msgs/Point (or Vector3) as an (n, 3) float array.

    Parameters
    ----------
    points : sequence of geometry_msgs/Point or geometry_msgs/Vector3
        The messages, read through their ``x``, ``y``, ``z`` fields.
    """
    return np.array([[p.x, p.y, p.z] for p in points], dtype=float).reshape(-1, 3)


def point_msgs(array):
    """An (n, 3) array as a list of geometry_msgs/Point.

    Parameters
    ----------
    array : array_like, shape (n, 3) or (3,)
        Points, reshaped to rows of three.
    """
    array = np.asarray(array, dtype=float).reshape(-1, 3)
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in array]


def vector_msgs(array):
    """An (n, 3) array as a list of geometry_msgs/Vector3.

    Parameters
    ----------
    array : array_like, shape (n, 3) or (3,)
        Vectors, reshaped to rows of three.
    """
    array = np.asarray(array, dtype=float).reshape(-1, 3)
    return [Vector3(x=float(x), y=float(y), z=float(z)) for x, y, z in array]


def curve_to_msg(drone, curve):
    """A :class:`~formation_core.bspline.BSplineCurve` as formation_msgs/BSplineTrajectory.

    Parameters
    ----------
    drone : str
        Name of the drone the trajectory is for.
    curve : formation_core.bspline.BSplineCurve
        A 3-D curve (m, world ENU, time in s); ``ValueError`` for another dimension.
    """
    if curve.dimension != 3:
        raise ValueError('a trajectory needs 3-D control points')
    return BSplineTrajectory(drone=drone, degree=curve.degree, knots=curve.knots.tolist(),
                             control_points=point_msgs(curve.control_points))


def curve_from_msg(msg):
    """A formation_msgs/BSplineTrajectory as a BSplineCurve (``ValueError`` if malformed).

    Parameters
    ----------
    msg : formation_msgs.msg.BSplineTrajectory
        The trajectory message: degree, knots (s) and control points (m, world ENU).
    """
    return BSplineCurve(np.asarray(msg.knots, dtype=float), points_array(msg.control_points),
                        msg.degree)


def curves_from_set(msg):
    """Every drone's BSplineCurve of a formation_msgs/TrajectorySet.

    Parameters
    ----------
    msg : formation_msgs.msg.TrajectorySet
        The set; each of its ``trajectories`` is read with :func:`curve_from_msg`.

    Returns
    -------
    curves : dict
        Drone name -> BSplineCurve, for the well-formed trajectories.
    problems : dict
        Drone name -> why its trajectory could not be read (``ValueError`` text).
    """
    curves, problems = {}, {}
    for trajectory in msg.trajectories:
        try:
            curves[trajectory.drone] = curve_from_msg(trajectory)
        except ValueError as error:
            problems[trajectory.drone] = str(error)
    return curves, problems


def stamp_seconds(stamp):
    """builtin_interfaces/Time as float seconds.

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time
        A stamp with ``sec`` and ``nanosec``.
    """
    return stamp.sec + 1e-9 * stamp.nanosec


def seconds_stamp(seconds):
    """Float seconds as builtin_interfaces/Time.

    Parameters
    ----------
    seconds : float
        Time, s; rounded to the nearest nanosecond.
    """
    sec = int(np.floor(seconds))
    nanosec = int(round((seconds - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def plan_status(stage, switch_id, ok, message, stamp):
    """A formation_msgs/PlanStatus of one planning stage (frame world).

    Parameters
    ----------
    stage : int
        ``PlanStatus.STAGE_*``.
    switch_id : int
    ok : bool
        True when the stage published its output.
    message : str
        The one-line summary, or why the stage refused.
    stamp : builtin_interfaces/Time
        When the verdict was reached (the node's clock).
    """
    return PlanStatus(header=Header(stamp=stamp, frame_id='world'), switch_id=int(switch_id),
                      stage=stage, ok=bool(ok), message=str(message))
