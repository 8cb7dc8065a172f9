"""Message types for decoding a bag: this tree's exo_msgs, or the bag's own definitions.

Invariants:

* `exo_typestore` is the ROS 2 Jazzy typestore with exo_msgs registered from their
  ``.msg`` files (`exo_control.recording.typestore`); a missing or unparsable directory raises
  `AnalysisError`.
* `store_for_connection` decodes a connection with the definition it was recorded with:
  the given store when it knows the type with the recorded RIHS01 hash (or the bag
  recorded none, or the hash cannot be computed), otherwise a store built from the
  definition stored in the bag (the given store again when the bag stores none and the
  type is known; an error when it is not).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rosbags.interfaces import Connection
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from exo_control.errors import AnalysisError
from exo_control.recording import typestore
from exo_core.errors import ConfigError

find_msg_dirs = typestore.find_msg_dirs


def exo_typestore(msg_dirs: Sequence[Path | str] | None = None) -> Typestore:
    """The ROS 2 Jazzy typestore with exo_msgs registered (`exo_control.recording.typestore`).

    Raises:
        AnalysisError: No directory with exo_msgs ``.msg`` files, or one that does not parse.
    """
    try:
        return typestore.exo_typestore(msg_dirs)
    except ConfigError as exc:
        raise AnalysisError(str(exc)) from None


def store_for_connection(base: Typestore, conn: Connection) -> Typestore:
    """Return a typestore that decodes `conn`: `base`, or one built from the bag's msgdef.

    The bag's own definition wins when the type is unknown to `base` or its RIHS01 hash
    differs from the one recorded (the bag was recorded with another exo_msgs version).

    Raises:
        AnalysisError: The type is unknown and the bag carries no usable definition.
    """
    known = conn.msgtype in base.fielddefs
    if known and (not conn.digest or _rihs01(base, conn.msgtype) in {None, conn.digest}):
        return base
    text = conn.msgdef.data if conn.msgdef is not None else ""
    if not text:
        if known:
            return base
        msg = f"type {conn.msgtype} of {conn.topic} is unknown and the bag holds no definition"
        raise AnalysisError(msg)
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        store.register(get_types_from_msg(text, conn.msgtype))
    except (TypesysError, ValueError) as exc:
        msg = f"cannot use the definition of {conn.msgtype} stored in the bag: {exc}"
        raise AnalysisError(msg) from None
    return store


def _rihs01(store: Typestore, msgtype: str) -> str | None:
    try:
        return store.hash_rihs01(msgtype)
    except (TypesysError, KeyError, ValueError):
        return None
