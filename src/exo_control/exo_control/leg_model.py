"""Coupled child + exoskeleton leg: robot file, rigid-body dynamics, kinematics, URDF.

The sagittal three-link model (thigh, shank, foot; joints hip, knee, ankle) of
Sarajchi & Sirlantzis (2023), "Design and Control of a Single-Leg Exoskeleton with
Gravity Compensation for Children with Unilateral Cerebral Palsy", Sensors 23:6103
(cited below as "the paper"). Frames follow Table 3 and Figure 4 (docs/CONVENTIONS.md):
base x anterior, y up, joint axes along z, frame offsets -pi/2, 0, +pi/2, so q = 0 is
the leg hanging straight with the foot horizontal; knee flexion is negative.

* :func:`load_robot` reads and validates a robot file (schema in config/robots/README.md)
  into frozen dataclasses; :func:`dump_robot_yaml` writes one back.
* :class:`LegModel` builds the pinocchio models once and evaluates G, M, C, Mdot, forward
  and inverse dynamics and energies, on the hanging (swing) or inverted (stance) chain,
  always in the joint coordinates q = (hip, knee, ankle).
* :meth:`LegModel.forward_kinematics` and :meth:`LegModel.inverse_kinematics` are Eqs. 4-6
  and 7-14 of the paper.
* :func:`write_urdf` exports the robot for standard tools; ``python -m
  exo_control.leg_model urdf ROBOT.yaml`` prints it.
"""

from __future__ import annotations

import argparse
import enum
import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, NamedTuple, NoReturn

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import yaml

from exo_control.errors import ConfigError, KinematicsError, ModelError

FloatArray = npt.NDArray[np.float64]

SCHEMA_VERSION: Final = 1
"""Version of the robot-file schema this module reads and writes."""

JOINT_NAMES: Final = ("hip", "knee", "ankle")
"""Joint names, in the order of q everywhere (docs/CONVENTIONS.md)."""

LINK_NAMES: Final = ("thigh", "shank", "foot")
"""Link moved by each joint, same order as :data:`JOINT_NAMES`."""

FRAME_OFFSETS_RAD: Final = (-math.pi / 2.0, 0.0, math.pi / 2.0)
"""Constant offsets of the D-H joint angles, Table 3: theta1 - pi/2, theta2, theta3 + pi/2."""

_NAME_PATTERN: Final = re.compile(r"[A-Za-z][A-Za-z0-9_\-]*")
_IK_COS_TOLERANCE: Final = 1e-9  # |cos(theta2)| excess accepted as rounding (Eq. 10)
_ROM_TOLERANCE_RAD: Final = 1e-9  # slack of the IK range-of-motion check


# --------------------------------------------------------------------------------------
# Robot specification


@dataclass(frozen=True)
class BodySpec:
    """Inertial parameters of one rigid body in its link frame (planar model).

    Attributes:
        mass_kg: Mass.
        com_m: Centre of mass (x, y) in the link frame: origin at the link's proximal
            joint, x along the link towards the next joint (paper: a_i / 2 + lcx_i, lcy_i).
        izz_kgm2: Moment of inertia about the z axis through the centre of mass.
    """

    mass_kg: float
    com_m: tuple[float, float]
    izz_kgm2: float


@dataclass(frozen=True)
class LinkSpec:
    """One link of the leg: its length and its human and exoskeleton parts.

    Attributes:
        name: ``thigh``, ``shank`` or ``foot``.
        length_m: Joint-to-joint length a_i (for the foot: ankle to forefoot), the
            exoskeleton's length that sets the kinematics (Table 5).
        human: The child's segment carried by this link.
        exo: The exoskeleton's part of this link.
        human_length_m: The child's own segment length (Table 4, informative only).
    """

    name: str
    length_m: float
    human: BodySpec
    exo: BodySpec
    human_length_m: float | None = None

    @property
    def coupled(self) -> BodySpec:
        """The coupled human + exoskeleton body (Table 5), see :func:`combine_bodies`."""
        return combine_bodies(self.human, self.exo)


@dataclass(frozen=True)
class JointSpec:
    """Limits of one joint (Section 2.1 range of motion, Table 2 actuators).

    Attributes:
        name: ``hip``, ``knee`` or ``ankle``.
        position_min_rad: Lower end of the range of motion.
        position_max_rad: Upper end of the range of motion.
        actuator_torque_limit_nm: Peak torque of the actuator (Table 2).
        actuator_speed_limit_rad_s: Peak speed of the actuator (Table 2).
        safe_torque_limit_nm: Child-safe torque cap, at most the actuator limit; the
            controller never commands more.
    """

    name: str
    position_min_rad: float
    position_max_rad: float
    actuator_torque_limit_nm: float
    actuator_speed_limit_rad_s: float
    safe_torque_limit_nm: float


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot file.

    Attributes:
        name: Robot name (letters, digits, ``_``, ``-``), also the URDF robot name.
        description: Free text: where the numbers come from.
        gravity_mps2: Magnitude of gravity, acting along -y of the base frame.
        joints: Hip, knee, ankle limits.
        links: Thigh, shank, foot.
        source: File the spec was read from (not part of equality).
    """

    name: str
    description: str
    gravity_mps2: float
    joints: tuple[JointSpec, JointSpec, JointSpec]
    links: tuple[LinkSpec, LinkSpec, LinkSpec]
    source: str = field(default="<memory>", compare=False)

    @property
    def lengths_m(self) -> tuple[float, float, float]:
        """Link lengths (a1, a2, a3)."""
        return (self.links[0].length_m, self.links[1].length_m, self.links[2].length_m)


def combine_bodies(first: BodySpec, second: BodySpec) -> BodySpec:
    """Combine two bodies rigidly attached to the same link (Table 4 -> Table 5).

    Masses add, the centre of mass is the mass-weighted mean, and the moments of
    inertia are carried to the common centre of mass by the parallel-axis theorem.

    Args:
        first: One body (e.g. the child's segment).
        second: The other body (e.g. the exoskeleton's part).

    Returns:
        The combined body.

    Raises:
        ModelError: If the combined mass is not positive.
    """
    mass_kg = first.mass_kg + second.mass_kg
    if not mass_kg > 0.0:
        raise ModelError(f"combined mass must be positive, got {mass_kg!r} kg")
    com_x = (first.mass_kg * first.com_m[0] + second.mass_kg * second.com_m[0]) / mass_kg
    com_y = (first.mass_kg * first.com_m[1] + second.mass_kg * second.com_m[1]) / mass_kg
    izz = first.izz_kgm2 + second.izz_kgm2
    for body in (first, second):
        izz += body.mass_kg * ((body.com_m[0] - com_x) ** 2 + (body.com_m[1] - com_y) ** 2)
    return BodySpec(mass_kg=mass_kg, com_m=(com_x, com_y), izz_kgm2=izz)


def split_coupled(coupled: BodySpec, human_mass_kg: float) -> tuple[BodySpec, BodySpec]:
    """Split a coupled body into (human, exo) parts that share its centre of mass.

    Used when a robot file gives the coupled values directly (the paper's Simplified
    model, Table 5): each part keeps the coupled centre of mass and the share of Izz
    proportional to its mass, so that :func:`combine_bodies` returns the coupled body
    and gravity is split exactly in proportion to mass.

    Args:
        coupled: The coupled body.
        human_mass_kg: Mass of the child's part, 0 <= human_mass_kg <= coupled mass.

    Returns:
        ``(human, exo)``.

    Raises:
        ModelError: If the human mass is outside [0, coupled mass].
    """
    if not 0.0 <= human_mass_kg <= coupled.mass_kg:
        raise ModelError(f"human mass {human_mass_kg!r} kg outside [0, {coupled.mass_kg!r}] kg")
    exo_mass_kg = coupled.mass_kg - human_mass_kg
    share = human_mass_kg / coupled.mass_kg
    human = BodySpec(human_mass_kg, coupled.com_m, coupled.izz_kgm2 * share)
    exo = BodySpec(exo_mass_kg, coupled.com_m, coupled.izz_kgm2 * (1.0 - share))
    return human, exo


# --------------------------------------------------------------------------------------
# Robot file: reading and validation


class _Node:
    """A mapping of the robot file with its key path, to name the key in errors."""

    def __init__(self, data: object, path: str, source: str) -> None:
        self._path = path
        self._source = source
        if not isinstance(data, Mapping):
            where = path or "top level"
            raise ConfigError(f"{source}: {where}: expected a mapping, got {_kind(data)}")
        self._data: Mapping[object, object] = data

    def key(self, name: str) -> str:
        """Dotted path of ``name`` under this node."""
        return f"{self._path}.{name}" if self._path else name

    def fail(self, name: str, problem: str) -> NoReturn:
        """Raise a ConfigError naming the file and the key."""
        raise ConfigError(f"{self._source}: {self.key(name)}: {problem}")

    def has(self, name: str) -> bool:
        """Whether the key is present."""
        return name in self._data

    def check_keys(self, required: Sequence[str], optional: Sequence[str] = ()) -> None:
        """Reject unknown keys and report the first missing one."""
        allowed = set(required) | set(optional)
        for key in self._data:
            if not isinstance(key, str) or key not in allowed:
                self.fail(str(key), f"unknown key (allowed here: {', '.join(sorted(allowed))})")
        for key in required:
            if key not in self._data:
                self.fail(key, "missing")

    def child(self, name: str) -> _Node:
        """The sub-mapping under ``name``."""
        return _Node(self._data[name], self.key(name), self._source)

    def text(self, name: str) -> str:
        """A non-empty string."""
        value = self._data[name]
        if not isinstance(value, str) or not value.strip():
            self.fail(name, f"expected a non-empty string, got {_kind(value)}")
        return value

    def number(self, name: str, *, minimum: float | None = None, strict: bool = True) -> float:
        """A finite real number, optionally bounded below (strictly by default)."""
        return self._check_number(name, self._data[name], minimum, strict)

    def vector2(self, name: str) -> tuple[float, float]:
        """A list of two finite numbers."""
        value = self._data[name]
        if not isinstance(value, list) or len(value) != 2:
            self.fail(name, f"expected a list of two numbers [x, y], got {value!r}")
        return (
            self._check_number(f"{name}[0]", value[0], None, True),
            self._check_number(f"{name}[1]", value[1], None, True),
        )

    def _check_number(self, name: str, value: object, minimum: float | None, strict: bool) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            hint = ""
            if isinstance(value, str) and _looks_numeric(value):
                hint = " (YAML 1.1 reads exponents without a dot as text: write 1.0e-3)"
            self.fail(name, f"expected a number, got {_kind(value)}{hint}")
        number = float(value)
        if not math.isfinite(number):
            self.fail(name, f"must be finite, got {number!r}")
        if minimum is not None and (number <= minimum if strict else number < minimum):
            relation = ">" if strict else ">="
            self.fail(name, f"must be {relation} {minimum:g}, got {number!r}")
        return number


def _kind(value: object) -> str:
    return f"{type(value).__name__} {value!r}" if value is not None else "nothing"


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


_JOINT_KEYS: Final = (
    "position_min_deg",
    "position_max_deg",
    "actuator_torque_limit_nm",
    "actuator_speed_limit_deg_s",
    "safe_torque_limit_nm",
)
_BODY_KEYS: Final = ("mass_kg", "com_m", "izz_kgm2")


def _read_joint(node: _Node, name: str) -> JointSpec:
    node.check_keys(_JOINT_KEYS)
    low_deg = node.number("position_min_deg", minimum=-180.0, strict=False)
    high_deg = node.number("position_max_deg", minimum=-180.0, strict=False)
    if high_deg > 180.0:
        node.fail("position_max_deg", f"must be <= 180, got {high_deg!r}")
    if not low_deg < high_deg:
        node.fail("position_max_deg", f"must be > position_min_deg ({low_deg!r}), got {high_deg!r}")
    actuator_nm = node.number("actuator_torque_limit_nm", minimum=0.0)
    speed_deg_s = node.number("actuator_speed_limit_deg_s", minimum=0.0)
    safe_nm = node.number("safe_torque_limit_nm", minimum=0.0)
    if safe_nm > actuator_nm:
        node.fail(
            "safe_torque_limit_nm",
            f"must be <= actuator_torque_limit_nm ({actuator_nm!r}), got {safe_nm!r}",
        )
    return JointSpec(
        name=name,
        position_min_rad=math.radians(low_deg),
        position_max_rad=math.radians(high_deg),
        actuator_torque_limit_nm=actuator_nm,
        actuator_speed_limit_rad_s=math.radians(speed_deg_s),
        safe_torque_limit_nm=safe_nm,
    )


def _read_body(node: _Node, *, coupled: bool) -> BodySpec:
    if coupled:
        node.check_keys((*_BODY_KEYS, "human_mass_kg"))
        mass_kg = node.number("mass_kg", minimum=0.0)
        izz = node.number("izz_kgm2", minimum=0.0)
    else:
        node.check_keys(_BODY_KEYS)
        mass_kg = node.number("mass_kg", minimum=0.0, strict=False)
        izz = node.number("izz_kgm2", minimum=0.0, strict=False)
        if mass_kg == 0.0 and izz != 0.0:
            node.fail("izz_kgm2", f"must be 0 for a body of zero mass, got {izz!r}")
    return BodySpec(mass_kg=mass_kg, com_m=node.vector2("com_m"), izz_kgm2=izz)


def _read_link(node: _Node, name: str) -> LinkSpec:
    node.check_keys(("length_m",), ("human_length_m", "coupled", "human", "exo"))
    length_m = node.number("length_m", minimum=0.0)
    human_length_m = (
        node.number("human_length_m", minimum=0.0) if node.has("human_length_m") else None
    )
    if node.has("coupled"):
        if node.has("human") or node.has("exo"):
            node.fail("coupled", "give either coupled or human + exo, not both")
        sub = node.child("coupled")
        body = _read_body(sub, coupled=True)
        human_mass_kg = sub.number("human_mass_kg", minimum=0.0, strict=False)
        if human_mass_kg > body.mass_kg:
            sub.fail(
                "human_mass_kg", f"must be <= mass_kg ({body.mass_kg!r}), got {human_mass_kg!r}"
            )
        human, exo = split_coupled(body, human_mass_kg)
    else:
        for part in ("human", "exo"):
            if not node.has(part):
                node.fail(part, "missing (give coupled, or both human and exo)")
        human = _read_body(node.child("human"), coupled=False)
        exo = _read_body(node.child("exo"), coupled=False)
        if not human.mass_kg + exo.mass_kg > 0.0:
            node.fail("exo.mass_kg", "human and exo masses sum to zero")
        if not combine_bodies(human, exo).izz_kgm2 > 0.0:
            node.fail("exo.izz_kgm2", "the coupled link has no rotational inertia")
    return LinkSpec(name, length_m, human, exo, human_length_m)


def robot_from_dict(data: object, source: str = "<memory>") -> RobotSpec:
    """Validate a parsed robot file (schema in config/robots/README.md).

    Args:
        data: The YAML document as parsed by ``yaml.safe_load``.
        source: Name of the file, used in error messages.

    Returns:
        The robot specification, SI units (degrees converted to radians).

    Raises:
        ConfigError: On a missing, unknown, non-finite or out-of-range key; the
            message names the file and the dotted key.
    """
    top = _Node(data, "", source)
    top.check_keys(("schema_version", "name", "gravity_mps2", "joints", "links"), ("description",))
    version = top.number("schema_version")
    if version != SCHEMA_VERSION:
        top.fail("schema_version", f"must be {SCHEMA_VERSION}, got {version!r}")
    name = top.text("name")
    if not _NAME_PATTERN.fullmatch(name):
        top.fail("name", f"use letters, digits, '_' and '-' only, got {name!r}")
    description = top.text("description").strip() if top.has("description") else ""
    gravity = top.number("gravity_mps2", minimum=0.0, strict=False)
    joints_node = top.child("joints")
    joints_node.check_keys(JOINT_NAMES)
    joints = tuple(_read_joint(joints_node.child(j), j) for j in JOINT_NAMES)
    links_node = top.child("links")
    links_node.check_keys(LINK_NAMES)
    links = tuple(_read_link(links_node.child(k), k) for k in LINK_NAMES)
    return RobotSpec(
        name=name,
        description=description,
        gravity_mps2=gravity,
        joints=(joints[0], joints[1], joints[2]),
        links=(links[0], links[1], links[2]),
        source=source,
    )


def load_robot(path: str | Path) -> RobotSpec:
    """Read and validate a robot file.

    Args:
        path: The YAML robot file (e.g. config/robots/sle_paper.yaml).

    Returns:
        The robot specification.

    Raises:
        ConfigError: If the file cannot be read, is not YAML, or fails validation.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read robot file: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: not valid YAML: {exc}") from None
    return robot_from_dict(data, source)


def robot_to_dict(spec: RobotSpec) -> dict[str, object]:
    """The robot file of a spec, human and exo parts written separately.

    Args:
        spec: The robot.

    Returns:
        A mapping that :func:`robot_from_dict` turns back into an equal spec.
    """

    def body(b: BodySpec) -> dict[str, object]:
        return {"mass_kg": b.mass_kg, "com_m": [b.com_m[0], b.com_m[1]], "izz_kgm2": b.izz_kgm2}

    def deg(angle_rad: float) -> float:
        return round(math.degrees(angle_rad), 9)

    joints: dict[str, object] = {
        j.name: {
            "position_min_deg": deg(j.position_min_rad),
            "position_max_deg": deg(j.position_max_rad),
            "actuator_torque_limit_nm": j.actuator_torque_limit_nm,
            "actuator_speed_limit_deg_s": deg(j.actuator_speed_limit_rad_s),
            "safe_torque_limit_nm": j.safe_torque_limit_nm,
        }
        for j in spec.joints
    }
    links: dict[str, object] = {}
    for link in spec.links:
        entry: dict[str, object] = {"length_m": link.length_m}
        if link.human_length_m is not None:
            entry["human_length_m"] = link.human_length_m
        entry["human"] = body(link.human)
        entry["exo"] = body(link.exo)
        links[link.name] = entry
    data: dict[str, object] = {"schema_version": SCHEMA_VERSION, "name": spec.name}
    if spec.description:
        data["description"] = spec.description
    data.update(gravity_mps2=spec.gravity_mps2, joints=joints, links=links)
    return data


def dump_robot_yaml(spec: RobotSpec, header: str = "") -> str:
    """Serialise a spec as a robot file (floats written exactly, round-trip safe).

    Args:
        spec: The robot.
        header: Optional text written as ``#`` comment lines at the top.

    Returns:
        The YAML text.
    """
    comments = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    body = yaml.safe_dump(robot_to_dict(spec), sort_keys=False, default_flow_style=None, width=88)
    return comments + body


# --------------------------------------------------------------------------------------
# Dynamics and kinematics


class Chain(enum.Enum):
    """Which end of the leg is fixed (Section 4, Figure 6)."""

    SWING = "swing"
    """Hanging triple pendulum: hip fixed, foot free."""
    STANCE = "stance"
    """Inverted pendulum: foot fixed on the ground, thigh on top, hip end free."""


class LegPose(NamedTuple):
    """Joint positions of the leg in the hip-fixed base frame of Figure 4.

    Attributes:
        hip_m: Hip (x, y), the origin.
        knee_m: Knee (x, y).
        ankle_m: Ankle (x, y).
        forefoot_m: Forefoot, the end effector (P_x, P_y) of Eqs. 5-6.
        foot_angle_rad: Foot angle Phi = q1 + q2 + q3 (Eq. 4), 0 = horizontal forward.
    """

    hip_m: FloatArray
    knee_m: FloatArray
    ankle_m: FloatArray
    forefoot_m: FloatArray
    foot_angle_rad: float


def _vector(
    value: object, size: int, name: str, error: type[ModelError] = ModelError
) -> FloatArray:
    """Validate a (size,) finite float vector; no copy for a float64 array."""
    try:
        array: FloatArray = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{name} must be {size} numbers, got {value!r}") from None
    if array.shape != (size,):
        raise error(f"{name} must have shape ({size},), got shape {array.shape}")
    # A sum of Python floats is NaN or inf if any entry is (or if it overflows, which
    # no physical input does); five times cheaper than np.isfinite(array).all().
    if not math.isfinite(sum(array.tolist())):
        raise error(f"{name} must be finite, got {array.tolist()}")
    return array


def _inertia(body: BodySpec) -> pin.Inertia:
    """Spatial inertia; ixx = iyy = izz stand in for the unknown out-of-plane moments."""
    com = np.array([body.com_m[0], body.com_m[1], 0.0])
    return pin.Inertia(body.mass_kg, com, np.eye(3) * body.izz_kgm2)


def _se3(angle_rad: float, x_m: float = 0.0, y_m: float = 0.0) -> pin.SE3:
    """Rotation about z by ``angle_rad``, then the translation (x, y) of the parent frame."""
    return pin.SE3(pin.utils.rotate("z", angle_rad), np.array([x_m, y_m, 0.0]))


def _new_model(name: str, gravity_mps2: float) -> pin.Model:
    model = pin.Model()
    model.name = name
    model.gravity = pin.Motion(np.array([0.0, -gravity_mps2, 0.0]), np.zeros(3))
    return model


def _swing_model(
    name: str, bodies: Sequence[BodySpec], lengths_m: Sequence[float], gravity_mps2: float
) -> pin.Model:
    """Hip-fixed chain of Table 3: joint i at the proximal end of link i, axis z."""
    model = _new_model(name, gravity_mps2)
    a1, a2, a3 = lengths_m
    placements = (
        _se3(FRAME_OFFSETS_RAD[0]),  # hip at the base origin, theta1 - pi/2
        _se3(FRAME_OFFSETS_RAD[1], a1),  # knee at the end of the thigh
        _se3(FRAME_OFFSETS_RAD[2], a2),  # ankle at the end of the shank, theta3 + pi/2
    )
    parent = 0
    for joint_name, placement, body in zip(JOINT_NAMES, placements, bodies, strict=True):
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, joint_name)
        model.appendBodyToJoint(parent, _inertia(body), pin.SE3.Identity())
    model.addFrame(pin.Frame("forefoot", parent, _se3(0.0, a3), pin.FrameType.OP_FRAME))
    return model


def _stance_model(
    name: str,
    bodies: Sequence[BodySpec],
    lengths_m: Sequence[float],
    gravity_mps2: float,
    foot_angle_rad: float,
) -> pin.Model:
    """Foot-fixed chain: ankle, knee, hip joints with variables p = (-q3, -q2, -q1).

    The foot is the fixed base (its frame at the world angle ``foot_angle_rad``, origin
    at the ankle); each joint frame is the swing chain's link frame walked backwards,
    so that the same q gives the same leg shape. Nothing is carried above the hip.
    """
    model = _new_model(name, gravity_mps2)
    a1, a2, _ = lengths_m
    thigh, shank = bodies[0], bodies[1]
    # Shank frame seen from the ankle joint: Rz(-pi/2) then back along the shank.
    shank_in_ankle = _se3(-FRAME_OFFSETS_RAD[2]) * _se3(0.0, -a2)
    thigh_in_knee = _se3(0.0, -a1)
    ankle = model.addJoint(0, pin.JointModelRZ(), _se3(foot_angle_rad), "ankle")
    model.appendBodyToJoint(ankle, _inertia(shank), shank_in_ankle)
    knee = model.addJoint(ankle, pin.JointModelRZ(), shank_in_ankle, "knee")
    model.appendBodyToJoint(knee, _inertia(thigh), thigh_in_knee)
    model.addJoint(knee, pin.JointModelRZ(), thigh_in_knee, "hip")
    return model


class _Dynamics:
    """One pinocchio model with its data, built once."""

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()


class LegModel:
    """Rigid-body model of the coupled leg, built once from a :class:`RobotSpec`.

    Every method takes and returns joint-space quantities in q = (hip, knee, ankle),
    radians and N·m, whatever the chain. On the stance chain the hip moves no modelled
    body, so the hip row of G and of M is zero and forward dynamics is refused.
    The pinocchio data are reused between calls: use one LegModel per thread.

    Args:
        spec: The robot.
        chain: ``Chain.SWING`` (hip fixed, Figure 6 hanging pendulum) or
            ``Chain.STANCE`` (foot fixed on the ground); the strings work too.
        stance_foot_angle_rad: Stance only: world angle of the foot link (ankle to
            forefoot) on the ground, 0 = flat floor.

    Raises:
        ModelError: On an unknown chain or a non-finite foot angle.
    """

    def __init__(
        self,
        spec: RobotSpec,
        chain: Chain | str = Chain.SWING,
        stance_foot_angle_rad: float = 0.0,
    ) -> None:
        try:
            self._chain = Chain(chain)
        except ValueError:
            choices = ", ".join(c.value for c in Chain)
            raise ModelError(f"unknown chain {chain!r}; expected one of {choices}") from None
        if not math.isfinite(stance_foot_angle_rad):
            raise ModelError(f"stance_foot_angle_rad must be finite, got {stance_foot_angle_rad}")
        self._spec = spec
        self._lengths_m = spec.lengths_m
        coupled = tuple(link.coupled for link in spec.links)
        exo = tuple(link.exo for link in spec.links)
        human = tuple(link.human for link in spec.links)
        g = spec.gravity_mps2
        self._kinematics = _Dynamics(_swing_model(spec.name, coupled, self._lengths_m, g))
        self._forefoot_frame = self._kinematics.model.getFrameId("forefoot")
        if self._chain is Chain.SWING:
            self._coupled = self._kinematics
            self._exo = _Dynamics(_swing_model(spec.name, exo, self._lengths_m, g))
            self._human = _Dynamics(_swing_model(spec.name, human, self._lengths_m, g))
        else:
            angle = stance_foot_angle_rad
            self._coupled = _Dynamics(_stance_model(spec.name, coupled, self._lengths_m, g, angle))
            self._exo = _Dynamics(_stance_model(spec.name, exo, self._lengths_m, g, angle))
            self._human = _Dynamics(_stance_model(spec.name, human, self._lengths_m, g, angle))
        self._swing = self._chain is Chain.SWING
        self._zero = np.zeros(3)
        self._rom_low = np.array([j.position_min_rad for j in spec.joints])
        self._rom_high = np.array([j.position_max_rad for j in spec.joints])

    # -- chain coordinates: stance joints are p = S q with S = antidiag(-1, -1, -1) ----

    def _vec(self, x: FloatArray) -> FloatArray:
        """S x for q, qd, tau (S = S^T = S^-1); identity on the swing chain."""
        return x if self._swing else np.negative(x[::-1])

    def _mat(self, m: FloatArray) -> FloatArray:
        """S^T m S for M, C, Mdot; identity on the swing chain."""
        return m if self._swing else np.ascontiguousarray(m[::-1, ::-1])

    # -- properties --------------------------------------------------------------------

    @property
    def spec(self) -> RobotSpec:
        """The robot this model was built from."""
        return self._spec

    @property
    def chain(self) -> Chain:
        """Swing or stance."""
        return self._chain

    @property
    def joint_names(self) -> tuple[str, str, str]:
        """``("hip", "knee", "ankle")``, the order of q."""
        return JOINT_NAMES

    @property
    def pinocchio_model(self) -> pin.Model:
        """The coupled swing-chain pinocchio model, joint order q (for a plant's hot loop).

        Raises:
            ModelError: On the stance chain, whose joint variables are not q.
        """
        if not self._swing:
            raise ModelError("pinocchio_model is the swing chain's; this model is stance")
        return self._coupled.model

    # -- dynamics ----------------------------------------------------------------------

    def gravity(self, q_rad: npt.ArrayLike, human_fraction: float = 1.0) -> FloatArray:
        """Generalized gravity G(q), Eq. 19 (Appendix B A49-A52 for sle_paper).

        Args:
            q_rad: Joint angles (3,).
            human_fraction: Share of the child's own segments to include, in [0, 1];
                the exoskeleton's weight is always included in full. 1 gives the
                coupled model.

        Returns:
            G (3,) in N·m: exo + human_fraction * human.

        Raises:
            ModelError: On a bad q or a human_fraction outside [0, 1].
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        if human_fraction == 1.0:
            model, data = self._coupled.model, self._coupled.data
            g: FloatArray = pin.computeGeneralizedGravity(model, data, q)
            return self._vec(g)
        if not 0.0 <= human_fraction <= 1.0:  # also rejects NaN
            raise ModelError(f"human_fraction must be in [0, 1], got {human_fraction!r}")
        g = pin.computeGeneralizedGravity(self._exo.model, self._exo.data, q)
        if human_fraction > 0.0:
            g += human_fraction * pin.computeGeneralizedGravity(
                self._human.model, self._human.data, q
            )
        return self._vec(g)

    def gravity_parts(self, q_rad: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gravity of the exoskeleton's parts and of the child's segments, separately.

        Args:
            q_rad: Joint angles (3,).

        Returns:
            ``(exo_nm, human_nm)``, with ``gravity(q, f) == exo_nm + f * human_nm``.
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        exo: FloatArray = pin.computeGeneralizedGravity(self._exo.model, self._exo.data, q)
        human: FloatArray = pin.computeGeneralizedGravity(self._human.model, self._human.data, q)
        return self._vec(exo), self._vec(human)

    def mass_matrix(self, q_rad: npt.ArrayLike) -> FloatArray:
        """Inertia matrix M(q), Eq. 17 (Appendix B A29-A38 for sle_paper), symmetric.

        Args:
            q_rad: Joint angles (3,).

        Returns:
            M (3, 3) in kg·m².
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        full: FloatArray = pin.crba(self._coupled.model, self._coupled.data, q).copy()
        # crba fills the upper triangle only.
        full[1, 0], full[2, 0], full[2, 1] = full[0, 1], full[0, 2], full[1, 2]
        return self._mat(full)

    def coriolis_matrix(self, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike) -> FloatArray:
        """Coriolis and centripetal matrix C(q, qd), Eq. 18, with Mdot - 2C skew.

        Args:
            q_rad: Joint angles (3,).
            qd_rad_s: Joint velocities (3,).

        Returns:
            C (3, 3) in N·m·s, such that C @ qd is the velocity-product torque.
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        v = self._vec(_vector(qd_rad_s, 3, "qd_rad_s"))
        c: FloatArray = pin.computeCoriolisMatrix(self._coupled.model, self._coupled.data, q, v)
        return self._mat(c.copy())

    def mass_matrix_derivative(self, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike) -> FloatArray:
        """Time derivative of M along the motion, Mdot = sum_k dM/dq_k qd_k.

        Computed from the analytical derivatives of RNEA, independently of C, so that
        the skew-symmetry of Mdot - 2C (Figure 14) is a real check. Not for the hot path.

        Args:
            q_rad: Joint angles (3,).
            qd_rad_s: Joint velocities (3,).

        Returns:
            Mdot (3, 3) in kg·m²/s.
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        v = self._vec(_vector(qd_rad_s, 3, "qd_rad_s"))
        model, data = self._coupled.model, self._coupled.data
        dg_dq = np.array(pin.computeGeneralizedGravityDerivatives(model, data, q))
        mdot = np.empty((3, 3))
        for j in range(3):
            # rnea(q, 0, e_j) = M e_j + G, so d/dq [rnea(q, 0, e_j) - G] qd = Mdot e_j.
            dtau_dq = pin.computeRNEADerivatives(model, data, q, self._zero, np.eye(3)[j])[0]
            mdot[:, j] = (dtau_dq - dg_dq) @ v
        return self._mat(mdot)

    def nonlinear_effects(self, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike) -> FloatArray:
        """C(q, qd) qd + G(q), Eq. 16 without the inertial term.

        Args:
            q_rad: Joint angles (3,).
            qd_rad_s: Joint velocities (3,).

        Returns:
            The torque (3,) in N·m.
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        v = self._vec(_vector(qd_rad_s, 3, "qd_rad_s"))
        h: FloatArray = pin.nonLinearEffects(self._coupled.model, self._coupled.data, q, v)
        return self._vec(h.copy())

    def inverse_dynamics(
        self, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike, qdd_rad_s2: npt.ArrayLike
    ) -> FloatArray:
        """Joint torque of Eq. 16, M qdd + C qd + G (recursive Newton-Euler).

        Args:
            q_rad: Joint angles (3,).
            qd_rad_s: Joint velocities (3,).
            qdd_rad_s2: Joint accelerations (3,).

        Returns:
            tau (3,) in N·m.
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        v = self._vec(_vector(qd_rad_s, 3, "qd_rad_s"))
        a = self._vec(_vector(qdd_rad_s2, 3, "qdd_rad_s2"))
        tau: FloatArray = pin.rnea(self._coupled.model, self._coupled.data, q, v, a)
        return self._vec(tau.copy())

    def forward_dynamics(
        self, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike, tau_nm: npt.ArrayLike
    ) -> FloatArray:
        """Joint accelerations of Eq. 20, M^-1 (tau - C qd - G) (articulated-body algorithm).

        Args:
            q_rad: Joint angles (3,).
            qd_rad_s: Joint velocities (3,).
            tau_nm: Joint torques (3,).

        Returns:
            qdd (3,) in rad/s².

        Raises:
            ModelError: On bad inputs, or on the stance chain (singular M).
        """
        if not self._swing:
            raise ModelError(
                "forward dynamics is defined on the swing chain only: the stance chain "
                "carries no body above the hip, so its mass matrix is singular"
            )
        q = _vector(q_rad, 3, "q_rad")
        v = _vector(qd_rad_s, 3, "qd_rad_s")
        tau = _vector(tau_nm, 3, "tau_nm")
        qdd: FloatArray = pin.aba(self._coupled.model, self._coupled.data, q, v, tau)
        return qdd.copy()

    def kinetic_energy(self, q_rad: npt.ArrayLike, qd_rad_s: npt.ArrayLike) -> float:
        """Kinetic energy 1/2 qd^T M qd in J.

        Args:
            q_rad: Joint angles (3,).
            qd_rad_s: Joint velocities (3,).

        Returns:
            The energy in J.
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        v = self._vec(_vector(qd_rad_s, 3, "qd_rad_s"))
        return float(pin.computeKineticEnergy(self._coupled.model, self._coupled.data, q, v))

    def potential_energy(self, q_rad: npt.ArrayLike) -> float:
        """Gravitational potential energy P(q) of Eq. 19 in J.

        Zero at the height of the fixed joint (hip for swing, ankle for stance); the
        fixed foot of the stance chain is not counted.

        Args:
            q_rad: Joint angles (3,).

        Returns:
            The energy in J.
        """
        q = self._vec(_vector(q_rad, 3, "q_rad"))
        return float(pin.computePotentialEnergy(self._coupled.model, self._coupled.data, q))

    # -- kinematics (hip-fixed base frame of Figure 4, whatever the chain) ---------------

    def forward_kinematics(self, q_rad: npt.ArrayLike) -> LegPose:
        """Joint and forefoot positions, Eqs. 4-6, in the hip-fixed base frame.

        Args:
            q_rad: Joint angles (3,).

        Returns:
            The pose; ``forefoot_m`` is (P_x, P_y) of Eqs. 5-6.

        Raises:
            KinematicsError: On a bad q.
        """
        q = _vector(q_rad, 3, "q_rad", KinematicsError)
        model, data = self._kinematics.model, self._kinematics.data
        pin.forwardKinematics(model, data, q)
        forefoot = pin.updateFramePlacement(model, data, self._forefoot_frame)
        points = [data.oMi[i].translation[:2].copy() for i in (1, 2, 3)]
        return LegPose(
            hip_m=points[0],
            knee_m=points[1],
            ankle_m=points[2],
            forefoot_m=np.array(forefoot.translation[:2]),
            foot_angle_rad=float(q[0] + q[1] + q[2]),
        )

    def inverse_kinematics(
        self, forefoot_m: npt.ArrayLike, foot_angle_rad: float, *, check_rom: bool = True
    ) -> FloatArray:
        """Joint angles that put the forefoot at a position and the foot at an angle.

        Geometric solution of Eqs. 7-14 on the knee-flexion branch theta2 <= 0 that the
        paper keeps. Eqs. 7-8 measure y downward and write the foot term as a3 sin(Phi),
        a3 cos(Phi); here the ankle is (X - a3 cos Phi, Y - a3 sin Phi) in the y-up frame
        of Eqs. 5-6 and the angles of Eqs. 12-13 use atan2, so IK(FK(q)) = q.

        Args:
            forefoot_m: Forefoot (X, Y) in the hip-fixed base frame.
            foot_angle_rad: Foot angle Phi = q1 + q2 + q3.
            check_rom: Also require the solution within the range of motion.

        Returns:
            q (3,), hip and ankle wrapped to (-pi, pi].

        Raises:
            KinematicsError: On a non-finite input, an unreachable pose, or (with
                check_rom) a solution outside the range of motion.
        """
        target = _vector(forefoot_m, 2, "forefoot_m", KinematicsError)
        if isinstance(foot_angle_rad, bool) or not isinstance(foot_angle_rad, int | float):
            raise KinematicsError(f"foot_angle_rad must be a number, got {foot_angle_rad!r}")
        phi = float(foot_angle_rad)
        if not math.isfinite(phi):
            raise KinematicsError(f"foot_angle_rad must be finite, got {phi!r}")
        a1, a2, a3 = self._lengths_m
        # Eq. 7 (y measured downward, as Eq. 8 expects): ankle position from the forefoot.
        x = float(target[0]) - a3 * math.cos(phi)
        y_down = -(float(target[1]) - a3 * math.sin(phi))
        # Eqs. 9-10: law of cosines at the knee.
        cos_knee = (x * x + y_down * y_down - a1 * a1 - a2 * a2) / (2.0 * a1 * a2)
        if abs(cos_knee) > 1.0 + _IK_COS_TOLERANCE:
            reach = math.hypot(x, y_down)
            raise KinematicsError(
                f"forefoot ({target[0]:.4f}, {target[1]:.4f}) m with foot angle "
                f"{math.degrees(phi):.2f} deg is out of reach: hip-to-ankle distance "
                f"{reach:.4f} m outside [{abs(a1 - a2):.4f}, {a1 + a2:.4f}] m"
            )
        theta2 = -math.acos(min(1.0, max(-1.0, cos_knee)))  # Eq. 11: knee flexion branch
        # Eqs. 12-13, with atan2 for the quadrant.
        gamma = math.atan2(x, y_down)
        alpha = math.atan2(a2 * math.sin(theta2), a1 + a2 * math.cos(theta2))
        theta1 = _wrap(gamma - alpha)
        theta3 = _wrap(phi - theta1 - theta2)  # Eq. 14
        q = np.array([theta1, theta2, theta3])
        if check_rom:
            for i, joint in enumerate(self._spec.joints):
                low, high = self._rom_low[i], self._rom_high[i]
                if not low - _ROM_TOLERANCE_RAD <= q[i] <= high + _ROM_TOLERANCE_RAD:
                    raise KinematicsError(
                        f"the pose needs {joint.name} = {math.degrees(q[i]):.2f} deg, outside "
                        f"its range of motion [{math.degrees(low):.1f}, "
                        f"{math.degrees(high):.1f}] deg (knee-flexion branch)"
                    )
        return q


def _wrap(angle_rad: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


# --------------------------------------------------------------------------------------
# URDF


def _f(value: float) -> str:
    return repr(float(value))


def write_urdf(spec: RobotSpec) -> str:
    """URDF of the swing chain, for standard tools (RViz, pinocchio, ros2_control).

    A fixed ``world`` link (REP 103, z up) holds ``base_link``, the hip-fixed frame of
    Figure 4 (y up), through a fixed +90 deg roll; the revolute joints turn about z
    with the Table 3 offsets. Joint limits: the range of motion, the actuator speed
    and, as ``effort``, the child-safe torque cap. Inertias: mass, centre of mass and
    Izz of the coupled links; ixx = iyy = izz are placeholders (the planar model uses
    only izz). Simple box visuals show the links.

    Args:
        spec: The robot.

    Returns:
        The URDF document.
    """
    a = spec.lengths_m
    origins = (
        (0.0, FRAME_OFFSETS_RAD[0]),
        (a[0], FRAME_OFFSETS_RAD[1]),
        (a[1], FRAME_OFFSETS_RAD[2]),
    )
    out = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by exo_control.leg_model from robot file '{spec.name}'; do not edit.",
        "     Regenerate: python -m exo_control.leg_model urdf config/robots/<robot>.yaml",
        "     base_link is the hip-fixed frame of Figure 4 (x anterior, y up, z lateral);",
        "     joint effort limits are the child-safe torque caps; actuator limits:",
    ]
    for j in spec.joints:
        out.append(f"     {j.name}: {_f(j.actuator_torque_limit_nm)} N.m.")
    out[-1] += " -->"
    out += [
        f'<robot name="{spec.name}">',
        '  <material name="exo"><color rgba="0.6 0.6 0.65 1.0"/></material>',
        '  <link name="world"/>',
        '  <link name="base_link"/>',
        '  <joint name="world_to_base" type="fixed">',
        '    <parent link="world"/>',
        '    <child link="base_link"/>',
        f'    <origin xyz="0 0 0" rpy="{_f(math.pi / 2.0)} 0 0"/>',
        "  </joint>",
    ]
    parent = "base_link"
    for joint, link, (x_m, yaw) in zip(spec.joints, spec.links, origins, strict=True):
        body = link.coupled
        izz = _f(body.izz_kgm2)
        width = 0.08 if link.name == "foot" else 0.04
        height = 0.01 if link.name == "foot" else 0.04
        out += [
            f'  <joint name="{joint.name}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{link.name}"/>',
            f'    <origin xyz="{_f(x_m)} 0 0" rpy="0 0 {_f(yaw)}"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_f(joint.position_min_rad)}" upper="{_f(joint.position_max_rad)}"'
            f' effort="{_f(joint.safe_torque_limit_nm)}"'
            f' velocity="{_f(joint.actuator_speed_limit_rad_s)}"/>',
            "  </joint>",
            f'  <link name="{link.name}">',
            "    <inertial>",
            f'      <origin xyz="{_f(body.com_m[0])} {_f(body.com_m[1])} 0" rpy="0 0 0"/>',
            f'      <mass value="{_f(body.mass_kg)}"/>',
            f'      <inertia ixx="{izz}" ixy="0" ixz="0" iyy="{izz}" iyz="0" izz="{izz}"/>',
            "    </inertial>",
            "    <visual>",
            f'      <origin xyz="{_f(link.length_m / 2.0)} 0 0" rpy="0 0 0"/>',
            f'      <geometry><box size="{_f(link.length_m)} {height} {width}"/></geometry>',
            '      <material name="exo"/>',
            "    </visual>",
            "  </link>",
        ]
        parent = link.name
    out += [
        '  <joint name="forefoot_joint" type="fixed">',
        '    <parent link="foot"/>',
        '    <child link="forefoot"/>',
        f'    <origin xyz="{_f(a[2])} 0 0" rpy="0 0 0"/>',
        "  </joint>",
        '  <link name="forefoot"/>',
        "</robot>",
    ]
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------------------
# Command line


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``urdf ROBOT.yaml`` prints the URDF; ``child ...`` prints a robot file.

    Args:
        argv: Arguments without the program name (default: ``sys.argv[1:]``).

    Returns:
        The exit code: 0 on success, 2 on a configuration error.
    """
    parser = argparse.ArgumentParser(
        prog="python -m exo_control.leg_model", description="Leg model tools."
    )
    commands = parser.add_subparsers(dest="command", required=True)
    urdf = commands.add_parser("urdf", help="print the URDF of a robot file")
    urdf.add_argument("robot", type=Path, help="robot file (YAML)")
    child = commands.add_parser("child", help="print a robot file sized for a child")
    child.add_argument("--upper-leg-m", type=float, required=True, help="hip to knee, m")
    child.add_argument("--lower-leg-m", type=float, required=True, help="knee to ankle, m")
    child.add_argument("--body-mass-kg", type=float, required=True, help="body mass, kg")
    child.add_argument("--foot-length-m", type=float, default=None, help="heel to toe, m")
    child.add_argument("--name", default="child", help="robot name")
    args = parser.parse_args(argv)
    try:
        if args.command == "urdf":
            sys.stdout.write(write_urdf(load_robot(args.robot)))
        else:
            from exo_control.anthropometrics import child_robot_yaml

            sys.stdout.write(
                child_robot_yaml(
                    upper_leg_m=args.upper_leg_m,
                    lower_leg_m=args.lower_leg_m,
                    body_mass_kg=args.body_mass_kg,
                    foot_length_m=args.foot_length_m,
                    name=args.name,
                )
            )
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
