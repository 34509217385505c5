"""What a stage accepts from a topic: checks of decoded messages, and a count of refusals.

Every stage's ``ports.take`` decodes a message (:mod:`mp_msgs_py.conversions`), checks it
here and, when a check fails (:class:`MessageError`, or the ``ValueError`` of a malformed
id such as a ``child_frame_id`` that is not ``track_<i>``), drops it and counts it in its
:class:`Refusals`; the node logs a throttled warning with the count
(:func:`mp_msgs_py.ports.connect`). Nothing a publisher sends can then crash a stage: the
values a stage computes with are finite, the ids well formed, the covariances positive.
ROS-free.
"""

from collections import Counter
from dataclasses import dataclass, field
import math
from typing import Iterable, Optional, Sequence

from mp_msgs_py.domain import Capture, Detection, TrackEstimate, UnicycleState

MAX_COORDINATE = 1e6
"""Largest |x| or |y| (m) accepted anywhere: far beyond any scenario (its bound is 1e4)."""
MAX_SPEED = 1e3
"""Largest speed (m/s) of a track or a robot accepted."""
MAX_VARIANCE = 1e12
"""Largest variance (m^2, m^2/s^2) accepted in a covariance."""
MAX_WAYPOINTS = 10_000
"""Longest path accepted."""


class MessageError(ValueError):
    """A decoded message that a stage must not use; the text says why."""


@dataclass
class Refusals:
    """Messages a stage's ports refused: how many, why, and the last reason."""

    count: int = 0
    by_topic: Counter = field(default_factory=Counter)
    last: str = ''
    logged: int = 0
    """The count when :meth:`news` was last called."""

    def add(self, topic: str, reason: object) -> None:
        """Count one refused message of ``topic``."""
        self.count += 1
        self.by_topic[topic] += 1
        self.last = f'{topic}: {reason}'

    def news(self) -> Optional[str]:
        """Return a line about the refusals since the last call (None: there were none)."""
        if self.count == self.logged:
            return None
        self.logged = self.count
        return f'refused {self.last} ({self.count} refused so far)'


def finite(what: str, *values: float) -> None:
    """Raise :class:`MessageError` unless every value is a finite number."""
    for v in values:
        if not math.isfinite(v):
            raise MessageError(f'{what}: non-finite value {v}')


def position(what: str, x: float, y: float) -> None:
    """Raise unless ``(x, y)`` is finite and within :data:`MAX_COORDINATE`."""
    finite(what, x, y)
    if abs(x) > MAX_COORDINATE or abs(y) > MAX_COORDINATE:
        raise MessageError(f'{what}: position ({x:g}, {y:g}) out of range')


def stamp(what: str, t: float) -> None:
    """Raise unless ``t`` is a time >= 0."""
    finite(what, t)
    if t < 0.0:
        raise MessageError(f'{what}: negative stamp {t:g}')


def covariance(what: str, cov: Sequence[float], allow_zero: bool = False) -> None:
    """Raise unless the 2x2 row-major ``cov`` is finite, symmetric and positive definite.

    With ``allow_zero`` an all-zero matrix passes too (a measurement that carries no
    covariance, such as the sim's with ``noise_sigma`` 0: the tracker then uses its sigma).
    """
    xx, xy, yx, yy = cov
    finite(what, xx, xy, yx, yy)
    if allow_zero and xx == xy == yx == yy == 0.0:
        return
    if abs(xy - yx) > 1e-9 * max(abs(xx), abs(yy), 1e-300):
        raise MessageError(f'{what}: covariance not symmetric ({xy:g} vs {yx:g})')
    if not (0.0 < xx <= MAX_VARIANCE and 0.0 < yy <= MAX_VARIANCE and xx * yy - xy * xy > 0):
        raise MessageError(f'{what}: covariance not positive definite '
                             f'[[{xx:g}, {xy:g}], [{yx:g}, {yy:g}]]')


def semidefinite(what: str, cov: Sequence[float]) -> None:
    """Raise unless ``cov`` is finite, symmetric within rounding and positive semidefinite."""
    xx, xy, yx, yy = cov
    finite(what, xx, xy, yx, yy)
    scale = max(abs(xx), abs(yy), 1e-300)
    if abs(xy - yx) > 1e-9 * scale or not (0.0 <= xx <= MAX_VARIANCE and
                                             0.0 <= yy <= MAX_VARIANCE) \
            or xx * yy - xy * xy < -1e-9 * scale * scale:
        raise MessageError(f'{what}: covariance not positive semidefinite '
                             f'[[{xx:g}, {xy:g}], [{yx:g}, {yy:g}]]')


def detection(det: Detection) -> Detection:
    """Return ``det`` if it can be used (finite, positive or absent covariance)."""
    stamp('detection', det.stamp)
    position('detection', det.x, det.y)
    covariance('detection', det.covariance, allow_zero=True)
    return det


def track(est: TrackEstimate) -> TrackEstimate:
    """Return ``est`` if it can be used (finite, in range, semidefinite covariances)."""
    what = f'track_{est.track_id}'
    stamp(what, est.stamp)
    position(what, est.x, est.y)
    finite(what, est.vx, est.vy)
    if math.hypot(est.vx, est.vy) > MAX_SPEED:
        raise MessageError(f'{what}: speed {math.hypot(est.vx, est.vy):g} m/s out of range')
    semidefinite(f'{what} position', est.position_cov)
    semidefinite(f'{what} velocity', est.velocity_cov)
    return est


def odometry(t: float, state: UnicycleState) -> tuple[float, UnicycleState]:
    """Return ``(t, state)`` of a robot's odometry if it can be used."""
    stamp('odometry', t)
    position('odometry', state.x, state.y)
    finite('odometry', state.theta, state.v, state.w)
    if abs(state.v) > MAX_SPEED:
        raise MessageError(f'odometry: speed {state.v:g} m/s out of range')
    return t, state


def poses(t: float, values: list[tuple[float, float, float]], n: int
          ) -> tuple[float, list[tuple[float, float, float]]]:
    """Return ``(t, values)`` of a team of ``n``'s poses ``(x, y, theta)`` if usable."""
    stamp('poses', t)
    for i, (x, y, theta) in enumerate(values):
        position(f'pose {i}', x, y)
        finite(f'pose {i}', theta)
    if len(values) != n:
        raise MessageError(f'poses: {len(values)} entries for a team of {n} pursuers')
    return t, values


def capture(cap: Capture) -> Capture:
    """Return ``cap`` if it can be used."""
    stamp('capture', cap.stamp)
    position('capture', cap.x, cap.y)
    return cap


def path(t: float, waypoints: list[tuple[float, float]]) -> tuple[float, list]:
    """Return ``(t, waypoints)`` of a plan if it can be used."""
    stamp('path', t)
    if len(waypoints) > MAX_WAYPOINTS:
        raise MessageError(f'path: {len(waypoints)} waypoints (at most {MAX_WAYPOINTS})')
    for x, y in waypoints:
        position('path', x, y)
    return t, waypoints


def events(counts: dict[int, int], data: Iterable[int]) -> dict[int, int]:
    """Return track event counts ``counts`` (decoded from ``data``) if they can be used."""
    data = list(data)
    if len(data) % 2:
        raise MessageError(f'track events: {len(data)} values, not rows of (id, events)')
    if any(tid < 0 or n < 0 for tid, n in counts.items()):
        raise MessageError('track events: a negative id or count')
    if len(counts) != len(data) // 2:
        raise MessageError('track events: a track id listed twice')
    return counts


def target_id(value: int) -> int:
    """Return a pursuer's target id (a track id, or -1 for none) if it can be used."""
    if value < -1:
        raise MessageError(f'target: {value} is neither a track id nor -1')
    return value


class Latest:
    """The newest stamp taken per source: an older message (late or reordered) is stale.

    A state (a pose, a track estimate, a plan) must never be rolled back by a message that
    overtook nothing but arrived late: a stage keeps the newest it has. Equal stamps are a
    repeat (harmless for a state) unless ``strict`` (a plan re-sent would restart it). A
    source silent for ``horizon`` seconds (a track that ended) is forgotten, so that a long
    run keeps only its live ones; a state that old is of no use to any stage anyway (their
    timeouts are at most 600 s).
    """

    def __init__(self, horizon: float = 600.0) -> None:
        self._stamps: dict = {}
        self._horizon = horizon
        self._newest = -math.inf
        self._prune_at = 64

    def check(self, key: object, what: str, t: float, strict: bool = False) -> None:
        """Raise :class:`MessageError` if ``t`` is older than the newest taken for ``key``."""
        stamps = self._stamps
        last = stamps.get(key)
        if last is not None and (t < last or strict and t == last):
            raise MessageError(f'{what} stamped {t:.3f} s, not newer than the latest taken '
                               f'({last:.3f} s): late or reordered')
        stamps[key] = t
        if t > self._newest:  # max(self._newest, t), without the call (every message)
            self._newest = t
        if len(stamps) > self._prune_at:  # amortised: the size doubles in between
            old = self._newest - self._horizon
            self._stamps = {k: s for k, s in self._stamps.items() if s >= old}
            self._prune_at = max(64, 2 * len(self._stamps))

    def __len__(self) -> int:
        """Return the number of sources remembered."""
        return len(self._stamps)
