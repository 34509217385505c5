"""The mission benchmark's strategies: how the same scenarios are played (or bounded).

A simulated strategy is a set of stage parameters (the planner's ``strategy``, the
pursuit's ``law`` and ``blocked_goal``, the sim's ``captures``) and where the sensors stand;
the paper's method is the default of every stage, so ``paper`` overrides nothing. The two
bounds are not simulated: they are computed from the targets' true lines
(:mod:`mp_bringup.bounds`).
"""

from dataclasses import dataclass, field
from typing import Any, Mapping, Optional


@dataclass(frozen=True)
class Strategy:
    """One way to play a scenario."""

    name: str
    description: str
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Stage parameters, node -> {parameter: value} (:func:`mp_bringup.runner.stage_configs`)."""
    placement: str = 'optimised'
    """Where the sensors stand: ``optimised`` (the family's placement) or ``random``."""
    detection_only: bool = False
    """Captures off, run on until every target has left S (the model check of P_S^k)."""
    bound: Optional[str] = None
    """``assignment`` or ``entry`` for a bound (no simulation), else None."""


STRATEGIES = {s.name: s for s in (
    Strategy('paper', "the paper's method: observe hypothesised tracks, re-place for "
             'coverage, the shortest predicted interception pursues',
             {'planner': {'strategy': 'paper'}}),
    Strategy('static', 'the optimised placement, sensors never move, nobody pursues '
             '(detection only, captures off)',
             {'planner': {'strategy': 'static'}, 'sim': {'captures': False}},
             detection_only=True),
    Strategy('static-random', 'a random feasible placement, sensors never move (detection '
             'only, captures off)',
             {'planner': {'strategy': 'static'}, 'sim': {'captures': False}},
             placement='random', detection_only=True),
    Strategy('greedy', 'the nearest free pursuer chases each confirmed track with pure '
             'pursuit; no observers, no coverage term',
             {'planner': {'strategy': 'greedy'}, 'pursuit': {'law': 'pure_pursuit'}}),
    Strategy('catch', 'beyond the paper: the pursuers not pursuing sweep strips of S; a '
             'track is pursued once its line is tight (one event), the pursuers assigned '
             'together by interception time (Hungarian), a freed pursuer taking over when '
             'faster', {'planner': {'strategy': 'catch'}}),
    Strategy('catch-station', 'ablation: catch, but the free pursuers park at stations of '
             'maximum P_S^1 (re-placed when the team changes) instead of sweeping',
             {'planner': {'strategy': 'catch', 'detection': 'station'}}),
    Strategy('catch-confirmed', 'ablation: catch, but a track is pursued only once confirmed '
             '(k_confirm events), as the paper does',
             {'planner': {'strategy': 'catch', 'pursue_events': 3}}),
    Strategy('paper-wait', "ablation: the paper's method, but a pursuer whose interception "
             'point is outside C_free waits for it to come free instead of driving to the '
             'nearest point of C_free (what the pursuit did before blocked_goal)',
             {'planner': {'strategy': 'paper'}, 'pursuit': {'blocked_goal': 'wait'}}),
    Strategy('catch-wait', 'ablation: catch, but a pursuer whose interception point is '
             'outside C_free waits for it to come free instead of driving to the nearest '
             'point of C_free', {'planner': {'strategy': 'catch'},
                                 'pursuit': {'blocked_goal': 'wait'}}),
    Strategy('clairvoyant', "bound: every target's line known at its entry; pursuers "
             'assigned to sequences of targets to maximise captures', bound='assignment'),
    Strategy('entry-bound', 'bound: a target counts when some pursuer, leaving its initial '
             'pose when the target enters, reaches it before it leaves S', bound='entry'),
)}
"""Every strategy by name, in the tables' order."""

DEFAULT_STRATEGIES = ('paper', 'catch', 'static', 'static-random', 'greedy', 'clairvoyant',
                      'entry-bound')
