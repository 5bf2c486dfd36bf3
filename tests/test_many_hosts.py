"""The demo's graph on three hosts made of network namespaces (`pidoc-hosts`), with the
simulator host's link cut for 5 s: the figures of the same graph on the loopback, no sample
across the cut link, every sample after it, no namespace left behind."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pidoc_ros.lifecycle import ExitCode

pytestmark = pytest.mark.graph

SAMPLES = 3000                      # 10 s at the demo's real_time_factor 3, the cut within
SMALL = ["--windows", "2", "--window", str(SAMPLES // 2), "--hop", str(SAMPLES // 2),
         "--layers", "2", "--neurons", "16", "--max-iter", "200"]
WALL_CLOCK = ("train_time_s", "latency_s")      # the only figures that differ run to run
# The cut is shorter than the participants' lease (20 s), so the match outlives it and the
# writer's next heartbeat (every 3 s) resends what is missing (measured: 0.7-2 s); the bound
# leaves room for a slow machine, so that it fails on discovery, not on a timing race.
RECOVERY_BOUND_S = 10.0


def _run(module: str, out: Path, domain_offset: int) -> subprocess.CompletedProcess:
    domain = str(int(os.environ["ROS_DOMAIN_ID"]) + domain_offset)
    return subprocess.run([sys.executable, "-m", module, *SMALL, "--output-dir", str(out),
                           "--domain-id", domain], capture_output=True, text=True, timeout=180)


def _figures(out: Path) -> list[dict]:
    rows = json.loads((out / "summary.json").read_text())["windows"]
    return [{key: value for key, value in row.items() if key not in WALL_CLOCK}
            for row in rows]


def test_three_hosts_give_the_loopback_figures_and_survive_a_cut_link(tmp_path):
    hosts = _run("pidoc_ros.cli.hosts", tmp_path / "hosts", 5)
    if hosts.returncode == ExitCode.NO_NAMESPACES:
        pytest.skip(hosts.stderr.strip())
    assert hosts.returncode == 0, hosts.stdout + hosts.stderr
    network = json.loads((tmp_path / "hosts" / "network.json").read_text())
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    left = {line.split()[0] for line in listed.splitlines() if line.strip()}
    made = {network["switch"], *(host["namespace"] for host in network["hosts"].values())}
    assert not made & left

    # a cut longer than the package profile's 2 s lease: the hosts' nodes had Fast DDS's 20 s
    assert "<sec>20</sec>" in (tmp_path / "hosts" / "fastdds.xml").read_text()
    cut = network["cut"]
    assert cut["state"] == "restored"
    assert cut["accepted_at_down"] < SAMPLES // 2           # cut within the first window
    # pidoc kept reporting from its own host, and took no sample while the link was down:
    # nothing joins the hosts past their links (no shared memory, no loopback)
    assert cut["statuses_during"] >= 2 and cut["accepted_during"] == 0
    assert cut["recovery_s"] <= RECOVERY_BOUND_S
    summary = json.loads((tmp_path / "hosts" / "summary.json").read_text())
    assert summary["exit_codes"] == {"pidoc_monitor": 0, "pidoc": 0, "vdp_sim": 0}
    # every sample published, during the cut too, reached pidoc and the monitor
    assert summary["samples_published"] == summary["pidoc_status"]["samples_accepted"] == SAMPLES
    assert summary["pidoc_status"]["samples_dropped"] == 0
    assert summary["monitor_status"]["samples_received"] == SAMPLES
    for log in (tmp_path / "hosts" / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log

    loopback = _run("pidoc_ros.cli.demo", tmp_path / "loopback", 6)
    assert loopback.returncode == 0, loopback.stdout + loopback.stderr
    figures = _figures(tmp_path / "hosts")
    assert len(figures) == 2 and figures == _figures(tmp_path / "loopback")


# `ip` as it fails for want of permission (not root; no CAP_SYS_ADMIN) and otherwise
@pytest.mark.parametrize("failing, says, code", [
    ("netns add", "mount --make-shared /run/netns failed: Operation not permitted",
     ExitCode.NO_NAMESPACES),
    ("netns add", 'Cannot create namespace file "/run/netns/x": Permission denied',
     ExitCode.NO_NAMESPACES),
    ("type veth", "Error: Unknown device type.", ExitCode.FAILED),
])
def test_only_a_missing_permission_counts_as_namespaces_that_cannot_be_made(
        tmp_path, failing, says, code):
    """The test above skips on ExitCode.NO_NAMESPACES: any other failure must fail it."""
    fake = tmp_path / "bin" / "ip"
    fake.parent.mkdir()
    fake.write_text(f'#!/bin/sh\ncase " $* " in *" {failing} "*) echo \'{says}\' >&2; '
                    "exit 2;; esac\n")
    fake.chmod(0o755)
    done = subprocess.run(
        [sys.executable, "-m", "pidoc_ros.cli.hosts", "--output-dir", str(tmp_path / "out"),
         "--domain-id", str(int(os.environ["ROS_DOMAIN_ID"]) + 5)],
        env={**os.environ, "PATH": f"{fake.parent}{os.pathsep}{os.environ['PATH']}"},
        capture_output=True, text=True, timeout=60)
    assert done.returncode == code, done.stdout + done.stderr
    assert says in done.stderr
