"""`pidoc-hosts`: the demo's three nodes on three hosts of a network made of namespaces.

A rehearsal of several machines on one: a switch namespace holds a bridge, and each host
namespace has its loopback and one veth link to that bridge (10.77.0.0/24; no route out,
nothing in the root namespace). vdp_sim, pidoc and pidoc_monitor run one per host with the
demo's parameters, and this command follows /diagnostics from a fourth host, the operator,
as `pidoc-demo` does. Discovery and data take the links only: SUBNET discovery, and UDP as
the only transport (the namespaces share /dev/shm, where Fast DDS's shared-memory transport
would join the hosts past the links). With `--cut-s S` (default 5) the simulator host's link
goes down for S seconds once pidoc has half of the first window, then up again: pidoc must
accept no sample during the cut, and every sample published by the end. Needs root; the
namespaces go whatever happens (a run killed outright leaves them to the next run).
"""
from __future__ import annotations

import argparse
import ctypes
import errno
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

from pidoc_ros.core.files import to_json
from pidoc_ros.core.text import cell
from pidoc_ros.lifecycle import ExitCode, OneLineParser
from pidoc_ros.ros import tables

from .flags import add_setting_flags
from .graph_runner import (
    PIDOC_FLAGS,
    SIM_FLAGS,
    Follower,
    Observed,
    add_run_flags,
    begin,
    children,
    follow,
    print_failed_logs,
    print_summary,
    summary_rows,
    write_summary,
)
from .processes import Child, graph_environment, start, stop_all
from .progress import TrainingProgress
from .refusals import HOSTS_RUN, SUMMARY

OPERATOR = "operator"               # the host this command follows the graph from
HOSTS = (tables.SIM_NODE, tables.PIDOC_NODE, tables.MONITOR_NODE, OPERATOR)
SUBNET = "10.77.0"                  # host k (from 1) is 10.77.0.k/24
PREFIX = "pidoc-hosts-"             # namespaces: pidoc-hosts-PID-HOST
NETNS_DIR = Path("/var/run/netns")  # where `ip netns` names them
DEVICE, BRIDGE = "eth0", "br0"
CLONE_NEWNET = 0x40000000
# the links only: the namespaces share /dev/shm, which Fast DDS's shared memory would use
OVER_THE_LINKS = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                  "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
# a link may drop for longer than the package profile's 2 s lease: Fast DDS's own 20 s
LINK_LEASE_S = 20
IN_FLIGHT_S = 0.5                   # after the link goes down, what was on its way may land


# how `ip` says it lacks the permission (root, or CAP_SYS_ADMIN in a container)
DENIED = (os.strerror(errno.EPERM), os.strerror(errno.EACCES))


class NetworkError(Exception):
    """An `ip` command failed; one line. `denied`: for want of permission, which this
    machine's user can give (the others are faults)."""

    def __init__(self, message: str, denied: bool = False):
        super().__init__(message)
        self.denied = denied


def ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise NetworkError(f"ip {' '.join(args)}: "
                           f"{done.stderr.strip() or f'exit code {done.returncode}'}",
                           denied=any(reason in done.stderr for reason in DENIED))


@dataclass(frozen=True)
class Host:
    name: str
    namespace: str
    address: str


class Network:
    """Host namespaces joined by veth links to one bridge in a switch namespace. `build`
    removes what it made if it fails; `remove` deletes every namespace it made."""

    def __init__(self, run_id: str):
        self.prefix = f"{PREFIX}{run_id}-"
        self.switch = f"{self.prefix}switch"
        self.hosts = {name: Host(name, f"{self.prefix}{name}", f"{SUBNET}.{number}")
                      for number, name in enumerate(HOSTS, start=1)}
        self._made: list[str] = []

    def build(self) -> None:
        try:
            self._add(self.switch)
            # no IGMP snooping: every port gets the discovery multicast, as on a plain switch
            ip("-n", self.switch, "link", "add", BRIDGE, "type", "bridge", "mcast_snooping", "0")
            ip("-n", self.switch, "link", "set", BRIDGE, "up")
            for host in self.hosts.values():
                self._add(host.namespace)
                ip("-n", host.namespace, "link", "set", "lo", "up")
                # both ends made where they live: nothing passes through the root namespace
                ip("-n", host.namespace, "link", "add", DEVICE, "type", "veth", "peer", "name",
                   host.name, "netns", self.switch)
                ip("-n", host.namespace, "address", "add", f"{host.address}/24", "dev", DEVICE)
                ip("-n", host.namespace, "link", "set", DEVICE, "up")
                ip("-n", self.switch, "link", "set", host.name, "master", BRIDGE, "up")
        except NetworkError:
            self.remove()
            raise

    def _add(self, namespace: str) -> None:
        ip("netns", "add", namespace)
        self._made.append(namespace)

    def remove(self) -> list[str]:
        """Delete the namespaces made (the links go with them); what could not be."""
        failed = []
        while self._made:
            try:
                ip("netns", "delete", self._made.pop())
            except NetworkError as error:
                failed.append(str(error))
        return failed

    def command(self, host: str, command: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.hosts[host].namespace, *command]

    def set_link(self, host: str, up: bool) -> None:
        ip("-n", self.hosts[host].namespace, "link", "set", DEVICE, "up" if up else "down")

    def enter(self, host: str) -> None:
        """Move this thread onto the host's network; the threads it starts afterwards follow
        it, those started before stay, so call it before rclpy starts any."""
        libc = ctypes.CDLL(None, use_errno=True)
        with open(NETNS_DIR / self.hosts[host].namespace) as handle:
            if libc.setns(handle.fileno(), CLONE_NEWNET) != 0:
                raise NetworkError(f"setns {host}: {os.strerror(ctypes.get_errno())}")


def remove_stale() -> None:
    """Delete the namespaces of runs whose process is gone (killed before it could)."""
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    for line in listed.splitlines():
        match = re.match(rf"({re.escape(PREFIX)}(\d+)-\S+)", line)
        if match and not Path(f"/proc/{match.group(2)}").exists():
            subprocess.run(["ip", "netns", "delete", match.group(1)], capture_output=True)


class LinkFollower(Follower):
    """The demo's Follower, with pidoc's accepted count as each of its statuses arrived (on
    this process's monotonic clock): what the cut is judged by."""

    def __init__(self, progress: TrainingProgress):
        super().__init__(progress)
        self.accepted: list[tuple[float, float]] = []

    def on_diagnostics(self, msg) -> None:
        latest = self.seen.pidoc
        super().on_diagnostics(msg)
        if self.seen.pidoc is not latest:           # the Follower took a new pidoc status
            self.accepted.append((time.monotonic(), self.seen.pidoc["samples_accepted"]))


@dataclass
class Cut:
    """A host's link down for `seconds` once pidoc has accepted `after` samples, then up;
    the times on this process's monotonic clock."""
    network: Network
    host: str
    seconds: float
    after: int
    down_at: float | None = None
    up_at: float | None = None
    accepted_at_down: float | None = None

    def advance(self, accepted: list[tuple[float, float]]) -> None:
        now = time.monotonic()
        if self.down_at is None and accepted and accepted[-1][1] >= self.after:
            self.network.set_link(self.host, up=False)
            self.down_at, self.accepted_at_down = now, accepted[-1][1]
            print(f"  link of {self.host} down (pidoc has {accepted[-1][1]:.0f} samples)",
                  flush=True)
        elif self.down_at is not None and self.up_at is None and \
                now - self.down_at >= self.seconds:
            self.network.set_link(self.host, up=True)
            self.up_at = now
            print(f"  link of {self.host} up after {now - self.down_at:.1f} s", flush=True)

    def judged(self, accepted: list[tuple[float, float]]) -> dict:
        """What pidoc's statuses say of it: the samples it accepted while the link was down
        (none, unless something joins the hosts past the links), and how long after the link
        came up it had new ones (to within its status period, 1 s)."""
        state = "not cut" if self.down_at is None else "down" if self.up_at is None \
            else "restored"
        if state != "restored":
            return {"state": state}
        during = [count for at, count in accepted
                  if self.down_at + IN_FLIGHT_S <= at <= self.up_at]
        held = during[-1] if during else self.accepted_at_down
        again = next(((at, count) for at, count in accepted
                      if at > self.up_at and count > held), None)
        return {"state": state, "host": self.host, "down_s": self.up_at - self.down_at,
                "accepted_at_down": self.accepted_at_down, "statuses_during": len(during),
                "accepted_during": during[-1] - during[0] if during else None,
                "recovery_s": again[0] - self.up_at if again else None,
                "delivered_at_recovery": again[1] - held if again else None,
                "timeline": [(round(at - self.down_at, 3), count) for at, count in accepted]}


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="pidoc-hosts", description=__doc__.splitlines()[0])
    run = parser.add_argument_group("the run")
    add_run_flags(run, 120.0, "figures, reports, summary.json, network.json and node logs",
                  "out/hosts")
    run.add_argument("--cut-s", type=float, default=5.0,
                     help="cut the simulator host's link for this long once pidoc has half "
                     "of the first window; 0 = no cut (default: 5)")
    add_setting_flags(parser.add_argument_group(tables.SIM_NODE), SIM_FLAGS)
    add_setting_flags(parser.add_argument_group(tables.PIDOC_NODE), PIDOC_FLAGS)
    return parser


def lost_in_transit(seen: Observed) -> float | None:
    """Samples the simulator published that pidoc neither accepted nor dropped; None until
    the simulator's final count has come (it finished stepping)."""
    sim, pidoc = seen.sim, seen.pidoc
    if sim.get("state") != "finished" or "samples_accepted" not in pidoc:
        return None
    return sim["samples_published"] - pidoc["samples_accepted"] - pidoc["samples_dropped"]


def problems(outcome: str, seen: Observed, kids: list[Child], cut: dict | None) -> list[str]:
    """Everything that is not as it should be; none when all is well."""
    found = [] if outcome == "done" else [f"the run ended: {outcome}"]
    found += [f"{c.name} exited with code {c.exit_code}" for c in kids if c.exit_code != 0]
    found += [f"a traceback in {c.log_path}" for c in kids
              if "Traceback" in c.log_path.read_text()]
    lost = lost_in_transit(seen)
    if lost is None:
        found.append(f"no final count from {tables.SIM_NODE}")
    elif lost or seen.pidoc["samples_dropped"]:
        found.append(f"{lost:.0f} samples lost on the way to pidoc, "
                     f"{seen.pidoc['samples_dropped']:.0f} dropped by it")
    if cut is None:
        return found
    if cut["state"] != "restored":
        found.append("the link was never cut (pidoc never had half of the first window)"
                     if cut["state"] == "not cut" else "the run ended with the link down")
    elif cut["statuses_during"] < 2:
        found.append(f"{cut['statuses_during']} pidoc status(es) during the cut: too few to "
                     "tell whether samples crossed")
    elif cut["accepted_during"] > 0:
        found.append(f"{cut['accepted_during']:.0f} samples reached pidoc while the link was "
                     "down: the hosts are joined past their links")
    if cut["state"] == "restored" and cut["recovery_s"] is None:
        found.append("no sample reached pidoc after the link came up")
    return found


def print_network(network: Network, cut: dict | None, seen: Observed) -> None:
    print("hosts: " + ", ".join(f"{h.name} {h.address}" for h in network.hosts.values())
          + f" (namespaces {network.prefix}*, one bridge, UDP only)")
    if cut is not None and cut["state"] == "restored":
        print(f"cut: {cut['host']}'s link down for {cut['down_s']:.1f} s from pidoc's sample "
              f"{cut['accepted_at_down']:.0f}; pidoc accepted "
              f"{cell(cut['accepted_during'], '.0f')} sample(s) over its "
              f"{cut['statuses_during']} statuses during the cut; samples again "
              f"{cell(cut['recovery_s'], '.1f')} s after the link came up (to within pidoc's "
              f"status period, 1 s), {cell(cut['delivered_at_recovery'], '.0f')} at once")
    print(f"across the links: {cell(lost_in_transit(seen), '.0f')} samples lost (published - "
          f"accepted - dropped by pidoc), {cell(seen.monitor.get('samples_missing'), '.0f')} "
          "missing at pidoc_monitor")


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.cut_s < 0:
        parser.error(f"--cut-s must be >= 0 (got {args.cut_s})")
    out, domain, stopping = begin(parser, args, SIM_FLAGS + PIDOC_FLAGS, HOSTS_RUN)
    if shutil.which("ip") is None:
        print("pidoc-hosts: cannot make network namespaces: no `ip` (iproute2)",
              file=sys.stderr)
        return ExitCode.NO_NAMESPACES
    remove_stale()
    network = Network(str(os.getpid()))
    try:
        network.build()
    except NetworkError as error:
        why = " (root needed)" if error.denied else ""
        print(f"pidoc-hosts: cannot make network namespaces{why}: {error}", file=sys.stderr)
        return ExitCode.NO_NAMESPACES if error.denied else ExitCode.FAILED
    try:
        return run(args, out, domain, network, stopping)
    except NetworkError as error:
        print(f"pidoc-hosts: {error}", file=sys.stderr)
        return ExitCode.FAILED
    finally:
        for failure in network.remove():
            print(f"pidoc-hosts: {failure}", file=sys.stderr)


def run(args: argparse.Namespace, out: Path, domain: int, network: Network,
        stopping: threading.Event) -> int:
    """The demo's graph, one node per host, followed from the operator host."""
    from pidoc_ros.ros.flow import PROFILES_VARIABLE, profiles_with_lease  # imports rclpy

    over_the_links = {**OVER_THE_LINKS, PROFILES_VARIABLE: str(profiles_with_lease(
        out / "fastdds.xml", LINK_LEASE_S))}
    env = {**graph_environment(domain), **over_the_links}
    os.environ.update(over_the_links)               # for this process's own participant
    kids = [replace(child, command=network.command(child.name, child.command))
            for child in children(args, out)]
    follower = LinkFollower(TrainingProgress(args.window))
    cut = Cut(network, tables.SIM_NODE, args.cut_s, args.window // 2) if args.cut_s else None
    each_turn = (lambda: cut.advance(follower.accepted)) if cut else (lambda: None)
    print(f"pidoc-hosts: domain {domain}, {args.windows} window(s) of {args.window} samples, "
          f"real_time_factor {args.real_time_factor}, "
          + (f"{args.cut_s:g} s cut of {tables.SIM_NODE}'s link" if cut else "no cut")
          + f"; logs in {out / 'logs'}", flush=True)
    started = time.monotonic()
    try:
        for child in kids:
            start(child, env)
        network.enter(OPERATOR)
        seen, outcome = follow(args, kids, domain, stopping.is_set, follower,
                               each_turn)
    finally:
        stop_all(kids)
    judged = cut.judged(follower.accepted) if cut else None
    rows = summary_rows(seen)
    print_summary(rows, seen, kids)
    print_network(network, judged, seen)
    codes = {c.name: c.exit_code for c in kids}
    print(f"exit codes: {codes}; {outcome} after {time.monotonic() - started:.1f} s")
    found = problems(outcome, seen, kids, judged)
    write_summary(out / SUMMARY, HOSTS_RUN, outcome, rows, seen, kids)
    (out / "network.json").write_text(to_json({
        "hosts": {h.name: {"namespace": h.namespace, "address": h.address}
                  for h in network.hosts.values()},
        "switch": network.switch, "cut": judged, "problems": found}))
    print(f"figures and reports: {out}")
    for problem in found:
        print(f"pidoc-hosts: {problem}", file=sys.stderr)
    if outcome != "done":
        print_failed_logs(kids, outcome)
    if stopping.is_set():
        return ExitCode.INTERRUPTED
    return ExitCode.FAILED if found else ExitCode.OK


if __name__ == "__main__":
    sys.exit(main())
