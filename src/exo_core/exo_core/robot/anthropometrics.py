"""Size the coupled leg model to a child: Winter's segment table plus the paper's exoskeleton.

Human segments follow D. A. Winter, *Biomechanics and Motor Control of Human Movement*,
4th ed., Wiley 2009, Table 4.1 (after Dempster): segment mass as a fraction of body
mass, centre of mass from the proximal end and radius of gyration about the centre of
mass as fractions of segment length. These are adult cadaver data; children's
proportions differ somewhat, so treat the result as a starting point for
identification, not as a measurement.

Exoskeleton parts are those of Sarajchi & Sirlantzis (2023), Sensors 23:6103: masses
from Table 4 (SLE column). The paper prints the exoskeleton's centre of mass and
inertia only combined with the user (Table 5, Detailed model), so each exoskeleton part
is taken at the coupled link's centre of mass with the share of Izz proportional to
its mass (:func:`exo_core.robot.split_coupled`). The telescopic tubes keep their
mass when lengthened (same parts, less overlap): a part keeps its mass, its centre of
mass moves with the link length and its Izz scales with the length squared. The
footplate has a fixed length (23.5 cm, Table 1), so the foot part is not scaled.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Final, NamedTuple

from exo_core.errors import ConfigError
from exo_core.robot.spec import (
    LINK_NAMES,
    SCHEMA_VERSION,
    BodySpec,
    RobotSpec,
    dump_robot_yaml,
    robot_from_dict,
    split_coupled,
)


class SegmentFractions(NamedTuple):
    """One row of Winter (2009) Table 4.1.

    Attributes:
        mass: Segment mass / body mass.
        com: Centre of mass distance from the proximal end / segment length.
        gyration: Radius of gyration about the centre of mass / segment length.
    """

    mass: float
    com: float
    gyration: float


WINTER_SEGMENTS: Final = {
    "thigh": SegmentFractions(mass=0.100, com=0.433, gyration=0.323),
    "shank": SegmentFractions(mass=0.0465, com=0.433, gyration=0.302),
    "foot": SegmentFractions(mass=0.0145, com=0.50, gyration=0.475),
}
"""Winter (2009) Table 4.1: thigh (greater trochanter to femoral condyles), leg (femoral
condyles to medial malleolus), foot (lateral malleolus to head of metatarsal II)."""

UPPER_LEG_RANGE_M: Final = (0.27, 0.40)
"""Exoskeleton upper-leg length, min and max (Table 1, ULL)."""

LOWER_LEG_RANGE_M: Final = (0.33, 0.46)
"""Exoskeleton lower-leg length, min and max (Table 1, LLL)."""

FOOTPLATE_LENGTH_M: Final = 0.235
"""Exoskeleton footplate length (Table 1, FL); also the foot link length a3 of Appendix B."""

FOOT_TO_LEG_LENGTH: Final = 0.258
"""Default foot length / leg length: mean of Table 1's CP columns (16.5/62.8, 21.7/85.7)."""

ANKLE_TO_METATARSAL_PER_FOOT_LENGTH: Final = 0.5
"""Assumed length of Winter's foot segment (ankle to metatarsal II head) per foot length
(heel to toe). Our approximation, not from Winter; the foot carries under 2 % of the
hip's gravity torque."""

BODY_MASS_RANGE_KG: Final = (15.0, 70.0)
"""Plausibility bounds for children 1.0-1.6 m tall (Section 2), not a clinical limit."""

DEFAULT_ROM_DEG: Final = {"hip": (-30.0, 90.0), "knee": (-120.0, 0.0), "ankle": (-45.0, 30.0)}
"""Range of motion (Section 2.1, anatomical reading, docs/CONVENTIONS.md signs)."""

ACTUATOR_LIMITS: Final = {"hip": (150.0, 300.0), "knee": (70.0, 720.0), "ankle": (168.0, 300.0)}
"""Table 2: peak torque (N·m) and peak speed (deg/s) of each actuation unit."""

DEFAULT_SAFE_TORQUE_LIMIT_NM: Final = {"hip": 60.0, "knee": 60.0, "ankle": 30.0}
"""Child-safe torque caps, as in config/robots/sle_paper.yaml (see its README)."""

PAPER_EXO_LENGTHS_M: Final = (0.3011, 0.320201, 0.235)
"""Exoskeleton link lengths of the paper (Table 4, SLE column)."""

_PAPER_EXO_MASSES_KG: Final = (2.534550867105971, 2.216669253523135, 1.973399444768174)
_PAPER_HUMAN_MASSES_KG: Final = (1.990395854171116, 0.846719812062487, 0.220456270631801)
_PAPER_DETAILED_IZZ_KGM2: Final = (0.036044993739971, 0.023842199764414, 0.001639377961393)
_PAPER_LC_M: Final = (  # Table 5 (lcx_i, lcy_i) from the link midpoint, label slips fixed
    (-0.046206480105565, 0.000157578476401),
    (-0.071976964086664, -0.000300891583615),
    (-0.086892122966857, -0.029380769989573),
)


def _paper_exo_parts() -> tuple[BodySpec, BodySpec, BodySpec]:
    """The paper's exoskeleton parts (Detailed model: Table 4 masses, Table 5 CoM, Izz)."""
    parts = []
    for i in range(3):
        length = PAPER_EXO_LENGTHS_M[i]
        mass = _PAPER_EXO_MASSES_KG[i] + _PAPER_HUMAN_MASSES_KG[i]
        com = (length / 2.0 + _PAPER_LC_M[i][0], _PAPER_LC_M[i][1])
        coupled = BodySpec(mass, com, _PAPER_DETAILED_IZZ_KGM2[i])
        parts.append(split_coupled(coupled, _PAPER_HUMAN_MASSES_KG[i])[1])
    return (parts[0], parts[1], parts[2])


PAPER_EXO_PARTS: Final = _paper_exo_parts()
"""Exoskeleton part of thigh, shank, foot at the paper's lengths."""


def _check_range(
    name: str, value: float, bounds: tuple[float, float], what: str, unit: str
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    low, high = bounds
    if not low <= number <= high:
        raise ConfigError(
            f"{name} = {number:g} {unit} is outside {what}, {low:g} to {high:g} {unit}"
        )
    return number


def _body_dict(body: BodySpec) -> dict[str, object]:
    return {"mass_kg": body.mass_kg, "com_m": list(body.com_m), "izz_kgm2": body.izz_kgm2}


def robot_from_anthropometrics(
    upper_leg_m: float,
    lower_leg_m: float,
    body_mass_kg: float,
    *,
    foot_length_m: float | None = None,
    name: str = "child",
    safe_torque_limit_nm: Mapping[str, float] | None = None,
    gravity_mps2: float = 9.81,
) -> RobotSpec:
    """A robot spec for a child of the given size (full masses: the Detailed model).

    Args:
        upper_leg_m: Hip to knee joint distance; the thigh tube is set to it
            (Table 1 ULL range 0.27-0.40 m).
        lower_leg_m: Knee to ankle joint distance; the shank tube is set to it
            (Table 1 LLL range 0.33-0.46 m).
        body_mass_kg: The child's body mass (plausibility range 15-70 kg).
        foot_length_m: Heel to toe; default ``FOOT_TO_LEG_LENGTH`` times the leg
            length. Must fit on the 23.5 cm footplate.
        name: Robot name.
        safe_torque_limit_nm: Caps per joint (default ``DEFAULT_SAFE_TORQUE_LIMIT_NM``).
        gravity_mps2: Gravity magnitude.

    Returns:
        The spec, with human and exo parts separate; it passes the robot-file checks.

    Raises:
        ConfigError: If a size is not finite or outside the exoskeleton's range.
    """
    upper = _check_range(
        "upper_leg_m",
        upper_leg_m,
        UPPER_LEG_RANGE_M,
        "the exoskeleton's upper-leg range (Table 1)",
        "m",
    )
    lower = _check_range(
        "lower_leg_m",
        lower_leg_m,
        LOWER_LEG_RANGE_M,
        "the exoskeleton's lower-leg range (Table 1)",
        "m",
    )
    mass = _check_range(
        "body_mass_kg",
        body_mass_kg,
        BODY_MASS_RANGE_KG,
        "the plausible range for children 1.0-1.6 m tall",
        "kg",
    )
    if foot_length_m is None:
        foot = FOOT_TO_LEG_LENGTH * (upper + lower)
    else:
        foot = _check_range(
            "foot_length_m",
            foot_length_m,
            (0.0, FOOTPLATE_LENGTH_M),
            "what the 23.5 cm footplate holds (Table 1)",
            "m",
        )
        if foot == 0.0:
            raise ConfigError("foot_length_m must be positive, got 0")
    caps = dict(DEFAULT_SAFE_TORQUE_LIMIT_NM)
    if safe_torque_limit_nm is not None:
        caps = dict(safe_torque_limit_nm)

    link_lengths = (upper, lower, FOOTPLATE_LENGTH_M)
    human_lengths = (upper, lower, foot)
    segment_lengths = (upper, lower, ANKLE_TO_METATARSAL_PER_FOOT_LENGTH * foot)
    links: dict[str, object] = {}
    for i, link in enumerate(LINK_NAMES):
        row = WINTER_SEGMENTS[link]
        segment = segment_lengths[i]
        human_mass = row.mass * mass
        human = BodySpec(
            human_mass, (row.com * segment, 0.0), human_mass * (row.gyration * segment) ** 2
        )
        paper = PAPER_EXO_PARTS[i]
        scale = link_lengths[i] / PAPER_EXO_LENGTHS_M[i]
        exo = BodySpec(
            paper.mass_kg, (paper.com_m[0] * scale, paper.com_m[1]), paper.izz_kgm2 * scale**2
        )
        links[link] = {
            "length_m": link_lengths[i],
            "human_length_m": human_lengths[i],
            "human": _body_dict(human),
            "exo": _body_dict(exo),
        }
    joints = {
        joint: {
            "position_min_deg": DEFAULT_ROM_DEG[joint][0],
            "position_max_deg": DEFAULT_ROM_DEG[joint][1],
            "actuator_torque_limit_nm": ACTUATOR_LIMITS[joint][0],
            "actuator_speed_limit_deg_s": ACTUATOR_LIMITS[joint][1],
            "safe_torque_limit_nm": caps.get(joint, math.nan),
        }
        for joint in ("hip", "knee", "ankle")
    }
    data = {
        "schema_version": SCHEMA_VERSION,
        "name": name,
        "description": (
            f"Child leg sized from anthropometrics: upper leg {upper:g} m, lower leg "
            f"{lower:g} m, foot {foot:g} m, body mass {mass:g} kg. Human segments after "
            "Winter (2009) Table 4.1; exoskeleton parts of Sarajchi & Sirlantzis (2023) "
            "Tables 4-5 (Detailed model), tubes scaled to the link lengths. Full masses "
            "(Detailed model), not the paper's halved Simplified model."
        ),
        "gravity_mps2": gravity_mps2,
        "joints": joints,
        "links": links,
    }
    return robot_from_dict(data, source=f"robot_from_anthropometrics(name={name!r})")


def child_robot_yaml(
    upper_leg_m: float,
    lower_leg_m: float,
    body_mass_kg: float,
    *,
    foot_length_m: float | None = None,
    name: str = "child",
) -> str:
    """Robot file text for :func:`robot_from_anthropometrics`, with the command that made it.

    Args:
        upper_leg_m: Hip to knee, m.
        lower_leg_m: Knee to ankle, m.
        body_mass_kg: Body mass, kg.
        foot_length_m: Heel to toe, m (default from the leg length).
        name: Robot name.

    Returns:
        The YAML text.

    Raises:
        ConfigError: As :func:`robot_from_anthropometrics`.
    """
    spec = robot_from_anthropometrics(
        upper_leg_m, lower_leg_m, body_mass_kg, foot_length_m=foot_length_m, name=name
    )
    command = (
        f"python -m exo_core.robot child --upper-leg-m {upper_leg_m!r} "
        f"--lower-leg-m {lower_leg_m!r} --body-mass-kg {body_mass_kg!r}"
    )
    if foot_length_m is not None:
        command += f" --foot-length-m {foot_length_m!r}"
    command += f" --name {name}"
    header = (
        f"Generated, do not edit; regenerate with:\n  {command}\nSchema: config/robots/README.md"
    )
    return dump_robot_yaml(spec, header)
