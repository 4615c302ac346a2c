import math

from formation_core.model import FLIGHT_RADIUS, HALF_HEIGHT, Limits, Room, STUDY_RADIUS, Vehicle
import numpy as np
import pytest


def test_design_defaults():
    assert Vehicle() == Vehicle(radius=0.75, half_height=1.0)
    assert (FLIGHT_RADIUS, STUDY_RADIUS, HALF_HEIGHT) == (0.75, 1.0, 1.0)
    assert Limits() == Limits(v_h=1.0, a_h=1.0, v_v=0.5, a_v=0.5)
    assert Room().bounds == (0.0, 7.0, 0.0, 16.0, 0.0, 6.0)
    np.testing.assert_allclose(Room().center, [3.5, 8.0, 3.0])


@pytest.mark.parametrize('kwargs', [{'radius': 0.0}, {'radius': -1.0}, {'half_height': math.nan},
                                    {'radius': math.inf}, {'radius': True}])
def test_vehicle_rejects_bad_sizes(kwargs):
    with pytest.raises(ValueError, match='must be positive and finite'):
        Vehicle(**kwargs)


def test_limits_reject_bad_values():
    with pytest.raises(ValueError, match='a_v'):
        Limits(a_v=0.0)


def test_room_rejects_empty_ranges():
    with pytest.raises(ValueError, match='room y range'):
        Room(y_min=3.0, y_max=3.0)
    with pytest.raises(ValueError, match='6 numbers'):
        Room.from_bounds([0, 1, 0, 1])


def test_room_contains_with_margin():
    room = Room()
    points = np.array([[3.5, 8.0, 3.0], [0.2, 8.0, 3.0], [3.5, 8.0, 6.5], [7.0, 16.0, 6.0]])
    np.testing.assert_array_equal(room.contains(points), [True, True, False, True])
    np.testing.assert_array_equal(room.contains(points, margin=0.5), [True, False, False, False])
    assert room.contains(np.zeros((2, 4, 3))).shape == (2, 4)
    with pytest.raises(ValueError, match='shape'):
        room.contains(np.zeros((3, 2)))


def test_room_fits_keeps_the_cylinder_inside_the_walls():
    room = Room()
    points = np.array([[0.5, 8.0, 3.0], [0.8, 8.0, 0.0], [3.5, 15.3, 6.0]])
    np.testing.assert_array_equal(room.fits(points, 0.75), [False, True, False])
