import math
import subprocess
import sys

import pytest
import torch

from pidoc_ros.core.config import MACHINE_EPSILON, SETTINGS, ConfigError, PidocConfig
from pidoc_ros.core.settings import Setting


def test_defaults_are_the_benchmark_and_the_reference_optimiser():
    cfg = PidocConfig()
    assert (cfg.amplitude, cfg.mu, cfg.x0, cfg.v0, cfg.lam) == (2.0, 1.0, 1.0, 0.0, 1.0)
    assert (cfg.layers, cfg.neurons, cfg.reduction, cfg.data_scale) == (6, 30, "sum", "2/Lam")
    assert (cfg.max_iter, cfg.max_fun, cfg.max_cor, cfg.max_ls) == (200_000, 200_000, 50, 50)
    assert cfg.ftol == MACHINE_EPSILON and cfg.adam_step and cfg.dtype == "float32"


@pytest.mark.parametrize("changes, message", [
    ({"layers": 0}, "layers must be an integer >= 1 (got 0)"),
    ({"neurons": 2.5}, "neurons must be an integer >= 1 (got 2.5)"),
    ({"mu": -1.0}, "mu must be a finite number >= 0 (got -1.0)"),
    ({"amplitude": 0.0}, "amplitude must be a finite number > 0 (got 0.0)"),
    ({"lam": -2.0}, "lam must be a number >= 0 or inf (got -2.0)"),
    ({"lam": math.nan}, "lam must be a number >= 0 or inf (got nan)"),
    ({"lam": -math.inf}, "lam must be a number >= 0 or inf (got -inf)"),
    ({"reduction": "max"}, "reduction must be one of sum, mean (got 'max')"),
    ({"data_scale": "3/Lam"}, "data_scale must be one of 2/Lam, 1/Lam (got '3/Lam')"),
    ({"dtype": "float16"}, "dtype must be one of float32, float64 (got 'float16')"),
    ({"x0": math.inf}, "x0 must be a finite number (got inf)"),
    ({"max_iter": 0}, "max_iter must be an integer >= 1 (got 0)"),
    ({"noise": -0.1}, "noise must be a finite number >= 0 (got -0.1)"),
    ({"adam_step": 1}, "adam_step must be true or false (got 1)"),
    ({"device": "gpu"}, "device must be one of cpu, cuda, auto (got 'gpu')"),
])
def test_invalid_settings_are_refused_with_the_rule(changes, message):
    with pytest.raises(ConfigError) as error:
        PidocConfig(**changes)
    assert str(error.value) == message


def test_auto_is_resolved_to_the_device_that_will_run_it():
    cfg = PidocConfig(device="auto")
    assert cfg.device == ("cuda" if torch.cuda.is_available() else "cpu")
    assert cfg.to_dict()["device"] == cfg.device == cfg.replace(seed=1).device


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is available here: cuda is accepted")
def test_cuda_without_one_is_refused_before_anything_trains_with_what_to_do():
    with pytest.raises(ConfigError) as error:
        PidocConfig(device="cuda")
    assert str(error.value).startswith(
        "device: cuda was asked for but torch.cuda.is_available() is False (this torch build: "
        f"{torch.__version__}; ")
    if torch.version.cuda is None:
        assert str(error.value).endswith("; install the CUDA build, README)")


@pytest.mark.graph
def test_a_cpu_configuration_does_not_load_torch():
    """pidoc-train checks its flags before the seconds that loading torch takes."""
    check = ("import sys; from pidoc_ros.core.config import PidocConfig; PidocConfig(); "
             "sys.exit('torch' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", check], timeout=60).returncode == 0


def test_lam_zero_and_inf_are_valid():
    assert PidocConfig(lam=0.0).lam == 0.0
    assert PidocConfig(lam=math.inf).lam == math.inf


def test_replace_validates_too():
    with pytest.raises(ConfigError, match="layers"):
        PidocConfig().replace(layers=-3)
    assert PidocConfig().replace(layers=3).to_dict()["layers"] == 3


def test_every_setting_has_help_and_its_default_keeps_its_rule():
    for name, setting in SETTINGS.items():
        assert setting.name == name and setting.help
        assert setting.problem(setting.default) is None
        assert getattr(PidocConfig(), name) == setting.default


@pytest.mark.parametrize("setting, value, problem", [
    (Setting("n", 3, "a count", lower=2), 1, "must be an integer >= 2 (got 1)"),
    (Setting("n", 3, "a count", lower=2), 2.0, "must be an integer >= 2 (got 2.0)"),
    (Setting("n", 3, "a count", lower=2), True, "must be an integer >= 2 (got True)"),
    (Setting("dt", 0.1, "a step", lower=0.0, lower_open=True), 0.0,
     "must be a finite number > 0 (got 0.0)"),
    (Setting("f", 0.5, "a fraction", lower=0.0, upper=1.0), 1.5,
     "must be a finite number >= 0 and <= 1 (got 1.5)"),
    (Setting("f", 0.5, "a fraction", lower=0.0, upper=1.0), math.inf,
     "must be a finite number >= 0 and <= 1 (got inf)"),
    (Setting("x0", math.nan, "a position", allow_nan=True), math.inf,
     "must be a number or nan (got inf)"),
    (Setting("mode", "a", "a mode", choices=("a", "b")), "c", "must be one of a, b (got 'c')"),
    (Setting("flag", True, "a switch"), "yes", "must be true or false (got 'yes')"),
    (Setting("path", "", "a path"), 3, "must be a string (got 3)"),
])
def test_a_setting_refuses_what_breaks_its_rule_in_words(setting, value, problem):
    assert setting.problem(value) == problem


@pytest.mark.parametrize("setting, value", [
    (Setting("n", 3, "a count", lower=2), 2),
    (Setting("x0", math.nan, "a position", allow_nan=True), math.nan),
    (Setting("lam", 1.0, "a weight", lower=0.0, allow_inf=True), math.inf),
    (Setting("f", 0.5, "a fraction", lower=0.0), 3),                 # an int where a float goes
])
def test_a_setting_accepts_what_keeps_its_rule(setting, value):
    assert setting.problem(value) is None


def test_a_default_that_breaks_its_own_rule_is_a_programming_error():
    with pytest.raises(ValueError, match="breaks its own rule"):
        Setting("n", 0, "a count", lower=1)
