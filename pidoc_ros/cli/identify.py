"""`pidoc-identify`: every estimator on the same windows, in one process; the tables of
docs/identification.md.

The data are the lock-step loop's (`pidoc_ros.nodes.sim.lockstep`), which is the graph's sample for
sample (tests/test_pinned_figures.py runs a row both ways): vdp_sim's stepper and noise
draws, and vdp_controller's law. Two tables:

- accuracy: abs(mu_hat - mu) / mu of each estimator, median and min-max over `--seeds` noise
  seeds, for plant mu 1.5 under feedback linearisation with mu_model 1 (the controlled loop)
  and free from (1, 0) (the free circuit), Gaussian noise of 0, 1, 5 and 20% of Lam = 2 added
  to each channel, from both channels or the charge alone, over the first 3000 or 500
  samples; and how often output error's one-sigma interval holds the true mu;
- adaptive: the controller's mu from each estimator, window by window (each window's
  estimate answers from its last sample on, as vdp_controller with wait_for_model does),
  beside an oracle that delivers the true mu at the same moments: on a plant whose mu is
  off, on one whose mu steps at a window's boundary, and on one whose mu steps inside a
  window.

The seeds start at --first-seed (10): the calibration sweeps that chose the estimators'
settings ran on others (scripts/identification_sweeps.py).
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pidoc_ros.core.baselines import baseline_estimates, timed
from pidoc_ros.core.control import model_problem
from pidoc_ros.core.files import to_json, write_whole
from pidoc_ros.core.identification import (
    CHANNELS,
    ESTIMATOR_NAMES,
    ESTIMATORS,
    Estimate,
    IdentifySettings,
    parse_estimators,
)
from pidoc_ros.core.metrics import plant_tracking
from pidoc_ros.core.text import markdown_table
from pidoc_ros.lifecycle import ExitCode, OneLineParser, ignore_stop_signals, stop_on_signals
from pidoc_ros.nodes.sim.lockstep import Loop, drift_from, lockstep
from pidoc_ros.ros import tables

from . import compare
from .refusals import IDENTIFY_RUN, check_output_directory

PLANT_MU = 1.5
AMPLITUDE = 2.0
PLANTS = {"controlled loop": "feedback_linearization", "free circuit": "off"}
NOISE_OF_LAM = (0.0, 0.01, 0.05, 0.2)
WINDOWS = (3000, 500)
# the identifying network, as pidoc-compare's learning rows train it
NETWORK = {"layers": compare.IDENTIFY["layers"], "neurons": compare.IDENTIFY["neurons"],
           "threads": 1, "max_iter": next(s.default for s in compare.NETWORK_SETTINGS
                                          if s.name == "identify_max_iter")}
ADAPT_WINDOW = 1000
ORACLE = "oracle"
CHANNEL_WORDS = {"charge_and_current": "both channels", "charge": "charge alone"}
MODEL_MU_LIMIT = next(s.default for s in tables.CONTROLLER_PARAMETERS
                      if s.name == "model_mu_limit")


@dataclass(frozen=True)
class Case:
    """One window of the accuracy table."""
    plant: str                     # a key of PLANTS
    identify_from: str
    noise: float                   # of Lam, on each channel
    samples: int
    seed: int

    def loop(self) -> Loop:
        sigma = self.noise * AMPLITUDE
        return lockstep(PLANT_MU, self.samples, noise_additive=sigma,
                        noise_current_additive=sigma, seed=self.seed, law=PLANTS[self.plant])


@dataclass(frozen=True)
class AdaptiveRow:
    """One plant of the adaptive table: pidoc-compare's rows `<name>_<mu_source>`, whose
    settings it takes."""
    name: str
    label: str

    @functools.cached_property
    def loop(self) -> tuple[float, int, tuple[int, float] | None]:
        """The plant's mu, the samples and the drift, as `lockstep` takes them."""
        spec = compare.loop_spec(compare.ROWS[f"{self.name}_parameter"],
                                 compare.build_parser().parse_args([]))
        dt = spec.sim["dt"]
        return spec.sim["mu"], spec.samples, \
            None if spec.drift is None else drift_from(*spec.drift, dt)


ADAPTIVE_ROWS = (
    AdaptiveRow("mismatch", "plant mu 1.5, mu_model 1 until the first estimate"),
    AdaptiveRow("drift", "plant mu 1 -> 1.5 after t = 29.99 s (a window's end)"),
    AdaptiveRow("drift_inside", "plant mu 1 -> 1.5 after t = 24.99 s (inside window 2)"),
)


def network_estimate(t, x, x_dot, effort, identify_from: str, seed: int) -> Estimate | str:
    """The identifying network on one window, as pidoc trains it (`nodes.trainer.worker`)."""
    from pidoc_ros.core.config import PidocConfig
    from pidoc_ros.core.inverse import IdentifyFit
    from pidoc_ros.core.training import train

    def estimate() -> Estimate:
        fit = IdentifyFit(PidocConfig(**NETWORK, amplitude=AMPLITUDE, seed=seed), t, x, x_dot,
                          effort, identify_from=identify_from)
        return fit.estimate(train(fit))
    return timed(estimate)


def window_estimates(t, x, x_dot, effort, identify_from: str, estimators: tuple[str, ...],
                     seed: int) -> dict[str, Estimate | str]:
    """Every estimator of `estimators` on one window, in ESTIMATORS' order."""
    results = baseline_estimates(t, x, x_dot, effort, IdentifySettings(
        identify_from=identify_from, estimators=estimators))
    if "pinn" in estimators:
        results["pinn"] = network_estimate(t, x, x_dot, effort, identify_from, seed)
    return {name: results[name] for name in ESTIMATORS if name in results}


def case_result(case: Case, estimators: tuple[str, ...]) -> dict:
    loop = case.loop()
    found = window_estimates(loop.t, loop.x, loop.x_dot, loop.effort, case.identify_from,
                             estimators, case.seed)
    return {"case": vars(case), "estimates": {
        name: vars(e) if isinstance(e, Estimate) else {"failed": e} for name, e in found.items()}}


def adaptive_loop(start_mu: float, samples: int, drift: tuple[int, float] | None,
                  source: str, window: int) -> tuple[Loop, list[dict]]:
    """The lock-step loop of vdp_controller with `mu_source` = `source` and
    `wait_for_model` = `window` (and pidoc's window = hop = `window`): each window's estimate
    answers from the window's last sample on, refused as the controller refuses it
    (`model_problem`); with the oracle, the plant's true mu at that moment. The loop, and
    what was taken at each window's end."""
    taken: list[dict] = []

    def true_mu(k: int) -> float:
        """The plant's mu over the step after sample k."""
        return drift[1] if drift is not None and k + 1 >= drift[0] else start_mu

    def mu_model(k: int, loop: Loop) -> float:
        if (k + 1) % window == 0 and source != "parameter":
            span = slice(k + 1 - window, k + 1)
            if source == ORACLE:
                taken.append({"mu": true_mu(k), "seconds": 0.0})
            else:
                found = window_estimates(loop.t[span], loop.x[span], loop.x_dot[span],
                                         loop.effort[span], CHANNELS[0], (source,), 0)[source]
                taken.append({"mu": found.mu, "seconds": found.seconds}
                             if isinstance(found, Estimate) else {"failed": found})
        accepted = [m["mu"] for m in taken if "mu" in m and
                    model_problem(m["mu"], MODEL_MU_LIMIT) is None]
        return accepted[-1] if accepted else 1.0

    loop = lockstep(start_mu, samples, law="feedback_linearization", mu_model=mu_model,
                    drift=drift)
    return loop, taken


def adaptive_result(row: AdaptiveRow, source: str) -> dict:
    """One row of the adaptive table: its figures per window."""
    loop, taken = adaptive_loop(*row.loop, source, ADAPT_WINDOW)
    windows = []
    for index in range(loop.t.size // ADAPT_WINDOW):
        span = slice(index * ADAPT_WINDOW, (index + 1) * ADAPT_WINDOW)
        figures = plant_tracking(loop.t[span], loop.x_true[span], loop.effort[span], AMPLITUDE)
        windows.append({"window": index, "t_start_s": float(loop.t[span][0]),
                        "t_end_s": float(loop.t[span][-1]),
                        "true_plant_rmse_x": figures["plant_rmse_x"],
                        **(taken[index] if taken else {})})
    return {"row": row.name, "source": source, "windows": windows}


def _spread(values: list[float], scale: float = 1.0) -> str:
    values = 100.0 * np.array([v for v in values if math.isfinite(v)]) / scale
    if values.size == 0:
        return "-"
    if values.size == 1:
        return f"{values[0]:.3g}%"
    return f"{np.median(values):.3g}% ({values.min():.2g}-{values.max():.2g})"


def _errors(results: list[dict], name: str) -> list[float]:
    return [abs(r["estimates"][name].get("mu", math.nan) - PLANT_MU) / PLANT_MU
            for r in results if name in r["estimates"]]


def accuracy_lines(results: list[dict], estimators: tuple[str, ...]) -> list[str]:
    """One table per plant and window: a row per channel choice and noise."""
    lines = []
    groups: dict[tuple, dict[tuple, list[dict]]] = {}
    for result in results:
        case = result["case"]
        groups.setdefault((case["plant"], case["samples"]), {}).setdefault(
            (case["identify_from"], case["noise"]), []).append(result)
    stating = [e for e in estimators if _stated(results, e)]
    for (plant, samples), rows in groups.items():
        lines += ["", f"#### {plant}, {samples} samples ({samples / 100:g} s)", ""]
        lines += markdown_table(
            ["measured", "noise / Lam", *(f"{ESTIMATOR_NAMES[e]}: abs(mu_hat - mu) / mu"
                                          for e in estimators),
             *(f"{ESTIMATOR_NAMES[e]}: one sigma holds mu" for e in stating)],
            ([CHANNEL_WORDS[channels], f"{100 * noise:g}%",
              *(_spread(_errors(runs, e)) for e in estimators),
              *(_held(_stated(runs, e)) for e in stating)]
             for (channels, noise), runs in rows.items()))
    return lines


def _stated(results: list[dict], name: str) -> list[dict]:
    """The estimates of `name` that state a standard error."""
    return [r["estimates"][name] for r in results
            if math.isfinite(r["estimates"].get(name, {}).get("standard_error", math.nan))]


def _held(stated: list[dict]) -> str:
    held = sum(abs(e["mu"] - PLANT_MU) <= e["standard_error"] for e in stated)
    return f"{held}/{len(stated)}"


def cost_lines(results: list[dict], estimators: tuple[str, ...]) -> list[str]:
    """What each estimator took a window, and how often a stated one-sigma interval holds
    the true mu."""
    lines = ["", "#### Cost and stated uncertainty", ""]
    rows = []
    for name in estimators:
        found = [(r["case"]["samples"], r["estimates"][name]) for r in results
                 if "mu" in r["estimates"].get(name, {})]
        stated = _stated(results, name)
        seconds = {window: [e["seconds"] for samples, e in found if samples == window]
                   for window in WINDOWS}
        stops = sorted({e["stop_reason"] for _, e in found})
        rows.append([ESTIMATOR_NAMES[name],
                     *(f"{np.median(s):.3g}" if s else "-" for s in seconds.values()),
                     _held(stated) if stated else "states none",
                     f"{len(results) - len(found)}", "; ".join(stops)])
    return lines + markdown_table(
        ["estimator", *(f"seconds, {w} samples (median)" for w in WINDOWS),
         "one sigma holds mu", "failed", "stop reasons"], rows)


def adaptive_lines(results: list[dict]) -> list[str]:
    """A row per plant, source and window: the mu taken at the window's end, and the plant's
    RMSE on its true state against Lam sin t over the window (t >= 2 pi), beside the
    oracle's for the same window."""
    oracle = {(r["row"], w["window"]): w["true_plant_rmse_x"]
              for r in results if r["source"] == ORACLE for w in r["windows"]}
    labels = {row.name: row.label for row in ADAPTIVE_ROWS}
    rows = []
    for result in results:
        for w in result["windows"]:
            rmse = w["true_plant_rmse_x"]
            best = oracle.get((result["row"], w["window"]), math.nan)
            rows.append([labels[result["row"]], result["source"], str(w["window"]),
                         f"{w['t_start_s']:.1f}-{w['t_end_s']:.1f}",
                         f"{w['mu']:.6g}" if "mu" in w else w.get("failed", "-"),
                         f"{100 * rmse / AMPLITUDE:.3g}%" if math.isfinite(rmse) else "-",
                         f"{rmse / best:.3f}" if math.isfinite(rmse / best) else "-"])
    return ["", "#### The controller's mu from each estimator, window by window", ""] + \
        markdown_table(["plant", "mu_source", "window", "t (s)", "mu taken at its end",
                        "RMSE of the true state vs Lam sin t / Lam", "/ the oracle's"], rows)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="pidoc-identify",
        description="Every estimator of mu on the same windows of the lock-step loop, in one "
                    "process: the accuracy and adaptive tables of docs/identification.md.")
    parser.add_argument("--estimators", default="all",
                        help="which estimators run: all, or a comma-separated list of "
                             f"{', '.join(ESTIMATORS)} (default: all)")
    parser.add_argument("--tables", default="accuracy,adaptive",
                        help="accuracy, adaptive or both (default: both)")
    parser.add_argument("--seeds", type=int, default=5,
                        help="noise seeds per case of the accuracy table (default: 5)")
    parser.add_argument("--first-seed", type=int, default=10,
                        help="the first of them (default: 10; the calibration used others)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="cases at a time, one process each (default: the CPUs)")
    parser.add_argument("--output-dir", type=Path, default=Path("out/identify"),
                        help="where table.md and results.json go (default: out/identify)")
    return parser


def _check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[str, ...]:
    try:
        estimators = parse_estimators(args.estimators)
    except ValueError as error:
        parser.error(f"--estimators: {error}")
    if not set(args.tables.split(",")) <= {"accuracy", "adaptive"} or not args.tables:
        parser.error(f"--tables must be accuracy, adaptive or both (got {args.tables!r})")
    for flag, value in (("--seeds", args.seeds), ("--jobs", args.jobs)):
        if value < 1:
            parser.error(f"{flag} must be >= 1 (got {value})")
    if args.first_seed < 0:
        parser.error(f"--first-seed must be >= 0 (got {args.first_seed})")
    check_output_directory(parser, "--output-dir", args.output_dir, IDENTIFY_RUN)
    return estimators


def _work(args: argparse.Namespace, estimators: tuple[str, ...]) -> list[tuple]:
    """Every task of the tables asked for: (function, arguments)."""
    tasks = []
    if "accuracy" in args.tables:
        tasks += [(case_result, (Case(plant, channels, noise, samples, seed), estimators))
                  for plant in PLANTS for samples in WINDOWS for channels in CHANNELS
                  for noise in NOISE_OF_LAM
                  for seed in range(args.first_seed, args.first_seed + args.seeds)]
    if "adaptive" in args.tables:
        tasks += [(adaptive_result, (row, source)) for row in ADAPTIVE_ROWS
                  for source in ("parameter", *estimators, ORACLE)]
    return tasks


def run_tasks(tasks: list[tuple], jobs: int, stopping: Callable[[], bool]
              ) -> Iterable[tuple[int, dict]]:
    """Each task's result as it finishes, `jobs` processes at a time (torch on one thread
    each), with its index in `tasks`."""
    with ProcessPoolExecutor(jobs, initializer=_one_thread) as pool:
        pending = {pool.submit(function, *arguments): index
                   for index, (function, arguments) in enumerate(tasks)}
        while pending:
            done, _ = wait(pending, timeout=0.5, return_when=FIRST_COMPLETED)
            if stopping():
                for future in pending:
                    future.cancel()
                return
            for future in done:
                yield pending.pop(future), future.result()


def _one_thread() -> None:
    ignore_stop_signals()              # the parent stops the pool
    os.environ["OMP_NUM_THREADS"] = "1"
    import torch
    torch.set_num_threads(1)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    estimators = _check(parser, args)
    stopping = stop_on_signals()
    tasks = _work(args, estimators)
    started = time.monotonic()
    print(f"pidoc-identify: {len(tasks)} tasks on {args.jobs} processes "
          f"({', '.join(estimators)}); results in {args.output_dir}", flush=True)
    results: list[dict | None] = [None] * len(tasks)
    last_note = -math.inf
    for done, (index, result) in enumerate(run_tasks(tasks, args.jobs, stopping.is_set), 1):
        results[index] = result
        if time.monotonic() - last_note >= 10.0 or done == len(tasks):
            last_note = time.monotonic()
            print(f"{done}/{len(tasks)} done after {last_note - started:.0f} s", flush=True)
    if stopping.is_set():
        print("pidoc-identify: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED
    accuracy = [r for r in results if r is not None and "case" in r]
    adaptive = [r for r in results if r is not None and "row" in r]
    text = "\n".join([f"### Identification (pidoc-identify, {args.seeds} seeds from "
                      f"{args.first_seed}, {time.monotonic() - started:.0f} s)",
                      *(accuracy_lines(accuracy, estimators) + cost_lines(accuracy, estimators)
                        if accuracy else []),
                      *(adaptive_lines(adaptive) if adaptive else [])]) + "\n"
    print(text)
    write_whole(args.output_dir / "table.md", lambda path: path.write_text(text))
    write_whole(args.output_dir / "results.json", lambda path: path.write_text(
        to_json({"accuracy": accuracy, "adaptive": adaptive})))
    return ExitCode.OK


if __name__ == "__main__":
    sys.exit(main())
