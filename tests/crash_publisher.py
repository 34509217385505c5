"""The publisher of test_bag_crash, in a process of its own.

Usage: ``crash_publisher.py TOPIC RECORDERS SECONDS LOG PROGRESS``. Publishes std_msgs/Header
at 200 Hz on TOPIC (stamp: the wall time, frame_id: a count). Once the RECORDERS recorders,
nodes ``crash_recorder_<k>`` in namespaces ``/crash_<k>``, are in the graph and every
subscription to TOPIC is matched, it prints ``subscribed <wall time>`` and goes on for SECONDS
more; then it writes ``<count> <wall time>`` for every message sent to LOG, and ``<k> <stamp>
<wall time>`` for every ``recorder/progress`` of recorder k it took to PROGRESS, and exits.

Why the names: a recorder of another run that shares the domain (a machine's other work)
subscribes to every topic, this one too; counted, it lets the test start before its own
recorders are all matched, and the messages they miss are then "lost" (tried: a foreign
recorder started first made the old count print at once, before ours had started).

Why the progress: TOPIC ends in ``sim/step_done``, whose messages a recorder acknowledges on
its ``recorder/progress`` once it has handed them to its bag. That is what the test holds the
bag to: the messages written up to its flush margin before the kill, not those a recorder
starved of CPU on a loaded machine had not yet taken (they were once "lost" at 1.5-2 s).

Why a process and not a node in pytest's: the recorders it talks to are killed with SIGKILL
while matched over shared memory, and once (CI, session 10) Fast DDS crashed the pytest
process in the teardown that followed (a segfault in ``destroy_node``), ending the whole
suite. Here such a crash would end only this process, and its logs are written before.
"""

import faulthandler
import os
import sys
import time


def main() -> int:
    from builtin_interfaces.msg import Time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Header

    from mp_msgs_py import names, qos

    topic, recorders, seconds, log, progress_log = sys.argv[1], int(sys.argv[2]), \
        float(sys.argv[3]), sys.argv[4], sys.argv[5]
    rclpy.init()
    node = Node('crash_publisher')
    pub = node.create_publisher(Header, topic, 100)
    sent: list[tuple[int, float]] = []
    progress: list[tuple[int, float, float]] = []

    def _on_tick() -> None:
        now = time.time()
        sec = int(now)
        pub.publish(Header(frame_id=str(len(sent)),
                           stamp=Time(sec=sec, nanosec=int((now - sec) * 1e9))))
        sent.append((len(sent), now))

    for k in range(recorders):
        node.create_subscription(
            Header, f'/crash_{k}/{names.RECORDER_PROGRESS}',
            lambda msg, k=k: progress.append(
                (k, msg.stamp.sec + msg.stamp.nanosec * 1e-9, time.time())), qos.LOCKSTEP)
    node.create_timer(0.005, _on_tick)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 60.0  # the recorders' start, on a loaded machine

    def ready() -> tuple[int, int, int]:
        """Return (ours in the graph, all in the graph, matched)."""
        infos = node.get_subscriptions_info_by_topic(topic)
        ours = sum(1 for i in infos if i.node_name.startswith('crash_recorder_'))
        return ours, len(infos), pub.get_subscription_count()

    while True:
        ours, every, matched = ready()
        if ours >= recorders and matched >= every:
            break
        if time.monotonic() > deadline:
            print(f'only {ours} of {recorders} subscribed ({matched} of {every} matched)',
                  flush=True)
            return 1
        executor.spin_once(timeout_sec=0.01)
    print(f'subscribed {time.time()!r}', flush=True)
    end = time.monotonic() + seconds
    # Where it hangs, if it does (once in CI, session 20, before its logs; its stderr is the
    # test's failure message): every thread's stack, 30 s past the end, from a thread of
    # faulthandler's own that does not need the interpreter.
    faulthandler.dump_traceback_later(seconds + 30.0, exit=False)
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    for path, rows in ((progress_log, [f'{k} {s!r} {at!r}\n' for k, s, at in progress]),
                       (log, [f'{n} {at!r}\n' for n, at in sent])):  # the log last: done
        with open(path, 'w') as f:
            f.writelines(rows)
            f.flush()
            os.fsync(f.fileno())
    print('logged', flush=True)
    faulthandler.cancel_dump_traceback_later()
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
