"""RViz / Foxglove markers of the world, robots and targets (visualization_msgs).

Each namespace holds one kind of thing, so a display can toggle them one by one.
"""

from typing import Sequence

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from mp_msgs_py import names
from mp_msgs_py.conversions import time_to_msg, yaw_to_quaternion
from mp_msgs_py.domain import TargetState, UnicycleState

Rgba = tuple[float, float, float, float]
BOUNDARY_COLOUR: Rgba = (0.1, 0.1, 0.1, 1.0)
OBSTACLE_COLOUR: Rgba = (0.25, 0.25, 0.25, 0.9)
SENSOR_COLOUR: Rgba = (0.2, 0.5, 1.0, 0.25)
PURSUER_COLOUR: Rgba = (0.1, 0.3, 0.9, 1.0)
TARGET_COLOUR: Rgba = (0.9, 0.2, 0.1, 1.0)


def _marker(stamp: float, ns: str, marker_id: int, kind: int, colour: Rgba) -> Marker:
    m = Marker()
    m.header.stamp = time_to_msg(stamp)
    m.header.frame_id = names.MAP_FRAME
    m.ns, m.id, m.type, m.action = ns, marker_id, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.color = ColorRGBA(r=colour[0], g=colour[1], b=colour[2], a=colour[3])
    return m


def _pt(x: float, y: float, z: float = 0.0) -> Point:
    return Point(x=float(x), y=float(y), z=float(z))


def world_markers(stamp: float, boundary: Sequence[Sequence[float]],
                  obstacles: Sequence[Sequence[Sequence[float]]]) -> MarkerArray:
    """Return the boundary of S (a closed line) and the obstacles (filled, convex fans)."""
    out = MarkerArray()
    b = _marker(stamp, 'workspace', 0, Marker.LINE_STRIP, BOUNDARY_COLOUR)
    b.scale.x = 0.05
    b.points = [_pt(x, y) for x, y in [*boundary, boundary[0]]]
    out.markers.append(b)
    for j, poly in enumerate(obstacles):
        m = _marker(stamp, 'obstacles', j, Marker.TRIANGLE_LIST, OBSTACLE_COLOUR)
        m.scale.x = m.scale.y = m.scale.z = 1.0
        for a, c in zip(poly[1:-1], poly[2:]):
            m.points += [_pt(*poly[0]), _pt(*a), _pt(*c)]
        out.markers.append(m)
    return out


def robots_markers(stamp: float, states: Sequence[UnicycleState],
                   sensor_radii: Sequence[float], platform_side: Sequence[float],
                   targets: Sequence[TargetState], lifetime: float) -> MarkerArray:
    """Return sensor discs, platforms and headings of the pursuers, and the targets.

    Target markers carry a ``lifetime``, so a target that left disappears by itself.
    """
    out = MarkerArray()
    for i, (s, r, side) in enumerate(zip(states, sensor_radii, platform_side)):
        disc = _marker(stamp, 'sensor_discs', i, Marker.CYLINDER, SENSOR_COLOUR)
        disc.pose.position = _pt(s.x, s.y, -0.01)
        disc.scale.x = disc.scale.y = 2.0 * r
        disc.scale.z = 0.01
        body = _marker(stamp, 'platforms', i, Marker.CUBE, PURSUER_COLOUR)
        body.pose.position = _pt(s.x, s.y, 0.05)
        body.pose.orientation = yaw_to_quaternion(s.theta)
        body.scale.x = body.scale.y = side
        body.scale.z = 0.1
        label = _marker(stamp, 'pursuer_labels', i, Marker.TEXT_VIEW_FACING, PURSUER_COLOUR)
        label.pose.position = _pt(s.x, s.y + side, 0.3)
        label.scale.z = 0.25
        label.text = names.pursuer_namespace(i)
        out.markers += [disc, body, label]
    for t in targets:
        m = _marker(stamp, 'targets', t.target_id, Marker.SPHERE, TARGET_COLOUR)
        m.pose.position = _pt(t.x, t.y, 0.1)
        m.scale.x = m.scale.y = m.scale.z = 0.2
        m.lifetime.sec = int(lifetime)
        m.lifetime.nanosec = int((lifetime % 1.0) * 1e9)
        out.markers.append(m)
    return out


CELL_COLOUR: Rgba = (0.5, 0.5, 0.5, 0.6)
OBSERVATION_CELL_COLOUR: Rgba = (1.0, 0.6, 0.0, 0.9)
GRAPH_COLOUR: Rgba = (0.1, 0.6, 0.1, 0.6)


def cells_markers(stamp: float, cells: Sequence[tuple[Sequence[Sequence[float]], bool]],
                  links: Sequence[Sequence[Sequence[float]]]) -> list[Marker]:
    """Return a decomposition's cell outlines and its connectivity graph.

    ``cells`` are (exterior ring, is an observation cell); ``links`` are polylines (centroid,
    shared-edge midpoint, centroid) of the graph's arcs. Namespaces ``cells``,
    ``observation_cells`` and ``graph``, one LINE_LIST each.
    """
    out = []
    for ns, observed, colour in (('cells', False, CELL_COLOUR),
                                 ('observation_cells', True, OBSERVATION_CELL_COLOUR)):
        m = _marker(stamp, ns, 0, Marker.LINE_LIST, colour)
        m.scale.x = 0.015
        for ring, is_obs in cells:
            if is_obs == observed:
                for a, b in zip(ring[:-1], ring[1:]):
                    m.points += [_pt(*a[:2]), _pt(*b[:2])]
        out.append(m)
    m = _marker(stamp, 'graph', 0, Marker.LINE_LIST, GRAPH_COLOUR)
    m.scale.x = 0.01
    for line in links:
        for a, b in zip(line[:-1], line[1:]):
            m.points += [_pt(*a[:2]), _pt(*b[:2])]
    out.append(m)
    return out
