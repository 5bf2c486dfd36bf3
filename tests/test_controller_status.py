"""The controller's status: its values from the parts that keep them, and its level, which
warns of what is new since the last status."""
import math

from pidoc_ros.core.control import Gains
from pidoc_ros.nodes.controller.answers import Answers
from pidoc_ros.nodes.controller.held_commands import HeldCommands
from pidoc_ros.nodes.controller.model_choice import ModelChoice
from pidoc_ros.nodes.controller.model_waits import HeldAnswers
from pidoc_ros.nodes.controller.status import (
    RECENT_TROUBLE,
    Latencies,
    status_level,
    status_values,
)
from pidoc_ros.online.samples import Sample


class Failures:
    count, last = 0, ""


def values(answers: Answers | None = None, unacknowledged=()) -> dict:
    if answers is None:
        answers = Answers()
        answers.set("pd", "desired", 2.0, Gains())
    model = ModelChoice("pinn", 1.0, 10.0)
    model.keep_estimates({"pinn": 1.5}, "1.5", 4)
    held_answers = HeldAnswers(model, limit=10)
    held_answers.set(0, 1.0)
    return status_values(answers, model, held_answers, HeldCommands(10), Latencies(10),
                         Failures(), list(unacknowledged), 0.0)


def no_rise(*counts):
    return (0,) * len(counts)


def since_start(*counts):
    return counts


def test_the_values_name_the_model_in_use_and_the_counts_by_reason():
    answers = Answers()
    answers.set("pd", "trajectory", 2.0, Gains())
    answers.follow("bad_stamp")
    answers.follow("bad_stamp")
    answers.admit(Sample(0.0, 0.0, math.nan, math.nan))
    status = values(answers)
    assert (status["law"], status["reference"]) == ("pd", "trajectory")
    assert (status["mu_source"], status["mu_model"], status["model_window"]) == ("pinn", 1.5, 4)
    assert status["model_updates"] == 1 and status["samples_dropped"] == 1
    assert status["trajectories_rejected"] == 2 and status["trajectories_rejected_bad_stamp"] == 2
    assert status["waiting_for_model"] == "false" and status["unacknowledged_at_stop"] == ""
    assert math.isnan(status["latency_p50_ms"]) and math.isnan(status["latency_p99_ms"])
    assert set(RECENT_TROUBLE) <= set(status)


def test_the_latencies_are_the_latest_kept_in_milliseconds():
    latencies = Latencies(kept=3)
    for seconds in (9.0, 0.001, 0.002, 0.003):
        latencies.add(seconds)
    assert latencies.percentiles_ms(50, 100) == (2.0, 3.0)


def test_ok_with_samples_and_nothing_new_wrong():
    assert status_level(values(), no_rise, None) == ("OK", "pd, desired, mu_model 1.5")


def test_warn_while_no_sample_has_come():
    assert status_level(values(), no_rise, "/vdp/charge") == (
        "WARN", "pd, desired, mu_model 1.5, no sample has come on /vdp/charge")


def test_warn_of_each_count_that_rose_since_the_last_status_by_its_name():
    status = values()
    status.update(samples_dropped=3, model_rejected=1)
    assert status_level(status, since_start, None) == (
        "WARN", "pd, desired, mu_model 1.5, samples dropped: 3, models refused: 1")


def test_warn_once_stopped_before_every_command_was_acknowledged():
    level, message = status_level(values(unacknowledged=["/vdp/command"]), no_rise, None)
    assert level == "WARN" and message.endswith("stopped before every command was acknowledged")
