"""The sweeps behind the identification's three tuned settings (docs/identification.md): the
least-squares filter's window (`savgol_window`), the weak form's test-function support
(`weak_form.SUPPORT_PERIODS`) and the network's residual weight (`residual_weight`).

They run on calibration cases that none of the reported tables use (`pidoc-identify` reports
plant mu 1.5 following 2 sin t, on noise seeds from 10): plant mu 1.0 and 2.0 under feedback
linearisation with a model of 1.3 following 1.5 sin t, noise seeds 100-104, and the free
circuit at mu 1.0 and 2.0 from (1, 0), seeds 100-102, all with Gaussian noise of 5% of 1.5
added to each channel; 3000 samples each, in lock-step (`pidoc_ros.nodes.sim.lockstep`).

    python scripts/identification_sweeps.py              # the filter and the support (seconds)
    python scripts/identification_sweeps.py --weights    # the residual weight (minutes)
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pidoc_ros.cli.identify import NETWORK
from pidoc_ros.core import weak_form
from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.identification import CHANNELS, least_squares_mu
from pidoc_ros.core.inverse import IdentifyFit
from pidoc_ros.core.text import markdown_table
from pidoc_ros.core.training import train
from pidoc_ros.nodes.sim.lockstep import lockstep

NOISE = 0.05 * 1.5
FILTERS = (21, 31, 51, 101, 151)
SUPPORT_FRACTIONS = (0.25, 0.35, 0.5, 0.75, 1.0)
WEIGHTS = (0.01, 0.03, 0.1, 1.0, 10.0)


@dataclass(frozen=True)
class Case:
    mu: float
    seed: int
    controlled: bool

    def loop(self):
        return lockstep(self.mu, 3000, noise_additive=NOISE, noise_current_additive=NOISE,
                        seed=self.seed, amplitude=1.5, mu_model=lambda k, loop: 1.3,
                        law="feedback_linearization" if self.controlled else "off")


CASES = [Case(mu, seed, True) for mu in (1.0, 2.0) for seed in range(100, 105)] + \
        [Case(mu, seed, False) for mu in (1.0, 2.0) for seed in range(100, 103)]
# the network's sweep trains 40 times: on a quarter of the cases
NETWORK_CASES = [case for case in CASES if case.seed in (100, 101)][::2]


def sweep(values, label: Callable, estimate: Callable, cases: list[Case]) -> None:
    """abs(mu_hat - mu) / mu, median and max over `cases`, for each of `values`
    (`estimate(value, loop, identify_from)` gives mu_hat), and the value chosen: the one
    whose worst case over both channel choices is the smallest."""
    loops = [(case.mu, case.loop()) for case in cases]
    rows, worst = [], {}
    for value in values:
        cells = []
        for identify_from in CHANNELS:
            errors = [100 * abs(estimate(value, loop, identify_from) - mu) / mu
                      for mu, loop in loops]
            cells.append(f"{np.median(errors):.3g}% (max {max(errors):.3g}%)")
            worst[value] = max(worst.get(value, 0.0), max(errors))
        rows.append([label(value), *cells])
    print("\n".join(markdown_table(["", *(c.replace("_", " ") for c in CHANNELS)], rows)))
    print(f"smallest worst case: {label(min(worst, key=worst.get))}")


def filter_estimate(window: int, loop, identify_from: str) -> float:
    return least_squares_mu(loop.t, loop.x, loop.x_dot, loop.effort, identify_from, window).mu


def support_estimate(fraction: float, loop, identify_from: str) -> float:
    support = max(weak_form.MIN_SUPPORT_SAMPLES, round(
        fraction * weak_form.dominant_period(loop.t, loop.x) / (loop.t[1] - loop.t[0])))
    return weak_form.weak_form_mu(loop.t, loop.x, loop.x_dot, loop.effort, identify_from,
                                  support).mu


def weight_estimate(weight: float, loop, identify_from: str) -> float:
    cfg = PidocConfig(**NETWORK)
    fit = IdentifyFit(cfg, loop.t, loop.x, loop.x_dot, loop.effort,
                      identify_from=identify_from, residual_weight=weight)
    return fit.estimate(train(fit)).mu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", action="store_true",
                        help="the residual weight instead (40 trainings: minutes)")
    args = parser.parse_args()
    if args.weights:
        sweep(WEIGHTS, lambda w: f"w = {w:g}", weight_estimate, NETWORK_CASES)
        return
    print("least squares' filter window:")
    sweep(FILTERS, lambda w: f"{w} samples", filter_estimate, CASES)
    print("\nthe weak form's support:")
    sweep(SUPPORT_FRACTIONS, lambda f: f"{f:g} period", support_estimate, CASES)


if __name__ == "__main__":
    main()
