"""The optimal assignment of a cost matrix (scipy's ``linear_sum_assignment``, when needed).

The tracker's association and the planner's pursuit assignment both solve one; most of
theirs have a single detection or a single free pursuer, whose optimum is its row's
minimum. Those are answered here, and scipy.optimize (some 0.1-0.2 s to import, a twentieth
of a whole default run, and of every tracker and planner node's start) is imported only
for a problem that needs it.
"""

import numpy as np


def linear_sum_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(rows, cols)``: scipy.optimize.linear_sum_assignment of ``cost``, the same.

    A finite matrix with one row (or column) is answered with its first minimum: scipy's
    answer too, since its shortest augmenting path, from zero potentials, picks among equal
    reduced costs the column without a row that it scans last, the first one (tested
    against scipy on ties). Anything else, and every error, is scipy's.
    """
    cost = np.asarray(cost)
    if cost.ndim == 2 and 1 in cost.shape and cost.size and cost.dtype.kind in 'fiu' \
            and np.isfinite(cost).all():
        best = np.array([int(np.argmin(cost))])
        first = np.zeros(1, dtype=best.dtype)
        return (first, best) if cost.shape[0] == 1 else (best, first)
    from scipy.optimize import linear_sum_assignment as solve
    return solve(cost)
