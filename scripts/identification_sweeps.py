"""The sweeps behind two defaults of the identification (docs/identification.md): the
least-squares filter's window (`savgol_window`) and the network's residual weight
(`residual_weight`), on the data of pidoc-compare's identification rows: one window of 3000
samples of the plant mu = 1.5 under feedback linearisation (mu_model 1) following 2 sin t,
in lock-step, reproduced in one process (`sim_node.lockstep`).

    python scripts/identification_sweeps.py            # the filter windows (seconds)
    python scripts/identification_sweeps.py --weights  # and the residual weights (minutes)
    python scripts/identification_sweeps.py --weak-form  # the weak form's support (seconds)

The weak form's support is chosen on calibration cases that none of the reported tables use:
noise seeds 100-104, plant mu 1.0 and 2.0 under a model of 1.3 following 1.5 sin t, and the
free circuit at mu 1.0 and 2.0, all at 5% noise.
"""
from __future__ import annotations

import argparse

import numpy as np

from pidoc_ros.core import weak_form
from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.identification import CHANNELS, least_squares_mu
from pidoc_ros.core.inverse import IdentifyFit
from pidoc_ros.core.plant import add_noise, simulate
from pidoc_ros.core.text import markdown_row, markdown_table
from pidoc_ros.core.training import train
from sim_node.lockstep import lockstep

MU = 1.5
NOISES = (0.0, 0.01, 0.05)
FILTERS = (31, 51, 101, 151, 201)
WEIGHTS = (0.01, 0.03, 0.1, 1.0, 10.0)


def error(mu: float) -> str:
    return f"{100 * abs(mu - MU) / MU:.3g}%"


def spread(errors: list[float]) -> str:
    median = f"{np.median(errors):.3g}%"
    return median if len(errors) == 1 else f"{median} ({min(errors):.2g}-{max(errors):.2g})"


def filter_sweep() -> None:
    print("\n".join(markdown_table(["measured", "noise", *(f"{w} samples" for w in FILTERS)],
                                   [])))
    for channels in CHANNELS:
        for noise in NOISES:
            errors = {w: [] for w in FILTERS}
            for seed in range(5 if noise else 1):
                loop = lockstep(MU, noise=noise, noise_current=noise, seed=seed)
                for w in FILTERS:
                    mu = least_squares_mu(loop.t, loop.x, loop.x_dot, loop.effort, channels, w).mu
                    errors[w].append(100 * abs(mu - MU) / MU)
            print(markdown_row([channels.replace("_", " "), f"{100 * noise:g}%",
                                *(spread(e) for e in errors.values())]))
    print("\nthe free circuit, 3000 clean samples over 30 s:\n")
    t, x, v = simulate(MU, 1.0, 0.0)
    for channels in CHANNELS:
        print(markdown_row([channels.replace("_", " "), *(
            error(least_squares_mu(t, x, v, np.zeros_like(t), channels, w).mu)
            for w in FILTERS[:4])]))


def weight_sweep() -> None:
    cfg = PidocConfig(layers=3, neurons=30, max_iter=1500, threads=1)
    print("\n" + "\n".join(markdown_table(["measured, noise", *(f"w = {w:g}" for w in WEIGHTS)],
                                          [])))
    for noise in NOISES:
        loop = lockstep(MU, noise=noise, noise_current=noise)
        for channels in CHANNELS:
            cells = []
            for weight in WEIGHTS:
                fit = IdentifyFit(cfg, loop.t, loop.x, loop.x_dot, loop.effort,
                                  identify_from=channels, residual_weight=weight)
                cells.append(error(fit.estimate(train(fit)).mu))
            print(markdown_row([f"{channels.replace('_', ' ')}, {100 * noise:g}%", *cells]),
                  flush=True)


SUPPORT_FRACTIONS = (0.25, 0.35, 0.5, 0.75, 1.0)


def calibration_cases() -> list[tuple]:
    """(mu, t, x, x', effort) of the weak form's calibration windows (the docstring's)."""
    cases = []
    for mu in (1.0, 2.0):
        for seed in range(100, 105):
            loop = lockstep(mu, 3000, noise=0.05, noise_current=0.05, seed=seed,
                            amplitude=1.5, mu_model=lambda k, loop: 1.3)
            cases.append((mu, loop.t, loop.x, loop.x_dot, loop.effort))
        t, x, v = simulate(mu, 1.0, 0.0)
        for seed in range(100, 103):
            rng = np.random.default_rng(seed)
            cases.append((mu, t, add_noise(x, 0.05, rng),
                          add_noise(v, 0.05, rng), np.zeros_like(t)))
    return cases


def support_sweep() -> None:
    """The weak form's error, median and max over the calibration cases, against its support
    as a fraction of the charge's dominant period."""
    cases = calibration_cases()
    rows = []
    for fraction in SUPPORT_FRACTIONS:
        cells = []
        for identify_from in CHANNELS:
            errors = []
            for mu, t, x, x_dot, effort in cases:
                support = max(weak_form.MIN_SUPPORT_SAMPLES,
                              round(fraction * weak_form.dominant_period(t, x) / (t[1] - t[0])))
                estimate = weak_form.weak_form_mu(t, x, x_dot, effort, identify_from, support)
                errors.append(100 * abs(estimate.mu - mu) / mu)
            cells.append(f"{np.median(errors):.3g}% (max {max(errors):.3g}%)")
        rows.append([f"{fraction:g} period", *cells])
    print("\n".join(markdown_table(["support", *(c.replace("_", " ") for c in CHANNELS)],
                                   rows)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", action="store_true",
                        help="also the residual weights (30 trainings: minutes)")
    parser.add_argument("--weak-form", action="store_true",
                        help="the weak form's support on the calibration cases instead")
    args = parser.parse_args()
    if args.weak_form:
        support_sweep()
        return
    filter_sweep()
    if args.weights:
        weight_sweep()


if __name__ == "__main__":
    main()
