"""Track coverage P_S^k: closed form, its symmetries, edges of S, the rules' error bounds.

The comparisons with references independent of the implementation (a heading-root method
and a Monte Carlo of the entry model) are in test_coverage_reference.py; here the tolerance
mode, checked there, is the truth for the fixed rules' bounds on many configurations.
"""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.integrate import quad
from shapely.geometry import Point, Polygon

from mp_planner.coverage import (
    ccw_boundary,
    coverage_batch,
    coverage_gains,
    coverage_monte_carlo,
    heading_intervals,
    perimeter_rule,
    track_coverage,
)

RECT = np.array([[0, 0], [10, 0], [10, 6], [0, 6]], dtype=float)
SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
PENTAGON = np.array([[5 + 5 * math.cos(a), 5 + 5 * math.sin(a)]
                     for a in np.linspace(0, 2 * math.pi, 6)[:-1] + 0.3])
TRIANGLE = np.array([[0, 0], [12, 1], [4, 9]], dtype=float)
SHAPES = [SQUARE, RECT, PENTAGON, TRIANGLE]

# The fixed rules' error bounds, as stated at track_coverage (panels per metre -> bound).
BOUNDS = {4.0: 1e-4, 2.0: 2e-4, 1.0: 5e-4}


def closed_form_k1(boundary, centre, r):
    """(1 / (pi L)) * integral of 2 asin(r / d(s)) ds, for a disc inside S (notes, sec. 4)."""
    total, perimeter = 0.0, 0.0
    for p, q in zip(boundary, np.roll(boundary, -1, axis=0)):
        length = float(np.hypot(*(q - p)))
        perimeter += length

        def f(s, p=p, q=q, length=length):
            return 2 * math.asin(r / math.hypot(*(p + (q - p) * s / length - centre)))
        total += quad(f, 0, length, limit=200, epsabs=1e-12)[0]
    return total / (math.pi * perimeter)


def random_configuration(rng, boundary, n, spread=1.5):
    """``n`` discs around ``boundary``: inside, across it and wholly outside."""
    lo, hi = boundary.min(axis=0) - spread, boundary.max(axis=0) + spread
    return rng.uniform(lo, hi, (n, 2)), rng.uniform(0.4, 2.2, n)


def test_single_disc_closed_form_of_the_notes():
    value = track_coverage(RECT, [[4, 2.5]], [1.0], 1)
    assert value == pytest.approx(0.1507, abs=1e-4)
    assert value == pytest.approx(closed_form_k1(RECT, np.array([4, 2.5]), 1.0), abs=1e-9)
    assert track_coverage(RECT, [[4, 2.5]], [1.0], 1, tol=1e-9) == pytest.approx(
        closed_form_k1(RECT, np.array([4, 2.5]), 1.0), abs=1e-9)


@pytest.mark.parametrize('boundary', [RECT, PENTAGON])
@given(st.floats(0.2, 0.8), st.floats(0.2, 0.8), st.floats(0.1, 1.5))
@settings(max_examples=15, deadline=None)
def test_k1_closed_form_for_discs_inside(boundary, u, v, r):
    lo, hi = boundary.min(axis=0), boundary.max(axis=0)
    centre = lo + np.array([u, v]) * (hi - lo)
    if not Polygon(boundary).buffer(-r).contains(Point(centre)):
        return
    assert track_coverage(boundary, [centre], [r], 1) == pytest.approx(
        closed_form_k1(boundary, centre, r), abs=2e-5)


@pytest.mark.slow
@pytest.mark.parametrize('k', [1, 2, 3, 4])
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_module_monte_carlo_agrees(k, seed):
    rng = np.random.default_rng(100 * k + seed)
    boundary = [SQUARE, RECT, PENTAGON][seed]
    centres, radii = random_configuration(rng, boundary, 6, spread=0.5)
    exact = track_coverage(boundary, centres, radii, k, tol=1e-7)
    estimate, err = coverage_monte_carlo(boundary, centres, radii, k, 200_000, rng)
    assert abs(exact - estimate) < 4 * err, (exact, estimate, err)


def test_zero_without_sensors_and_when_k_exceeds_them():
    assert track_coverage(SQUARE, np.empty((0, 2)), [], 1) == 0.0
    assert track_coverage(SQUARE, [[5, 5], [2, 2]], [1, 1], 3) == 0.0


@pytest.mark.parametrize('discs', [0, 1, 3])
def test_every_track_is_seen_by_at_least_none(discs):
    centres, radii = random_configuration(np.random.default_rng(discs), SQUARE, discs)
    assert track_coverage(SQUARE, centres, radii, 0) == 1.0
    assert track_coverage(SQUARE, centres, radii, 0, tol=1e-6) == 1.0
    if discs:
        assert coverage_batch(SQUARE, centres[None], radii, 0) == pytest.approx([1.0], abs=1e-12)
        assert coverage_gains(SQUARE, centres, radii, 0, 0, [[5, 5], [1, 1]]) == \
            pytest.approx([0.0, 0.0], abs=1e-12)


@pytest.mark.parametrize('candidates', [[[5.0, 5.0], [1.0, 1.0]], [[9.5, 2.0], [0.2, 9.9]]])
def test_the_gains_of_a_lone_sensor_are_its_coverage_differences(candidates):
    """One sensor (no others to sweep): the moved coverage minus the coverage now."""
    centres, radii, k = np.array([[3.0, 3.0]]), np.array([1.0]), 1
    now = track_coverage(SQUARE, centres, radii, k, panels_per_metre=2.0)
    want = [track_coverage(SQUARE, [c], radii, k, panels_per_metre=2.0) - now
            for c in candidates]
    assert coverage_gains(SQUARE, centres, radii, k, 0, candidates) == \
        pytest.approx(want, abs=1e-12)
    lo, hi = heading_intervals(SQUARE, perimeter_rule(SQUARE), np.empty((0, 2)), [])
    assert lo.shape == hi.shape == (len(perimeter_rule(SQUARE).weights), 0)


@given(st.lists(st.tuples(st.floats(1, 9), st.floats(1, 9), st.floats(0.3, 2.0)),
                min_size=1, max_size=5), st.integers(0, 4), st.floats(0.01, 0.5),
       st.integers(1, 3))
@settings(max_examples=25, deadline=None)
def test_monotone_in_each_radius(discs, which, grow, k):
    # A property of the exact measure: the tolerance mode (the fixed rules are only within
    # their bounds, and a larger disc can move a crossing across a panel).
    centres = np.array([d[:2] for d in discs])
    radii = np.array([d[2] for d in discs])
    i = which % len(discs)
    before = track_coverage(SQUARE, centres, radii, k, tol=1e-9)
    radii[i] += grow
    assert track_coverage(SQUARE, centres, radii, k, tol=1e-9) >= before - 1e-8


def test_symmetric_configurations_give_equal_values():
    radii = [1.2, 0.8]
    base = np.array([[3.0, 4.0], [6.5, 7.0]])
    mirror_x = np.column_stack([10 - base[:, 0], base[:, 1]])
    rotate = np.column_stack([10 - base[:, 1], base[:, 0]])  # 90 degrees about the centre
    transpose = base[:, ::-1]
    for k in (1, 2):
        ref = track_coverage(SQUARE, base, radii, k, tol=1e-8)
        for other in (mirror_x, rotate, transpose):
            assert track_coverage(SQUARE, other, radii, k, tol=1e-8) == pytest.approx(
                ref, abs=1e-7)
    # Order of the sensors does not matter.
    assert track_coverage(SQUARE, base[::-1], radii[::-1], 2) == pytest.approx(
        track_coverage(SQUARE, base, radii, 2), abs=1e-12)


def test_a_disc_covering_s_sees_every_track():
    assert track_coverage(SQUARE, [[5, 5]], [7.5], 1) == pytest.approx(1.0)
    # k = 2 with two such discs: every track meets both.
    assert track_coverage(SQUARE, [[5, 5], [5.1, 5]], [7.5, 7.5], 2) == pytest.approx(1.0)
    assert track_coverage(SQUARE, [[5, 5], [5.1, 5]], [7.5, 7.5], 2, tol=1e-9) == \
        pytest.approx(1.0, abs=1e-12)


@given(st.integers(0, 3), st.integers(0, 2 ** 31), st.lists(
    st.tuples(st.floats(0, 2 * math.pi), st.floats(0.0, 3.0), st.floats(0.3, 2.0)),
    min_size=1, max_size=3), st.integers(1, 3))
@settings(max_examples=30, deadline=None)
def test_discs_wholly_outside_change_nothing(shape, seed, outside, k):
    boundary = SHAPES[shape]
    centres, radii = random_configuration(np.random.default_rng(seed), boundary, 4)
    poly, middle = Polygon(boundary), boundary.mean(axis=0)
    extra_c, extra_r = [], []
    for angle, gap, r in outside:
        # Beyond S's support line in direction ``angle``, clear of S by ``gap`` + 1 mm.
        u = np.array([math.cos(angle), math.sin(angle)])
        support = np.max((boundary - middle) @ u)
        extra_c.append(middle + (support + r + gap + 1e-3) * u)
        extra_r.append(r)
    more_c, more_r = np.vstack([centres, extra_c]), np.append(radii, extra_r)
    assert all(poly.distance(Point(c)) > r for c, r in zip(extra_c, extra_r))
    for ppm in (4.0, 1.0):
        assert track_coverage(boundary, more_c, more_r, k, panels_per_metre=ppm) == \
            pytest.approx(track_coverage(boundary, centres, radii, k, panels_per_metre=ppm),
                          abs=1e-12)
    assert track_coverage(boundary, extra_c, extra_r, 1) == 0.0
    assert track_coverage(boundary, extra_c, extra_r, 1, tol=1e-6) == 0.0
    lo, hi = heading_intervals(boundary, perimeter_rule(boundary, 1.0), extra_c, extra_r)
    assert np.all(hi < lo)  # empty intervals


@given(st.integers(0, 3), st.integers(0, 2 ** 31), st.integers(1, 3), st.integers(0, 4))
@settings(max_examples=20, deadline=None)
def test_clockwise_boundary_is_normalised(shape, seed, k, roll):
    boundary = SHAPES[shape]
    centres, radii = random_configuration(np.random.default_rng(seed), boundary, 4)
    clockwise = boundary[::-1]
    for ppm in (4.0, 1.0):
        value = track_coverage(boundary, centres, radii, k, panels_per_metre=ppm)
        assert track_coverage(clockwise, centres, radii, k, panels_per_metre=ppm) == \
            pytest.approx(value, abs=1e-12)
    assert coverage_batch(clockwise, centres[None], radii, k, 1.0)[0] == pytest.approx(
        coverage_batch(boundary, centres[None], radii, k, 1.0)[0], abs=1e-12)
    cand = centres + 0.3
    assert coverage_gains(clockwise, centres, radii, k, 0, cand) == pytest.approx(
        coverage_gains(boundary, centres, radii, k, 0, cand), abs=1e-12)
    # Any starting vertex, and a repeated closing vertex, give the same rule.
    rolled = np.roll(clockwise, roll % len(boundary), axis=0)
    closed = np.vstack([rolled, rolled[:1]])
    assert track_coverage(closed, centres, radii, k) == pytest.approx(
        track_coverage(boundary, centres, radii, k), abs=1e-12)


def test_ccw_boundary_rejects_what_is_not_a_convex_polygon():
    assert np.array_equal(ccw_boundary(SQUARE[::-1]), SQUARE)
    dart = [[0, 0], [4, 2], [8, 0], [4, 8]]
    for bad, words in (([[0, 0], [1, 0]], 'at least 3'), ([[0, 0], [1, 1], [2, 2]], 'area'),
                       (dart, 'convex'), ([[0, 0], [1, np.nan], [0, 1]], 'finite'),
                       ([0, 1, 2], 'shape')):
        with pytest.raises(ValueError, match=words):
            track_coverage(bad, [[0.5, 0.5]], [0.2], 1)


@pytest.mark.parametrize('count', [16, pytest.param(50, marks=pytest.mark.slow)])
def test_fixed_rules_within_their_stated_bounds(count):
    rng = np.random.default_rng(count)
    worst = dict.fromkeys(BOUNDS, 0.0)
    for j in range(count):
        boundary = SHAPES[j % 4]
        centres, radii = random_configuration(rng, boundary, int(rng.integers(1, 7)))
        for k in range(1, min(len(radii), 3) + 1):
            truth = track_coverage(boundary, centres, radii, k, tol=1e-9)
            for ppm in BOUNDS:
                error = abs(track_coverage(boundary, centres, radii, k, panels_per_metre=ppm)
                            - truth)
                worst[ppm] = max(worst[ppm], error)
    assert all(worst[ppm] <= BOUNDS[ppm] for ppm in BOUNDS), worst


def test_batch_equals_track_coverage_per_configuration():
    rng = np.random.default_rng(5)
    for boundary in SHAPES:
        confs, radii = [], rng.uniform(0.5, 2.0, 5)
        for _ in range(12):
            confs.append(random_configuration(rng, boundary, 5)[0])
        for k in (1, 2, 3):
            for ppm in (1.0, 2.0):
                batch = coverage_batch(boundary, np.array(confs), radii, k, ppm)
                single = [track_coverage(boundary, c, radii, k, panels_per_metre=ppm)
                          for c in confs]
                assert batch == pytest.approx(single, abs=1e-12)


def test_quadrature_tolerance_is_met():
    centres = np.array([[1, 1], [5, 3], [8, 4], [9.5, 5.5], [3, 5]])
    radii = np.array([1.5, 1.25, 1, 1, 1])
    fine = track_coverage(RECT, centres, radii, 2, panels_per_metre=512)
    for tol in (1e-3, 1e-4, 1e-5):
        assert abs(track_coverage(RECT, centres, radii, 2, tol=tol) - fine) < tol
