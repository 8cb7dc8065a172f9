"""A rosbags typestore that knows exo_msgs (no ROS import).

The .msg files are read from the installed share directory of exo_msgs (through
AMENT_PREFIX_PATH) or from the source tree, so a bag written with this typestore embeds
the same definitions (and RIHS01 hashes) rosidl generated. The recorder, the analysis and
the tests all build their typestore here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from exo_core.errors import ConfigError

EXO_MSGS_PACKAGE = "exo_msgs"


def find_msg_dirs(repo_root: Path | None = None) -> list[Path]:
    """List the directories that may hold the exo_msgs ``.msg`` files, best first.

    Installed share directories come first (``$AMENT_PREFIX_PATH``: each prefix, and each
    isolated package prefix below it), then the source tree ``src/exo_msgs/msg``.

    Args:
        repo_root: Repository root; by default the one this file sits in.

    Returns:
        Existing directories that contain at least one ``.msg`` file.
    """
    candidates: list[Path] = []
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        base = Path(prefix)
        candidates.append(base / "share" / EXO_MSGS_PACKAGE / "msg")
        candidates.extend(sorted(base.glob(f"*/share/{EXO_MSGS_PACKAGE}/msg")))
    root = repo_root if repo_root is not None else Path(__file__).resolve().parents[4]
    candidates.append(root / "src" / EXO_MSGS_PACKAGE / "msg")
    found: list[Path] = []
    for cand in candidates:
        if cand.is_dir() and any(cand.glob("*.msg")) and cand not in found:
            found.append(cand)
    return found


def exo_typestore(msg_dirs: Sequence[Path | str] | None = None) -> Typestore:
    """Build a ROS 2 Jazzy typestore with the exo_msgs messages registered.

    Args:
        msg_dirs: Directories with ``.msg`` files, searched in order; the first that
            exists is used. By default `find_msg_dirs`.

    Returns:
        The typestore.

    Raises:
        ConfigError: No directory with exo_msgs ``.msg`` files, or a file that does
            not parse.
    """
    dirs = [Path(d) for d in msg_dirs] if msg_dirs is not None else find_msg_dirs()
    msg_dir = next((d for d in dirs if d.is_dir() and any(d.glob("*.msg"))), None)
    if msg_dir is None:
        searched = ", ".join(str(d) for d in dirs) or "nothing (AMENT_PREFIX_PATH empty)"
        msg = f"no exo_msgs .msg files found; searched {searched}"
        raise ConfigError(msg)
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(msg_dir.glob("*.msg")):
        name = f"{EXO_MSGS_PACKAGE}/msg/{path.stem}"
        try:
            types.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
        except (OSError, TypesysError, ValueError) as exc:
            msg = f"cannot parse {path}: {exc}"
            raise ConfigError(msg) from None
    try:
        store.register(types)
    except TypesysError as exc:
        msg = f"cannot register exo_msgs from {msg_dir}: {exc}"
        raise ConfigError(msg) from None
    return store
