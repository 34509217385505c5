"""The optimal assignment of a cost matrix (scipy's ``linear_sum_assignment``, when needed).

The tracker's association and the planner's pursuit assignment both solve one; most of
theirs have a single detection or a single free pursuer, whose optimum is its row's
minimum. Those are answered here, and scipy.optimize (some 0.1-0.2 s to import, a twentieth
of a whole default run, and of every tracker and planner node's start) is imported only
for a problem that needs it.
"""

import math

import numpy as np


def linear_sum_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(rows, cols)``: scipy.optimize.linear_sum_assignment of ``cost``, the same.

    A float matrix (at most double precision: what scipy computes in) with one row (or
    column) whose least entry is finite is answered with its first minimum: scipy's answer
    too, since its shortest augmenting path, from zero potentials, picks among equal reduced
    costs the column without a row that it scans last, the first one (tested against scipy
    on ties). The least entry is NaN if any is (numpy's argmin), -inf if any is, +inf only if
    all are: every other matrix (integers too, which scipy rounds to doubles), and every
    error (invalid entries, an infeasible problem), is scipy's.
    """
    cost = np.asarray(cost)
    if cost.ndim == 2 and cost.dtype.kind == 'f' and cost.dtype.itemsize <= 8:
        rows, cols = cost.shape
        if (rows == 1 and cols) or (cols == 1 and rows):
            k = int(cost.argmin())
            if math.isfinite(cost.flat[k]):
                best, first = np.array([k]), np.zeros(1, dtype=np.intp)
                return (first, best) if rows == 1 else (best, first)
    from scipy.optimize import linear_sum_assignment as solve
    return solve(cost)
