"""Track coverage against references written here, independent of mp_planner.coverage.

Two references of the entry model (design notes, section 4), sharing nothing with the
implementation (no tangent formula, no corner logic, no quadrature rule of its own):

- ``reference``: per entry point, the headings whose track meets each disc are found by
  sampling the heading and refining every change of "the track passes within r of the centre"
  by bisection (the track being the segment from the entry point to its exit from S); the
  measure met by >= k discs follows from the sorted changes. That integrand is integrated
  along the perimeter by adaptive Gauss-Legendre (panels halved until halves agree), started
  from panels split where circles cross the boundary (np.roots) and mapped to remove the
  square-root behaviour at their ends.
- ``monte_carlo``: tracks sampled from the model, exits by ray-segment intersection.

Configurations include discs inside S, across its boundary, wholly outside it, a clockwise
boundary and non-rectangular S (pentagon, triangle).
"""

import functools
import math

import numpy as np
import pytest

from mp_planner.coverage import coverage_batch, track_coverage

HALF = 0.5 * math.pi
SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
PENTAGON = np.array([[5 + 5 * math.cos(a), 5 + 5 * math.sin(a)]
                     for a in np.linspace(0, 2 * math.pi, 6)[:-1] + 0.3])
TRIANGLE = np.array([[0, 0], [12, 1], [4, 9]], dtype=float)
FIVE = np.array([[1, 1], [5, 3], [8, 4], [9.5, 5.5], [3, 5]], dtype=float)
FIVE_R = np.array([1.5, 1.25, 1.0, 1.0, 1.0])

# (boundary, centres, radii): named configurations.
CASES = {
    # The disc at (1, 1) holds a vertex, the one at (9.5, 5.5) crosses an edge.
    'square, across': (SQUARE, FIVE, FIVE_R),
    # The same given clockwise, with a sixth disc wholly outside S: they change nothing.
    'square clockwise, one outside': (SQUARE[::-1], np.vstack([FIVE, [5, 11.5]]),
                                      np.append(FIVE_R, 1.0)),
    # Non-rectangular S, discs across and outside its boundary.
    'pentagon, across': (PENTAGON, np.array([[1.0, 3.5], [5.0, 9.7], [8.5, 1.5], [5.0, 5.0],
                                             [10.3, 6.0], [-0.8, 8.0]]),
                         np.array([1.4, 1.1, 1.6, 1.2, 1.0, 1.0])),
    'triangle, across': (TRIANGLE, np.array([[1.0, 0.5], [6.0, 4.0], [4.2, 8.0], [11.0, 2.0]]),
                         np.array([1.2, 1.5, 1.0, 1.8])),
}


# reference(..., tol=1e-9) of each case, stored so that the fast tests need not recompute it
# (about 10 s each); test_stored_values_are_the_reference's recomputes them (slow).
REFERENCE = {
    ('square, across', 1): 0.5733706658816424,
    ('square, across', 2): 0.15562498086225943,
    ('square, across', 3): 0.030959515349187245,
    ('pentagon, across', 1): 0.7143795781279513,
    ('pentagon, across', 2): 0.17436567419322646,
    ('pentagon, across', 3): 0.01114527189730155,
    ('triangle, across', 1): 0.7865775818292479,
    ('triangle, across', 2): 0.14781649412878203,
    ('triangle, across', 3): 0.007559997587394825,
}
# The clockwise case with a disc outside has the values of 'square, across'.
for _k in (1, 2, 3):
    REFERENCE['square clockwise, one outside', _k] = REFERENCE['square, across', _k]


def _ccw(boundary):
    a = np.asarray(boundary, float)
    area = np.sum(a[:, 0] * np.roll(a[:, 1], -1) - np.roll(a[:, 0], -1) * a[:, 1])
    return a if area > 0 else a[::-1].copy()


def _exit(a, p, u):
    """Distance along rays p + t u (p on the boundary) to their exit: the farthest hit."""
    d = np.roll(a, -1, axis=0) - a
    det = -u[:, None, 0] * d[None, :, 1] + u[:, None, 1] * d[None, :, 0]
    rhs = a[None] - p[:, None]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (-rhs[..., 0] * d[None, :, 1] + rhs[..., 1] * d[None, :, 0]) / det
        s = (u[:, None, 0] * rhs[..., 1] - u[:, None, 1] * rhs[..., 0]) / det
    ok = (np.abs(det) > 1e-14) & (s >= -1e-12) & (s <= 1 + 1e-12) & (t > 1e-12)
    return np.where(ok, t, 0.0).max(axis=1)


def _gap(a, p, normal, theta, c, r):
    """Distance from the centres c to the tracks, minus r; arrays of one length."""
    ang = normal + theta
    u = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    t = np.clip(np.einsum('ij,ij->i', c - p, u), 0.0, _exit(a, p, u))
    return np.hypot(*(p + t[:, None] * u - c).T) - r


def _gaps(a, p, normal, theta, centres, radii):
    """Gaps of every disc: entry points (M, 2), headings (M, T) -> (M, T, n)."""
    m, t = theta.shape
    ang = normal[:, None] + theta
    u = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    length = _exit(a, np.repeat(p, t, axis=0), u.reshape(-1, 2)).reshape(m, t)
    along = np.clip(np.einsum('mnj,mtj->mtn', centres[None] - p[:, None], u), 0.0,
                    length[..., None])
    close = p[:, None, None, :] + along[..., None] * u[:, :, None, :] - centres[None, None]
    return np.hypot(close[..., 0], close[..., 1]) - radii


def _measure(a, p, normal, centres, radii, ks, aims):
    """Per entry point and k of ``ks``: the measure of headings whose track meets >= k discs."""
    m = len(p)
    grid = np.linspace(-HALF + 1e-12, HALF - 1e-12, 97)
    # Also aim at the centres and the crossings: every disc's part in S holds one of them,
    # so no narrow interval slips between the samples.
    rel = aims[None] - p[:, None]
    phi = (np.arctan2(rel[..., 1], rel[..., 0]) - normal[:, None] + math.pi) % (2 * math.pi) \
        - math.pi
    theta = np.sort(np.concatenate([np.broadcast_to(grid, (m, len(grid))),
                                    np.clip(phi, -HALF + 1e-12, HALF - 1e-12)], axis=1), axis=1)
    neg = _gaps(a, p, normal, theta, centres, radii) < 0
    row, col, disc = np.nonzero(neg[:, 1:] != neg[:, :-1])
    lo, hi = theta[row, col], theta[row, col + 1]
    inside_lo = neg[row, col, disc]
    for _ in range(42):
        mid = 0.5 * (lo + hi)
        same = (_gap(a, p[row], normal[row], mid, centres[disc], radii[disc]) < 0) == inside_lo
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    counts = np.bincount(row, minlength=m)
    events = np.full((m, 2 + max(1, counts.max(initial=0))), HALF)
    events[:, 0] = -HALF
    order = np.argsort(row, kind='stable')
    slot = np.arange(len(row)) - np.repeat(np.cumsum(counts) - counts, counts)
    events[row[order], 2 + slot] = 0.5 * (lo + hi)[order]
    events = np.sort(events, axis=1)
    mids = 0.5 * (events[:, 1:] + events[:, :-1])
    count = (_gaps(a, p, normal, mids, centres, radii) < 0).sum(axis=2)
    width = np.diff(events, axis=1)
    return np.stack([np.sum(width * (count >= k), axis=1) for k in ks], axis=1)


def _crossings(a, centres, radii):
    """Arc lengths where circles cross edges (np.roots)."""
    out, start = [], 0.0
    for p, q in zip(a, np.roll(a, -1, axis=0)):
        length = float(np.hypot(*(q - p)))
        d = (q - p) / length
        for c, r in zip(centres, radii):
            f = p - c
            for t in np.roots([1.0, 2 * f @ d, f @ f - r * r]):
                if abs(t.imag) < 1e-12 and 0 < t.real < length:
                    out.append(start + t.real)
        start += length
    return np.array(out)


@functools.lru_cache(maxsize=None)
def _reference_cached(boundary, centres, radii, ks, tol):
    a = _ccw(np.array(boundary))
    centres, radii = np.array(centres).reshape(-1, 2), np.array(radii)
    b = np.roll(a, -1, axis=0)
    lengths = np.hypot(*(b - a).T)
    cum = np.concatenate([[0], np.cumsum(lengths)])
    total_length = cum[-1]
    cross = _crossings(a, centres, radii)
    cuts = np.unique(np.concatenate([np.linspace(0, total_length, 41), cum, cross]))
    g, gw = np.polynomial.legendre.leggauss(8)
    t = 0.5 * (g + 1)
    smap, jac = 3 * t * t - 2 * t ** 3, 6 * t * (1 - t) * 0.5 * gw

    def point(s):
        e = np.clip(np.searchsorted(cum, s, side='right') - 1, 0, len(a) - 1)
        d = (b[e] - a[e]) / lengths[e][:, None]
        return a[e] + (s - cum[e])[:, None] * d, np.arctan2(d[:, 0], -d[:, 1])

    aims = np.vstack([centres, point(cross)[0]]) if len(cross) else centres

    def integrate(lo, hi):
        h = hi - lo
        s = (lo[:, None] + h[:, None] * smap).ravel()
        p, normal = point(s)
        f = np.concatenate([_measure(a, p[i:i + 2000], normal[i:i + 2000], centres, radii, ks,
                                     aims) for i in range(0, len(s), 2000)])
        return np.einsum('pgk,g->pk', f.reshape(len(lo), len(g), len(ks)), jac) * h[:, None]

    lo, hi = cuts[:-1], cuts[1:]
    whole, total = integrate(lo, hi), np.zeros(len(ks))
    for _ in range(60):
        if not len(lo):
            return tuple(total / (math.pi * total_length))
        mid = 0.5 * (lo + hi)
        left, right = integrate(lo, mid), integrate(mid, hi)
        done = np.all(np.abs(left + right - whole) < tol * (hi - lo)[:, None], axis=1)
        total += np.sum((left + right)[done], axis=0)
        lo, hi = np.concatenate([lo[~done], mid[~done]]), np.concatenate([mid[~done], hi[~done]])
        whole = np.concatenate([left[~done], right[~done]])
    raise RuntimeError('reference did not converge')


def reference(boundary, centres, radii, k, tol=1e-8):
    """P_S^k by the independent method of the module doc (error about ``tol``).

    ``k`` may be a sequence: the values for each, from one integration.
    """
    ks = tuple(np.atleast_1d(k).tolist())
    key = lambda x: tuple(np.asarray(x, float).ravel())  # noqa: E731
    values = _reference_cached(tuple(map(tuple, np.asarray(boundary, float))), key(centres),
                               key(radii), ks, tol)
    return values if np.ndim(k) else values[0]


def monte_carlo(boundary, centres, radii, ks, samples, rng):
    """Estimate P_S^k for each k of ``ks`` by sampling tracks: (estimates, standard errors)."""
    a = _ccw(boundary)
    b = np.roll(a, -1, axis=0)
    lengths = np.hypot(*(b - a).T)
    cum = np.concatenate([[0], np.cumsum(lengths)])
    centres, radii = np.asarray(centres, float).reshape(-1, 2), np.asarray(radii, float)
    seen = np.zeros(len(ks))
    for start in range(0, samples, 250_000):
        m = min(250_000, samples - start)
        s = rng.uniform(0, cum[-1], m)
        e = np.clip(np.searchsorted(cum, s, side='right') - 1, 0, len(a) - 1)
        d = (b[e] - a[e]) / lengths[e][:, None]
        p = a[e] + (s - cum[e])[:, None] * d
        heading = np.arctan2(d[:, 0], -d[:, 1]) + rng.uniform(-HALF, HALF, m)
        u = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        length = _exit(a, p, u)
        hits = np.zeros(m, int)
        for c, r in zip(centres, radii):
            t = np.clip(np.einsum('ij,ij->i', c - p, u), 0.0, length)
            hits += np.hypot(*(p + t[:, None] * u - c).T) <= r
        seen += [np.sum(hits >= k) for k in ks]
    est = seen / samples
    return est, np.sqrt(np.maximum(est * (1 - est), 1e-300) / samples)


def test_reference_matches_the_closed_form_of_the_notes():
    rect = np.array([[0, 0], [10, 0], [10, 6], [0, 6]], dtype=float)
    assert reference(rect, [[4, 2.5]], [1.0], 1) == pytest.approx(0.1507, abs=1e-4)


def test_a_disc_wholly_outside_is_never_seen():
    # The example: 0.0519 in both modes before.
    assert reference(SQUARE, [(5, 12)], [1.0], 1) == 0.0
    assert track_coverage(SQUARE, [(5, 12)], [1.0], 1) == 0.0
    assert track_coverage(SQUARE, [(5, 12)], [1.0], 1, tol=1e-6) == 0.0
    # And the k = 2 example: the five discs plus one outside (0.1839 before).
    assert track_coverage(*CASES['square clockwise, one outside'], 2) == pytest.approx(
        REFERENCE['square, across', 2], abs=BOUNDS[4.0])


@pytest.mark.slow
@pytest.mark.parametrize('name', ['square clockwise, one outside', 'pentagon, across',
                                  'triangle, across'])
def test_stored_values_are_the_reference_s(name):
    # (The first has the values of 'square, across': the reference itself must not see the
    # outside disc nor care about the orientation.)
    boundary, centres, radii = CASES[name]
    values = reference(boundary, centres, radii, (1, 2, 3), tol=1e-8)
    assert values == pytest.approx([REFERENCE[name, k] for k in (1, 2, 3)], abs=2e-8)


def test_the_outside_disc_changes_nothing_and_clockwise_is_the_same():
    for k in (1, 2, 3):
        for mode in ({'tol': 1e-8}, {'panels_per_metre': 4.0}, {'panels_per_metre': 1.0}):
            assert track_coverage(*CASES['square clockwise, one outside'], k, **mode) == \
                pytest.approx(track_coverage(*CASES['square, across'], k, **mode), abs=1e-12)


@pytest.mark.parametrize('name', list(CASES))
@pytest.mark.parametrize('k', [1, 2, 3])
def test_tolerance_mode_agrees_with_the_reference(name, k):
    boundary, centres, radii = CASES[name]
    for tol in (1e-3, 1e-5, 1e-7):
        assert track_coverage(boundary, centres, radii, k, tol=tol) == pytest.approx(
            REFERENCE[name, k], abs=tol + 1e-8)


# The fixed rules' error bounds (stated at track_coverage): panels per metre -> bound.
BOUNDS = {4.0: 1e-4, 2.0: 2e-4, 1.0: 5e-4}


@pytest.mark.parametrize('name', list(CASES))
@pytest.mark.parametrize('k', [1, 2, 3])
def test_fixed_rules_are_within_their_bounds(name, k):
    boundary, centres, radii = CASES[name]
    truth = REFERENCE[name, k]
    for ppm, bound in BOUNDS.items():
        assert track_coverage(boundary, centres, radii, k, panels_per_metre=ppm) == \
            pytest.approx(truth, abs=bound), ppm
    batch = coverage_batch(boundary, centres[None], radii, k, panels_per_metre=1.0)[0]
    assert batch == pytest.approx(truth, abs=BOUNDS[1.0])


@pytest.mark.parametrize('name', ['square clockwise, one outside', 'pentagon, across',
                                  'triangle, across'])
def test_agrees_with_monte_carlo(name):
    boundary, centres, radii = CASES[name]
    estimate, err = monte_carlo(boundary, centres, radii, (1, 2, 3), 200_000,
                                np.random.default_rng(1))
    for k, e, s in zip((1, 2, 3), estimate, err):
        assert abs(REFERENCE[name, k] - e) < 4 * s, (k, e, s)
        exact = track_coverage(boundary, centres, radii, k, tol=1e-7)
        assert abs(exact - e) < 4 * s, (k, exact, e, s)


@pytest.mark.slow
@pytest.mark.parametrize('name', ['square clockwise, one outside', 'pentagon, across',
                                  'triangle, across'])
def test_agrees_with_monte_carlo_of_two_million_tracks(name):
    boundary, centres, radii = CASES[name]
    estimate, err = monte_carlo(boundary, centres, radii, (1, 2, 3), 2_000_000,
                                np.random.default_rng(10))
    for k, e, s in zip((1, 2, 3), estimate, err):
        exact = track_coverage(boundary, centres, radii, k, tol=1e-8)
        assert abs(exact - e) < 4 * s, (k, exact, e, s)
