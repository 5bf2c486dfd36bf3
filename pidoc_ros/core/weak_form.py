"""mu by the weak form: the equation against smooth test functions, no derivative of the data.

Multiplying x'' - mu (1 - x^2) x' + x = u by a test function phi that vanishes with its
derivatives at both ends of its support, and integrating by parts, moves every derivative
onto phi:

    from the charge alone:   int phi'' x + int phi x - int phi u = -mu int phi' (x - x^3/3)
    from both channels:     -int phi' x' + int phi x - int phi u =  mu int phi (1 - x^2) x'

One such equation per test function, linear in mu, and mu by least squares over them. The
noise of the samples is integrated against smooth weights instead of differentiated, which
is why this estimator keeps working from the charge alone where Savitzky-Golay derivatives
fail. The force is integrated as it was applied: held over each step (`held_force_integrals`).
"""
from __future__ import annotations

import math

import numpy as np

from .identification import CHANNELS, Estimate, check_channel, check_effort, fit_linear_in_mu

# phi(s) = (1 - s^2)^BUMP_POWER on s in [-1, 1]: it and its first three derivatives vanish
# at both ends, so that the integrals by parts have no boundary terms and the trapezoid rule
# over the samples is accurate to high order
BUMP_POWER = 4
# test functions start every support / TEST_FUNCTION_STRIDE: each overlaps its neighbours
TEST_FUNCTION_STRIDE = 4
# The support, as a fraction of the charge's dominant period (read off the data by
# `dominant_period`, never off the plant's mu): the smallest worst case on calibration cases
# that are not the reported ones (scripts/identification_sweeps.py). Wider supports average
# the noise better, narrower ones resolve the relaxation oscillation's sharp turns.
SUPPORT_PERIODS = 0.35
MIN_SUPPORT_SAMPLES = 11
PERIOD_PADDING = 16


def dominant_period(t: np.ndarray, x: np.ndarray) -> float:
    """The charge's dominant period, from the peak of its spectrum (the mean removed, padded
    to PERIOD_PADDING times its length so that the peak is not held to the window's own
    frequency bins); the window's length when it holds less than one period."""
    spacing = float(np.median(np.diff(t)))
    padded = PERIOD_PADDING * x.size
    power = np.abs(np.fft.rfft(x - np.mean(x), n=padded)) ** 2
    frequencies = np.fft.rfftfreq(padded, spacing)
    peak = 1 + int(np.argmax(power[1:]))
    return min(1.0 / frequencies[peak], spacing * (x.size - 1))


def support_samples(t: np.ndarray, x: np.ndarray) -> int:
    """The test functions' support in samples, by the rule SUPPORT_PERIODS x the period."""
    spacing = float(np.median(np.diff(t)))
    return max(MIN_SUPPORT_SAMPLES, int(round(SUPPORT_PERIODS * dominant_period(t, x) / spacing)))


def bump(samples: int, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """phi, phi' and phi'' on `samples` points spanning its support."""
    half_width = 0.5 * (samples - 1) * spacing
    s = np.linspace(-1.0, 1.0, samples)
    p = BUMP_POWER
    base = 1.0 - s * s
    phi = base ** p
    d_phi = -2.0 * p * s * base ** (p - 1) / half_width
    d2_phi = (-2.0 * p * base ** (p - 1) + 4.0 * p * (p - 1) * s * s * base ** (p - 2)) \
        / half_width ** 2
    return phi, d_phi, d2_phi


def held_force_integrals(phi: np.ndarray, effort: np.ndarray, steps: np.ndarray) -> float:
    """int phi u for a force held constant over each step: sample k's effort over the step
    that ended at it (the first sample's, held before the window, is not inside it)."""
    return float(np.sum(effort[1:] * 0.5 * (phi[:-1] + phi[1:]) * steps))


def weak_form_mu(t, x, x_dot, effort, identify_from: str = CHANNELS[0],
                 support: int | None = None) -> Estimate:
    """mu from one window (t, x, x', effort); x' is not read with `identify_from = charge`.
    `support`: the test functions' support in samples (default: `support_samples`)."""
    t, x, x_dot, effort = (np.asarray(a, dtype=float) for a in (t, x, x_dot, effort))
    check_channel(identify_from)
    support = support_samples(t, x) if support is None else int(support)
    if support < 5:
        raise ValueError(f"the weak form's support must be at least 5 samples (got {support})")
    if t.size < 2 * support:
        raise ValueError(f"the weak form needs at least 2 x its support = {2 * support} "
                         f"samples (got {t.size})")
    effort = check_effort(effort)
    spacing = float(np.median(np.diff(t)))
    phi, d_phi, d2_phi = bump(support, spacing)
    weights = np.full(support, spacing)               # the trapezoid rule; phi is 0 at the ends
    starts = range(0, t.size - support + 1, max(1, support // TEST_FUNCTION_STRIDE))
    y, g = [], []
    for start in starts:
        span = slice(start, start + support)
        position, steps = x[span], np.diff(t[span])
        forced = held_force_integrals(phi, effort[span], steps)
        if identify_from == "charge":
            y.append(weights @ ((d2_phi + phi) * position) - forced)
            g.append(-(weights @ (d_phi * (position - position ** 3 / 3.0))))
        else:
            velocity = x_dot[span]
            y.append(weights @ (phi * position - d_phi * velocity) - forced)
            g.append(weights @ (phi * (1.0 - position ** 2) * velocity))
    # neighbouring test functions overlap, and so share their samples' noise
    mu, residual = fit_linear_in_mu(np.array(g), np.array(y))
    return Estimate(mu, math.nan, float(np.sqrt(np.mean((residual / (weights @ phi)) ** 2))),
                    "solved")
