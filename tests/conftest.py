"""Fixtures shared by the suite: a ROS domain of its own per test, private contexts."""

import itertools
import os
from pathlib import Path
import sys
import time
from typing import Callable

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

# Domain ids of this run: spread by process id so that parallel runs rarely share a base,
# and never reused within a run. Fast DDS accepts 0..232 on Linux.
_domains = itertools.count((os.getpid() * 7) % 100 + 1)


def next_domain() -> int:
    """Return a ROS domain id not used before in this test run."""
    return 1 + (next(_domains) % 230)


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """Give the test its own ROS domain, also for the processes it starts."""
    domain = next_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain


@pytest.fixture
def ros_context(ros_domain: int):
    """Yield a private, initialised rclpy Context in the test's own domain."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    ctx.try_shutdown()


def spin_until(executor, condition: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` wall seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.01)
    return condition()


def subprocess_env(domain: int, tmp_path: Path) -> dict:
    """Return the environment for processes a test starts: its domain, its log folder."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               ROS_LOG_DIR=str(tmp_path / 'ros_log'), PYTHONUNBUFFERED='1')
    return env
