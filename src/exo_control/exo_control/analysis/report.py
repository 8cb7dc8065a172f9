"""Report directory of one run: ``metrics.json``, ``report.md`` with tables and figures.

The summary printed by the CLI comes from `summary_text`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from exo_control.analysis.completeness import render_completeness
from exo_control.analysis.sections.common import to_json
from exo_control.errors import AnalysisError

#: Sections in report order, with their title.
SECTIONS: tuple[tuple[str, str], ...] = (
    ("tracking", "Tracking"),
    ("segments", "Step segments"),
    ("torque", "Torque"),
    ("joint_limits", "Joint limits"),
    ("loop_timing", "Loop timing"),
    ("gait", "Gait"),
    ("cables", "Cable tensions"),
    ("footplates", "Footplates"),
    ("faults", "Supervisor faults"),
    ("diagnostics", "Diagnostics"),
)
#: Rows of the step-segment table written to report.md (metrics.json has them all).
MAX_SEGMENT_ROWS = 60
MAX_EVENT_ROWS = 40


@dataclass(frozen=True)
class ReportFiles:
    """What `write_report` wrote."""

    outdir: Path
    metrics_json: Path
    report_md: Path
    plots: dict[str, Path]


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if value == 0:
            return "0"
        if abs(value) >= 1e5 or abs(value) < 10 ** -(digits - 1):
            return f"{value:.{digits - 1}e}"
        return f"{value:.{digits}g}"
    return str(value).replace("|", "\\|").replace("\n", " ")


def _deg(value: Any) -> float | None:
    return math.degrees(value) if isinstance(value, int | float) else None


def _table(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(_fmt(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines.extend("| " + " | ".join(_fmt(c) for c in row) + " |" for row in rows)
    lines.append("")
    return lines


def _image(lines: list[str], plots: Mapping[str, str], key: str, caption: str) -> None:
    if key in plots:
        lines.extend([f"![{caption}]({plots[key]})", ""])


def render_markdown(metrics: Mapping[str, Any], plots: Mapping[str, str]) -> str:
    """Render ``report.md`` from the metrics dictionary.

    Args:
        metrics: The dictionary of `compute_metrics`.
        plots: Figure name to its file name relative to the report.

    Returns:
        Markdown text.
    """
    bag = metrics["bag"]
    title = "/".join(Path(bag["path"]).parts[-2:])
    lines = [f"# Run analysis: {title}", ""]
    if "recording" in metrics:
        lines += render_completeness(metrics["recording"])
    lines += _table(
        ["bag", "storage", "duration [s]", "joint states", "rate [Hz]", "joints", "sim clock"],
        [
            [
                bag["path"],
                bag["storage"],
                bag["duration_s"],
                bag["joint_states_samples"],
                bag["joint_states_rate_hz"],
                ", ".join(bag["joint_names"]),
                bag["has_clock"],
            ]
        ],
    )
    skipped: Mapping[str, str] = metrics.get("skipped", {})
    lines += ["## Sections", ""]
    lines += _table(
        ["section", "status"],
        [
            [title, f"skipped: {skipped[key]}" if key in skipped else "computed"]
            for key, title in SECTIONS
        ],
    )
    if bag.get("dropped_messages"):
        lines += [
            "Messages that did not decode: "
            + ", ".join(f"{t} {n}" for t, n in bag["dropped_messages"].items()),
            "",
        ]
    lines += [
        "Times are seconds from the first joint-state stamp; tracking error is `q_ref - q`.",
        "",
    ]

    if "tracking" in metrics:
        tr = metrics["tracking"]
        lines += ["## Tracking (cf. Fig. 13 of the single-leg paper)", ""]
        lines += _table(
            [
                "joint",
                "RMS [deg]",
                "max |e| [deg]",
                "RMS [rad]",
                "max |e| [rad]",
                "final |e| [rad]",
                "samples",
            ],
            [
                [
                    j,
                    v["rms_error_deg"],
                    v["max_abs_error_deg"],
                    v["rms_error_rad"],
                    v["max_abs_error_rad"],
                    v["final_abs_error_rad"],
                    v["samples"],
                ]
                for j, v in tr["joints"].items()
            ],
        )
        _image(lines, plots, "joint_tracking", "joint angle against reference")
        _image(lines, plots, "tracking_error", "tracking error, log scale")
    if "segments" in metrics:
        sg = metrics["segments"]
        lines += [
            "## Step segments",
            "",
            f"Source: `{sg['source']}`; settling rule: {sg['settling_rule']}.",
            "",
        ]
        rows: list[list[Any]] = []
        for seg in sg["segments"]:
            for j, v in seg["joints"].items():
                rows.append(
                    [
                        seg["index"],
                        seg["label"],
                        seg["start_s"],
                        seg["duration_s"],
                        j,
                        _deg(v["target_rad"]),
                        _deg(v["step_rad"]),
                        v["end_error_rad"],
                        v["settling_time_s"] if v["settled"] else "not settled",
                        v["overshoot_pct"],
                    ]
                )
        lines += _table(
            [
                "#",
                "segment",
                "start [s]",
                "length [s]",
                "joint",
                "target [deg]",
                "step [deg]",
                "end error [rad]",
                "settling [s]",
                "overshoot [%]",
            ],
            rows[:MAX_SEGMENT_ROWS],
        )
        if len(rows) > MAX_SEGMENT_ROWS:
            lines += [f"({len(rows) - MAX_SEGMENT_ROWS} more rows in metrics.json)", ""]
    if "torque" in metrics:
        tq = metrics["torque"]
        lines += ["## Torque (cf. Fig. 15)", ""]
        lines += _table(
            [
                "joint",
                "peak [N·m]",
                "RMS [N·m]",
                "peak PD [N·m]",
                "peak G [N·m]",
                "RMS G [N·m]",
                "saturation events",
                "saturated [s]",
            ],
            [
                [
                    j,
                    v["peak_torque_nm"],
                    v["rms_torque_nm"],
                    v["peak_pd_torque_nm"],
                    v["peak_gravity_torque_nm"],
                    v["rms_gravity_torque_nm"],
                    v["saturation_events"],
                    v["saturated_time_s"],
                ]
                for j, v in tq["joints"].items()
            ],
        )
        lines += [
            "Command status: " + ", ".join(f"{k} {n}" for k, n in tq["status_counts"].items()),
            "",
        ]
        _image(lines, plots, "control_signals", "control signals: total, PD, gravity")
    if "joint_limits" in metrics:
        jl = metrics["joint_limits"]
        lines += [
            "## Joint limits",
            "",
            f"Near a limit: closer than {jl['margin_deg']:.3g} deg (hysteresis "
            f"{math.degrees(jl['hysteresis_rad']):.3g} deg).",
            "",
        ]
        lines += _table(
            [
                "joint",
                "lower [deg]",
                "upper [deg]",
                "min margin [deg]",
                "near-limit events",
                "near-limit [s]",
                "violation samples",
            ],
            [
                [
                    j,
                    v["lower_deg"],
                    v["upper_deg"],
                    v["min_margin_deg"],
                    v["proximity_events"],
                    v["proximity_time_s"],
                    v["violation_samples"],
                ]
                for j, v in jl["joints"].items()
            ],
        )
    lt = metrics["loop_timing"]
    lines += ["## Loop timing", ""]
    rtf = lt.get("real_time_factor")
    if rtf is not None:
        lines += [
            f"Stamp time / receive time (real-time factor): {_fmt(rtf)}"
            + (
                " — below 1, the receive periods show the simulation's pace." if rtf < 0.95 else "."
            ),
            "",
        ]
    rows = []
    for key, label in (
        ("joint_states_stamp_period", "joint_states period (stamps)"),
        ("joint_states_receive_period", "joint_states period (receive)"),
    ):
        p = lt[key]
        rows.append(
            [
                label,
                p["mean_ms"],
                p["std_ms"],
                p["min_ms"],
                p["max_ms"],
                p["jitter_p99_ms"],
                p["missed_periods"],
            ]
        )
    lines += _table(
        ["", "mean [ms]", "std [ms]", "min [ms]", "max [ms]", "jitter p99 [ms]", "missed periods"],
        rows,
    )
    if lt.get("commands"):
        lines += _table(
            [
                "commands",
                "late (> period)",
                "late fraction",
                "unanswered states",
                "latency p50 [ms]",
                "p99 [ms]",
                "max [ms]",
                "method",
            ],
            [
                [
                    lt["commands"],
                    lt["late_commands"],
                    lt["late_command_fraction"],
                    lt["unanswered_states"],
                    lt["latency_p50_ms"],
                    lt["latency_p99_ms"],
                    lt["latency_max_ms"],
                    lt["latency_method"],
                ]
            ],
        )
    _image(lines, plots, "loop_timing", "loop period and latency histograms")
    if "gait" in metrics:
        g = metrics["gait"]
        lines += [
            "## Gait",
            "",
            f"Cadence: {_fmt(g['cadence_steps_per_min'])} steps/min ({g['cadence_method']}).",
            "",
        ]
        lines += _table(
            [
                "side",
                "strides",
                "stride [s]",
                "stance [s]",
                "swing [s]",
                "stance/swing",
                "stance [%]",
            ],
            [
                [
                    s,
                    v["strides"],
                    v["stride_time_mean_s"],
                    v["stance_time_mean_s"],
                    v["swing_time_mean_s"],
                    v["stance_swing_ratio"],
                    v["stance_pct"],
                ]
                for s, v in g["sides"].items()
            ],
        )
        lines += _table(
            ["asymmetry index [%]", *g["asymmetry_index_pct"].keys()],
            [[g["asymmetry_formula"], *g["asymmetry_index_pct"].values()]],
        )
        _image(lines, plots, "gait_phase", "gait phase of both feet")
    if "cables" in metrics:
        cb = metrics["cables"]
        lines += [
            "## Cable tensions (cf. C-LREX Fig. 9)",
            "",
            f"Bounds {_fmt(cb['tension_min_n'])} .. {_fmt(cb['tension_max_n'])} N; "
            f"samples out of bounds {cb['violation_samples']}, infeasible "
            f"{cb['infeasible_samples']}; residual max "
            f"{_fmt(cb['residual_norm_max_nm'])} N·m, RMS "
            f"{_fmt(cb['residual_norm_rms_nm'])} N·m.",
            "",
        ]
        lines += _table(
            [
                "cable",
                "min [N]",
                "max [N]",
                "mean [N]",
                "min margin [N]",
                "below min",
                "above max",
                "violation events",
            ],
            [
                [
                    c,
                    v["min_tension_n"],
                    v["max_tension_n"],
                    v["mean_tension_n"],
                    v["min_margin_n"],
                    v["below_min_samples"],
                    v["above_max_samples"],
                    v["violation_events"],
                ]
                for c, v in cb["cables"].items()
            ],
        )
        _image(lines, plots, "cable_tensions", "cable tensions with bounds")
    if "footplates" in metrics:
        lines += ["## Footplates", ""]
        lines += _table(
            ["side", "samples", "peak total force [N]", "mean total force [N]"],
            [
                [s, v["samples"], v["peak_total_force_n"], v["mean_total_force_n"]]
                for s, v in metrics["footplates"].items()
            ],
        )
    if "faults" in metrics:
        f = metrics["faults"]
        lines += [
            "## Supervisor faults",
            "",
            f"{f['fault_count']} fault period(s), {_fmt(f['fault_time_s'])} s in FAULT.",
            "",
        ]
        if f["fault_periods"]:
            lines += _table(
                ["start [s]", "end [s]", "duration [s]", "reason", "still open"],
                [
                    [p["start_s"], p["end_s"], p["duration_s"], p["reason"], p["open"]]
                    for p in f["fault_periods"][:MAX_EVENT_ROWS]
                ],
            )
        lines += _table(["mode", "time [s]"], list(f["mode_time_s"].items()))
    if "diagnostics" in metrics:
        d = metrics["diagnostics"]
        lines += [
            "## Diagnostics",
            "",
            f"{d['samples']} status samples: WARN {d['warn_samples']}, ERROR "
            f"{d['error_samples']}, STALE {d['stale_samples']}.",
            "",
        ]
        lines += _table(
            [
                "name",
                "max level",
                "WARN",
                "ERROR",
                "first WARN [s]",
                "first ERROR [s]",
                "last message",
            ],
            [
                [
                    n,
                    v["max_level"],
                    v["warn_samples"],
                    v["error_samples"],
                    v["first_warn_s"],
                    v["first_error_s"],
                    v["last_message"],
                ]
                for n, v in d["by_name"].items()
            ],
        )
        if d["events"]:
            lines += _table(
                ["time [s]", "name", "level", "message"],
                [
                    [e["t_s"], e["name"], e["level"], e["message"]]
                    for e in d["events"][:MAX_EVENT_ROWS]
                ],
            )
    return "\n".join(lines).rstrip() + "\n"


def _joint_line(values: Mapping[str, Any], key: str, scale: float = 1.0) -> str:
    parts = []
    for joint, v in values.items():
        x = v.get(key)
        parts.append(f"{joint} {x * scale:.4g}" if isinstance(x, int | float) else f"{joint} —")
    return ", ".join(parts)


def summary_text(metrics: Mapping[str, Any], report_md: Path | None = None) -> str:
    """A few lines for the terminal.

    Args:
        metrics: The dictionary of `compute_metrics`.
        report_md: Path of the written report, if any.

    Returns:
        The summary, newline-terminated.
    """
    bag = metrics["bag"]
    rate = bag["joint_states_rate_hz"]
    out = [
        f"Analysis of {bag['path']} ({bag['storage']}, {bag['duration_s']:.1f} s, "
        f"{bag['joint_states_samples']} joint states at {_fmt(rate)} Hz)"
    ]
    if "recording" in metrics:
        rec = metrics["recording"]
        verdict = "complete" if rec["complete"] else f"INCOMPLETE ({len(rec['problems'])} problems)"
        out.append(f"  recording: {verdict}")
    if "tracking" in metrics:
        joints = metrics["tracking"]["joints"]
        out.append(f"  tracking RMS [deg]: {_joint_line(joints, 'rms_error_deg')}")
        out.append(f"  max |error| [deg]: {_joint_line(joints, 'max_abs_error_deg')}")
    if "segments" in metrics:
        sg = metrics["segments"]
        unsettled = sum(
            1
            for s in sg["segments"]
            for v in s["joints"].values()
            if v["is_step"] and not v["settled"]
        )
        out.append(f"  step segments: {sg['count']} ({sg['source']}), unsettled steps {unsettled}")
    if "torque" in metrics:
        tq = metrics["torque"]
        out.append(f"  peak torque [N·m]: {_joint_line(tq['joints'], 'peak_torque_nm')}")
        out.append(f"  saturation events: {tq['saturation_events_total']}")
    lt = metrics["loop_timing"]
    sp = lt["joint_states_stamp_period"]
    out.append(
        f"  joint_states period: mean {_fmt(sp['mean_ms'])} ms, jitter p99 "
        f"{_fmt(sp['jitter_p99_ms'])} ms, missed {sp['missed_periods']}"
    )
    if lt.get("commands"):
        out.append(
            f"  commands: late {lt['late_commands']}, latency p50 {_fmt(lt['latency_p50_ms'])} ms "
            f"p99 {_fmt(lt['latency_p99_ms'])} ms ({lt['latency_method']})"
        )
    if "joint_limits" in metrics:
        jl = metrics["joint_limits"]["joints"]
        near = sum(v["proximity_events"] for v in jl.values())
        viol = sum(v["violation_samples"] for v in jl.values())
        out.append(f"  joint limits: {near} near-limit events, {viol} samples beyond a limit")
    if "gait" in metrics:
        g = metrics["gait"]
        asym = g["asymmetry_index_pct"].get("stance_time")
        out.append(
            f"  gait: cadence {_fmt(g['cadence_steps_per_min'])} steps/min, stance asymmetry "
            f"{_fmt(asym)} %"
        )
    if "cables" in metrics:
        cb = metrics["cables"]
        out.append(
            f"  cables: {cb['violation_samples']} samples out of bounds, "
            f"{cb['infeasible_samples']} infeasible, "
            f"residual max {_fmt(cb['residual_norm_max_nm'])} N·m"
        )
    if "faults" in metrics:
        f = metrics["faults"]
        out.append(f"  faults: {f['fault_count']} ({_fmt(f['fault_time_s'])} s)")
    if "diagnostics" in metrics:
        d = metrics["diagnostics"]
        out.append(f"  diagnostics: WARN {d['warn_samples']}, ERROR {d['error_samples']}")
    for key, reason in metrics.get("skipped", {}).items():
        out.append(f"  skipped {key}: {reason}")
    if report_md is not None:
        out.append(f"  report: {report_md}")
    return "\n".join(out) + "\n"


def write_report(
    metrics: Mapping[str, Any], outdir: Path, plots: Mapping[str, Path] | None = None
) -> ReportFiles:
    """Write ``metrics.json`` and ``report.md`` into `outdir` (created if needed).

    Args:
        metrics: The dictionary of `compute_metrics`.
        outdir: Report directory; the figures are expected in it already.
        plots: Figure name to PNG path, as `write_plots` returned.

    Returns:
        The files written.

    Raises:
        AnalysisError: The directory or a file cannot be written.
    """
    plots = dict(plots or {})
    try:
        outdir.mkdir(parents=True, exist_ok=True)
        metrics_json = outdir / "metrics.json"
        tree = to_json({**metrics, "plots": {k: p.name for k, p in plots.items()}})
        metrics_json.write_text(json.dumps(tree, indent=2, allow_nan=False) + "\n", "utf-8")
        report_md = outdir / "report.md"
        rel = {k: p.name for k, p in plots.items()}
        report_md.write_text(render_markdown(tree, rel), encoding="utf-8")
    except OSError as exc:
        msg = f"cannot write the report to {outdir}: {exc.strerror or exc}"
        raise AnalysisError(msg) from None
    return ReportFiles(outdir, metrics_json, report_md, plots)
