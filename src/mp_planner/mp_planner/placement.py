"""Sensor placement: the pursuers' positions that maximise P_S^k before a run starts.

The objective is multi-modal (notes, section 4): left alone it piles sensors into corners and
on top of each other. The placement is kept physical: every platform inside the free space
(its centre in C_free) and the platforms apart (centre distance at least their two radii
plus ``margin``). The optimiser is scipy's differential evolution (a global, population
method), with the constraints as penalties and the whole population evaluated in one
vectorised coverage call; the best feasible member is then polished by a local
Nelder-Mead search that only accepts feasible points. The value is reported at fine
quadrature.
"""

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from scipy.optimize import differential_evolution, minimize
import shapely
from shapely.geometry.base import BaseGeometry

from mp_planner.coverage import coverage_batch, track_coverage

PENALTY = 10.0
"""Objective units per metre of constraint violation (P_S^k is at most 1)."""


@dataclass(frozen=True)
class Placement:
    """Sensor centres found, their P_S^k, and how the search went."""

    centres: np.ndarray
    value: float
    evaluations: int
    feasible: bool


def violation(centres: np.ndarray, free: BaseGeometry, platform_radii: np.ndarray,
              margin: float) -> np.ndarray:
    """Return, per configuration (C, n, 2), metres by which the constraints are broken."""
    conf = np.asarray(centres, dtype=float)
    flat = conf.reshape(-1, 2)
    outside = ~shapely.contains_xy(free, flat[:, 0], flat[:, 1])
    dist = np.where(outside, shapely.distance(free, shapely.points(flat)), 0.0)
    total = dist.reshape(conf.shape[:2]).sum(axis=1)
    n = conf.shape[1]
    if n > 1:
        i, j = np.triu_indices(n, 1)
        gap = np.hypot(*(conf[:, i] - conf[:, j]).transpose(2, 0, 1))
        need = platform_radii[i] + platform_radii[j] + margin
        total = total + np.maximum(need - gap, 0.0).sum(axis=1)
    return total


def place_sensors(boundary: np.ndarray, free: BaseGeometry, radii: Sequence[float],
                  platform_radii: Sequence[float], k: int, margin: float = 0.1,
                  seed: int = 0, maxiter: int = 150, popsize: int = 15,
                  init: Optional[np.ndarray] = None) -> Placement:
    """Return the placement of sensors ``radii`` that maximises P_S^k (see module doc)."""
    radii = np.asarray(radii, dtype=float)
    plat = np.asarray(platform_radii, dtype=float)
    n = len(radii)
    minx, miny, maxx, maxy = free.bounds
    bounds = [(minx, maxx), (miny, maxy)] * n
    evals = 0

    def objective(x: np.ndarray) -> np.ndarray:
        nonlocal evals
        conf = np.asarray(x).T.reshape(-1, n, 2)  # scipy passes (dims, population)
        evals += len(conf)
        return -coverage_batch(boundary, conf, radii, k, panels_per_metre=1.0) + \
            PENALTY * violation(conf, free, plat, margin)

    kwargs = {}
    if init is not None:
        kwargs['x0'] = np.asarray(init, dtype=float).ravel()
    result = differential_evolution(
        objective, bounds, seed=seed, maxiter=maxiter, popsize=popsize, tol=1e-6,
        vectorized=True, updating='deferred', polish=False, **kwargs)
    pop = result.population.reshape(-1, n, 2)
    ok = violation(pop, free, plat, margin) == 0.0
    start = pop[np.argmin(np.where(ok, result.population_energies, np.inf))] if ok.any() \
        else result.x.reshape(n, 2)

    def feasible_only(x: np.ndarray) -> float:
        nonlocal evals
        conf = x.reshape(1, n, 2)
        evals += 1
        if violation(conf, free, plat, margin)[0] > 0.0:
            return 1.0
        return -float(coverage_batch(boundary, conf, radii, k, panels_per_metre=2.0)[0])

    polished = minimize(feasible_only, start.ravel(), method='Nelder-Mead',
                        options={'xatol': 1e-4, 'fatol': 1e-7, 'maxfev': 400 * n})
    best = polished.x.reshape(n, 2) if polished.fun <= feasible_only(start.ravel()) else start
    feasible = bool(violation(best[None], free, plat, margin)[0] == 0.0)
    value = track_coverage(boundary, best, radii, k, tol=1e-5)
    return Placement(best, value, evals, feasible)
