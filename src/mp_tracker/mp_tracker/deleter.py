"""The deleter: which tracks cannot be a target any more.

After Stone Soup's time-based deleters (``UpdateTimeDeleter``), with the time a track may go
without support scaled to its evidence. A track is deleted when

1. **it left S**: its predicted position ``exit_margin`` ago and now are both outside S
   (tracks with at least ``min_detections`` detections: fewer give no line worth following);
2. **tentative and idle**: no counted event (l = 0) and no detection for more than
   ``tentative_timeout``;
3. **partial or confirmed without support**: its support is the newest detection of a
   counted event (lone detections, clutter it absorbed now and then, support nothing), and
   it is deleted once that is older than its allowance

       allowance = min(support_base + support_per_detection * n, support_max)

   where n is the number of detections in its counted events; a track whose last detection
   is within ``event_gap`` of now is kept (a new pass may be becoming an event).

Why so: a real target's pass gives n = rate * chord / speed detections, and the gap to its
next pass is distance / speed, so the gap per detection does not depend on the speed: about
distance / (rate * chord). With discs of radius 1-1.5 m at 10 Hz on the paper's 10 m map it
was at most 0.56 s per detection over 46 measured gaps of random targets (up to 43 s long;
the worst after a 14-detection pass clipping a disc). The defaults (10 s + 1 s per
detection, at most 120 s) keep any gap up to 10 s longer than ten times the passes before
it (at 10 Hz, P_d 1: about ten chords' length of travel), and every measured one. Clutter
and fragments (detections that a target's main track did not take) have 5-21 detections in
their events (58 at most, measured), so they die 15-31 s after their last counted detection
however much clutter they absorb (before: until their line left S, up to 130 s). Confirmed
tracks have dozens to hundreds: 120 s without support, longer than a pursuer needs to bring
its target into its own disc, which then supports the track until the capture (in the
default scenario's closed loop no real track went over 11 s without support before it).
The allowance per detection is in seconds, so it depends on the sensors' rate: at another
rate, scale it by 10 Hz / rate.
"""

from dataclasses import dataclass, field
from typing import Sequence

# The inside test of time_in_s, whose answer (None or not) is all left_s asks of it.
from mp_msgs_py.hypothesis import boundary_edges, Edges, inside
from mp_tracker.track import Track


@dataclass(frozen=True)
class Deleter:
    """Decides which tracks to delete (see the module doc for the rules)."""

    boundary: tuple[tuple[float, float], ...]
    """S, convex, counter-clockwise."""
    min_detections: int
    """Detections an event needs to count."""
    event_gap: float
    """s; one sensor's detections further apart are separate events."""
    tentative_timeout: float
    """s; a track without a counted event dies after this long without a detection."""
    exit_margin: float
    """s; a track is deleted this long after its line left S."""
    support_base: float
    """s; what any partial or confirmed track may go without support."""
    support_per_detection: float
    """s; added to the allowance per detection in the track's counted events."""
    support_max: float
    """s; the most any track may go without support."""
    _edges: Edges = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, '_edges', boundary_edges(self.boundary))

    def allowance(self, track: Track) -> float:
        """Return how long (s) a partial or confirmed track may go without support."""
        n = sum(e.detections for e in track.counted_events())
        return min(self.support_base + self.support_per_detection * n, self.support_max)

    def support(self, track: Track) -> float:
        """Return the time of the track's newest detection of a counted event (-inf: none)."""
        return max((e.end for e in track.counted_events()), default=float('-inf'))

    def check_for_deletion(self, track: Track, now: float) -> bool:
        """Return whether ``track`` should be deleted at time ``now``."""
        idle = now - track.last_time
        if not track.counted_events():
            if idle > self.tentative_timeout:
                return True
        elif now - self.support(track) > self.allowance(track) and idle > self.event_gap:
            return True
        return len(track.detections) >= self.min_detections and self.left_s(track, now)

    def left_s(self, track: Track, now: float) -> bool:
        """Return whether the track's line has left S (``exit_margin`` ago and now)."""
        # time_in_s(...) is not None exactly when the position is inside S: its own test on
        # the estimate's position (pc + v (t - t_c), the same float operations).
        pc, v, tc, _, _ = track.fit()
        (px, py), (vx, vy) = pc.tolist(), v.tolist()
        for t in (now - self.exit_margin, now):
            x, y = px + vx * (t - tc), py + vy * (t - tc)
            if inside(self._edges, x, y):
                return False
        return True

    def delete_tracks(self, tracks: Sequence[Track], now: float) -> list[Track]:
        """Return the tracks of ``tracks`` to delete at ``now``, in their order."""
        return [t for t in tracks if self.check_for_deletion(t, now)]
