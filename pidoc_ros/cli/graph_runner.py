"""The open-loop graph that `pidoc-demo` and `pidoc-hosts` run: the demo's flags (each a
node parameter, under the demo's own defaults), the node processes, following /diagnostics
until the windows are trained and measured, and the summary: table, JSON and failed logs.
The commands only parse, choose where each node runs, and decide the exit code."""
from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pidoc_ros.core.files import to_json
from pidoc_ros.core.plant import PAPER_DT
from pidoc_ros.core.text import cell, markdown_table
from pidoc_ros.lifecycle import stop_on_signals
from pidoc_ros.ros import tables

from .flags import check_setting_flags
from .processes import (
    Child,
    node_child,
    reports_out,
    status_values,
    stop_all,
)
from .progress import TrainingProgress
from .refusals import check_device, check_output_directory, check_security, checked_domain

TURN_S = 0.2
HEARD_FROM_WAIT_S = 10.0          # longest the demo waits, once done, to hear from the sim


@dataclass
class Observed:
    windows: dict[float, dict] = field(default_factory=dict)     # by window start
    training: dict[float, dict] = field(default_factory=dict)
    pidoc: dict = field(default_factory=dict)
    sim: dict = field(default_factory=dict)
    monitor: dict = field(default_factory=dict)


DEMO_SIM = ("mu", "x0", "v0", "dt", "real_time_factor", "noise", "noise_current",
            "noise_additive", "noise_current_additive")
DEMO_PIDOC = ("amplitude", "lam", "layers", "neurons", "window", "hop", "max_iter", "optimizer",
              "reduction", "data_scale", "desired_loss", "dtype", "seed", "warm_start",
              "threads", "device", "mu_initial")
DEMO_DEFAULTS = {
    "dt": PAPER_DT,                 # the first window is the paper's grid
    "real_time_factor": 3.0,        # a window fills in 10 s, about as long as it trains
    "threads": 1,                   # on a small machine the other two nodes need a core
}


def demo_settings(table, names) -> list:
    """The settings named, as flags of a demo: under the demo's own defaults."""
    chosen = [setting for setting in table if setting.name in names]
    return [s.replace(default=DEMO_DEFAULTS[s.name]) if s.name in DEMO_DEFAULTS else s
            for s in chosen]


SIM_FLAGS = demo_settings(tables.SIM_PARAMETERS, DEMO_SIM)
PIDOC_FLAGS = demo_settings(tables.PIDOC_PARAMETERS, DEMO_PIDOC)


def add_run_flags(run, timeout: float, written: str, output_dirs: str) -> None:
    """The flags of a command that runs the demo's graph and waits for its windows (`begin`
    checks them); `output_dirs` says the default, which is out/ and the run's kind."""
    run.add_argument("--windows", type=int, default=2, help="trained windows to wait for "
                     "(default: 2)")
    run.add_argument("--timeout", type=float, default=timeout,
                     help=f"give up after this many seconds (default: {timeout:g})")
    run.add_argument("--output-dir", type=Path, default=None,
                     help=f"{written}; one run's kind only (default: {output_dirs})")
    run.add_argument("--domain-id", type=int, default=None,
                     help="ROS_DOMAIN_ID for the graph (default: ROS_DOMAIN_ID if set, else "
                     "one picked from the pid)")


def children(args: argparse.Namespace, out: Path, recorded: bool = False) -> list[Child]:
    """The three nodes; `recorded`: a recorder (`recorder_child`) reads the samples and the
    trajectories too, and the simulator and pidoc wait for it as for the others, so that it
    misses none."""
    logs = out / "logs"
    # the simulator stops with the last sample of the last wanted window (samples 0 .. n-1)
    duration = (args.window + (args.windows - 1) * args.hop - 1) * args.dt
    sim = {s.name: getattr(args, s.name) for s in SIM_FLAGS}
    pidoc = {s.name: getattr(args, s.name) for s in PIDOC_FLAGS}
    # stamps of the results and the diagnostics in simulated time, as the samples are
    sim_time = {"use_sim_time": True}
    return [
        node_child(tables.MONITOR_NODE, logs, output_dir=str(out.resolve()), **sim_time),
        node_child(tables.PIDOC_NODE, logs, **pidoc, **sim_time,
                   wait_for_readers=1 + recorded),
        node_child(tables.SIM_NODE, logs, **sim, duration=duration,
                   wait_for_subscribers=2 + recorded),
    ]


class Follower:
    """What the demo reads on /diagnostics: the monitor's figures per window and its counts,
    pidoc's training figures per window and its counts, the simulator's count (the last of
    each comes as its node stops)."""

    def __init__(self, progress: TrainingProgress | None = None):
        from pidoc_ros.ros import graph  # rclpy: only once the children are forked

        self.seen = Observed()
        self._progress = progress
        self._handlers = {
            graph.status_name(tables.MONITOR_NODE, graph.CONTROL_TASK): self._on_control,
            graph.status_name(tables.MONITOR_NODE, graph.PLANT_TRACKING_TASK): self._on_plant,
            graph.status_name(tables.PIDOC_NODE, graph.TRAINING_TASK): self._on_training,
            graph.status_name(tables.SIM_NODE, graph.PLANT_TASK): self._on_sim,
            graph.status_name(tables.MONITOR_NODE, graph.MONITOR_INPUT_TASK): self._on_monitor,
        }

    def on_diagnostics(self, msg) -> None:
        for status in msg.status:
            handler = self._handlers.get(status.name)
            if handler is not None:
                handler(status_values(status))

    def windows_complete(self) -> int:
        """Windows measured by the monitor whose training figures have come too."""
        return sum("control" in window and start in self.seen.training
                   for start, window in self.seen.windows.items())

    def reports_out(self) -> bool:
        """The monitor has written a report for every window measured (`reports_out`)."""
        return reports_out(self.seen.monitor,
                           sum("control" in window for window in self.seen.windows.values()))

    def windows_lost(self, wanted: int) -> str | None:
        """Why fewer than `wanted` windows will come, once pidoc has accounted for each of
        them (the sim stops after the wanted windows) and the monitor has measured every one
        published; None while more may come."""
        pidoc = self.seen.pidoc
        lost = {"skipped (training is slower than the windows arrive: see pidoc's log)":
                pidoc.get("windows_skipped", 0),
                "dropped unpublished": pidoc.get("windows_dropped_unpublished", 0),
                "failed": pidoc.get("windows_failed", 0),
                "cancelled": pidoc.get("windows_cancelled", 0)}
        published = pidoc.get("windows_published", 0)
        if published + sum(lost.values()) < wanted or self.windows_complete() < published:
            return None
        return f"{self.windows_complete()} of {wanted} windows trained and measured: " + \
            ", ".join(f"{count:.0f} {why}" for why, count in lost.items() if count)

    def _on_control(self, values: dict) -> None:
        start = values["window_start_s"]
        if start not in self.seen.windows or "control" not in self.seen.windows[start]:
            self.seen.windows.setdefault(start, {})["control"] = values
            print(f"  window {values['window']:.0f} [t {start:.2f}-{values['window_end_s']:.2f} "
                  f"s]: control rmse_x {values['rmse_x']:.4g}, "
                  f"radius {values['radius_mean']:.4g}, period {values['period_s']:.4g} s, "
                  f"phase lag {values['phase_lag_s']:.3g} s", flush=True)

    def _on_plant(self, values: dict) -> None:
        self.seen.windows.setdefault(values["window_start_s"], {})["plant"] = values

    def _on_training(self, values: dict) -> None:
        self.seen.pidoc = values
        if self._progress is not None:
            self._progress.update(values)
        if "window_start_s" in values and "iterations" in values:
            self.seen.training[values["window_start_s"]] = values

    def _on_sim(self, values: dict) -> None:
        self.seen.sim = values

    def _on_monitor(self, values: dict) -> None:
        self.seen.monitor = values


def follow(args: argparse.Namespace, kids: list[Child], domain: int, stop: Callable[[], bool],
           follower: Follower | None = None,
           each_turn: Callable[[], None] = lambda: None,
           recorder: Child | None = None) -> tuple[Observed, str]:
    """Listen on /diagnostics until the windows are done, a node (or the recorder) dies, the
    time is up or the user stops (`each_turn` runs between turns), then stop the nodes while
    still listening, for their final counts, and the recorder after them; what was seen and
    how it ended. Imports rclpy only now: the
    children were forked while this process had no threads (a forked child of a threaded
    process may deadlock before exec)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from pidoc_ros.ros import graph
    from pidoc_ros.ros.runner import executor, retire

    follower = follower or Follower(TrainingProgress(args.window))
    rclpy.init(domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = Node("pidoc_demo", start_parameter_services=False)
    node.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, follower.on_diagnostics,
                             graph.DIAGNOSTICS_QOS)
    spinner = executor()
    spinner.add_node(node)

    watched = kids + ([recorder] if recorder is not None else [])

    def turn() -> None:
        spinner.spin_once(timeout_sec=TURN_S)
        each_turn()
        for child in watched:
            child.sample_memory()
    try:
        outcome = _wait_for_windows(args, watched, turn, follower, stop)
        if outcome == "done":
            # A short run can end before discovery has matched this process with the sim
            # (seconds, on a loaded machine); its last status would then reach nobody.
            # The monitor's figures are drawn before it is stopped, not while it stops.
            deadline = time.monotonic() + HEARD_FROM_WAIT_S
            while not (follower.seen.sim and follower.reports_out()) and \
                    time.monotonic() < deadline and not stop():
                turn()
    finally:
        stop_all(kids, while_waiting=lambda: spinner.spin_once(timeout_sec=0.05))
        stop_all([recorder] if recorder is not None else [])
        retire(spinner, node)
    return follower.seen, outcome


def _wait_for_windows(args, kids: list[Child], turn, follower: Follower, stop) -> str:
    deadline = time.monotonic() + args.timeout
    while time.monotonic() < deadline:
        turn()
        dead = [c for c in kids if c.process.poll() is not None]
        if stop():
            return "interrupted"
        if dead:
            return f"{dead[0].name} exited early with code {dead[0].process.returncode}"
        if follower.windows_complete() >= args.windows:
            return "done"
        if (lost := follower.windows_lost(args.windows)) is not None:
            return lost
    return "timeout"


def summary_rows(seen: Observed) -> list[dict]:
    rows = []
    for window_start in sorted(seen.windows):
        window = seen.windows[window_start]
        control, plant = window.get("control", {}), window.get("plant", {})
        training = seen.training.get(window_start, {})
        rows.append({"window": control.get("window"), "window_start_s": window_start,
                     "iterations": training.get("iterations"),
                     "loss": training.get("loss"), "train_time_s": training.get("train_time_s"),
                     "latency_s": training.get("latency_s"), "kernel": training.get("kernel"),
                     **{f"control_{k}": control.get(k) for k in
                        ("rmse_x", "rmse_xddot", "amplitude", "radius_mean", "period_s",
                         "phase_lag_s", "paper_error_as_published")},
                     **{f"plant_{k}": plant.get(k)
                        for k in ("rmse_x", "radius_mean", "period_s")}})
    return rows


# the summary table: heading -> (the row's key, its format)
SUMMARY_COLUMNS = {
    "window": ("window", ".0f"), "start (s)": ("window_start_s", ".2f"),
    "iterations": ("iterations", ".0f"), "loss": ("loss", ".5g"),
    "train (s)": ("train_time_s", ".2f"), "latency (s)": ("latency_s", ".2f"),
    "rmse_x": ("control_rmse_x", ".4g"), "rmse_x''": ("control_rmse_xddot", ".4g"),
    "radius": ("control_radius_mean", ".4g"), "period (s)": ("control_period_s", ".4g"),
    "phase lag (s)": ("control_phase_lag_s", ".3g"),
    "free plant rmse_x": ("plant_rmse_x", ".4g")}


def print_summary(rows, seen: Observed, kids: list[Child]) -> None:
    print()
    print("\n".join(markdown_table(list(SUMMARY_COLUMNS), (
        [cell(r[key], spec) for key, spec in SUMMARY_COLUMNS.values()] for r in rows))))
    print()
    print(f"samples: vdp_sim published {_count(seen.sim, 'samples_published', tables.SIM_NODE)}"
          f", pidoc accepted {_count(seen.pidoc, 'samples_accepted', tables.PIDOC_NODE)}, "
          f"dropped {cell(seen.pidoc.get('samples_dropped'), '.0f')}, pidoc_monitor received "
          f"{_count(seen.monitor, 'samples_received', tables.MONITOR_NODE)}; windows skipped "
          f"{cell(seen.pidoc.get('windows_skipped'), '.0f')}")
    print("peak memory: " + ", ".join(f"{c.name} {c.peak_rss_kb / 1024:.0f} MiB" for c in kids))
    paths = sorted({r["kernel"] for r in rows if r["kernel"] is not None})
    print(f"network computed on the {' and '.join(paths) or '(unknown)'} path "
          "(c: the CPU kernel; torch: tensor operations, about 3x slower)")


def _count(status: dict, key: str, node: str) -> str:
    """A node's final count, or why there is none."""
    value = status.get(key)
    return f"{value:.0f}" if value is not None else f"? ({node}'s last status did not arrive)"


def begin(parser: argparse.ArgumentParser, args: argparse.Namespace, flags: list,
          kind: str) -> tuple[Path, int, list[int]]:
    """What a command that runs the demo's graph does first: check its security settings,
    flags, domain, device and output directory (out/KIND by default, made here), and note
    SIGINT and SIGTERM rather than die of them (the nodes are then stopped in order);
    (output directory, domain, signals noted)."""
    check_security(parser)
    if args.windows < 1:
        parser.error(f"--windows must be >= 1 (got {args.windows})")
    check_setting_flags(parser, args, flags)
    domain = checked_domain(parser, args.domain_id, 1)
    check_device(parser, args.device)
    out = output_directory(args.output_dir, kind)
    check_output_directory(parser, "--output-dir", out, kind)
    return out, domain, stop_on_signals()


def output_directory(given: Path | None, kind: str) -> Path:
    """--output-dir, or out/KIND: each kind of run has its own."""
    return given if given is not None else Path("out") / kind


def write_summary(path: Path, kind: str, outcome: str, rows: list[dict], seen: Observed,
                  kids: list[Child]) -> None:
    path.write_text(to_json({
        "run": kind, "outcome": outcome, "windows": rows,
        "exit_codes": {c.name: c.exit_code for c in kids},
        "peak_rss_mib": {c.name: c.peak_rss_kb / 1024 for c in kids},
        "samples_published": seen.sim.get("samples_published"),
        "pidoc_status": seen.pidoc, "monitor_status": seen.monitor}))


def print_failed_logs(kids: list[Child], outcome: str) -> None:
    for child in kids:
        if child.exit_code not in (0, None) or outcome.startswith(child.name):
            print(child.log_tail(), file=sys.stderr)
