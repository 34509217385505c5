"""The start-up handshake: the nodes' reports of whom their endpoints matched, and the check."""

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
    run_topic,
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
    # More matched than reported: a peer that does not report (a tool listening in, a
    # relay), maybe not on the graph yet.
    ({'/a': {(WRITER, '/t'): (3,)}, '/b': {(READER, '/t'): (1,)}},
     ['a writer of /a on /t matched 3, more than the 1 reported']),
    ({'/a': {(WRITER, '/t'): (1,)}, '/b': {(READER, '/t'): (2,)}},
     ['a reader of /b on /t matched 2, more than the 1 reported']),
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
    """Draw the reports of a graph whose endpoints all matched each other."""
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
            reports[node][kind, topic] = (peers,) * n
    return reports


@given(matched_reports(), st.data(), st.sampled_from([-1, 1]))
def test_every_endpoint_one_peer_off_is_told_and_nothing_else(reports, data, off):
    assert unmatched(reports) == []
    keys = [(node, key) for node, table in reports.items() for key in table]
    if not keys:
        return
    node, (kind, topic) = data.draw(st.sampled_from(sorted(keys)))
    counts = reports[node][kind, topic]
    peers = counts[0]
    if peers + off < 0:
        return  # nothing to match: cannot be short
    reports[node][kind, topic] = tuple(sorted((peers + off, *counts[1:])))
    assert unmatched(reports) == [
        f'a {kind} of {node} on {topic} matched {peers - 1} of {peers}' if off < 0 else
        f'a {kind} of {node} on {topic} matched {peers + 1}, more than the {peers} reported']


@given(matched_reports())
def test_a_report_reads_back_what_was_written(reports):
    for node, table in reports.items():
        assert report_from_msg(report_msg(node, table)) == (node, table)


@pytest.mark.parametrize('name, key, value, word', [
    ('tracker', 'writer /t', '1', 'name'),
    ('/tracker', 'publisher /run_1/tracks/events', '1', 'key'),
    ('/tracker', 'writer run_1/tracks/events', '1', 'key'),
    ('/tracker', 'writer', '1', 'key'),
    ('/tracker', 'reader /run_1/tracks/events', '', 'value'),
    ('/tracker', 'reader /run_1/tracks/events', 'one', 'value'),
    ('/tracker', 'reader /run_1/tracks/events', '1 -1', 'value'),
    # Read by a sim: only its run's topics (another program may publish anything).
    ('/tracker', 'reader /bad topic', '1', 'no topic of the run'),
    ('/tracker', 'reader /tracks/events', '1', 'no topic of the run in /run_1/'),
    ('/tracker', 'writer /run_2/tracks/events', '1', 'no topic of the run'),
])
def test_a_bad_report_is_refused_naming_the_field(name, key, value, word):
    msg = DiagnosticStatus(name=name, values=[KeyValue(key=key, value=value)])
    with pytest.raises(ValueError, match=word):
        report_from_msg(msg, '/run_1/')


@pytest.mark.parametrize('topic, run, expected', [
    ('/clock', '/', True), ('/clock', '/run_1/', True), ('/tracks/events', '/', True),
    ('/run_1/tracks/events', '/run_1/', True), ('/run_1/tracks/events', '/', False),
    ('/tracks/events', '/run_1/', False), ('/pursuer_3/odom', '/', True),
    ('/chatter', '/', False), ('/bad topic', '/', False), ('/run_1/clock', '/run_1/', False),
    ('/pursuer_\u0663/odom', '/', False)])  # another script's digit: no name rcl takes
def test_a_run_topic_is_the_runs_own_or_the_clock(topic, run, expected):
    assert run_topic(topic, run) is expected


def make_sim(context, **params):
    """Return a sim node of the open map, running as fast as it may, without markers."""
    from mp_sim.sim_node import SimNode
    params = {'scenario': 'paper_open', 'real_time_factor': 0.0, 'marker_rate': 0.0, **params}
    return SimNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in params.items()])


@pytest.mark.ros
def test_each_node_reports_its_own_matched_counts_on_the_runs_topic(ros_context):
    """A stage and a pursuit (in its pursuer's namespace) report, both on /startup/matches.

    Taken by a volatile reader, as the sim takes them: a node's report writer matching the
    reader changes the node's own report, so the last one is sent to it.
    """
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
        lambda m: got.__setitem__(*report_from_msg(m, '/')), qos.FRESH_REPORTS)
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
    sim = make_sim(ros_context)
    listener = Node('listener', context=ros_context)
    listener.create_subscription(Odometry, names.pursuer_topic(0, names.ODOM), lambda _: None,
                                 qos.SENSOR_STREAM)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim)
    ex.add_node(listener)

    def look() -> list:
        return sim._unmatched(sim._now(), fresh=True)  # however recent the last look

    assert spin_until(ex, lambda: look() == ['no report from /listener'], timeout=10.0), look()
    reporter = MatchReporter(listener)
    assert spin_until(ex, lambda: look() == [], timeout=10.0), look()
    assert sim._matches['/listener'] == endpoints(listener)
    # An endpoint newer than the node's last report: the graph has it, the reports do not.
    reporter.stop()
    listener.create_subscription(Odometry, names.pursuer_topic(1, names.ODOM), lambda _: None,
                                 qos.SENSOR_STREAM)
    assert spin_until(ex, lambda: look() == [
        'readers on /pursuer_1/odom: 1 on the graph, 0 reported',
        'a writer of /sim on /pursuer_1/odom matched 1, more than the 0 reported'],
        timeout=10.0), look()
    sim.destroy_node()
    listener.destroy_node()


@pytest.mark.parametrize('name', ['target_\u0663', 'target_\u00b2', 'target_-1', 'target_'])
def test_an_index_is_ascii_digits_only(name):
    with pytest.raises(ValueError, match='not of the form'):
        names.parse_indexed(name, names.TARGET_PREFIX)


@pytest.mark.ros
@pytest.mark.parametrize('report, watch', [(True, False), (False, False), (True, True)])
def test_a_lockstep_sim_starts_on_the_reports_else_on_the_settle(ros_context, ros_domain,
                                                                  report, watch):
    """With a launcher's watch of a sim on another host (a /clock reader) too."""
    from geometry_msgs.msg import PoseArray
    sim = make_sim(ros_context, lockstep=True, wait_for_stages=True, expected_controllers=0)
    # The stages as the sim sees them: the notices' publishers, readers of its own.
    tracker = Node('tracker', context=ros_context)
    tracker.create_publisher(Header, names.TRACKER_STEP_DONE, qos.LOCKSTEP)
    tracker.create_subscription(Header, names.SIM_STEP_DONE, lambda _: None, qos.LOCKSTEP)
    planner = Node('planner', context=ros_context)
    planner.create_publisher(Header, names.PLANNER_STEP_DONE, qos.LOCKSTEP)
    planner.create_subscription(PoseArray, names.PURSUER_POSES, lambda _: None,
                                qos.SENSOR_STREAM)
    reporters = [MatchReporter(node) for node in (tracker, planner)] if report else []
    ex = SingleThreadedExecutor(context=ros_context)
    for node in (sim, tracker, planner):
        ex.add_node(node)
    sim_watch = None
    if watch:
        from mp_bringup.launcher import SimWatch
        sim_watch = SimWatch(ros_domain)

    def started() -> bool:
        if sim_watch is not None:
            sim_watch.poll(0.0)
        return sim._started

    assert spin_until(ex, started, timeout=30.0)
    if sim_watch is not None:
        sim_watch.close()
    if report:
        assert sim._start_rule == (f'every endpoint of the {3 + watch} nodes matched, as they '
                                   'reported')
    else:  # (it does start: the graph stayed unchanged)
        assert sim._start_rule.startswith('the graph unchanged for 2 s, without the reports '
                                          'that every endpoint matched (no report from '
                                          '/planner, /tracker)')
    for reporter in reporters:
        reporter.stop()
    for node in (sim, tracker, planner):
        node.destroy_node()


@pytest.mark.ros
def test_the_recorder_reports_until_its_own_runs_first_step(ros_context, tmp_path):
    from mp_bringup.recorder_node import RecorderNode
    recorder = RecorderNode(context=ros_context, parameter_overrides=[
        Parameter('output', value=str(tmp_path / 'bag')),
        Parameter('discovery_period', value=0.05)])
    sim = Node('sim', context=ros_context)
    other = sim.create_publisher(Header, '/run_2/' + names.SIM_STEP_DONE, qos.LOCKSTEP)
    own = sim.create_publisher(Header, names.SIM_STEP_DONE, qos.LOCKSTEP)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(recorder)
    ex.add_node(sim)
    try:
        # Another run's notices are recorded, but the recorder goes on reporting.
        assert spin_until(ex, lambda: other.get_subscription_count() and
                          own.get_subscription_count(), timeout=10.0)
        other.publish(Header())
        assert spin_until(ex, lambda: recorder.bag.counts.get('/run_2/sim/step_done'), 5.0)
        assert recorder._reporter.reporting
        own.publish(Header())
        assert spin_until(ex, lambda: not recorder._reporter.reporting, timeout=5.0)
    finally:
        recorder.close()
        recorder.destroy_node()
        sim.destroy_node()


@pytest.mark.ros
def test_a_sim_refuses_a_bad_report_and_counts_its_sender_silent(ros_context):
    """Another program's report naming topics outside the run is refused, not looked up."""
    sim = make_sim(ros_context)
    forger = Node('forger', context=ros_context)
    out = forger.create_publisher(DiagnosticStatus, names.STARTUP_MATCHES, qos.LATCHED_STATE)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim)
    ex.add_node(forger)
    assert spin_until(ex, lambda: out.get_subscription_count() > 0, timeout=10.0)
    bad = DiagnosticStatus(name='/forger', values=[KeyValue(key='reader /bad topic',
                                                            value='1')])
    for _ in range(100):  # (volatile: sent until it has arrived)
        out.publish(bad)
        if spin_until(ex, lambda: sim.reports_refused > 0, timeout=0.1):
            break
    assert sim.reports_refused > 0
    assert '/forger' not in sim._matches
    assert sim._unmatched(sim._now(), fresh=True) == ['no report from /forger']
    sim.destroy_node()
    forger.destroy_node()
