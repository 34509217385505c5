"""The start-up handshake: the nodes' reports of whom their endpoints matched, and the check."""

import math

from conftest import spin_until
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from hypothesis import given, strategies as st
from nav_msgs.msg import Odometry
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from mp_msgs_py import names, qos
from mp_msgs_py.startup import (
    endpoints,
    MatchReporter,
    READER,
    report_from_msg,
    report_msg,
    unmatched,
    WRITER,
)


@pytest.mark.parametrize('namespace, run', [
    ('/', '/'), ('/run_1', '/run_1/'), ('/pursuer_0', '/'), ('/run_1/pursuer_12', '/run_1/'),
    ('/pursuer_x', '/pursuer_x/'), ('/a/b/', '/a/b/'), ('/a/pursuer_3/', '/a/')])
def test_the_run_namespace_of_a_pursuit_is_its_parent(namespace, run):
    assert names.run_namespace(namespace) == run


@pytest.mark.parametrize('reports, expected', [
    ({}, []),
    # One writer, one reader, matched both ways.
    ({'/a': {(WRITER, '/t'): (1,)}, '/b': {(READER, '/t'): (1,)}}, []),
    # The writer has not matched the reader yet (the reader has the writer): not ready.
    ({'/a': {(WRITER, '/t'): (0,)}, '/b': {(READER, '/t'): (1,)}},
     ['a writer of /a on /t matched 0 of 1']),
    ({'/a': {(WRITER, '/t'): (1,)}, '/b': {(READER, '/t'): (0,)}},
     ['a reader of /b on /t matched 0 of 1']),
    # More matched than reported: a tool listening in.
    ({'/a': {(WRITER, '/t'): (3,)}, '/b': {(READER, '/t'): (1,)}}, []),
    # Two readers in one node (each endpoint counts), one of them short.
    ({'/a': {(WRITER, '/t'): (2,)}, '/b': {(READER, '/t'): (0, 1)}},
     ['a reader of /b on /t matched 0 of 1']),
    ({'/a': {(WRITER, '/t'): (1,)}, '/b': {(READER, '/t'): (1, 1)}},
     ['a writer of /a on /t matched 1 of 2']),
    # Nobody writes what a node reads: nothing to match.
    ({'/b': {(READER, '/t'): (0,)}}, []),
    # A node reading its own topic matches itself too.
    ({'/a': {(WRITER, '/t'): (1,), (READER, '/t'): (1,)}}, []),
])
def test_unmatched_over_hand_made_reports(reports, expected):
    assert unmatched(reports) == expected


@st.composite
def matched_reports(draw):
    """Draw the reports of a graph whose endpoints all matched (plus peers not reporting)."""
    topics = [f'/t{k}' for k in range(draw(st.integers(1, 4)))]
    nodes = [f'/n{k}' for k in range(draw(st.integers(1, 5)))]
    layout = {(node, kind, topic): draw(st.integers(0, 2))
              for node in nodes for kind in (WRITER, READER) for topic in topics}
    total = {(kind, topic): sum(n for (_, k, t), n in layout.items() if (k, t) == (kind, topic))
             for kind in (WRITER, READER) for topic in topics}
    reports: dict = {node: {} for node in nodes}
    for (node, kind, topic), n in layout.items():
        if n:
            peers = total[READER if kind == WRITER else WRITER, topic]
            reports[node][kind, topic] = tuple(sorted(
                peers + draw(st.integers(0, 1)) for _ in range(n)))
    return reports


@given(matched_reports(), st.data())
def test_every_endpoint_short_of_one_peer_is_told_and_nothing_else(reports, data):
    assert unmatched(reports) == []
    keys = [(node, key) for node, table in reports.items() for key in table]
    if not keys:
        return
    node, (kind, topic) = data.draw(st.sampled_from(sorted(keys)))
    counts = reports[node][kind, topic]
    peers = sum(len(c) for table in reports.values() for (k, t), c in table.items()
                if t == topic and k != kind)
    if peers == 0:
        return  # nothing to match: cannot be short
    reports[node][kind, topic] = tuple(sorted((peers - 1, *counts[1:])))
    assert unmatched(reports) == [f'a {kind} of {node} on {topic} matched {peers - 1} of '
                                  f'{peers}']


@given(matched_reports())
def test_a_report_reads_back_what_was_written(reports):
    for node, table in reports.items():
        assert report_from_msg(report_msg(node, table)) == (node, table)


@pytest.mark.parametrize('name, key, value, word', [
    ('tracker', 'writer /t', '1', 'name'),
    ('/tracker', 'publisher /t', '1', 'key'),
    ('/tracker', 'writer t', '1', 'key'),
    ('/tracker', 'writer', '1', 'key'),
    ('/tracker', 'reader /t', '', 'value'),
    ('/tracker', 'reader /t', 'one', 'value'),
    ('/tracker', 'reader /t', '1 -1', 'value'),
])
def test_a_bad_report_is_refused_naming_the_field(name, key, value, word):
    msg = DiagnosticStatus(name=name, values=[KeyValue(key=key, value=value)])
    with pytest.raises(ValueError, match=word):
        report_from_msg(msg)


@pytest.mark.ros
def test_each_node_reports_its_own_matched_counts_on_the_runs_topic(ros_context):
    """A stage and a pursuit (in its pursuer's namespace) report, both on /startup/matches."""
    talker = Node('talker', context=ros_context)
    talker.create_publisher(Header, names.TRACK_EVENTS, qos.SENSOR_STREAM)
    talker.create_publisher(Header, 'chatter', 10)  # not a topic of the run: not reported
    pursuit = Node('pursuit', namespace='/pursuer_0', context=ros_context)
    pursuit.create_subscription(Header, names.system_topic('/pursuer_0', names.TRACK_EVENTS),
                                lambda _: None, qos.SENSOR_STREAM)
    pursuit.create_subscription(Odometry, names.ODOM, lambda _: None, qos.SENSOR_STREAM)
    reporters = [MatchReporter(talker), MatchReporter(pursuit)]
    listener = Node('listener', context=ros_context)
    got: dict = {}
    listener.create_subscription(
        DiagnosticStatus, names.STARTUP_MATCHES,
        lambda m: got.__setitem__(*report_from_msg(m)), qos.LATCHED_FROM_MANY)
    ex = SingleThreadedExecutor(context=ros_context)
    for node in (talker, pursuit, listener):
        ex.add_node(node)
    want = {'/talker': {(WRITER, '/tracks/events'): (1,), (WRITER, '/startup/matches'): (1,)},
            '/pursuer_0/pursuit': {(READER, '/tracks/events'): (1,),
                                   (READER, '/pursuer_0/odom'): (0,),
                                   (WRITER, '/startup/matches'): (1,)}}
    assert spin_until(ex, lambda: got == want, timeout=10.0), got
    assert got['/talker'] == endpoints(talker)
    assert got['/pursuer_0/pursuit'] == endpoints(pursuit)
    # The reports' own topic is the listener's, not /pursuer_0/startup/matches.
    assert listener.count_publishers('/startup/matches') == 2
    for reporter in reporters:
        assert reporter.reporting
        reporter.stop()
        assert not reporter.reporting
    for node in (talker, pursuit, listener):
        node.destroy_node()


@pytest.mark.ros
def test_a_sim_takes_the_reports_and_names_a_node_that_sends_none(ros_context):
    from mp_sim.sim_node import SimNode
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('real_time_factor', value=0.0),
        Parameter('marker_rate', value=0.0)])
    listener = Node('listener', context=ros_context)
    listener.create_subscription(Odometry, names.pursuer_topic(0, names.ODOM), lambda _: None,
                                 qos.SENSOR_STREAM)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim)
    ex.add_node(listener)

    def look() -> list:
        sim._matches_looked = -math.inf  # a look now, however recent the last one
        return sim._unmatched(sim._now())

    assert spin_until(ex, lambda: look() == ['no report from /listener'], timeout=10.0), look()
    reporter = MatchReporter(listener)
    assert spin_until(ex, lambda: look() == [], timeout=10.0), look()
    assert sim._matches['/listener'] == endpoints(listener)
    # An endpoint newer than the node's last report: the graph has it, the reports do not.
    reporter.stop()
    listener.create_subscription(Odometry, names.pursuer_topic(1, names.ODOM), lambda _: None,
                                 qos.SENSOR_STREAM)
    assert spin_until(ex, lambda: look() == [
        'readers on /pursuer_1/odom: 1 on the graph, 0 reported'], timeout=10.0), look()
    sim.destroy_node()
    listener.destroy_node()
