"""The forced van der Pol circuit x'' - mu (1 - x^2) x' + x = u, simulated as the paper does.

x is the capacitor charge, x' the current (dimensionless, as in the paper). This is the
model every part shares: the offline runs simulate it as the paper's `odeint` call does, and
the simulator node (`pidoc_ros/nodes/sim`) steps the same right-hand side and tolerances.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import odeint

RTOL = 1e-6
ATOL = 1e-10
PAPER_DURATION_S = 30.0
PAPER_SAMPLES = 3000
PAPER_DT = PAPER_DURATION_S / (PAPER_SAMPLES - 1)     # the step of the paper's grid


def paper_time_grid() -> np.ndarray:
    """The paper's sample times, np.linspace(0, 30, 3000)."""
    return np.linspace(0.0, PAPER_DURATION_S, PAPER_SAMPLES)


def vdp_rhs(t: float, state, mu: float, force: float = 0.0) -> list[float]:
    """d/dt (x, x') for the forced circuit; `t` first, as scipy's `ode` wants it. `state` is
    the integrators' array, read as Python floats: the same arithmetic as on numpy's scalars,
    at a fifth of the cost of theirs (LSODA calls this some eight times per simulator step)."""
    x, x_dot = state.tolist()
    return [x_dot, mu * (1.0 - x * x) * x_dot - x + force]


def simulate(mu: float, x0: float, v0: float, t: np.ndarray | None = None):
    """Free (u = 0) trajectory on the time grid `t` (default: the paper's), as (t, x, x')."""
    t = paper_time_grid() if t is None else np.asarray(t, dtype=float)
    states = odeint(vdp_rhs, [x0, v0], t, args=(mu,), tfirst=True, rtol=RTOL, atol=ATOL)
    return t, states[:, 0], states[:, 1]


def add_noise(x: np.ndarray, relative: float, rng: np.random.Generator,
              additive: float = 0.0) -> np.ndarray:
    """x (1 + relative N1) + additive N2: the multiplicative noise of the authors' noisy data
    sets, which vanishes where x does, and a noise in x's own units, which does not. N1 is
    drawn for every point of x, then N2; a standard deviation of 0 draws nothing, so that
    with additive = 0 both the result and the generator's state are relative noise's alone."""
    noisy = np.asarray(x, dtype=float)
    if relative != 0.0:
        noisy = noisy * (1.0 + relative * rng.standard_normal(np.shape(x)))
    if additive != 0.0:
        noisy = noisy + additive * rng.standard_normal(np.shape(x))
    return noisy


def check_mu(mu: float) -> None:
    if not (math.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"mu must be a finite number >= 0 (got {mu})")
