"""The pursuit stage: one pursuer's plan, target and the tracks in, its command out.

ROS-free. Its inputs are what arrived since the last step (its odometry, the other robots'
poses, confirmed track estimates, a new plan or target); they are applied in one fixed order
and the controller (:class:`mp_pursuit.pursuer.Pursuer`) is asked for the command at ``t``.
"""

from dataclasses import dataclass, field
from typing import Optional

from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.scenario import Scenario
from mp_pursuit.pursuer import Command, Pursuer, PursuitConfig


@dataclass
class PursuitInputs:
    """What arrived since the last step."""

    odom: Optional[tuple[float, UnicycleState]] = None
    """This pursuer's latest ``(stamp, state)``."""
    others: dict[int, UnicycleState] = field(default_factory=dict)
    """The other pursuers' latest poses."""
    tracks: list[TrackEstimate] = field(default_factory=list)
    """Confirmed track estimates, in order of arrival."""
    plan: Optional[tuple[float, list[tuple[float, float]]]] = None
    """A new plan ``(stamp, waypoints)``."""
    target: Optional[int] = None
    """A new target track (:data:`mp_msgs_py.names.NO_TARGET`: none)."""


class PursuitStage:
    """The controller of pursuer ``index`` of a scenario."""

    def __init__(self, scenario: Scenario, index: int, config: PursuitConfig = PursuitConfig()):
        if not 0 <= index < len(scenario.pursuers):
            raise ValueError(f'{scenario.source}: has no pursuer {index}')
        self.index = index
        self.spec = scenario.pursuers[index]
        self._radius = {j: p.platform_radius for j, p in enumerate(scenario.pursuers)}
        self.pursuer = Pursuer(self.spec, scenario.boundary, scenario.obstacles, config,
                               config.period(scenario.step))
        self.odom: Optional[tuple[float, UnicycleState]] = None

    @property
    def config(self) -> PursuitConfig:
        """The controller's parameters."""
        return self.pursuer.config

    @config.setter
    def config(self, config: PursuitConfig) -> None:
        self.pursuer.config = config

    def take(self, inputs: PursuitInputs) -> None:
        """Apply what arrived, in a fixed order (odometry, others, tracks, plan, target)."""
        if inputs.odom is not None:
            self.odom = inputs.odom
        for j, s in sorted(inputs.others.items()):
            self.pursuer.set_other(j, s.x, s.y, self._radius[j])
        for track in inputs.tracks:
            self.pursuer.set_track(track)
        if inputs.plan is not None:
            self.pursuer.set_plan(*inputs.plan)
        if inputs.target is not None:
            self.pursuer.target = inputs.target

    def step(self, t: float, inputs: Optional[PursuitInputs] = None) -> Optional[Command]:
        """Apply ``inputs``; return the command at ``t`` (None before any odometry)."""
        if inputs is not None:
            self.take(inputs)
        if self.odom is None:
            return None
        stamp, s = self.odom
        return self.pursuer.command(t, stamp, s)
