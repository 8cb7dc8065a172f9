"""A rosbags typestore that knows exo_msgs (no ROS import).

The .msg files are read from the installed share directory of exo_msgs (through
AMENT_PREFIX_PATH) or from the source tree, so a bag written with this typestore embeds
the same definitions (and RIHS01 hashes) rosidl generated.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from functools import lru_cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from exo_control.errors import ConfigError


def exo_msgs_dirs() -> list[Path]:
    """Candidate `msg/` folders of exo_msgs, installed first, then the source tree."""
    dirs = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share" / "exo_msgs" / "msg")
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "src" / "exo_msgs" / "msg"
        if candidate.is_dir():
            dirs.append(candidate)
            break
    return dirs


@lru_cache(maxsize=4)
def _cached(msg_dirs: tuple[Path, ...]) -> Typestore:
    store = get_typestore(Stores.ROS2_JAZZY)
    for folder in msg_dirs:
        files = sorted(folder.glob("*.msg"))
        if not files:
            continue
        types = {}
        for path in files:
            types.update(get_types_from_msg(path.read_text(), f"exo_msgs/msg/{path.stem}"))
        store.register(types)
        return store
    raise ConfigError(
        "exo_msgs message definitions not found (looked in "
        + ", ".join(str(d) for d in msg_dirs)
        + "); build the workspace or pass the msg folder"
    )


def exo_typestore(msg_dirs: Iterable[Path] | None = None) -> Typestore:
    """The ROS 2 Jazzy typestore with exo_msgs registered.

    Args:
        msg_dirs: folders holding exo_msgs' .msg files; the first that has any is used.

    Raises:
        ConfigError: no folder holds the definitions.
    """
    dirs = tuple(Path(d) for d in msg_dirs) if msg_dirs is not None else tuple(exo_msgs_dirs())
    return _cached(dirs)
