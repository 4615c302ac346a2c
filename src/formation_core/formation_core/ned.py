"""ENU/FLU (ROS, REP-103) <-> NED/FRD (MAVLink autopilots) frame conversions.

The ROS side of the ground station is world ENU (x east, y north, z up) with FLU bodies
(x forward, y left, z up); ArduPilot and PX4 speak local NED (x north, y east, z down) with FRD
bodies. The local NED frame shares the world origin, so a vector converts by swapping x and y
and negating z, the same map both ways. numpy only, no rclpy.

Euler angles are ZYX (yaw, then pitch, then roll), rad.
"""

import math

import numpy as np

#: The world map ENU <-> NED (its own inverse): ``v_ned = ENU_NED @ v_enu``.
ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: The body map FLU <-> FRD (its own inverse).
FLU_FRD = np.diag([1.0, -1.0, -1.0])


def _vectors(vectors):
    vectors = np.asarray(vectors, dtype=float)
    if vectors.shape[-1:] != (3,):
        raise ValueError(f'vectors must have shape (..., 3), got {vectors.shape}')
    return vectors


def enu_to_ned(vectors):
    """Convert world ENU vectors to local NED.

    Parameters
    ----------
    vectors : array_like, shape (..., 3)
        Positions (m), velocities (m/s) or accelerations (m/s^2) in world ENU.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The same vectors in local NED: ``(y, x, -z)``.
    """
    vectors = _vectors(vectors)
    if vectors.ndim == 1:                   # the common case, kept cheap
        return np.array((vectors[1], vectors[0], -vectors[2]))
    return np.stack([vectors[..., 1], vectors[..., 0], -vectors[..., 2]], axis=-1)


def ned_to_enu(vectors):
    """Convert local NED vectors to world ENU: ``(n, e, d) -> (e, n, -d)``.

    Parameters
    ----------
    vectors : array_like, shape (..., 3)
        Positions (m), velocities (m/s) or accelerations (m/s^2) in local NED.
    """
    return enu_to_ned(vectors)


def wrap_angle(angle):
    """Wrap an angle (rad) to ``[-pi, pi)``.

    Parameters
    ----------
    angle : float or array_like
        Angle, rad.
    """
    return (np.asarray(angle, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def rotation_from_euler(roll, pitch, yaw):
    """Rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)`` (body to world), shape (3, 3).

    Parameters
    ----------
    roll, pitch, yaw : float
        ZYX Euler angles, rad.
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def euler_from_rotation(rotation):
    """ZYX Euler angles ``(roll, pitch, yaw)``, rad, of a body-to-world rotation matrix.

    Parameters
    ----------
    rotation : array_like, shape (3, 3)
        Body-to-world rotation matrix.
    """
    rotation = np.asarray(rotation, dtype=float)
    pitch = math.asin(max(-1.0, min(1.0, -rotation[2, 0])))
    roll = math.atan2(rotation[2, 1], rotation[2, 2])
    yaw = math.atan2(rotation[1, 0], rotation[0, 0])
    return roll, pitch, yaw


def ned_euler_to_enu(roll, pitch, yaw):
    """Attitude of an FRD body in NED as the attitude of its FLU body in ENU.

    Parameters
    ----------
    roll, pitch, yaw : float
        ZYX Euler angles, rad, as MAVLink ``ATTITUDE`` reports them (yaw from north,
        clockwise seen from above).

    Returns
    -------
    roll, pitch, yaw : float
        ZYX Euler angles of the FLU body in world ENU, rad (yaw from east, counter-clockwise):
        ``(roll, -pitch, pi/2 - yaw)``, yaw wrapped to ``[-pi, pi)``.
    """
    return float(roll), float(-pitch), yaw_enu_to_ned(yaw)


def enu_euler_to_ned(roll, pitch, yaw):
    """Inverse of :func:`ned_euler_to_enu` (the same map: it is an involution).

    Parameters
    ----------
    roll, pitch, yaw : float
        ZYX Euler angles, rad, of an FLU body in world ENU.
    """
    return ned_euler_to_enu(roll, pitch, yaw)


def yaw_enu_to_ned(yaw):
    """A heading from ENU (from east, counter-clockwise) to NED (from north, clockwise), rad.

    ``pi/2 - yaw`` wrapped to ``[-pi, pi)``: the yaw of :func:`ned_euler_to_enu`. The map is an
    involution, so it also takes a NED heading to ENU (:func:`yaw_ned_to_enu`).

    Parameters
    ----------
    yaw : float
        The heading, rad.

    Returns
    -------
    float
    """
    return float(wrap_angle(math.pi / 2 - yaw))


#: NED heading to ENU (the same map as :func:`yaw_enu_to_ned`).
yaw_ned_to_enu = yaw_enu_to_ned


def frd_rates_to_flu(rates):
    """Body angular rates FRD -> FLU (rad/s): ``(p, q, r) -> (p, -q, -r)``; also FLU -> FRD.

    Parameters
    ----------
    rates : array_like, shape (..., 3)
        Body angular rates, rad/s, FRD (or FLU).
    """
    rates = _vectors(rates)
    return rates * np.array([1.0, -1.0, -1.0])


def quaternion_from_euler(roll, pitch, yaw):
    """Unit quaternion ``(x, y, z, w)`` of the ZYX Euler angles (rad), w >= 0.

    Parameters
    ----------
    roll, pitch, yaw : float
        ZYX Euler angles, rad.
    """
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    quaternion = np.array([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])
    return quaternion if quaternion[3] >= 0 else -quaternion


def euler_from_quaternion(quaternion):
    """ZYX Euler angles ``(roll, pitch, yaw)``, rad, of a quaternion ``(x, y, z, w)``.

    Parameters
    ----------
    quaternion : sequence of 4 floats
        ``(x, y, z, w)``, finite and non-zero (normalised here).
    """
    x, y, z, w = (float(q) for q in quaternion)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0.0 or not math.isfinite(norm):
        raise ValueError(f'quaternion must be finite and non-zero, got {quaternion!r}')
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw
