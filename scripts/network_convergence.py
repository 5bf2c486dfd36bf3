"""Whether the identifying network's L-BFGS-B stops because it converged, on the data of
pidoc-compare's identification rows: one window of 3000 samples of the plant mu = 1.5 under
feedback linearisation (mu_model 1) following 2 sin t, in lock-step
(`pidoc_ros.nodes.sim.lockstep`), fitted by the network of those rows (3 layers of 30,
`compare.IDENTIFY`).

    OMP_NUM_THREADS=1 python scripts/network_convergence.py            # 5 seeds x 5 cases
    python scripts/network_convergence.py --seeds 0 1 --cases both_0   # a few

Per run: mu_hat, its error, the iterations, L-BFGS-B's stop reason and the seconds; then
per stop reason the count, and the runs that stopped more than 3x the median error away.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from pidoc_ros.cli.compare import IDENTIFY, NETWORK_SETTINGS
from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.inverse import IdentifyFit
from pidoc_ros.core.text import markdown_row, markdown_table
from pidoc_ros.core.training import train
from pidoc_ros.nodes.sim.lockstep import lockstep

MU = 1.5
SAMPLES = 3000
# name -> (identify_from, relative noise on both channels)
CASES = {"both_0": ("charge_and_current", 0.0), "both_1": ("charge_and_current", 0.01),
         "both_5": ("charge_and_current", 0.05), "charge_0": ("charge", 0.0),
         "charge_5": ("charge", 0.05)}
IDENTIFY_MAX_ITER = next(s.default for s in NETWORK_SETTINGS if s.name == "identify_max_iter")
FAR_FROM_MEDIAN = 3.0


def run(case: str, seed: int, cfg: PidocConfig, samples: int) -> dict:
    identify_from, noise = CASES[case]
    loop = lockstep(MU, samples=samples, noise=noise, noise_current=noise, seed=seed)
    fit = IdentifyFit(cfg.replace(seed=seed), loop.t, loop.x, loop.x_dot, loop.effort,
                      identify_from=identify_from)
    started = time.perf_counter()
    result = train(fit)
    seconds = time.perf_counter() - started
    estimate = fit.estimate(result)
    return {"case": case, "seed": seed, "mu": estimate.mu,
            "error": 100 * abs(estimate.mu - MU) / MU, "iterations": result.iterations,
            "stop": estimate.stop_reason, "seconds": seconds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(5)))
    parser.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    parser.add_argument("--samples", type=int, default=SAMPLES,
                        help="samples in the window (the learning rows' windows: 1000)")
    parser.add_argument("--max-iter", type=int, default=IDENTIFY_MAX_ITER)
    args = parser.parse_args()
    cfg = PidocConfig(layers=IDENTIFY["layers"], neurons=IDENTIFY["neurons"],
                      max_iter=args.max_iter, threads=1)
    print("\n".join(markdown_table(["case", "seed", "mu_hat", "error", "iterations",
                                    "stop reason", "s"], [])), flush=True)
    runs = []
    for case in args.cases:
        for seed in args.seeds:
            runs.append(run(case, seed, cfg, args.samples))
            r = runs[-1]
            print(markdown_row([r["case"], str(r["seed"]), f"{r['mu']:.4f}",
                                f"{r['error']:.3g}%", str(r["iterations"]), r["stop"],
                                f"{r['seconds']:.1f}"]), flush=True)
    median = float(np.median([r["error"] for r in runs]))
    far = [r for r in runs if r["error"] > FAR_FROM_MEDIAN * median]
    print(f"\n{len(runs)} runs, median error {median:.3g}%, "
          f"{np.mean([r['seconds'] for r in runs]):.1f} s per run")
    for stop in sorted({r["stop"] for r in runs}):
        print(f"  {sum(r['stop'] == stop for r in runs)} x {stop}")
    print(f"  {len(far)} more than {FAR_FROM_MEDIAN:g}x the median error away: "
          + ", ".join(f"{r['case']} seed {r['seed']} ({r['error']:.3g}%, {r['iterations']} "
                      f"iterations)" for r in far))


if __name__ == "__main__":
    main()
