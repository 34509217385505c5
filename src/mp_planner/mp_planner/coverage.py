"""Track coverage P_S^k: the probability that a target entering S is seen by >= k sensors.

The entry model is the paper's (design notes, section 4): entry point uniform along the
perimeter of the convex workspace S by length, heading uniform over the inward half-circle,
straight track until it leaves S. A track "meets" sensor i when it passes through the part
of disc D_i inside S (a disc sticking out of S is only seen where the target still is; a
disc wholly outside S is never seen).

For an entry point b the headings that meet D_i ∩ S form one interval, bounded by the
directions of the extreme points of that convex set: the circle's tangent points when they
lie in S, otherwise the corners where the circle crosses the boundary or vertices of S inside
the disc (all headings when b is in the disc; none when D_i ∩ S is empty). One sweep over the
sorted interval ends gives the measure of headings covered at least k times; P_S^k is that
measure over pi, averaged along the perimeter.

The average is a composite Gauss-Legendre quadrature (4 nodes a panel): the panels of the
uniform rule, each split where a circle crosses the boundary. Every rule does this: there
the integrand has a square-root singularity (the edge of "b inside the disc"), so a panel
that ends at a crossing is mapped by ``s = s0 + h t^2`` from the crossing s0, which makes the
integrand smooth in t and keeps the rule exact for cubics (two crossings with no panel end
between them get one at their midpoint). What is left is kinks, where an end of the >= k
set changes (two interval ends cross, or one reaches the half-circle's end): the fixed rules
integrate them at second order, with the error bounds stated at :func:`track_coverage`. The
tolerance mode also finds the kinks (:func:`kinks`) and splits the panels there, so the rule
converges fast and the difference of two levels is a reliable error estimate.

A boundary may be given in either orientation (it is normalised counter-clockwise); one that
is not a convex polygon raises ValueError.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from mp_msgs_py.workspace import perimeter_points

HALF_PI = 0.5 * np.pi
GAUSS_ORDER = 4
_G, _GW = np.polynomial.legendre.leggauss(GAUSS_ORDER)
_T, _W = 0.5 * (_G + 1.0), 0.5 * _GW  # nodes and weights on [0, 1]
# Per panel kind: plain, a crossing at its start (s = h t^2), at its end (s = h (1 - t^2)).
_KIND_T = np.stack([_T, _T * _T, 1.0 - (1.0 - _T) ** 2])
_KIND_W = np.stack([_W, 2.0 * _T * _W, 2.0 * (1.0 - _T) * _W])


@dataclass(frozen=True, eq=False)
class _Geometry:
    """A CCW convex boundary and its edges (cached per boundary)."""

    a: np.ndarray  # (E, 2) vertices
    d: np.ndarray  # (E, 2) edge vectors
    lengths: np.ndarray  # (E,)
    cum: np.ndarray  # (E + 1,) arc length at each vertex
    unit: np.ndarray  # (E, 2) edge directions
    normal: np.ndarray  # (E,) inward normal angles (left normals)
    offset: np.ndarray  # (E,) cross product of each edge's direction and its first vertex
    key: tuple  # the vertices, hashable

    def inside(self, x: np.ndarray, y: np.ndarray, eps: float = 1e-9) -> np.ndarray:
        """Return which points ``x, y`` (one shape) lie in S, or within ``eps`` m outside it."""
        # An edge at a time on whole arrays: no (..., E) intermediate reduced over a short
        # axis.
        bound = self.offset - eps
        ok = self.unit[0, 0] * y - self.unit[0, 1] * x >= bound[0]
        for e in range(1, len(bound)):
            ok &= self.unit[e, 0] * y - self.unit[e, 1] * x >= bound[e]
        return ok


@lru_cache(maxsize=64)
def _geometry_cached(shape: tuple, data: bytes) -> _Geometry:
    a = np.frombuffer(data, dtype=float).reshape(shape)
    if a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
        raise ValueError(f'boundary must be a (V, 2) array of finite numbers, got shape '
                         f'{a.shape}')
    a = a[np.any(a != np.roll(a, -1, axis=0), axis=1)]  # drop repeated vertices
    if len(a) < 3:
        raise ValueError('boundary must have at least 3 distinct vertices')
    d = np.roll(a, -1, axis=0) - a
    length = np.hypot(d[:, 0], d[:, 1])
    turn = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    scale = length * np.roll(length, -1)
    area2 = float(np.sum(a[:, 0] * np.roll(a[:, 1], -1) - np.roll(a[:, 0], -1) * a[:, 1]))
    if abs(area2) <= 1e-12 * float(np.sum(scale)):
        raise ValueError('boundary has no area')
    if np.any(np.sign(area2) * turn < -1e-9 * scale):
        raise ValueError('boundary must be a convex polygon')
    if area2 < 0.0:
        a = a[::-1]
    a = np.ascontiguousarray(a, dtype=float)
    d = np.roll(a, -1, axis=0) - a
    lengths = np.hypot(d[:, 0], d[:, 1])
    unit = d / lengths[:, None]
    geo = _Geometry(a, d, lengths, np.concatenate([[0.0], np.cumsum(lengths)]), unit,
                    np.arctan2(unit[:, 0], -unit[:, 1]),
                    unit[:, 0] * a[:, 1] - unit[:, 1] * a[:, 0], tuple(map(tuple, a)))
    for v in (geo.a, geo.d, geo.lengths, geo.cum, geo.unit, geo.normal, geo.offset):
        v.setflags(write=False)
    return geo


def _geometry(boundary) -> _Geometry:
    if isinstance(boundary, _Geometry):
        return boundary
    a = np.ascontiguousarray(boundary, dtype=float)
    return _geometry_cached(a.shape, a.tobytes())


def ccw_boundary(boundary) -> np.ndarray:
    """Return ``boundary`` as a counter-clockwise (V, 2) float array (read-only).

    Either orientation is accepted (a repeated closing vertex too); raise ValueError when it
    is not a convex polygon of positive area.
    """
    return _geometry(boundary).a


@dataclass(frozen=True)
class PerimeterRule:
    """Quadrature nodes on the boundary: points, inward normal angles, weights (sum 1).

    ``cuts`` are the panels' ends (arc length from the first vertex, counter-clockwise);
    the nodes are panel by panel, ``GAUSS_ORDER`` per panel.
    """

    points: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    cuts: np.ndarray | None = None


@lru_cache(maxsize=32)
def _base_cuts(key: tuple, panels_per_metre: float) -> np.ndarray:
    """Return the uniform rule's panel ends: ceil(length * panels_per_metre) per edge."""
    g = _geometry(np.array(key, dtype=float))
    cuts = [np.linspace(g.cum[e], g.cum[e + 1], max(1, int(np.ceil(length * panels_per_metre)))
                        + 1)[:-1] for e, length in enumerate(g.lengths)]
    out = np.concatenate(cuts + [g.cum[-1:]])
    out.setflags(write=False)
    return out


def _nodes(g: _Geometry, panels: tuple[np.ndarray, np.ndarray]):
    """Return points (..., P * G, 2), normals and weights (sum 1) of ``panels``.

    ``panels`` is ``(cuts (..., P + 1), kind (..., P))``; zero-length panels get zero weight.
    """
    cuts, kind = panels
    lo, h = cuts[..., :-1], np.diff(cuts, axis=-1)
    w = _KIND_W[kind] * h[..., None] / g.cum[-1]
    s = lo[..., None] + h[..., None] * _KIND_T[kind]
    edge = np.clip(np.searchsorted(g.cum, lo + 0.5 * h, side='right') - 1, 0, len(g.a) - 1)
    edge = np.broadcast_to(edge[..., None], s.shape)
    pts = g.a[edge] + (s - g.cum[edge])[..., None] * g.unit[edge]
    shape = cuts.shape[:-1] + (-1,)
    return pts.reshape(shape + (2,)), g.normal[edge].reshape(shape), w.reshape(shape)


def _merge(values: np.ndarray, flags: np.ndarray, end: float):
    """Sort cuts ``values`` (..., K) with their break ``flags``; trim the padding at ``end``."""
    order = np.argsort(values, axis=-1, kind='stable')
    values = np.take_along_axis(values, order, axis=-1)
    flags = np.take_along_axis(flags, order, axis=-1)
    width = int(np.max(np.sum((values < end) | flags, axis=-1), initial=0)) + 1
    return values[..., :width], flags[..., :width]


def _panels(base: np.ndarray, breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the ``base`` cuts (K,) split at ``breaks`` (..., B; NaN for none) and the kinds.

    ``(cuts (..., P + 1), kind (..., P))``: kind 1 for a panel starting at a break, 2 for
    one ending at a break, 0 otherwise; consecutive breaks get a cut at their midpoint.
    Rows with fewer cuts end in zero-length panels at the perimeter's end.
    """
    breaks = np.asarray(breaks, dtype=float)
    end = float(base[-1])
    lead = breaks.shape[:-1]
    values = np.concatenate([np.broadcast_to(base, lead + base.shape),
                             np.where(np.isnan(breaks), end, breaks)], axis=-1)
    flags = np.concatenate([np.zeros(lead + base.shape, bool), ~np.isnan(breaks)], axis=-1)
    values, flags = _merge(values, flags, end)
    both = flags[..., :-1] & flags[..., 1:]
    if both.any():
        mids = np.where(both, 0.5 * (values[..., :-1] + values[..., 1:]), end)
        values, flags = _merge(np.concatenate([values, mids], axis=-1),
                               np.concatenate([flags, np.zeros_like(both)], axis=-1), end)
    kind = np.where(flags[..., :-1], 1, np.where(flags[..., 1:], 2, 0))
    return values, kind


def _even_panels(g: _Geometry, panels_per_metre: float, breaks: np.ndarray,
                 split: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(cuts, kind)``: between consecutive vertices and breaks, equal panels.

    ``split`` times ``ceil(length * panels_per_metre)`` of them (at least one; two between
    two breaks): unlike the uniform rule split at the breaks, every panel halves when
    ``split`` doubles (the tolerance mode's error estimate relies on it).
    """
    breaks = np.asarray(breaks, dtype=float).ravel()
    breaks = np.unique(breaks[~np.isnan(breaks)])
    ends = np.unique(np.concatenate([g.cum, breaks]))
    is_break = np.isin(ends, breaks)
    length = np.diff(ends)
    count = split * np.maximum(1 + (is_break[:-1] & is_break[1:]),
                               np.ceil(length * panels_per_metre).astype(int))
    piece = np.repeat(np.arange(len(length)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    j = np.arange(len(piece)) - first
    cuts = np.append(ends[piece] + length[piece] * j / count[piece], ends[-1])
    kind = np.zeros(len(piece), int)
    kind[(j == count[piece] - 1) & is_break[1:][piece]] = 2
    kind[(j == 0) & is_break[:-1][piece]] = 1
    return cuts, kind


def perimeter_rule(boundary: np.ndarray, panels_per_metre: float = 4.0,
                   breaks: tuple = ()) -> PerimeterRule:
    """Return the quadrature rule of a convex boundary (cached; normalised CCW).

    ``breaks`` are ``(edge, u)`` points (``u`` in [0, 1] along edge ``edge`` of the CCW
    boundary) where panels must end: where the integrand is not smooth (an entry point
    crossing a circle). Without them this is the plain uniform rule; :func:`track_coverage`
    and the other functions here add the circles' crossings themselves.
    """
    g = _geometry(boundary)
    s = tuple(sorted(float(g.cum[e] + u * g.lengths[e]) for e, u in breaks))
    return _rule_cached(g.key, float(panels_per_metre), s)


@lru_cache(maxsize=32)
def _rule_cached(key: tuple, panels_per_metre: float, breaks: tuple) -> PerimeterRule:
    g = _geometry(np.array(key, dtype=float))
    panels = _panels(_base_cuts(key, panels_per_metre), np.array(breaks, dtype=float))
    pts, nrm, w = _nodes(g, panels)
    for v in (pts, nrm, w, panels[0]):
        v.setflags(write=False)
    return PerimeterRule(pts, nrm, w, panels[0])


def _crossings(g: _Geometry, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    f = g.a[None, :, :] - centres[:, None, :]
    qb = np.einsum('nej,ej->ne', f, g.unit)  # along each edge, from its start, unit speed
    qc = np.einsum('nej,nej->ne', f, f) - (radii ** 2)[:, None]
    disc = qb * qb - qc
    root = np.sqrt(np.maximum(disc, 0.0))
    out = []
    for t in (-qb - root, -qb + root):
        ok = (disc >= 0.0) & (t >= 0.0) & (t <= g.lengths[None, :])
        out.append(np.where(ok, g.cum[:-1][None, :] + t, np.nan))
    return np.concatenate(out, axis=1)


def crossings(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Return the arc lengths where each circle crosses the (CCW) boundary: (discs, 2 E).

    NaN where there is no crossing; tangency counts (a double root).
    """
    return _crossings(_geometry(boundary), np.asarray(centres, dtype=float).reshape(-1, 2),
                      np.asarray(radii, dtype=float).reshape(-1))


def _corners(g: _Geometry, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Return, per disc, where its circle crosses the boundary and S's vertices inside it.

    Shape (discs, 3 * edges, 2), NaN where there is no such point.
    """
    f = g.a[None, :, :] - centres[:, None, :]  # (n, E, 2)
    qb = np.einsum('nej,ej->ne', f, g.unit)
    qc = np.einsum('nej,nej->ne', f, f) - (radii ** 2)[:, None]
    disc = qb * qb - qc
    root = np.sqrt(np.maximum(disc, 0.0))
    out = []
    for t in (-qb - root, -qb + root):
        ok = (disc >= 0.0) & (t >= 0.0) & (t <= g.lengths[None, :])
        pts = g.a[None, :, :] + t[..., None] * g.unit[None, :, :]
        out.append(np.where(ok[..., None], pts, np.nan))
    inside = qc <= 0.0  # vertex a_e within the disc
    out.append(np.where(inside[..., None], np.broadcast_to(g.a, f.shape), np.nan))
    return np.concatenate(out, axis=1)


def _relative_xy(wx: np.ndarray, wy: np.ndarray, cos_n: np.ndarray,
                 sin_n: np.ndarray) -> np.ndarray:
    """Return the angle of vectors ``(wx, wy)`` from the inward normal, in (-pi, pi]."""
    y = wy * cos_n
    y -= wx * sin_n
    x = wx * cos_n
    x += wy * sin_n
    return np.arctan2(y, x, out=y)


def _intervals(g: _Geometry, points: np.ndarray, normals: np.ndarray, centres: np.ndarray,
               radii: np.ndarray, detail: bool = False):
    """Return ``(lo, hi)`` (G, m, n): groups of entry points (G, m) and their discs (G, n).

    With ``detail``, also which extreme point bounds each end (G, m, n, 2): -1 the tangent
    formula, else the index of the chosen candidate of a disc sticking out of S.
    """
    if not radii.shape[1]:  # no discs (one sensor's others): no intervals
        lo = np.zeros(points.shape[:2] + (0,))
        return (lo, lo.copy(), np.full(lo.shape + (2,), -1)) if detail else (lo, lo.copy())
    # Coordinates apart, each contiguous, and in place where a temporary would do: the
    # same operations on the same values as on (..., 2) vectors, with fewer passes and
    # fresh arrays.
    px, py = points[..., 0], points[..., 1]
    vx = centres[..., 0][:, None, :] - px[:, :, None]
    vy = centres[..., 1][:, None, :] - py[:, :, None]
    dist = np.hypot(vx, vy)
    cos_n, sin_n = np.cos(normals)[..., None], np.sin(normals)[..., None]
    phi = _relative_xy(vx, vy, cos_n, sin_n)
    outside = dist > radii[:, None, :]
    ratio = radii[:, None, :] / np.maximum(dist, 1e-300, out=vx)
    np.copyto(ratio, 1.0, where=~outside)
    alpha = np.arcsin(ratio, out=ratio)
    lo, hi = phi - alpha, np.add(phi, alpha, out=phi)
    groups, n = radii.shape
    m = lo.shape[1]
    source = np.full(lo.shape + (2,), -1) if detail else None
    corners = _corners(g, centres.reshape(-1, 2), radii.reshape(-1)).reshape(groups, n, -1, 2)
    stick = np.any(~np.isnan(corners[..., 0]), axis=2)  # (G, n)
    if stick.any():
        # A disc that sticks out of S: the interval runs between the extreme directions of
        # D ∩ S, among its tangent points that lie in S and its corners. Candidates first
        # (c, s, m): the extremes are then taken across whole contiguous rows.
        gi, ni = np.nonzero(stick)
        # Flat indices of the (s, m) entries [gi, :, ni] of the (G, m, n) arrays: a take
        # and a put instead of indexing with a slice between two index arrays.
        at = (gi * (m * n) + ni)[:, None] + n * np.arange(m)[None, :]
        bx, by, nrm = px[gi], py[gi], normals[gi]  # (s, m)
        cn, sn = cos_n[gi, :, 0], sin_n[gi, :, 0]
        r = radii[gi, ni][:, None]
        tangent = np.sqrt(np.maximum(dist.take(at) ** 2 - r ** 2, 0.0))
        ends = np.stack([lo.take(at), hi.take(at)])  # (2, s, m)
        heading = ends + nrm
        tx = np.cos(heading)
        tx *= tangent
        tx += bx
        ty = np.sin(heading, out=heading)
        ty *= tangent
        ty += by
        # Keep only as many corner slots as the disc with the most corners needs.
        pts = corners[gi, ni]
        order = np.argsort(np.isnan(pts[..., 0]), axis=1, kind='stable')
        pts = np.take_along_axis(pts, order[..., None], axis=1)
        pts = pts[:, :int(np.max(np.sum(~np.isnan(pts[..., 0]), axis=1)))]
        wx = pts[..., 0].T[:, :, None] - bx  # (slots, s, m)
        wy = pts[..., 1].T[:, :, None] - by
        cands = np.concatenate([np.where(g.inside(tx, ty), ends, np.nan), np.clip(
            _relative_xy(wx, wy, cn, sn), -HALF_PI, HALF_PI)])
        missing = np.isnan(cands)
        low = np.where(missing, np.inf, cands)
        np.copyto(cands, -np.inf, where=missing)
        high = cands
        lo.put(at, np.min(low, axis=0))
        hi.put(at, np.max(high, axis=0))
        if detail:
            source[gi, :, ni, 0] = np.argmin(low, axis=0)
            source[gi, :, ni, 1] = np.argmax(high, axis=0)
    inner = ~outside
    np.maximum(lo, -HALF_PI, out=lo)
    np.copyto(lo, -HALF_PI, where=inner)
    np.minimum(hi, HALF_PI, out=hi)
    np.copyto(hi, HALF_PI, where=inner)
    # No boundary crossing, no vertex inside and the centre outside S: D ∩ S is empty.
    away = ~stick & ~g.inside(centres[..., 0], centres[..., 1])
    if away.any():
        lo = np.where(away[:, None, :], 1.0, lo)
        hi = np.where(away[:, None, :], -1.0, hi)
    return (lo, hi, source) if detail else (lo, hi)


def heading_intervals(boundary: np.ndarray, rule: PerimeterRule, centres: np.ndarray,
                      radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(lo, hi)``, shape (nodes, discs): headings meeting each disc, per entry point.

    Angles are relative to the inward normal, in [-pi/2, pi/2]; an empty interval has lo > hi
    (a disc wholly outside S). ``rule`` is one of ``boundary``'s (see :func:`perimeter_rule`).
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    lo, hi = _intervals(_geometry(boundary), rule.points[None], rule.normals[None],
                        centres[None], radii[None])
    return lo[0], hi[0]


def covered_measure(lo: np.ndarray, hi: np.ndarray, k: int) -> np.ndarray:
    """Return, per row, the measure of angles covered by at least ``k`` of the intervals."""
    m, n = lo.shape
    if k <= 0:  # every heading is met by at least none
        return np.full(m, np.pi)
    if n < k:
        return np.zeros(m)
    valid = hi > lo
    ends = np.concatenate([np.where(valid, lo, 0.0), np.where(valid, hi, 0.0)], axis=1)
    delta = np.concatenate([valid.astype(np.int64), -valid.astype(np.int64)], axis=1)
    order = np.argsort(ends, axis=1, kind='stable')
    ends = np.take_along_axis(ends, order, axis=1)
    count = np.cumsum(np.take_along_axis(delta, order, axis=1), axis=1)
    seg = np.diff(ends, axis=1)
    return np.sum(seg * (count[:, :-1] >= k), axis=1)


def _signature(g: _Geometry, s, centres, radii, k) -> np.ndarray:
    """Return, per arc length ``s`` (q,), what fixes the integrand's smooth branch there.

    Which interval ends bound the set of headings covered >= k times, and for those which
    extreme point bounds them and whether they are clipped to the half-circle: between two
    points of equal signature the integrand is one smooth function of ``s`` (the kinks are
    where an end enters or leaves that boundary, or changes its extreme point).
    """
    pts, nrm = perimeter_points(g.a, s)
    lo, hi, source = _intervals(g, pts[None], nrm[None], centres[None], radii[None], True)
    lo, hi, source = lo[0], hi[0], source[0]
    valid = hi > lo
    ends = np.concatenate([np.where(valid, lo, np.inf), np.where(valid, hi, np.inf)], axis=1)
    delta = np.concatenate([valid, -valid.astype(int)], axis=1).astype(int)
    order = np.argsort(ends, axis=1, kind='stable')
    step = np.take_along_axis(delta, order, axis=1)
    count = np.cumsum(step, axis=1)
    crossing = (count - step >= k) != (count >= k)
    bound = np.zeros_like(crossing)
    np.put_along_axis(bound, order, crossing, axis=1)
    # An end along b's own edge is +-pi/2 whichever point gives it (several corners on the
    # edge tie there, up to rounding): its source is then no information.
    clipped = np.concatenate([lo <= -HALF_PI + 1e-12, hi >= HALF_PI - 1e-12], axis=1)
    which = np.where(clipped, -2, np.concatenate([source[..., 0], source[..., 1]], axis=1))
    return np.concatenate([bound, np.where(bound, which + 2, 0), bound & clipped], axis=1)


def kinks(boundary, centres, radii, k: int, breaks=None, scan_per_metre: float = 8.0,
          digits: int = 24) -> np.ndarray:
    """Return the arc lengths where the P_S^k integrand has a kink (sorted).

    The integrand is smooth where :func:`_signature` is constant: it is sampled on panels of
    at most ``1 / scan_per_metre`` between the ``breaks`` (the circles' crossings by
    default), and every change of signature within a panel is found by subdivision to
    ``2^-digits`` of the panel (each panel is searched again from just past its first
    change, so several kinks in one panel are all found unless the signature returns to its
    value at the panel's end).
    """
    g = _geometry(boundary)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if not len(centres):
        return np.zeros(0)
    if breaks is None:
        breaks = _crossings(g, centres, radii)
    cuts, _ = _even_panels(g, scan_per_metre, breaks)
    skip = 2.0 ** (1 - digits) / scan_per_metre
    eps = 1e-9 * np.diff(cuts)
    left, right = cuts[:-1] + eps, cuts[1:] - eps
    ok = right > left
    left, right = left[ok], right[ok]
    sig_right = _signature(g, right, centres, radii, k)
    frac = np.arange(1, 16) / 16.0
    found = []
    for _ in range(4 * len(centres) ** 2 + 8):
        if not len(left):
            break
        sig_left = _signature(g, left, centres, radii, k)
        change = np.any(sig_left != sig_right, axis=1)
        if not change.any():
            break
        lo, hi = left[change], right[change]
        sig_lo, sig_r = sig_left[change], sig_right[change]
        rows = np.arange(len(lo))
        for _ in range(-(-digits // 4)):  # 16 pieces a round: 4 binary digits
            x = lo[:, None] + (hi - lo)[:, None] * frac  # (q, 15)
            sig = _signature(g, x.ravel(), centres, radii, k).reshape(len(lo), 15, -1)
            same = np.all(sig == sig_lo[:, None, :], axis=2)
            first = np.argmin(np.concatenate([same, np.zeros((len(lo), 1), bool)], axis=1),
                              axis=1)  # the first piece end past the change (15: hi)
            edges = np.concatenate([lo[:, None], x, hi[:, None]], axis=1)
            lo, hi = edges[rows, first], edges[rows, first + 1]
        found.append(0.5 * (lo + hi))
        # Search on past the change (by a hair: ties of equal ends can flicker there).
        right = right[change]
        left, keep = hi + skip, hi + skip < right
        left, right, sig_right = left[keep], right[keep], sig_r[keep]
    return np.sort(np.concatenate(found)) if found else np.zeros(0)


def track_coverage(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray, k: int,
                   panels_per_metre: float = 4.0, tol: float | None = None) -> float:
    """Return P_S^k of discs ``(centres, radii)`` in the convex ``boundary``.

    The rule's panels are split where the circles cross the boundary (module doc); its error
    is then second order in the panel length, from kinks only. Bounds, stated and tested
    (tests/test_coverage*.py) on discs inside, across and outside S, in squares, rectangles,
    pentagons and triangles: 1e-4 at 4 panels per metre, 2e-4 at 2 and 5e-4 at 1 (the
    largest errors measured over 368 random configurations of 1 to 6 discs: 6.6e-5, 9.8e-5,
    3.1e-4). With ``tol``, the panels are also split at the kinks (:func:`kinks`) and halved
    until two successive values differ by less than ``tol / 2`` twice in a row; the finer
    is returned (within 1e-8 of the independent reference at every ``tol`` tested).
    """
    g = _geometry(boundary)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if k <= 0:
        return 1.0  # every track is seen by at least none
    if len(centres) < k:
        return 0.0
    breaks = _crossings(g, centres, radii)
    if tol is None:
        return _value(g, _base_cuts(g.key, float(panels_per_metre)), centres, radii, k, breaks)
    # Split at the kinks too: the integrand is then smooth (analytic) on every panel and
    # the rule converges geometrically; near a feature smaller than a panel (a corner close
    # to a vertex, a disc almost touching an edge) only slowly at first, so two successive
    # differences must both be below tol / 2.
    breaks = np.concatenate([breaks.ravel(), kinks(g, centres, radii, k, breaks)])
    split = 1
    value = _value(g, None, centres, radii, k, breaks, even=split)
    previous = np.inf
    for _ in range(10):
        split *= 2
        finer = _value(g, None, centres, radii, k, breaks, even=split)
        change = abs(finer - value)
        if max(change, previous) < 0.5 * tol:
            return finer
        value, previous = finer, change
    return value


def _value(g, base, centres, radii, k, breaks, even: int = 0) -> float:
    """Return P_S^k on the uniform panels ``base`` split at ``breaks``.

    With ``even`` the panels are :func:`_even_panels` at half a panel per metre, split
    ``even`` times, instead.
    """
    breaks = np.asarray(breaks, dtype=float).ravel()
    panels = _even_panels(g, 0.5, breaks, even) if even else \
        _panels(base, breaks[~np.isnan(breaks)])
    pts, nrm, w = _nodes(g, panels)
    lo, hi = _intervals(g, pts[None], nrm[None], centres[None], radii[None])
    return float(w @ covered_measure(lo[0], hi[0], k) / np.pi)


def coverage_monte_carlo(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray, k: int,
                         samples: int, rng: np.random.Generator) -> tuple[float, float]:
    """Estimate P_S^k by sampling tracks of the entry model; return (estimate, std. error).

    Independent of the angular sweep: each sampled track is the segment from its entry point
    to its exit from S, and a disc counts when its centre is within its radius of it.
    """
    a = ccw_boundary(boundary)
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
    """Return P_S^k of many configurations at once: ``configurations`` is (C, n, 2).

    Each configuration gets its own rule (the uniform panels split at its own crossings),
    so every value equals :func:`track_coverage` at the same ``panels_per_metre``.
    """
    g = _geometry(boundary)
    conf = np.asarray(configurations, dtype=float)
    count, n = conf.shape[:2]
    if n < k or not count:
        return np.zeros(count)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    base = _base_cuts(g.key, float(panels_per_metre))
    breaks = _crossings(g, conf.reshape(-1, 2), np.tile(radii, count)).reshape(count, -1)
    pts, nrm, w = _nodes(g, _panels(base, breaks))
    lo, hi = _intervals(g, pts, nrm, conf, np.broadcast_to(radii, (count, n)))
    m = pts.shape[1]
    measure = covered_measure(lo.reshape(count * m, n), hi.reshape(count * m, n), k)
    return np.sum(measure.reshape(count, m) * w, axis=1) / np.pi


def _shifted_ends(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return every row's interval ends (an empty interval's both at -pi/2), shifted by 4 a row.

    Returned: the shifted ends (nodes, 2 n), sorted within each row, and the shifts (nodes,);
    see :func:`_ranks`.
    """
    valid = hi > lo
    ends = np.sort(np.concatenate([np.where(valid, lo, -HALF_PI), np.where(valid, hi, -HALF_PI)],
                                  axis=1), axis=1)
    shift = 4.0 * np.arange(lo.shape[0])
    return ends + shift[:, None], shift


def _ranks(shifted: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Return, per query ``x`` (candidates, nodes), how many of its row's ends are <= it.

    Rows are sorted within [-pi/2, pi/2]; shifted by 4 per row (``shifted``, and ``x``
    too) they are sorted as one array, so one searchsorted ranks every query in its own row:
    the comparisons are of the shifted values (``end + shift <= x + shift``, as rounded).
    With few ends a row, counting them one end at a time (the same comparisons) is faster
    than that search.
    """
    width = shifted.shape[1]
    if width > 16:
        return np.searchsorted(shifted.ravel(), x, side='right') - \
            width * np.arange(len(shifted))[None, :]
    count = np.zeros(x.shape, np.intp)
    for column in np.ascontiguousarray(shifted.T):
        count += column[None, :] <= x
    return count


@dataclass(frozen=True, eq=False)
class EndRanks:
    """Candidates' interval ends and where they fall among all the sensors' (:func:`end_ranks`).

    ``ends`` (lower ends, upper ends), each (candidates, nodes): the candidates' ends clipped
    to [-pi/2, pi/2]; ``flat`` how many of the sensors' ends lie at or below them, as flat
    indices into (nodes, 2 n + 1) tables; ``nonempty`` where upper > lower; ``sensors`` the
    sensors' ends shifted by 4 a row and sorted (nodes, 2 n); ``table``
    :func:`_sorted_ends` of the sensors.
    """

    ends: tuple[np.ndarray, np.ndarray]
    flat: tuple[np.ndarray, np.ndarray]
    nonempty: np.ndarray
    sensors: np.ndarray
    table: tuple


def end_ranks(lo: np.ndarray, hi: np.ndarray, cand_lo: np.ndarray,
              cand_hi: np.ndarray) -> EndRanks:
    """Return where the candidates' interval ends fall among all the sensors' ends.

    ``lo, hi`` (nodes, n) are the sensors' intervals, ``cand_lo, cand_hi`` (nodes,
    candidates) the candidates' (both from :func:`heading_intervals`). This is the search
    that :func:`gains_from_intervals` makes for each sensor moved; given it (``ranks=``),
    it only takes the moved sensor's own two ends off, so callers that move every sensor
    over the same candidates search once.
    """
    shifted, shift = _shifted_ends(lo, hi)
    # Row-major queries (the candidates come transposed): every pass over them is faster.
    ends = tuple(np.ascontiguousarray(np.clip(c.T, -HALF_PI, HALF_PI)) for c in (cand_lo, cand_hi))
    row = ((shifted.shape[1] + 1) * np.arange(len(shifted)))[None, :]
    flat = tuple(_ranks(shifted, x + shift[None, :]) + row for x in ends)
    return EndRanks(ends, flat, ends[1] > ends[0], shifted, _sorted_ends(lo, hi))


def _sorted_ends(lo: np.ndarray, hi: np.ndarray):
    """Return every row's ends between -pi/2 and pi/2 (nodes, n + 2), sorted, and their steps.

    Also where each end of the row ``[-pi/2, lo..., hi..., pi/2]`` went (a stable sort):
    ``(ends, delta, position)``.
    """
    m = lo.shape[0]
    valid = hi > lo
    ends = np.concatenate([np.full((m, 1), -HALF_PI), np.where(valid, lo, -HALF_PI),
                           np.where(valid, hi, -HALF_PI), np.full((m, 1), HALF_PI)], axis=1)
    delta = np.concatenate([np.zeros((m, 1), np.int64), valid.astype(np.int64),
                            -valid.astype(np.int64), np.zeros((m, 1), np.int64)], axis=1)
    order = np.argsort(ends, axis=1, kind='stable')
    position = np.empty_like(order)
    np.put_along_axis(position, order, np.arange(order.shape[1])[None, :], axis=1)
    return (np.take_along_axis(ends, order, axis=1), np.take_along_axis(delta, order, axis=1),
            position)


def _one_more_tables(ends: np.ndarray, delta: np.ndarray, k: int):
    """Return ``_measure_with_one_more``'s tables from :func:`_sorted_ends`, rows flattened.

    ``(base (nodes,), ends, cum, ind)``: the measure covered >= k times, the cumulative
    measure where exactly k - 1 overlap and its indicator, per sorted end.
    """
    m = ends.shape[0]
    count = np.cumsum(delta, axis=1)[:, :-1]
    seg = np.diff(ends, axis=1)
    base = np.sum(seg * (count >= k), axis=1)
    ind = (count == k - 1).astype(float)
    cum = np.concatenate([np.zeros((m, 1)), np.cumsum(seg * ind, axis=1)], axis=1)
    ind = np.concatenate([ind, np.zeros((m, 1))], axis=1)  # rows as wide as ends
    return base, ends, cum.ravel(), ind.ravel()


def _measure_with_one_more(lo: np.ndarray, hi: np.ndarray, k: int, a: np.ndarray,
                           b: np.ndarray) -> np.ndarray:
    """Return, per (candidate, node), the >= k measure once interval [a, b] joins ``lo, hi``.

    ``lo, hi`` (nodes, n) are fixed; ``a, b`` (candidates, nodes). Adding one interval
    raises the count by one on [a, b], so the new measure is the old one plus the measure of
    [a, b] where exactly k - 1 of the others overlap: a difference of one cumulative
    function, piecewise linear between the sorted ends of the others, evaluated at b and a.
    """
    m = lo.shape[0]
    base, ends, cum_f, ind_f = _one_more_tables(*_sorted_ends(lo, hi)[:2], k)
    # Row-major queries (candidates are often given transposed): every pass is faster.
    a = np.ascontiguousarray(np.clip(a, -HALF_PI, HALF_PI))
    b = np.ascontiguousarray(np.clip(b, -HALF_PI, HALF_PI))
    shift = 4.0 * np.arange(m)[None, :]
    shifted = ends[:, 1:-1] + shift.T
    ranks = _ranks(shifted, a + shift), _ranks(shifted, b + shift)
    # Flat indices into the (m, n + 2) tables: far cheaper than broadcast row indices.
    row = (ends.shape[1] * np.arange(m))[None, :]
    ends_f = ends.ravel()

    def f(x: np.ndarray, j: np.ndarray) -> np.ndarray:
        j += row  # (j is this call's own array)
        return _read_cumulative(x, j, ends_f, cum_f, ind_f)
    measure = f(b, ranks[1])
    measure -= f(a, ranks[0])
    np.copyto(measure, 0.0, where=~(b > a))
    measure += base[None, :]
    return measure


def _read_cumulative(x: np.ndarray, at: np.ndarray, ends: np.ndarray, cum: np.ndarray,
                     ind: np.ndarray) -> np.ndarray:
    """Return ``cum[at] + (x - ends[at]) * ind[at]`` (a sum is the same either way round).

    In one new array: the queries are (candidates, nodes), some hundred thousand values,
    and every temporary of that size costs more than the arithmetic on it.
    """
    out = ends.take(at)
    np.subtract(x, out, out=out)
    out *= ind.take(at)
    out += cum.take(at)
    return out


def _moved_tables(lo: np.ndarray, hi: np.ndarray, k: int, index: int, ranks: EndRanks):
    """Return what :func:`_measure_moved` reads for sensor ``index``, whatever the candidates.

    ``(base, ends, cum, ind)``: the others' measure covered >= k times (nodes,), and their
    tables read through every rank among all the sensors' ends (nodes, 2 n + 1), flat.
    """
    m, n = lo.shape
    # The others' ends, sorted: all the sensors' with the moved one's two taken out (what
    # stays keeps its stable order, so this is the others' own stable sort).
    ends, delta, position = ranks.table
    keep = np.ones(ends.shape, bool)
    rows = np.arange(m)
    keep[rows, position[:, 1 + index]] = False
    keep[rows, position[:, 1 + n + index]] = False
    base, ends, cum_f, ind_f = _one_more_tables(ends[keep].reshape(m, -1),
                                                delta[keep].reshape(m, -1), k)
    shift = 4.0 * np.arange(m)
    own = hi[:, index] > lo[:, index]
    own_lo = np.where(own, lo[:, index], -HALF_PI) + shift
    own_hi = np.where(own, hi[:, index], -HALF_PI) + shift
    sensors = ranks.sensors
    p_lo = np.count_nonzero(sensors <= own_lo[:, None], axis=1)
    p_hi = np.count_nonzero(sensors <= own_hi[:, None], axis=1)
    r = np.arange(sensors.shape[1] + 1)[None, :]
    at = r - (p_lo[:, None] <= r) - (p_hi[:, None] <= r) + \
        (ends.shape[1] * np.arange(m))[:, None]
    return base, ends.ravel().take(at), cum_f.take(at), ind_f.take(at)


def _measure_moved(lo: np.ndarray, hi: np.ndarray, k: int, index: int,
                   ranks: EndRanks, moved: dict | None = None) -> np.ndarray:
    """Return :func:`_measure_with_one_more` of the sensors but ``index``, given ``ranks``.

    ``ranks`` hold where the candidates' ends fall among all the sensors' ends. Sensor
    ``index``'s own ends are taken off through a table per row: a rank r among all is
    ``r - (p_lo <= r) - (p_hi <= r)`` among the others, p being how many of all the ends
    lie at or below that own end (the same comparisons as of each query with the own end,
    since the own end is one of all). The tables of the others' values are read through
    it once per row and rank, not once per candidate (:func:`_moved_tables`), and kept in
    ``moved`` by sensor, if given: they depend on the sensors alone, so any candidates'
    ranks among the same sensors may use them.
    """
    tables = None if moved is None else moved.get(index)
    if tables is None:
        tables = _moved_tables(lo, hi, k, index, ranks)
        if moved is not None:
            moved[index] = tables
    base, ends_t, cum_t, ind_t = tables

    (a, b), (ja, jb) = ranks.ends, ranks.flat
    measure = _read_cumulative(b, jb, ends_t, cum_t, ind_t)
    measure -= _read_cumulative(a, ja, ends_t, cum_t, ind_t)
    np.copyto(measure, 0.0, where=~ranks.nonempty)
    measure += base[None, :]
    return measure


def coverage_now(rule: PerimeterRule, lo: np.ndarray, hi: np.ndarray, k: int) -> float:
    """Return P_S^k on ``rule`` of the sensors whose intervals are ``lo, hi`` (nodes, n)."""
    return float(rule.weights @ covered_measure(lo, hi, k) / np.pi)


def gains_from_intervals(rule: PerimeterRule, lo: np.ndarray, hi: np.ndarray, k: int,
                         index: int, cand_lo: np.ndarray, cand_hi: np.ndarray, *,
                         now: float | None = None,
                         ranks: EndRanks | None = None,
                         moved: dict | None = None) -> np.ndarray:
    """Return the coverage gains of moving sensor ``index`` to each candidate, on ``rule``.

    ``lo, hi`` (nodes, n) are the current sensors' intervals, ``cand_lo, cand_hi``
    (nodes, candidates) the candidate positions' (with sensor ``index``'s radius), all from
    :func:`heading_intervals` on ``rule``: callers that move several sensors over the same
    candidates compute each set once. This is the plain rule, without the circles'
    crossings (see :func:`exact_gains` for the gains on the rule that has them). ``now``,
    :func:`coverage_now` of ``lo, hi``, may be given by callers that keep it, and ``ranks``,
    :func:`end_ranks` of ``lo, hi`` and the candidates, by callers that move several sensors
    over the same candidates (the gains are the same to the bit); then ``moved``, a dict the
    caller keeps with ``lo, hi`` and ``k`` (and empties when they change), keeps what each
    moved sensor's gains read that the candidates do not change, for other candidates'
    ranks among the same sensors.
    """
    n = lo.shape[1]
    if n < k or not cand_lo.shape[1]:
        return np.zeros(cand_lo.shape[1])
    if now is None:
        now = coverage_now(rule, lo, hi, k)
    if ranks is None:
        others = [i for i in range(n) if i != index]
        measure = _measure_with_one_more(lo[:, others], hi[:, others], k, cand_lo.T,
                                         cand_hi.T)
    else:
        measure = _measure_moved(lo, hi, k, index, ranks, moved)
    return measure @ rule.weights / np.pi - now


def exact_gains(boundary: np.ndarray, rule: PerimeterRule, centres: np.ndarray,
                radii: np.ndarray, k: int, index: int, candidates: np.ndarray,
                cand_lo: np.ndarray, cand_hi: np.ndarray, *,
                sensor_intervals: tuple | None = None, now: float | None = None) -> np.ndarray:
    """Return the coverage gains of moving sensor ``index`` to each of ``candidates``.

    Each gain is P_S^k with the sensor moved minus P_S^k now, both on the panels of
    ``rule`` (a plain :func:`perimeter_rule`) split at that configuration's own circle
    crossings: :func:`track_coverage` at the same panels per metre, to rounding. The
    candidates are evaluated on ``rule`` (``cand_lo, cand_hi`` (nodes, candidates) from
    :func:`heading_intervals`, which callers may keep between calls) with the other
    sensors swept once (two lookups per candidate and node); only the panels that hold a
    crossing are evaluated again, split: the other sensors' for every candidate, and each
    candidate's own. Callers moving several sensors may pass what does not change: the
    sensors' ``(lo, hi)`` on ``rule`` and ``now``, :func:`track_coverage` of ``centres`` at
    ``rule``'s panels per metre.
    """
    g = _geometry(boundary)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    cand = np.asarray(candidates, dtype=float).reshape(-1, 2)
    n, count = len(centres), len(cand)
    if n < k or not count:
        return np.zeros(count)
    cuts = rule.cuts
    panels = len(cuts) - 1
    if len(rule.weights) != GAUSS_ORDER * panels:
        raise ValueError('exact_gains needs a rule of perimeter_rule')
    others = [i for i in range(n) if i != index]
    oc, orad, r = centres[others], radii[others], float(radii[index])
    if sensor_intervals is None:
        lo, hi = _intervals(g, rule.points[None], rule.normals[None], oc[None], orad[None])
        lo, hi = lo[0], hi[0]
    else:
        lo, hi = sensor_intervals[0][:, others], sensor_intervals[1][:, others]
    measure = _measure_with_one_more(lo, hi, k, cand_lo.T, cand_hi.T)  # (C, nodes)
    sums = (measure * rule.weights).reshape(count, panels, GAUSS_ORDER).sum(axis=2)

    def split(panel: np.ndarray, extra: np.ndarray):
        """Nodes of the panels ``panel`` (q,) split at those of ``extra`` (q, B) inside."""
        lo_s, hi_s = cuts[panel][:, None], cuts[panel + 1][:, None]
        inside = (extra > lo_s) & (extra < hi_s)
        sub, kind = _panels(np.array([0.0, 1.0]), np.where(
            inside, (extra - lo_s) / (hi_s - lo_s), np.nan))
        return _nodes(g, (lo_s + sub * (hi_s - lo_s), kind))

    # The other sensors' crossings: their panels split, for every candidate.
    o_breaks = _crossings(g, oc, orad).ravel()
    o_breaks = np.unique(o_breaks[~np.isnan(o_breaks)])
    o_panel = np.unique(np.clip(np.searchsorted(cuts, o_breaks, side='right') - 1, 0,
                                panels - 1))
    if len(o_panel):
        pts, nrm, w = split(o_panel, np.broadcast_to(o_breaks, (len(o_panel), len(o_breaks))))
        pts, nrm = pts.reshape(1, -1, 2), nrm.reshape(1, -1)
        s_lo, s_hi = _intervals(g, pts, nrm, oc[None], orad[None])
        c_lo, c_hi = _intervals(g, pts, nrm, cand[None], np.full((1, count), r))
        sub = _measure_with_one_more(s_lo[0], s_hi[0], k, c_lo[0].T, c_hi[0].T)
        sums[:, o_panel] = (sub * w.ravel()).reshape(count, len(o_panel), -1).sum(axis=2)
    # Each candidate's own crossings: its panels split at its and the others' breaks there.
    c_breaks = _crossings(g, cand, np.full(count, r))  # (C, 2 E)
    ci, slot = np.nonzero(~np.isnan(c_breaks))
    if len(ci):
        c_panel = np.clip(np.searchsorted(cuts, c_breaks[ci, slot], side='right') - 1, 0,
                          panels - 1)
        pairs = np.unique(np.stack([ci, c_panel], axis=1), axis=0)  # (q, 2)
        extra = np.concatenate([c_breaks[pairs[:, 0]], np.broadcast_to(
            o_breaks, (len(pairs), len(o_breaks)))], axis=1)
        pts, nrm, w = split(pairs[:, 1], extra)  # (q, nodes of a pair)
        q, per = nrm.shape
        centres_q = np.concatenate([np.broadcast_to(oc, (q, n - 1, 2)),
                                    cand[pairs[:, 0]][:, None, :]], axis=1)
        p_lo, p_hi = _intervals(g, pts, nrm, centres_q,
                                np.broadcast_to(np.append(orad, r), (q, n)))
        value = covered_measure(p_lo.reshape(q * per, n), p_hi.reshape(q * per, n), k)
        sums[pairs[:, 0], pairs[:, 1]] = np.sum(value.reshape(q, per) * w, axis=1)
    if now is None:
        now = _value(g, cuts, centres, radii, k, _crossings(g, centres, radii))
    return sums.sum(axis=1) / np.pi - now


def coverage_gains(boundary: np.ndarray, centres: np.ndarray, radii: np.ndarray, k: int,
                   index: int, candidates: np.ndarray,
                   panels_per_metre: float = 2.0) -> np.ndarray:
    """Return P_S^k with sensor ``index`` moved to each candidate, minus P_S^k now.

    Exactly the differences of :func:`track_coverage` at the same ``panels_per_metre`` (see
    :func:`exact_gains`, which this calls after sweeping the candidates on the plain rule).
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    cand = np.asarray(candidates, dtype=float).reshape(-1, 2)
    if len(centres) < k or not len(cand):
        return np.zeros(len(cand))
    rule = perimeter_rule(boundary, panels_per_metre)
    c_lo, c_hi = heading_intervals(boundary, rule, cand, np.full(len(cand), radii[index]))
    return exact_gains(boundary, rule, centres, radii, k, index, cand, c_lo, c_hi)
