"""`pidoc-demo`: the three nodes as separate processes, one consistent set of parameters.

Starts pidoc_monitor, pidoc and vdp_sim in their own ROS domain with localhost discovery,
follows /diagnostics until N windows are trained and measured (or a timeout, or a node
dies), prints a summary, and shuts every process down: SIGINT, then SIGTERM, then kill.
Each child also gets SIGTERM from the kernel should the demo itself die.
"""
from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130
PAPER_DT = 30.0 / 2999.0            # 3000 samples on the paper's linspace(0, 30, 3000)
PR_SET_PDEATHSIG = 1
STOP_GRACE_S = (5.0, 3.0)           # after SIGINT, then after SIGTERM


@dataclass
class Child:
    name: str
    command: list[str]
    log_path: Path
    process: subprocess.Popen | None = None
    peak_rss_kb: int = 0
    exit_code: int | None = None

    def sample_memory(self) -> None:
        try:
            status = Path(f"/proc/{self.process.pid}/status").read_text()
        except OSError:
            return
        for line in status.splitlines():
            if line.startswith("VmHWM:"):
                self.peak_rss_kb = max(self.peak_rss_kb, int(line.split()[1]))


@dataclass
class Observed:
    windows: dict[float, dict] = field(default_factory=dict)     # by window start
    training: dict[float, dict] = field(default_factory=dict)
    pidoc: dict = field(default_factory=dict)
    sim: dict = field(default_factory=dict)


def _parent_death_signal() -> None:
    """In the child before exec: a new session, and SIGTERM when the demo dies."""
    os.setsid()
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pidoc-demo", description=__doc__.splitlines()[0])
    run = parser.add_argument_group("the demo")
    run.add_argument("--windows", type=int, default=2, help="trained windows to wait for")
    run.add_argument("--timeout", type=float, default=110.0, help="give up after this many s")
    run.add_argument("--output-dir", type=Path, default=Path("out/demo"),
                     help="figures, reports and node logs")
    run.add_argument("--domain-id", type=int, default=None,
                     help="ROS_DOMAIN_ID for the graph (default: one picked from the pid)")
    sim = parser.add_argument_group("vdp_sim")
    sim.add_argument("--mu", type=float, default=1.0)
    sim.add_argument("--x0", type=float, default=1.0)
    sim.add_argument("--v0", type=float, default=0.0)
    sim.add_argument("--dt", type=float, default=PAPER_DT,
                     help="step, s (default 30/2999: the first window is the paper's grid)")
    sim.add_argument("--real-time-factor", type=float, default=3.0,
                     help="simulated s per wall s (default 3: a window fills in 10 s, "
                          "about as long as it trains)")
    sim.add_argument("--noise", type=float, default=0.0)
    pidoc = parser.add_argument_group("pidoc")
    pidoc.add_argument("--amplitude", type=float, default=2.0)
    pidoc.add_argument("--lam", type=float, default=1.0)
    pidoc.add_argument("--layers", type=int, default=6)
    pidoc.add_argument("--neurons", type=int, default=30)
    pidoc.add_argument("--window", type=int, default=3000)
    pidoc.add_argument("--hop", type=int, default=3000)
    pidoc.add_argument("--max-iter", type=int, default=200_000)
    pidoc.add_argument("--reduction", default="sum", choices=("sum", "mean"))
    pidoc.add_argument("--seed", type=int, default=0)
    pidoc.add_argument("--warm-start", action=argparse.BooleanOptionalAction, default=True)
    pidoc.add_argument("--threads", type=int, default=1,
                       help="torch threads of the training (default 1: on a small machine the "
                            "other two nodes need a core)")
    return parser


def _ros_args(**params) -> list[str]:
    args = ["--ros-args"]
    for name, value in params.items():
        text = ("true" if value else "false") if isinstance(value, bool) else \
            ".inf" if value == math.inf else repr(value) if isinstance(value, float) else str(value)
        args += ["-p", f"{name}:={text}"]
    return args


def children(args, out: Path) -> list[Child]:
    python = sys.executable
    logs = out / "logs"
    # the simulator stops with the last sample of the last wanted window (samples 0 .. n-1)
    duration = (args.window + (args.windows - 1) * args.hop - 1) * args.dt
    return [
        Child("pidoc_monitor", [python, "-m", "pidoc_ros.monitor_node"] + _ros_args(
            output_dir=str(out.resolve())), logs / "pidoc_monitor.log"),
        Child("pidoc", [python, "-m", "pidoc_ros.pidoc_node"] + _ros_args(
            amplitude=args.amplitude, lam=args.lam, layers=args.layers, neurons=args.neurons,
            window=args.window, hop=args.hop, max_iter=args.max_iter, reduction=args.reduction,
            seed=args.seed, warm_start=args.warm_start, threads=args.threads), logs / "pidoc.log"),
        Child("vdp_sim", [python, "-m", "sim_node.node"] + _ros_args(
            mu=args.mu, x0=args.x0, v0=args.v0, dt=args.dt,
            real_time_factor=args.real_time_factor, noise=args.noise, duration=duration,
            wait_for_subscribers=2), logs / "vdp_sim.log"),
    ]


def start(child: Child, env: dict) -> None:
    child.log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(child.log_path, "w") as log:
        child.process = subprocess.Popen(child.command, env=env, stdin=subprocess.DEVNULL,
                                         stdout=log, stderr=subprocess.STDOUT,
                                         preexec_fn=_parent_death_signal)


def stop_all(kids: list[Child]) -> None:
    """SIGINT, then SIGTERM, then SIGKILL, each to the whole process group."""
    running = [c for c in kids if c.process is not None]
    for sig, grace in ((signal.SIGINT, STOP_GRACE_S[0]), (signal.SIGTERM, STOP_GRACE_S[1]),
                       (signal.SIGKILL, 5.0)):
        alive = [c for c in running if c.process.poll() is None]
        for child in alive:
            child.sample_memory()
            try:
                os.killpg(child.process.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + grace
        for child in alive:
            try:
                child.process.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for child in running:
        child.exit_code = child.process.wait()


def _values(status) -> dict:
    values = {}
    for item in status.values:
        try:
            values[item.key] = float(item.value)
        except ValueError:
            values[item.key] = item.value
    return values


def run_graph(args, kids: list[Child], env: dict, stop) -> tuple[Observed, str]:
    """Start the nodes, listen on /diagnostics and follow them until done; what was seen and
    how it ended. The nodes start first, while this process has no threads yet (a forked
    child of a threaded process may deadlock before exec); the simulator holds its first
    step until pidoc and the monitor subscribe, long after this listener is up."""
    for child in kids:
        start(child, env)
    os.environ.update(env)
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from .ros_common import DIAGNOSTICS_QOS

    seen = Observed()

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            values = _values(status)
            if status.name == "pidoc_monitor: control vs desired":
                start = values["window_start_s"]
                if start not in seen.windows:
                    seen.windows[start] = {"control": values}
                    print(f"  window at t = {start:.2f} s: control rmse_x {values['rmse_x']:.4g}, "
                          f"radius {values['radius_mean']:.4g}, period {values['period_s']:.4g} s, "
                          f"phase lag {values['phase_lag_s']:.3g} s", flush=True)
            elif status.name == "pidoc_monitor: free plant vs desired":
                seen.windows.setdefault(values["window_start_s"], {})["plant"] = values
            elif status.name == "pidoc: training":
                seen.pidoc = values
                if "window_start_s" in values and "iterations" in values:
                    seen.training[values["window_start_s"]] = values
            elif status.name == "vdp_sim: plant":
                seen.sim = values

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node("pidoc_demo", start_parameter_services=False)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, DIAGNOSTICS_QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + args.timeout
    outcome = "timeout"
    try:
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.2)
            for child in kids:
                child.sample_memory()
            dead = [c for c in kids if c.process.poll() is not None]
            if stop():
                outcome = "interrupted"
                break
            if dead:
                outcome = f"{dead[0].name} exited early with code {dead[0].process.returncode}"
                break
            complete = [s for s, w in seen.windows.items() if "control" in w and s in seen.training]
            if len(complete) >= args.windows:
                outcome = "done"
                break
        settle = time.monotonic() + 2.0         # the simulator's final count, for the summary
        while outcome == "done" and seen.sim.get("state") != "finished" and \
                time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return seen, outcome


def summary_rows(seen: Observed) -> list[dict]:
    rows = []
    for start in sorted(seen.windows):
        window = seen.windows[start]
        control, plant = window.get("control", {}), window.get("plant", {})
        training = seen.training.get(start, {})
        rows.append({"window_start_s": start, "iterations": training.get("iterations"),
                     "loss": training.get("loss"), "train_time_s": training.get("train_time_s"),
                     "latency_s": training.get("latency_s"),
                     **{f"control_{k}": control.get(k) for k in
                        ("rmse_x", "rmse_xddot", "amplitude", "radius_mean", "period_s",
                         "phase_lag_s", "paper_error_as_published")},
                     **{f"plant_{k}": plant.get(k) for k in ("rmse_x", "radius_mean", "period_s")}})
    return rows


def print_summary(rows, seen: Observed, kids: list[Child]) -> None:
    def cell(value, spec):
        return "-" if value is None else format(value, spec)

    print()
    print("| window start (s) | iterations | loss | train (s) | latency (s) | rmse_x | rmse_x'' | "
          "radius | period (s) | phase lag (s) | free plant rmse_x |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['window_start_s']:.2f} | {cell(r['iterations'], '.0f')} | {cell(r['loss'], '.5g')} "
              f"| {cell(r['train_time_s'], '.2f')} | {cell(r['latency_s'], '.2f')} "
              f"| {cell(r['control_rmse_x'], '.4g')} | {cell(r['control_rmse_xddot'], '.4g')} "
              f"| {cell(r['control_radius_mean'], '.4g')} | {cell(r['control_period_s'], '.4g')} "
              f"| {cell(r['control_phase_lag_s'], '.3g')} | {cell(r['plant_rmse_x'], '.4g')} |")
    sent = seen.sim.get("samples_published")
    accepted = seen.pidoc.get("samples_accepted")
    print()
    print(f"samples: vdp_sim published {cell(sent, '.0f')}, pidoc accepted {cell(accepted, '.0f')}, "
          f"dropped {cell(seen.pidoc.get('samples_dropped'), '.0f')}, windows skipped "
          f"{cell(seen.pidoc.get('windows_skipped'), '.0f')}")
    print("peak memory: " + ", ".join(f"{c.name} {c.peak_rss_kb / 1024:.0f} MiB" for c in kids))


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.windows < 1:
        build_parser().error(f"--windows must be >= 1 (got {args.windows})")
    out = args.output_dir
    out.mkdir(parents=True, exist_ok=True)
    domain = args.domain_id if args.domain_id is not None else 1 + os.getpid() % 100
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1"}
    stopping: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda number, _frame: stopping.append(number))

    kids = children(args, out)
    print(f"pidoc-demo: domain {domain}, {args.windows} window(s) of {args.window} samples, "
          f"real_time_factor {args.real_time_factor}; logs in {out / 'logs'}", flush=True)
    started = time.monotonic()
    try:
        seen, outcome = run_graph(args, kids, env, lambda: bool(stopping))
    finally:
        stop_all(kids)
    rows = summary_rows(seen)
    print_summary(rows, seen, kids)
    codes = {c.name: c.exit_code for c in kids}
    print(f"exit codes: {codes}; {outcome} after {time.monotonic() - started:.1f} s")
    (out / "summary.json").write_text(json.dumps({
        "outcome": outcome, "windows": rows, "exit_codes": codes,
        "peak_rss_mib": {c.name: c.peak_rss_kb / 1024 for c in kids},
        "samples_published": seen.sim.get("samples_published"),
        "pidoc_status": seen.pidoc}, indent=2) + "\n")
    print(f"figures and reports: {out}")
    if outcome != "done":
        for child in kids:
            if child.exit_code not in (0, None) or outcome.startswith(child.name):
                tail = child.log_path.read_text().splitlines()[-10:]
                print(f"--- last lines of {child.log_path}:\n" + "\n".join(tail), file=sys.stderr)
    if stopping:
        return EXIT_INTERRUPTED
    return EXIT_OK if outcome == "done" and all(c == 0 for c in codes.values()) else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
