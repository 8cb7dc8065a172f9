#!/usr/bin/env python3
"""Timing benchmark of the real-time 1 kHz loop: driver + supervisor + controller.

    source ros_ws/env.sh
    python bench/loop_timing.py [--duration 60] [--compare] [--record] [--latch]
                                [--command-interface joint_impedance|torque]
                                [--no-placement] [--executor events|single]
                                [--composed | --composed-pair] [--affinity] [--rt]
                                [--sub-depth N] [--gc freeze|default|off]
                                [--switch-interval S] [--scenario walk|hold]
                                [--domain-id 171] [--name NAME]

By default the nodes run as the production files configure them in real time
(EventsExecutor, gc frozen after start-up, the driver's loop thread alone on CPU 1 at
SCHED_FIFO 90, its other threads on CPU 0 at 70, the controller at 60, the supervisor at
50, where permitted); --no-placement runs them unpinned at normal priority, and
--affinity/--rt lay the older placements of docs/LOOP_TIMING.md over the production one.
--compare runs, in one invocation, the same walk in lockstep (the tracking reference and
how fast lockstep runs against the wall clock), then in real time with pure torque
commands (the torque path of before: the controller's effort applied as computed) and
with joint-level commands (the driver closes Eq. 23 on its own state each period), each
recorded, and prints them side by side with the tracking RMS per joint over the same
window of the gait.

Brings the graph up in `realtime` mode through `exo_control.bringup.run` on the loopback DDS
profile: graph `sim` (three processes), `sim_composed` with --composed (one process,
`ros2 run exo_sim composed_loop`), or with --composed-pair driver + controller in one
process and the supervisor in its own. It lets the graph settle, clears a start-up fault,
plays HOLD then the WALK scenario (or holds) and lets it ramp in, then starts the
measurement window (`/exo/driver/clear_fault` resets the driver's deadline monitor and
its timing report). After `--duration` s of wall time it asks the driver for its timing
report (`/exo/driver/timing_report`, JSON: counters, miss streaks and latency
percentiles over the window), shuts the graph down and prints: achieved loop rate, share
of commands inside their period and within 0.5 ms, state-to-command latency
p50/p99/p99.9/max (as the deadline monitor sees it, and for every answer however late),
late/missing counts, miss streaks, when the production fault rule would have latched, and
CPU use per process and of other users of the machine. Figures also go to
runs/<name>/loop_timing.json (the driver's own report: runs/<name>/timing_report.json,
rewritten at shutdown).

Unless --latch, the driver's fault latch is raised to RELAXED_LATCH misses in a row so
that a short miss streak does not stop the walk (the production rule,
max_consecutive_misses of config/params/sim_joint_driver.yaml, is counted instead).

It is a benchmark: it prints figures and never asserts on time. The exit code is 0 when
the run completed (whatever the figures), 1 when the graph could not be run.

Placement (2 cores) with --affinity: the driver process on CPU 0, the controller and the
supervisor processes on CPU 1; composed, the simulation-loop thread on CPU 0 and every
other thread on CPU 1; pair, the loop thread and the supervisor on CPU 0, the rest of the
pair's process on CPU 1. --rt: SCHED_FIFO for every thread of the loop's processes
(DDS threads one level above the Python threads, so that a spinning Python thread never
starves the thread that delivers its messages; the supervisor's threads 20 levels below
the controller's, so that a state reaches the controller first), applied where
permitted and reported where not. docs/LOOP_TIMING.md has the figures and what limits
them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
DRIVER = "sim_joint_driver"
CONTROLLER = "impedance_controller"
SUPERVISOR = "trajectory_supervisor"
COMPOSED = "composed_loop"
#: SCHED_FIFO priorities of --rt: Python threads (executors, simulation loop) and the
#: middleware's threads (DDS receive, events), one above so that they always run.
RT_PYTHON = 80
RT_DDS = 81
#: The supervisor's reference is not on the state-to-command path (the controller uses
#: the newest one): its threads run below the controller's, which preempts them.
RT_SUPERVISOR_DROP = 20
#: Wall time after the graph is up before the window starts (discovery, first calls), s.
SETTLE_S = 3.0
#: Times the start-up fault is cleared before the window starts regardless.
CLEAR_ATTEMPTS = 3
#: The fault latch of the bench's driver unless --latch: a stall of this many periods
#: (1 s) still latches a fault; shorter streaks are counted, not latched.
RELAXED_LATCH = 1000
#: Wall time the scenario runs before the window starts (WALK ramps its cadence in), s.
RAMP_IN_S = 2.5
#: Period of the progress lines, s.
PROGRESS_S = 10.0


@dataclass
class Layout:
    """Where the loop's threads run: CPU lists and SCHED_FIFO priorities (0: normal)."""

    driver_cpus: str = ""
    driver_loop_cpus: str = ""
    others_cpus: str = ""
    python_prio: int = 0
    dds_prio: int = 0


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Time the real-time loop (docs/LOOP_TIMING.md); prints figures, never asserts."
    )
    parser.add_argument("--duration", type=float, default=60.0, help="measurement window, s")
    parser.add_argument("--executor", choices=("single", "events"),
                        help="executor of every node: SingleThreadedExecutor or EventsExecutor "
                             "(default: the nodes' own, the SingleThreadedExecutor)")
    parser.add_argument("--composed", action="store_true",
                        help="the three nodes in one process (graph sim_composed)")
    parser.add_argument("--composed-pair", action="store_true",
                        help="driver and controller in one process, the supervisor (not on "
                             "the state-to-command path) in its own")
    parser.add_argument("--affinity", action="store_true",
                        help="pin the driver to CPU 0 and the rest to CPU 1 (composed: "
                             "the simulation-loop thread to CPU 0, the rest to CPU 1)")
    parser.add_argument("--rt", action="store_true",
                        help="SCHED_FIFO for every thread of the loop (where permitted)")
    parser.add_argument("--gc", choices=("default", "freeze", "off"), default="freeze",
                        help="garbage collector of every node process (EXO_GC; the loop's "
                             "nodes freeze by default, 'default' is Python's)")
    parser.add_argument("--switch-interval", type=float, metavar="S",
                        help="GIL switch interval of every node process, s "
                             "(EXO_SWITCH_INTERVAL_S; Python's default 0.005)")
    parser.add_argument("--sub-depth", type=int, metavar="N",
                        help="history depth of the loop's subscriptions (EXO_LOOP_SUB_DEPTH; "
                             "default 10): 1 drops a stale state instead of queueing it")
    parser.add_argument("--scenario", default="walk",
                        help="'walk' (or a gait scenario file/name) or 'hold'")
    parser.add_argument("--latch", action="store_true",
                        help="keep the production fault rule (a latched fault after "
                             "max_consecutive_misses stops the scenario); by default the "
                             f"bench raises the latch to {RELAXED_LATCH} misses so that the "
                             "walk goes on, and counts the streaks the production rule "
                             "would have latched on")
    parser.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                        help="extra parameter for the driver (composed: every node that "
                             "declares it), e.g. diagnostics_period_s:=10.0; repeatable")
    parser.add_argument("--command-interface", choices=("joint_impedance", "torque"),
                        default="joint_impedance",
                        help="the controller's commands: joint-level (the driver closes the "
                             "law every period) or pure torque (the torque path of before)")
    parser.add_argument("--no-placement", action="store_true",
                        help="run every node unpinned at normal priority (the production "
                             "files pin and prioritise the loop's threads in real time)")
    parser.add_argument("--record", action="store_true",
                        help="record the run (the bringup's recorder) and print the walk's "
                             "tracking RMS over the window")
    parser.add_argument("--compare", action="store_true",
                        help="one run of three: the same walk in lockstep (tracking "
                             "reference, lockstep speed), then real time with torque "
                             "commands, then with joint-level commands, each recorded; "
                             "prints them side by side")
    parser.add_argument("--robot", default="sle_paper")
    parser.add_argument("--settle", type=float, default=SETTLE_S,
                        help="wall time between 'graph up' and the window, s")
    parser.add_argument("--domain-id", type=int,
                        default=int(os.environ.get("ROS_DOMAIN_ID") or 171))
    parser.add_argument("--name", help="run directory runs/<name>/ (default: a timestamp)")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    parser.add_argument("--quiet", action="store_true", help="do not stream the nodes' logs")
    return parser.parse_args(argv)


def layout_for(args: argparse.Namespace) -> Layout:
    layout = Layout()
    if args.affinity:
        if args.composed:
            layout.driver_cpus, layout.driver_loop_cpus = "1", "0"
        elif args.composed_pair:
            layout.driver_cpus, layout.driver_loop_cpus, layout.others_cpus = "1", "0", "0"
        else:
            layout.driver_cpus, layout.others_cpus = "0", "1"
    if args.rt:
        layout.python_prio, layout.dds_prio = RT_PYTHON, RT_DDS
    return layout


# -- /proc helpers ---------------------------------------------------------------------


def _cpu_seconds(pid: int) -> float:
    """utime + stime of a process, s (every thread)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _production_streak_limit() -> int:
    """max_consecutive_misses of config/params/sim_joint_driver.yaml (the production rule)."""
    import yaml

    from exo_control.bringup import dds_env

    path = dds_env.config_dir() / "params" / "sim_joint_driver.yaml"
    params = yaml.safe_load(path.read_text())[DRIVER]["ros__parameters"]
    return int(params["max_consecutive_misses"])


def _self_cpu_seconds() -> float:
    """CPU time of this (bench) process, s."""
    t = os.times()
    return t.user + t.system


def _system_busy() -> tuple[float, float]:
    """(busy, total) jiffies of all CPUs from /proc/stat."""
    values = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = values[3] + values[4]
    return float(sum(values) - idle), float(sum(values))


def place_process(pid: int, cpus: str, python_prio: int, dds_prio: int) -> list[str]:
    """Affinity and SCHED_FIFO for every thread of `pid` (DDS threads named dds.*)."""
    from exo_core.rt import parse_cpu_list, set_thread_placement

    cpu_set = parse_cpu_list(cpus)
    errors: list[str] = []
    for tid_dir in Path(f"/proc/{pid}/task").iterdir():
        tid = int(tid_dir.name)
        try:
            comm = (tid_dir / "comm").read_text().strip()
        except OSError:
            continue
        prio = dds_prio if comm.startswith("dds.") else python_prio
        errors += set_thread_placement(tid, cpu_set, prio)
    return errors


# -- the run ----------------------------------------------------------------------------


class Bench:
    """One benchmark run: bring-up, window, report, shutdown."""

    def __init__(self, args: argparse.Namespace) -> None:
        from exo_control.bringup.run import Bringup, RunOptions, default_run_dir

        self.args = args
        self.layout = layout_for(args)
        name = args.name or time.strftime("loop-timing-%Y%m%d-%H%M%S")
        self.run_dir = default_run_dir(name, REPO)
        self.report_path = self.run_dir / "timing_report.json"
        driver_params = {"timing_report_path": str(self.report_path)}
        self.production_limit = _production_streak_limit()
        if not args.latch:
            driver_params["max_consecutive_misses"] = str(RELAXED_LATCH)
            driver_params["report_streak_limit"] = str(self.production_limit)
        for item in args.param:
            key, sep, value = item.partition(":=")
            if not sep:
                raise SystemExit(f"--param {item!r}: expected NAME:=VALUE")
            driver_params[key] = value
        lay = self.layout
        if lay.driver_cpus:
            driver_params["cpu_affinity"] = f"'{lay.driver_cpus}'"
        if lay.driver_loop_cpus:
            driver_params["loop_cpu_affinity"] = f"'{lay.driver_loop_cpus}'"
        if lay.python_prio:
            # In the driver process every thread but the loop gets the Python priority;
            # the bench lifts the DDS threads one level afterwards (place_process).
            driver_params["rt_priority"] = str(lay.python_prio)
            driver_params["loop_rt_priority"] = str(lay.python_prio)
        controller_params = {"command_interface": args.command_interface}
        supervisor_params: dict[str, str] = {}
        if args.no_placement:
            driver_params.update(cpu_affinity="''", loop_cpu_affinity="''", rt_priority="0",
                                 loop_rt_priority="0")
            controller_params.update(cpu_affinity="''", rt_priority="0")
            supervisor_params.update(cpu_affinity="''", rt_priority="0")
        # The bench's own environment is the graph's (dds_environment copies os.environ).
        if args.executor:
            os.environ["EXO_EXECUTOR"] = args.executor
        else:
            os.environ.pop("EXO_EXECUTOR", None)
        if args.switch_interval:
            os.environ["EXO_SWITCH_INTERVAL_S"] = repr(args.switch_interval)
        else:
            os.environ.pop("EXO_SWITCH_INTERVAL_S", None)
        if args.sub_depth:
            os.environ["EXO_LOOP_SUB_DEPTH"] = str(args.sub_depth)
        else:
            os.environ.pop("EXO_LOOP_SUB_DEPTH", None)
        os.environ["EXO_GC"] = args.gc
        if args.composed and args.composed_pair:
            raise SystemExit("--composed and --composed-pair exclude each other")
        graph = "sim_composed" if args.composed else "sim"
        os.environ.pop("EXO_COMPOSED_NODES", None)
        if args.composed_pair:
            graph = str(self._write_pair_graph())
            os.environ["EXO_COMPOSED_NODES"] = f"{DRIVER},{CONTROLLER}"
        self.options = RunOptions(
            graph=graph,
            robot=args.robot,
            scenario=None,
            control_mode="realtime",
            run_dir=self.run_dir,
            record=args.record,
            analyze=False,
            domain_id=args.domain_id,
            extra_parameters={DRIVER: driver_params, CONTROLLER: controller_params,
                              SUPERVISOR: supervisor_params},
        )
        sink = open(os.devnull, "w") if args.quiet else None  # noqa: SIM115
        self.bringup = Bringup(self.options, sink=sink)
        self.driver_diag: Any = None
        self.diag_count = 0

    def _write_pair_graph(self) -> Path:
        """graphs/sim_composed.yaml with the supervisor in its own process (run dir)."""
        import yaml

        from exo_control.bringup import dds_env

        base = yaml.safe_load((dds_env.config_dir() / "graphs" / "sim.yaml").read_text())
        by_name = {n["name"]: n for n in base["nodes"]}
        drv, ctl = by_name[DRIVER], by_name[CONTROLLER]
        pair = {
            "name": COMPOSED,
            "package": "exo_sim",
            "executable": "composed_loop",
            "node_names": [DRIVER, CONTROLLER],
            "gated": True,
            "params": drv["params"] + ctl["params"],
            "inputs": sorted(set(drv["inputs"]) | set(ctl["inputs"])),
            "publishes": drv.get("publishes", []) + ctl.get("publishes", []),
            "subscribes": sorted(set(drv.get("subscribes", [])) | set(ctl.get("subscribes", []))),
            "services": drv.get("services", []) + ctl.get("services", []),
        }
        graph = {"name": "sim_composed_pair", "nodes": [pair, by_name[SUPERVISOR]]}
        path = self.run_dir / "graph_composed_pair.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump(graph, sort_keys=False))
        return path

    # -- ROS helpers (the bringup's probe node and executor) ----------------------------

    def _setup_probe(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from std_srvs.srv import Trigger

        probe = self.bringup.probe
        assert probe is not None
        self.probe = probe
        self.Trigger = Trigger
        node = probe.node
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        self.clear_fault = node.create_client(Trigger, "/exo/driver/clear_fault")
        self.timing_report = node.create_client(Trigger, "/exo/driver/timing_report")

    def _on_diag(self, msg: Any) -> None:
        for status in msg.status:
            if "sim_joint_driver" in status.name:
                self.driver_diag = status
                self.diag_count += 1

    def _call(self, client: Any, what: str, timeout_s: float = 10.0) -> Any:
        from exo_control.bringup.process_group import wait_until
        from exo_control.errors import BringupError

        wait_until(client.service_is_ready, timeout_s, f"service {what}", self.probe.spin)
        future = client.call_async(self.Trigger.Request())
        wait_until(future.done, timeout_s, f"the answer of {what}", self.probe.spin)
        res = future.result()
        if res is None or not res.success:
            raise BringupError(f"{what} failed: {res.message if res else 'no response'}")
        return res

    def _spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.bringup.group.check_alive()
            self.probe.spin(min(0.1, max(end - time.monotonic(), 0.0)))

    def _diag_values(self) -> dict[str, str]:
        if self.driver_diag is None:
            return {}
        return {kv.key: kv.value for kv in self.driver_diag.values}

    def _wait_driver_ok(self, timeout_s: float = 5.0) -> None:
        """Wait for a driver diagnostic below ERROR published after now."""
        from diagnostic_msgs.msg import DiagnosticStatus

        from exo_control.bringup.process_group import wait_until

        seen = self.diag_count

        def ok() -> bool:
            return (self.diag_count > seen and self.driver_diag is not None
                    and self.driver_diag.level != DiagnosticStatus.ERROR)

        wait_until(ok, timeout_s, "a driver diagnostic without fault", self.probe.spin,
                   self.bringup.group.check_alive)

    # -- placement ------------------------------------------------------------------------

    def _pids(self) -> dict[str, int]:
        return {p.spec.name: p.popen.pid for p in self.bringup.group.processes}

    def _place(self) -> list[str]:
        """Place the threads the driver's parameters do not cover."""
        lay = self.layout
        errors: list[str] = []
        pids = self._pids()
        if lay.dds_prio or lay.others_cpus:
            for name, pid in pids.items():
                if name in (DRIVER, COMPOSED):
                    if lay.dds_prio:  # the driver placed its threads; lift its DDS ones
                        errors += _place_dds_only(pid, lay.dds_prio)
                else:
                    drop = RT_SUPERVISOR_DROP if name == SUPERVISOR and lay.python_prio else 0
                    errors += place_process(pid, lay.others_cpus, lay.python_prio - drop,
                                            lay.dds_prio - drop)
        return errors

    # -- the run ------------------------------------------------------------------------

    def _start_scenario(self, scenario_file: Path | None) -> tuple[str, list[str]]:
        """Clear the start-up fault, play HOLD (then WALK) and let it ramp in.

        A deadline fault during the mode changes (a slow callback stalls the loop) is
        recorded and the start retried, at most CLEAR_ATTEMPTS times.

        Returns:
            Why the scenario could not be started ('' if it runs), and the faults seen.
        """
        from exo_control.errors import BringupError
        from exo_core.interfaces import Mode

        faults: list[str] = []
        error = ""
        for _attempt in range(CLEAR_ATTEMPTS):
            self._call(self.clear_fault, "/exo/driver/clear_fault")
            try:
                self._wait_driver_ok()
            except BringupError:
                error = "the loop faulted again before the driver's next diagnostic"
                continue
            try:
                state = self.probe.last_state
                if state is not None and state.mode_name == "FAULT":
                    self.probe.set_mode(Mode.IDLE)
                self.probe.set_mode(Mode.HOLD)
                if scenario_file is not None:
                    self.probe.set_mode(Mode.WALK, str(scenario_file))
            except BringupError as exc:
                error = str(exc)
                self._spin_for(1.0)
                continue
            self._spin_for(RAMP_IN_S)
            report = json.loads(
                self._call(self.timing_report, "/exo/driver/timing_report").message)
            if not report["faults"]:
                return "", faults
            faults += [f["reason"] for f in report["faults"]]
            error = f"deadline fault while starting the scenario: {faults[-1]}"
            print(f"[bench] {error}; retrying", flush=True)
        print(f"[bench] scenario not running after {CLEAR_ATTEMPTS} attempts ({error}); "
              "measuring the loop anyway", flush=True)
        return error, faults

    def run(self) -> dict[str, Any]:
        from exo_control.bringup.run import resolve_config_path

        args = self.args
        scenario_file = None
        if args.scenario != "hold":
            scenario_file = resolve_config_path(args.scenario, "scenarios")
        b = self.bringup
        t_start = time.monotonic()
        b.start()
        up_s = time.monotonic() - t_start
        self._setup_probe()
        placement_errors = self._place()
        for error in placement_errors:
            print(f"[bench] placement not applied: {error}", flush=True)
        print(f"[bench] graph up in {up_s:.1f} s; settling {args.settle:.0f} s", flush=True)
        self._spin_for(args.settle)

        # Start-up: the driver has usually latched a deadline fault while the graph was
        # still coming up, and the supervisor followed it into FAULT. Clear both.
        startup = json.loads(self._call(self.timing_report, "/exo/driver/timing_report").message)
        startup_fault = startup.get("fault_reason", "")
        if startup_fault:
            print(f"[bench] start-up fault (cleared): {startup_fault}", flush=True)
        self.startup_report = startup
        scenario_error, start_faults = self._start_scenario(scenario_file)

        # The window: the monitor and the report restart with clear_fault.
        pids = self._pids()
        cpu0 = {name: _cpu_seconds(pid) for name, pid in pids.items()}
        sys0 = _system_busy()
        bench0 = _self_cpu_seconds()
        t0 = time.monotonic()
        self._call(self.clear_fault, "/exo/driver/clear_fault")
        mode = self.probe.last_state.mode_name if self.probe.last_state else "?"
        print(f"[bench] window started ({mode}) for {args.duration:.0f} s", flush=True)
        next_progress = t0 + PROGRESS_S
        end = t0 + args.duration
        modes_seen: list[str] = []
        while time.monotonic() < end:
            self._spin_for(min(0.5, max(end - time.monotonic(), 0.0)))
            st = self.probe.last_state
            if st is not None and (not modes_seen or modes_seen[-1] != st.mode_name):
                modes_seen.append(st.mode_name)
            if time.monotonic() >= next_progress:
                next_progress += PROGRESS_S
                v = self._diag_values()
                print(f"[bench] t={time.monotonic() - t0:5.1f} s  periods {v.get('periods')}  "
                      f"on time {v.get('on_time_share')}  p99 {v.get('latency_p99_ms')} ms  "
                      f"max {v.get('latency_max_ms')} ms  late {v.get('late_commands')}  "
                      f"missing {v.get('missing_commands')}  "
                      f"supervisor {st.mode_name if st else '?'}", flush=True)
        report = json.loads(self._call(self.timing_report, "/exo/driver/timing_report").message)
        window_s = time.monotonic() - t0
        cpu1 = {name: _cpu_seconds(pid) for name, pid in pids.items()}
        sys1 = _system_busy()
        bench1 = _self_cpu_seconds()
        codes = b.stop()
        busy = (sys1[0] - sys0[0]) / max(sys1[1] - sys0[1], 1.0)
        tracking = None
        if args.record and b.bag_path is not None:
            tracking = walk_tracking(b.bag_path, RAMP_IN_S, args.duration)
            tracking["recording_problems"] = list(b.recording_problems)
        return {
            "tracking": tracking,
            "config": self.describe(),
            "startup_fault": startup_fault,
            "startup_report": self.startup_report,
            "scenario_error": scenario_error,
            "scenario_start_faults": start_faults,
            "report": report,
            "window_s": window_s,
            "cpu_percent": {n: 100.0 * (cpu1[n] - cpu0[n]) / window_s for n in pids},
            "system_busy_percent": 100.0 * busy,
            "bench_cpu_percent": 100.0 * (bench1 - bench0) / window_s,
            "cpus": os.cpu_count(),
            "supervisor_modes": modes_seen,
            "placement_errors": placement_errors,
            "exit_codes": codes,
            "run_dir": str(self.run_dir),
        }

    def describe(self) -> dict[str, Any]:
        a = self.args
        return {"executor": a.executor or "the nodes' own (single)", "composed": a.composed,
                "composed_pair": a.composed_pair, "affinity": a.affinity,
                "rt": a.rt, "gc": a.gc, "switch_interval_s": a.switch_interval,
                "sub_depth": a.sub_depth, "latch": a.latch,
                "command_interface": a.command_interface, "no_placement": a.no_placement,
                "record": a.record,
                "scenario": a.scenario, "duration_s": a.duration, "params": a.param,
                "domain_id": a.domain_id, "layout": self.layout.__dict__,
                "command": " ".join(["python", "bench/loop_timing.py", *sys.argv[1:]])}


def walk_tracking(bag: Path, skip_s: float, duration_s: float) -> dict[str, Any]:
    """Tracking RMS per joint over the window of a recorded walk, deg.

    The window is [last entry into WALK + skip_s, + duration_s] in the joint states' own
    stamps (graph time, in lockstep and in real time alike), so a lockstep run and a
    real-time run of the same scenario are judged over the same part of the gait.
    """
    import numpy as np

    from exo_control.analysis.bag_reader import load_exo_bag
    from exo_control.analysis.config import MetricsConfig
    from exo_control.analysis.sections.tracking import tracking_arrays, tracking_metrics

    data = load_exo_bag(bag)
    sup = data.supervisor
    arrays = tracking_arrays(data, MetricsConfig())
    if sup is None or arrays is None:
        return {"error": "no supervisor state or no reference in the bag"}
    walk = sup.mode == sup.mode_value("WALK")
    entries = np.flatnonzero(walk & ~np.concatenate([[False], walk[:-1]]))
    if entries.size == 0:
        return {"error": "the supervisor never entered WALK"}
    start_s = float(data.rel_s(sup.stamp_ns[entries[-1:]])[0]) + skip_s
    window = (arrays.t_s >= start_s) & (arrays.t_s < start_s + duration_s) & arrays.valid
    joints = tracking_metrics(arrays.q_ref_rad[window], arrays.q_rad[window], arrays.joints)
    return {
        "window_start_s": start_s,
        "samples": int(np.count_nonzero(window)),
        "rms_deg": {j: t.rms_error_deg for j, t in joints.items()},
        "max_abs_deg": {j: t.max_abs_error_deg for j, t in joints.items()},
    }


def lockstep_reference(args: argparse.Namespace, run_dir: Path) -> dict[str, Any]:
    """The same walk in lockstep, recorded: tracking over the same window, and its speed."""
    from exo_control.bringup.run import Bringup, RunOptions, resolve_config_path

    graph_s = RAMP_IN_S + args.duration
    options = RunOptions(
        graph="sim",
        robot=args.robot,
        scenario=str(resolve_config_path(args.scenario, "scenarios")),
        control_mode="lockstep",
        run_dir=run_dir,
        record=True,
        analyze=False,
        duration_s=graph_s,
        domain_id=args.domain_id,
    )
    sink = open(os.devnull, "w") if args.quiet else None  # noqa: SIM115
    bringup = Bringup(options, sink=sink)
    print(f"[bench] lockstep reference: {graph_s:.1f} s of graph time", flush=True)
    try:
        bringup.start()
        t0 = time.monotonic()
        ended = bringup.run_scenario()
        wall_s = time.monotonic() - t0
    finally:
        codes = bringup.stop()
    assert bringup.bag_path is not None
    tracking = walk_tracking(bringup.bag_path, RAMP_IN_S, args.duration)
    tracking["recording_problems"] = list(bringup.recording_problems)
    return {"ended": ended, "graph_s": graph_s, "wall_s": wall_s,
            "speed_vs_wall": graph_s / wall_s, "tracking": tracking, "exit_codes": codes,
            "run_dir": str(run_dir)}


def _place_dds_only(pid: int, prio: int) -> list[str]:
    from exo_core.rt import set_thread_placement

    errors: list[str] = []
    for tid_dir in Path(f"/proc/{pid}/task").iterdir():
        try:
            comm = (tid_dir / "comm").read_text().strip()
        except OSError:
            continue
        if comm.startswith("dds."):
            errors += set_thread_placement(int(tid_dir.name), set(), prio)
    return errors


# -- output -----------------------------------------------------------------------------


def _ms(summary: dict[str, float] | None, key: str) -> str:
    return f"{summary[key]:.3f}" if summary else "-"


def print_figures(result: dict[str, Any]) -> None:
    r = result["report"]
    c = result["config"]
    lat = r["latency_in_period"]
    allr = r["latency_all_answers"]
    iv = r["publish_interval"]
    periods = r["periods"] or 0
    share = r["on_time_share"]
    safe = r["within_safe_latency_share"]
    by_lat = r["answered_within_deadline_share"]
    by_lat_safe = r["answered_within_safe_share"]
    streaks = r["miss_streaks"]
    first = r["first_fault_long_after_s"]
    cpu = result["cpu_percent"]
    ours = sum(cpu.values()) + result["bench_cpu_percent"]
    others = result["system_busy_percent"] * result["cpus"] - ours
    composed = "pair" if c["composed_pair"] else c["composed"]
    label = (f"executor={c['executor']} composed={composed} affinity={c['affinity']} "
             f"rt={c['rt']} gc={c['gc']} switch={c['switch_interval_s'] or 'default'} "
             f"sub_depth={c['sub_depth'] or 10} "
             f"commands={c['command_interface']} "
             f"placement={'none' if c['no_placement'] else 'production'} "
             f"scenario={c['scenario']}")
    monitor_share = (f"{100 * share:.3f} % ({r['on_time']} of {periods} watched periods)"
                     if share is not None else "- (deadline monitor not armed)")
    monitor_safe = f"{100 * safe:.3f} %" if safe is not None else "-"
    bins = ", ".join(f"{k[4:]}: {v}" for k, v in streaks.items() if k.startswith("len_"))
    faults = ", ".join(f"{f['reason']} (after {f['after_s']} s)" for f in r["faults"])
    lines = [
        "",
        f"== loop timing: {label}",
        f"   command: {c['command']}",
        f"   window: {r['window_s']:.1f} s wall, {r['steps']} periods integrated",
        f"   achieved loop rate:          {r['loop_rate_hz']:.1f} Hz "
        f"(publish interval p50 {_ms(iv, 'p50_ms')} / p99 {_ms(iv, 'p99_ms')} / "
        f"max {_ms(iv, 'max_ms')} ms; {r['overruns_1_5_period']} intervals > 1.5 periods)",
        "   joint-level loop (the driver closes the law on its own state each period):",
        f"       periods started within 0.1 / 0.2 ms of schedule: "
        f"{_pct(r.get('started_within_0_1ms_share'))} / "
        f"{_pct(r.get('started_within_0_2ms_share'))}; skipped periods "
        f"{r.get('skipped_periods', '-')}",
        f"       period-start lateness p50 {_ms(r.get('period_start_lateness'), 'p50_ms')}  "
        f"p99 {_ms(r.get('period_start_lateness'), 'p99_ms')}  "
        f"p99.9 {_ms(r.get('period_start_lateness'), 'p999_ms')}  "
        f"max {_ms(r.get('period_start_lateness'), 'max_ms')} ms",
        f"       setpoint age at use p50 {_ms(r.get('setpoint_age'), 'p50_ms')}  "
        f"p99 {_ms(r.get('setpoint_age'), 'p99_ms')}  "
        f"p99.9 {_ms(r.get('setpoint_age'), 'p999_ms')}  "
        f"max {_ms(r.get('setpoint_age'), 'max_ms')} ms "
        f"(late beyond deadline_s {1e3 * r['deadline_s']:.1f} ms)",
        f"   watched periods on time (setpoint age):  {monitor_share}; answers by latency "
        f"{_pct(by_lat)} of {r['steps']} states",
        f"   answers within 0.5 ms:       {monitor_safe}; by latency {_pct(by_lat_safe)}",
        f"   late / missing:              {r['late']} / {r['missing']}  "
        f"(longest miss streak {r['longest_miss_streak']}; streaks by length {bins}; "
        f"{streaks['fault_long']} longer than {streaks['limit']})",
        f"   production fault rule (> {streaks['limit']} misses in a row): "
        + (f"would have latched after {first:.3f} s; {streaks['fault_long']} such streaks "
           f"({streaks['fault_long'] / r['window_s']:.2f} per s)" if first is not None
           else "never triggered in the window"),
        "   state-to-command latency, answered within the period (the monitor's view):",
        f"       p50 {_ms(lat, 'p50_ms')}  p99 {_ms(lat, 'p99_ms')}  "
        f"p99.9 {_ms(lat, 'p999_ms')}  max {_ms(lat, 'max_ms')} ms",
        f"   state-to-command latency, every first answer however late ({r['answers']}):",
        f"       p50 {_ms(allr, 'p50_ms')}  p99 {_ms(allr, 'p99_ms')}  "
        f"p99.9 {_ms(allr, 'p999_ms')}  max {_ms(allr, 'max_ms')} ms",
        f"   safety faults in the window: {faults or 'none'}",
        f"   start-up fault (before the window, cleared): {result['startup_fault'] or 'none'}",
        "   faults while starting the scenario (before the window): "
        f"{'; '.join(result['scenario_start_faults']) or 'none'}",
        "   CPU (% of one core): " + ", ".join(f"{n} {v:.0f}" for n, v in cpu.items())
        + f", bench {result['bench_cpu_percent']:.0f}; machine busy "
        f"{result['system_busy_percent']:.0f} % of {result['cpus']} CPUs "
        f"(other users about {max(others, 0.0):.0f} % of one core)",
        f"   supervisor modes: {' -> '.join(result['supervisor_modes'])}"
        + (f" (scenario not started: {result['scenario_error']})"
           if result["scenario_error"] else ""),
        f"   run directory: {result['run_dir']}",
    ]
    tr = result.get("tracking")
    if tr:
        lines.insert(-1, "   " + _tracking_line(tr))
    print("\n".join(lines), flush=True)


def _tracking_line(tr: dict[str, Any]) -> str:
    if "error" in tr:
        return f"tracking: {tr['error']}"
    rms = ", ".join(f"{j} {v:.3f}" for j, v in tr["rms_deg"].items() if v is not None)
    problems = tr.get("recording_problems") or []
    return (f"tracking RMS over the window [deg]: {rms} ({tr['samples']} states); recording "
            + ("complete" if not problems else "INCOMPLETE: " + "; ".join(problems)))


def print_comparison(ref: dict[str, Any], runs: dict[str, dict[str, Any]]) -> None:
    """The lockstep reference and the real-time runs side by side."""
    names = list(runs)
    ref_rms = ref["tracking"].get("rms_deg", {})

    def row(label: str, values: list[str]) -> str:
        return f"   {label:<44}" + "".join(f"{v:>22}" for v in values)

    def rep(key: str, sub: str | None = None, fmt: str = "{:.3f}") -> list[str]:
        out = []
        for n in names:
            v = runs[n]["report"].get(key)
            if sub is not None:
                v = v.get(sub) if isinstance(v, dict) else None
            out.append(fmt.format(v) if v is not None else "-")
        return out

    lines = ["", "== side by side (one bench run; the same walk and window)",
             row("", names),
             row("loop rate, Hz", rep("loop_rate_hz", fmt="{:.1f}")),
             row("periods started within 0.1 ms, %",
                 [_pct(runs[n]["report"].get("started_within_0_1ms_share")) for n in names]),
             row("periods started within 0.2 ms, %",
                 [_pct(runs[n]["report"].get("started_within_0_2ms_share")) for n in names]),
             row("skipped periods", rep("skipped_periods", fmt="{}")),
             row("setpoint age at use p50, ms", rep("setpoint_age", "p50_ms")),
             row("setpoint age at use p99, ms", rep("setpoint_age", "p99_ms")),
             row("setpoint age at use p99.9, ms", rep("setpoint_age", "p999_ms")),
             row("setpoint age at use max, ms", rep("setpoint_age", "max_ms")),
             row("streaks the production rule latches on",
                 [str(runs[n]["report"]["miss_streaks"]["fault_long"]) for n in names]),
             row("safety faults latched", [str(len(runs[n]["report"]["faults"])) for n in names])]
    for joint, ref_v in ref_rms.items():
        vals = []
        for n in names:
            v = (runs[n].get("tracking") or {}).get("rms_deg", {}).get(joint)
            vals.append(f"{v:.3f} ({100 * (v / ref_v - 1):+.1f} %)" if v and ref_v else "-")
        lines.append(row(f"tracking RMS {joint}, deg (lockstep {ref_v:.3f})", vals))
    for n in names:
        cpu = ", ".join(f"{k} {v:.0f}" for k, v in runs[n]["cpu_percent"].items())
        lines.append(f"   CPU (% of one core), {n}: {cpu}")
    lines.append(f"   lockstep reference: {ref['graph_s']:.1f} s of graph time in "
                 f"{ref['wall_s']:.1f} s of wall time ({ref['speed_vs_wall']:.2f}x real time); "
                 f"{_tracking_line(ref['tracking'])}")
    print("\n".join(lines), flush=True)


def _pct(share: float | None) -> str:
    return f"{100 * share:.3f} %" if share is not None else "-"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if not os.environ.get("AMENT_PREFIX_PATH") or not os.environ.get("EXO_ROOT"):
        print("loop_timing: source ros_ws/env.sh first", file=sys.stderr)
        return 1
    if args.compare:
        return compare(args)
    return run_one(args)


def compare(args: argparse.Namespace) -> int:
    """--compare: lockstep reference, then torque commands, then joint-level commands."""
    import copy

    base = args.name or time.strftime("loop-compare-%Y%m%d-%H%M%S")
    root = REPO / "runs" / base
    try:
        ref = lockstep_reference(args, root / "lockstep")
    except Exception as exc:  # a bench: report and go on to the real-time runs
        print(f"[bench] lockstep reference failed: {exc}", file=sys.stderr, flush=True)
        ref = {"graph_s": 0.0, "wall_s": 0.0, "speed_vs_wall": 0.0,
               "tracking": {"error": str(exc)}}
    runs: dict[str, dict[str, Any]] = {}
    for interface in ("torque", "joint_impedance"):
        one = copy.copy(args)
        one.command_interface, one.record, one.name = interface, True, f"{base}/{interface}"
        code = run_one(one, results=runs, key=interface)
        if code != 0:
            return code
    (root / "compare.json").write_text(json.dumps({"lockstep": ref, **runs}, indent=2) + "\n")
    print_comparison(ref, runs)
    print(f"   figures: {root / 'compare.json'}", flush=True)
    return 0


def run_one(args: argparse.Namespace, results: dict[str, Any] | None = None,
            key: str = "") -> int:
    from exo_control.errors import BringupError
    from exo_core.errors import ConfigError

    bench = Bench(args)
    try:
        result = bench.run()
    except KeyboardInterrupt:
        print("[bench] interrupted", file=sys.stderr)
        bench.bringup.stop()
        return 130
    except (BringupError, ConfigError) as exc:
        print(f"[bench] error: {exc}", file=sys.stderr, flush=True)
        bench.bringup.stop()
        return 1
    out = bench.run_dir / "loop_timing.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    print_figures(result)
    print(f"   figures: {out}", flush=True)
    if results is not None:
        results[key] = result
    return 0


if __name__ == "__main__":
    sys.exit(main())
