"""Global nearest neighbour association of one sensor's detections at one instant.

After Stone Soup's ``GNNWith2DAssignment``: every (track, detection) hypothesis the
hypothesiser lets through is a cost, and an optimal assignment
(:mod:`mp_msgs_py.optimal_assignment`: scipy's Hungarian solver for more than one detection
and track) gives each detection at most one track and each track at most one detection, at
the least total cost. Calling it once per sampling instant *and sensor* lets a track take
one detection from each of two overlapping discs that see its target at once; a track that
already holds that sensor's detection of that instant (late, re-sent input) takes none.
"""

from typing import Sequence

import numpy as np

from mp_msgs_py.domain import Detection
from mp_msgs_py.optimal_assignment import linear_sum_assignment
from mp_tracker.hypothesiser import Hypothesiser
from mp_tracker.track import Track

_NONE = 1e9
"""Cost of a pair outside the gates (the solver needs finite costs); never assigned."""


class GnnAssociator:
    """Assigns the detections of one instant and sensor to tracks."""

    def __init__(self, hypothesiser: Hypothesiser):
        self.hypothesiser = hypothesiser

    def associate(self, tracks: Sequence[Track], detections: Sequence[Detection],
                  t: float) -> dict[int, Track]:
        """Return {detection index: track} for the detections of one sensor at instant ``t``.

        Detections left out have no track (the initiator's).
        """
        if not tracks or not detections:
            return {}
        sensors = {d.sensor for d in detections}
        if len(sensors) != 1:
            raise ValueError(f'one sensor per association, got {sorted(sensors)}')
        sensor = sensors.pop()
        cost = np.full((len(detections), len(tracks)), _NONE)
        hypotheses = 0
        for j, track in enumerate(tracks):
            if track.holds(sensor, t):
                continue
            for h in self.hypothesiser.hypothesise(track, detections, t):
                cost[h.detection, j] = h.cost
                hypotheses += 1
        if not hypotheses:
            return {}  # every pair outside the gates: the assignment would keep none
        rows, cols = linear_sum_assignment(cost)
        return {int(i): tracks[j] for i, j in zip(rows, cols) if cost[i, j] < _NONE}
