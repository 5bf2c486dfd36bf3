"""mu by output error: the recorded force replayed through the plant's equation, and mu with
the window's initial state fitted so that the replay lands on the measured samples.

The textbook estimator of system identification, and the strongest here: the noise of the
samples is never differentiated nor fed into the equation, it is only compared with. The
replay holds each step's recorded force over that step, as the simulator applied it, and
integrates by classical Runge-Kutta with the state's sensitivities to (mu, x(0), x'(0))
beside it, so that Levenberg-Marquardt (`scipy.optimize.least_squares`) gets exact
derivatives of the replay.

Multiple shooting (`segments` > 1) cuts the window into segments that each start from a state
of their own, mu shared: use it where one replay over the whole window cannot follow the
data from a poor start (long windows of a free oscillator whose period depends on mu, a
chaotic plant), at the price of two more unknowns a segment. The segments are fitted
independently of one another: their states are not tied at the joins.

The standard error is the sandwich (Huber-White) one over the residuals at the estimate,
which holds under noise that grows with the signal, as the simulator's relative noise does.
"""
from __future__ import annotations

import math

import numpy as np

from .identification import CHANNELS, Estimate, check_channel, check_effort

# samples that set a segment's initial state (1 s at the paper's dt)
START_FIT_SAMPLES = 101


def _rates(x, v, xm, vm, x1, v1, x2, v2, mu, force):
    """d/dt of (x, x', dx/dmu, dx'/dmu, dx/dx0, dx'/dx0, dx/dv0, dx'/dv0): the plant and its
    sensitivities, on Python floats (a tenth of the cost of numpy's scalars)."""
    damping = 1.0 - x * x
    stiffness = -2.0 * mu * x * v - 1.0
    mu_damping = mu * damping
    return (v, mu_damping * v - x + force,
            vm, stiffness * xm + mu_damping * vm + damping * v,
            v1, stiffness * x1 + mu_damping * v1,
            v2, stiffness * x2 + mu_damping * v2)


def replay(mu: float, x0: float, v0: float, t: np.ndarray, effort: np.ndarray) -> np.ndarray:
    """(x, x') and their derivatives in (mu, x0, v0) at every sample of `t` from (x0, v0) at
    t[0], each step's effort held over it, by one classical Runge-Kutta step a sample step
    (at dt = 0.01 within 1e-6 of an exact integration over 30 s): shape (N, 8), in the order
    of `_rates`."""
    state = (float(x0), float(v0), 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
    out = [state]
    mu = float(mu)
    for h, force in zip(np.diff(t).tolist(), effort[1:].tolist()):
        a = _rates(*state, mu, force)
        b = _rates(*(s + 0.5 * h * d for s, d in zip(state, a)), mu, force)
        c = _rates(*(s + 0.5 * h * d for s, d in zip(state, b)), mu, force)
        d = _rates(*(s + h * r for s, r in zip(state, c)), mu, force)
        sixth = h / 6.0
        state = tuple(s + sixth * (p + 2.0 * (q + r) + w)
                      for s, p, q, r, w in zip(state, a, b, c, d))
        out.append(state)
    return np.array(out)


def _segments(size: int, segments: int) -> list[slice]:
    bounds = np.linspace(0, size, segments + 1).round().astype(int)
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


def _starting_state(t, x, x_dot, effort, identify_from: str, mu: float) -> list[float]:
    """A segment's first state: as the first samples give it (from the charge alone, a local
    quadratic through them), then fitted with mu held at its start over the segment's first
    samples, where the replay cannot yet drift far from the data. A poor current to start
    from, as a noisy charge gives, otherwise lands the whole fit in a wrong minimum."""
    from scipy.optimize import least_squares

    both = identify_from == "charge_and_current"
    if both:
        guess = [float(x[0]), float(x_dot[0])]
    else:
        n = min(START_FIT_SAMPLES, t.size)
        quadratic = np.polynomial.Polynomial.fit(t[:n] - t[0], x[:n], min(2, n - 1)).convert()
        guess = list(np.pad(quadratic.coef, (0, 2))[:2])
    prefix = slice(0, min(START_FIT_SAMPLES, t.size))
    mu_part = np.array([mu])

    def misfit(state):
        return _misfit(np.concatenate([mu_part, state]), [slice(None)], t[prefix], x[prefix],
                       x_dot[prefix], effort[prefix], both)

    fit = least_squares(lambda state: misfit(state)[0], np.array(guess, dtype=float),
                        jac=lambda state: misfit(state)[1][:, 1:], method="lm")
    return list(fit.x) if np.all(np.isfinite(fit.x)) else guess


def output_error_mu(t, x, x_dot, effort, identify_from: str = CHANNELS[0],
                    mu_start: float = 1.0, segments: int = 1) -> Estimate:
    """mu from one window (t, x, x', effort), starting from `mu_start`; x' is not read with
    `identify_from = charge`. `segments`: the multiple-shooting segments (1: single shooting).
    The residual figure is the RMS of the replay's misfit to the measured channels."""
    from scipy.optimize import least_squares

    t, x, x_dot = (np.asarray(a, dtype=float) for a in (t, x, x_dot))
    effort = check_effort(effort)
    check_channel(identify_from)
    if not (isinstance(segments, int) and segments >= 1):
        raise ValueError(f"segments must be a whole number >= 1 (got {segments!r})")
    if t.size < 8 * segments:
        raise ValueError(f"output error needs at least 8 samples a segment ({8 * segments} "
                         f"for {segments}; got {t.size})")
    if not math.isfinite(mu_start):
        raise ValueError(f"mu_start must be finite (got {mu_start})")
    both = identify_from == "charge_and_current"
    if both and not np.all(np.isfinite(x_dot)):
        raise ValueError("identify_from = charge_and_current needs a finite current in "
                         "every sample")
    parts = _segments(t.size, segments)
    start = [mu_start]
    for part in parts:
        start.extend(_starting_state(t[part], x[part], x_dot[part], effort[part],
                                     identify_from, mu_start))
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def misfit_and_jacobian(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = p.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = _misfit(p, parts, t, x, x_dot, effort, both)
        return cache[key]

    fit = least_squares(lambda p: misfit_and_jacobian(p)[0], np.array(start),
                        jac=lambda p: misfit_and_jacobian(p)[1], method="lm",
                        x_scale="jac")
    residual, jacobian = misfit_and_jacobian(fit.x)
    return Estimate(float(fit.x[0]), _sandwich_spread(jacobian, residual),
                    float(np.sqrt(np.mean(residual ** 2))), fit.message)


def _misfit(p, parts, t, x, x_dot, effort, both: bool) -> tuple[np.ndarray, np.ndarray]:
    """The replay minus the measured channels, and its Jacobian in p = [mu, (x0, v0) per
    segment]; the charge's rows first, then the current's when it is measured."""
    channels = 2 if both else 1
    residual = np.empty((channels, t.size))
    jacobian = np.zeros((channels, t.size, p.size))
    for index, part in enumerate(parts):
        x0, v0 = p[1 + 2 * index: 3 + 2 * index]
        run = replay(p[0], x0, v0, t[part], effort[part])
        columns = [0, 1 + 2 * index, 2 + 2 * index]
        residual[0, part] = run[:, 0] - x[part]
        jacobian[0, part][:, columns] = run[:, [2, 4, 6]]
        if both:
            residual[1, part] = run[:, 1] - x_dot[part]
            jacobian[1, part][:, columns] = run[:, [3, 5, 7]]
    return residual.ravel(), jacobian.reshape(-1, p.size)


def _sandwich_spread(jacobian: np.ndarray, residual: np.ndarray) -> float:
    """mu's one-sigma standard error, (J'J)^-1 J' diag(r^2) J (J'J)^-1, from the residuals at
    the estimate; nan where the Jacobian is singular (a window that does not excite mu)."""
    try:
        bread = np.linalg.inv(jacobian.T @ jacobian)
    except np.linalg.LinAlgError:
        return math.nan
    meat = (jacobian * (residual ** 2)[:, None]).T @ jacobian
    return float(math.sqrt(max((bread @ meat @ bread)[0, 0], 0.0)))
