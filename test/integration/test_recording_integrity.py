"""A recorded lockstep run is complete from its first sample, even with a stalled recorder.

The bringup starts the recorder first and opens the driver's start gate only once every
recorded publisher has matched it; loop writers keep every sample (KEEP_ALL) for the
recorder's KEEP_ALL readers, so a recorder stopped with SIGSTOP holds the simulation
back instead of losing samples. Checked from the bag against the publishers' own counts
(`publisher_counts.yaml`, taken from each node's `~/topic_status`) and the recorder's
sequence numbers (`recording_summary.yaml`).
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from .test_closed_loop import read_loop

pytestmark = pytest.mark.integration


def _pid(bringup: Any, name: str) -> int:
    return next(p.popen.pid for p in bringup.group.processes if p.spec.name == name)


def _walk(ros_env: dict[str, str], run_dir: Path, stall_s: float) -> dict[str, Any]:
    """A short lockstep WALK; the recorder is stopped for `stall_s` once the walk runs."""
    from exo_control.bringup.run import Bringup, RunOptions

    options = RunOptions(
        scenario="walk",
        duration_s=3.0,
        run_dir=run_dir,
        analyze=False,
        domain_id=int(ros_env["ROS_DOMAIN_ID"]),
        scenario_timeout_s=300,
    )
    stalled: dict[str, Any] = {}
    with Bringup(options) as bringup:
        bringup.start()
        pid = _pid(bringup, "bag_recorder")
        probe = bringup.probe
        assert probe is not None

        def stall() -> None:
            # Once the supervisor walks (its state says so), stop the recorder.
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                state = probe.last_state
                if state is not None and state.mode == 3:
                    break
                time.sleep(0.01)
            before = probe.last_state.header.stamp.sec if probe.last_state else None
            os.kill(pid, signal.SIGSTOP)
            stalled["stopped_at"] = before
            time.sleep(stall_s)
            os.kill(pid, signal.SIGCONT)
            stalled["done"] = True

        thread = threading.Thread(target=stall, daemon=True) if stall_s > 0 else None
        if thread is not None:
            thread.start()
        ended = bringup.run_scenario()
        if thread is not None:
            thread.join(timeout=stall_s + 70)
    assert bringup.group.exit_codes and all(c == 0 for c in bringup.group.exit_codes.values())
    bag = bringup.bag_path
    assert bag is not None
    return {
        "ended": ended,
        "problems": bringup.recording_problems,
        "published": bringup.published,
        "stalled": stalled,
        "bag": bag,
        "summary": yaml.safe_load((bag / "recording_summary.yaml").read_text()),
        "counts": yaml.safe_load((bag / "publisher_counts.yaml").read_text()),
        "data": read_loop(bag),
    }


@pytest.mark.parametrize("stall_s", [0.0, 1.0, 3.0])
def test_recording_is_complete_from_the_first_sample(
    ros_env: dict[str, str], rclpy_context: None, tmp_path: Path, stall_s: float
) -> None:
    run = _walk(ros_env, tmp_path / "run", stall_s)
    if stall_s:
        assert run["stalled"].get("done"), "the recorder was never stalled"
    assert run["problems"] == []
    data, published = run["data"], run["published"]
    states = np.array(sorted(data["state"]))
    # The first recorded state is the driver's first: simulated time 0, sequence number 1.
    assert states[0] == 0
    topics = run["summary"]["topics"]
    for topic in ("/exo/joint_states", "/exo/joint_reference", "/exo/joint_torque_command"):
        seq = topics[topic]["sequence"]
        assert seq["first"] == 1 and seq["missing"] == 0, (topic, seq)
        assert topics[topic]["received"] == published[topic], topic
    # Every period from the first to the last, each with its reference and its command.
    assert np.all(np.diff(states) == 1_000_000)
    assert len(states) == published["/exo/joint_states"]
    assert set(data["cmd"]) == set(data["state"])
    assert set(data["ref_all"]) == set(data["state"])
    assert run["counts"]["published"] == published
