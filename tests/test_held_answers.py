"""The answers held for a model: every wait_for_model-th sample, only with an estimator as
mu_source, released by a new estimate, a timeout or waiting switched off, in order."""
import pytest

from pidoc_ros.nodes.controller.model_choice import ModelChoice
from pidoc_ros.nodes.controller.model_waits import HeldAnswers
from pidoc_ros.online.samples import Sample

DT = 0.01


def held(source: str = "pinn", every: int = 3, timeout: float = 1.0) -> HeldAnswers:
    answers = HeldAnswers(ModelChoice(source, 1.0, 10.0), limit=100)
    answers.set(every, timeout)
    return answers


def offer(answers: HeldAnswers, k: int) -> bool:
    sample = Sample(k * DT, 0.0, 0.0, 0.0)
    return answers.at_once(k, sample)


def test_every_third_sample_is_held_and_those_after_it_wait_behind_it():
    answers = held()
    assert [offer(answers, k) for k in range(5)] == [True, True, False, False, False]
    assert answers.due(10.0) == ([], [("holding the answer to t = 0.02 s until a new pinn "
                                       "estimate comes", None)])
    assert answers.waiting and len(answers) == 3
    answers.model.keep_estimates({"pinn": 1.5}, "1.5", 1)
    items, notes = answers.due(12.5)
    assert items == [2, 3, 4] and not answers.waiting
    assert notes == [("the answer to t = 0.02 s released after 2.5 s by window 1's estimate; "
                      "mu_model 1.5 (pinn, window 1)", None)]


def test_with_the_parameter_as_source_no_answer_waits():
    answers = held(source="parameter", every=1)
    assert all(offer(answers, k) for k in range(5))


def test_past_the_timeout_the_held_answer_goes_with_a_warning():
    answers = held(timeout=0.5)
    for k in range(3):
        offer(answers, k)
    answers.due(10.0)
    assert answers.due(10.2) == ([], [])
    items, [(info, warning)] = answers.due(10.6)
    assert items == [2] and answers.waits.timed_out == 1
    assert info.endswith("released after 0.6 s by model_wait_timeout (0.5 s); mu_model 1 "
                         "(parameter)")
    assert warning == ("no new pinn estimate came within model_wait_timeout: answered "
                       "t = 0.02 s with mu_model 1 (parameter) (1 timed out in all)")


@pytest.mark.parametrize("switch_off", [
    lambda answers: answers.set(0, 1.0),
    lambda answers: answers.model.set("parameter", 1.0, 10.0, {"mu_source"})])
def test_switching_waiting_off_releases_the_held_answer(switch_off):
    answers = held()
    for k in range(3):
        offer(answers, k)
    answers.due(10.0)
    switch_off(answers)
    items, [(info, warning)] = answers.due(10.1)
    assert items == [2] and warning is None and info.endswith("as waiting for models is off; "
                                                             "mu_model 1 (parameter)")
