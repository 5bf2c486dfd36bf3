"""What drives the circuit: the external force and the controller's command, and in
lock-step the wait for the command that answers each sample.
`lockstep_turn` says when the next step may go; each refusal comes back as its reason.
"""
from __future__ import annotations

import math

from pidoc_ros.online.samples import force_problem


class Inputs:
    """The force (vdp/force) and the command (vdp/command), each a zero-order hold that falls
    back to 0 when none has come for `force_timeout` (in lock-step the command is held: a
    missed one keeps the last), and the counts of what came, was refused or did not match."""

    def __init__(self, values: dict):
        self.force, self._force_at = 0.0, -math.inf
        self.command, self._command_at = 0.0, -math.inf
        self.command_for: int | None = None                  # the stamp of the command applied
        self.waiting_for: tuple[int, float] | None = None    # lock-step: that stamp, since when
        self.forces_rejected = self.commands_rejected = self.commands_missed = 0
        self.commands_received = self.commands_unmatched = 0
        self.integrator_failures, self.last_failure = 0, ""
        self.configure(values, lockstep_set=True)

    def configure(self, values: dict, lockstep_set: bool) -> None:
        """The parameters as they now are; a set of `lockstep` waits for no answer."""
        self.force_timeout, self.force_limit = values["force_timeout"], values["force_limit"]
        self.lockstep_timeout = values["lockstep_timeout"]
        if lockstep_set:
            self.lockstep, self.waiting_for = values["lockstep"], None

    def start_episode(self) -> None:
        """No command of the last episode answers a sample of this one."""
        self.command_for = self.waiting_for = None

    def take_force(self, u: float, now: float) -> str | None:
        """Hold `u` from `now`; or why it is refused (and counted)."""
        problem = force_problem(u, self.force_limit)
        if problem is None:
            self.force, self._force_at = u, now
        else:
            self.forces_rejected += 1
        return problem

    def take_command(self, command: float | str, stamp: int, now: float,
                     latest: int | None) -> bool:
        """Whether `command` (or the reason it was refused, counted) holds from `now`: only
        the answer to a sample (`answers_a_sample`); one for any other stamp is a late or a
        stray one, and is counted."""
        if isinstance(command, str):
            self.commands_rejected += 1
            return False
        if not self.answers_a_sample(stamp, latest):
            self.commands_unmatched += 1
            return False
        self.commands_received += 1
        self.command, self._command_at, self.command_for = command, now, stamp
        return True

    def answers_a_sample(self, stamp: int, latest: int | None) -> bool:
        """Whether a command stamped `stamp` answers a sample this episode published (the
        latest at `latest`, None before the first): in lock-step the one waited for; running
        free, any up to the latest and none older than the one applied (a controller that
        answered a stray has a stamp from elsewhere)."""
        if self.lockstep:
            return self.waiting_for is not None and stamp == self.waiting_for[0]
        return latest is not None and stamp <= latest and (
            self.command_for is None or stamp >= self.command_for)

    def sent(self, stamp: int, now: float) -> None:
        """Lock-step: the sample at `stamp` is out; the next step waits for its answer."""
        self.waiting_for = (stamp, now)

    def lockstep_turn(self, now: float, paced: bool, last: bool) -> str:
        """Whether the next step of a lock-step goes: "step" for the first sample and once the
        answer came, when the pacing allows (`paced`); "missed" (counted) once none came within
        `lockstep_timeout`, the last command held; "" while it waits. After the episode's
        `last` sample there is no step to wait for: past the timeout it goes, not missed."""
        if self.waiting_for is None or self.command_for == self.waiting_for[0]:
            return "step" if paced else ""
        if now - self.waiting_for[1] <= self.lockstep_timeout:
            return ""
        if last:
            return "step"
        self.commands_missed += 1
        return "missed"

    def applied_force(self, now: float) -> float:
        """The command plus the force, each while it is fresh."""
        force = self.force if now - self._force_at <= self.force_timeout else 0.0
        if self.lockstep or now - self._command_at <= self.force_timeout:
            force += self.command
        return force

    def refuse(self, error: Exception) -> None:
        """The step failed under these inputs: drop them (the state before it is kept, and the
        step taken again without them)."""
        self.integrator_failures += 1
        self.last_failure = str(error)
        self.force = self.command = 0.0
