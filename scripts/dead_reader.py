"""A reader killed with -9: how long until DDS gives it up, and how long the simulator is held.

vdp_sim at real_time_factor 0 with one reliable keep-all reader of its samples (pidoc, whose
window never fills); once 20000 samples are out, pidoc is killed with SIGKILL. Printed: when
the graph stopped listing pidoc's subscription (the participant's lease ran out), and the
spans in which the simulator published nothing (its writer waiting for the dead reader).

    .venv/bin/python scripts/dead_reader.py
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from pidoc_ros.cli.processes import (
    chosen_domain,
    graph_environment,
    node_child,
    start,
    status_values,
    stop_all,
)
from pidoc_ros.ros import graph, tables
from pidoc_ros.ros.flow import load_profiles

PLANT = f"{tables.SIM_NODE}: plant"
KILL_AFTER = 20000                 # samples published before the reader is killed
WATCH_S = 30.0                     # how long after the kill the simulator is watched
WAIT_S = 120.0


def measure(logs: Path) -> int:
    domain = chosen_domain(1)
    env = graph_environment(domain)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    reader = node_child(tables.PIDOC_NODE, logs, window=10**6, hop=10**6)
    sim = node_child(tables.SIM_NODE, logs, real_time_factor=0.0, wait_for_subscribers=1)
    for child in (reader, sim):
        start(child, env)
    load_profiles()
    rclpy.init()
    node = Node("dead_reader_measure")
    published: list[tuple[float, int]] = []
    lock = threading.Lock()

    def on_status(msg: DiagnosticArray) -> None:
        with lock:
            published.extend((time.monotonic(), int(status_values(s)["samples_published"]))
                             for s in msg.status if s.name == PLANT)
    node.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, on_status,
                             graph.DIAGNOSTICS_QOS)
    spinner = SingleThreadedExecutor()
    spinner.add_node(node)
    spinning = threading.Thread(target=spinner.spin, daemon=True)
    spinning.start()
    try:
        began = time.monotonic()
        while not published or published[-1][1] < KILL_AFTER:
            if time.monotonic() - began > WAIT_S:
                sys.exit("dead_reader: the simulator did not publish")
            time.sleep(0.05)
        killed = time.monotonic()
        os.killpg(reader.process.pid, signal.SIGKILL)
        given_up = None
        while time.monotonic() - killed < WATCH_S:
            if given_up is None and node.count_subscribers(graph.CHARGE) == 0:
                given_up = time.monotonic() - killed
            time.sleep(0.05)
        with lock:
            after = [(t - killed, n) for t, n in published if t >= killed - 1.0]
    finally:
        stop_all([sim, reader])
        spinner.shutdown()
        spinning.join()
        node.destroy_node()
        rclpy.try_shutdown()
    held, since = [], None
    for (t0, n0), (t1, n1) in zip(after, after[1:]):
        if n1 == n0 and since is None:
            since = t0
        elif n1 > n0 and since is not None:
            held.append(f"{since:.1f}-{t1:.1f} s")
            since = None
    if since is not None:
        held.append(f"{since:.1f} s on, still at the end")
    print(f"pidoc killed with -9 after {KILL_AFTER} samples: given up by the graph "
          + (f"{given_up:.1f} s after the kill" if given_up is not None else
             f"not within {WATCH_S:g} s")
          + f"; the simulator held {', '.join(held) if held else 'never'} after it")
    return 0 if given_up is not None else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=Path, default=Path("out/dead_reader"),
                        help="the nodes' logs go here (default: out/dead_reader)")
    return measure(parser.parse_args().logs)


if __name__ == "__main__":
    sys.exit(main())
