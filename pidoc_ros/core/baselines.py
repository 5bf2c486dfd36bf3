"""The textbook estimators of a window, side by side: least squares, the weak form and output
error, each on the same samples as the network, none waiting for it.

Output error starts from the weak form's estimate where there is one: the weak form costs
milliseconds and lands within a few per cent, where a replay from a poor mu can settle in a
wrong minimum of a long window (a free oscillator's period depends on mu).
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

from .identification import Estimate, IdentifySettings, least_squares_mu
from .output_error import output_error_mu
from .weak_form import weak_form_mu


def timed(estimator: Callable[[], Estimate]) -> Estimate | str:
    """The estimate with the seconds it took, or why the estimator gave none."""
    started = time.perf_counter()
    try:
        estimate = estimator()
    except Exception as error:           # whatever one estimator does, the others still run
        return f"{type(error).__name__}: {error}"
    if not math.isfinite(estimate.mu):
        return f"diverged to mu = {estimate.mu} ({estimate.stop_reason})"
    return dataclasses.replace(estimate, seconds=time.perf_counter() - started)


def baseline_estimates(t, x, x_dot, effort, settings: IdentifySettings
                       ) -> dict[str, Estimate | str]:
    """Each baseline among `settings.estimators`: its estimate, or why it gave none."""
    wanted = settings.estimators
    results: dict[str, Estimate | str] = {}
    if "least_squares" in wanted:
        results["least_squares"] = timed(lambda: least_squares_mu(
            t, x, x_dot, effort, settings.identify_from, settings.savgol_window))
    if {"weak_form", "output_error"} & set(wanted):
        weak = timed(lambda: weak_form_mu(t, x, x_dot, effort, settings.identify_from,
                                          settings.weak_form_support or None))
        if "weak_form" in wanted:
            results["weak_form"] = weak
    if "output_error" in wanted:
        mu_start = weak.mu if isinstance(weak, Estimate) else settings.mu_initial
        results["output_error"] = timed(lambda: output_error_mu(
            t, x, x_dot, effort, settings.identify_from, mu_start,
            settings.output_error_segments))
    return results
