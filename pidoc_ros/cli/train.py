"""`pidoc-train`: one offline PIDOC run (simulate the free plant, train, measure) from flags."""
from __future__ import annotations

import argparse
import math
import sys
import time

from pidoc_ros.core.config import SETTINGS, ConfigError, PidocConfig
from pidoc_ros.core.files import to_json, why_unwritable
from pidoc_ros.lifecycle import ExitCode, OneLineParser, start_up_done

from .flags import add_setting_flags

PROGRESS_PERIOD_S = 1.0


def config_from_args(args: argparse.Namespace) -> PidocConfig:
    return PidocConfig(**{name: getattr(args, name) for name in SETTINGS})


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="pidoc-train",
        description="Simulate the free van der Pol circuit and train PIDOC on it once. "
                    "Defaults are the paper's benchmark.")
    add_setting_flags(parser, list(SETTINGS.values()))
    parser.add_argument("--json", metavar="FILE",
                        help="write the result (docs/graph.md, 'The result format'); - for stdout")
    parser.add_argument("--save", metavar="FILE.npz", help="write the arrays")
    parser.add_argument("--plot", metavar="FILE.png", help="draw the Figure 3 panels and the loss")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        cfg = config_from_args(args)
    except ConfigError as error:
        parser.error(str(error))
    for option, path in (("--json", args.json), ("--save", args.save), ("--plot", args.plot)):
        problem = None if path in (None, "-") else why_unwritable(path, "file")
        if problem is not None:
            parser.error(f"{option} {path}: {problem}")
    from pidoc_ros.core.offline import run_offline  # torch loads once the flags are good

    start_up_done()                     # a Ctrl-C from here on stops the training
    try:
        run = run_offline(cfg, progress=None if args.quiet else _progress_printer())
    except KeyboardInterrupt:
        print("pidoc-train: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED
    except (RuntimeError, ValueError) as error:
        print(f"pidoc-train: training failed: {error}", file=sys.stderr)
        return ExitCode.FAILED
    summary = run.summary()
    _print_summary(summary, sys.stderr if args.json == "-" else sys.stdout)
    if args.json == "-":
        sys.stdout.write(to_json(summary))
    return _write_files(run, args, cfg)


def _write_files(run, args: argparse.Namespace, cfg: PidocConfig) -> int:
    """The result files. One that cannot be written after the work is done (a full disk) is
    one line and exit code 1, and a result that could not be written goes to stdout instead,
    so that the run is not lost."""
    json_file = None if args.json == "-" else args.json
    code = 0
    for option, path, write in (("--json", json_file, run.write_json),
                                ("--save", args.save, run.write_arrays),
                                ("--plot", args.plot, lambda path: _plot(run, cfg, path))):
        if path is None:
            continue
        try:
            write(path)
        except OSError as error:
            code = 1
            kept = "; the result follows on stdout" if write == run.write_json else ""
            print(f"pidoc-train: cannot write {option} {path}: {error.strerror}{kept}",
                  file=sys.stderr)
            if kept:
                sys.stdout.write(to_json(run.summary()))
    return code


def _plot(run, cfg: PidocConfig, path: str) -> None:
    from pidoc_ros.plots import plot_trajectory  # matplotlib only when drawing
    plot_trajectory(path, run.t, run.trajectory, run.x_free, run.v_free, cfg.amplitude,
                    run.result.loss_history, title=_title(cfg))


def _progress_printer():
    last = [-math.inf]
    start = time.perf_counter()

    def progress(iteration: int, loss: float) -> None:
        now = time.perf_counter()
        if now - last[0] >= PROGRESS_PERIOD_S:
            last[0] = now
            print(f"  iteration {iteration:6d}  loss {loss:.6g}  ({now - start:.1f} s)",
                  file=sys.stderr, flush=True)
    return progress


def _print_summary(summary: dict, out) -> None:
    metrics, terms = summary["metrics"], summary["loss_terms"]
    print(f"stopped after {summary['iterations']} iterations, {summary['evaluations']} "
          f"evaluations, {summary['train_time_s']:.2f} s on the {summary['kernel']} path "
          f"({summary['config']['device']}): "
          f"{summary['stop_reason']}", file=out)
    print(f"loss {summary['final_loss']:.6g} (MSE_NN {terms['nn']:.6g}, MSE_I "
          f"{terms['ic']:.3g}, MSE_D {terms['desired']:.6g}), mean over iterations "
          f"{summary['mean_loss']:.6g}", file=out)
    rounded = {k: round(v, 6) for k, v in metrics.items()}
    print("metrics " + to_json(rounded, indent=None).strip(), file=out)


def _title(cfg: PidocConfig) -> str:
    return (f"PIDOC: Lam = {cfg.amplitude:g}, mu = {cfg.mu:g}, I = ({cfg.x0:g}, {cfg.v0:g}), "
            f"lam = {cfg.lam:g}, {cfg.layers} x {cfg.neurons} network")


if __name__ == "__main__":
    sys.exit(main())
