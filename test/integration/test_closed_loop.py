"""The whole graph over DDS reproduces Figure 13F of Sarajchi & Sirlantzis (lockstep).

sle_paper.yaml + paper_step.yaml: at the end of each 3 s segment |q_ref - q| < 1e-6 rad on
every joint, and the steady torque equals G(q_ref) of the model within 1e-6 N·m. The run
is recorded by the bag recorder and read back from the bag, as a user would.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from . import fault_cases

pytestmark = pytest.mark.integration


def read_loop(bag: Path) -> dict[str, dict[int, Any]]:
    """Joint states, references and commands of a bag, keyed by the state stamp (ns)."""
    from rosbags.rosbag2 import Reader

    from exo_control.recording.typestore import exo_typestore

    store = exo_typestore()
    out: dict[str, dict[int, Any]] = {
        "state": {}, "applied": {}, "ref": {}, "ref_all": {}, "cmd": {}, "sup": {}
    }  # fmt: skip
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/exo/joint_states":
                out["state"][_ns(msg.header.stamp)] = np.array(msg.position)
                out["applied"][_ns(msg.header.stamp)] = np.array(msg.effort)
            elif conn.topic == "/exo/joint_reference":
                out["ref_all"][_ns(msg.header.stamp)] = np.array(msg.position)
                if len(msg.position):
                    out["ref"][_ns(msg.header.stamp)] = np.array(msg.position)
            elif conn.topic == "/exo/joint_torque_command":
                out["cmd"][_ns(msg.state_stamp)] = (np.array(msg.effort), msg.status)
            elif conn.topic == "/exo/supervisor_state":
                out["sup"][_ns(msg.header.stamp)] = msg
    return out


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@pytest.fixture(scope="module")
def paper_run(
    ros_env: dict[str, str], rclpy_context: None, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    from exo_control.bringup.run import Bringup, RunOptions

    run_dir = tmp_path_factory.mktemp("paper_step")
    options = RunOptions(
        robot="sle_paper",
        scenario="paper_step",
        control_mode="lockstep",
        run_dir=run_dir,
        record=True,
        analyze=False,
        domain_id=int(ros_env["ROS_DOMAIN_ID"]),
        scenario_timeout_s=600,
    )
    with Bringup(options) as bringup:
        bringup.start()
        ended = bringup.run_scenario()
        bag = bringup.bag_path
    assert bringup.group.exit_codes and all(c == 0 for c in bringup.group.exit_codes.values()), (
        bringup.group.exit_codes
    )
    assert bag is not None
    return {
        "ended": ended,
        "bag": bag,
        "data": read_loop(bag),
        "problems": bringup.recording_problems,
    }


def segment_ends(ref: dict[int, Any], cmd: dict[int, Any]) -> list[int]:
    """State stamps of the last commanded sample of each constant-reference segment."""
    stamps = sorted(set(ref) & set(cmd))
    ends = [a for a, b in itertools.pairwise(stamps) if np.any(np.abs(ref[b] - ref[a]) > 1e-12)]
    return [*ends, stamps[-1]]


def test_scenario_ends_in_hold(paper_run: dict[str, Any]) -> None:
    assert paper_run["ended"].startswith("HOLD")


def test_figure_13f_error_and_steady_torque(paper_run: dict[str, Any]) -> None:
    from exo_core.robot import LegModel, load_robot

    data = paper_run["data"]
    model = LegModel(load_robot(Path(__file__).parents[2] / "config/robots/sle_paper.yaml"))
    targets = np.radians([[20.0, -40.0, 10.0], [-10.0, -5.0, -5.0]])
    checked = 0
    for stamp in segment_ends(data["ref"], data["cmd"]):
        q_ref = data["ref"][stamp]
        if not any(np.allclose(q_ref, t, atol=1e-12) for t in targets):
            continue  # the settle at q = 0 before the first step
        q = data["state"][stamp]
        torque, status = data["cmd"][stamp]
        assert np.max(np.abs(q_ref - q)) < 1e-6, (stamp, q_ref - q)
        assert np.max(np.abs(torque - model.gravity(q_ref))) < 1e-6, (stamp, torque)
        assert status == 0  # ACTIVE: full PD + gravity
        checked += 1
    assert checked == 4, "two cycles of two 3 s steps"


def test_loop_is_lockstep(paper_run: dict[str, Any]) -> None:
    """Every state from the driver's first has exactly one command; 1 ms a period."""
    data = paper_run["data"]
    stamps = np.array(sorted(data["state"]))
    assert stamps[0] == 0, "the bag starts with the driver's first state"
    assert np.all(np.diff(stamps) == 1_000_000)
    assert set(data["cmd"]) == set(data["state"])
    assert set(data["ref_all"]) == set(data["state"])
    assert paper_run["problems"] == []


def test_driver_applies_the_controllers_torque_bit_for_bit(paper_run: dict[str, Any]) -> None:
    """The driver closes the joint-level law on the state the command was computed from:
    the torque it applies (the next state's effort) is the controller's, to the bit, but
    where that changes faster than the joint guard's rate limit (3000 N·m/s: 3 N·m a
    period; the step test's deliberate jumps): there it is the last applied torque moved
    by exactly the limit toward the controller's."""
    data = paper_run["data"]
    period = 1_000_000
    step_nm = 3000.0 * period * 1e-9
    compared = limited = 0
    previous = np.zeros(3)
    for stamp, (torque, _status) in sorted(data["cmd"].items()):
        applied = data["applied"].get(stamp + period)
        if applied is None:
            continue  # the last command: its period ended the run
        change = np.asarray(torque) - previous
        fast = np.abs(change) > step_nm
        expected = np.where(fast, previous + np.sign(change) * step_nm, torque)
        np.testing.assert_allclose(applied, expected, rtol=0, atol=1e-12, err_msg=str(stamp))
        np.testing.assert_array_equal(applied[~fast], np.asarray(torque)[~fast])  # to the bit
        limited += int(fast.any())
        previous = np.asarray(applied)
        compared += 1
    assert compared >= len(data["cmd"]) - 1
    assert 0 < limited < compared / 10, limited  # the steps' first periods, only
    fault_cases.record("reference_jump", None, f"{limited} of {compared} periods rate-limited")
