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
    """A list of geometry_msgs/Point (or Vector3) as an (n, 3) float array."""
    return np.array([[p.x, p.y, p.z] for p in points], dtype=float).reshape(-1, 3)


def point_msgs(array):
    """An (n, 3) array as a list of geometry_msgs/Point."""
    array = np.asarray(array, dtype=float).reshape(-1, 3)
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in array]


def vector_msgs(array):
    """An (n, 3) array as a list of geometry_msgs/Vector3."""
    array = np.asarray(array, dtype=float).reshape(-1, 3)
    return [Vector3(x=float(x), y=float(y), z=float(z)) for x, y, z in array]


def curve_to_msg(drone, curve):
    """A :class:`~formation_core.bspline.BSplineCurve` as formation_msgs/BSplineTrajectory."""
    if curve.dimension != 3:
        raise ValueError('a trajectory needs 3-D control points')
    return BSplineTrajectory(drone=drone, degree=curve.degree, knots=curve.knots.tolist(),
                             control_points=point_msgs(curve.control_points))


def curve_from_msg(msg):
    """A formation_msgs/BSplineTrajectory as a BSplineCurve (``ValueError`` if malformed)."""
    return BSplineCurve(np.asarray(msg.knots, dtype=float), points_array(msg.control_points),
                        msg.degree)


def curves_from_set(msg):
    """Every drone's BSplineCurve of a formation_msgs/TrajectorySet.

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
    """builtin_interfaces/Time as float seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def seconds_stamp(seconds):
    """Float seconds as builtin_interfaces/Time."""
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
