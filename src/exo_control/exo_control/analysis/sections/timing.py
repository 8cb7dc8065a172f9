"""Loop-timing section: joint-state periods, late commands and state-to-command latency.

The published gains of Sarajchi and Sirlantzis 2023 hold only at 1 kHz with well under
a period of latency (docs/PAPERS.md, "loop rate and delay"), which is what this section
measures. Periods are taken in arrival order, on header stamps (the loop's clock) and on
receive stamps (the recorder's); in lockstep simulation the stamps are simulated time and
the real-time factor, stamp span over receive span, says how fast the simulation ran.
A command is late when its stamp is more than one period after the state it answers.
Always present; the command figures are None without torque commands.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from exo_control.analysis.config import MetricsConfig
from exo_control.analysis.sections.common import FloatArray, finite, percentiles_ms
from exo_control.analysis.series import ExoBagData


@dataclass(frozen=True)
class PeriodStats:
    """Spacing of successive samples against the nominal period."""

    samples: int
    mean_ms: float | None
    std_ms: float | None
    min_ms: float | None
    max_ms: float | None
    jitter_p99_ms: float | None
    jitter_max_ms: float | None
    missed_periods: int
    gaps_over_1p5_period: int
    non_increasing: int


def period_stats(stamp_ns: NDArray[np.int64], nominal_s: float) -> PeriodStats:
    """Statistics of the sample spacing, in arrival order.

    Jitter is ``|period - nominal|``. A gap longer than 1.5 periods counts once in
    ``gaps_over_1p5_period`` and ``round(gap / nominal) - 1`` times in
    ``missed_periods``; a zero or negative spacing counts in ``non_increasing``.

    Args:
        stamp_ns: Stamps in arrival order.
        nominal_s: Nominal period.

    Returns:
        The statistics (empty figures with fewer than two samples).
    """
    if stamp_ns.shape[0] < 2:
        return PeriodStats(int(stamp_ns.shape[0]), None, None, None, None, None, None, 0, 0, 0)
    dt = np.diff(stamp_ns).astype(np.float64) * 1e-9
    jitter = np.abs(dt - nominal_s)
    gaps = dt > 1.5 * nominal_s
    missed = int(np.sum(np.rint(dt[gaps] / nominal_s) - 1)) if np.any(gaps) else 0
    return PeriodStats(
        samples=int(stamp_ns.shape[0]),
        mean_ms=finite(np.mean(dt) * 1e3),
        std_ms=finite(np.std(dt) * 1e3),
        min_ms=finite(np.min(dt) * 1e3),
        max_ms=finite(np.max(dt) * 1e3),
        jitter_p99_ms=finite(np.percentile(jitter, 99) * 1e3),
        jitter_max_ms=finite(np.max(jitter) * 1e3),
        missed_periods=missed,
        gaps_over_1p5_period=int(np.count_nonzero(gaps)),
        non_increasing=int(np.count_nonzero(dt <= 0)),
    )


class LatencyResult(NamedTuple):
    """State-to-command latency per command (seconds) and how it was measured."""

    latency_s: FloatArray
    method: str
    unmatched_commands: int


def command_latency(
    cmd_receive_ns: NDArray[np.int64],
    cmd_state_stamp_ns: NDArray[np.int64],
    js_stamp_ns: NDArray[np.int64],
    js_receive_ns: NDArray[np.int64],
) -> LatencyResult:
    """Latency from the joint state a command was computed from to the command's arrival.

    ``state_stamp_to_command_receive``: command receive time minus its ``state_stamp``,
    when both clocks agree (median within [-1 ms, 1 s]). Otherwise (simulated stamps,
    wall-clock recorder) ``state_receive_to_command_receive``: command receive time minus
    the receive time of the joint state with that stamp, both on the recorder's clock.

    Args:
        cmd_receive_ns: Command receive stamps.
        cmd_state_stamp_ns: ``state_stamp`` of each command.
        js_stamp_ns: Joint-state header stamps.
        js_receive_ns: Joint-state receive stamps.

    A command for a state already answered (a controller repeating its safe output on
    the last state it saw while states are stale) is the same state answered again, not a
    latency: it is NaN here.

    Returns:
        The latencies, the method and how many commands matched no joint state.
    """
    direct = (cmd_receive_ns - cmd_state_stamp_ns).astype(np.float64) * 1e-9
    repeat = np.ones(cmd_state_stamp_ns.shape, dtype=np.bool_)
    repeat[np.unique(cmd_state_stamp_ns, return_index=True)[1]] = False
    direct[repeat] = np.nan
    order = np.argsort(js_stamp_ns, kind="stable")
    stamps = js_stamp_ns[order]
    pos = np.clip(np.searchsorted(stamps, cmd_state_stamp_ns), 0, max(stamps.shape[0] - 1, 0))
    matched = (
        stamps[pos] == cmd_state_stamp_ns
        if stamps.size
        else np.zeros(cmd_state_stamp_ns.shape, dtype=np.bool_)
    )
    unmatched = int(np.count_nonzero(~matched))
    if np.any(~repeat) and -1e-3 <= float(np.nanmedian(direct)) <= 1.0:
        return LatencyResult(direct, "state_stamp_to_command_receive", unmatched)
    lat = np.full(cmd_receive_ns.shape, np.nan, dtype=np.float64)
    if stamps.size:
        recv = js_receive_ns[order][pos]
        lat[matched] = (cmd_receive_ns[matched] - recv[matched]).astype(np.float64) * 1e-9
        lat[repeat] = np.nan
    return LatencyResult(lat, "state_receive_to_command_receive", unmatched)


@dataclass(frozen=True)
class CommandTiming:
    """Timing of the torque commands against the joint states they answer."""

    commands: int
    late_commands: int
    late_command_fraction: float | None
    command_delay_p50_ms: float | None
    command_delay_p99_ms: float | None
    command_delay_max_ms: float | None
    unanswered_states: int
    unmatched_commands: int
    latency_method: str
    latency_samples: int
    latency_mean_ms: float | None
    latency_p50_ms: float | None
    latency_p90_ms: float | None
    latency_p99_ms: float | None
    latency_p999_ms: float | None
    latency_max_ms: float | None
    latency_over_period: int


def command_timing(
    cmd_stamp_ns: NDArray[np.int64],
    cmd_receive_ns: NDArray[np.int64],
    cmd_state_stamp_ns: NDArray[np.int64],
    js_stamp_ns: NDArray[np.int64],
    js_receive_ns: NDArray[np.int64],
    period_s: float,
) -> tuple[CommandTiming, FloatArray]:
    """Late commands, unanswered states and state-to-command latency.

    A command is late when its header stamp is more than one period after its
    ``state_stamp``. A joint state is unanswered when no command carries its stamp
    (counted from the first command on).

    Args:
        cmd_stamp_ns: Command header stamps.
        cmd_receive_ns: Command receive stamps.
        cmd_state_stamp_ns: Command ``state_stamp``.
        js_stamp_ns: Joint-state header stamps.
        js_receive_ns: Joint-state receive stamps.
        period_s: Nominal period.

    Returns:
        The figures and the latency per command (seconds, NaN where unknown).
    """
    delay = (cmd_stamp_ns - cmd_state_stamp_ns).astype(np.float64) * 1e-9
    late = int(np.count_nonzero(delay > period_s + 1e-9))
    lat = command_latency(cmd_receive_ns, cmd_state_stamp_ns, js_stamp_ns, js_receive_ns)
    answered_by = np.sort(cmd_state_stamp_ns, kind="stable")  # near-linear when sorted
    if answered_by.size:
        hit = np.clip(np.searchsorted(answered_by, js_stamp_ns), 0, answered_by.size - 1)
        answered = answered_by[hit] == js_stamp_ns
    else:
        answered = np.zeros(js_stamp_ns.shape, dtype=np.bool_)
    first = int(cmd_state_stamp_ns.min()) if cmd_state_stamp_ns.size else 0
    considered = js_stamp_ns >= first if cmd_state_stamp_ns.size else np.zeros_like(answered)
    unanswered = int(np.count_nonzero(considered & ~answered))
    dp = percentiles_ms(delay, (50, 99, 100))
    lp = percentiles_ms(lat.latency_s, (50, 90, 99, 99.9, 100))
    vals = lat.latency_s[np.isfinite(lat.latency_s)]
    n = int(cmd_stamp_ns.shape[0])
    timing = CommandTiming(
        commands=n,
        late_commands=late,
        late_command_fraction=finite(late / n) if n else None,
        command_delay_p50_ms=dp[0],
        command_delay_p99_ms=dp[1],
        command_delay_max_ms=dp[2],
        unanswered_states=unanswered,
        unmatched_commands=lat.unmatched_commands,
        latency_method=lat.method,
        latency_samples=int(vals.size),
        latency_mean_ms=finite(np.mean(vals) * 1e3) if vals.size else None,
        latency_p50_ms=lp[0],
        latency_p90_ms=lp[1],
        latency_p99_ms=lp[2],
        latency_p999_ms=lp[3],
        latency_max_ms=lp[4],
        latency_over_period=int(np.count_nonzero(vals > period_s)),
    )
    return timing, lat.latency_s


@dataclass(frozen=True)
class LoopTimingSection:
    """The ``loop_timing`` section.

    Attributes:
        nominal_period_ms: The configured control period.
        real_time_factor: Stamp time over receive time (None over a zero receive span):
            below 1 when a lockstep simulation runs slower than real time, in which case
            the receive periods measure the simulation, not the loop.
        joint_states_stamp_period: Spacing of the joint-state header stamps.
        joint_states_receive_period: Spacing of the joint-state receive stamps.
        command_timing: Command figures; None without torque commands.
        command_timing_skipped: Why `command_timing` is None (None when it is not).
    """

    nominal_period_ms: float
    real_time_factor: float | None
    joint_states_stamp_period: PeriodStats
    joint_states_receive_period: PeriodStats
    command_timing: CommandTiming | None
    command_timing_skipped: str | None = None

    def __post_init__(self) -> None:
        """Check that exactly one of the command figures and their skip reason is given."""
        if (self.command_timing is None) == (self.command_timing_skipped is None):
            msg = "loop timing needs either command figures or the reason they are missing"
            raise ValueError(msg)

    @property
    def commands(self) -> int:
        """Torque commands timed (0 without them)."""
        return self.command_timing.commands if self.command_timing is not None else 0

    def to_dict(self) -> dict[str, Any]:
        """The ``loop_timing`` entry of ``metrics.json`` (command figures flattened in)."""
        out: dict[str, Any] = {
            "nominal_period_ms": self.nominal_period_ms,
            "real_time_factor": self.real_time_factor,
            "joint_states_stamp_period": asdict(self.joint_states_stamp_period),
            "joint_states_receive_period": asdict(self.joint_states_receive_period),
        }
        if self.command_timing is not None:
            out.update(asdict(self.command_timing))
        else:
            out["commands"] = 0
            out["command_timing_skipped"] = self.command_timing_skipped
        return out


def loop_timing_section(data: ExoBagData, cfg: MetricsConfig) -> LoopTimingSection:
    """Joint-state periods and, with torque commands, their timing.

    Args:
        data: The bag.
        cfg: Nominal period.

    Returns:
        The section.
    """
    js, cmd = data.joint_states, data.torque_command
    recv_order = np.argsort(js.receive_ns, kind="stable")
    stamp_period = period_stats(js.stamp_ns[recv_order], cfg.period_s)
    receive_period = period_stats(js.receive_ns[recv_order], cfg.period_s)
    recv_span = float(js.receive_ns.max() - js.receive_ns.min()) if js.receive_ns.size else 0.0
    stamp_span = float(js.stamp_ns.max() - js.stamp_ns.min()) if js.stamp_ns.size else 0.0
    timing: CommandTiming | None = None
    skipped: str | None = None
    if cmd is not None:
        timing, _ = command_timing(
            cmd.stamp_ns,
            cmd.receive_ns,
            cmd.state_stamp_ns,
            js.stamp_ns,
            js.receive_ns,
            cfg.period_s,
        )
    else:
        skipped = data.absent.get("joint_torque_command", "absent")
    return LoopTimingSection(
        nominal_period_ms=cfg.period_s * 1e3,
        real_time_factor=finite(stamp_span / recv_span) if recv_span > 0 else None,
        joint_states_stamp_period=stamp_period,
        joint_states_receive_period=receive_period,
        command_timing=timing,
        command_timing_skipped=skipped,
    )
