"""One window's report: how well its control trajectory, and the plant's samples over it,
follow the desired one (docs/graph.md, "The result format"), graded against x_D's amplitude.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pidoc_ros.core.metrics import plant_tracking, trajectory_metrics
from pidoc_ros.nodes.monitor.pairing import Pair
from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory
from pidoc_ros.online.trajectories import desired_amplitude

# the plant's figures also given on vdp/truth, as true_<figure>
TRUE_FIGURES = ("rmse_x", "plant_rmse_x", "plant_max_abs_error", "plant_reference_rmse_x")


@dataclass(frozen=True)
class WindowReport:
    name: str                   # "window 3", for the log and the figure
    stem: str                   # "window_0003", for the files
    statuses: list[tuple]       # (level, message, values): the control's, then the plant's
                                # where it has samples over the window
    summary: str                # the log's line
    document: dict              # the JSON file
    arrays: tuple               # t, control, plant, amplitude: the figure


def grade(metrics: dict, amplitude: float, warn: float, error: float) -> tuple[str, str]:
    """The level and message of rmse_x in units of the amplitude: OK up to `warn`, WARN up to
    `error`, ERROR beyond."""
    ratio = metrics["rmse_x"] / amplitude
    level = "OK" if ratio <= warn else "WARN" if ratio <= error else "ERROR"
    return level, f"rmse_x = {ratio:.3g} Lam"


def plant_figures(t: np.ndarray, plant: np.ndarray, amplitude: float,
                  references: ReferenceHistory) -> dict | None:
    """The plant's figures on its samples (x, x', u) at times t, against the reference
    the controller followed at each; None with fewer than two."""
    if t.size < 2:
        return None
    return {**trajectory_metrics(t, plant[0], plant[1], None, amplitude),
            **plant_tracking(t, plant[0], plant[2], amplitude, references.at(t))}


class WindowReports:
    """The monitor's reports, counted, with names that keep each one's files apart."""

    def __init__(self):
        self.reports = 0
        self._windows: set[int | None] = set()

    def names(self, window: int | None) -> tuple[int, str, str]:
        """The window's number, its name for the log and its files' stem: pidoc's number
        where the trajectories carry it, else the monitor's count. A restarted pidoc numbers
        from 0 again; the report's own number then keeps its files apart."""
        number = self.reports if window is None else window
        name, stem = f"window {number}", f"window_{number:04d}"
        if window is not None and window in self._windows:
            name, stem = f"{name} (report {self.reports})", f"{stem}_report_{self.reports:04d}"
        self._windows.add(window)
        return number, name, stem

    def report(self, pair: Pair, plant: PlantHistory, truth: PlantHistory,
               references: ReferenceHistory, warn: float, error: float) -> WindowReport:
        """The window's report, graded by rmse_warn and rmse_error, beside the plant's figures
        on its truth (true_*; NaN with no truth over the window)."""
        number, name, stem = self.names(pair.window)
        t, control = pair.control.t, pair.control.values
        amplitude = desired_amplitude(pair.desired)
        control_metrics = trajectory_metrics(t, *control, amplitude)
        plant_t, plant_values = plant.over(t[0], t[-1])
        plant_metrics = plant_figures(plant_t, plant_values, amplitude, references)
        if plant_metrics is not None:
            true = plant_figures(*truth.over(t[0], t[-1]), amplitude, references) or {}
            plant_metrics.update({f"true_{figure}": true.get(figure, math.nan)
                                  for figure in TRUE_FIGURES})
        common = {"report": self.reports, "window": number, "window_start_s": pair.start,
                  "window_end_s": float(t[-1]), "points": len(t), "amplitude_desired": amplitude}
        statuses = [(*grade(control_metrics, amplitude, warn, error),
                     {**common, **control_metrics})]
        if plant_metrics is not None:
            statuses.append((*grade(plant_metrics, amplitude, warn, error),
                             {**common, "points": int(plant_t.size), **plant_metrics}))
        self.reports += 1
        document = {"window": number, "report": common["report"], "window_start_s": pair.start,
                    "amplitude": amplitude, "control": control_metrics, "plant": plant_metrics}
        return WindowReport(name, stem, statuses,
                            _summary(name, pair.start, t[-1], control_metrics, plant_metrics),
                            document, (t, control, plant_values, amplitude))


def _summary(name: str, start: float, end: float, control: dict, plant: dict | None) -> str:
    return (f"{name} [t {start:.2f}-{end:.2f} s]: control rmse_x {control['rmse_x']:.4g}, "
            f"radius {control['radius_mean']:.4g}, period {control['period_s']:.4g} s, "
            f"phase lag {control['phase_lag_s']:.3g} s"
            + (f"; plant rmse_x {plant['rmse_x']:.4g} (true {plant['true_rmse_x']:.4g})"
               if plant else ""))
