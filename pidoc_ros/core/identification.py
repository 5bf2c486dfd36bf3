"""Identifying the circuit's mu from one window: the textbook estimator, and what it shares
with the physics-informed one (`inverse`).

The circuit x'' - mu (1 - x^2) x' + x = u is linear in mu: with y = x'' + x - u and
phi = (1 - x^2) x', y = mu phi, and least squares gives mu = <phi, y> / <phi, phi>. What the
measurement lacks comes from Savitzky-Golay filters (local cubic fits over `savgol_window`
samples): x'' from the measured current, or, with the charge alone, x' and x'' from the
charge. This is what a control engineer does by hand, and the baseline the network must beat.

Kept free of torch, so that the nodes' parameter tables can read its defaults.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CHANNELS = ("charge_and_current", "charge")
# the network, then the textbook baselines (`baselines`), each published under its name
ESTIMATORS = ("pinn", "least_squares", "weak_form", "output_error")
BASELINES = ESTIMATORS[1:]
ESTIMATOR_NAMES = {"pinn": "network", "least_squares": "least squares",
                   "weak_form": "weak form", "output_error": "output error"}
# The tuned settings, each the value with the smallest worst case on calibration cases that
# no reported table uses (scripts/identification_sweeps.py, docs/identification.md).
# Least squares' filter: 51 samples (0.5 s at the paper's dt). A wider one smooths noise
# better but bends its cubics round the circuit's sharp turns.
SAVGOL_WINDOW = 51
SAVGOL_ORDER = 3
# the plant's residual against the data term in the network's loss
RESIDUAL_WEIGHT = 1.0


@dataclass(frozen=True)
class IdentifySettings:
    """How a window is identified (the pidoc node's parameters of the same names)."""
    identify_from: str = CHANNELS[0]
    mu_initial: float = 1.0
    residual_weight: float = RESIDUAL_WEIGHT
    savgol_window: int = SAVGOL_WINDOW
    estimators: tuple[str, ...] = ESTIMATORS
    weak_form_support: int = 0               # samples; 0 = the rule of `weak_form`
    output_error_segments: int = 1           # multiple shooting's segments; 1 = single


def parse_estimators(text: str) -> tuple[str, ...]:
    """`all`, or estimators' names separated by commas, in ESTIMATORS' order (ValueError)."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    if names == ["all"]:
        return ESTIMATORS
    unknown = [name for name in names if name not in ESTIMATORS]
    if unknown or not names:
        raise ValueError(f"estimators must be all, or some of {', '.join(ESTIMATORS)} "
                         f"separated by commas (got {text!r})")
    return tuple(name for name in ESTIMATORS if name in names)


@dataclass(frozen=True)
class Estimate:
    mu: float
    standard_error: float      # of mu, one sigma; nan where it would not hold (`fit_linear_in_mu`)
    residual_rms: float        # RMS of the plant's residual at the estimate (each says which)
    stop_reason: str           # why the estimator stopped: its optimiser's word, or "solved"
    seconds: float = math.nan  # what it took on this window


def check_channel(identify_from: str) -> None:
    if identify_from not in CHANNELS:
        raise ValueError(f"identify_from must be one of {', '.join(CHANNELS)} "
                         f"(got {identify_from!r})")


def check_effort(effort) -> np.ndarray:
    """The samples' efforts as floats; a window with a sample that carries none is refused,
    since taking its force as 0 would bias every estimate silently."""
    effort = np.asarray(effort, dtype=float)
    missing = int(np.count_nonzero(~np.isfinite(effort[1:])))
    if missing:
        raise ValueError(f"{missing} samples of the window carry no force (effort): the "
                         "plant cannot be identified without the force applied to it")
    return effort


def forcing_at_samples(effort) -> np.ndarray:
    """u at each sample time from the samples' efforts. Sample k reports the force held over
    the step that ended at it, so u jumps at every sample; the mean of the two steps either
    side is what a smooth fit through the sample sees. The first and the last sample have
    one step inside the window: the first's own effort is the force before the window."""
    effort = check_effort(effort)
    u = effort.copy()
    u[1:-1] = 0.5 * (effort[1:-1] + effort[2:])
    u[0] = effort[1] if effort.size > 1 else 0.0
    return u


def least_squares_mu(t, x, x_dot, effort, identify_from: str = CHANNELS[0],
                     savgol_window: int = SAVGOL_WINDOW) -> Estimate:
    """mu by least squares over one window of samples (t, x, x', effort); x' is not read
    with `identify_from = charge`. The filters take the median spacing as the grid's; the
    half-window at each end, where they extrapolate, is left out of the regression."""
    t, x, x_dot = (np.asarray(a, dtype=float) for a in (t, x, x_dot))
    check_channel(identify_from)
    if savgol_window < 5 or savgol_window % 2 == 0:
        raise ValueError(f"savgol_window must be odd and >= 5 (got {savgol_window})")
    if t.size < 2 * savgol_window:
        raise ValueError(f"least squares needs at least 2 x savgol_window = "
                         f"{2 * savgol_window} samples (got {t.size})")
    # here, not at the top: scipy.signal takes ~2 s to import, which every pidoc node's
    # start-up would pay, identifying or not
    from scipy.signal import savgol_filter

    spacing = float(np.median(np.diff(t)))
    u = forcing_at_samples(effort)

    def smoothed(signal, derivative):
        return savgol_filter(signal, savgol_window, SAVGOL_ORDER, deriv=derivative,
                             delta=spacing)

    if identify_from == "charge":
        position, velocity, acceleration = (smoothed(x, k) for k in range(3))
    else:
        position, velocity, acceleration = smoothed(x, 0), smoothed(x_dot, 0), smoothed(x_dot, 1)
    inner = slice(savgol_window // 2, t.size - savgol_window // 2)
    phi = ((1.0 - position * position) * velocity)[inner]
    y = (acceleration + position - u)[inner]
    mu, residual = fit_linear_in_mu(phi, y)
    return Estimate(mu, math.nan, float(np.sqrt(np.mean(residual ** 2))), "solved")


def fit_linear_in_mu(regressor: np.ndarray, target: np.ndarray) -> tuple[float, np.ndarray]:
    """target = mu regressor by least squares: mu and the residuals. No standard error: the
    noise sits inside the regressor (its derivatives, or x^3), so the estimate's error is a
    bias that the residuals' spread does not show (docs/identification.md measures it)."""
    gram = float(regressor @ regressor)
    if not gram > 0.0:
        raise ValueError("the window does not excite the damping term (1 - x^2) x': "
                         "mu cannot be identified from it")
    mu = float(regressor @ target) / gram
    residual = target - mu * regressor
    return mu, residual
