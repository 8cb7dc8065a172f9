"""exo_core.interfaces against the .msg files: the enums carry the messages' constants."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from exo_core import interfaces
from exo_core.interfaces import ControlStatus, GaitEvent, GaitPhase, Mode

MSG = Path(__file__).resolve().parents[2] / "src" / "exo_msgs" / "msg"
CONSTANT = re.compile(r"^\s*uint8\s+([A-Z_]+)\s*=\s*(\d+)", re.M)


def constants(msg: str, prefix: str) -> dict[str, int]:
    text = (MSG / f"{msg}.msg").read_text()
    return {n[len(prefix) :]: int(v) for n, v in CONSTANT.findall(text) if n.startswith(prefix)}


@pytest.mark.parametrize(
    ("enum", "msg", "prefix"),
    [
        (Mode, "SupervisorState", "MODE_"),
        (ControlStatus, "JointTorqueCommand", "STATUS_"),
        (GaitPhase, "GaitPhase", "PHASE_"),
        (GaitEvent, "GaitPhase", "EVENT_"),
    ],
)
def test_enum_matches_the_message_constants(enum: type, msg: str, prefix: str) -> None:
    assert {m.name: int(m.value) for m in enum} == constants(msg, prefix)  # type: ignore[attr-defined]


def test_topics_and_services_are_absolute_names() -> None:
    names = [t.name for t in interfaces.GRAPH_TOPICS.values()]
    names += [
        v
        for k, v in vars(interfaces).items()
        if k.isupper() and isinstance(v, str) and not k.startswith(("DIAG_", "ROLE_"))
    ]
    for name in names:
        assert name.startswith(("/", "~/")), name
        assert " " not in name
    assert set(interfaces.GRAPH_TOPICS) == {t.name for t in interfaces.GRAPH_TOPICS.values()}
