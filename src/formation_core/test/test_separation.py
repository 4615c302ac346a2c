import itertools

from formation_core import separation
import numpy as np
import pytest


def _brute_force(positions, radius, half_height):
    n = positions.shape[-2]
    out = []
    for i, j in itertools.combinations(range(n), 2):
        d = positions[..., i, :] - positions[..., j, :]
        horizontal = np.hypot(d[..., 0], d[..., 1])
        vertical = np.abs(d[..., 2])
        out.append((horizontal < radius[i] + radius[j]) & (vertical < half_height[i]
                                                           + half_height[j]))
    return np.stack(out, axis=-1)


@pytest.mark.parametrize(('offset', 'expected'), [
    ((1.0, 0.0, 0.0), True),     # side by side, too close
    ((1.5, 0.0, 0.0), False),    # exactly r_i + r_j apart: safe
    ((0.0, 0.0, 1.9), True),     # stacked inside the downwash
    ((0.0, 0.0, 2.0), False),    # exactly h_i + h_j above: safe
    ((1.0, 1.0, 0.5), True),     # 1.41 m apart horizontally, overlapping vertically
    ((1.2, 1.0, 0.0), False),    # 1.56 m apart
])
def test_rule_on_one_pair(offset, expected):
    points = np.array([[3.0, 3.0, 3.0], np.add([3.0, 3.0, 3.0], offset)])
    conflict, i, j = separation.conflict_mask(points, 0.75, 1.0)
    assert conflict.tolist() == [expected]
    assert (i.tolist(), j.tolist()) == ([0], [1])


def test_vectorized_over_times_matches_brute_force():
    rng = np.random.default_rng(1)
    positions = rng.uniform(0, 5, size=(40, 9, 3))
    radius = rng.uniform(0.3, 1.0, 9)
    half_height = rng.uniform(0.5, 1.2, 9)
    conflict, _, _ = separation.conflict_mask(positions, radius, half_height)
    assert conflict.shape == (40, 36)
    np.testing.assert_array_equal(conflict, _brute_force(positions, radius, half_height))


def test_symmetric_in_the_pair():
    rng = np.random.default_rng(2)
    points = rng.uniform(0, 4, size=(12, 3))
    forward, i, j = separation.conflict_mask(points, 0.75, 1.0)
    backward, _, _ = separation.conflict_mask(points, 0.75, 1.0, pairs=(j, i))
    np.testing.assert_array_equal(forward, backward)


def test_candidate_pairs_find_every_conflict():
    rng = np.random.default_rng(3)
    points = rng.uniform(0, 30, size=(600, 3))
    all_conflicts, i, j = separation.conflict_mask(points, 0.75, 1.0)
    expected = {(a, b) for a, b, c in zip(i, j, all_conflicts) if c}
    ci, cj = separation.candidate_pairs(points, 1.5)
    near, ni, nj = separation.conflict_mask(points, 0.75, 1.0, pairs=(ci, cj))
    assert {(a, b) for a, b, c in zip(ni, nj, near) if c} == expected
    assert len(ci) < len(i) / 50
    assert np.all(ci < cj)


def test_min_horizontal_separation_ignores_vertically_clear_pairs():
    points = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 3.5], [3.0, 0.0, 1.0]])
    assert separation.min_horizontal_separation(points, 1.0) == pytest.approx(3.0)
    stacked = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 4.0]])
    assert separation.min_horizontal_separation(stacked, 1.0) == float('inf')
    assert separation.min_horizontal_separation(np.zeros((1, 3)), 1.0) == float('inf')


def test_is_safe():
    assert separation.is_safe(np.array([[0, 0, 3.0], [1.6, 0, 3.0], [0, 0, 5.1]]), 0.75, 1.0)
    assert not separation.is_safe(np.array([[0, 0, 3.0], [1.4, 0, 3.5]]), 0.75, 1.0)


@pytest.mark.parametrize(('call', 'message'), [
    (lambda: separation.conflict_mask(np.zeros((3, 2)), 0.75, 1.0), 'shape'),
    (lambda: separation.conflict_mask(np.zeros((3, 3)), [0.75, 0.75], 1.0), 'radius'),
    (lambda: separation.conflict_mask(np.zeros((3, 3)), 0.75, -1.0), 'half_height'),
    (lambda: separation.candidate_pairs(np.full((3, 3), np.nan), 1.0), 'NaN'),
    (lambda: separation.pair_indices(-1), 'non-negative'),
])
def test_bad_input(call, message):
    with pytest.raises(ValueError, match=message):
        call()
