"""Sensor placement: the pursuers' positions that maximise P_S^k before a run starts.

The objective is multi-modal (notes, section 4): left alone it piles sensors into corners and
on top of each other, and which sensors share which corner is a combinatorial choice with
many local optima. The placement is kept physical: every platform inside the free space (its
centre in C_free) and the platforms apart (centre distance at least their two radii plus
``margin``, a distance >= 0).

The search, all of it seeded by ``seed``:

1. Starts: ``starts`` random feasible configurations (and ``init`` when given), each
   polished by SLSQP on the coarse rule (1 panel per metre with the circles' crossings:
   error <= 5e-4, see mp_planner.coverage), the constraints as constraints (an optimum
   presses platforms against each other and against the free space's boundary: SLSQP
   slides along them); the gradient by forward differences, in one batched evaluation.
2. Basin hopping from the best: ``hops`` times, one of: two sensors swapped (their radii
   differ), one sensor stacked against another, a cluster (sensors linked by overlapping
   discs) moved rigidly, perhaps mirrored, to a random spot or near a vertex of S, one or
   two sensors moved to random feasible spots; polished, kept when better.
3. Sweep: every cluster moved rigidly to every other vertex of S (the best of four mirror
   images and four distances from it), and every two sensors of different radii swapped,
   each polished; repeated while it improves (three times at most).
4. Finish: the ``finals`` best distinct configurations seen are polished on the fine rule
   (4 panels per metre: error <= 1e-4); the best is returned with its P_S^k in the
   tolerance mode (1e-6).

On the empty 10 m x 10 m map with the paper's radii, k = 2: ten seeds end at 0.38841-0.38842
with margin 0.1 m (differential evolution, used before, gave 0.348-0.386 over five), five at
0.39090-0.39094 with none and three at 0.37901-0.37902 with 0.4 m; k = 1: 0.77891-0.77892,
which a Nelder-Mead polish on the tolerance mode raises by less than 2e-5. Each takes
15-50 s on two shared cores (benchmarks/bench_planner.py, section 8).
"""

from dataclasses import dataclass
from typing import Optional, Sequence
import warnings

import numpy as np
from scipy.optimize import minimize
import shapely
from shapely.geometry.base import BaseGeometry

from mp_planner.coverage import ccw_boundary, coverage_batch, track_coverage

COARSE_PANELS = 1.0
"""Panels per metre of the search's rule (error <= 5e-4)."""

FINE_PANELS = 4.0
"""Panels per metre of the final polish's rule (error <= 1e-4)."""

SLACK = 2e-3
"""Metres the polish keeps inside the constraints: positions rounded to 1 mm stay feasible."""


@dataclass(frozen=True)
class Placement:
    """Sensor centres found, their P_S^k, and how the search went."""

    centres: np.ndarray
    value: float
    evaluations: int
    feasible: bool


def _check_margin(margin: float) -> float:
    margin = float(margin)
    if not np.isfinite(margin) or margin < 0.0:
        raise ValueError(f'margin must be a finite distance >= 0 (m), got {margin}')
    return margin


def violation(centres: np.ndarray, free: BaseGeometry, platform_radii: np.ndarray,
              margin: float) -> np.ndarray:
    """Return, per configuration (C, n, 2), metres by which the constraints are broken."""
    margin = _check_margin(margin)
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


class _Problem:
    """The objective and constraints of one placement, with an evaluation count."""

    def __init__(self, boundary, free, radii, plat, k, margin):
        self.boundary, self.free, self.radii, self.plat = boundary, free, radii, plat
        self.k, self.margin, self.n = k, margin, len(radii)
        self.pairs = np.triu_indices(self.n, 1)
        self.need = plat[self.pairs[0]] + plat[self.pairs[1]] + margin + SLACK
        self.edge = free.boundary
        self.vertices = ccw_boundary(boundary)
        self.middle = self.vertices.mean(axis=0)
        self.panels = COARSE_PANELS
        self.evaluations = 0
        self._last = None

    def values(self, confs: np.ndarray) -> np.ndarray:
        """P_S^k of configurations (C, n, 2) on the current rule."""
        self.evaluations += len(confs)
        return coverage_batch(self.boundary, confs, self.radii, self.k,
                              panels_per_metre=self.panels)

    def objective(self, x: np.ndarray) -> float:
        """-P_S^k of one configuration (flat) on the current rule (the last one kept)."""
        x = np.asarray(x, dtype=float)
        if self._last is None or not np.array_equal(self._last[0], x):
            self._last = (x.copy(), -float(self.values(x.reshape(1, self.n, 2))[0]))
        return self._last[1]

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """Its gradient by forward differences, in one batched evaluation."""
        x = np.asarray(x, dtype=float)
        step = 1e-5
        shifted = -self.values((x[None] + step * np.eye(len(x))).reshape(-1, self.n, 2))
        return (shifted - self.objective(x)) / step

    def constraints(self, x: np.ndarray) -> np.ndarray:
        """Return the constraints (>= 0 when met): separations, then depths in C_free."""
        conf = x.reshape(self.n, 2)
        i, j = self.pairs
        gap = np.hypot(*(conf[i] - conf[j]).T) - self.need
        depth = shapely.distance(self.edge, shapely.points(conf))
        depth = np.where(shapely.contains_xy(self.free, conf[:, 0], conf[:, 1]), depth, -depth)
        return np.concatenate([gap, depth - SLACK])

    def feasible(self, conf: np.ndarray) -> bool:
        return bool(violation(conf.reshape(1, self.n, 2), self.free, self.plat,
                              self.margin)[0] == 0.0)

    def polish(self, conf: np.ndarray, maxiter: int) -> tuple[np.ndarray, float]:
        """Return the better feasible of ``conf`` and its SLSQP polish, with -P_S^k."""
        start = np.asarray(conf, dtype=float).ravel()
        best, best_value = conf, (self.objective(start) if self.feasible(conf) else np.inf)
        result = minimize(self.objective, start, jac=self.gradient, method='SLSQP',
                          constraints=[{'type': 'ineq', 'fun': self.constraints}],
                          options={'maxiter': maxiter, 'ftol': 1e-9})
        x = result.x.reshape(self.n, 2)
        if self.feasible(x) and self.objective(result.x) < best_value:
            best, best_value = x, self.objective(result.x)
        return best, best_value

    def clusters(self, conf: np.ndarray) -> list[np.ndarray]:
        """Return the clusters: sensors linked by discs that overlap."""
        near = np.hypot(*(conf[:, None] - conf[None]).transpose(2, 0, 1)) < \
            self.radii[:, None] + self.radii[None]
        label = np.arange(self.n)
        for _ in range(self.n):
            label = np.min(np.where(near, label[None, :], self.n), axis=1)
        return [np.flatnonzero(label == v) for v in np.unique(label)]

    def corner_moves(self, conf: np.ndarray) -> list[np.ndarray]:
        """Return, per cluster and vertex of S, ``conf`` with the cluster moved there.

        Each cluster moved rigidly to each vertex but its nearest (pulled towards the
        middle of S by 5 to 40 %, in its four mirror images): of those feasible the best on
        the current rule, one per cluster and vertex.
        """
        out = []
        for group in self.clusters(conf):
            centre = conf[group].mean(axis=0)
            shape = conf[group] - centre
            home = np.argmin(np.hypot(*(self.vertices - centre).T))
            for vi, v in enumerate(self.vertices):
                if vi == home:
                    continue
                trials = []
                for t in (0.05, 0.1, 0.2, 0.4):
                    for flip in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                        trial = conf.copy()
                        trial[group] = v + (self.middle - v) * t + shape * np.array(flip)
                        trials.append(trial)
                trials = np.array(trials)
                trials = trials[violation(trials, self.free, self.plat, self.margin) == 0.0]
                if len(trials):
                    out.append(trials[np.argmax(self.values(trials))])
        return out

    def swaps(self, conf: np.ndarray) -> list[np.ndarray]:
        """Return ``conf`` with each pair of sensors of different radii swapped."""
        out = []
        for i, j in zip(*self.pairs):
            if self.radii[i] != self.radii[j]:
                trial = conf.copy()
                trial[[i, j]] = conf[[j, i]]
                out.append(trial)
        return out

    def move_cluster(self, rng: np.random.Generator, conf: np.ndarray) -> Optional[np.ndarray]:
        """Return ``conf`` with one cluster moved rigidly (perhaps mirrored), or None.

        To a random spot, half of the time near a random vertex of S (where good clusters
        sit).
        """
        groups = self.clusters(conf)
        group = groups[int(rng.integers(len(groups)))]
        minx, miny, maxx, maxy = self.free.bounds
        shape = conf[group] - conf[group].mean(axis=0)
        corner = rng.random() < 0.5
        for _ in range(100):
            if corner:
                v = self.vertices[int(rng.integers(len(self.vertices)))]
                target = v + (self.middle - v) * rng.uniform(0.0, 0.4)
            else:
                target = rng.uniform([minx, miny], [maxx, maxy])
            trial = conf.copy()
            trial[group] = target + shape * rng.choice([-1.0, 1.0], size=2)
            if self.feasible(trial):
                return trial
        return None

    def stack(self, rng: np.random.Generator, conf: np.ndarray) -> Optional[np.ndarray]:
        """Return ``conf`` with one sensor against another (at their separation), or None."""
        i, j = (int(v) for v in rng.choice(self.n, size=2, replace=False))
        angle = rng.uniform(0.0, 2.0 * np.pi)
        trial = conf.copy()
        trial[i] = conf[j] + (self.plat[i] + self.plat[j] + self.margin + 1e-3) * np.array(
            [np.cos(angle), np.sin(angle)])
        return trial if self.feasible(trial) else None

    def random_feasible(self, rng: np.random.Generator, conf: np.ndarray,
                        move: Sequence[int], tries: int = 200) -> Optional[np.ndarray]:
        """Return ``conf`` with sensors ``move`` put at random feasible spots, or None."""
        minx, miny, maxx, maxy = self.free.bounds
        out = conf.copy()
        fixed = [j for j in range(self.n) if j not in move]
        for i in move:
            for _ in range(tries):
                p = rng.uniform([minx, miny], [maxx, maxy])
                gap = np.hypot(*(out[fixed] - p).T)
                if shapely.contains_xy(self.free, p[0], p[1]) and np.all(
                        gap >= self.plat[fixed] + self.plat[i] + self.margin):
                    out[i] = p
                    fixed.append(i)
                    break
            else:
                return None
        return out

    def hop(self, rng: np.random.Generator, conf: np.ndarray) -> Optional[np.ndarray]:
        """Return a random neighbour of ``conf`` in another basin (module doc), or None."""
        r = rng.random()
        if self.n > 1 and r < 0.2:
            i, j = rng.choice(self.n, size=2, replace=False)
            trial = conf.copy()
            trial[[i, j]] = conf[[j, i]]
            return trial
        if self.n > 1 and r < 0.4:
            return self.stack(rng, conf)
        if self.n > 1 and r < 0.7:
            return self.move_cluster(rng, conf)
        move = rng.choice(self.n, size=int(rng.integers(1, min(self.n, 2) + 1)), replace=False)
        return self.random_feasible(rng, conf, [int(i) for i in move])


def place_sensors(boundary: np.ndarray, free: BaseGeometry, radii: Sequence[float],
                  platform_radii: Sequence[float], k: int, margin: float = 0.1,
                  seed: int = 0, init: Optional[np.ndarray] = None, starts: int = 8,
                  hops: int = 30, polish_iter: int = 40, finals: int = 4,
                  maxiter: Optional[int] = None, popsize: Optional[int] = None) -> Placement:
    """Return the placement of sensors ``radii`` that maximises P_S^k (see module doc).

    ``maxiter`` and ``popsize`` (the differential evolution's, which this search no longer
    uses) are accepted and ignored, with a DeprecationWarning.
    """
    if maxiter is not None or popsize is not None:
        warnings.warn('place_sensors: maxiter and popsize are ignored (no differential '
                      'evolution any more; see starts and hops)', DeprecationWarning,
                      stacklevel=2)
    margin = _check_margin(margin)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    plat = np.asarray(platform_radii, dtype=float).reshape(-1)
    n = len(radii)
    if len(plat) != n:
        raise ValueError(f'{n} sensor radii but {len(plat)} platform radii')
    if not n or np.any(~np.isfinite(radii)) or np.any(radii <= 0.0):
        raise ValueError('sensor radii must be positive')
    if np.any(~np.isfinite(plat)) or np.any(plat < 0.0):
        raise ValueError('platform radii must be >= 0')
    if not 1 <= k <= n:
        raise ValueError(f'k must be in 1..{n}, got {k}')
    problem = _Problem(boundary, free, radii, plat, k, margin)
    rng = np.random.default_rng(seed)
    candidates = [] if init is None else [np.asarray(init, dtype=float).reshape(n, 2)]
    for _ in range(starts):
        conf = problem.random_feasible(rng, np.zeros((n, 2)), list(range(n)))
        if conf is not None:
            candidates.append(conf)
    if not candidates:
        raise ValueError('no feasible placement found: is the free space large enough for '
                         'the platforms and the margin?')
    found = []  # (-P on the coarse rule, configuration) of every polished configuration
    for conf in candidates:
        x, value = problem.polish(conf, polish_iter)
        if np.isfinite(value):
            found.append((value, x))
    if not found:  # nothing feasible: report the least infeasible start
        best = min(candidates, key=lambda c: violation(c[None], free, plat, margin)[0])
        return Placement(best, track_coverage(boundary, best, radii, k, tol=1e-6),
                         problem.evaluations, False)
    best_value, best = min(found, key=lambda t: t[0])
    for _ in range(hops):
        trial = problem.hop(rng, best)
        if trial is None:
            continue
        x, value = problem.polish(trial, polish_iter)
        found.append((value, x))
        if value < best_value - 1e-9:
            best, best_value = x, value
    for _ in range(3):
        improved = False
        for trial in problem.corner_moves(best) + problem.swaps(best):
            x, value = problem.polish(trial, polish_iter)
            found.append((value, x))
            if value < best_value - 1e-9:
                best, best_value, improved = x, value, True
        if not improved:
            break
    # Finish on the fine rule: the best few distinct configurations seen.
    problem.panels, problem._last = FINE_PANELS, None
    found.sort(key=lambda t: t[0])
    done, best, best_value = [], None, np.inf
    for _, x in found:
        if len(done) >= finals:
            break
        if any(np.abs(x - y).max() < 1e-3 for y in done):
            continue
        done.append(x)
        y, value = problem.polish(x, polish_iter)
        if value < best_value:
            best, best_value = y, value
    value = track_coverage(boundary, best, radii, k, tol=1e-6)
    return Placement(np.asarray(best), value, problem.evaluations, problem.feasible(best))
