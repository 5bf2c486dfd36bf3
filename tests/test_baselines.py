"""The textbook estimators against closed forms and against their own replays: the weak form's
test functions and integrals, output error's replay and its sensitivities, and what each
refuses. Their figures on the simulator's data are docs/identification.md's, pinned by
tests/test_identify_table.py."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pidoc_ros.core.baselines import baseline_estimates
from pidoc_ros.core.identification import ESTIMATORS, IdentifySettings, parse_estimators
from pidoc_ros.core.output_error import START_FIT_SAMPLES, _starting_state, output_error_mu, replay
from pidoc_ros.core.plant import simulate
from pidoc_ros.core.weak_form import bump, dominant_period, held_force_integrals, weak_form_mu
from pidoc_ros.nodes.sim.lockstep import lockstep

MU = 1.5


def test_the_bump_and_its_derivatives_are_the_closed_forms():
    """phi = (1 - s^2)^4 on a support of half-width h: phi' and phi'' against numpy's
    polynomial derivatives, and phi, phi' and phi'' all 0 at both ends."""
    samples, spacing = 201, 0.01
    phi, d_phi, d2_phi = bump(samples, spacing)
    h = 0.5 * (samples - 1) * spacing
    s = np.linspace(-1.0, 1.0, samples)
    poly = np.polynomial.Polynomial([1, 0, -1]) ** 4
    np.testing.assert_allclose(phi, poly(s), atol=1e-15)
    np.testing.assert_allclose(d_phi, poly.deriv(1)(s) / h, atol=1e-12)
    np.testing.assert_allclose(d2_phi, poly.deriv(2)(s) / h ** 2, atol=1e-10)
    assert [abs(f[0]) + abs(f[-1]) for f in (phi, d_phi, d2_phi)] == [0.0, 0.0, 0.0]


def test_the_held_force_is_integrated_step_by_step():
    """Sample k's effort over the step that ended at it: int phi u = sum_k e_k times the
    trapezoid of phi over that step; the first sample's effort is outside the window."""
    phi = np.array([0.0, 1.0, 3.0, 0.0])
    effort = np.array([100.0, 2.0, -1.0, 4.0])
    steps = np.array([0.1, 0.2, 0.1])
    assert held_force_integrals(phi, effort, steps) == pytest.approx(
        2.0 * 0.05 - 1.0 * 0.4 + 4.0 * 0.15, rel=1e-14)


def test_the_dominant_period_is_read_off_the_charge():
    t = np.linspace(0.0, 60.0, 6001)
    assert dominant_period(t, 2.0 * np.sin(t) + 0.3) == pytest.approx(2 * np.pi, rel=0.01)
    t, x, _ = simulate(MU, 1.0, 0.0, np.linspace(0.0, 60.0, 6001))
    assert dominant_period(t, x) == pytest.approx(7.15, rel=0.02)     # van der Pol at 1.5


@pytest.mark.parametrize("identify_from", ["charge_and_current", "charge"])
def test_the_weak_form_is_exact_on_a_closed_form_trajectory_under_its_held_force(
        identify_from):
    """x = 1.7 sin(0.9 t) + 0.3 cos(2.1 t) is the circuit's under u = x'' - mu (1 - x^2) x' + x;
    held over each step at its mid-step value, the force the weak form integrates is u to
    second order in dt, which is what is left (1.2e-5 of mu here)."""
    t = np.linspace(0.0, 20.0, 4001)

    def trajectory(time):
        x = 1.7 * np.sin(0.9 * time) + 0.3 * np.cos(2.1 * time)
        x_dot = 1.53 * np.cos(0.9 * time) - 0.63 * np.sin(2.1 * time)
        x_ddot = -1.377 * np.sin(0.9 * time) - 1.323 * np.cos(2.1 * time)
        return x, x_dot, x_ddot - MU * (1 - x ** 2) * x_dot + x

    x, x_dot, _ = trajectory(t)
    effort = np.concatenate([[0.0], trajectory(0.5 * (t[:-1] + t[1:]))[2]])
    estimate = weak_form_mu(t, x, x_dot, effort, identify_from)
    assert estimate.mu == pytest.approx(MU, rel=2e-5)            # 1.18e-5 off
    assert estimate.stop_reason == "solved"


def test_the_replay_matches_an_exact_integration_and_its_sensitivities_finite_differences():
    loop = lockstep(MU, 600)
    run = replay(MU, 1.0, 0.0, loop.t, loop.effort)
    state, exact = np.array([1.0, 0.0]), [1.0]
    for k in range(1, loop.t.size):
        state = solve_ivp(lambda _, y, u=loop.effort[k]: [y[1], MU * (1 - y[0] ** 2) * y[1]
                                                            - y[0] + u],
                          (loop.t[k - 1], loop.t[k]), state, method="DOP853", rtol=1e-12,
                          atol=1e-12).y[:, -1]
        exact.append(state[0])
    assert np.max(np.abs(run[:, 0] - exact)) < 1e-6
    for column, (d_mu, d_x0, d_v0) in zip((2, 4, 6), np.eye(3) * 1e-6):
        shifted = replay(MU + d_mu, 1.0 + d_x0, d_v0, loop.t, loop.effort)
        backward = replay(MU - d_mu, 1.0 - d_x0, -d_v0, loop.t, loop.effort)
        np.testing.assert_allclose(run[:, column], (shifted[:, 0] - backward[:, 0]) / 2e-6,
                                   rtol=1e-5, atol=1e-7)


def test_output_error_returns_mu_from_data_it_replays_itself():
    """On its own replay with the measured current dropped, from a start 20% off: mu, x(0)
    and x'(0) to the solver's tolerance; multiple shooting too."""
    loop = lockstep(MU, 1000)
    x = replay(MU, 0.8, 0.5, loop.t, loop.effort)[:, 0]
    for segments in (1, 4):
        estimate = output_error_mu(loop.t, x, x, loop.effort, "charge", 1.2, segments)
        assert estimate.mu == pytest.approx(MU, rel=1e-7), segments
        assert estimate.residual_rms < 1e-7


def controlled(noise, seed, samples=3000):
    return lockstep(MU, samples, noise=noise, noise_current=noise, seed=seed)


def test_a_window_with_a_sample_that_carries_no_force_is_refused_by_every_baseline():
    loop = controlled(0.0, 0, samples=600)
    effort = loop.effort.copy()
    effort[100] = math.nan
    results = baseline_estimates(loop.t, loop.x, loop.x_dot, effort, IdentifySettings())
    assert set(results) == {"least_squares", "weak_form", "output_error"}
    assert all("1 samples of the window carry no force" in problem
               for problem in results.values())


def test_only_the_estimators_asked_for_run():
    loop = controlled(0.0, 0, samples=600)
    results = baseline_estimates(loop.t, loop.x, loop.x_dot, loop.effort,
                                 IdentifySettings(estimators=("pinn", "output_error")))
    assert list(results) == ["output_error"]
    assert results["output_error"].seconds > 0


@pytest.mark.parametrize("text, names", [
    ("all", ESTIMATORS), ("output_error, pinn", ("pinn", "output_error")),
    ("weak_form", ("weak_form",))])
def test_estimators_are_named_by_all_or_a_list(text, names):
    assert parse_estimators(text) == names


@pytest.mark.parametrize("text", ["", "kalman", "all,pinn", "pinn,,ols"])
def test_an_unknown_estimator_is_refused_by_name(text):
    with pytest.raises(ValueError, match="estimators must be all, or some of pinn"):
        parse_estimators(text)


def test_a_segments_start_is_fitted_on_its_first_samples_alone():
    """Whatever follows them in the window (here the rest of a noisy one) plays no part."""
    loop = lockstep(MU, 600, noise_additive=0.1, noise_current_additive=0.1, seed=3)
    first = slice(0, START_FIT_SAMPLES)
    for identify_from in ("charge_and_current", "charge"):
        whole = _starting_state(loop.t, loop.x, loop.x_dot, loop.effort, identify_from, MU)
        alone = _starting_state(loop.t[first], loop.x[first], loop.x_dot[first],
                                loop.effort[first], identify_from, MU)
        assert whole == alone, identify_from
