"""`pidoc-demo --closed-loop`: PIDOC's trajectory applied to the circuit, episode by episode.

Episode 0 runs the free plant from I for one window and PIDOC trains on it; each later
episode resets vdp_sim and vdp_controller follows the trajectory trained on the episode
before, while PIDOC trains on the new one. Per episode it prints the plant against Lam sin t
and against the reference it followed, the force, and then, in columns of their own, the
training on this episode's samples, whose trajectory the next episode follows; it writes
closed_loop.png (phase portraits, x(t), u(t) per episode) and summary.json.
"""
from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

from pidoc_ros.core.text import cell

from .episodes import Episode, LoopSpec, finish, run_loop
from .progress import TrainingProgress
from .refusals import CLOSED_LOOP_RUN

HEADER = ("| episode | the plant follows | plant RMSE vs Lam sin t | / Lam | max abs e | RMSE vs "
          "reference | effort RMS / max, whole episode | commands missed | trained on this "
          "episode, for the next: iterations | loss | train (s) | trajectory rmse_x |")


def episode_row(episode: Episode, amplitude: float) -> str:
    figures = episode.figures(amplitude)
    training = episode.training or {}
    control = (episode.monitor or {}).get("control", {})
    rmse = figures["plant_rmse_x"]
    reference = "nothing (free plant)" if episode.index == 0 else \
        f"the trajectory trained on episode {episode.index - 1}"
    return (f"| {episode.index} | {reference} | {rmse:.4g} | {100 * rmse / amplitude:.3g}% "
            f"| {figures['plant_max_abs_error']:.3g} "
            f"| {cell(figures['plant_reference_rmse_x'], '.3g')} "
            f"| {figures['effort_rms']:.3g} / {figures['effort_max']:.3g} "
            f"| {figures['commands_missed']} "
            f"| {cell(training.get('iterations'), '.0f')} | {cell(training.get('loss'), '.5g')} "
            f"| {cell(training.get('train_time_s'), '.2f')} "
            f"| {cell(control.get('rmse_x'), '.4g')} |")


def run_closed_loop(spec: LoopSpec, args: argparse.Namespace, out: Path, domain: int,
                    stopping: threading.Event) -> int:
    print(f"pidoc-demo --closed-loop: domain {domain}, episode 0 free and {args.episodes} "
          f"controlled, {args.window} samples each, {args.law}, "
          f"{'lock-step' if args.lockstep else 'no lock-step'} at real_time_factor "
          f"{args.real_time_factor}; logs in {out / 'logs'}")
    print(f"\n{HEADER}\n" + "|---" * (HEADER.count("|") - 1) + "|", flush=True)
    started = time.monotonic()
    run = run_loop(spec, out, domain, stopping.is_set,
                   lambda episode: print(episode_row(episode, args.amplitude), flush=True),
                   TrainingProgress(args.window))
    codes = {c.name: c.exit_code for c in run.kids}
    print(f"\nexit codes: {codes}; {run.outcome} after {time.monotonic() - started:.1f} s")
    if run.episodes:
        from pidoc_ros.plots import plot_episodes

        plot_episodes(out / "closed_loop.png",
                      [(f"episode {e.index}" + (" (free)" if e.index == 0 else ""), e.t, e.x,
                        e.x_dot, e.effort) for e in run.episodes],
                      args.amplitude, title="the plant, episode by episode: episode 0 free, "
                      "then each following the trajectory\nPIDOC trained on the one before")
    return finish(run, spec, out, stopping.is_set(), {
        "run": CLOSED_LOOP_RUN, "episodes": [{**e.figures(args.amplitude), "training": e.training,
                      "trajectory": (e.monitor or {}).get("control")} for e in run.episodes]},
        "figures and reports (closed_loop.png, window_NNNN.png, summary.json)")

