"""The DDS environment every process of the graph runs with (no ROS import).

`config/dds/loopback.env` is the one definition of the loopback-only configuration: the
shell set-up (ros_ws/env.sh), the bringup and the test harness all read it from here, so
no node is ever started with another transport by accident.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from exo_core.errors import ConfigError

#: Domain IDs a test run may pick (ROS 2 allows 0-101 with the default port mapping;
#: 0 is left to interactive use).
TEST_DOMAIN_RANGE = range(1, 101)


def repo_root() -> Path:
    """The repository (or install share) directory holding `config/`.

    `EXO_ROOT` wins (set by ros_ws/env.sh); otherwise the source tree this module sits in
    (the workspace is built with --symlink-install), then the installed share directory.
    """
    env = os.environ.get("EXO_ROOT")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "config" / "dds" / "loopback.env").is_file():
            return parent
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        share = Path(prefix) / "share" / "exo_control"
        if (share / "config" / "dds" / "loopback.env").is_file():
            return share
    raise ConfigError(
        "cannot find config/dds/loopback.env: set EXO_ROOT to the repository or source "
        "ros_ws/env.sh"
    )


def config_dir() -> Path:
    """The `config/` directory (robots, scenarios, params, dds)."""
    return repo_root() / "config"


def read_env_file(path: Path) -> dict[str, str | None]:
    """Parse a KEY=VALUE file; an empty value means "unset this variable".

    Values ending in `.xml` are paths relative to the file's folder and come back absolute.
    """
    if not path.is_file():
        raise ConfigError(f"DDS environment file {path} does not exist")
    result: dict[str, str | None] = {}
    for lineno, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        key, sep, value = line.partition("=")
        if not sep or not key.isidentifier():
            raise ConfigError(f"{path}:{lineno}: expected KEY=VALUE, got {raw!r}")
        if not value:
            result[key] = None
        elif value.endswith(".xml"):
            result[key] = str((path.parent / value).resolve())
        else:
            result[key] = value
    return result


def dds_environment(
    profile: str = "loopback",
    domain_id: int | None = None,
    base: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """A full process environment using the named DDS profile (`loopback` or `network`).

    Args:
        profile: name of `config/dds/<profile>.env`.
        domain_id: ROS_DOMAIN_ID to set; None keeps the base environment's.
        base: environment to start from (default: this process's).

    Returns:
        The environment for subprocesses.
    """
    env = dict(os.environ if base is None else base)
    for key, value in read_env_file(config_dir() / "dds" / f"{profile}.env").items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    if domain_id is not None:
        if domain_id not in range(0, 233):
            raise ConfigError(f"ROS_DOMAIN_ID {domain_id} is outside 0..232")
        env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def apply_to_current_process(profile: str = "loopback", domain_id: int | None = None) -> None:
    """Set the DDS environment in this process (before `rclpy.init`)."""
    env = dds_environment(profile, domain_id)
    for key in list(os.environ):
        if key not in env:
            del os.environ[key]
    os.environ.update(env)
