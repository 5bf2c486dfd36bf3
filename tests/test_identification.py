"""Identifying mu: the network's residual and its gradient on both paths, the offline fit, and
the least-squares baseline against closed forms."""
import math

import numpy as np
import pytest
import torch
from scipy.integrate import odeint
from textbook import autograd_derivatives

from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.identification import (
    forcing_at_samples,
    least_squares_mu,
)
from pidoc_ros.core.inverse import REDUCTION_TOLERANCE, IdentifyFit
from pidoc_ros.core.plant import simulate, vdp_rhs
from pidoc_ros.core.training import TrainingDiverged, train

MU = 1.5


def forced_window(n=1000, duration=10.0, mu=MU):
    """odeint of the circuit under a known smooth force u(t) = 0.8 sin 1.7 t; each sample's
    effort is u at the middle of the step that ended at it, as the simulator reports the
    force it held over that step."""
    t = np.linspace(0.0, duration, n)

    def force(time):
        return 0.8 * np.sin(1.7 * time)

    states = odeint(lambda s, time: vdp_rhs(time, s, mu, force(time)), [1.0, 0.0], t,
                    rtol=1e-10, atol=1e-12)
    middles = np.concatenate([[t[0]], 0.5 * (t[:-1] + t[1:])])
    return t, states[:, 0], states[:, 1], force(middles)


def small_fit(identify_from="charge_and_current", **settings):
    t, x, v, effort = forced_window(n=60, duration=6.0)
    cfg = PidocConfig(**{"layers": 2, "neurons": 6, **settings})
    return IdentifyFit(cfg, t, x, v, effort, identify_from=identify_from, mu_initial=1.2,
                       residual_weight=0.7)


def textbook_loss(fit, params):
    """The same loss by the textbook route: nested autograd for x' and x''."""
    x, x_dot, x_ddot = autograd_derivatives(fit.net, params[:-1],
                                            torch.from_numpy(fit.t))
    mu = params[-1]
    data = torch.mean((x - fit._x_data) ** 2)
    if fit.identify_from == "charge_and_current":
        data = data + torch.mean((x_dot - fit._x_dot_data) ** 2)
    residual = x_ddot - mu * (1.0 - x * x) * x_dot + x - fit._u
    return data + fit.residual_weight * torch.mean(residual ** 2)


@pytest.mark.parametrize("identify_from", ["charge_and_current", "charge"])
def test_loss_and_mu_gradient_match_autograd_and_finite_differences(identify_from,
                                                                     network_path):
    fit = small_fit(identify_from)
    generator = torch.Generator().manual_seed(3)
    params = fit.initial_parameters()
    params = params + 0.2 * torch.randn(params.shape, generator=generator, dtype=params.dtype)
    loss, grad = fit.loss_and_grad(params.numpy())

    reference = params.clone().requires_grad_(True)
    textbook = textbook_loss(fit, reference)
    (textbook_grad,) = torch.autograd.grad(textbook, reference)
    assert loss == pytest.approx(float(textbook.detach()), rel=1e-12)
    np.testing.assert_allclose(grad, textbook_grad.numpy(), rtol=1e-9, atol=1e-11)

    step = 1e-6
    for index in (-1, 0, len(grad) // 2):              # mu_hat, a first weight, a middle one
        up, down = params.clone(), params.clone()
        up[index] += step
        down[index] -= step
        central = (float(fit.loss(up)) - float(fit.loss(down))) / (2 * step)
        assert grad[index] == pytest.approx(central, rel=1e-6, abs=1e-9)


def test_mu_gradient_is_the_residual_closed_form(network_path):
    """dL/dmu = -2 w mean(R (1 - x^2) x')."""
    fit = small_fit()
    params = fit.initial_parameters()
    _, grad = fit.loss_and_grad(params.numpy())
    x, x_dot, x_ddot = fit.trajectory(params)
    mu = float(params[-1])
    residual = x_ddot - mu * (1 - x ** 2) * x_dot + x - fit._u.numpy()
    expected = -2.0 * fit.residual_weight * np.mean(residual * (1 - x ** 2) * x_dot)
    assert grad[-1] == pytest.approx(expected, rel=1e-10)


SMALL_FIT = PidocConfig(layers=2, neurons=16, dtype="float64", max_iter=600, threads=1)


def test_the_network_identifies_mu_offline_on_clean_forced_data():
    t, x, v, effort = forced_window(n=500)
    fit = IdentifyFit(SMALL_FIT.replace(max_iter=1500), t, x, v, effort, mu_initial=1.0)
    result = train(fit)
    estimate = fit.estimate(result)
    # 2x its figures here (0.14% off, a residual of 0.016)
    assert abs(estimate.mu - MU) / MU <= 0.0028, (estimate, result.stop_reason)
    assert estimate.residual_rms < 0.032


def test_a_free_window_is_identified_too():
    """u = 0: the free plant's own oscillation excites (1 - x^2) x' enough."""
    t, x, v = simulate(MU, 1.0, 0.0, np.linspace(0.0, 10.0, 500))
    fit = IdentifyFit(SMALL_FIT, t, x, v, np.zeros_like(t), mu_initial=1.0)
    estimate = fit.estimate(train(fit))
    assert abs(estimate.mu - MU) / MU <= 0.0025, estimate         # 2x its 0.13%
    t, x, v = simulate(MU, 1.0, 0.0, np.linspace(0.0, 10.0, 1000))
    # the relaxation oscillation's sharp turns bias the filters' cubics
    least_squares = least_squares_mu(t, x, v, np.zeros_like(t))
    assert abs(least_squares.mu - MU) / MU <= 0.012, least_squares  # 2x its 0.6%


def test_a_diverging_identification_raises():
    t, x, v, effort = forced_window(n=50, duration=5.0)
    cfg = PidocConfig(layers=1, neurons=4, max_iter=20)
    fit = IdentifyFit(cfg, t, 1e160 * x, v, effort)      # x^2 overflows float64
    with pytest.raises(TrainingDiverged):
        train(fit)


def test_the_identification_trains_in_float64_to_its_own_tolerance():
    """float32 resolves the loss to ~1e-7 of itself: L-BFGS-B would stop on its rounding."""
    fit = small_fit(dtype="float32")
    assert fit.cfg.dtype == "float64" and fit.net.dtype == torch.float64
    assert fit.cfg.ftol == REDUCTION_TOLERANCE
    assert fit.initial_parameters().dtype == torch.float64


def test_a_capped_identification_says_so():
    fit = small_fit(max_iter=5)
    estimate = fit.estimate(train(fit))
    assert estimate.stop_reason == "iteration cap (5)"


@pytest.mark.parametrize("identify_from, tolerance", [("charge_and_current", 1e-5),
                                                      ("charge", 3e-4)])
def test_least_squares_is_exact_on_a_closed_form_trajectory(identify_from, tolerance):
    """x = 1.7 sin(0.9 t) + 0.3 cos(2.1 t), u = x'' - mu (1 - x^2) x' + x exactly: any x is
    the circuit's under its own force, and the estimate must return mu, to the filters'
    truncation error (x'' from the charge is a cubic's second derivative: 1.4e-4 here)."""
    t = np.linspace(0.0, 20.0, 2001)
    x = 1.7 * np.sin(0.9 * t) + 0.3 * np.cos(2.1 * t)
    x_dot = 1.53 * np.cos(0.9 * t) - 0.63 * np.sin(2.1 * t)
    x_ddot = -1.377 * np.sin(0.9 * t) - 1.323 * np.cos(2.1 * t)
    u = x_ddot - MU * (1 - x ** 2) * x_dot + x
    # efforts whose centred means are u at the samples: e_{k+1} = 2 u_k - e_k
    effort = np.empty_like(u)
    effort[0] = u[0]
    for k in range(u.size - 1):
        effort[k + 1] = 2 * u[k] - effort[k]
    np.testing.assert_allclose(forcing_at_samples(effort)[:-1], u[:-1], atol=1e-9)
    estimate = least_squares_mu(t, x, x_dot, effort, identify_from, savgol_window=21)
    assert estimate.mu == pytest.approx(MU, rel=tolerance)
    assert estimate.residual_rms < 20 * tolerance


def test_least_squares_is_the_normal_equation():
    """With exact derivatives handed in (a cubic through every filter window), the estimate
    is <phi, y> / <phi, phi> over the inner samples."""
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1.0, 201)
    x = 0.2 + 0.5 * t - 0.4 * t ** 2 + 0.3 * t ** 3
    x_dot = 0.5 - 0.8 * t + 0.9 * t ** 2
    x_ddot = -0.8 + 1.8 * t
    effort = rng.normal(size=t.size)
    u = forcing_at_samples(effort)
    phi, y = (1 - x ** 2) * x_dot, x_ddot + x - u
    inner = slice(10, t.size - 10)
    expected = (phi[inner] @ y[inner]) / (phi[inner] @ phi[inner])
    estimate = least_squares_mu(t, x, x_dot, effort, "charge", savgol_window=21)
    assert estimate.mu == pytest.approx(expected, rel=1e-9)
    assert math.isnan(estimate.standard_error)


@pytest.mark.parametrize("bad, message", [
    ({"savgol_window": 20}, "odd"), ({"savgol_window": 3}, "odd and >= 5"),
    ({"identify_from": "voltage"}, "identify_from must be one of"),
])
def test_least_squares_refuses_bad_settings(bad, message):
    t = np.linspace(0.0, 10.0, 500)
    with pytest.raises(ValueError, match=message):
        least_squares_mu(t, np.sin(t), np.cos(t), np.zeros_like(t), **bad)


def test_least_squares_needs_a_window_longer_than_its_filter():
    t = np.linspace(0.0, 1.0, 60)
    with pytest.raises(ValueError, match="at least 2 x savgol_window"):
        least_squares_mu(t, np.sin(t), np.cos(t), np.zeros_like(t), savgol_window=51)
