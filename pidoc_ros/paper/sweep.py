"""The sweep behind `pidoc-reproduce`: every table cell as a run, each run done once.

Each run writes its result JSON and arrays (the `pidoc-train` formats) under OUT/runs, named
by a hash of its whole configuration: a run already there is not recomputed, so an
interrupted sweep resumes, and a failed run is reported while the others go on.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import NamedTuple

from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.files import from_json, write_whole

from .experiments import experiment_configs


class Cell(NamedTuple):
    """One table cell: a row of an experiment, for one seed."""
    experiment: str
    row: str
    seed: int
    cfg: PidocConfig


@dataclass(frozen=True)
class SweepOutcome:
    """What the report needs of a sweep."""
    cells: list[Cell]
    runs_dir: Path
    failures: dict[str, str]        # by run key: why it failed
    wall_s: float


def run_key(cfg: PidocConfig) -> str:
    text = json.dumps(cfg.to_dict(), sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def load_result(runs_dir: Path, cfg: PidocConfig) -> dict | None:
    """The stored result of exactly this configuration, or None."""
    path = runs_dir / f"{run_key(cfg)}.json"
    if not path.exists():
        return None
    result = from_json(path.read_text())
    same = result.get("config") == cfg.to_dict()
    return result if same and (runs_dir / f"{run_key(cfg)}.npz").exists() else None


def execute(cfg_fields: dict, runs_dir: str) -> dict:
    """One run, in a worker process; files appear whole (written, then renamed) or not at all."""
    from pidoc_ros.core.offline import run_offline

    cfg = PidocConfig(**cfg_fields)
    stem = Path(runs_dir) / run_key(cfg)
    run = run_offline(cfg)
    write_whole(f"{stem}.npz", run.write_arrays)
    write_whole(f"{stem}.json", run.write_json)        # last: a result counts once this exists
    return run.summary()


def planned_runs(names: list[str], base: PidocConfig,
                 seeds: list[int]) -> tuple[list[Cell], dict[str, PidocConfig]]:
    """Every table cell, and the distinct configurations behind them by run key."""
    cells = [Cell(name, row, seed, cfg) for name in names for seed in seeds
             for row, cfg in experiment_configs(name, base.replace(seed=seed)).items()]
    distinct = {run_key(cell.cfg): cell.cfg for cell in cells}
    return cells, distinct


def sweep(distinct: dict[str, PidocConfig], runs_dir: Path, jobs: int,
          log: Callable[[str], None]) -> dict[str, str]:
    """Run what is missing, largest networks first; the failures by run key."""
    todo = {key: cfg for key, cfg in distinct.items() if load_result(runs_dir, cfg) is None}
    log(f"{len(distinct)} distinct runs, {len(distinct) - len(todo)} already done, "
        f"{len(todo)} to run on {jobs} process(es)")
    failures: dict[str, str] = {}
    if not todo:
        return failures
    order = sorted(todo, key=lambda k: -todo[k].layers * todo[k].neurons ** 2)
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(execute, todo[key].to_dict(), str(runs_dir)): key for key in order}
        for done, future in enumerate(as_completed(futures), start=1):
            key = futures[future]
            cfg = todo[key]
            label = (f"{cfg.layers}x{cfg.neurons} Lam={cfg.amplitude:g} mu={cfg.mu:g} "
                     f"I=({cfg.x0:g},{cfg.v0:g}) lam={cfg.lam:g} seed={cfg.seed}")
            try:
                result = future.result()
            except Exception as error:           # a failed run must not stop the sweep
                failures[key] = f"{type(error).__name__}: {error}"
                log(f"[{done}/{len(todo)}] {label}: FAILED ({failures[key]})")
                continue
            log(f"[{done}/{len(todo)}] {label}: {result['iterations']} iterations, "
                f"{result['train_time_s']:.1f} s, {result['stop_reason']}")
    return failures

