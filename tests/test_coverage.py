"""Track coverage P_S^k against the closed form, Monte Carlo and its symmetries."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy.integrate import quad

from mp_planner.coverage import coverage_monte_carlo, track_coverage

RECT = np.array([[0, 0], [10, 0], [10, 6], [0, 6]], dtype=float)
SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
PENTAGON = np.array([[5 + 5 * math.cos(a), 5 + 5 * math.sin(a)]
                     for a in np.linspace(0, 2 * math.pi, 6)[:-1] + 0.3])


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


def test_single_disc_closed_form_of_the_notes():
    value = track_coverage(RECT, [[4, 2.5]], [1.0], 1)
    assert value == pytest.approx(0.1507, abs=1e-4)
    assert value == pytest.approx(closed_form_k1(RECT, np.array([4, 2.5]), 1.0), abs=1e-9)


@pytest.mark.parametrize('boundary', [RECT, PENTAGON])
@given(st.floats(0.2, 0.8), st.floats(0.2, 0.8), st.floats(0.1, 1.5))
@settings(max_examples=15, deadline=None)
def test_k1_closed_form_for_discs_inside(boundary, u, v, r):
    lo, hi = boundary.min(axis=0), boundary.max(axis=0)
    centre = lo + np.array([u, v]) * (hi - lo)
    from shapely.geometry import Point, Polygon
    if not Polygon(boundary).buffer(-r).contains(Point(centre)):
        return
    assert track_coverage(boundary, [centre], [r], 1) == pytest.approx(
        closed_form_k1(boundary, centre, r), abs=2e-5)


@pytest.mark.slow
@pytest.mark.parametrize('k', [1, 2, 3, 4])
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_agrees_with_monte_carlo(k, seed):
    rng = np.random.default_rng(100 * k + seed)
    boundary = [SQUARE, RECT, PENTAGON][seed]
    lo, hi = boundary.min(axis=0), boundary.max(axis=0)
    n = 6
    centres = lo + rng.random((n, 2)) * (hi - lo)  # some discs stick out of S
    radii = rng.uniform(0.8, 2.5, n)
    from shapely.geometry import Point, Polygon
    poly = Polygon(boundary)
    keep = [i for i in range(n) if poly.contains(Point(centres[i]))]
    centres, radii = centres[keep], radii[keep]
    exact = track_coverage(boundary, centres, radii, k, tol=1e-6)
    estimate, err = coverage_monte_carlo(boundary, centres, radii, k, 200_000, rng)
    assert abs(exact - estimate) < 3 * err + 1e-4, (exact, estimate, err)


def test_zero_without_sensors_and_when_k_exceeds_them():
    assert track_coverage(SQUARE, np.empty((0, 2)), [], 1) == 0.0
    assert track_coverage(SQUARE, [[5, 5], [2, 2]], [1, 1], 3) == 0.0


@given(st.lists(st.tuples(st.floats(1, 9), st.floats(1, 9), st.floats(0.3, 2.0)),
                min_size=1, max_size=5), st.integers(0, 4), st.floats(0.01, 0.5),
       st.integers(1, 3))
@settings(max_examples=40, deadline=None)
def test_monotone_in_each_radius(discs, which, grow, k):
    centres = np.array([d[:2] for d in discs])
    radii = np.array([d[2] for d in discs])
    i = which % len(discs)
    before = track_coverage(SQUARE, centres, radii, k)
    radii[i] += grow
    assert track_coverage(SQUARE, centres, radii, k) >= before - 1e-12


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


def test_quadrature_tolerance_is_met():
    centres = np.array([[1, 1], [5, 3], [8, 4], [9.5, 5.5], [3, 5]])
    radii = np.array([1.5, 1.25, 1, 1, 1])
    fine = track_coverage(RECT, centres, radii, 2, panels_per_metre=512)
    for tol in (1e-3, 1e-4, 1e-5):
        assert abs(track_coverage(RECT, centres, radii, 2, tol=tol) - fine) < tol
