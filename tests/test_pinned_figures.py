"""The deterministic figures the README gives for `pidoc-compare`, pinned to the digits it
prints: the lock-step loop in one process (`lockstep`) is the graph's, sample for sample
(`test_the_in_process_loop_is_the_graphs`), so each row takes a second here instead of a
graph's minute. Tolerances are 1% of the figure, relative."""
import numpy as np
import pytest

from pidoc_ros.cli import compare
from pidoc_ros.core.identification import least_squares_mu
from pidoc_ros.core.metrics import plant_tracking
from sim_node.lockstep import lockstep

AMPLITUDE = 2.0


def percent_of_lam(loop, x=None, span=slice(None)) -> float:
    x = loop.x if x is None else x
    return 100 * plant_tracking(loop.t[span], x[span], loop.effort[span],
                                AMPLITUDE)["plant_rmse_x"] / AMPLITUDE


@pytest.mark.parametrize("row, mu, options, measured, true", [
    ("feedback_linearization", 1.0, {}, 0.03129, 0.03129),
    ("ff_pd", 1.0, {"law": "ff_pd"}, 0.02898, 0.02898),
    ("pd", 1.0, {"law": "pd"}, 1.945, 1.945),
    ("mismatch", 1.5, {}, 1.015, 1.015),
    ("mu5_desired", 5.0, {"mu_model": lambda k, loop: 5.0}, 0.1550, 0.1550),
    ("noise", 1.0, {"noise": 0.01, "noise_current": 0.01}, 0.7119, 0.1029),
    ("noise_5", 1.0, {"noise": 0.05, "noise_current": 0.05}, 3.552, 0.4742),
])
def test_control_rows(row, mu, options, measured, true):
    spec = compare.loop_spec(compare.ROWS[row], compare.build_parser().parse_args([]))
    assert spec.sim["mu"] == mu and spec.controller["mu_model"] == (5.0 if mu == 5.0 else 1.0)
    assert spec.sim["noise"] == options.get("noise", 0.0)
    loop = lockstep(mu, **options)
    assert percent_of_lam(loop) == pytest.approx(measured, rel=0.01)
    assert percent_of_lam(loop, loop.x_true) == pytest.approx(true, rel=0.01)


@pytest.mark.parametrize("identify_from, noise, median, low, high", [
    ("charge_and_current", 0.0, 0.0143, 0.0143, 0.0143),
    ("charge_and_current", 0.01, 0.0804, 0.00125, 0.222),
    ("charge_and_current", 0.05, 0.371, 0.0420, 1.05),
    ("charge", 0.0, 0.109, 0.109, 0.109),
    ("charge", 0.01, 0.301, 0.165, 0.505),
    ("charge", 0.05, 9.25, 7.54, 12.6),
])
def test_least_squares_identification_rows(identify_from, noise, median, low, high):
    """The identification table's least squares over its 5 seeds (each its own noise)."""
    errors = []
    for seed in range(5):
        loop = lockstep(1.5, noise=noise, noise_current=noise, seed=seed)
        estimate = least_squares_mu(loop.t, loop.x, loop.x_dot, loop.effort, identify_from)
        errors.append(100 * abs(estimate.mu - 1.5) / 1.5)
    assert [np.median(errors), min(errors), max(errors)] == pytest.approx(
        [median, low, high], rel=0.01)


def adapting_to_least_squares(window: int, estimates: list[float]):
    """mu_source = least_squares: each window's estimate answers from the window's last
    sample on (the controller holds that answer until the model comes)."""
    def mu_model(k, loop):
        if (k + 1) % window == 0:
            span = slice(k + 1 - window, k + 1)
            estimates.append(least_squares_mu(loop.t[span], loop.x[span], loop.x_dot[span],
                                              loop.effort[span]).mu)
        return estimates[-1] if estimates else 1.0
    return mu_model


def by_window(loop, window: int) -> list[float]:
    return [percent_of_lam(loop, span=slice(k * window, (k + 1) * window))
            for k in range(loop.t.size // window)]


def test_the_mismatch_row_with_least_squares_adapts_window_by_window():
    estimates = []
    loop = lockstep(1.5, mu_model=adapting_to_least_squares(1000, estimates))
    assert estimates == pytest.approx([1.49973, 1.49982, 1.49982], abs=5e-6)
    assert by_window(loop, 1000) == pytest.approx([1.061, 0.1438, 0.04607], rel=0.01)
    assert percent_of_lam(loop, span=slice(1000, None)) == pytest.approx(0.1068, rel=0.01)


def test_the_drift_row_with_least_squares_recovers_two_windows_after_the_step():
    """mu 1 -> 1.5 from the step after t = 30 s, the sample the loop is held at."""
    estimates = []
    loop = lockstep(1.0, 6000, mu_model=adapting_to_least_squares(1000, estimates),
                    drift=(3000, 1.5))
    assert estimates == pytest.approx([0.99982, 0.99988, 0.99988, 1.4998, 1.4998, 1.4998],
                                      abs=5e-5)
    assert by_window(loop, 1000)[1:] == pytest.approx([0.032, 0.031, 1.00, 0.216, 0.0471],
                                                      rel=0.01)
    assert percent_of_lam(loop, span=slice(1000, None)) == pytest.approx(0.459, rel=0.01)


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
