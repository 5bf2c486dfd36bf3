"""The simulator's stepping, without ROS: episodes of the circuit's samples on the grid k dt,
paced, in lock-step with a controller when asked, each step's truth and sample out in order.
`Stepping` takes the parameters, a way to publish and a way to report what it meets on the
way.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from pidoc_ros.core.plant import add_noise
from pidoc_ros.nodes.sim.inputs import Inputs
from pidoc_ros.nodes.sim.outbox import Outbox
from pidoc_ros.nodes.sim.pacing import Pacing
from pidoc_ros.nodes.sim.vdp import VdpStepper
from pidoc_ros.online.samples import to_nanoseconds

REPORT_PERIOD_S = 5.0       # wall seconds between the reports of the stepping rate


class MeasurementNoise(NamedTuple):
    """vdp_sim's noise parameters, under their names: the standard deviations of each
    channel's relative noise (x (1 + sigma N)) and additive noise (+ sigma N, in the
    channel's units)."""
    noise: float = 0.0
    noise_current: float = 0.0
    noise_additive: float = 0.0
    noise_current_additive: float = 0.0

    @classmethod
    def of(cls, values: dict) -> MeasurementNoise:
        return cls(*(values[name] for name in cls._fields))


def measured(x: float, x_dot: float, noise: MeasurementNoise,
             rng: np.random.Generator) -> tuple[float, float]:
    """The charge and the current as measured, each value (1 + relative N) + additive N. One
    draw per nonzero standard deviation (none for a 0), in this order: the charge's relative,
    the charge's additive, the current's relative, the current's additive. So with `noise`
    alone the samples are those of the batch run's `add_noise`, draw for draw, and zero
    additive noise leaves every draw as it was before additive noise existed."""
    return (float(add_noise(x, noise.noise, rng, noise.noise_additive)),
            float(add_noise(x_dot, noise.noise_current, rng, noise.noise_current_additive)))


class Sampled(NamedTuple):
    t: float
    x: float
    x_dot: float
    charge: float               # x as measured
    current: float              # x' as measured
    force: float                # held over the step to this sample (0 for the first)


class Episode:
    """An episode of the circuit from (x0, v0) at t = 0: each sample on the grid k dt, stepped
    to under the force held over the step before it and measured as `measured` draws it.
    `step` counts the samples taken; a sample is drawn once, and taken when it is out."""

    def __init__(self, mu: float, x0: float, v0: float, dt: float, rng: np.random.Generator,
                 duration: float = 0.0):
        self.stepper = VdpStepper(mu, x0, v0)
        self.dt, self.duration = dt, duration
        self.step = 0                   # samples taken; the next is at step * dt
        self.finished = False
        self._rng = rng

    def sample(self, force: float, noise: MeasurementNoise) -> Sampled:
        """The next sample, stepped to under `force` (a RuntimeError of LSODA leaves the state
        as it was, to step again)."""
        t = self.step * self.dt
        if self.step > 0:
            self.stepper.advance_to(t, force)
        else:
            force = 0.0
        x, x_dot = self.stepper.state
        return Sampled(t, x, x_dot, *measured(x, x_dot, noise, self._rng), force)

    def taken(self) -> None:
        self.step += 1

    @property
    def duration_reached(self) -> bool:
        """Past `duration` stepping stops (0: it never does)."""
        return bool(self.duration) and self.step * self.dt > self.duration + 1e-9

    @property
    def latest_s(self) -> float:
        """The simulated time of the latest sample (0 before the first)."""
        return max(self.step - 1, 0) * self.dt


class Stepping:
    """vdp_sim's stepping: the episode, its inputs, its pacing and its outbox. `publish(stream,
    (t, x, x', u))` sends a step's message of one of `outbox.STREAMS` (False: a full reader
    refused it); `report(event, detail)` hears what the node logs: "finished" (the duration
    was reached), "missed" (a lock-step's command), "failed" (the integrator, the error),
    "held" (by a reader, the stream) and "progress" (the samples a second since the last)."""

    def __init__(self, values: dict, publish: Callable[[str, tuple], bool],
                 report: Callable[[str, object], None],
                 clock: Callable[[], float] = time.monotonic):
        self.dt, self.duration = values["dt"], values["duration"]
        self.initial = (values["x0"], values["v0"])
        self.measurement_noise = MeasurementNoise.of(values)
        self.inputs = Inputs(values)
        self.pacing = Pacing(self.dt, values["real_time_factor"])
        self.outbox = Outbox(clock)
        self.episodes = 0               # resets so far
        self._rng = np.random.default_rng(values["seed"])
        self._publish, self._report, self._clock = publish, report, clock
        self._start_episode(values["mu"])

    def _start_episode(self, mu: float) -> None:
        """Time 0, state (x0, v0): the start, and every reset."""
        self.episode = Episode(mu, *self.initial, self.dt, self._rng, self.duration)
        self.inputs.start_episode()
        self.outbox.clear()
        self._clock_step = -1           # the step whose time /clock last carried
        self._reported = (self._clock(), 0)
        self.pacing.restart(self._clock(), 0)

    def reset(self) -> None:
        self.episodes += 1
        self._start_episode(self.episode.stepper.mu)

    def configure(self, changed: set[str], values: dict) -> None:
        """The parameters as a set left them (`changed`: the names set)."""
        if "mu" in changed:
            self.episode.stepper.mu = values["mu"]
        if "real_time_factor" in changed:
            self.pace(values["real_time_factor"])
        self.inputs.configure(values, lockstep_set="lockstep" in changed)
        self.measurement_noise = MeasurementNoise.of(values)

    def pace(self, real_time_factor: float) -> None:
        """Pace the steps from here on (a wait for readers does not count against them)."""
        self.pacing.restart(self._clock(), self.episode.step, real_time_factor)

    def latest_ns(self) -> int | None:
        """The latest sample's stamp (None before the first)."""
        return to_nanoseconds(self.episode.latest_s) if self.episode.step else None

    def clock_due(self) -> bool:
        """Whether a step was taken since /clock last carried the time reached."""
        if self.episode.step == 0 or self.episode.step - 1 == self._clock_step:
            return False
        self._clock_step = self.episode.step - 1
        return True

    def step_on(self, slice_s: float) -> None:
        """Step as far as the pacing says, within `slice_s` of wall time; in lock-step, the
        one step its turn allows (the first, the answered, or one past the timeout)."""
        if self.inputs.lockstep:
            now = self._clock()
            paced = self.pacing.steps_due(now, self.episode.step) > 0
            turn = self.inputs.lockstep_turn(now, paced, self.episode.duration_reached)
            if turn == "missed":
                self._report("missed", None)
            if turn:
                self._lockstep_step()
            return
        start = self._clock()
        due, stepped = self.pacing.steps_due(start, self.episode.step), 0
        while stepped < due and self._clock() - start < slice_s and self.advance():
            stepped += 1

    def take_command(self, command: float | str, stamp: int) -> bool:
        """`Inputs.take_command`; in lock-step the answer lets the next step go, when the
        pacing allows."""
        now = self._clock()
        if not self.inputs.take_command(command, stamp, now, self.latest_ns()):
            return False
        if self.inputs.lockstep and self.pacing.steps_due(now, self.episode.step) > 0:
            self._lockstep_step()
        return True

    def _lockstep_step(self) -> None:
        if self.advance():
            self.inputs.sent(self.latest_ns(), self._clock())

    def advance(self) -> bool:
        """The next sample, while the duration allows; False once stepping has stopped, or
        while a reader holds the last one back."""
        if not self.outbox:
            if self.episode.duration_reached:
                self.episode.finished = True
                self._report("finished", None)
                return False
            try:
                sample = self.episode.sample(self.inputs.applied_force(self._clock()),
                                             self.measurement_noise)
            except RuntimeError as error:
                self.inputs.refuse(error)
                self._report("failed", error)
                return False
            self.outbox.load({"truth": (sample.t, sample.x, sample.x_dot, sample.force),
                              "charge": (sample.t, sample.charge, sample.current, sample.force)})
        return self._send()

    def _send(self) -> bool:
        """This step's truth, then its sample; what a full reader refuses waits, in order.
        The step is taken when the sample is out, with its truth out before it (a lock-step
        controller answers the sample: nothing of the step is left then)."""
        held = self.outbox.send(self._publish)
        if held is not None:
            self._report("held", held)
            return False
        self.episode.taken()
        return True

    def report_progress(self) -> None:
        """Every REPORT_PERIOD_S while the episode runs: the samples a second since the last."""
        now, (then, count) = self._clock(), self._reported
        if now - then >= REPORT_PERIOD_S and not self.episode.finished:
            self._report("progress", (self.episode.step - count) / (now - then))
            self._reported = (now, self.episode.step)
