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
:func:`track_coverage` with ``tol`` doubles the panels until two estimates agree to ``tol``.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

HALF_PI = 0.5 * np.pi
GAUSS_ORDER = 4


@dataclass(frozen=True)
class PerimeterRule:
    """Quadrature nodes on the boundary: points, inward normal angles, weights (sum 1)."""

    points: np.ndarray
    normals: np.ndarray
    weights: np.ndarray


@lru_cache(maxsize=32)
def _rule_cached(boundary: tuple, panels_per_metre: float) -> PerimeterRule:
    a = np.asarray(boundary, dtype=float)
    b = np.roll(a, -1, axis=0)
    g, gw = np.polynomial.legendre.leggauss(GAUSS_ORDER)
    pts, nrm, wts = [], [], []
    lengths = np.hypot(*(b - a).T)
    for p, q, length in zip(a, b, lengths):
        panels = max(1, int(np.ceil(length * panels_per_metre)))
        edges = np.linspace(0.0, 1.0, panels + 1)
        mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * (edges[1:] - edges[:-1])
        u = (mid[:, None] + half[:, None] * g[None, :]).ravel()
        pts.append(p + u[:, None] * (q - p))
        d = (q - p) / length
        nrm.append(np.full(len(u), np.arctan2(d[0], -d[1])))  # left normal: inward (CCW)
        wts.append((half[:, None] * gw[None, :]).ravel() * length)
    w = np.concatenate(wts)
    return PerimeterRule(np.concatenate(pts), np.concatenate(nrm), w / w.sum())


def perimeter_rule(boundary: np.ndarray, panels_per_metre: float = 4.0) -> PerimeterRule:
    """Return the quadrature rule of a CCW convex boundary (cached per boundary and density)."""
    return _rule_cached(tuple(map(tuple, np.asarray(boundary, dtype=float))),
                        float(panels_per_metre))


def _corners(boundary: np.ndarray, centre: np.ndarray, r: float) -> np.ndarray:
    """Return where circle (centre, r) crosses the boundary, and S's vertices inside it."""
    a = np.asarray(boundary, dtype=float)
    b = np.roll(a, -1, axis=0)
    out = [v for v in a if np.hypot(*(v - centre)) <= r]
    for p, q in zip(a, b):
        d = q - p
        f = p - centre
        qa, qb, qc = d @ d, 2.0 * f @ d, f @ f - r * r
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            continue
        for t in ((-qb - np.sqrt(disc)) / (2 * qa), (-qb + np.sqrt(disc)) / (2 * qa)):
            if 0.0 <= t <= 1.0:
                out.append(p + t * d)
    return np.array(out).reshape(-1, 2)


def _inside(boundary: np.ndarray, pts: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Return which points lie in the convex CCW polygon (closed, within ``eps``)."""
    a = np.asarray(boundary, dtype=float)
    d = np.roll(a, -1, axis=0) - a
    rel = pts[..., None, :] - a  # (..., edges, 2)
    cross = d[:, 0] * rel[..., 1] - d[:, 1] * rel[..., 0]
    scale = np.hypot(d[:, 0], d[:, 1])
    return np.all(cross >= -eps * scale, axis=-1)


def _directions(rule: PerimeterRule, points: np.ndarray) -> np.ndarray:
    """Return the directions of ``points`` from each node, relative to its inward normal."""
    w = points[None, :, :] - rule.points[:, None, :]
    ang = np.arctan2(w[..., 1], w[..., 0]) - rule.normals[:, None]
    return np.clip((ang + np.pi) % (2 * np.pi) - np.pi, -HALF_PI, HALF_PI)


def heading_intervals(boundary: np.ndarray, rule: PerimeterRule, centres: np.ndarray,
                      radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(lo, hi)``, shape (nodes, discs): headings meeting each disc, per entry point.

    Angles are relative to the inward normal, in [-pi/2, pi/2]; an empty interval has lo > hi.
    """
    b = rule.points[:, None, :]
    c = np.asarray(centres, dtype=float).reshape(-1, 2)[None, :, :]
    r = np.asarray(radii, dtype=float)[None, :]
    v = c - b
    dist = np.hypot(v[..., 0], v[..., 1])
    normal = rule.normals[:, None]
    phi = np.arctan2(v[..., 1], v[..., 0]) - normal
    phi = (phi + np.pi) % (2 * np.pi) - np.pi
    outside = dist > r
    alpha = np.arcsin(np.clip(np.where(outside, r / np.maximum(dist, 1e-300), 1.0), 0.0, 1.0))
    lo, hi = phi - alpha, phi + alpha
    # Discs that stick out of S: replace an invalid tangent by the corners' extreme angles.
    tangent_len = np.sqrt(np.maximum(dist * dist - r * r, 0.0))
    for i in range(c.shape[1]):
        corners = _corners(boundary, c[0, i], r[0, i])
        if not len(corners):
            continue
        # Candidates for the extreme directions: each tangent point that lies in S, and
        # every corner; the interval runs from the smallest to the largest.
        cands = [_directions(rule, corners)]
        for ang in (lo[:, i], hi[:, i]):
            touch = rule.points + tangent_len[:, i, None] * np.stack(
                [np.cos(ang + rule.normals), np.sin(ang + rule.normals)], axis=1)
            cands.append(np.where(_inside(boundary, touch), ang, np.nan)[:, None])
        cands = np.concatenate(cands, axis=1)
        lo[:, i], hi[:, i] = np.nanmin(cands, axis=1), np.nanmax(cands, axis=1)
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
    differ by less than ``tol``; the finer value is returned.
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    if len(centres) < k:
        return 0.0
    value = _coverage(boundary, centres, radii, k, panels_per_metre)
    if tol is None:
        return value
    for _ in range(12):
        panels_per_metre *= 2.0
        finer = _coverage(boundary, centres, radii, k, panels_per_metre)
        if abs(finer - value) < tol:
            return finer
        value = finer
    return value


def _coverage(boundary, centres, radii, k, panels_per_metre) -> float:
    rule = perimeter_rule(boundary, panels_per_metre)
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
    s = rng.uniform(0.0, lengths.sum(), samples)
    edge = np.minimum(np.searchsorted(np.cumsum(lengths), s, side='right'), len(a) - 1)
    u = (s - (np.cumsum(lengths) - lengths)[edge]) / lengths[edge]
    start = a[edge] + u[:, None] * (b - a)[edge]
    d = (b - a)[edge] / lengths[edge, None]
    heading = np.arctan2(d[:, 0], -d[:, 1]) + rng.uniform(-HALF_PI, HALF_PI, samples)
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
