"""Detection events: the one rule the tracker, its tests and the run report count by.

An event is one pass of a target through one sensor's disc: a run of that sensor's
detections in which no two consecutive ones (in time) are further apart than
``event_gap``. It counts towards a track's l only with at least ``min_detections``
detections (a pass gives dozens; clutter rarely lines up that often). The runs are found
from the sorted times, so out-of-order input counts the same as ordered input.
"""

from typing import NamedTuple, Sequence

import numpy as np


class Event(NamedTuple):
    """One sensor's run of detections: first and last time, and how many."""

    sensor: int
    start: float
    end: float
    detections: int


def events(sensors: Sequence[int], stamps: Sequence[float], event_gap: float) -> list[Event]:
    """Return every run of one sensor's detections (counted or not), by start time.

    ``sensors[i]`` and ``stamps[i]`` are detection i's sensor and time; the order of the
    detections does not matter.
    """
    s = np.asarray(sensors, dtype=np.int64).reshape(-1)
    t = np.asarray(stamps, dtype=float).reshape(-1)
    if len(s) != len(t):
        raise ValueError(f'{len(s)} sensors for {len(t)} stamps')
    if not len(t):
        return []
    order = np.lexsort((t, s))
    s, t = s[order], t[order]
    # A run breaks where the sensor changes or the time jumps by more than the gap.
    breaks = np.flatnonzero((np.diff(s) != 0) | (np.diff(t) > event_gap)) + 1
    first = np.r_[0, breaks]
    last = np.r_[breaks - 1, len(t) - 1]
    out = [Event(int(s[a]), float(t[a]), float(t[b]), int(b - a + 1))
           for a, b in zip(first, last)]
    return sorted(out, key=lambda e: (e.start, e.sensor))


def counted(found: Sequence[Event], min_detections: int) -> list[Event]:
    """Return the events of ``found`` that count: those with ``min_detections`` or more."""
    return [e for e in found if e.detections >= min_detections]


def counted_events(sensors: Sequence[int], stamps: Sequence[float], event_gap: float,
                   min_detections: int) -> list[Event]:
    """Return the events that count, by start time (see the module's rule)."""
    return counted(events(sensors, stamps, event_gap), min_detections)


def count_events(sensors: Sequence[int], stamps: Sequence[float], event_gap: float,
                 min_detections: int) -> int:
    """Return l, the number of events that count (see the module's rule)."""
    return len(counted_events(sensors, stamps, event_gap, min_detections))
