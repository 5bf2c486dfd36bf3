"""The demo end to end, on a small configuration, as a user runs it."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parent.parent


# 0: as fast as the readers take the samples; both windows are trained and published close
# together, and the monitor must still measure each
@pytest.mark.parametrize("real_time_factor", ["20", "0"])
def test_demo_runs_the_three_nodes_and_reports(tmp_path, real_time_factor):
    domain = str(int(os.environ["ROS_DOMAIN_ID"]) + 1)
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "demo.py"), "--windows", "2", "--layers", "1",
         "--neurons", "8", "--window", "500", "--hop", "500", "--max-iter", "60",
         "--real-time-factor", real_time_factor, "--output-dir", str(tmp_path),
         "--domain-id", domain, "--timeout", "90"],
        capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "| window | start (s) |" in done.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] == "done"
    assert summary["exit_codes"] == {"pidoc_record": 0, "pidoc_monitor": 0, "pidoc": 0,
                                     "vdp_sim": 0}
    assert [window["window"] for window in summary["windows"]] == [0, 1]   # pidoc's numbers
    assert summary["samples_published"] == summary["pidoc_status"]["samples_accepted"] == \
        summary["monitor_status"]["samples_received"] == 1000
    for number, window in enumerate(summary["windows"]):
        assert 0 < window["iterations"] <= 60                   # trained, within the cap
        # the monitor's measurement of the window, as its report has it (statuses: 6 digits)
        report = json.loads((tmp_path / f"window_{number:04d}.json").read_text())
        assert report["window"] == number and report["control"]["rmse_x"] > 0
        assert window["control_rmse_x"] == pytest.approx(report["control"]["rmse_x"], rel=1e-5)
    assert (tmp_path / "window_0000.png").exists() and (tmp_path / "window_0001.json").exists()
    # both reports drawn before the monitor was stopped (its last status counts them)
    assert (summary["monitor_status"]["reports_written"],
            summary["monitor_status"]["reports_unwritten"]) == (2, 0)
    with Reader(tmp_path / "bag") as bag:      # the run, recorded: every sample published
        counts = {c.topic: c.msgcount for c in bag.connections}
        assert sum(1 for _ in bag.messages([c for c in bag.connections
                                            if c.topic == "/vdp/charge"])) == 1000
    assert counts["/vdp/charge"] == summary["samples_published"]
    assert counts["/pidoc/control"] == counts["/pidoc/desired"] == 2
    for name in ("vdp_sim", "pidoc", "pidoc_monitor", "pidoc_record"):
        log = (tmp_path / "logs" / f"{name}.log").read_text()
        assert "Traceback" not in log
