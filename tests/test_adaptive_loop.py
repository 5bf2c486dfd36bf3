"""Learning the plant end to end on small configurations, as a user runs it: `pidoc-demo
--adaptive` (the controller takes each window's identified mu) and a drift row of
`pidoc-compare` (the plant's mu set mid-episode through the simulator's parameter service)."""
import json
import math
import os
import subprocess
import sys

import pytest

from pidoc_ros.core.files import from_json

SMALL_IDENTIFY = ["--layers", "2", "--neurons", "16", "--max-iter", "400"]
PLANT_MU = 1.5


def _run(command: list[str]) -> subprocess.CompletedProcess:
    # the run's block of domains (conftest): this file uses its last one
    domain = str(int(os.environ["ROS_DOMAIN_ID"]) + 7)
    done = subprocess.run([sys.executable, "-m", *command, "--domain-id", domain],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return done


def test_the_adaptive_demo_takes_each_windows_estimate(tmp_path):
    window = 400
    done = _run(["pidoc_ros.cli.demo", "--adaptive", "--mu", str(PLANT_MU), "--window",
                 str(window), "--windows", "3", *SMALL_IDENTIFY, "--output-dir",
                 str(tmp_path)])
    assert "| window | t (s) | network's mu_hat |" in done.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] == "done" and set(summary["exit_codes"].values()) == {0}
    windows = summary["windows"]
    assert [w["window"] for w in windows] == [0, 1, 2]
    # mu_model until the first estimate, then the estimate of the window before, as the
    # controller's status said (to 6 digits) when it took it
    assert windows[0]["mu_model_in_force"] == 1.0
    for before, after in zip(windows, windows[1:]):
        assert after["mu_model_in_force"] == pytest.approx(before["model"]["mu_pinn"],
                                                           abs=5e-6)
    for w in windows:
        assert abs(w["model"]["mu_least_squares"] - PLANT_MU) / PLANT_MU < 0.01, w
        assert abs(w["model"]["mu_pinn"] - PLANT_MU) / PLANT_MU < 0.05, w
    # window 0 lies before 2 pi, which is not measured; with mu_model = 1 this plant stays
    # 1% of Lam from Lam sin t (pidoc-compare's mismatch row), with the model learnt 0.05%
    assert windows[0]["plant_rmse_x"] is None
    assert windows[2]["plant_rmse_x"] < 0.0015 * 2.0
    for log in (tmp_path / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text()


def test_a_drift_row_identifies_the_new_plant_after_the_step(tmp_path):
    samples = 900                    # the drift row runs twice as many: 6 windows of 300
    # the controller takes least squares' estimate: the network beside it may stay rough
    _run(["pidoc_ros.cli.compare", "--rows", "drift_least_squares", "--seeds", "1",
          "--samples", str(samples), "--identify-max-iter", "30", "--jobs", "1",
          "--output-dir", str(tmp_path)])
    (run,) = from_json((tmp_path / "comparison.json").read_text())["rows"][
        "drift_least_squares"]
    assert run["outcome"] == "done", run
    dt = 30.0 / 2999.0
    # the loop held at the first half's last sample while its window was identified: the
    # step came there, whatever the machine's load
    assert math.isclose(run["drift_applied_at_s"], (samples - 1) * dt, abs_tol=1e-9)
    models = {int(k): v for k, v in run["models"].items()}
    assert sorted(models) == list(range(6))
    for window, model in models.items():
        mu = 1.0 if window < 3 else PLANT_MU
        assert abs(model["mu_least_squares"] - mu) / mu < 0.01, (window, model)
    windows = {w["window"]: w for w in run["windows"]}
    assert [windows[k]["plant_mu"] for k in range(6)] == [1.0] * 3 + [PLANT_MU] * 3
    # the step's window runs on the old model; two windows on, the new one is in force
    assert windows[5]["plant_rmse_x"] < 0.25 * windows[3]["plant_rmse_x"]
    table = (tmp_path / "table.md").read_text()
    assert "mu_source = least_squares (mu set after t = " in table
