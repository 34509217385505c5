"""The planner's coverage gains: shared end ranks and the counting search, against the sweep.

:func:`gains_from_intervals` may be given the candidates' ranks among all the sensors'
interval ends (:func:`end_ranks`, once for every sensor moved over the same candidates),
and ranks queries by counting ends when a row has few of them. Both must give the gains of
the single searchsorted sweep it had before (issue 15) to the bit, ties of ends and queries
included, also when each moved sensor's tables are kept for other candidates (``moved``);
and the gains must be what covered_measure gives with the sensor really moved.
"""

from hypothesis import given, settings, strategies as st
import numpy as np

from mp_planner.coverage import (
    covered_measure,
    end_ranks,
    gains_from_intervals,
    HALF_PI,
    heading_intervals,
    perimeter_rule,
)

SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)


def sweep_measure(lo, hi, k, a, b):
    """Return the measure with one more interval as the planner computed it before."""
    m = lo.shape[0]
    valid = hi > lo
    ends = np.concatenate([np.full((m, 1), -HALF_PI), np.where(valid, lo, -HALF_PI),
                           np.where(valid, hi, -HALF_PI), np.full((m, 1), HALF_PI)], axis=1)
    delta = np.concatenate([np.zeros((m, 1), np.int64), valid.astype(np.int64),
                            -valid.astype(np.int64), np.zeros((m, 1), np.int64)], axis=1)
    order = np.argsort(ends, axis=1, kind='stable')
    ends = np.take_along_axis(ends, order, axis=1)
    count = np.cumsum(np.take_along_axis(delta, order, axis=1), axis=1)[:, :-1]
    seg = np.diff(ends, axis=1)
    base = np.sum(seg * (count >= k), axis=1)
    ind = (count == k - 1).astype(float)
    cum = np.concatenate([np.zeros((m, 1)), np.cumsum(seg * ind, axis=1)], axis=1)
    inner = ends[:, 1:-1]
    width = inner.shape[1]
    shift = 4.0 * np.arange(m)
    flat = (inner + shift[:, None]).ravel()

    def f(x):
        rows = np.broadcast_to(np.arange(m)[None, :], x.shape)
        j = np.searchsorted(flat, x + shift[None, :], side='right') - rows * width
        return cum[rows, j] + (x - ends[rows, j]) * ind[rows, j]
    a = np.clip(a, -HALF_PI, HALF_PI)
    b = np.clip(b, -HALF_PI, HALF_PI)
    return base[None, :] + np.where(b > a, f(b) - f(a), 0.0)


def sweep_gains(rule, lo, hi, k, index, cand_lo, cand_hi):
    """Return the gains as gains_from_intervals computed them before."""
    others = [i for i in range(lo.shape[1]) if i != index]
    now = float(rule.weights @ covered_measure(lo, hi, k) / np.pi)
    return sweep_measure(lo[:, others], hi[:, others], k, cand_lo.T, cand_hi.T) @ \
        rule.weights / np.pi - now


def intervals(rng, nodes, count, grid):
    """Return random (lo, hi) (nodes, count): some empty, some clipped, ends on a grid."""
    lo = rng.uniform(-2.0, 1.8, (nodes, count))
    hi = lo + rng.uniform(-0.5, 2.5, (nodes, count))
    if grid:  # few distinct values: ends and queries tie often
        lo, hi = np.round(lo * 4) / 4, np.round(hi * 4) / 4
    lo, hi = np.clip(lo, -HALF_PI, HALF_PI), np.clip(hi, -HALF_PI, HALF_PI)
    empty = rng.random((nodes, count)) < 0.1
    return np.where(empty, 1.0, lo), np.where(empty, -1.0, hi)


@given(st.integers(1, 14), st.integers(1, 4), st.integers(1, 30), st.booleans(),
       st.integers(0, 2**32 - 1))
@settings(max_examples=200, deadline=None)
def test_gains_with_and_without_shared_ranks_are_the_sweeps_to_the_bit(n, k, count, grid,
                                                                       seed):
    # n up to 14: rows of up to 26 other ends, so both ways of ranking (counting up to 16
    # ends a row, the search beyond) are compared.
    rng = np.random.default_rng(seed)
    rule = perimeter_rule(SQUARE, 1.0)
    nodes = len(rule.weights)
    lo, hi = intervals(rng, nodes, n, grid)
    c_lo, c_hi = intervals(rng, nodes, count, grid)
    ranks = end_ranks(lo, hi, c_lo, c_hi)
    for index in sorted({0, n - 1, int(rng.integers(n))}):
        plain = gains_from_intervals(rule, lo, hi, k, index, c_lo, c_hi)
        shared = gains_from_intervals(rule, lo, hi, k, index, c_lo, c_hi, ranks=ranks)
        if n < k:
            assert not plain.any() and not shared.any()
            continue
        expected = sweep_gains(rule, lo, hi, k, index, c_lo, c_hi)
        assert np.array_equal(plain, expected)
        assert np.array_equal(shared, expected)


@given(st.integers(1, 14), st.integers(1, 4), st.lists(st.integers(1, 30), min_size=2,
                                                      max_size=4), st.booleans(),
       st.integers(0, 2**32 - 1))
@settings(max_examples=100, deadline=None)
def test_moved_tables_kept_for_other_candidates_give_the_sweeps_gains(n, k, counts, grid,
                                                                     seed):
    # One dict kept over several candidate sets among the same sensors (a replan's cell
    # sets), sensors moved in any order and again: every gain is still the sweep's.
    rng = np.random.default_rng(seed)
    rule = perimeter_rule(SQUARE, 1.0)
    lo, hi = intervals(rng, len(rule.weights), n, grid)
    moved: dict = {}
    for count in counts:
        c_lo, c_hi = intervals(rng, len(rule.weights), count, grid)
        ranks = end_ranks(lo, hi, c_lo, c_hi)
        for index in rng.integers(n, size=3).tolist():
            got = gains_from_intervals(rule, lo, hi, k, index, c_lo, c_hi, ranks=ranks,
                                       moved=moved)
            if n < k:
                assert not got.any()
                continue
            assert np.array_equal(got, sweep_gains(rule, lo, hi, k, index, c_lo, c_hi))
    assert n < k or moved  # (the tables were kept, so the later sets read them)


@given(st.integers(2, 12), st.integers(1, 3), st.integers(0, 2**32 - 1))
@settings(max_examples=50, deadline=None)
def test_gains_are_the_coverage_with_the_sensor_moved(n, k, seed):
    rng = np.random.default_rng(seed)
    rule = perimeter_rule(SQUARE, 1.0)
    centres = rng.uniform(0.5, 9.5, (n, 2))
    radii = rng.uniform(0.5, 2.5, n)
    cand = rng.uniform(0.5, 9.5, (15, 2))
    index = int(rng.integers(n))
    lo, hi = heading_intervals(SQUARE, rule, centres, radii)
    c_lo, c_hi = heading_intervals(SQUARE, rule, cand, np.full(len(cand), radii[index]))
    got = gains_from_intervals(rule, lo, hi, k, index, c_lo, c_hi,
                               ranks=end_ranks(lo, hi, c_lo, c_hi))
    now = rule.weights @ covered_measure(lo, hi, k) / np.pi
    for c in range(len(cand)):
        moved_lo, moved_hi = lo.copy(), hi.copy()
        moved_lo[:, index], moved_hi[:, index] = c_lo[:, c], c_hi[:, c]
        moved = rule.weights @ covered_measure(moved_lo, moved_hi, k) / np.pi
        assert abs(got[c] - (moved - now)) <= 1e-12
