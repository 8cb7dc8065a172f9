"""Pytest harness: one ROS_DOMAIN_ID per test run, the loopback DDS profile, node graphs.

Unit tests (test/unit) need none of this. Integration tests (test/integration) start the
installed executables through the same process-group and graph-probe code the bringup
uses, and wait on the graph with deadlines, never a fixed sleep.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
LOCK_DIR = Path(os.environ.get("EXO_TEST_LOCK_DIR", "/tmp"))


def _claim_domain_id() -> tuple[int, Any]:
    """A ROS_DOMAIN_ID no other test run on this machine holds (a flock per id)."""
    from exo_control.bringup.dds_env import TEST_DOMAIN_RANGE

    forced = os.environ.get("EXO_TEST_DOMAIN_ID")
    ids = list(TEST_DOMAIN_RANGE)
    start = os.getpid() % len(ids)
    order = [int(forced)] if forced else ids[start:] + ids[:start]
    for domain in order:
        handle = (LOCK_DIR / f"exo_ros_domain_{domain}.lock").open("w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError("every test ROS_DOMAIN_ID is held by another run")


@pytest.fixture(scope="session")
def ros_domain() -> Iterator[int]:
    """This run's domain id; the lock is held until the session ends."""
    domain, handle = _claim_domain_id()
    yield domain
    handle.close()


@pytest.fixture(scope="session")
def ros_env(ros_domain: int, tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The environment for nodes of this run: loopback DDS profile, own domain, own ROS_HOME.

    The test process itself gets the same settings before rclpy is initialised.
    """
    from exo_control.bringup import dds_env

    install = ROOT / "ros_ws" / "install"
    if not (install / "setup.bash").is_file():
        pytest.fail(
            "ros_ws/install is missing: run ros_ws/setup.sh (the README's test command does)"
        )
    if "exo_msgs" not in os.environ.get("AMENT_PREFIX_PATH", ""):
        pytest.fail("the workspace is not sourced: source ros_ws/env.sh before pytest")
    ros_home = tmp_path_factory.mktemp("ros_home")
    os.environ["ROS_HOME"] = str(ros_home)
    dds_env.apply_to_current_process("loopback", ros_domain)
    return dict(os.environ)


@pytest.fixture(scope="session")
def rclpy_context(ros_env: dict[str, str]) -> Iterator[None]:
    """rclpy initialised once for the session, on the run's domain."""
    import rclpy

    rclpy.init(args=[])
    yield
    rclpy.try_shutdown()


@pytest.fixture()
def probe(rclpy_context: None) -> Iterator[Any]:
    """A graph probe node (the bringup's), destroyed after the test."""
    from exo_control.bringup.run import GraphProbe

    p = GraphProbe(name=f"test_probe_{os.getpid()}")
    yield p
    p.close()


@pytest.fixture()
def group(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Any]:
    """A process group whose nodes are stopped (and exit codes kept) after the test."""
    from exo_control.bringup.process_group import ProcessGroup

    g = ProcessGroup(ros_env, log_dir=tmp_path / "logs", sigint_timeout_s=5.0)
    yield g
    g.stop()
