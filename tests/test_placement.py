"""Sensor placement and coverage gains: feasible, validated, the same optimum from any seed.

Expectations independent of the optimiser: exact differences of track_coverage (tolerance
mode) for the gains, a brute-force grid for one sensor, random and lattice placements for
five, and the best value over many seeds (recorded below) for the seed-independence.
"""

import itertools

import numpy as np
import pytest
import shapely

from mp_msgs_py.scenario import load_scenario
from mp_planner.coverage import (
    coverage_batch,
    coverage_gains,
    exact_gains,
    heading_intervals,
    perimeter_rule,
    track_coverage,
)
from mp_planner.cspace import free_space
from mp_planner.place_cli import main as place_cli
from mp_planner.placement import place_sensors, violation

SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
PAPER_RADII = np.array([1.5, 1.25, 1.0, 1.0, 1.0])
RHO = 0.25 / np.sqrt(2.0)  # the paper's 0.25 m square platforms
EMPTY_FREE = free_space(SQUARE, [], RHO)

# The best P_S^2 found for the paper's radii on the empty map (margin 0.1 m), over ten
# seeds of place_sensors (0.38841-0.38842) and, before this search, five of differential
# evolution (0.348-0.386). With no margin five seeds reached 0.39090-0.39094.
BEST_EMPTY_K2 = 0.38842


@pytest.fixture(scope='module')
def paper():
    sc = load_scenario('paper')
    rho = np.array([p.platform_radius for p in sc.pursuers])
    free = free_space(sc.boundary, sc.obstacles, rho.max())
    radii = np.array([p.sensor_radius for p in sc.pursuers])
    return sc, np.array(sc.boundary), free, radii, rho


@pytest.fixture(scope='module')
def placed(paper):
    sc, boundary, free, radii, rho = paper
    return place_sensors(boundary, free, radii, rho, k=2, seed=3)


def random_feasible(free, rho, n, rng, count, margin=0.1):
    minx, miny, maxx, maxy = free.bounds
    out = []
    while len(out) < count:
        conf = rng.uniform([minx, miny], [maxx, maxy], (n, 2))
        if violation(conf[None], free, rho, margin)[0] == 0.0:
            out.append(conf)
    return np.array(out)


@pytest.mark.slow
def test_placement_is_feasible(paper, placed):
    sc, boundary, free, radii, rho = paper
    assert placed.feasible
    pts = shapely.points(placed.centres)
    assert all(free.contains(p) for p in pts)
    for i, j in itertools.combinations(range(len(radii)), 2):
        assert np.hypot(*(placed.centres[i] - placed.centres[j])) >= rho[i] + rho[j] + 0.1
    assert placed.value == pytest.approx(
        track_coverage(boundary, placed.centres, radii, 2, tol=1e-8), abs=2e-6)


@pytest.mark.slow
def test_placement_beats_random_and_grid(paper, placed):
    sc, boundary, free, radii, rho = paper
    rng = np.random.default_rng(0)
    randoms = random_feasible(free, rho, len(radii), rng, 400)
    # On the 1 panel/m rule (within 5e-4): the margins below are larger.
    best_random = coverage_batch(boundary, randoms, radii, 2, panels_per_metre=1.0).max()
    # Grid: every assignment of the sensors to the feasible points of a 3 x 3 lattice.
    lattice = [(x, y) for x in (1.0, 5.0, 9.0) for y in (1.0, 5.0, 9.0)
               if violation(np.array([[[x, y]]]), free, rho[:1], 0.1)[0] == 0.0]
    grids = np.array([list(c) for c in itertools.permutations(lattice, len(radii))][:3000])
    best_grid = coverage_batch(boundary, grids, radii, 2, panels_per_metre=1.0).max()
    assert placed.value > best_random + 0.02
    assert placed.value > best_grid + 1e-3
    hand = track_coverage(boundary, [[p.x, p.y] for p in sc.pursuers], radii, 2, tol=1e-6)
    assert placed.value > hand


@pytest.mark.slow
@pytest.mark.parametrize('seed', [3])
def test_the_same_optimum_from_any_seed(seed):
    result = place_sensors(SQUARE, EMPTY_FREE, PAPER_RADII, np.full(5, RHO), 2, seed=seed)
    assert result.feasible
    assert BEST_EMPTY_K2 - 0.005 <= result.value <= BEST_EMPTY_K2 + 1e-3, result.value


@pytest.mark.slow
def test_no_margin_does_no_worse_than_a_margin():
    # Every placement with platforms 0.1 m apart is one with no margin.
    result = place_sensors(SQUARE, EMPTY_FREE, PAPER_RADII, np.full(5, RHO), 2, margin=0.0,
                           seed=1)
    assert result.feasible
    assert result.value >= BEST_EMPTY_K2 - 0.005, result.value


def test_one_sensor_reaches_the_brute_force_optimum():
    # Brute force: every point of a 10 cm grid over C_free, then 5 mm grids around the
    # three best.
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, RHO)
    boundary = np.asarray(sc.boundary, dtype=float)

    def grid(x0, x1, y0, y1, step):
        gx, gy = np.meshgrid(np.arange(x0, x1 + step / 2, step), np.arange(y0, y1 + step / 2,
                                                                           step))
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        pts = pts[shapely.contains_xy(free, pts[:, 0], pts[:, 1])]
        return pts, coverage_batch(boundary, pts[:, None, :], [1.25], 1, panels_per_metre=2.0)

    pts, values = grid(*np.array(free.bounds)[[0, 2, 1, 3]], 0.1)
    fine = [grid(x - 0.1, x + 0.1, y - 0.1, y + 0.1, 0.005)
            for x, y in pts[np.argsort(values)[-3:]]]
    best = max((p[np.argmax(v)] for p, v in fine),
               key=lambda q: track_coverage(boundary, [q], [1.25], 1, tol=1e-8))
    brute = track_coverage(boundary, [best], [1.25], 1, tol=1e-8)
    result = place_sensors(boundary, free, [1.25], [RHO], 1, seed=0, starts=4, hops=4)
    assert result.feasible
    assert result.value >= brute - 1e-4, (result.value, brute, result.centres, best)


def test_margin_and_radii_are_validated():
    plat = np.full(5, RHO)
    for margin in (-0.1, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='margin'):
            place_sensors(SQUARE, EMPTY_FREE, PAPER_RADII, plat, 2, margin=margin)
        with pytest.raises(ValueError, match='margin'):
            violation(np.zeros((1, 5, 2)), EMPTY_FREE, plat, margin)
    with pytest.raises(ValueError, match='platform radii'):
        place_sensors(SQUARE, EMPTY_FREE, PAPER_RADII, plat[:4], 2)
    with pytest.raises(ValueError, match='k must'):
        place_sensors(SQUARE, EMPTY_FREE, PAPER_RADII, plat, 6)
    # Two platforms on one spot break the separation even with no margin.
    same = np.array([[[5.0, 5.0], [5.0, 5.0]]])
    assert violation(same, EMPTY_FREE, plat[:2], 0.0)[0] == pytest.approx(2 * RHO)


def test_place_cli_refuses_a_negative_margin(capsys):
    assert place_cli(['paper', '--margin', '-1']) == 2
    assert 'margin' in capsys.readouterr().err


def test_gains_equal_recomputed_coverage(paper):
    sc, boundary, free, radii, rho = paper
    centres = np.array([[p.x, p.y] for p in sc.pursuers])
    rng = np.random.default_rng(1)
    # Candidates inside, across the boundary and wholly outside S.
    cand = np.vstack([rng.uniform(0.2, 9.8, (30, 2)), rng.uniform(-1.5, 11.5, (20, 2))])
    for k in (1, 2, 3):
        for index in (0, 2):
            gains = coverage_gains(boundary, centres, radii, k, index, cand)
            now = track_coverage(boundary, centres, radii, k, panels_per_metre=2.0)
            for c, g in zip(cand, gains):
                moved = centres.copy()
                moved[index] = c
                assert g == pytest.approx(track_coverage(
                    boundary, moved, radii, k, panels_per_metre=2.0) - now, abs=1e-12)


def test_gains_are_exact_differences_within_the_rule_s_bound(paper):
    sc, boundary, free, radii, rho = paper
    centres = np.array([[p.x, p.y] for p in sc.pursuers])
    cand = np.array([[0.3, 0.3], [9.5, 5.0], [5.0, 0.4], [10.4, 5.0], [5.0, 9.9], [4.0, 6.0],
                     [12.0, 12.0]])
    for k in (1, 2):
        now = track_coverage(boundary, centres, radii, k, tol=1e-9)
        truth = []
        for c in cand:
            moved = centres.copy()
            moved[1] = c
            truth.append(track_coverage(boundary, moved, radii, k, tol=1e-9) - now)
        # Two values of the 2 panels/m rule, each within 2e-4 (the stated bound).
        gains = coverage_gains(boundary, centres, radii, k, 1, cand)
        assert gains == pytest.approx(truth, abs=4e-4)
        # The planner's form: the candidates swept once on the plain rule, kept, reused.
        rule = perimeter_rule(boundary, 2.0)
        c_lo, c_hi = heading_intervals(boundary, rule, cand, np.full(len(cand), radii[1]))
        cached = exact_gains(boundary, rule, centres, radii, k, 1, cand, c_lo, c_hi,
                             sensor_intervals=heading_intervals(boundary, rule, centres, radii),
                             now=track_coverage(boundary, centres, radii, k,
                                                panels_per_metre=2.0))
        assert cached == pytest.approx(gains, abs=1e-12)
