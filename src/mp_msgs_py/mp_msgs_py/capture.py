"""Which track a capture caught: the one predicted nearest where it happened.

A pursuer that catches a target reports where and when (:class:`mp_msgs_py.domain.Capture`).
The tracker ends that target's track, and the planner frees whichever pursuer chased it when
the catcher was after something else: both need the track it was and must agree, so the
rule is here once.
"""

import math
from typing import Mapping, Optional

CAPTURE_GATE = 1.0
"""Distance (m) within which a capture is matched to the track predicted nearest there (a
track's error is centimetres; targets are metres apart)."""


def caught_track(positions: Mapping[int, tuple[float, float]], x: float, y: float,
                 gate: float = CAPTURE_GATE) -> Optional[int]:
    """Return the track whose position is nearest ``(x, y)`` within ``gate``, else None.

    ``positions``: each candidate track's predicted position at the capture's time, by id;
    of two at the same distance the lower id.
    """
    best = min(((math.hypot(px - x, py - y), tid) for tid, (px, py) in positions.items()),
               default=None)
    return best[1] if best is not None and best[0] <= gate else None
