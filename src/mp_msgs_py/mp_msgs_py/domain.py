"""Plain domain types shared by the cores and the codecs (no ROS here).

Times are seconds of simulation time (float), positions metres in the ``map`` frame,
angles radians, counter-clockwise from the x axis.
"""

from dataclasses import dataclass
import math
from typing import TypeVar

A = TypeVar('A')


def wrap_angle(theta: A) -> A:
    """Return ``theta`` (a float or a numpy array) wrapped into [-pi, pi)."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


class ConstantVelocity:
    """A point moving on a straight line at constant velocity: at ``(x, y)`` at ``stamp``.

    The one definition of that motion (a target's truth, a track's estimate, an evader's
    line): the classes that mix it in hold ``stamp``, ``x``, ``y``, ``vx`` and ``vy``.
    """

    __slots__ = ()
    stamp: float
    x: float
    y: float
    vx: float
    vy: float

    def at(self, t: float) -> tuple[float, float]:
        """Return the position at time ``t`` (on the line, before or after ``stamp``)."""
        return self.x + self.vx * (t - self.stamp), self.y + self.vy * (t - self.stamp)

    @property
    def speed(self) -> float:
        """Return the speed in m/s."""
        return math.hypot(self.vx, self.vy)

    @property
    def heading(self) -> float:
        """Return the direction of motion in radians."""
        return math.atan2(self.vy, self.vx)


@dataclass(frozen=True)
class UnicycleState:
    """Pose and body velocity of a unicycle robot."""

    x: float
    y: float
    theta: float
    v: float = 0.0
    w: float = 0.0


@dataclass(frozen=True)
class Detection:
    """One position measurement of something inside a sensor's disc.

    ``covariance`` is the 2x2 position covariance, row-major ``(xx, xy, yx, yy)``.
    """

    stamp: float
    sensor: int
    x: float
    y: float
    covariance: tuple[float, float, float, float]


@dataclass(frozen=True)
class TargetState(ConstantVelocity):
    """Ground-truth state of a target (evader) at ``stamp``."""

    target_id: int
    stamp: float
    x: float
    y: float
    vx: float
    vy: float


@dataclass(frozen=True)
class Capture:
    """Target ``target_id`` was captured by pursuer ``pursuer`` at ``stamp``."""

    stamp: float
    target_id: int
    pursuer: int
    x: float
    y: float


@dataclass(frozen=True)
class Collision:
    """Pursuer ``pursuer``'s platform touched ``other`` (``'obstacle_<j>'``, ...) at ``stamp``."""

    stamp: float
    pursuer: int
    other: str
    x: float
    y: float


@dataclass(frozen=True)
class TrackEstimate(ConstantVelocity):
    """A track's straight-line estimate: position at ``stamp``, velocity, covariances.

    ``position_cov`` and ``velocity_cov`` are 2x2 row-major in the map frame.
    """

    track_id: int
    stamp: float
    x: float
    y: float
    vx: float
    vy: float
    position_cov: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    velocity_cov: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
