"""The circuit as the simulator steps it: LSODA advanced one step at a time under a
piecewise-constant force, so that a streaming simulator publishes exactly the samples of the
batch run (`pidoc_ros.core.plant.simulate`) while the force is zero."""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.integrate import ode

from pidoc_ros.core.plant import ATOL, RTOL, check_mu, vdp_rhs

# The largest magnitude of each simulator parameter at which LSODA steps the circuit, at every
# combination of them (tests/test_sim_bounds.py steps the corners): beyond, mu = 1e300
# overflows the right-hand side, mu = 3e6 or dt = 100 s take more than LSODA's 500 internal
# steps for one step, and a force_limit of 1e300 admits forces that drive the state there.
STEPPABLE = {"mu": 1e6, "dt": 10.0, "x0": 1e3, "v0": 1e3, "force_limit": 1e6}


def stepping_problem(values: dict) -> str | None:
    """Why these parameters are beyond what LSODA can step (`STEPPABLE`), or None."""
    for name, limit in STEPPABLE.items():
        if name in values and not abs(values[name]) <= limit:
            return (f"{name}: must be at most {limit:g} in magnitude, what LSODA can step "
                    f"(got {values[name]!r})")
    return None


class VdpStepper:
    """Advances the circuit step by step under a piecewise-constant force.

    The integrator keeps its state between steps while nothing changes, so with u = 0 the
    samples are those of `simulate` on the same grid. A change of force or of mu is a
    discontinuity of the right-hand side: the integrator restarts from the current state.
    A step that fails leaves the state as it was before it, so the caller can go on.
    """

    def __init__(self, mu: float, x0: float, v0: float, t0: float = 0.0):
        _check_steppable(mu=mu, x0=x0, v0=v0)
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
        _check_steppable(mu=value)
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
        with warnings.catch_warnings(record=True) as reasons:     # in the error, once
            warnings.simplefilter("always", UserWarning)
            self._solver.integrate(t_end)
        if not self._solver.successful():
            code = self._solver.get_return_code()
            failed_at = self.t
            state, t, self._force = before
            self._restart(state, t)
            raise RuntimeError(f"LSODA failed at t = {failed_at:.6g} s under force {force:.6g} "
                               f"(return code {code}: "
                               f"{'; '.join(str(w.message) for w in reasons) or 'no reason'}); "
                               "the state before the step is kept")
        return (self.t, *self.state)

    def _restart(self, state: np.ndarray, t: float) -> None:
        self._solver.set_initial_value(state, t).set_f_params(self._mu, self._force)


def _check_steppable(**values) -> None:
    check_mu(values.get("mu", 0.0))
    problem = stepping_problem(values)
    if problem is not None:
        raise ValueError(problem)
