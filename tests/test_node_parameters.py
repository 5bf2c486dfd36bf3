"""Parameters of each node, in process (rclpy's own pattern): a Context per test, nodes built
with `parameter_overrides`, the results of `set_parameters` read directly."""
import math

import pytest
import rclpy
import torch
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from pidoc_ros.nodes.controller.node import VdpController
from pidoc_ros.nodes.monitor.node import PidocMonitor
from pidoc_ros.nodes.sim.node import VdpSim
from pidoc_ros.nodes.sim.stepping import MeasurementNoise
from pidoc_ros.nodes.trainer.node import PidocNode, training_config
from pidoc_ros.ros.parameters import parameter_values
from pidoc_ros.ros.runner import StartupError

pytestmark = pytest.mark.graph

WITHOUT_CUDA = pytest.mark.skipif(torch.cuda.is_available(),
                                  reason="CUDA is available here: cuda is accepted")

NODES = {"vdp_sim": VdpSim, "pidoc": PidocNode, "pidoc_monitor": PidocMonitor,
         "vdp_controller": VdpController}


@pytest.fixture
def context():
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def make_node(context):
    made = []

    def make(name: str, **overrides):
        node = NODES[name](context=context, parameter_overrides=[
            Parameter(key, value=value) for key, value in overrides.items()])
        made.append(node)
        return node
    yield make
    for node in made:
        node.close()
        node.destroy_node()


@pytest.mark.parametrize("node, overrides, reason", [
    ("vdp_sim", {"mu": -1.0}, "mu out of range"),
    ("vdp_sim", {"dt": 0.0}, "dt: must be a finite number > 0 (got 0.0)"),
    ("vdp_sim", {"noise": math.inf}, "noise: must be a finite number >= 0 (got inf)"),
    ("vdp_sim", {"noise_additive": math.inf},
     "noise_additive: must be a finite number >= 0 (got inf)"),
    ("vdp_sim", {"force_timeout": 0.0}, "force_timeout: must be a finite number > 0"),
    ("vdp_sim", {"x0": math.nan}, "x0: must be a finite number (got nan)"),
    ("pidoc", {"window": 1}, "window out of range"),
    ("pidoc", {"reduction": "max"}, "reduction: must be one of sum, mean (got 'max')"),
    ("pidoc", {"amplitude": 0.0}, "amplitude: must be a finite number > 0 (got 0.0)"),
    ("pidoc", {"x0": math.inf}, "x0: must be a number or nan (got inf)"),
    ("pidoc", {"window": "many"}, "expecting type 'INTEGER'"),
    ("pidoc_monitor", {"rmse_warn": 2.0, "rmse_error": 1.0}, "rmse_warn must be <= rmse_error"),
    ("vdp_controller", {"law": "bang_bang"}, "law: must be one of off, feedforward, pd, ff_pd, "
                                            "feedback_linearization (got 'bang_bang')"),
    ("vdp_controller", {"kp": -1.0}, "kp out of range"),
    ("vdp_sim", {"lockstep_timeout": 0.0}, "lockstep_timeout: must be a finite number > 0"),
    ("pidoc", {"device": "gpu"}, "device: must be one of cpu, cuda, auto (got 'gpu')"),
    pytest.param("pidoc", {"device": "cuda"}, "device: cuda was asked for but "
                 "torch.cuda.is_available() is False", marks=WITHOUT_CUDA),
])
def test_invalid_values_are_refused_at_start_up_with_the_rule(make_node, node, overrides,
                                                                reason):
    with pytest.raises(ParameterException) as error:
        make_node(node, **overrides)
    assert reason in str(error.value)


def test_an_unusable_output_directory_is_a_start_up_error(make_node, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(StartupError, match="output_dir .* cannot be written"):
        make_node("pidoc_monitor", output_dir=str(blocker / "reports"))


@pytest.mark.parametrize("node, name, value, reason", [
    ("pidoc", "window", 1, "out of range"),
    ("pidoc", "reduction", "max", "reduction: must be one of sum, mean (got 'max')"),
    ("pidoc", "lam", -1.0, "out of range"),
    ("pidoc", "lam", math.nan, "out of range"),
    ("pidoc", "amplitude", 0.0, "amplitude: must be a finite number > 0 (got 0.0)"),
    ("pidoc", "threads", 4, "read-only"),
    ("pidoc", "device", "auto", "read-only"),
    ("pidoc", "layers", 2.5, "type"),
    ("vdp_sim", "mu", -0.5, "out of range"),
    ("vdp_sim", "mu", math.nan, "out of range"),
    ("vdp_sim", "real_time_factor", math.inf,
     "real_time_factor: must be a finite number >= 0 (got inf)"),
    ("vdp_sim", "dt", 0.02, "read-only"),
    ("vdp_sim", "noise_current_additive", -0.1, "out of range"),
    ("pidoc_monitor", "rmse_warn", 5.0, "rmse_warn must be <= rmse_error"),
    ("pidoc_monitor", "output_dir", "/tmp/elsewhere", "read-only"),
    ("vdp_controller", "reference", "pidoc", "reference: must be one of desired, trajectory"),
    ("vdp_controller", "u_max", -1.0, "out of range"),
    ("vdp_controller", "reference_topic", "other", "read-only"),
])
def test_invalid_values_are_refused_at_run_time_with_the_reason(make_node, node, name, value,
                                                                reason):
    target = make_node(node)
    before = target.get_parameter(name).value
    (result,) = target.set_parameters([Parameter(name, value=value)])
    assert not result.successful and reason in result.reason
    assert target.get_parameter(name).value == before or math.isnan(before)


def test_valid_values_apply_at_run_time(make_node):
    pidoc, sim = make_node("pidoc"), make_node("vdp_sim")
    results = pidoc.set_parameters([Parameter("lam", value=math.inf),
                                    Parameter("max_iter", value=10),
                                    Parameter("window", value=500)])
    assert all(r.successful for r in results)
    assert pidoc.get_parameter("lam").value == math.inf
    assert sim.set_parameters([Parameter("mu", value=2.5)])[0].successful
    assert sim.get_parameter("mu").value == 2.5
    assert all(r.successful for r in sim.set_parameters([
        Parameter("noise_additive", value=0.01), Parameter("noise_current_additive", value=0.02)]))
    assert sim._stepping.measurement_noise == MeasurementNoise(noise_additive=0.01,
                                                                noise_current_additive=0.02)


def test_controller_gains_and_law_change_at_run_time(make_node):
    controller = make_node("vdp_controller")
    results = controller.set_parameters([Parameter("law", value="pd"),
                                         Parameter("kp", value=9.0)])
    assert all(r.successful for r in results)
    assert controller._answers.law == "pd" and controller._answers.gains.kp == 9.0


def test_defaults_are_the_benchmark(make_node):
    pidoc = make_node("pidoc")
    values = {name: pidoc.get_parameter(name).value
              for name in ("amplitude", "lam", "layers", "neurons", "window", "hop")}
    assert values == {"amplitude": 2.0, "lam": 1.0, "layers": 6, "neurons": 30,
                      "window": 3000, "hop": 3000}
    assert math.isnan(pidoc.get_parameter("x0").value)


def test_descriptors_carry_the_meaning_the_rule_and_the_range(make_node):
    pidoc = make_node("pidoc")
    (window,) = pidoc.describe_parameters(["window"])
    assert window.description == "samples per training window"
    assert window.additional_constraints == "must be an integer >= 2"
    assert window.integer_range[0].from_value == 2
    (threads,) = pidoc.describe_parameters(["threads"])
    assert threads.read_only
    (device,) = pidoc.describe_parameters(["device"])
    assert device.read_only and device.additional_constraints == "must be one of cpu, cuda, auto"


def test_device_auto_stays_auto_and_trains_where_torch_can(make_node):
    pidoc = make_node("pidoc", device="auto")
    assert pidoc.get_parameter("device").value == "auto"
    cfg = training_config(parameter_values(pidoc, pidoc.PARAMETERS))
    assert cfg.device == ("cuda" if torch.cuda.is_available() else "cpu")
