"""The initiator: a detection no track took starts a tentative track of its own.

After Stone Soup's ``SimpleMeasurementInitiator``: one detection is a whole track, whose
line has the speed limit's prior on its velocity, so its prediction already gates the
next detections consistently (track-before-detect needs no separate confirmation logic
here: the events do that). Ids are given in order and never reused.
"""

from typing import Iterable

from mp_msgs_py.domain import Detection
from mp_tracker.track import Track, TrackModel


class Initiator:
    """Starts one track per unassigned detection, with increasing ids."""

    def __init__(self, model: TrackModel, first_id: int = 0):
        self.model = model
        self.next_id = first_id

    def initiate(self, detections: Iterable[Detection]) -> list[Track]:
        """Return a new tentative track for each detection, in order."""
        out = []
        for d in detections:
            track = Track(self.next_id, self.model)
            track.add(d)
            out.append(track)
            self.next_id += 1
        return out
