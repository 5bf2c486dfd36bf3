"""The paper's six experiments (section 2.5) as configurations, and its reported values.

`paper_reference` is the x_ref the authors' printed |E| of that table was computed against
(docs/paper_results.md): Lam sin t for some tables, Lam cos t for others. `label` names a row
in figures by its parameter and value ("lam = 1e3").

Every row is the benchmark (Lam = 2, mu = 1, I = (1, 0), lam = 1, 6 x 30) with one thing
changed. Rows that come out identical (the benchmark appears in five tables) are one run.
"""
from __future__ import annotations

import json
import math
from importlib import resources

from pidoc_ros.core.config import PidocConfig


def _structure(label: str) -> dict:
    layers, neurons = label.split("x")
    return {"layers": int(layers), "neurons": int(neurons)}


def _initial(label: str) -> dict:
    x0, v0 = label.strip("()").split(",")
    return {"x0": float(x0), "v0": float(v0)}


EXPERIMENTS: dict[str, dict] = {
    "amplitude": {"title": "amplitude Lam of the desired trajectory", "figure": "Figure 4",
                  "paper_reference": "sin", "label": "Lam = {}",
                  "rows": {r: {"amplitude": float(r)} for r in ("1", "2", "3", "4", "5")}},
    "initial": {"title": "initial position I of the plant", "figure": "Figure 5",
                "paper_reference": "cos", "label": "I = {}",
                "rows": {r: _initial(r) for r in ("(1,0)", "(5,0)", "(0,5)")}},
    "mu": {"title": "nonlinearity mu of the plant", "figure": "Figure 6", "paper_reference": "sin",
           "label": "mu = {}",
           "rows": {r: {"mu": float(r)} for r in ("1", "3", "5", "7", "9")}},
    "structure": {"title": "network structure (layers x neurons), mu = 1", "figure": "Figure 7",
                  "paper_reference": "sin", "label": "{} network",
                  "rows": {r: _structure(r) for r in ("1x30", "3x30", "6x30", "1x10", "3x10",
                                                      "6x10")}},
    "structure_mu5": {"title": "network depth (layers x 30), mu = 5", "figure": "Figure 8",
                      "paper_reference": "cos", "label": "{} network",
                      "rows": {r: {"mu": 5.0, **_structure(r)}
                               for r in ("6x30", "9x30", "15x30", "30x30", "50x30")}},
    "lambda": {"title": "multiplier lam of MSE_D", "figure": "Figure 9", "paper_reference": "cos",
               "label": "lam = {}",
               "rows": {r: {"lam": math.inf if r == "inf" else float(r)}
                        for r in ("0", "1", "10", "1e3", "inf")}},
}


def experiment_configs(name: str, base: PidocConfig) -> dict[str, PidocConfig]:
    """Row label -> the run's configuration, on top of `base` (the sweep's knobs)."""
    return {row: base.replace(**changes) for row, changes in EXPERIMENTS[name]["rows"].items()}


def row_label(name: str, row: str) -> str:
    """A row as a figure names it: its parameter and value, "lam = 1e3" or "6x30 network"."""
    return EXPERIMENTS[name]["label"].format(row)


def paper_tables() -> dict:
    """The paper's |E|, T, L_bar and T_tilde per table and row, with their source."""
    text = resources.files("pidoc_ros.paper").joinpath("paper_tables.json").read_text()
    return json.loads(text)
