"""Helpers for the integration tests: real node processes and a listening test node."""
from __future__ import annotations

import contextlib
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
from pidoc_ros.cli.processes import STOP_GRACE_S, ros_args, tie_to_parent


def start_node(name: str, namespace: str | None = None, **params) -> subprocess.Popen:
    """A node as a process of its own; in `namespace` (e.g. "/a") if given."""
    remap = ["-r", f"__ns:={namespace}"] if namespace else []
    return subprocess.Popen([sys.executable, "-m", NODES[name], *ros_args(**params), *remap],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=tie_to_parent,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def run(node: str, *args, env=None, timeout=60) -> subprocess.CompletedProcess:
    """A node's command line, run to its end (--help, a refusal)."""
    return subprocess.run([sys.executable, "-m", NODES[node], *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


def one_line_refusal(done) -> str:
    """The one line a refused start prints, with exit code 2 and no traceback."""
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


# (command, exit code, output) of each node stopped during the current test, shown beside
# its failure (conftest.py): a node's own log is often what says why a wait timed out
STOPPED: list[tuple[str, int | None, str]] = []


def stop(process: subprocess.Popen, sig=signal.SIGINT, timeout: float = STOP_GRACE_S[0]):
    """Signal, wait; kill as the fallback. Returns (exit code or None if it hung, output)."""
    if process.poll() is None:
        process.send_signal(sig)
    try:
        code = process.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        code = None
    output = process.stdout.read()
    STOPPED.append((process.args[2], code, output))
    return code, output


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


@contextlib.contextmanager
def listening(*subscriptions, name: str = "test_listener"):
    """A Listener subscribed to each (type, topic, qos), closed afterwards."""
    listener = Listener(name)
    for msg_type, topic, qos in subscriptions:
        listener.subscribe(msg_type, topic, qos)
    try:
        yield listener
    finally:
        listener.close()


def status_values(status) -> dict[str, str]:
    return {item.key: item.value for item in status.values}


def statuses(messages, name: str) -> list[dict[str, str]]:
    return [status_values(s) for array in messages["/diagnostics"] for s in array.status
            if s.name == name]


def assert_alive(processes: dict[str, subprocess.Popen]) -> None:
    for name, process in processes.items():
        assert process.poll() is None, f"{name} died:\n{process.stdout.read()}"


def count(status: dict[str, str], key: str) -> int:
    """An integer count of a status; 0 for a key not there yet (dropped_<reason> appears with
    its first drop)."""
    return int(status.get(key, 0))


def latest_status(messages, name: str) -> dict[str, str]:
    """The latest status named `name` ({} before the first): the counts a case starts from."""
    found = statuses(messages, name)
    return found[-1] if found else {}


# rmw_fastrtps drops a service's reply when the client's reply reader has not matched
# within 100 ms of the request (ros2/rmw_fastrtps#390, #418), which a loaded machine's
# discovery can take: a call whose reply has not come by then is sent again
RESEND_S = 2.0


def reply(send, timeout: float = 10.0, what: str = "the reply"):
    """The result of `send()`, an idempotent service or parameter call (a future), sent again
    every RESEND_S until one reply comes; the Listener's thread spins them."""
    deadline = time.monotonic() + timeout
    futures, sent_at = [send()], time.monotonic()
    while not any(future.done() for future in futures):
        now = time.monotonic()
        if now > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        if now - sent_at >= RESEND_S:
            futures.append(send())
            sent_at = now
        time.sleep(0.02)
    return next(future for future in futures if future.done()).result()


def stop_cleanly_together(processes: dict[str, subprocess.Popen]) -> None:
    """As stop_cleanly, with every process signalled before any is waited for: each node's
    last flush may wait its whole limit for acknowledgements (from readers that are stopping
    too), so one after the other would add those up. Each gets the whole grace pidoc-demo
    gives (SIGINT, then SIGTERM) before it counts as hung. Signalled once: a second SIGINT
    that comes while a node's interpreter exits can end it with -2."""
    for process in processes.values():
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    # signal 0 sends nothing: stop() only waits, and kills a process that hangs
    outputs = {name: stop(process, sig=0, timeout=sum(STOP_GRACE_S))
               for name, process in processes.items()}
    for name, (code, output) in outputs.items():
        assert code == 0, f"{name} exited with {code}:\n{output}"
        assert "Traceback" not in output, output

