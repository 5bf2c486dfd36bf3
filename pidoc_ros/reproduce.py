"""`pidoc-reproduce`: the paper's six experiments, their tables beside the paper's, figures
and a report of which findings hold.

Each run writes its result JSON and arrays (the `pidoc-train` formats) under OUT/runs, named
by a hash of its whole configuration: a run already there is not recomputed, so an
interrupted sweep resumes, and a failed run is reported while the others go on.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from .config import DTYPES, REDUCTIONS, ConfigError, PidocConfig
from .experiments import EXPERIMENTS, experiment_configs
from .files import write_whole

EXIT_OK, EXIT_FAILED = 0, 1


def run_key(cfg: PidocConfig) -> str:
    text = json.dumps(cfg.to_dict(), sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def load_result(runs_dir: Path, cfg: PidocConfig) -> dict | None:
    """The stored result of exactly this configuration, or None."""
    path = runs_dir / f"{run_key(cfg)}.json"
    if not path.exists():
        return None
    result = json.loads(path.read_text())
    same = result.get("config") == json.loads(json.dumps(cfg.to_dict()))
    return result if same and (runs_dir / f"{run_key(cfg)}.npz").exists() else None


def execute(cfg_fields: dict, runs_dir: str) -> dict:
    """One run, in a worker process; files appear whole (written, then renamed) or not at all."""
    from .offline import run_offline

    cfg = PidocConfig(**cfg_fields)
    stem = Path(runs_dir) / run_key(cfg)
    run = run_offline(cfg)
    write_whole(f"{stem}.npz", run.write_arrays)
    write_whole(f"{stem}.json", run.write_json)        # last: a result counts once this exists
    return run.summary()


def planned_runs(names: list[str], base: PidocConfig, seeds: list[int]):
    """(experiment, row, seed, config) for every table cell, and the distinct configs."""
    cells = []
    for name in names:
        for seed in seeds:
            for row, cfg in experiment_configs(name, base.replace(seed=seed)).items():
                cells.append((name, row, seed, cfg))
    distinct = {run_key(cfg): cfg for *_, cfg in cells}
    return cells, distinct


def sweep(distinct: dict[str, PidocConfig], runs_dir: Path, jobs: int, log) -> dict[str, str]:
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="pidoc-reproduce", description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", choices=["all", *EXPERIMENTS], default="all")
    parser.add_argument("--out", type=Path, default=Path("out/reproduce"))
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="runs in parallel processes (default: the cores there are)")
    parser.add_argument("--max-iter", type=int, default=PidocConfig.max_iter,
                        help="L-BFGS-B iteration cap per run (default: the reference's 2e5)")
    parser.add_argument("--dtype", choices=DTYPES, default="float32")
    parser.add_argument("--reduction", choices=REDUCTIONS, default="sum")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0],
                        help="one run per seed; the tables show medians")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1 (got {args.jobs})")
    threads = max(1, (os.cpu_count() or 1) // args.jobs)
    try:
        base = PidocConfig(max_iter=args.max_iter, dtype=args.dtype, reduction=args.reduction,
                           threads=threads)
        for seed in args.seeds:
            base.replace(seed=seed)                  # refuses a bad seed before any run
    except ConfigError as error:
        parser.error(str(error))

    names = list(EXPERIMENTS) if args.experiment == "all" else [args.experiment]
    runs_dir = args.out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    cells, distinct = planned_runs(names, base, args.seeds)
    failures = sweep(distinct, runs_dir, args.jobs, lambda line: print(line, flush=True))
    wall = time.perf_counter() - started

    from .report import write_outputs
    write_outputs(args.out, names, cells, runs_dir, failures, wall, args)
    if failures:
        print(f"{len(failures)} run(s) failed: " + "; ".join(failures.values()), file=sys.stderr)
    return EXIT_FAILED if failures else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
