"""The simulator's parameters are bounded by what LSODA can step: within the bounds every
combination steps, beyond them the value is refused with the reason, at start-up and at run
time, instead of one failing step being retried for ever."""
import itertools
import subprocess
import sys

import pytest
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph import NODES, listening, reply, start_node, stop

from pidoc_ros.nodes.sim.vdp import STEPPABLE, VdpStepper, stepping_problem

MU, DT, STATE = STEPPABLE["mu"], STEPPABLE["dt"], STEPPABLE["x0"]
STEPS = 20


@pytest.mark.parametrize("mu, dt", list(itertools.product([0.0, 1.0, 100.0, 1e4, MU], [1e-3, DT])))
def test_every_corner_within_the_bounds_steps(mu, dt):
    for x0, v0 in [(1.0, 0.0), *itertools.product([-STATE, STATE], [-STATE, 0.0, STATE])]:
        stepper = VdpStepper(mu, x0, v0)
        for k in range(1, STEPS + 1):
            stepper.advance_to(k * dt)


@pytest.mark.parametrize("name, value", [("mu", 1e300), ("mu", 3e6), ("dt", 100.0),
                                         ("x0", -1e300), ("v0", 1e4), ("force_limit", 1e300)])
def test_a_value_beyond_what_lsoda_steps_is_refused_with_the_reason(name, value):
    limit = STEPPABLE[name]
    assert stepping_problem({name: value}) == (
        f"{name}: must be at most {limit:g} in magnitude, what LSODA can step (got {value!r})")
    assert stepping_problem({name: limit}) is None


def test_the_stepper_refuses_a_mu_it_cannot_step():
    stepper = VdpStepper(1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="mu: must be at most"):
        stepper.mu = 1e300
    assert stepper.mu == 1.0


@pytest.mark.graph
def test_the_node_refuses_an_unsteppable_mu_at_start_up():
    done = subprocess.run([sys.executable, "-m", NODES["vdp_sim"], "--ros-args", "-p",
                           "mu:=1e300"], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip() == ("vdp_sim: refused parameters: mu: must be at most 1e+06 in "
                                   "magnitude, what LSODA can step (got 1e+300)")


@pytest.mark.graph
def test_the_node_refuses_an_unsteppable_mu_at_run_time_and_steps_on():
    with listening() as listener:
        sim = start_node("vdp_sim", real_time_factor=0.0)
        try:
            client = AsyncParameterClient(listener.node, "vdp_sim")
            assert client.wait_for_services(timeout_sec=30.0)
            result: SetParametersResult = reply(lambda: client.set_parameters(
                [Parameter("mu", value=1e300)]), 10, "the set").results[0]
            assert not result.successful
            assert result.reason == ("mu: must be at most 1e+06 in magnitude, what LSODA can "
                                     "step (got 1e+300)")
            mu = reply(lambda: client.get_parameters(["mu"]), 10, "mu").values[0].double_value
            assert mu == 1.0 and sim.poll() is None
        finally:
            code, output = stop(sim)
    assert code == 0 and "LSODA failed" not in output and "Traceback" not in output


@pytest.mark.graph
def test_a_step_the_integrator_fails_on_is_taken_again_without_its_inputs(sim_in_process):
    """Within the bounds LSODA has not failed; should it fail on a step all the same, that
    step is taken again from the state before it with neither force nor command, counted,
    ERROR on the status, and stepping goes on."""
    sim, sent, _ = sim_in_process
    stepping = sim._stepping
    assert stepping.advance() and stepping.advance()
    stepper = stepping.episode.stepper
    real_advance, failures = stepper.advance_to, [RuntimeError("LSODA failed (test)")]

    def fails_once(t, force=0.0):
        if failures:
            raise failures.pop()
        return real_advance(t, force)
    stepper.advance_to = fails_once
    stepping.inputs.command = 0.5
    assert not stepping.advance()                           # the failed step: nothing sent
    assert stepping.advance()                               # again, without the command
    free = VdpStepper(1.0, *stepping.initial)               # the same steps, never forced
    free.advance_to(stepping.dt)
    _, x, x_dot = free.advance_to(2 * stepping.dt)
    assert tuple(stepper.state) == pytest.approx((x, x_dot), rel=1e-12)
    assert (stepping.inputs.integrator_failures, stepping.inputs.command) == (1, 0.0)
    assert "LSODA failed (test)" in stepping.inputs.last_failure
    assert sent[-2:] == [("/vdp/truth", 2), ("/vdp/charge", 2)]
