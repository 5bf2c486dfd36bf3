"""Identifying the circuit with the network: the inverse problem of a physics-informed fit.

On one window the network x(t) fits the measured samples under the plant's own equation,
and the equation's unknown coefficient mu_hat is trained beside the weights:

    L = mean (x - x_data)^2 [+ mean (x' - x'_data)^2]  +  w mean R^2
    R = x'' - mu_hat (1 - x^2) x' + x - u

u is the force the samples report (`identification.forcing_at_samples`); the bracketed term
is there when the current is measured (`identify_from = charge_and_current`). The network,
its two paths and the optimiser are PIDOC's (`network`, `training`): the parameter vector is
the weights with mu_hat appended, and the gradient in mu_hat comes from the same autograd
pass as the weights' (the residual is tensor arithmetic over the network's (x, x', x'')).

Unlike PIDOC, which trains as published, the identification trains in float64 with its own
reduction tolerance (`identification_config`): in float32 the loss is resolved to ~1e-7 of
itself, and L-BFGS-B's reduction test (ftol = machine epsilon) stops the first time a step
leaves the float32 loss unchanged, on a plateau that is rounding, not a minimum.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from .config import PidocConfig
from .identification import CHANNELS, RESIDUAL_WEIGHT, Estimate, forcing_at_samples
from .lbfgs import EVALUATION_LIMIT, ITERATION_LIMIT
from .training import TrainResult, WindowFit

PRECISION = "float64"
# scipy stops when a step reduces the loss by <= ftol max(|f|, 1); the identification's
# losses are below 1, so this is a reduction of 1e-8 in one step. On the controlled circuit
# (scripts/network_convergence.py, 25 runs) every run stops on it, within 13 000 iterations,
# at a median error of 0.41%; 1e-7 stopped them after 1100-2700 iterations at 0.55%
REDUCTION_TOLERANCE = 1e-8


def identification_config(cfg: PidocConfig) -> PidocConfig:
    """`cfg` as the identification trains it: in PRECISION, to REDUCTION_TOLERANCE."""
    return cfg.replace(dtype=PRECISION, ftol=REDUCTION_TOLERANCE)


def plain_stop_reason(result: TrainResult, cfg: PidocConfig) -> str:
    """L-BFGS-B's stop reason, with its budgets named as such: a capped run has not
    converged, and its estimate must say so."""
    caps = {ITERATION_LIMIT: f"iteration cap ({cfg.max_iter})",
            EVALUATION_LIMIT: f"evaluation cap ({cfg.max_fun})"}
    return caps.get(result.stop_reason, result.stop_reason)


class IdentifyTerms(NamedTuple):
    data: torch.Tensor
    residual: torch.Tensor
    weight: float

    def total(self) -> torch.Tensor:
        return self.data + self.weight * self.residual

    def as_floats(self) -> dict[str, float]:
        return {"data": float(self.data), "residual": float(self.residual)}


class IdentifyFit(WindowFit):
    """The identification loss on one window (t, x, x', effort) as a function of
    [weights..., mu_hat]; it trains under `identification_config(cfg)`."""

    def __init__(self, cfg: PidocConfig, t, x_data, x_dot_data, effort, *,
                 identify_from: str = CHANNELS[0], mu_initial: float = 1.0,
                 residual_weight: float = RESIDUAL_WEIGHT):
        if identify_from not in CHANNELS:
            raise ValueError(f"identify_from must be one of {', '.join(CHANNELS)} "
                             f"(got {identify_from!r})")
        super().__init__(identification_config(cfg), t, x_data)
        self.identify_from, self.mu_initial = identify_from, float(mu_initial)
        self.residual_weight = float(residual_weight)
        self._u = self._tensor(forcing_at_samples(effort))
        if identify_from == "charge_and_current":
            if not np.all(np.isfinite(x_dot_data)):
                raise ValueError("identify_from = charge_and_current needs a finite current "
                                 "in every sample")
            self._x_dot_data = self._tensor(x_dot_data)

    def initial_parameters(self) -> torch.Tensor:
        theta = self.net.initial_parameters(self.cfg.seed)
        return torch.cat([theta, torch.tensor([self.mu_initial], dtype=theta.dtype)])

    def terms(self, params: torch.Tensor) -> IdentifyTerms:
        params = params.to(**self._on_device)
        x, x_dot, x_ddot = self.net(params[:-1], self._streams)
        mu = params[-1]
        misfit = x - self._x_data
        data = torch.mean(misfit * misfit)
        if self.identify_from == "charge_and_current":
            current_misfit = x_dot - self._x_dot_data
            data = data + torch.mean(current_misfit * current_misfit)
        residual = x_ddot - mu * (1.0 - x * x) * x_dot + x - self._u
        return IdentifyTerms(data, torch.mean(residual * residual), self.residual_weight)

    def loss(self, params: torch.Tensor) -> torch.Tensor:
        return self.terms(params).total()

    def trajectory(self, params: torch.Tensor) -> np.ndarray:
        return super().trajectory(params[:-1])

    def estimate(self, result: TrainResult) -> Estimate:
        """mu_hat of a run, and the RMS of the plant's residual at it (no standard error: the
        fit gives none)."""
        with torch.no_grad():
            residual = float(self.terms(result.theta).residual)
        return Estimate(float(result.theta[-1]), float("nan"), float(np.sqrt(residual)),
                        plain_stop_reason(result, self.cfg), result.train_time_s)
