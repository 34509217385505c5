"""Sensor placement: feasible, and better than random and grid placements."""

import itertools

import numpy as np
import pytest
import shapely

from mp_msgs_py.scenario import load_scenario
from mp_planner.coverage import coverage_batch, coverage_gains, track_coverage
from mp_planner.cspace import free_space
from mp_planner.placement import place_sensors, violation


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
    return place_sensors(boundary, free, radii, rho, k=2, seed=3, maxiter=80)


def random_feasible(free, rho, n, rng, count):
    minx, miny, maxx, maxy = free.bounds
    out = []
    while len(out) < count:
        conf = rng.uniform([minx, miny], [maxx, maxy], (n, 2))
        if violation(conf[None], free, rho, 0.1)[0] == 0.0:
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
        track_coverage(boundary, placed.centres, radii, 2, tol=1e-6), abs=1e-5)


@pytest.mark.slow
def test_placement_beats_random_and_grid(paper, placed):
    sc, boundary, free, radii, rho = paper
    rng = np.random.default_rng(0)
    randoms = random_feasible(free, rho, len(radii), rng, 400)
    best_random = coverage_batch(boundary, randoms, radii, 2, panels_per_metre=4.0).max()
    # Grid: every assignment of the sensors to the feasible points of a 3 x 3 lattice.
    lattice = [(x, y) for x in (1.0, 5.0, 9.0) for y in (1.0, 5.0, 9.0)
               if violation(np.array([[[x, y]]]), free, rho[:1], 0.1)[0] == 0.0]
    grids = np.array([list(c) for c in itertools.permutations(lattice, len(radii))][:3000])
    best_grid = coverage_batch(boundary, grids, radii, 2, panels_per_metre=4.0).max()
    assert placed.value > best_random
    assert placed.value > best_grid
    hand = track_coverage(boundary, [[p.x, p.y] for p in sc.pursuers], radii, 2, tol=1e-5)
    assert placed.value > hand


def test_gains_equal_recomputed_coverage(paper):
    sc, boundary, free, radii, rho = paper
    centres = np.array([[p.x, p.y] for p in sc.pursuers])
    rng = np.random.default_rng(1)
    cand = rng.uniform(0.2, 9.8, (40, 2))
    for k in (1, 2, 3):
        for index in (0, 2):
            gains = coverage_gains(boundary, centres, radii, k, index, cand)
            now = track_coverage(boundary, centres, radii, k, panels_per_metre=2.0)
            for c, g in zip(cand, gains):
                moved = centres.copy()
                moved[index] = c
                assert g == pytest.approx(track_coverage(
                    boundary, moved, radii, k, panels_per_metre=2.0) - now, abs=1e-12)
