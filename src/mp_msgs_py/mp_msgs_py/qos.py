"""Named QoS profiles of the Marco Polo system.

Every publisher is RELIABLE: a reliable publisher matches both reliable and best-effort
subscribers (``ros2 topic echo``, recorders), and lockstep runs must lose no message to be
reproducible.
"""

import re
from typing import Optional

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    qos_profile_parameter_events,
    QoSProfile,
    ReliabilityPolicy,
)

from mp_msgs_py import names

SENSOR_STREAM = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Odometry, detections, ground truth: high-rate streams, a deep queue so bursts survive."""

LATCHED_STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""World, plans, assignments: the last value is what matters, late joiners get it."""

FRESH_REPORTS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""The sim's reader of ``startup/matches`` (published :data:`LATCHED_STATE`): volatile, so
that it takes only the reports sent since it joined (one latched by a node that has stopped
reporting could be about another sim), and deep: a reader keeps its last messages over all
writers, so a depth of 1 would drop one node's report that came behind another's."""

COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""``cmd_vel``: never replayed to a late joiner (a stale command must not drive a robot)."""

EVENTS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Captures, exits, collisions: rare, each one matters, kept for late joiners."""

CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""``/clock``: rclpy's time source subscribes best effort, depth 1, which this matches; the
writer keeps 100 so that a reliable recorder a little behind still gets every tick."""

LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""``*/step_done``: every step's notice must arrive, in order; none replayed to a late joiner."""

# Which profile each topic of the contract is published with: what a recorder takes the
# depths from (DDS discovery does not carry them) and what names a run's topics.
_PER_PURSUER = {
    names.CMD_VEL: COMMAND, names.ODOM: SENSOR_STREAM,
    names.DETECTIONS: SENSOR_STREAM, names.CAPTURES: EVENTS,
    names.COLLISIONS: EVENTS, names.PLAN: LATCHED_STATE,
    names.MODE: LATCHED_STATE, names.TARGET: LATCHED_STATE,
    names.INTERCEPT_POINT: LATCHED_STATE, names.INTERCEPT_PATH: LATCHED_STATE}
_SYSTEM = {
    names.TRACKS_PARTIAL: SENSOR_STREAM, names.TRACKS_CONFIRMED: SENSOR_STREAM,
    names.TRACK_EVENTS: SENSOR_STREAM, names.GROUND_TRUTH_TARGETS: SENSOR_STREAM,
    names.PURSUER_POSES: SENSOR_STREAM,
    names.TARGET_EXITS: EVENTS, names.WORLD_MARKERS: LATCHED_STATE,
    names.SIM_MARKERS: SENSOR_STREAM, names.TRACK_MARKERS: SENSOR_STREAM,
    names.PLAN_MARKERS: SENSOR_STREAM, names.PLANNER_STATUS: EVENTS,
    names.SIM_STEP_DONE: LOCKSTEP,
    names.TRACKER_STEP_DONE: LOCKSTEP, names.PLANNER_STEP_DONE: LOCKSTEP,
    names.RECORDER_PROGRESS: LOCKSTEP, names.STARTUP_MATCHES: LATCHED_STATE}
_ABSOLUTE = {names.CLOCK: CLOCK, names.PARAMETER_EVENTS: qos_profile_parameter_events}
# ASCII digits only (\d takes any script's): a name from the network is looked up.
_PURSUER_TOPIC = re.compile(rf'(?:^|/){names.PURSUER_PREFIX}[0-9]+/(?P<leaf>.+)$')
_PURSUER_LEAF = re.compile(rf'{names.PURSUER_PREFIX}[0-9]+/(?P<leaf>[^/]+)')


def contract_profile(topic: str) -> Optional[QoSProfile]:
    """Return the QoS the publishers of ``topic`` use by the contract, None if not known.

    Topics are matched as run-relative names (a run may be pushed into a namespace):
    ``<ns>/pursuer_<i>/odom``, ``<ns>/tracks/confirmed``; ``/clock`` and rclpy's own
    ``/parameter_events`` are absolute.
    """
    if topic in _ABSOLUTE:
        return _ABSOLUTE[topic]
    m = _PURSUER_TOPIC.search(topic)
    if m and m['leaf'] in _PER_PURSUER:
        return _PER_PURSUER[m['leaf']]
    for name, profile in _SYSTEM.items():
        if topic == f'/{name}' or topic.endswith(f'/{name}'):
            return profile
    return None


def run_profile(name: str) -> Optional[QoSProfile]:
    """Return the contract's QoS of a run-relative topic name, None if it is none of the run's.

    ``name`` relative to the run's namespace, exactly: ``pursuer_3/odom``, ``tracks/events``
    (not ``run_1/tracks/events``, another run's; nor ``/clock``, absolute).
    """
    m = _PURSUER_LEAF.fullmatch(name)
    if m:
        return _PER_PURSUER.get(m['leaf'])
    return _SYSTEM.get(name)
