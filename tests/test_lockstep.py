"""Lockstep plumbing: when a periodic task is due, and the step gate's completeness."""

import math
import random

from conftest import spin_until
from geometry_msgs.msg import PointStamped
from hypothesis import given, settings, strategies as st
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from std_msgs.msg import Header

from mp_msgs_py import conversions as cv, qos
from mp_msgs_py.cadence import Cadence
from mp_msgs_py.lockstep import parse_manifest, step_done, StepGate, StepMaster


@pytest.mark.parametrize('dt,period', [(0.05, 0.1), (0.05, 1.0), (0.1, 0.3), (0.01, 0.07)])
def test_cadence_is_due_on_the_first_step_at_or_after_each_multiple(dt, period):
    cadence = Cadence(period)
    steps = [cv.time_from_msg(cv.time_to_msg(k * dt)) for k in range(2000)]
    due = [t for t in steps if cadence.due(t)]
    # Brute force: for each multiple m * period in range, the first step >= it (to 1e-9).
    expected = []
    m = 0
    while m * period <= steps[-1] + 1e-9:
        first = next(t for t in steps if t >= m * period - 1e-9)
        if not expected or first != expected[-1]:
            expected.append(first)
        m += 1
    assert due == expected


def test_cadence_late_start_keeps_the_grid():
    cadence = Cadence(1.0)
    assert cadence.due(2.5)
    assert not cadence.due(2.9)
    assert cadence.due(3.0)
    with pytest.raises(ValueError):
        Cadence(0.0)


class _Stepping:
    """The rule as it was first written: one instant at a time (the reference)."""

    def __init__(self, period: float):
        self.period, self.count = period, 0

    def due(self, t: float) -> bool:
        if t < self.count * self.period - 1e-9:
            return False
        while self.count * self.period <= t + 1e-9:
            self.count += 1
        return True


@given(st.sampled_from([0.01, 0.05, 0.1, 0.3, 1.0 / 3.0, 1.0, 7.0]),
       st.lists(st.floats(0.0, 50.0), min_size=1, max_size=60))
@settings(max_examples=300, deadline=None)
def test_cadence_jumps_to_the_instant_the_stepping_rule_finds(period, gaps):
    """Late calls and steps on and near the grid: due exactly when one instant at a time is."""
    cadence, reference = Cadence(period), _Stepping(period)
    t = 0.0
    for gap in gaps:
        # Half the steps land on a grid instant or a rounding away from one.
        t += gap if gap < 25.0 else round(gap / period) * period - t % period
        for at in (t, t + 1e-9, t - 1e-9):
            assert cadence.due(at) == reference.due(at), (period, at)


@given(st.sampled_from([0.01, 0.05, 0.1, 0.3, 1.0 / 3.0, 1.0, 7.0]),
       st.lists(st.tuples(st.integers(0, 10**5), st.sampled_from([-2e-9, -1e-9, -5e-10, 0.0,
                                                                   5e-10, 1e-9, 2e-9])),
                min_size=1, max_size=40))
@settings(max_examples=300, deadline=None)
def test_cadence_at_the_grid_products_and_their_tolerance_edges(period, instants):
    """At n * period (the products it compares with) and a tolerance away, called twice.

    Where the jump's floor rounds off by one, the rule is decided by its correction loops.
    """
    cadence, reference = Cadence(period), _Stepping(period)
    for n, offset in sorted(instants):
        at = n * period + offset
        for _ in range(2):
            assert cadence.due(at) == reference.due(at), (period, n, offset)


def test_cadence_refuses_a_time_that_is_not_finite():
    for t in (math.nan, math.inf):
        with pytest.raises(ValueError, match='finite'):
            Cadence(0.1).due(t)


def test_cadence_on_a_wall_clock_is_due_at_once_and_then_on_its_grid():
    """The first call at the epoch's seconds (a node on the wall clock) does not step there."""
    cadence = Cadence(0.1)
    t = 1_766_620_000.04
    assert cadence.due(t)
    assert not cadence.due(t + 0.05)
    assert cadence.due(t + 0.07)  # the next instant, 1_766_620_000.1


EXECUTORS = [pytest.param(SingleThreadedExecutor, id='single-threaded'),
             pytest.param(EventsExecutor, id='events')]
"""The wait-set executor the tests drive nodes with, and the one the nodes spin."""


@pytest.mark.ros
@pytest.mark.parametrize('executor', EXECUTORS)
def test_gate_runs_each_step_after_every_message_before_its_notice(ros_context, executor):
    """Bursts of several messages per topic, the notice right behind them: none is missed.

    rclpy's wait-set executors take one message per subscription per wait, so a stage that
    ran on the notice's arrival would often miss the end of a burst; the gate must not,
    under either executor.
    """
    upstream = Node('upstream', context=ros_context)
    pubs = [upstream.create_publisher(Header, topic, qos.SENSOR_STREAM)
            for topic in ('a', 'b')]
    notice = upstream.create_publisher(Header, 'up/step_done', qos.LOCKSTEP)
    stage = Node('stage', context=ros_context)
    received: dict[float, int] = {}
    seen_at_step: list[tuple[float, int]] = []
    naive: list[tuple[float, int]] = []

    def on_step(t):
        seen_at_step.append((t, received.get(t, 0)))
    gate = StepGate(stage, 'up/step_done', 'stage/step_done', on_step)

    def on_data(msg):
        t = cv.time_from_msg(msg.stamp)
        received[t] = received.get(t, 0) + 1
    for topic in ('a', 'b'):
        stage.create_subscription(Header, topic, gate.counted(on_data), qos.SENSOR_STREAM)
    stage.create_subscription(Header, 'up/step_done',
                              lambda m: naive.append((cv.time_from_msg(m.stamp),
                                                      received.get(cv.time_from_msg(m.stamp),
                                                                   0))), qos.LOCKSTEP)
    done = []
    upstream.create_subscription(Header, 'stage/step_done',
                                 lambda m: done.append(cv.time_from_msg(m.stamp)),
                                 qos.LOCKSTEP)
    ex = executor(context=ros_context)
    ex.add_node(upstream)
    ex.add_node(stage)
    assert spin_until(ex, lambda: all(p.get_subscription_count() for p in pubs)
                      and notice.get_subscription_count() == 2, timeout=10.0)
    rng = random.Random(3)
    sent = {}
    for k in range(40):
        t = cv.time_from_msg(cv.time_to_msg(0.05 * k))
        sent[t] = 0
        for pub in pubs:
            for _ in range(rng.randint(0, 4)):
                pub.publish(step_done(t))
                sent[t] += 1
        notice.publish(step_done(t))
        assert spin_until(ex, lambda t=t: done and done[-1] == t, timeout=10.0), f'step {t}'
    assert seen_at_step == list(sent.items())
    assert gate.steps_run == 40
    # What the naive stage saw, for the record: the gate is there because it can differ.
    print('naive stage saw incomplete steps:', sum(n < sent[t] for t, n in naive))
    upstream.destroy_node()
    stage.destroy_node()


@pytest.mark.ros
@pytest.mark.parametrize('executor', EXECUTORS)
def test_a_repeated_notice_is_passed_on_and_a_restart_runs_again(ros_context, executor):
    upstream = Node('upstream', context=ros_context)
    notice = upstream.create_publisher(Header, 'up/step_done', qos.LOCKSTEP)
    stage = Node('stage', context=ros_context)
    ran, after = [], []
    StepGate(stage, 'up/step_done', 'stage/step_done', ran.append, after.append)
    done = []
    upstream.create_subscription(Header, 'stage/step_done',
                                 lambda m: done.append(cv.time_from_msg(m.stamp)),
                                 qos.LOCKSTEP)
    ex = executor(context=ros_context)
    ex.add_node(upstream)
    ex.add_node(stage)
    assert spin_until(ex, lambda: notice.get_subscription_count() == 1 and
                      stage.count_subscribers('stage/step_done') == 1, timeout=10.0)
    for t, expected in ((0.0, 1), (0.0, 2), (0.05, 3), (0.05, 4), (0.0, 5)):
        notice.publish(step_done(t))
        assert spin_until(ex, lambda n=expected: len(done) == n, timeout=10.0)
    # Repeats of the last step are passed on; an earlier step is a new run (a restarted
    # sim), which runs again rather than stall the chain.
    assert ran == [0.0, 0.05, 0.0] and done == [0.0, 0.0, 0.05, 0.05, 0.0]
    assert after == ran  # once per step run, never for a repeated notice
    upstream.destroy_node()
    stage.destroy_node()


class _Notices:
    """A node stand-in for StepMaster: keeps the step times it publishes."""

    def __init__(self):
        self.sent: list[float] = []

    def create_publisher(self, msg_type, topic, qos_profile):
        return self

    def publish(self, msg):
        self.sent.append(cv.time_from_msg(msg.stamp))


def test_the_sim_renotices_only_until_the_chain_has_answered_once():
    node = _Notices()
    master = StepMaster(node, 'sim/step_done', timeout=5.0, renotice=1.0)
    master.notify(0.0, now=0.0)
    master.begin({0, 1}, now=0.0)
    assert not master.ready(0.5) and node.sent == [0.0]
    assert not master.ready(1.5) and node.sent == [0.0, 0.0]  # discovery: noticed again
    assert not master.answered(0) and master.answered(1) and master.ready(1.6)
    master.notify(0.05, now=2.0)
    master.begin({0, 1}, now=2.0)
    for now in (3.5, 5.0, 6.9):  # a slow step once all were found: waited for, not repeated
        assert not master.ready(now)
    assert node.sent == [0.0, 0.0, 0.05] and master.timeouts == 0
    assert master.ready(7.1) and master.timeouts == 1 and master.timed_out == [(0.05, [0, 1])]


@pytest.mark.parametrize('first_timeout, first_ready', [(0.0, 5.0), (3.0, 5.0), (30.0, 30.0)])
def test_the_first_step_waits_the_longer_of_its_timeouts_and_the_others_the_lockstep_one(
        first_timeout, first_ready):
    master = StepMaster(_Notices(), 'sim/step_done', timeout=5.0, first_timeout=first_timeout)
    master.notify(0.0, now=0.0)
    master.begin({0, 1}, now=0.0, warm_up=True)  # the run's first step: the stages' warm-up
    assert not master.ready(first_ready - 0.01) and master.timeouts == 0
    assert master.ready(first_ready + 0.01) and master.timed_out == [(0.0, [0, 1])]
    for k in (1, 2):  # the steps after it (timed out or not) wait timeout alone
        start = 100.0 * k
        master.notify(0.05 * k, now=start)
        master.begin({0, 1}, now=start)
        assert not master.ready(start + 4.99)
        assert master.ready(start + 5.01) and master.timeouts == 1 + k


def test_a_first_step_waited_for_mid_run_is_no_warm_up():
    # Lockstep switched on mid-run (the sim stepped free before): its first step waited for
    # waits the lockstep timeout, not first_timeout.
    master = StepMaster(_Notices(), 'sim/step_done', timeout=5.0, first_timeout=120.0)
    for k in range(600):
        master.notify(0.05 * k, now=float(k))
    master.notify(30.0, now=1000.0)
    master.begin({0, 1, 2}, now=1000.0)
    assert not master.ready(1004.99) and master.ready(1005.01) and master.timeouts == 1


@pytest.mark.parametrize('counts', [{}, {'pursuer_0/odom': 1}, {'a': 3, 'b/c': 12, 'd': 0},
                                    {f'pursuer_{i}/detections': i + 1 for i in range(20)}])
def test_a_manifest_reads_back_what_was_written(counts):
    notice = step_done(1.25, counts)
    assert cv.time_from_msg(notice.stamp) == 1.25
    assert parse_manifest(notice.frame_id) == {k: n for k, n in counts.items() if n > 0}


@pytest.mark.parametrize('text', ['', 'map', 'a=', '=3', 'a=-1', 'a=1.5', 'a=x', 'a=9999999',
                                  '  \t '])
def test_a_notice_without_a_readable_manifest_asks_for_nothing(text):
    assert parse_manifest(text) == {}
    assert parse_manifest(text + ' b=2') == {'b': 2}


@pytest.mark.ros
@pytest.mark.parametrize('executor', EXECUTORS)
def test_gate_waits_for_what_the_manifest_lists_and_passes_it_on(ros_context, executor):
    """A notice overtaking its step's data (a cut link, resent writer by writer) waits.

    The stage runs the step once every message its manifest lists for the topics the stage
    reads has come, whenever that is; topics it does not read are not waited for. Its own
    notice lists the upstream's messages and its own. A step whose messages never come is
    run when a newer notice arrives (the sim gave up waiting), counted as incomplete.
    """
    upstream = Node('upstream', context=ros_context)
    data = upstream.create_publisher(PointStamped, 'a', qos.SENSOR_STREAM)
    notice = upstream.create_publisher(Header, 'up/step_done', qos.LOCKSTEP)
    stage = Node('stage', context=ros_context)
    taken: list[float] = []
    seen_at_step: list[tuple[float, int]] = []
    outputs: dict[str, int] = {'out': 0}

    def on_step(t):
        seen_at_step.append((t, len(taken)))
        outputs['out'] += 2  # what the stage published in the step
    gate = StepGate(stage, 'up/step_done', 'stage/step_done', on_step)
    gate.count_outputs(outputs)
    stage.create_subscription(PointStamped, 'a', gate.counted(
        lambda m: taken.append(cv.time_from_msg(m.header.stamp)), 'a'), qos.SENSOR_STREAM)
    done: list[Header] = []
    upstream.create_subscription(Header, 'stage/step_done', done.append, qos.LOCKSTEP)
    ex = executor(context=ros_context)
    ex.add_node(upstream)
    ex.add_node(stage)
    assert spin_until(ex, lambda: data.get_subscription_count() and
                      notice.get_subscription_count() and
                      stage.count_subscribers('stage/step_done'), timeout=10.0)

    # The first step is never held (a restarted node may have missed its data).
    notice.publish(step_done(0.0, {'a': 1}))
    assert spin_until(ex, lambda: done, timeout=5.0)
    assert seen_at_step == [(0.0, 0)]

    notice.publish(step_done(0.05, {'a': 2, 'unread': 5}))  # before its two messages
    spin_until(ex, lambda: False, timeout=0.5)
    data.publish(PointStamped(header=step_done(0.05)))
    spin_until(ex, lambda: False, timeout=0.5)
    assert len(seen_at_step) == 1, 'ran without the second message'
    data.publish(PointStamped(header=step_done(0.05)))
    assert spin_until(ex, lambda: len(done) == 2, timeout=5.0)
    assert seen_at_step[1] == (0.05, 2)
    assert parse_manifest(done[1].frame_id) == {'a': 2, 'unread': 5, 'out': 2}

    # Its message never comes; the sim steps on: a later stamp runs it as it is.
    notice.publish(step_done(0.1, {'a': 1}))
    spin_until(ex, lambda: False, timeout=0.5)
    assert len(done) == 2
    data.publish(PointStamped(header=step_done(0.15)))
    notice.publish(step_done(0.15, {'a': 1}))
    assert spin_until(ex, lambda: len(done) == 4, timeout=5.0)
    assert seen_at_step[2:] == [(0.1, 2), (pytest.approx(0.15), 3)]
    # Its message never comes, nor stamped data: the next notice runs it as it is.
    notice.publish(step_done(0.2, {'a': 1}))
    spin_until(ex, lambda: False, timeout=0.5)
    notice.publish(step_done(0.25))
    assert spin_until(ex, lambda: len(done) == 6, timeout=5.0)
    assert [t for t, _ in seen_at_step] == pytest.approx([0.0, 0.05, 0.1, 0.15, 0.2, 0.25])
    assert gate.incomplete == 2 and gate.steps_run == 6
    assert gate.waited == 1  # 0.05, whose data came after its notice
    upstream.destroy_node()
    stage.destroy_node()
