"""The control laws against closed forms, and the loop they close on the plant."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pidoc_ros.core.control import (
    LAWS,
    Gains,
    Reference,
    TrajectoryReference,
    control,
    desired_reference,
)
from pidoc_ros.core.plant import vdp_rhs
from pidoc_ros.nodes.sim.vdp import VdpStepper

REF = Reference(r=1.5, r_dot=-0.5, r_ddot=0.25)
GAINS = Gains(kp=4.0, kd=3.0, mu_model=2.0)


@pytest.mark.parametrize("law, expected", [
    ("off", 0.0),
    ("feedforward", 0.25 - 2.0 * (1 - 1.5 ** 2) * -0.5 + 1.5),
    ("pd", 4.0 * (1.5 - 0.5) + 3.0 * (-0.5 - 1.0)),
    ("ff_pd", 0.25 - 2.0 * (1 - 1.5 ** 2) * -0.5 + 1.5 + 4.0 * 1.0 + 3.0 * -1.5),
    ("feedback_linearization", 0.25 - 2.0 * (1 - 0.5 ** 2) * 1.0 + 0.5 + 4.0 * 1.0 - 4.5),
])
def test_each_law_is_its_formula(law, expected):
    u, saturated = control(law, REF, x=0.5, x_dot=1.0, gains=GAINS)
    assert u == pytest.approx(expected, abs=1e-12) and not saturated


def test_the_laws_are_the_documented_five():
    assert list(LAWS) == ["off", "feedforward", "pd", "ff_pd", "feedback_linearization"]


def test_saturation_clips_to_u_max_and_says_so():
    gains = Gains(kp=100.0, kd=0.0, u_max=2.0)
    assert control("pd", Reference(1.0, 0.0, 0.0), 0.0, 0.0, gains) == (2.0, True)
    assert control("pd", Reference(-1.0, 0.0, 0.0), 0.0, 0.0, gains) == (-2.0, True)
    assert control("pd", Reference(0.01, 0.0, 0.0), 0.0, 0.0, gains) == (pytest.approx(1.0),
                                                                         False)


def test_feedforward_of_the_desired_reference_is_its_inverse_dynamics():
    # r = 2 sin t: r'' + r = 0, so u = -mu (1 - r^2) r'
    t = 0.7
    ref = desired_reference(t, 2.0)
    u, _ = control("feedforward", ref, 0.0, 0.0, Gains(mu_model=1.0))
    assert u == pytest.approx(-(1 - (2 * math.sin(t)) ** 2) * 2 * math.cos(t), abs=1e-12)


def test_feedback_linearisation_on_the_exact_model_leaves_the_error_ode():
    """Continuous loop from an error of 0.3: e(t) = (e0 + (e0' + 5 e0) t) exp(-5 t)."""
    gains, amplitude, mu = Gains(), 2.0, 1.0

    def closed_loop(t, state):
        u, _ = control("feedback_linearization", desired_reference(t, amplitude), *state, gains)
        return vdp_rhs(t, state, mu, u)
    x0, v0 = -0.3, amplitude            # r(0) = 0, r'(0) = 2: e0 = 0.3, e0' = 0
    t = np.linspace(0.0, 3.0, 301)
    run = solve_ivp(closed_loop, (0.0, 3.0), [x0, v0], t_eval=t, rtol=1e-10, atol=1e-12)
    error = amplitude * np.sin(t) - run.y[0]
    np.testing.assert_allclose(error, (0.3 + 1.5 * t) * np.exp(-5.0 * t), atol=1e-7)


def test_a_lock_step_loop_of_the_stepper_tracks_the_desired_within_two_per_mille():
    """The simulator's loop: u from sample k held over the step to k + 1 (dt = 0.01)."""
    dt, amplitude, steps = 0.01, 2.0, 3000
    stepper, gains = VdpStepper(1.0, 1.0, 0.0), Gains()
    t = dt * np.arange(steps)
    x = np.empty(steps)
    for k in range(steps):
        x[k], x_dot = stepper.state
        u, _ = control("feedback_linearization", desired_reference(t[k], amplitude), x[k],
                       x_dot, gains)
        if k + 1 < steps:
            stepper.advance_to(t[k + 1], u)
    late = t >= 2 * math.pi
    rmse = math.sqrt(np.mean((x[late] - amplitude * np.sin(t[late])) ** 2))
    assert rmse <= 0.002 * amplitude


def test_a_trajectory_reference_interpolates_and_is_missing_outside_its_span():
    ref = TrajectoryReference([1.0, 2.0, 4.0], [0.0, 1.0, 3.0], [1.0, 1.0, 1.0],
                              [0.0, 2.0, -2.0])
    assert ref.at(1.0) == Reference(0.0, 1.0, 0.0)
    assert ref.at(4.0) == Reference(3.0, 1.0, -2.0)
    assert ref.at(1.5) == Reference(0.5, 1.0, 1.0)
    assert ref.at(3.0) == Reference(2.0, 1.0, 0.0)
    assert ref.at(0.99) is None and ref.at(4.01) is None


@pytest.mark.parametrize("t, x, message", [
    ([1.0, 1.0], [0.0, 0.0], "strictly increasing"),
    ([1.0, 2.0], [0.0, math.nan], "finite"),
    ([], [], "one time and"),
])
def test_a_malformed_trajectory_is_refused(t, x, message):
    with pytest.raises(ValueError, match=message):
        TrajectoryReference(t, x, x, x)
