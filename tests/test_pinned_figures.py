"""The deterministic figures docs/closed_loop.md gives for `pidoc-compare`, pinned to the
digits it prints: the lock-step loop in one process (`lockstep`) is the graph's, sample for
sample (`test_the_in_process_loop_is_the_graphs`), so each row takes a second here instead of
a graph's minute. Tolerances are 1% of the figure, relative."""
import numpy as np
import pytest

from pidoc_ros.cli import compare
from pidoc_ros.core.metrics import plant_tracking
from pidoc_ros.nodes.sim.lockstep import drift_from, lockstep

AMPLITUDE = 2.0


def percent_of_lam(loop, x=None, span=slice(None)) -> float:
    x = loop.x if x is None else x
    return 100 * plant_tracking(loop.t[span], x[span], loop.effort[span],
                                AMPLITUDE)["plant_rmse_x"] / AMPLITUDE


def row_loop(name: str, mu_model=None):
    """The row's settings as `pidoc-compare` runs it at its defaults, and its lock-step loop
    (`mu_model` in place of the row's fixed one where given)."""
    spec = compare.loop_spec(compare.ROWS[name], compare.build_parser().parse_args([]))
    sim, controller = spec.sim, spec.controller
    assert (sim["x0"], sim["v0"], sim["lockstep"]) == (1.0, 0.0, True)    # lockstep's
    drift = None if spec.drift is None else drift_from(*spec.drift, sim["dt"])
    loop = lockstep(sim["mu"], spec.samples, noise=sim["noise"],
                    noise_current=sim.get("noise_current", 0.0), law=controller["law"],
                    amplitude=controller["amplitude"], dt=sim["dt"], drift=drift,
                    mu_model=mu_model or (lambda k, loop: controller["mu_model"]))
    return spec, loop


# docs/closed_loop.md's control table, row by row: RMSE vs Lam sin t / Lam (%), on the true
# state (%), max abs e, effort RMS and max. Its RMSE vs the row's own reference is the first
# again (these rows follow Lam sin t), in Lam; its counts are the graph's.
CONTROL_TABLE = {
    "uncontrolled": (71.1, 71.1, 3.12, 0, 0),
    "feedforward": (126, 126, 3.6, 1.41, 2),
    "pd": (1.94, 1.94, 0.0602, 1.59, 5),
    "ff_pd": (0.029, 0.029, 0.000908, 1.54, 7),
    "feedback_linearization": (0.0313, 0.0313, 0.000896, 1.51, 4.54),
    "mismatch": (1.01, 1.01, 0.03, 2.19, 4.54),
    "mu5_desired": (0.155, 0.155, 0.00452, 7.07, 10.2),
    "noise": (0.712, 0.103, 0.0612, 1.56, 4.85),
    "noise_5": (3.55, 0.474, 0.304, 2.41, 10.5),
}


def test_every_deterministic_row_of_the_control_table_is_pinned():
    """The others: a network's (its seed and training), or a free-running loop's (CPU load)."""
    assert set(CONTROL_TABLE) == {name for name, row in compare.ROWS.items()
                                  if row.table == "control" and row.pidoc is None
                                  and not row.alone}


@pytest.mark.parametrize("row", CONTROL_TABLE)
def test_control_rows(row):
    spec, loop = row_loop(row)
    assert spec.controller["reference"] == "desired"
    figures = plant_tracking(loop.t, loop.x, loop.effort, AMPLITUDE)
    assert [percent_of_lam(loop), percent_of_lam(loop, loop.x_true),
            figures["plant_max_abs_error"], figures["effort_rms"], figures["effort_max"]] == \
        pytest.approx(CONTROL_TABLE[row], rel=0.01)


@pytest.mark.parametrize("row", ["mismatch", "mismatch_parameter", "drift_parameter"])
def test_the_mismatch_rows_keep_mu_model_at_1(row):
    """Their point: the plant's mu is 1.5 (from the step, for the drift), the model's 1."""
    spec, _ = row_loop(row)
    assert spec.controller["mu_model"] == 1.0 and "mu_source" not in spec.controller
    assert (spec.drift[1] if spec.drift else spec.sim["mu"]) == compare.PLANT_MU


@pytest.mark.graph
def test_the_in_process_loop_is_the_graphs(tmp_path):
    """One row on the real graph: its samples and forces equal the loop here, bit for bit."""
    import os
    import subprocess
    import sys

    domain = str(int(os.environ["ROS_DOMAIN_ID"]) + 7)
    done = subprocess.run([sys.executable, "-m", "pidoc_ros.cli.compare", "--rows", "noise",
                           "--samples", "800", "--output-dir", str(tmp_path),
                           "--domain-id", domain], capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr
    graph = np.load(tmp_path / "rows" / "noise" / "episodes.npz")
    loop = lockstep(1.0, 800, noise=0.01, noise_current=0.01)
    for name in ("t", "x", "x_dot", "effort", "x_true"):
        assert graph[f"{name}_0"].tolist() == getattr(loop, name).tolist(), name
