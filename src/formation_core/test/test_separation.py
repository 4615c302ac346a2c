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


# ---------------------------------------------------------------------------------------
# the pieces the continuous-time evaluators share (issue 17)

def test_conflict_record():
    found = separation.Conflict(1, 4, 2.5, 0.8, 0.3)
    assert found.pair == (1, 4)
    assert (found.t, found.horizontal, found.vertical) == (2.5, 0.8, 0.3)
    with pytest.raises(AttributeError):
        found.t = 3.0               # frozen: a record, not a work area


@pytest.mark.parametrize('seed', range(5))
def test_quadratic_and_cubic_roots_match_numpy(seed):
    rng = np.random.default_rng(seed)
    coefficients = rng.normal(size=(200, 4))
    roots = separation.quadratic_roots(*coefficients[:, :3].T)
    for (a, b, c), pair in zip(coefficients[:, :3], roots):
        expected = sorted(r.real for r in np.roots([a, b, c]) if abs(r.imag) < 1e-12)
        assert sorted(pair[np.isfinite(pair)]) == pytest.approx(expected, rel=1e-9, abs=1e-9)
    cubic = separation.cubic_roots(*coefficients.T)
    for row, found in zip(coefficients, cubic):
        expected = sorted(r.real for r in np.roots(row) if abs(r.imag) < 1e-7)
        assert sorted(found[np.isfinite(found)]) == pytest.approx(expected, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize(('a', 'b', 'c', 'expected'), [
    (0.0, 2.0, -1.0, [0.5]),          # linear
    (0.0, 0.0, 1.0, []),              # constant: no root
    (1.0, 0.0, 1.0, []),              # no real root
    (1.0, -2.0, 1.0, [1.0, 1.0]),     # double root
    (1e-300, 1.0, -0.5, [0.5]),       # negligible u^2: solved as linear
])
def test_quadratic_roots_degenerate_rows(a, b, c, expected):
    roots = separation.quadratic_roots([a], [b], [c])[0]
    assert sorted(roots[np.isfinite(roots)]) == pytest.approx(expected)


def _dense_interval(values, limit, s):
    inside = s[values < limit]
    return (inside.min(), inside.max()) if len(inside) else None


@pytest.mark.parametrize('seed', range(4))
def test_below_intervals_agree_with_dense_sampling(seed):
    # the horizontal (quadratic) and vertical (|linear|) parts of the rule over an interval
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, 4001)
    d0 = rng.normal(scale=2.0, size=(120, 3))
    dd = rng.normal(scale=3.0, size=(120, 3))
    dd[:20] = 0.0                              # no relative motion
    dd[20:40, :2] = 0.0
    a = dd[:, 0] ** 2 + dd[:, 1] ** 2
    b = 2.0 * (d0[:, 0] * dd[:, 0] + d0[:, 1] * dd[:, 1])
    c = d0[:, 0] ** 2 + d0[:, 1] ** 2
    lo_h, hi_h = separation.quadratic_below(a, b, c, 1.5 ** 2)
    lo_v, hi_v = separation.linear_abs_below(d0[:, 2], dd[:, 2], 1.0)
    for k in range(len(a)):
        d = d0[k] + s[:, None] * dd[k]
        for (lo, hi), values, limit in (((lo_h[k], hi_h[k]), np.hypot(d[:, 0], d[:, 1]), 1.5),
                                        ((lo_v[k], hi_v[k]), np.abs(d[:, 2]), 1.0)):
            dense = _dense_interval(values, limit, s)
            if dense is None:
                assert lo >= hi - 1e-3, k    # at most a touch the grid cannot resolve
            else:
                assert lo <= dense[0] + 1e-12 and dense[1] <= hi + 1e-12, k
                assert dense[0] - lo <= 1e-3 and hi - dense[1] <= 1e-3, k


@pytest.mark.parametrize('seed', range(3))
def test_candidate_pairs_with_a_vertical_reach_keep_every_close_pair(seed):
    rng = np.random.default_rng(seed)
    points = rng.uniform(0, 20, size=(300, 3))
    i, j = separation.pair_indices(len(points))
    horizontal, vertical = separation.pair_distances(points, (i, j))
    close = {(a, b) for a, b, h, v in zip(i, j, horizontal, vertical) if h <= 2.0 and v <= 1.0}
    found = set(zip(*separation.candidate_pairs(points, 2.0, 1.0)))
    assert close <= found
    assert len(found) < len(i) / 20


@pytest.mark.parametrize('seed', range(3))
def test_box_pairs_keep_every_pair_of_segments_that_comes_close(seed):
    # straight segments from a to b: no pair left out comes within reach at any instant
    rng = np.random.default_rng(seed)
    start = rng.uniform(0, 25, size=(120, 3))
    end = start + rng.normal(scale=2.0, size=(120, 3))
    s = np.linspace(0, 1, 101)[:, None, None]
    positions = start + s * (end - start)
    i, j = separation.pair_indices(len(start))
    horizontal, vertical = separation.pair_distances(positions, (i, j))
    close = (horizontal < 2.0) & (vertical < 2.0)
    expected = {(a, b) for a, b, hit in zip(i, j, close.any(axis=0)) if hit}
    found = set(zip(*separation.box_pairs(np.minimum(start, end), np.maximum(start, end), 2.0,
                                          2.0)))
    assert expected <= found


def test_conflict_depth_grows_with_the_smaller_penetration():
    # (horizontal, vertical) pairs, each deeper than the one before for the rule 2 m / 2 m
    horizontal = np.array([3.0, 1.9, 1.0, 1.0, 0.5])
    vertical = np.array([3.0, 0.0, 1.5, 0.5, 0.5])
    depth = separation.conflict_depth(horizontal, vertical, 2.0, 2.0)
    assert np.all(np.diff(depth) > 0)
    assert depth[0] < 0 < depth[1]
