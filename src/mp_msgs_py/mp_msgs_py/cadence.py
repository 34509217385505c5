"""When a periodic task is due, on a simulation's discrete steps.

The tracker publishes and the planner replans at their rates on sim time; in lockstep (and
in the in-process runner) they must decide on exactly the same steps, so the rule is one
function of the step time, not a timer.
"""

import math


class Cadence:
    """Due at ``0, period, 2 period, ...`` (the first step at or after each instant)."""

    def __init__(self, period: float, tolerance: float = 1e-9):
        if not period > 0.0:
            raise ValueError(f'period must be > 0, got {period}')
        self.period = period
        self._tolerance = tolerance
        self._count = 0  # instants n * period already served (products, so no drift)

    def due(self, t: float) -> bool:
        """Return whether the task runs at ``t``; if so, schedule the next instant after it."""
        if not math.isfinite(t):  # no instant is after it (inf) or it compares to none (nan)
            raise ValueError(f'the time must be finite, got {t}')
        if t < self._count * self.period - self._tolerance:
            return False
        # Skip instants already passed (a late first call, keeping the grid) in one jump: on
        # a wall clock the first call comes some 1.7e9 s after instant 0. The count is the
        # least n >= the count with n * period > t + tolerance (products, as it is compared).
        limit = t + self._tolerance
        n = max(self._count, math.floor(limit / self.period))
        while n > self._count and (n - 1) * self.period > limit:
            n -= 1
        while n * self.period <= limit:
            n += 1
        self._count = n
        return True
