"""vdp_sim's status on /diagnostics: its values, and the level they give.
"""
from __future__ import annotations

from dataclasses import dataclass

from pidoc_ros.nodes.sim.stepping import Stepping


@dataclass(frozen=True)
class Stop:
    """What did not get through at the stop: the messages of the last step never published,
    and the streams a reader had not acknowledged everything of within `ack_s` (what it had
    not, it loses)."""
    unsent: int = 0
    unacknowledged: tuple[str, ...] = ()
    ack_s: float = 0.0

    def __bool__(self) -> bool:
        return bool(self.unsent or self.unacknowledged)

    def losses(self) -> str:
        return (f"{self.unsent} messages of the last step never published (a reader's full "
                f"queue held them back); readers of {', '.join(self.unacknowledged) or 'no topic'}"
                f" had not acknowledged everything within {self.ack_s:g} s, and lose what they "
                "had not")


def status_values(stepping: Stepping, waiting: bool, publish_failures, stop: Stop) -> dict:
    """`waiting`: for subscribers before the first step; `publish_failures`: the messages
    given up (a `flow.PublishFailures`)."""
    episode, inputs, outbox = stepping.episode, stepping.inputs, stepping.outbox
    state = "finished" if episode.finished else "waiting" if waiting else "running"
    return {"state": state, "t": episode.step * episode.dt,
            "samples_published": episode.step, "mu": episode.stepper.mu,
            "real_time_factor": stepping.pacing.real_time_factor, "force": inputs.force,
            "forces_rejected": inputs.forces_rejected, "command": inputs.command,
            "commands_received": inputs.commands_received,
            "commands_rejected": inputs.commands_rejected,
            "commands_missed": inputs.commands_missed,
            "commands_unmatched": inputs.commands_unmatched, "lockstep": inputs.lockstep,
            "episode": stepping.episodes, "integrator_failures": inputs.integrator_failures,
            "last_integrator_failure": inputs.last_failure,
            "held_back": outbox.held_back["charge"],
            "truth_held_back": outbox.held_back["truth"],
            "held_back_s": outbox.held_back_s,
            "publish_failures": publish_failures.count,
            "last_publish_failure": publish_failures.last,
            "unsent_at_stop": stop.unsent,
            "unacknowledged_at_stop": " ".join(stop.unacknowledged)}


def status_level(values: dict, problems, stop: Stop) -> tuple[str, str]:
    """ERROR while the integrator or a publish failed since the last status, or samples were
    lost at the stop; WARN while inputs were refused or a reader held stepping back since
    then; OK otherwise. `problems`: the counts' rises since the last status (a `Rises`)."""
    state = values["state"]
    failed, refused, held, unpublished = problems.since_last(
        values["integrator_failures"], values["forces_rejected"] + values["commands_rejected"],
        values["held_back"] + values["truth_held_back"], values["publish_failures"])
    if failed:
        return "ERROR", f"{state}; integrator failed: {values['last_integrator_failure']}"
    if unpublished:
        return "ERROR", f"{state}; {unpublished} messages failed to publish: " \
                        f"{values['last_publish_failure']}"
    if stop:
        return "ERROR", f"{state}; {stop.losses()}"
    if refused:
        return "WARN", f"{state}; {refused} forces or commands refused"
    if held:
        return "WARN", f"{state}; held back by a reader of vdp/charge or vdp/truth"
    return "OK", state
