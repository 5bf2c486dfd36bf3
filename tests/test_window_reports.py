"""One window's report: its names, its grades at the thresholds, and the plant's figures on
its samples and on its truth (NaN where none came)."""
import math

import numpy as np
import pytest

from pidoc_ros.nodes.monitor.pairing import Pair
from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory
from pidoc_ros.nodes.monitor.window_reports import TRUE_FIGURES, WindowReports, grade
from pidoc_ros.online.samples import Sample
from pidoc_ros.online.trajectories import Trajectory

DT = 0.01
AMPLITUDE = 2.0
WARN, ERROR = 0.1, 0.5


def pair(window=None, points=700) -> Pair:
    t = np.arange(points) * DT
    desired = Trajectory(t, AMPLITUDE * np.stack([np.sin(t), np.cos(t), -np.sin(t)]))
    return Pair(0.0, window, desired, desired)


def stream(points=700, offset=0.0) -> PlantHistory:
    history = PlantHistory(kept=10_000)
    for k in range(points):
        t = k * DT
        history.add_sample(Sample(t, AMPLITUDE * math.sin(t) + offset, AMPLITUDE * math.cos(t),
                                  0.1))
    return history


def report(reports: WindowReports, plant: PlantHistory, truth: PlantHistory, window=None):
    return reports.report(pair(window), plant, truth, ReferenceHistory(100), WARN, ERROR)


def test_windows_are_named_by_pidocs_number_else_by_the_count():
    reports = WindowReports()
    assert reports.names(None) == (0, "window 0", "window_0000")
    assert reports.names(7) == (7, "window 7", "window_0007")


def test_a_repeated_window_number_is_named_apart_by_the_report_number():
    reports = WindowReports()
    first = report(reports, stream(), PlantHistory(kept=10))
    second = report(reports, stream(), PlantHistory(kept=10), window=None)
    again = [report(reports, stream(), PlantHistory(kept=10), window=3) for _ in range(2)]
    assert (first.name, first.stem, second.stem) == ("window 0", "window_0000", "window_0001")
    assert [(r.name, r.stem) for r in again] == [
        ("window 3", "window_0003"), ("window 3 (report 3)", "window_0003_report_0003")]
    assert reports.reports == 4 and again[1].document["report"] == 3


@pytest.mark.parametrize("ratio, level", [
    (WARN, "OK"), (np.nextafter(WARN, 1.0), "WARN"), (ERROR, "WARN"),
    (np.nextafter(ERROR, 1.0), "ERROR")])
def test_the_grade_at_the_thresholds(ratio, level):
    assert grade({"rmse_x": ratio * AMPLITUDE}, AMPLITUDE, WARN, ERROR) == (
        level, f"rmse_x = {ratio:.3g} Lam")


def test_with_no_truth_the_true_figures_are_nan_and_with_one_they_are_its_own():
    without = report(WindowReports(), stream(offset=0.5), PlantHistory(kept=10))
    plant = without.document["plant"]
    assert plant["rmse_x"] == pytest.approx(0.5)
    assert all(math.isnan(plant[f"true_{figure}"]) for figure in TRUE_FIGURES)
    with_truth = report(WindowReports(), stream(offset=0.5), stream())
    assert with_truth.document["plant"]["true_rmse_x"] == pytest.approx(0.0, abs=1e-12)
    assert with_truth.document["plant"]["true_plant_rmse_x"] == pytest.approx(0.0, abs=1e-12)


def test_control_and_plant_are_graded_apart_and_logged_in_one_line():
    done = report(WindowReports(), stream(offset=0.5), PlantHistory(kept=10), window=2)
    (control_level, _, control), (plant_level, message, plant) = done.statuses
    assert (control_level, plant_level, message) == ("OK", "WARN", "rmse_x = 0.25 Lam")
    assert control["points"] == 700 and plant["points"] == 700 and plant["window"] == 2
    assert control["rmse_x"] == 0.0 and control["amplitude_desired"] == pytest.approx(2.0)
    assert done.summary.startswith("window 2 [t 0.00-6.99 s]: control rmse_x 0, radius 2, ")
    assert done.summary.endswith("; plant rmse_x 0.5 (true nan)")


def test_a_window_with_fewer_than_two_plant_samples_reports_the_control_alone():
    done = report(WindowReports(), stream(points=1), PlantHistory(kept=10))
    assert len(done.statuses) == 1 and done.document["plant"] is None
    assert "plant" not in done.summary
    t, control, plant, amplitude = done.arrays
    assert plant.shape == (3, 1) and t.size == 700 and amplitude == pytest.approx(2.0)
