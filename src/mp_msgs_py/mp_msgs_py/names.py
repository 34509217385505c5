"""Topic names and frame ids of the Marco Polo system.

All topic names are relative, so that a whole run can be pushed into a namespace
(``--ros-args -r __ns:=/run_1``); per-robot topics are built with :func:`pursuer_topic`.
Frames follow REP 103/105: one fixed ``map`` frame, x east, y north, metres and radians.
"""

CLOCK = '/clock'
"""Simulation time (rosgraph_msgs/Clock); absolute, as rclpy's time source expects."""
PARAMETER_EVENTS = '/parameter_events'
"""rclpy's own parameter changes (rcl_interfaces/ParameterEvent), of every node; absolute."""

# Per pursuer, under the pursuer's namespace (``pursuer_<i>/...``).
CMD_VEL = 'cmd_vel'
ODOM = 'odom'
DETECTIONS = 'detections'
CAPTURES = 'captures'
COLLISIONS = 'collisions'
PLAN = 'plan'
MODE = 'mode'
TARGET = 'target'
INTERCEPT_POINT = 'intercept_point'
INTERCEPT_PATH = 'intercept_path'

# System-wide.
TRACKS_PARTIAL = 'tracks/partial'
TRACKS_CONFIRMED = 'tracks/confirmed'
TRACK_EVENTS = 'tracks/events'
PURSUER_POSES = 'pursuers/poses'
"""geometry_msgs/PoseArray in ``map``, every step: pose i is pursuer i's, the same poses as
the odometries. What the other stages read of the team: one message a step to each reader
instead of one odometry per pursuer."""
GROUND_TRUTH_TARGETS = 'ground_truth/targets'
TARGET_EXITS = 'ground_truth/exits'
WORLD_MARKERS = 'markers/world'
SIM_MARKERS = 'markers/sim'
TRACK_MARKERS = 'markers/tracks'
PLAN_MARKERS = 'markers/plans'
PLANNER_STATUS = 'planner/status'
"""diagnostic_msgs/DiagnosticArray stamped with the decision's sim time: every pursuer's mode
and target, one status per pursuer, at every replan (and at the start)."""

# Lockstep (std_msgs/Header, stamp = the step's sim time, frame_id = the manifest of what the
# chain published in the step, mp_msgs_py.lockstep): each stage says it has finished a step,
# after everything it published for it. The chain is sim -> tracker -> planner -> pursuit,
# whose cmd_vel answers close the loop.
SIM_STEP_DONE = 'sim/step_done'
TRACKER_STEP_DONE = 'tracker/step_done'
PLANNER_STEP_DONE = 'planner/step_done'
RECORDER_PROGRESS = 'recorder/progress'
"""std_msgs/Header: the latest step (``sim/step_done``) the recorder wrote; the sim keeps
within a few steps of it when it records, so that no writer's history overflows ahead of
the bag."""

STARTUP_MATCHES = 'startup/matches'
"""diagnostic_msgs/DiagnosticStatus, latched, one per node (``name`` its fully qualified
name): the node's endpoints on the run's topics and how many peers each has matched
(:mod:`mp_msgs_py.startup`); a lockstep sim starts once they all have."""

MAP_FRAME = 'map'
PURSUER_PREFIX = 'pursuer_'
TARGET_PREFIX = 'target_'
TRACK_PREFIX = 'track_'

MODES = ('detect', 'observe', 'pursue')
"""A pursuer's modes, as published on its ``mode`` topic."""
NO_TARGET = -1
"""The ``target`` topic's value when a pursuer pursues nothing."""


def pursuer_namespace(index: int) -> str:
    """Return the relative namespace of pursuer ``index`` (``pursuer_<index>``)."""
    if index < 0:
        raise ValueError(f'pursuer index must be >= 0, got {index}')
    return f'{PURSUER_PREFIX}{index}'


def pursuer_topic(index: int, topic: str) -> str:
    """Return the relative name of ``topic`` in pursuer ``index``'s namespace."""
    return f'{pursuer_namespace(index)}/{topic}'


def pursuer_base_frame(index: int) -> str:
    """Return the body frame of pursuer ``index`` (``pursuer_<index>/base_link``)."""
    return f'{pursuer_namespace(index)}/base_link'


def target_frame(target_id: int) -> str:
    """Return the frame id naming target ``target_id`` (``target_<id>``)."""
    return f'{TARGET_PREFIX}{target_id}'


def track_frame(track_id: int) -> str:
    """Return the frame id naming track ``track_id`` (``track_<id>``)."""
    return f'{TRACK_PREFIX}{track_id}'


def parse_indexed(name: str, prefix: str) -> int:
    """Return the index in ``<prefix><index>`` (also ``<prefix><index>/...``).

    Raises:
        ValueError: when ``name`` does not have that form.

    """
    head = name.split('/', 1)[0]
    index = head[len(prefix):]
    # ASCII digits only: str.isdigit (and int) take any script's ('target_\u0663' as 3).
    if not head.startswith(prefix) or not (index.isascii() and index.isdigit()):
        raise ValueError(f'{name!r} is not of the form {prefix}<index>')
    return int(index)


def run_namespace(node_namespace: str) -> str:
    """Return the namespace of the run a node is in: its own, or a pursuer's (pursuit) parent.

    Ends with ``/`` (``/``, ``/run_1/``): a run topic's full name is this and its relative
    name.
    """
    head, _, last = node_namespace.rstrip('/').rpartition('/')
    try:
        parse_indexed(last, PURSUER_PREFIX)
    except ValueError:
        return node_namespace.rstrip('/') + '/'
    return head + '/'


def system_topic(node_namespace: str, topic: str) -> str:
    """Return a system-wide topic as seen from a node in a pursuer's namespace.

    A pursuit node runs in ``<run>/pursuer_<i>``; system topics live in ``<run>``, so that
    a whole run can still be pushed into a namespace.
    """
    parent = node_namespace.rstrip('/').rsplit('/', 1)[0]
    return f'{parent}/{topic}'
