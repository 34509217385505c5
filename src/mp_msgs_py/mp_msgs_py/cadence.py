"""When a periodic task is due, on a simulation's discrete steps.

The tracker publishes and the planner replans at their rates on sim time; in lockstep (and
in the in-process runner) they must decide on exactly the same steps, so the rule is one
function of the step time, not a timer.
"""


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
        if t < self._count * self.period - self._tolerance:
            return False
        # Skip instants already passed (a late first call), keeping the grid.
        while self._count * self.period <= t + self._tolerance:
            self._count += 1
        return True
