"""Control laws that make the circuit x'' - mu (1 - x^2) x' + x = u follow a reference r(t).

With e = r - x and mu_hat the model's mu (`mu_model`):

    off                      u = 0
    feedforward              u = r'' - mu_hat (1 - r^2) r' + r        (inverse dynamics of r)
    pd                       u = kp e + kd e'
    ff_pd                    feedforward + pd
    feedback_linearization   u = r'' - mu_hat (1 - x^2) x' + x + kp e + kd e'

On the exact model (mu_hat = mu) feedback linearisation leaves the error dynamics
e'' + kd e' + kp e = 0: the default gains (kp = 25, kd = 10) make them critically damped at
5 rad/s, so an initial error decays as (e0 + (e0' + 5 e0) t) exp(-5 t). `u_max` > 0 saturates
|u|. The references: `desired` is x_D = amplitude sin t; a trajectory (PIDOC's output) is
interpolated from its points, and outside their time span there is no reference.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class Reference(NamedTuple):
    r: float
    r_dot: float
    r_ddot: float


@dataclass(frozen=True)
class Gains:
    kp: float = 25.0
    kd: float = 10.0
    mu_model: float = 1.0
    u_max: float = 0.0               # 0: no limit


def _feedforward(ref: Reference, x: float, x_dot: float, gains: Gains) -> float:
    return ref.r_ddot - gains.mu_model * (1.0 - ref.r * ref.r) * ref.r_dot + ref.r


def _pd(ref: Reference, x: float, x_dot: float, gains: Gains) -> float:
    return gains.kp * (ref.r - x) + gains.kd * (ref.r_dot - x_dot)


def _feedback_linearization(ref: Reference, x: float, x_dot: float, gains: Gains) -> float:
    return (ref.r_ddot - gains.mu_model * (1.0 - x * x) * x_dot + x
            + _pd(ref, x, x_dot, gains))


LAWS: dict[str, Callable[[Reference, float, float, Gains], float]] = {
    "off": lambda ref, x, x_dot, gains: 0.0,
    "feedforward": _feedforward,
    "pd": _pd,
    "ff_pd": lambda ref, x, x_dot, gains: (_feedforward(ref, x, x_dot, gains)
                                           + _pd(ref, x, x_dot, gains)),
    "feedback_linearization": _feedback_linearization,
}


def control(law: str, ref: Reference, x: float, x_dot: float,
            gains: Gains) -> tuple[float, bool]:
    """The force u for state (x, x') and reference `ref`, and whether it was saturated."""
    u = LAWS[law](ref, x, x_dot, gains)
    if gains.u_max > 0.0 and abs(u) > gains.u_max:
        return math.copysign(gains.u_max, u), True
    return u, False


def desired_reference(t: float, amplitude: float) -> Reference:
    """x_D = amplitude sin t and its derivatives: the deterministic baseline's reference."""
    return Reference(amplitude * math.sin(t), amplitude * math.cos(t), -amplitude * math.sin(t))


class TrajectoryReference:
    """A trajectory's (x, x', x'') at its points' times, linearly interpolated between them
    (exact at the points, which lie on the samples' grid); None outside its span."""

    def __init__(self, t, positions, velocities, accelerations):
        self.t = np.asarray(t, dtype=float)
        self._values = np.array([positions, velocities, accelerations], dtype=float)
        if self.t.ndim != 1 or self.t.size < 1 or self._values.shape != (3, self.t.size):
            raise ValueError(f"a trajectory needs one time and (x, x', x'') per point (got "
                             f"{self.t.shape} times and {self._values.shape} values)")
        if not np.all(np.diff(self.t) > 0):
            raise ValueError("trajectory times must be strictly increasing")
        if not np.all(np.isfinite(self._values)):
            raise ValueError("trajectory values must be finite")

    def at(self, t: float, tolerance: float = 1e-9) -> Reference | None:
        if not self.t[0] - tolerance <= t <= self.t[-1] + tolerance:
            return None
        return Reference(*(float(np.interp(t, self.t, row)) for row in self._values))


def model_problem(mu: float, limit: float) -> str | None:
    """Why an identified mu is refused as the controller's model: not finite, negative, or
    beyond `limit` (no circuit the controller was built for)."""
    if not math.isfinite(mu):
        return "not_finite"
    if mu < 0.0:
        return "negative"
    return "beyond_limit" if mu > limit else None
