"""`pidoc-demo --adaptive`: the controller learns the circuit from pidoc's identification,
window by window.

One episode of `--windows` windows of `--window` samples, in lock-step: vdp_sim (the plant's
mu is `--mu`), pidoc identifying each window (objective = identify), and vdp_controller
(feedback linearisation following Lam sin t) taking its mu from pidoc/model (`--mu-source`),
`--mu-model` until the first estimate. The controller holds its answer to each window's last
sample until that window's model has come, so the run repeats however long the training
takes. Prints one row per window, with both estimators' mu beside the plant's error.
"""
from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

from pidoc_ros.core.identification import ESTIMATORS
from pidoc_ros.core.text import cell, markdown_row, markdown_table
from pidoc_ros.ros import tables

from .episodes import MODEL_WAIT_S, LoopSpec, finish, run_loop, window_figures
from .processes import Child
from .progress import TrainingProgress
from .refusals import ADAPTIVE_RUN, SUMMARY

HEADER = ["window", "t (s)", "network's mu_hat", "least squares' mu_hat", "weak form's mu_hat",
          "output error's mu_hat", "mu_model in force", "plant RMSE vs Lam sin t / Lam",
          "on the true state / Lam"]


def adaptive_spec(sim: dict, pidoc: dict, controller: dict, args: argparse.Namespace,
                  recorder: Child) -> LoopSpec:
    """The demo's graph with pidoc identifying and the controller adapting."""
    samples = args.window * args.windows
    return LoopSpec(
        {**sim, "lockstep": True, "lockstep_timeout": MODEL_WAIT_S},
        {**controller, "reference": "desired", "amplitude": args.amplitude,
         "mu_source": args.mu_source, "wait_for_model": args.window,
         "model_wait_timeout": MODEL_WAIT_S},
        samples, pidoc={**pidoc, "objective": "identify", "hop": args.window,
                        "identify_from": args.identify_from},
        recorder=recorder)


def models_in_force(taken: dict[int, float], windows: int, mu_model: float) -> list[float]:
    """The mu the controller used in each window, as its status said when it took each
    window's estimate (`taken`: window -> mu_model): mu_model until the first, then the
    latest taken before the window (each window's model is in force from the window after)."""
    in_force, mu = [], mu_model
    for index in range(windows):
        in_force.append(mu)
        mu = taken.get(index, mu)
    return in_force


def run_adaptive(spec: LoopSpec, args: argparse.Namespace, out: Path, domain: int,
                 stopping: threading.Event) -> int:
    print(f"pidoc-demo --adaptive: domain {domain}, plant mu = {spec.sim['mu']:g}, "
          f"mu_model {args.mu_model:g} until pidoc's first {args.mu_source} estimate, "
          f"{args.windows} windows of {args.window} samples identified from the "
          f"{args.identify_from.replace('_', ' ')}; logs in {out / 'logs'}", flush=True)
    started = time.monotonic()
    run = run_loop(spec, out, domain, stopping.is_set,
                   progress=TrainingProgress(args.window))
    codes = {c.name: c.exit_code for c in run.kids}
    rows = []
    if run.episodes:
        figures = window_figures(run.episodes[0], args.window, spec, args.amplitude)[:-1]
        in_force = models_in_force(run.taken_models, len(figures), args.mu_model)
        print("\n" + "\n".join(markdown_table(HEADER, [])))
        for window, mu in zip(figures, in_force):
            model = run.models.get(window["window"], {})
            rows.append({**window, "mu_model_in_force": mu, "model": model})
            print(markdown_row([
                str(window["window"]), f"{window['t_start_s']:.1f}-{window['t_end_s']:.1f}",
                *(cell(model.get(tables.MODEL_ESTIMATES[name]), ".5g") for name in ESTIMATORS),
                f"{mu:.5g}", cell(100 * window["plant_rmse_x"] / args.amplitude, ".3g") + "%",
                cell(100 * window["true_plant_rmse_x"] / args.amplitude, ".3g") + "%"]))
    print(f"\nexit codes: {codes}; {run.outcome} after {time.monotonic() - started:.1f} s")
    return finish(run, spec, out, stopping.is_set(), {"run": ADAPTIVE_RUN, "windows": rows},
                  f"{SUMMARY} in")
