"""`pidoc-compare`'s tables and figure, from the runs' results (`compare.run_row`).

A row with a network ran once per seed: its figures are the median over the seeds, with the
min-max beside the headline ones. Two tables: control (every reference and law, per
episode), and learning the plant (per identified window).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pidoc_ros.core.identification import ESTIMATOR_NAMES, ESTIMATORS
from pidoc_ros.core.text import cell, markdown_row, markdown_table

AMPLITUDE = 2.0
DRAWN = ("uncontrolled", "pd", "feedback_linearization", "pidoc_paper", "pidoc_decoupled",
         "mismatch")


def _finite(value) -> bool:
    return value is not None and math.isfinite(value)


def _values(figures: list[dict], key: str) -> np.ndarray:
    return np.array([math.nan if f.get(key) is None else f[key] for f in figures], dtype=float)


def _spread(values: np.ndarray, spec: str, unit: str = "") -> str:
    """The median, with the min-max when there are several values."""
    if values.size == 0 or np.all(np.isnan(values)):
        return "-"
    median = f"{format(np.nanmedian(values), spec)}{unit}"
    if values.size == 1:
        return median
    return f"{median} ({format(np.nanmin(values), spec)}-{format(np.nanmax(values), spec)})"


def _percent(values: np.ndarray, scale: float = 1.0) -> str:
    """As `_spread`, in % of `scale`."""
    return _spread(100.0 * values / scale, ".3g", "%")


def _median(values: np.ndarray, spec: str) -> str:
    return "-" if values.size == 0 or np.all(np.isnan(values)) else \
        cell(float(np.nanmedian(values)), spec)


def _label(runs: list[dict]) -> str:
    return runs[0]["label"] + (f" ({len(runs)} seeds)" if len(runs) > 1 else "")


def _failed(runs: list[dict]) -> str | None:
    failed = [f"seed {run.get('seed', 0)}: {run['outcome']}" for run in runs
              if run["outcome"] != "done"]
    return "failed: " + "; ".join(failed) if failed else None


def _failed_row(runs: list[dict], columns: int) -> list[str] | None:
    """The line of a row whose runs did not all finish, its reason in the second column."""
    failed = _failed(runs)
    return None if failed is None else [_label(runs), failed] + [""] * (columns - 2)


def _entries(results: dict[str, list[dict]], names: list[str], key: str, lines: list[str],
             columns: int):
    """(the row's runs, the first run's entry, every run's entry) for each entry of `key`
    (episodes, windows) of each row; for a row whose runs did not all finish, its line."""
    for name in names:
        runs = results[name]
        if (failed := _failed_row(runs, columns)) is not None:
            lines.append(markdown_row(failed))
            continue
        for index, first in enumerate(runs[0][key]):
            yield runs, first, [run[key][index] for run in runs]


def control_lines(results: dict[str, list[dict]], names: list[str]) -> list[str]:
    header = ["row", "episode", "RMSE vs Lam sin t / Lam", "on the true state / Lam",
              "max abs e", "RMSE vs own reference", "effort RMS, whole episode",
              "effort max, whole episode", "saturations", "reference missing",
              "commands missed", "steps/s"]
    lines = markdown_table(header, [])
    for runs, first, figures in _entries(results, names, "episodes", lines, len(header)):
        lines.append(markdown_row([
            _label(runs), str(first["episode"]),
            _percent(_values(figures, "plant_rmse_x"), AMPLITUDE),
            _percent(_values(figures, "true_plant_rmse_x"), AMPLITUDE),
            _median(_values(figures, "plant_max_abs_error"), ".3g"),
            _median(_values(figures, "plant_reference_rmse_x"), ".4g"),
            _median(_values(figures, "effort_rms"), ".3g"),
            _median(_values(figures, "effort_max"), ".3g"),
            *(_median(_values(figures, key), ".0f") for key in (
                "saturations", "reference_missing", "commands_missed", "steps_per_s"))]))
    return lines


def _model(runs: list[dict], window, key: str) -> np.ndarray:
    return np.array([float(run["models"].get(str(window), {}).get(key, math.nan))
                     for run in runs])


def adaptive_lines(results: dict[str, list[dict]], names: list[str]) -> list[str]:
    header = ["row", "window", "t (s)", "plant mu",
              *(f"{ESTIMATOR_NAMES[name]}'s mu_hat" for name in ESTIMATORS),
              "plant RMSE vs Lam sin t / Lam", "on the true state / Lam"]
    lines = markdown_table(header, [])
    for runs, first, figures in _entries(results, names, "windows", lines, len(header)):
        window = first["window"]
        mu = "" if isinstance(window, str) else f"{first['plant_mu']:g}"
        drifts = sorted({run["drift_applied_at_s"] for run in runs
                         if _finite(run.get("drift_applied_at_s"))})
        taken = f" (mu set after t = {', '.join(f'{t:.3f}' for t in drifts)} s)" if drifts \
            else ""
        lines.append(markdown_row([
            _label(runs) + taken, str(window), f"{first['t_start_s']:.1f}-{first['t_end_s']:.1f}",
            mu, *(_spread(_model(runs, window, f"mu_{name}"), ".5g") for name in ESTIMATORS),
            _percent(_values(figures, "plant_rmse_x"), AMPLITUDE),
            _percent(_values(figures, "true_plant_rmse_x"), AMPLITUDE)]))
    return lines


def tables_text(rows, results: dict[str, list[dict]]) -> str:
    """The tables as markdown, each under a heading, for the rows that ran."""
    by_table = {table: [row.name for row in rows if row.table == table and row.name in results]
                for table in ("control", "adaptive")}
    parts = []
    if by_table["control"]:
        parts += ["### Control: references and laws (plant figures over t >= 2 pi of each "
                  "episode)", "", *control_lines(results, by_table["control"]), ""]
    if by_table["adaptive"]:
        parts += ["### Learning the plant: per identified window (t >= 2 pi), window '1 on' "
                  "is all of the episode after window 0", "",
                  *adaptive_lines(results, by_table["adaptive"]), ""]
    return "\n".join(parts).rstrip()


def write_figure(path: Path, rows, results: dict[str, list[dict]], out: Path) -> None:
    """The control rows: every row's RMSE (median over the seeds), and the plant of the rows
    in DRAWN (first seed, last episode)."""
    from pidoc_ros.plots import plot_comparison

    traces, rmse = [], []
    for row in rows:
        runs, name = results.get(row.name), row.name
        if row.table != "control" or not runs or _failed(runs) is not None:
            continue
        first = runs[0]
        for index, episode in enumerate(first["episodes"]):
            suffix = f", episode {episode['episode']}" if len(first["episodes"]) > 1 else ""
            values = _values([run["episodes"][index] for run in runs], "plant_rmse_x")
            rmse.append((first["label"] + suffix, float(np.nanmedian(values)) / AMPLITUDE))
        if name in DRAWN:
            last = first["episodes"][-1]["episode"]
            arrays = np.load(out / first["directory"] / "episodes.npz")
            suffix = f" (episode {last})" if len(first["episodes"]) > 1 else ""
            traces.append((first["label"] + suffix,
                           *(arrays[f"{key}_{last}"] for key in ("t", "x", "x_dot"))))
    if rmse:
        plot_comparison(path, traces, rmse, AMPLITUDE)
