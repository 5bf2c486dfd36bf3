"""The forced van der Pol circuit x'' - mu (1 - x^2) x' + x = u, simulated as the paper does.

x is the capacitor charge, x' the current. The batch simulation reproduces the paper's
`odeint` call; the stepper advances the same LSODA integrator one step at a time so a
streaming simulator publishes exactly the samples the batch run would.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import ode, odeint

RTOL = 1e-6
ATOL = 1e-10
PAPER_DURATION_S = 30.0
PAPER_SAMPLES = 3000


def paper_time_grid() -> np.ndarray:
    """The paper's sample times, np.linspace(0, 30, 3000)."""
    return np.linspace(0.0, PAPER_DURATION_S, PAPER_SAMPLES)


def vdp_rhs(t: float, state, mu: float, force: float = 0.0) -> list[float]:
    """d/dt (x, x') for the forced circuit; `t` first, as scipy's `ode` wants it."""
    x, x_dot = state
    return [x_dot, mu * (1.0 - x * x) * x_dot - x + force]


def simulate(mu: float, x0: float, v0: float, t: np.ndarray | None = None):
    """Free (u = 0) trajectory on the time grid `t` (default: the paper's), as (t, x, x')."""
    t = paper_time_grid() if t is None else np.asarray(t, dtype=float)
    states = odeint(vdp_rhs, [x0, v0], t, args=(mu,), tfirst=True, rtol=RTOL, atol=ATOL)
    return t, states[:, 0], states[:, 1]


def add_relative_noise(x: np.ndarray, noise: float, rng: np.random.Generator) -> np.ndarray:
    """x (1 + noise N(0, 1)), the multiplicative noise of the authors' noisy data sets."""
    if noise == 0.0:
        return np.asarray(x, dtype=float)
    return x * (1.0 + noise * rng.standard_normal(np.shape(x)))


class VdpStepper:
    """Advances the circuit step by step under a piecewise-constant force.

    The integrator keeps its state between steps while nothing changes, so with u = 0 the
    samples are those of `simulate` on the same grid. A change of force or of mu is a
    discontinuity of the right-hand side: the integrator restarts from the current state.
    """

    def __init__(self, mu: float, x0: float, v0: float, t0: float = 0.0):
        _check_mu(mu)
        self._mu = float(mu)
        self._force = 0.0
        self._solver = ode(vdp_rhs).set_integrator("lsoda", rtol=RTOL, atol=ATOL)
        self._restart(np.array([x0, v0], dtype=float), float(t0))

    @property
    def t(self) -> float:
        return float(self._solver.t)

    @property
    def state(self) -> tuple[float, float]:
        x, x_dot = self._solver.y
        return float(x), float(x_dot)

    @property
    def mu(self) -> float:
        return self._mu

    @mu.setter
    def mu(self, value: float) -> None:
        _check_mu(value)
        if value != self._mu:
            self._mu = float(value)
            self._restart(self._solver.y.copy(), self.t)

    def advance_to(self, t_end: float, force: float = 0.0) -> tuple[float, float, float]:
        """Integrate from t to `t_end` holding the force constant; return (t, x, x').

        Taking the end time rather than a step keeps a long run on its grid k * dt
        instead of accumulating rounding in t += dt.
        """
        if not t_end > self.t:
            raise ValueError(f"t_end must be after the current time {self.t} (got {t_end})")
        if not math.isfinite(force):
            raise ValueError(f"force must be finite (got {force})")
        if force != self._force:
            self._force = float(force)
            self._restart(self._solver.y.copy(), self.t)
        self._solver.integrate(t_end)
        if not self._solver.successful():
            raise RuntimeError(
                f"LSODA failed at t = {self.t:.6g} s (return code {self._solver.get_return_code()})")
        return (self.t, *self.state)

    def _restart(self, state: np.ndarray, t: float) -> None:
        self._solver.set_initial_value(state, t).set_f_params(self._mu, self._force)


def _check_mu(mu: float) -> None:
    if not (math.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"mu must be a finite number >= 0 (got {mu})")
