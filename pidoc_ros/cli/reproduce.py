"""`pidoc-reproduce`: the paper's six experiments, their tables beside the paper's, figures
and a report of which findings hold.

Runs are stored under OUT/runs by a hash of their whole configuration, so an interrupted
sweep resumes and a failed run is reported while the others go on. They train on this
machine's cores (`--jobs`) or on a Dask cluster (`--scheduler`, docs/cluster.md). Progress
(runs done of all, with an ETA) goes to stderr: a bar on a terminal, a line per run
otherwise; the tables and the report's path go to stdout.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from contextlib import nullcontext
from pathlib import Path

from pidoc_ros.core.config import SETTINGS, ConfigError, PidocConfig
from pidoc_ros.lifecycle import ExitCode, OneLineParser, start_up_done
from pidoc_ros.paper.cluster import Cluster, ClusterError
from pidoc_ros.paper.experiments import EXPERIMENTS
from pidoc_ros.paper.report import write_outputs
from pidoc_ros.paper.sweep import SweepOutcome, planned_runs, sweep

from .flags import add_setting_flags
from .refusals import REPRODUCE_RUN, check_output_directory

SWEEP_SETTINGS = [SETTINGS["max_iter"], SETTINGS["dtype"], SETTINGS["reduction"],
                  SETTINGS["optimizer"]]


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="pidoc-reproduce", description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", choices=["all", *EXPERIMENTS], default="all",
                        help="one experiment (a table of the paper), or all six")
    parser.add_argument("--out", type=Path, default=Path("out/reproduce"),
                        help="where runs/, tables/, figures/ and REPORT.md go "
                             "(default: out/reproduce)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="runs in parallel processes on this machine (default: the cores "
                        "there are)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="train on the workers of this Dask scheduler (tcp://HOST:8786) "
                        "instead, one torch thread per run; results are written here "
                        "(docs/cluster.md)")
    add_setting_flags(parser, SWEEP_SETTINGS)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0],
                        help="one run per seed; the tables show medians (default: 0)")
    return parser


def command_line(args: argparse.Namespace) -> str:
    """The invocation with every choice spelled out, for the report's header."""
    where = f"--jobs {args.jobs}" if args.scheduler is None else f"--scheduler {args.scheduler}"
    return (f"pidoc-reproduce --experiment {args.experiment} {where} --max-iter "
            f"{args.max_iter} --dtype {args.dtype} --reduction {args.reduction} --optimizer "
            f"{args.optimizer} --seeds " + " ".join(map(str, args.seeds)))


def _has_width(stream) -> bool:
    """A terminal that says how wide it is: where a bar can be drawn (a pseudo-terminal of
    zero columns, as `script` gives, draws none; it gets plain lines)."""
    try:
        return stream.isatty() and os.get_terminal_size(stream.fileno()).columns > 0
    except OSError:
        return False


def base_config(args: argparse.Namespace) -> PidocConfig:
    """Every run's settings but its experiment's own: one torch thread per run on a cluster,
    as here at the default --jobs, so that a run's cache key does not depend on where it
    trained (raises ConfigError)."""
    threads = 1 if args.scheduler is not None else max(1, (os.cpu_count() or 1) // args.jobs)
    base = PidocConfig(max_iter=args.max_iter, dtype=args.dtype, reduction=args.reduction,
                       optimizer=args.optimizer, threads=threads)
    for seed in args.seeds:
        base.replace(seed=seed)                  # refuses a bad seed before any run
    return base


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.scheduler is not None and args.jobs is not None:
        parser.error("--jobs is for runs on this machine; on a cluster each worker thread "
                     "takes a run")
    if args.scheduler is None:
        args.jobs = args.jobs if args.jobs is not None else os.cpu_count() or 1
        if args.jobs < 1:
            parser.error(f"--jobs must be >= 1 (got {args.jobs})")
    try:
        base = base_config(args)
    except ConfigError as error:
        parser.error(str(error))
    check_output_directory(parser, "--out", args.out, REPRODUCE_RUN)
    cluster = None
    if args.scheduler is not None:
        try:
            cluster = Cluster(args.scheduler)
        except ClusterError as error:
            parser.error(f"--scheduler {args.scheduler}: {error}")

    names = list(EXPERIMENTS) if args.experiment == "all" else [args.experiment]
    runs_dir = args.out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    cells, distinct = planned_runs(names, base, args.seeds)
    start_up_done()                     # a Ctrl-C from here on stops the sweep in order
    try:
        with cluster or nullcontext():
            failures = sweep(distinct, runs_dir, args.jobs, sys.stderr,
                             bar=_has_width(sys.stderr), cluster=cluster)
    except KeyboardInterrupt:
        print(f"pidoc-reproduce: interrupted; the runs done are in {runs_dir}, and the same "
              "command goes on from them", file=sys.stderr)
        return ExitCode.INTERRUPTED
    outcome = SweepOutcome(cells, runs_dir, failures, time.perf_counter() - started)
    write_outputs(args.out, names, outcome, command_line(args))
    if failures:
        print(f"{len(failures)} run(s) failed: " + "; ".join(failures.values()),
              file=sys.stderr)
    return ExitCode.FAILED if failures else ExitCode.OK


if __name__ == "__main__":
    sys.exit(main())
