import math

import pytest

from pidoc_ros.config import MACHINE_EPSILON, ConfigError, PidocConfig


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
    ({"lam": -2.0}, "lam must be >= 0 or inf (got -2.0)"),
    ({"lam": math.nan}, "lam must be >= 0 or inf (got nan)"),
    ({"reduction": "max"}, "reduction must be one of sum, mean (got 'max')"),
    ({"data_scale": "3/Lam"}, "data_scale must be one of 2/Lam, 1/Lam (got '3/Lam')"),
    ({"dtype": "float16"}, "dtype must be one of float32, float64 (got 'float16')"),
    ({"x0": math.inf}, "x0 must be a finite number (got inf)"),
    ({"max_iter": 0}, "max_iter must be an integer >= 1 (got 0)"),
    ({"noise": -0.1}, "noise must be a finite number >= 0 (got -0.1)"),
    ({"adam_step": 1}, "adam_step must be true or false (got 1)"),
])
def test_invalid_settings_are_refused_with_the_rule(changes, message):
    with pytest.raises(ConfigError) as error:
        PidocConfig(**changes)
    assert str(error.value) == message


def test_lam_zero_and_inf_are_valid():
    assert PidocConfig(lam=0.0).lam == 0.0
    assert PidocConfig(lam=math.inf).lam == math.inf


def test_replace_validates_too():
    with pytest.raises(ConfigError, match="layers"):
        PidocConfig().replace(layers=-3)
    assert PidocConfig().replace(layers=3).to_dict()["layers"] == 3
