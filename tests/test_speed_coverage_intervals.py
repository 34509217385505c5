"""The heading intervals and the shared-ranks gains against the plain computations they replaced.

:func:`_intervals` now works on the coordinates apart, in place, and on the sticking-out
discs through flat indices with the candidates first; :func:`gains_from_intervals` given
:func:`end_ranks` takes the moved sensor's ends off through a table per row, and sorts the
others' ends by taking the moved one's out of all the sensors' sort. The references here are
the code they had before (issue 15): every value must be the same to the last bit (ties of
ends, empty and clipped intervals, discs inside, across and outside S, groups of entry points
included).
"""

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mp_planner.coverage import (
    _corners,
    _geometry,
    _intervals,
    _nodes,
    _panels,
    _shifted_ends,
    end_ranks,
    gains_from_intervals,
    HALF_PI,
    perimeter_rule,
)

SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
PENTAGON = np.array([[0, 0], [6, -1], [9, 3], [5, 7], [-1, 4]], dtype=float)
TRIANGLE = np.array([[0, 0], [8, 0], [2, 6]], dtype=float)
SHAPES = (SQUARE, PENTAGON, TRIANGLE)


def reference_relative(w, cos_n, sin_n):
    """Return the angle of vectors ``w`` (..., 2) from the inward normal, as before."""
    return np.arctan2(w[..., 1] * cos_n - w[..., 0] * sin_n,
                      w[..., 0] * cos_n + w[..., 1] * sin_n)


def reference_inside(g, pts, eps=1e-9):
    """Return which points (..., 2) lie in S (within eps), as the geometry tested it before."""
    cross = g.unit[:, 0] * pts[..., 1, None] - g.unit[:, 1] * pts[..., 0, None]
    return np.all(cross >= g.offset - eps, axis=-1)


def reference_intervals(g, points, normals, centres, radii, detail=False):
    """Return ``(lo, hi)`` (and the sources) as :func:`_intervals` computed them before."""
    v = centres[:, None, :, :] - points[:, :, None, :]
    dist = np.hypot(v[..., 0], v[..., 1])
    cos_n, sin_n = np.cos(normals)[..., None], np.sin(normals)[..., None]
    phi = reference_relative(v, cos_n, sin_n)
    outside = dist > radii[:, None, :]
    alpha = np.arcsin(np.where(outside, radii[:, None, :] / np.maximum(dist, 1e-300), 1.0))
    lo, hi = phi - alpha, phi + alpha
    groups, n = radii.shape
    source = np.full(lo.shape + (2,), -1) if detail else None
    corners = _corners(g, centres.reshape(-1, 2), radii.reshape(-1)).reshape(groups, n, -1, 2)
    stick = np.any(~np.isnan(corners[..., 0]), axis=2)
    if stick.any():
        gi, ni = np.nonzero(stick)
        base, nrm = points[gi], normals[gi][..., None]
        cn, sn = cos_n[gi], sin_n[gi]
        r = radii[gi, ni][:, None]
        tangent = np.sqrt(np.maximum(dist[gi, :, ni] ** 2 - r ** 2, 0.0))
        ends = np.stack([lo[gi, :, ni], hi[gi, :, ni]], axis=-1)
        heading = ends + nrm
        touch = base[:, :, None, :] + tangent[..., None, None] * np.stack(
            [np.cos(heading), np.sin(heading)], axis=-1)
        pts = corners[gi, ni]
        order = np.argsort(np.isnan(pts[..., 0]), axis=1, kind='stable')
        pts = np.take_along_axis(pts, order[..., None], axis=1)
        pts = pts[:, :int(np.max(np.sum(~np.isnan(pts[..., 0]), axis=1)))]
        w = pts[:, None, :, :] - base[:, :, None, :]
        cands = np.concatenate([np.where(reference_inside(g, touch), ends, np.nan), np.clip(
            reference_relative(w, cn, sn), -HALF_PI, HALF_PI)], axis=2)
        missing = np.isnan(cands)
        low = np.where(missing, np.inf, cands)
        high = np.where(missing, -np.inf, cands)
        lo[gi, :, ni] = np.min(low, axis=2)
        hi[gi, :, ni] = np.max(high, axis=2)
        if detail:
            source[gi, :, ni, 0] = np.argmin(low, axis=2)
            source[gi, :, ni, 1] = np.argmax(high, axis=2)
    lo = np.where(outside, np.maximum(lo, -HALF_PI), -HALF_PI)
    hi = np.where(outside, np.minimum(hi, HALF_PI), HALF_PI)
    away = ~stick & ~reference_inside(g, centres)
    if away.any():
        lo = np.where(away[:, None, :], 1.0, lo)
        hi = np.where(away[:, None, :], -1.0, hi)
    return (lo, hi, source) if detail else (lo, hi)


def reference_measure_shared(lo, hi, k, a, b, ranks):
    """Return the measure with one more interval from given ranks, as computed before."""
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
    row = (ends.shape[1] * np.arange(m))[None, :]
    ends_f, cum_f = ends.ravel(), cum.ravel()
    ind_f = np.concatenate([ind, np.zeros((m, 1))], axis=1).ravel()

    def f(x, j):
        at = j + row
        return cum_f.take(at) + (x - ends_f.take(at)) * ind_f.take(at)
    return base[None, :] + np.where(b > a, f(b, ranks[1]) - f(a, ranks[0]), 0.0)


def reference_shared_gains(rule, lo, hi, k, index, cand_lo, cand_hi, now):
    """Return gains_from_intervals with shared ranks as computed before."""
    n = lo.shape[1]
    if n < k or not cand_lo.shape[1]:
        return np.zeros(cand_lo.shape[1])
    shifted, shift = _shifted_ends(lo, hi)
    ends = tuple(np.ascontiguousarray(np.clip(c.T, -HALF_PI, HALF_PI)) for c in (cand_lo, cand_hi))
    moved = tuple(x + shift[None, :] for x in ends)
    ranks = tuple(np.searchsorted(shifted.ravel(), x, side='right')
                  - shifted.shape[1] * np.arange(len(shifted))[None, :] for x in moved)
    own = hi[:, index] > lo[:, index]
    own_lo = (np.where(own, lo[:, index], -HALF_PI) + shift)[None, :]
    own_hi = (np.where(own, hi[:, index], -HALF_PI) + shift)[None, :]
    mine = tuple(r - (own_lo <= x) - (own_hi <= x) for r, x in zip(ranks, moved))
    others = [i for i in range(n) if i != index]
    measure = reference_measure_shared(lo[:, others], hi[:, others], k, *ends, mine)
    return measure @ rule.weights / np.pi - now


def same(a, b):
    """Return whether two arrays are equal to the bit (signed zeros and NaNs included)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def random_discs(rng, shape, count, groups=1):
    """Return centres (groups, count, 2) and radii: inside, across and outside S."""
    lo, hi = shape.min(axis=0), shape.max(axis=0)
    span = hi - lo
    centres = rng.uniform(lo - 0.3 * span, hi + 0.3 * span, (groups, count, 2))
    # Some on vertices and edges exactly, some radii reaching a vertex exactly.
    on = rng.random((groups, count)) < 0.15
    centres[on] = shape[rng.integers(len(shape), size=int(on.sum()))]
    radii = rng.uniform(0.2, 0.5 * span.max(), (groups, count))
    return centres, radii


@pytest.mark.parametrize('shape', SHAPES, ids=['square', 'pentagon', 'triangle'])
@pytest.mark.parametrize('detail', [False, True])
def test_intervals_on_rule_nodes_are_the_references_to_the_bit(shape, detail):
    rng = np.random.default_rng(7)
    g = _geometry(shape)
    rule = perimeter_rule(shape, 2.0)
    for count in (1, 3, 20, 150):
        centres, radii = random_discs(rng, shape, count)
        got = _intervals(g, rule.points[None], rule.normals[None], centres, radii, detail)
        expected = reference_intervals(g, rule.points[None], rule.normals[None], centres,
                                       radii, detail)
        assert all(same(x, y) for x, y in zip(got, expected))


@given(st.integers(0, 2), st.integers(1, 12), st.integers(1, 4), st.booleans(),
       st.integers(0, 2**32 - 1))
@settings(max_examples=150, deadline=None)
def test_intervals_of_groups_are_the_references_to_the_bit(shape_index, count, groups, detail,
                                                          seed):
    # Groups of their own split panels (as coverage_batch and exact_gains make them).
    rng = np.random.default_rng(seed)
    shape = SHAPES[shape_index]
    g = _geometry(shape)
    centres, radii = random_discs(rng, shape, count, groups)
    breaks = rng.uniform(0.0, g.cum[-1], (groups, 3))
    breaks[rng.random(breaks.shape) < 0.3] = np.nan
    pts, nrm, _ = _nodes(g, _panels(perimeter_rule(shape, 1.0).cuts, breaks))
    got = _intervals(g, pts, nrm, centres, radii, detail)
    expected = reference_intervals(g, pts, nrm, centres, radii, detail)
    assert all(same(x, y) for x, y in zip(got, expected))


def intervals(rng, nodes, count, grid):
    """Return random (lo, hi) (nodes, count): some empty, some clipped, ends on a grid."""
    lo = rng.uniform(-2.0, 1.8, (nodes, count))
    hi = lo + rng.uniform(-0.5, 2.5, (nodes, count))
    if grid:  # few distinct values: ends, own ends and queries tie often
        lo, hi = np.round(lo * 4) / 4, np.round(hi * 4) / 4
    lo, hi = np.clip(lo, -HALF_PI, HALF_PI), np.clip(hi, -HALF_PI, HALF_PI)
    empty = rng.random((nodes, count)) < 0.1
    return np.where(empty, 1.0, lo), np.where(empty, -1.0, hi)


@given(st.integers(1, 24), st.integers(1, 4), st.integers(0, 40), st.booleans(),
       st.integers(0, 2**32 - 1))
@settings(max_examples=200, deadline=None)
def test_shared_rank_gains_are_the_references_to_the_bit(n, k, count, grid, seed):
    # n up to 24: both ways of ranking (counting up to 16 ends a row, the search beyond).
    rng = np.random.default_rng(seed)
    rule = perimeter_rule(SQUARE, 1.0)
    nodes = len(rule.weights)
    lo, hi = intervals(rng, nodes, n, grid)
    c_lo, c_hi = intervals(rng, nodes, count, grid)
    ranks = end_ranks(lo, hi, c_lo, c_hi)
    now = float(rng.uniform(0.0, 1.0))
    for index in range(n):  # every sensor moved over the same ranks, as the planner does
        got = gains_from_intervals(rule, lo, hi, k, index, c_lo, c_hi, now=now, ranks=ranks)
        assert same(got, reference_shared_gains(rule, lo, hi, k, index, c_lo, c_hi, now))


def test_shared_rank_gains_on_heading_intervals_are_the_references_to_the_bit():
    rng = np.random.default_rng(3)
    rule = perimeter_rule(SQUARE, 1.0)
    centres, radii = random_discs(rng, SQUARE, 20)
    lo, hi = _intervals(_geometry(SQUARE), rule.points[None], rule.normals[None], centres,
                        radii)
    cells = rng.uniform(0.0, 10.0, (1, 200, 2))
    c_lo, c_hi = _intervals(_geometry(SQUARE), rule.points[None], rule.normals[None], cells,
                            np.full((1, 200), 1.5))
    lo, hi, c_lo, c_hi = lo[0], hi[0], c_lo[0], c_hi[0]
    ranks = end_ranks(lo, hi, c_lo, c_hi)
    for k in (1, 2, 3):
        for index in range(20):
            got = gains_from_intervals(rule, lo, hi, k, index, c_lo, c_hi, now=0.25, ranks=ranks)
            assert same(got, reference_shared_gains(rule, lo, hi, k, index, c_lo, c_hi, 0.25))
