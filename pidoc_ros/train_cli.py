"""`pidoc-train`: one offline PIDOC run (simulate the free plant, train, measure) from flags."""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time

from .config import DATA_SCALES, DTYPES, REDUCTIONS, ConfigError, PidocConfig

CHOICES = {"reduction": REDUCTIONS, "data_scale": DATA_SCALES, "dtype": DTYPES}
HELP = {
    "mu": "nonlinearity of the plant that makes the data",
    "x0": "initial charge of the plant, and the position MSE_I pins",
    "v0": "initial current of the plant",
    "noise": "relative Gaussian noise on the plant data, x (1 + noise N(0,1))",
    "amplitude": "Lam of the desired trajectory x_D = Lam sin t",
    "lam": "weight of MSE_D (inf: MSE_D alone, 0: no MSE_D)",
    "reduction": "sum (reference code) or mean (paper text) over the samples",
    "data_scale": "factor on x_pred in MSE_NN: 2/Lam (reference runs) or 1/Lam (paper text)",
    "layers": "hidden tanh layers",
    "neurons": "neurons per hidden layer",
    "dtype": "network precision",
    "seed": "weight initialisation (and noise) seed",
    "adam_step": "one Adam step (lr 1e-3) before L-BFGS-B, as the reference code",
    "max_iter": "L-BFGS-B iteration cap",
    "max_fun": "L-BFGS-B evaluation cap",
    "max_cor": "L-BFGS-B memory (corrections kept)",
    "max_ls": "L-BFGS-B line-search steps per iteration",
    "ftol": "L-BFGS-B relative reduction tolerance (default: machine epsilon)",
    "gtol": "L-BFGS-B projected-gradient tolerance",
    "threads": "torch threads (0: torch's default)",
}
PROGRESS_PERIOD_S = 1.0


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def add_config_arguments(parser: argparse.ArgumentParser, fields=None) -> None:
    """One flag per PidocConfig field (or the given subset), named with dashes."""
    defaults = PidocConfig()
    for field in dataclasses.fields(PidocConfig):
        if fields is not None and field.name not in fields:
            continue
        default = getattr(defaults, field.name)
        flag = "--" + field.name.replace("_", "-")
        help_text = f"{HELP[field.name]} (default: {default})"
        if isinstance(default, bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default,
                                help=HELP[field.name])
        elif field.name in CHOICES:
            parser.add_argument(flag, choices=CHOICES[field.name], default=default, help=help_text)
        else:
            parser.add_argument(flag, type=type(default), default=default, metavar="N"
                                if isinstance(default, int) else "X", help=help_text)


def config_from_args(args: argparse.Namespace) -> PidocConfig:
    names = [f.name for f in dataclasses.fields(PidocConfig)]
    return PidocConfig(**{name: getattr(args, name) for name in names if hasattr(args, name)})


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="pidoc-train",
        description="Simulate the free van der Pol circuit and train PIDOC on it once. "
                    "Defaults are the paper's benchmark.")
    add_config_arguments(parser)
    parser.add_argument("--json", metavar="FILE", help="write the result (DESIGN.md format)")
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
    from .offline import run_offline       # torch loads only once the flags are good

    try:
        run = run_offline(cfg, progress=None if args.quiet else _progress_printer())
    except KeyboardInterrupt:
        print("pidoc-train: interrupted", file=sys.stderr)
        return 130
    except (RuntimeError, ValueError) as error:
        print(f"pidoc-train: training failed: {error}", file=sys.stderr)
        return 1
    summary = run.summary()
    _print_summary(summary)
    if args.json:
        run.write_json(args.json)
    if args.save:
        run.write_arrays(args.save)
    if args.plot:
        from .plotting import plot_trajectory
        plot_trajectory(args.plot, run.t, run.trajectory, run.x_free, run.v_free, cfg.amplitude,
                        run.result.loss_history, title=_title(cfg))
    return 0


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


def _print_summary(summary: dict) -> None:
    metrics, terms = summary["metrics"], summary["loss_terms"]
    print(f"stopped after {summary['iterations']} iterations, {summary['evaluations']} "
          f"evaluations, {summary['train_time_s']:.2f} s: {summary['stop_reason']}")
    print(f"loss {summary['final_loss']:.6g} (MSE_NN {terms['nn']:.6g}, MSE_I {terms['ic']:.3g}, "
          f"MSE_D {terms['desired']:.6g}), mean over iterations {summary['mean_loss']:.6g}")
    print("metrics " + json.dumps({k: round(v, 6) for k, v in metrics.items()}))


def _title(cfg: PidocConfig) -> str:
    return (f"PIDOC: Lam={cfg.amplitude:g}, mu={cfg.mu:g}, I=({cfg.x0:g}, {cfg.v0:g}), "
            f"lam={cfg.lam:g}, {cfg.layers}x{cfg.neurons}")


if __name__ == "__main__":
    sys.exit(main())
