import math

from formation_core import validate
import numpy as np
import pytest

NOT_NUMBERS = [True, False, np.bool_(True), '1.5', None, [1.0], math.nan, math.inf, -math.inf,
               np.array([1.0])]


@pytest.mark.parametrize('value', NOT_NUMBERS)
@pytest.mark.parametrize('check', [validate.number, validate.positive, validate.non_negative])
def test_not_a_finite_number_is_refused_with_its_name(check, value):
    with pytest.raises(ValueError, match='^speed must be'):
        check('speed', value)


@pytest.mark.parametrize('value', [0, 0.0, -1, -1e-300])
def test_positive_refuses_zero_and_negative(value):
    with pytest.raises(ValueError, match='speed must be positive and finite'):
        validate.positive('speed', value)


@pytest.mark.parametrize('value', [-1, -1e-300, -math.inf])
def test_non_negative_refuses_negative(value):
    with pytest.raises(ValueError, match='gap must be non-negative'):
        validate.non_negative('gap', value)


@pytest.mark.parametrize('value, expected', [(1, 1.0), (2.5, 2.5), (np.float32(0.5), 0.5),
                                             (np.int64(3), 3.0), (np.array(4.0), 4.0)])
def test_numbers_are_returned_as_floats(value, expected):
    for check in (validate.number, validate.positive, validate.non_negative):
        result = check('x', value)
        assert type(result) is float and result == expected
    assert validate.non_negative('x', 0) == 0.0
    assert validate.number('x', -2) == -2.0


def test_unit_is_named():
    with pytest.raises(ValueError, match=r'dt must be positive and finite \(s\), got -1'):
        validate.positive('dt', -1, ' (s)')


@pytest.mark.parametrize('value', [True, '0.5', math.nan, -0.1, 1.1, math.inf])
def test_in_range_refuses(value):
    with pytest.raises(ValueError, match=r'ratio must be in \[0.0, 1.0\]'):
        validate.in_range('ratio', value, 0.0, 1.0)


def test_in_range_keeps_its_ends():
    assert validate.in_range('ratio', 0, 0.0, 1.0) == 0.0
    assert validate.in_range('ratio', 1.0, 0.0, 1.0) == 1.0


@pytest.mark.parametrize('value', [True, 1.0, '2', 0, -3, None])
def test_integer_refuses(value):
    with pytest.raises(ValueError, match='count must be an integer >= 1'):
        validate.integer('count', value, 1)


def test_integer_accepts():
    assert validate.integer('count', np.int32(2), 1) == 2
    assert validate.integer('count', -5) == -5


@pytest.mark.parametrize('value, match', [
    ([[0, 0, 0], [1, 1, math.nan]], 'finite'), ([[0, 0, math.inf]], 'finite'),
    ([[0, 0]], r'shape \(n, 3\)'), ([0, 0, 0], r'shape \(n, 3\)'), ([['a', 0, 0]], 'numbers'),
    ([[True, False, True]], 'numbers'), ([[0, None, 0]], 'numbers'),
])
def test_points_refuses(value, match):
    with pytest.raises(ValueError, match='^starts must'):
        validate.points('starts', value)
    with pytest.raises(ValueError, match=match):
        validate.points('starts', value)


def test_points_counts_and_converts():
    result = validate.points('goals', [[0, 1, 2], [3, 4, 5]], 2)
    assert result.dtype == float and result.shape == (2, 3)
    with pytest.raises(ValueError, match=r'shape \(3, 3\)'):
        validate.points('goals', [[0, 1, 2], [3, 4, 5]], 3)


@pytest.mark.parametrize('value, match', [([1, 2], '3 numbers'), ([1, 2, math.nan], 'finite'),
                                          ([1, 2, '3'], 'numbers'), (1.0, '3 numbers')])
def test_finite_vector_refuses(value, match):
    with pytest.raises(ValueError, match=f'center must .*{match}'):
        validate.finite_vector('center', value, 3)


@pytest.mark.parametrize('names, match', [
    ([], 'at least one'), (['0drone'], 'not a drone name'), (['_drone'], 'not a drone name'),
    (['has space'], 'not a drone name'), (['a', 'a'], 'unique'), ([None], 'not a drone name'),
    ([''], 'not a drone name'), (['drone-1'], 'not a drone name'),
])
def test_drone_names_refuses(names, match):
    with pytest.raises(ValueError, match=f'^drones.*{match}'):
        validate.drone_names('drones', names)


def test_drone_names_returns_the_list():
    assert validate.drone_names('drones', ('drone_0', 'Alpha', 'b7')) == ['drone_0', 'Alpha', 'b7']
    assert validate.drone_name('drone', 'x_1') == 'x_1'
