"""Learning the plant end to end on small configurations, as a user runs it: `pidoc-demo
--adaptive` (the controller takes each window's identified mu) and a drift row of
`pidoc-compare` (the plant's mu set mid-episode through the simulator's parameter service)."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from pidoc_ros.cli import compare
from pidoc_ros.cli.identify import adaptive_loop
from pidoc_ros.core.files import from_json
from pidoc_ros.core.metrics import plant_tracking
from pidoc_ros.nodes.sim.lockstep import drift_from

pytestmark = pytest.mark.graph

SMALL_IDENTIFY = ["--layers", "2", "--neurons", "16", "--max-iter", "400"]
PLANT_MU = 1.5


def _run(command: list[str]) -> subprocess.CompletedProcess:
    # the run's block of domains (conftest): this file uses its last one
    domain = str(int(os.environ["ROS_DOMAIN_ID"]) + 7)
    done = subprocess.run([sys.executable, "-m", *command, "--domain-id", domain],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return done


def window_rmse(loop, window: int) -> list[float]:
    """The plant's RMSE against 2 sin t over each window (t >= 2 pi), as the commands give it."""
    return [plant_tracking(loop.t[k:k + window], loop.x[k:k + window],
                           loop.effort[k:k + window], 2.0)["plant_rmse_x"]
            for k in range(0, loop.t.size, window)]


def test_the_adaptive_demo_takes_each_windows_estimate(tmp_path):
    """Fed by output error, the graph's loop is the in-process one to the last bit: the same
    estimates, taken at the same samples, and the same figures per window."""
    window = 400
    done = _run(["pidoc_ros.cli.demo", "--adaptive", "--mu", str(PLANT_MU), "--window",
                 str(window), "--windows", "3", "--mu-source", "output_error",
                 *SMALL_IDENTIFY, "--output-dir", str(tmp_path)])
    assert "| window | t (s) | network's mu_hat |" in done.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["outcome"] == "done" and set(summary["exit_codes"].values()) == {0}
    windows = summary["windows"]
    assert [w["window"] for w in windows] == [0, 1, 2]
    loop, taken = adaptive_loop(PLANT_MU, 3 * window, None, "output_error", window)
    assert all("mu" in m for m in taken), taken
    assert [w["model"]["mu_output_error"] for w in windows] == [m["mu"] for m in taken]
    # mu_model until the first estimate, then the estimate of the window before, as the
    # controller's status said (to 6 digits) when it took it
    assert [w["mu_model_in_force"] for w in windows] == pytest.approx(
        [1.0, taken[0]["mu"], taken[1]["mu"]], abs=5e-6)
    # window 0 lies before 2 pi, which is not measured (None in the summary)
    np.testing.assert_equal([math.nan if w["plant_rmse_x"] is None else w["plant_rmse_x"]
                             for w in windows], window_rmse(loop, window))
    assert all(math.isfinite(w["model"]["mu_pinn"]) for w in windows)   # it ran beside it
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
    # and the loop is the in-process one to the last bit: the same estimates, the same
    # figures per window
    spec = compare.loop_spec(compare.ROWS["drift_least_squares"],
                             compare.build_parser().parse_args(["--samples", str(samples)]))
    loop, taken = adaptive_loop(spec.sim["mu"], spec.samples, drift_from(*spec.drift, dt),
                                "least_squares", samples // 3)
    models = {int(k): v for k, v in run["models"].items()}
    assert [models[k]["mu_least_squares"] for k in range(6)] == [m["mu"] for m in taken]
    windows = {w["window"]: w for w in run["windows"]}
    assert [windows[k]["plant_mu"] for k in range(6)] == [1.0] * 3 + [PLANT_MU] * 3
    np.testing.assert_equal([windows[k]["plant_rmse_x"] for k in range(6)],
                            window_rmse(loop, samples // 3))
    table = (tmp_path / "table.md").read_text()
    assert "mu_source = least_squares (mu set after t = " in table
