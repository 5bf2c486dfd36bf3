"""How well a trajectory follows x_D = Lam sin t, by the figures that docs/graph.md defines.

`paper_error_as_published` and `abs_mean_rel_error` are the paper's |E| (the latter as
written, the former as its printed values were really computed); neither says much about
control quality, which the RMSEs, amplitude, radius, period and phase lag do.
"""
from __future__ import annotations

import math

import numpy as np

from .desired import desired_trajectory

REL_ERROR_GUARD = 1e-3      # |x_D| below this fraction of Lam is left out of |E|


def trajectory_metrics(t, x, x_dot, x_ddot, amplitude: float) -> dict[str, float]:
    """All figures for one trajectory on its sample times; x_ddot may be None (then NaN)."""
    t, x, x_dot = (np.asarray(a, dtype=float) for a in (t, x, x_dot))
    x_desired, x_dot_desired, x_ddot_desired = desired_trajectory(t, amplitude)
    late = t >= t[0] + (t[-1] - t[0]) / 3.0
    keep = np.abs(x_desired) >= REL_ERROR_GUARD * amplitude
    return {
        "abs_mean_rel_error": float(abs(np.mean((x[keep] - x_desired[keep]) / x_desired[keep]))),
        "paper_error_as_published": paper_error_as_published(x, x_desired, amplitude),
        "rmse_x": _rmse(x, x_desired),
        "rmse_xdot": _rmse(x_dot, x_dot_desired),
        "rmse_xddot": math.nan if x_ddot is None
        else _rmse(np.asarray(x_ddot, float), x_ddot_desired),
        "amplitude": float((x[late].max() - x[late].min()) / 2.0),
        "radius_mean": float(np.mean(np.hypot(x[late], x_dot[late]))),
        "period_s": period(t[late], x[late]),
        "phase_lag_s": phase_lag(t, x),
    }


def plant_tracking(t, x, effort, amplitude: float, reference=None) -> dict[str, float]:
    """How the plant itself follows x_D, for the closed loop: after its first period
    (t >= 2 pi of the episode, once a controller has pulled it in) the RMSE and the largest
    error, the RMSE against the reference the controller was following (`reference`, NaN
    where none was in force), and the force it took over the whole window. NaN where there is
    nothing to measure."""
    t, x, effort = (np.asarray(a, dtype=float) for a in (t, x, effort))
    late = t >= 2.0 * math.pi
    error = x[late] - amplitude * np.sin(t[late])
    reference = np.full_like(x, math.nan) if reference is None \
        else np.asarray(reference, dtype=float)
    in_force = late & np.isfinite(reference)
    return {
        "plant_rmse_x": _rmse(error, 0.0) if error.size else math.nan,
        "plant_max_abs_error": float(np.max(np.abs(error))) if error.size else math.nan,
        "plant_reference_rmse_x": _rmse(x[in_force], reference[in_force]) if in_force.any()
        else math.nan,
        "effort_rms": _rmse(effort, 0.0) if effort.size else math.nan,
        "effort_max": float(np.max(np.abs(effort))) if effort.size else math.nan,
    }


def paper_error_as_published(x, x_reference, amplitude: float) -> float:
    """mean |x - x_ref| / Lam / N: the paper's printed |E| (one value in an N-long zero vector)."""
    x = np.asarray(x, dtype=float)
    return float(np.mean(np.abs(x - x_reference)) / amplitude / x.size)


def period(t, x) -> float:
    """Mean spacing of the upward zero crossings (interpolated); NaN with fewer than two."""
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    rising = np.flatnonzero((x[:-1] < 0.0) & (x[1:] >= 0.0))
    if rising.size < 2:
        return math.nan
    crossings = t[rising] - x[rising] * (t[rising + 1] - t[rising]) / (x[rising + 1] - x[rising])
    return float(np.mean(np.diff(crossings)))


def phase_lag(t, x) -> float:
    """The shift s in [-pi, pi] that maximises the normalised cross-correlation of x(t) with
    sin(t - s); positive when x lags behind x_D.

    The best-correlated shifted sine is the direction of x's least-squares projection on
    span{sin t, cos t}, so the lag comes in closed form, on any window and spacing.
    """
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    basis = np.column_stack([np.sin(t), np.cos(t)])
    (a, b), *_ = np.linalg.lstsq(basis, x, rcond=None)
    # a sin t + b cos t = R sin(t - s) with R cos s = a, R sin s = -b
    return float(math.atan2(-b, a))


def _rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - b) ** 2)))
