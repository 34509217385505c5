"""Track coverage P_S^k: the probability that a target entering S is seen by >= k sensors.

The entry model is the paper's (design notes, section 4): entry point uniform along the
perimeter of the convex workspace S by length, heading uniform over the inward half-circle,
straight track until it leaves S. A track "meets" sensor i when it passes through the part
of disc D_i inside S (a disc sticking out of S is only seen where the target still is).

For an entry point b the headings that meet D_i ∩ S form one interval, bounded by the
directions of the extreme points of that convex set: the circle's tangent points when they
lie in S, otherwise the corners where the circle crosses the boundary or vertices of S inside
the disc (all headings when b is in the disc). One sweep over the sorted interval ends gives
the measure of headings covered at least k times; P_S^k is that measure over pi, averaged
along the perimeter. The average is a composite Gauss-Legendre quadrature on each edge;
:func:`track_coverage` with ``tol`` doubles the panels until the estimate is within ``tol``.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from mp_msgs_py.workspace import inside_convex, perimeter_points

HALF_PI = 0.5 * np.pi
GAUSS_ORDER = 4


@dataclass(frozen=True)
class PerimeterRule:
    """Quadrature nodes on the boundary: points, inward normal angles, weights (sum 1)."""

    points: np.ndarray
    normals: np.ndarray
    weights: np.ndarray


@lru_cache(maxsize=32)
def _rule_cached(boundary: tuple, panels_per_metre: float,
                 breaks: tuple = ()) -> PerimeterRule:
    a = np.asarray(boundary, dtype=float)
    b = np.roll(a, -1, axis=0)
    g, gw = np.polynomial.legendre.leggauss(GAUSS_ORDER)
    pts, nrm, wts = [], [], []
    lengths = np.hypot(*(b - a).T)
    for e, (p, q, length) in enumerate(zip(a, b, lengths)):
        cuts = sorted({0.0, 1.0, *[u for edge, u in breaks if edge == e and 0.0 < u < 1.0]})
        edges = np.concatenate([np.linspace(u0, u1, max(1, int(np.ceil(
            (u1 - u0) * length * panels_per_metre))) + 1)[:-1] for u0, u1 in
            zip(cuts, cuts[1:])] + [np.array([1.0])])
        mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * (edges[1:] - edges[:-1])
        u = (mid[:, None] + half[:, None] * g[None, :]).ravel()
        pts.append(p + u[:, None] * (q - p))
        d = (q - p) / length
        nrm.append(np.full(len(u), np.arctan2(d[0], -d[1])))  # left normal: inward (CCW)
        wts.append((half[:, None] * gw[None, :]).ravel() * length)
    w = np.concatenate(wts)
    return PerimeterRule(np.concatenate(pts), np.concatenate(nrm), w / w.sum())


def perimeter_rule(boundary: np.ndarray, panels_per_metre: float = 4.0,
                   breaks: tuple = ()) -> PerimeterRule:
    """Return the quadrature rule of a CCW convex boundary (cached).

    ``breaks`` are ``(edge, u)`` points where panels must end: where the integrand is not
    smooth (an entry point crossing a circle), so each panel sees a smooth function.
    """
    return _rule_cached(tuple(map(tuple, np.asarray(boundary, dtype=float))),
                        float(panels_per_metre), tuple(breaks))


def _crossings(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> tuple:
    """Return ``(edge, u)`` of every point where a circle crosses the boundary."""
    a = np.asarray(boundary, dtype=float)
    d = np.roll(a, -1, axis=0) - a
    out = []
    for c, r in zip(np.asarray(centres, dtype=float).reshape(-1, 2), radii):
        f = a - c
        qa = np.einsum('ej,ej->e', d, d)
        qb = 2.0 * np.einsum('ej,ej->e', f, d)
        qc = np.einsum('ej,ej->e', f, f) - r * r
        disc = qb * qb - 4.0 * qa * qc
        for e in np.flatnonzero(disc > 0.0):
            for u in ((-qb[e] - np.sqrt(disc[e])) / (2 * qa[e]),
                      (-qb[e] + np.sqrt(disc[e])) / (2 * qa[e])):
                if 0.0 < u < 1.0:
                    out.append((int(e), float(u)))
    return tuple(sorted(out))


def _corners(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Return, per disc, where its circle crosses the boundary and S's vertices inside it.

    Shape (discs, 3 * edges, 2), NaN where there is no such point.
    """
    a = np.asarray(boundary, dtype=float)
    d = np.roll(a, -1, axis=0) - a  # (E, 2)
    f = a[None, :, :] - centres[:, None, :]  # (n, E, 2)
    qa = np.einsum('ej,ej->e', d, d)[None, :]
    qb = 2.0 * np.einsum('nej,ej->ne', f, d)
    qc = np.einsum('nej,nej->ne', f, f) - (radii ** 2)[:, None]
    disc = qb * qb - 4.0 * qa * qc
    root = np.sqrt(np.maximum(disc, 0.0))
    out = []
    for t in ((-qb - root) / (2 * qa), (-qb + root) / (2 * qa)):
        ok = (disc >= 0.0) & (t >= 0.0) & (t <= 1.0)
        pts = a[None, :, :] + t[..., None] * d[None, :, :]
        out.append(np.where(ok[..., None], pts, np.nan))
    inside = qc <= 0.0  # vertex a_e within the disc
    out.append(np.where(inside[..., None], np.broadcast_to(a, f.shape), np.nan))
    return np.concatenate(out, axis=1)


def _relative(w: np.ndarray, cos_n: np.ndarray, sin_n: np.ndarray) -> np.ndarray:
    """Return the angle of vectors ``w`` (..., 2) from the inward normal, in (-pi, pi]."""
    return np.arctan2(w[..., 1] * cos_n - w[..., 0] * sin_n,
                      w[..., 0] * cos_n + w[..., 1] * sin_n)


def heading_intervals(boundary: np.ndarray, rule: PerimeterRule, centres: np.ndarray,
                      radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(lo, hi)``, shape (nodes, discs): headings meeting each disc, per entry point.

    Angles are relative to the inward normal, in [-pi/2, pi/2]; an empty interval has lo > hi.
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float)
    v = centres[None, :, :] - rule.points[:, None, :]
    dist = np.hypot(v[..., 0], v[..., 1])
    normal = rule.normals[:, None]
    cos_n, sin_n = np.cos(normal), np.sin(normal)
    phi = _relative(v, cos_n, sin_n)
    outside = dist > radii[None, :]
    alpha = np.arcsin(np.where(outside, radii[None, :] / np.maximum(dist, 1e-300), 1.0))
    lo, hi = phi - alpha, phi + alpha
    corners = _corners(boundary, centres, radii)
    stick = np.any(~np.isnan(corners[..., 0]), axis=1)
    if stick.any():
        # A disc that sticks out of S: the interval runs between the extreme directions of
        # D ∩ S, among its tangent points that lie in S and its corners.
        idx = np.flatnonzero(stick)
        tangent = np.sqrt(np.maximum(dist[:, idx] ** 2 - radii[idx] ** 2, 0.0))
        cands = []
        for ang in (lo[:, idx], hi[:, idx]):
            touch = rule.points[:, None, :] + tangent[..., None] * np.stack(
                [np.cos(ang + normal), np.sin(ang + normal)], axis=-1)
            cands.append(np.where(inside_convex(boundary, touch), ang, np.nan)[..., None])
        # Keep only as many corner slots as the disc with the most corners needs.
        pts = corners[idx]
        order = np.argsort(np.isnan(pts[..., 0]), axis=1, kind='stable')
        pts = np.take_along_axis(pts, order[..., None], axis=1)
        pts = pts[:, :int(np.max(np.sum(~np.isnan(pts[..., 0]), axis=1)))]
        w = pts[None, :, :, :] - rule.points[:, None, None, :]
        cands.append(np.clip(_relative(w, cos_n[..., None], sin_n[..., None]),
                             -HALF_PI, HALF_PI))
        cands = np.concatenate(cands, axis=2)
        with np.errstate(invalid='ignore'):
            lo[:, idx] = np.nanmin(cands, axis=2)
            hi[:, idx] = np.nanmax(cands, axis=2)
    lo = np.where(outside, np.maximum(lo, -HALF_PI), -HALF_PI)
    hi = np.where(outside, np.minimum(hi, HALF_PI), HALF_PI)
    return lo, hi


def covered_measure(lo: np.ndarray, hi: np.ndarray, k: int) -> np.ndarray:
    """Return, per row, the measure of angles covered by at least ``k`` of the intervals."""
    m, n = lo.shape
    if n < k or n == 0:
        return np.zeros(m)
    valid = hi > lo
    ends = np.concatenate([np.where(valid, lo, 0.0), np.where(valid, hi, 0.0)], axis=1)
    delta = np.concatenate([valid.astype(np.int64), -valid.astype(np.int64)], axis=1)
    order = np.argsort(ends, axis=1, kind='stable')
    ends = np.take_along_axis(ends, order, axis=1)
    count = np.cumsum(np.take_along_axis(delta, order, axis=1), axis=1)
    seg = np.diff(ends, axis=1)
    return np.sum(seg * (count[:, :-1] >= k), axis=1)


def track_coverage(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray, k: int,
                   panels_per_metre: float = 4.0, tol: float | None = None) -> float:
    """Return P_S^k of discs ``(centres, radii)`` in the CCW convex ``boundary``.

    With ``tol``, the quadrature is refined (panels doubled) until two successive values
    differ by less than ``tol / 2``, and the finer is returned: where the integrand has kinks
    (a disc's tangent leaving S) the rule converges at second order, so the error left is
    about a third of that last difference, a sixth of ``tol`` (measured over 200 random
    configurations of five discs at tol = 1e-3: at most 3.3e-4).
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    if len(centres) < k:
        return 0.0
    if tol is None:
        return _coverage(boundary, centres, radii, k, panels_per_metre)
    breaks = _crossings(boundary, centres, radii)
    # With breakpoints the rule converges fast: start coarse and let the doubling decide.
    panels_per_metre = min(panels_per_metre, 0.5)
    value = _coverage(boundary, centres, radii, k, panels_per_metre, breaks)
    for _ in range(12):
        panels_per_metre *= 2.0
        finer = _coverage(boundary, centres, radii, k, panels_per_metre, breaks)
        if abs(finer - value) < 0.5 * tol:
            return finer
        value = finer
    return value


def _coverage(boundary, centres, radii, k, panels_per_metre, breaks=()) -> float:
    rule = perimeter_rule(boundary, panels_per_metre, breaks)
    lo, hi = heading_intervals(boundary, rule, centres, radii)
    return float(rule.weights @ covered_measure(lo, hi, k) / np.pi)


def coverage_monte_carlo(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray, k: int,
                         samples: int, rng: np.random.Generator) -> tuple[float, float]:
    """Estimate P_S^k by sampling tracks of the entry model; return (estimate, std. error).

    Independent of the angular sweep: each sampled track is the segment from its entry point
    to its exit from S, and a disc counts when its centre is within its radius of it.
    """
    a = np.asarray(boundary, dtype=float)
    b = np.roll(a, -1, axis=0)
    lengths = np.hypot(*(b - a).T)
    start, inward = perimeter_points(a, rng.uniform(0.0, lengths.sum(), samples))
    heading = inward + rng.uniform(-HALF_PI, HALF_PI, samples)
    direction = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    # Exit: the first edge half-plane crossed (outward normals of a CCW polygon).
    e = b - a
    normal = np.stack([e[:, 1], -e[:, 0]], axis=1)
    rate = direction @ normal.T
    slack = np.einsum('ij,ij->i', normal, a)[None, :] - start @ normal.T
    with np.errstate(divide='ignore', invalid='ignore'):
        t = np.where(rate > 1e-12, np.maximum(slack, 0.0) / rate, np.inf)
    length = t.min(axis=1)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    rel = centres[None, :, :] - start[:, None, :]
    along = np.clip(np.einsum('ijk,ik->ij', rel, direction), 0.0, length[:, None])
    closest = start[:, None, :] + along[..., None] * direction[:, None, :]
    hit = np.hypot(*(closest - centres[None]).transpose(2, 0, 1)) <= np.asarray(radii)[None]
    seen = hit.sum(axis=1) >= k
    p = seen.mean()
    return float(p), float(np.sqrt(max(p * (1 - p), 1e-300) / samples))


def coverage_batch(boundary: np.ndarray, configurations: np.ndarray, radii: np.ndarray, k: int,
                   panels_per_metre: float = 2.0) -> np.ndarray:
    """Return P_S^k of many configurations at once: ``configurations`` is (C, n, 2)."""
    conf = np.asarray(configurations, dtype=float)
    count, n = conf.shape[:2]
    if n < k:
        return np.zeros(count)
    rule = perimeter_rule(boundary, panels_per_metre)
    lo, hi = heading_intervals(boundary, rule, conf.reshape(-1, 2), np.tile(radii, count))
    m = len(rule.weights)
    lo = lo.reshape(m, count, n).transpose(1, 0, 2).reshape(count * m, n)
    hi = hi.reshape(m, count, n).transpose(1, 0, 2).reshape(count * m, n)
    measure = covered_measure(lo, hi, k).reshape(count, m)
    return measure @ rule.weights / np.pi


def _measure_with_one_more(lo: np.ndarray, hi: np.ndarray, k: int, a: np.ndarray,
                           b: np.ndarray) -> np.ndarray:
    """Return, per (candidate, node), the >= k measure once interval [a, b] joins ``lo, hi``.

    ``lo, hi`` (nodes, n) are fixed; ``a, b`` (candidates, nodes). Adding one interval
    raises the count by one on [a, b], so the new measure is the old one plus the measure of
    [a, b] where exactly k - 1 of the others overlap: a difference of one cumulative
    function, piecewise linear between the sorted ends of the others, evaluated at b and a.
    """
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

    # Rows are sorted within [-pi/2, pi/2]; shifted by 4 per row they are sorted as one
    # array, so one searchsorted ranks every query in its own row.
    inner = ends[:, 1:-1]
    width = inner.shape[1]
    shift = 4.0 * np.arange(m)
    flat = (inner + shift[:, None]).ravel()

    def f(x: np.ndarray) -> np.ndarray:
        rows = np.broadcast_to(np.arange(m)[None, :], x.shape)
        j = np.searchsorted(flat, x + shift[None, :], side='right') - rows * width
        return cum[rows, j] + (x - ends[rows, j]) * ind[rows, j]
    a = np.clip(a, -HALF_PI, HALF_PI)
    b = np.clip(b, -HALF_PI, HALF_PI)
    return base[None, :] + np.where(b > a, f(b) - f(a), 0.0)


def gains_from_intervals(rule: PerimeterRule, lo: np.ndarray, hi: np.ndarray, k: int,
                         index: int, cand_lo: np.ndarray, cand_hi: np.ndarray) -> np.ndarray:
    """Return the coverage gains of moving sensor ``index`` to each candidate.

    ``lo, hi`` (nodes, n) are the current sensors' intervals, ``cand_lo, cand_hi``
    (nodes, candidates) the candidate positions' (with sensor ``index``'s radius), all from
    :func:`heading_intervals` on ``rule``: callers that move several sensors over the same
    candidates compute each set once.
    """
    n = lo.shape[1]
    if n < k or not cand_lo.shape[1]:
        return np.zeros(cand_lo.shape[1])
    now = float(rule.weights @ covered_measure(lo, hi, k) / np.pi)
    others = [i for i in range(n) if i != index]
    measure = _measure_with_one_more(lo[:, others], hi[:, others], k, cand_lo.T, cand_hi.T)
    return measure @ rule.weights / np.pi - now


def coverage_gains(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray, k: int,
                   index: int, candidates: np.ndarray,
                   panels_per_metre: float = 2.0) -> np.ndarray:
    """Return P_S^k with sensor ``index`` moved to each candidate, minus P_S^k now.

    The other sensors' intervals are swept once; each candidate then costs two lookups
    (see ``_measure_with_one_more``), not a sort.
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    cand = np.asarray(candidates, dtype=float).reshape(-1, 2)
    if len(centres) < k or not len(cand):
        return np.zeros(len(cand))
    rule = perimeter_rule(boundary, panels_per_metre)
    lo, hi = heading_intervals(boundary, rule, centres, radii)
    c_lo, c_hi = heading_intervals(boundary, rule, cand, np.full(len(cand), radii[index]))
    return gains_from_intervals(rule, lo, hi, k, index, c_lo, c_hi)
