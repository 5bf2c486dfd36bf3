"""Node processes for the commands that start a graph (`pidoc-demo`, `pidoc-compare`).

Each node runs as its own process in a session of its own, gets SIGTERM from the kernel should
the command die, and is stopped with SIGINT, then SIGTERM, then SIGKILL. Start every child
before importing rclpy: a child forked from a process with threads may deadlock before exec.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pidoc_ros.lifecycle import NODE_STOP_LIMIT_S
from pidoc_ros.nodes.recorder.bag import bag_summary
from pidoc_ros.ros import tables

PR_SET_PDEATHSIG = 1
# after SIGINT (a node's own stop, by design), then after SIGTERM, before SIGKILL
STOP_GRACE_S = (NODE_STOP_LIMIT_S + 1.0, 3.0)

MODULES = {tables.SIM_NODE: "pidoc_ros.nodes.sim.node",
           tables.PIDOC_NODE: "pidoc_ros.nodes.trainer.node",
           tables.MONITOR_NODE: "pidoc_ros.nodes.monitor.node",
           tables.CONTROLLER_NODE: "pidoc_ros.nodes.controller.node"}
RECORDER = tables.RECORDER_NODE
BAG = "bag"                         # a command's recording of its run, in its output directory


@dataclass
class Child:
    name: str
    command: list[str]
    log_path: Path
    process: subprocess.Popen | None = None
    peak_rss_kb: int = 0
    exit_code: int | None = None

    def sample_memory(self) -> None:
        self.peak_rss_kb = max(self.peak_rss_kb, self.memory_kb("VmHWM"))

    def memory_kb(self, field: str = "VmRSS") -> int:
        """A memory figure of /proc/PID/status (VmRSS: now; VmHWM: the peak); 0 once gone."""
        try:
            status = Path(f"/proc/{self.process.pid}/status").read_text()
        except OSError:
            return 0
        return next((int(line.split()[1]) for line in status.splitlines()
                     if line.startswith(f"{field}:")), 0)

    def exited(self) -> bool:
        return self.process is not None and self.process.poll() is not None

    def log_tail(self, lines: int = 10) -> str:
        tail = self.log_path.read_text().splitlines()[-lines:]
        return f"--- last lines of {self.log_path}:\n" + "\n".join(tail)


def node_child(node: str, logs: Path, **params) -> Child:
    """The node `node` (a key of MODULES) with these parameters, logging to logs/NODE.log."""
    command = [sys.executable, "-m", MODULES[node], *ros_args(**params)]
    return Child(node, command, logs / f"{node}.log")


def recorder_child(bag: Path, logs: Path) -> Child:
    """pidoc-record into `bag`, replacing an earlier run's bag there, as a command's other
    outputs are replaced (raises ValueError if `bag` holds anything else)."""
    if (bag / "metadata.yaml").is_file() or any(bag.glob("*.mcap")):
        shutil.rmtree(bag)
    if bag.exists():
        raise ValueError(f"{bag} must be an earlier run's bag or absent (it holds other "
                         "files); move it away")
    return Child(RECORDER, [sys.executable, "-m", "pidoc_ros.nodes.recorder.node", str(bag)],
                 logs / f"{RECORDER}.log")


def print_recording(bag: Path, recorder: Child) -> None:
    """What the recorder wrote, once it has stopped."""

    print(f"recording: {bag_summary(bag)} (pidoc-record's log: {recorder.log_path})")


def ros_args(**params) -> list[str]:
    args = ["--ros-args"]
    for name, value in params.items():
        args += ["-p", f"{name}:={yaml_value(value)}"]
    return args


def yaml_value(value) -> str:
    """A value as `-p NAME:=VALUE` takes it (YAML: true, .inf, .nan, and strings quoted, or
    `off` would be read as false)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f".{value}" if not math.isfinite(value) else repr(value)
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


def chosen_domain(base: int) -> int:
    """The ROS_DOMAIN_ID a user exported (so that `ros2 topic echo` beside it sees the
    graph), else one picked from the pid, from `base` on."""
    exported = os.environ.get("ROS_DOMAIN_ID", "")
    return int(exported) if exported.isdigit() else base + os.getpid() % 100


def graph_environment(domain: int) -> dict:
    """The children's environment: their own domain, discovery on this machine only. This
    process joins the graph too (rclpy.init with domain_id), so its own discovery is limited
    here as well."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONUNBUFFERED": "1"}


def tie_to_parent() -> None:
    """In the child before exec: a new session, and SIGTERM when the parent dies."""
    os.setsid()
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def start(child: Child, env: dict) -> None:
    child.log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(child.log_path, "w") as log:
        child.process = subprocess.Popen(child.command, env=env, stdin=subprocess.DEVNULL,
                                         stdout=log, stderr=subprocess.STDOUT,
                                         preexec_fn=tie_to_parent)


def stop_all(kids: list[Child], while_waiting: Callable[[], None] | None = None) -> None:
    """SIGINT, then SIGTERM, then SIGKILL, each to the whole process group. `while_waiting`
    (spinning a listener, say) runs while they stop: a node's last status comes then."""
    running = [c for c in kids if c.process is not None]
    pause = while_waiting or (lambda: time.sleep(0.05))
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
        while any(c.process.poll() is None for c in alive) and time.monotonic() < deadline:
            pause()
    for child in running:
        child.exit_code = child.process.wait()


def reports_out(monitor_input: dict, reports: int) -> bool:
    """Whether the monitor (its `pidoc_monitor: input` values) has written, or given up,
    `reports` reports: a figure takes it seconds on a busy machine, so a command waits for
    them before it stops the monitor, whose stop would otherwise take as long."""
    return monitor_input.get("reports_written", 0) + \
        monitor_input.get("reports_unwritten", 0) >= reports


def status_values(status) -> dict:
    """A DiagnosticStatus's values, numbers as floats."""
    values = {}
    for item in status.values:
        try:
            values[item.key] = float(item.value)
        except ValueError:
            values[item.key] = item.value
    return values
