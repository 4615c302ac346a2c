import math

from formation_core.ned import (ENU_NED, enu_euler_to_ned, enu_to_ned, euler_from_quaternion,
                                euler_from_rotation, FLU_FRD, frd_rates_to_flu, ned_euler_to_enu,
                                ned_to_enu, quaternion_from_euler, rotation_from_euler,
                                wrap_angle, yaw_enu_to_ned, yaw_ned_to_enu)
import numpy as np
import pytest


def test_vectors_swap_axes_and_flip_z():
    np.testing.assert_array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    rng = np.random.default_rng(3)
    vectors = rng.normal(size=(20, 3))
    np.testing.assert_allclose(ned_to_enu(enu_to_ned(vectors)), vectors)
    np.testing.assert_allclose(enu_to_ned(vectors), vectors @ ENU_NED.T)


def test_east_is_ned_y_and_up_is_negative_down():
    assert enu_to_ned([1.0, 0.0, 0.0])[1] == 1.0      # east
    assert enu_to_ned([0.0, 1.0, 0.0])[0] == 1.0      # north
    assert enu_to_ned([0.0, 0.0, 1.0])[2] == -1.0     # up


def test_vectors_reject_wrong_shapes():
    with pytest.raises(ValueError, match='shape'):
        enu_to_ned([1.0, 2.0])


@pytest.mark.parametrize('angles', [(0.0, 0.0, 0.0), (0.1, -0.2, 0.3), (-0.4, 0.3, 2.9),
                                    (0.2, 0.1, -3.0)])
def test_euler_conversion_matches_the_frame_rotations(angles):
    roll, pitch, yaw = angles
    r_ned_frd = rotation_from_euler(roll, pitch, yaw)
    r_enu_flu = ENU_NED @ r_ned_frd @ FLU_FRD
    expected = euler_from_rotation(r_enu_flu)
    np.testing.assert_allclose(ned_euler_to_enu(roll, pitch, yaw), expected, atol=1e-12)
    back = enu_euler_to_ned(*ned_euler_to_enu(roll, pitch, yaw))
    np.testing.assert_allclose(back, (roll, pitch, wrap_angle(yaw)), atol=1e-12)


def test_north_heading_is_enu_yaw_ninety_degrees():
    assert ned_euler_to_enu(0.0, 0.0, 0.0)[2] == pytest.approx(math.pi / 2)
    assert ned_euler_to_enu(0.0, 0.0, math.pi / 2)[2] == pytest.approx(0.0)


def test_nose_up_pitch_keeps_its_sense_as_flu_pitch_negative():
    # FRD pitch up (positive) is a rotation about the right axis; FLU pitch is about the left
    assert ned_euler_to_enu(0.0, 0.2, 0.0)[1] == pytest.approx(-0.2)


def test_quaternion_round_trip_and_matrix():
    rng = np.random.default_rng(4)
    for roll, pitch, yaw in rng.uniform(-1.2, 1.2, (30, 3)):
        q = quaternion_from_euler(roll, pitch, yaw)
        assert np.linalg.norm(q) == pytest.approx(1.0) and q[3] >= 0.0
        np.testing.assert_allclose(euler_from_quaternion(q), (roll, pitch, yaw), atol=1e-12)
        x, y, z, w = q
        matrix = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(matrix, rotation_from_euler(roll, pitch, yaw), atol=1e-12)


def test_zero_quaternion_is_rejected():
    with pytest.raises(ValueError, match='non-zero'):
        euler_from_quaternion([0.0, 0.0, 0.0, 0.0])


def test_body_rates_flip_pitch_and_yaw():
    np.testing.assert_array_equal(frd_rates_to_flu([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])


@pytest.mark.parametrize('enu, ned', [(0.0, math.pi / 2), (math.pi / 2, 0.0),
                                      (math.pi, -math.pi / 2), (-math.pi / 2, -math.pi)])
def test_yaw_conversion_is_the_euler_one_and_an_involution(enu, ned):
    assert yaw_enu_to_ned(enu) == pytest.approx(ned)
    assert yaw_ned_to_enu(ned) == pytest.approx(wrap_angle(enu))
    assert yaw_enu_to_ned(enu) == ned_euler_to_enu(0.0, 0.0, enu)[2]
    assert -math.pi <= yaw_enu_to_ned(enu + 8 * math.pi) < math.pi
