"""Every setting of one PIDOC run, validated once, with the paper's benchmark as defaults."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

MACHINE_EPSILON = float(np.finfo(float).eps)
REDUCTIONS = ("sum", "mean")
DATA_SCALES = ("2/Lam", "1/Lam")
DTYPES = ("float32", "float64")


class ConfigError(ValueError):
    """A setting out of its range; the message names the setting, the rule and the value."""


@dataclass(frozen=True)
class PidocConfig:
    """One run: the plant that makes the data, the network, the loss and L-BFGS-B.

    The L-BFGS-B options default to the authors' reference code (TensorFlow 1's
    ScipyOptimizerInterface): maxiter = maxfun = 2e5, maxcor = maxls = 50, ftol = eps.
    """

    # plant (the data of the free circuit) and the desired trajectory x_D = amplitude sin t
    mu: float = 1.0
    x0: float = 1.0
    v0: float = 0.0
    noise: float = 0.0
    amplitude: float = 2.0
    # loss
    lam: float = 1.0
    reduction: str = "sum"
    data_scale: str = "2/Lam"
    # network
    layers: int = 6
    neurons: int = 30
    dtype: str = "float32"
    seed: int = 0
    # optimiser
    adam_step: bool = True
    max_iter: int = 200_000
    max_fun: int = 200_000
    max_cor: int = 50
    max_ls: int = 50
    ftol: float = MACHINE_EPSILON
    gtol: float = 1e-5
    threads: int = 0

    def __post_init__(self):
        for problem in _problems(self):
            raise ConfigError(problem)

    def replace(self, **changes) -> "PidocConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def data_factor(self) -> float:
        """s in MSE_NN = |x_data - s x_pred|^2: scales the plant's amplitude 2 (or 1) to Lam."""
        return (2.0 if self.data_scale == "2/Lam" else 1.0) / self.amplitude


def field_names() -> list[str]:
    return [f.name for f in dataclasses.fields(PidocConfig)]


def _problems(cfg: PidocConfig):
    def finite(name, lower=-math.inf, strict=False):
        value = getattr(cfg, name)
        bad = not math.isfinite(value) or (value <= lower if strict else value < lower)
        if bad:
            rule = "a finite number" + (f" {'>' if strict else '>='} {lower:g}" if lower > -math.inf else "")
            yield f"{name} must be {rule} (got {value})"

    def integer(name, lower):
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lower:
            yield f"{name} must be an integer >= {lower} (got {value!r})"

    def choice(name, options):
        value = getattr(cfg, name)
        if value not in options:
            yield f"{name} must be one of {', '.join(options)} (got {value!r})"

    yield from finite("mu", 0.0)
    yield from finite("x0")
    yield from finite("v0")
    yield from finite("noise", 0.0)
    yield from finite("amplitude", 0.0, strict=True)
    if math.isnan(cfg.lam) or cfg.lam < 0.0:
        yield f"lam must be >= 0 or inf (got {cfg.lam})"
    yield from choice("reduction", REDUCTIONS)
    yield from choice("data_scale", DATA_SCALES)
    yield from integer("layers", 1)
    yield from integer("neurons", 1)
    yield from choice("dtype", DTYPES)
    yield from integer("seed", 0)
    if not isinstance(cfg.adam_step, bool):
        yield f"adam_step must be true or false (got {cfg.adam_step!r})"
    for name in ("max_iter", "max_fun", "max_cor", "max_ls"):
        yield from integer(name, 1)
    yield from finite("ftol", 0.0)
    yield from finite("gtol", 0.0)
    yield from integer("threads", 0)
