import warnings

import numpy as np
import pytest
from scipy.integrate import odeint

from pidoc_ros.core.plant import add_noise, paper_time_grid, simulate
from pidoc_ros.nodes.sim.vdp import VdpStepper


def test_paper_grid():
    t = paper_time_grid()
    assert t.shape == (3000,) and t[0] == 0.0 and t[-1] == 30.0


@pytest.mark.parametrize("mu, x0, v0", [(1.0, 1.0, 0.0), (5.0, 0.0, 5.0), (0.0, 2.0, -1.0)])
def test_simulate_is_the_papers_odeint_call(mu, x0, v0):
    def rhs(y, _t):
        return [y[1], mu * (1.0 - y[0] ** 2) * y[1] - y[0]]

    reference = odeint(rhs, [x0, v0], paper_time_grid(), rtol=1e-6, atol=1e-10)
    t, x, v = simulate(mu, x0, v0)
    np.testing.assert_allclose(x, reference[:, 0], rtol=0, atol=1e-7)
    np.testing.assert_allclose(v, reference[:, 1], rtol=0, atol=1e-7)


def test_harmonic_oscillator_closed_form():
    t, x, v = simulate(0.0, 1.0, 0.0)
    np.testing.assert_allclose(x, np.cos(t), atol=1e-4)
    np.testing.assert_allclose(v, -np.sin(t), atol=1e-4)


@pytest.mark.parametrize("mu", [1.0, 5.0, 9.0])
def test_stepper_matches_batch_without_force(mu):
    dt = 0.01
    grid = dt * np.arange(3001)
    _, x, v = simulate(mu, 1.0, 0.0, grid)
    stepper = VdpStepper(mu, 1.0, 0.0)
    samples = np.array([stepper.advance_to(t) for t in grid[1:]])
    np.testing.assert_allclose(samples[:, 0], grid[1:], rtol=0, atol=1e-12)
    assert np.max(np.abs(samples[:, 1] - x[1:])) < 1e-6
    assert np.max(np.abs(samples[:, 2] - v[1:])) < 1e-6


def test_stepper_constant_force_matches_forced_odeint():
    force = 0.7
    grid = np.linspace(0.0, 10.0, 1001)
    reference = odeint(lambda y, _t: [y[1], (1 - y[0] ** 2) * y[1] - y[0] + force],
                       [1.0, 0.0], grid, rtol=1e-10, atol=1e-12)
    stepper = VdpStepper(1.0, 1.0, 0.0)
    samples = np.array([stepper.advance_to(t, force) for t in grid[1:]])
    np.testing.assert_allclose(samples[:, 1], reference[1:, 0], atol=1e-4)


def test_force_and_mu_changes_restart_from_current_state():
    stepper = VdpStepper(1.0, 1.0, 0.0)
    stepper.advance_to(1.0)
    before = stepper.state
    stepper.mu = 3.0
    assert stepper.state == before and stepper.t == 1.0
    _, x, v = simulate(3.0, *before, np.array([1.0, 1.5]))
    assert stepper.advance_to(1.5)[1:] == pytest.approx((x[1], v[1]), abs=1e-6)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_invalid_mu_is_refused(bad):
    with pytest.raises(ValueError, match="mu must be"):
        VdpStepper(bad, 1.0, 0.0)


def test_time_must_advance_and_force_be_finite():
    stepper = VdpStepper(1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="after the current time"):
        stepper.advance_to(0.0)
    with pytest.raises(ValueError, match="force must be finite"):
        stepper.advance_to(0.1, float("nan"))


def test_noise_is_multiplicative_and_seeded():
    x = np.linspace(-2, 2, 10001)
    noisy = add_noise(x, 0.1, np.random.default_rng(3))
    np.testing.assert_array_equal(noisy, add_noise(x, 0.1, np.random.default_rng(3)))
    relative = (noisy - x)[x != 0] / x[x != 0]
    assert relative.std() == pytest.approx(0.1, rel=0.05)
    np.testing.assert_array_equal(add_noise(x, 0.0, np.random.default_rng(0)), x)


def test_a_step_the_integrator_fails_on_keeps_the_state_and_the_next_one_goes_on():
    stepper = VdpStepper(1.0, 1.0, 0.0)
    stepper.advance_to(0.01)
    before = (stepper.t, *stepper.state)
    with warnings.catch_warnings(record=True) as caught, pytest.raises(
            RuntimeError, match=r"\(return code -\d: .+\); the state before the step is kept"):
        warnings.simplefilter("always")
        stepper.advance_to(0.02, 1e300)                # finite, and beyond LSODA
    assert not caught                                  # LSODA's reason is in the error, once
    assert (stepper.t, *stepper.state) == before
    _, x, v = simulate(1.0, 1.0, 0.0, np.array([0.0, 0.01, 0.02]))
    assert stepper.advance_to(0.02)[1:] == pytest.approx((x[2], v[2]), abs=1e-6)
