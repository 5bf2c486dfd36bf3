"""The lock-step loop of `pidoc-compare` in one process, step for step as the graph runs it:
vdp_sim's stepper and noise draws, vdp_controller's law on the measured sample, the command
held over the next step, stamps through nanoseconds. A row's deterministic figures come out
in a second or two, to the digits the graph gives."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pidoc_ros.core.control import Gains, control, desired_reference
from pidoc_ros.core.plant import PAPER_DT
from pidoc_ros.nodes.sim.stepping import Episode, MeasurementNoise
from pidoc_ros.online.samples import NANO, to_nanoseconds


@dataclass
class Loop:
    t: np.ndarray              # the samples' stamps, as the nodes read them
    x: np.ndarray              # the published (measured) charge
    x_dot: np.ndarray          # the published current
    x_true: np.ndarray
    effort: np.ndarray         # the force over the step that led to each sample


def drift_from(at_s: float, mu: float, dt: float) -> tuple[int, float]:
    """A drift set after the sample at `at_s` (`pidoc-compare`'s rows): `lockstep`'s (k, mu),
    the plant's mu from the step to the next sample on."""
    return round(at_s / dt) + 1, mu


def stamp_seconds(seconds: float) -> float:
    total = to_nanoseconds(seconds)
    return total // NANO + (total % NANO) * 1e-9


def lockstep(mu: float, samples: int = 3000, *, noise: float = 0.0, noise_current: float = 0.0,
             noise_additive: float = 0.0, noise_current_additive: float = 0.0, seed: int = 0,
             law: str = "feedback_linearization", amplitude: float = 2.0,
             mu_model: Callable[[int, Loop], float] = lambda k, loop: 1.0,
             drift: tuple[int, float] | None = None, dt: float = PAPER_DT) -> Loop:
    """`mu_model(k, loop)`: the controller's model when it answers sample k, given the
    samples 0 .. k so far; `drift` (k, mu): the plant's mu from the step to sample k on; the
    noise arguments are vdp_sim's parameters of the same names."""
    episode = Episode(mu, 1.0, 0.0, dt, np.random.default_rng(seed))
    measurement_noise = MeasurementNoise(noise, noise_current, noise_additive,
                                         noise_current_additive)
    loop = Loop(*(np.zeros(samples) for _ in range(5)))
    command = 0.0
    for k in range(samples):
        if drift is not None and k == drift[0]:
            episode.stepper.mu = drift[1]
        sample = episode.sample(command, measurement_noise)
        episode.taken()
        t = stamp_seconds(sample.t)
        loop.t[k], loop.x[k], loop.x_dot[k], loop.x_true[k] = \
            t, sample.charge, sample.current, sample.x
        loop.effort[k] = sample.force
        command, _ = control(law, desired_reference(t, amplitude), sample.charge, sample.current,
                             Gains(mu_model=mu_model(k, loop)))
    return loop
