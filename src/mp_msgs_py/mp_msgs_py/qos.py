"""Named QoS profiles of the Marco Polo system.

Every publisher is RELIABLE: a reliable publisher matches both reliable and best-effort
subscribers (``ros2 topic echo``, recorders), and lockstep runs must lose no message to be
reproducible.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
