"""The circuit as the simulator steps it: LSODA advanced one step at a time under a
piecewise-constant force, so that a streaming simulator publishes exactly the samples of the
batch run (`pidoc_ros.core.plant.simulate`) while the force is zero."""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import ode

from pidoc_ros.core.plant import ATOL, RTOL, check_mu, vdp_rhs


class VdpStepper:
    """Advances the circuit step by step under a piecewise-constant force.

    The integrator keeps its state between steps while nothing changes, so with u = 0 the
    samples are those of `simulate` on the same grid. A change of force or of mu is a
    discontinuity of the right-hand side: the integrator restarts from the current state.
    A step that fails leaves the state as it was before it, so the caller can go on.
    """

    def __init__(self, mu: float, x0: float, v0: float, t0: float = 0.0):
        check_mu(mu)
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
        check_mu(value)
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
        before = (self._solver.y.copy(), self.t, self._force)
        if force != self._force:
            self._force = float(force)
            self._restart(self._solver.y.copy(), self.t)
        self._solver.integrate(t_end)
        if not self._solver.successful():
            code = self._solver.get_return_code()
            failed_at = self.t
            state, t, self._force = before
            self._restart(state, t)
            raise RuntimeError(f"LSODA failed at t = {failed_at:.6g} s under force {force:.6g} "
                               f"(return code {code}); the state before the step is kept")
        return (self.t, *self.state)

    def _restart(self, state: np.ndarray, t: float) -> None:
        self._solver.set_initial_value(state, t).set_f_params(self._mu, self._force)


