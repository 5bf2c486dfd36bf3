"""Helpers for the integration tests: real node processes and a listening test node."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from pidoc_ros.cli.processes import MODULES as NODES
from pidoc_ros.cli.processes import ros_args


def start_node(name: str, namespace: str | None = None, **params) -> subprocess.Popen:
    """A node as a process of its own; in `namespace` (e.g. "/a") if given."""
    remap = ["-r", f"__ns:={namespace}"] if namespace else []
    return subprocess.Popen([sys.executable, "-m", NODES[name], *ros_args(**params), *remap],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def stop(process: subprocess.Popen, sig=signal.SIGINT, timeout: float = 5.0):
    """Signal, wait; kill as the fallback. Returns (exit code or None if it hung, output)."""
    if process.poll() is None:
        process.send_signal(sig)
    try:
        code = process.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        code = None
    return code, process.stdout.read()


def stop_cleanly(processes: dict[str, subprocess.Popen]) -> None:
    """SIGINT to each; every one must exit 0, without a traceback."""
    outputs = {name: stop(process) for name, process in processes.items()}
    for name, (code, output) in outputs.items():
        assert code == 0, f"{name} exited with {code}:\n{output}"
        assert "Traceback" not in output, output


class Listener:
    """A test-side node in its own context, spun in a daemon thread, that records messages."""

    def __init__(self, name: str = "test_listener"):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.messages = defaultdict(list)
        self._changed = threading.Condition()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:                     # the context is going away
                break

    def subscribe(self, msg_type, topic: str, qos, key: str | None = None):
        key = key or topic

        def record(msg):
            with self._changed:
                self.messages[key].append(msg)
                self._changed.notify_all()
        return self.node.create_subscription(msg_type, topic, record, qos)

    def wait_for(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        with self._changed:
            while not predicate(self.messages):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
                self._changed.wait(min(remaining, 0.2))
        return self.messages

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(2.0)


def status_values(status) -> dict[str, str]:
    return {item.key: item.value for item in status.values}


def statuses(messages, name: str) -> list[dict[str, str]]:
    return [status_values(s) for array in messages["/diagnostics"] for s in array.status
            if s.name == name]
