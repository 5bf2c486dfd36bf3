"""The controller's model: the parameter until an estimate of mu_source passes, every source's
estimate kept for a switch at run time, and the refused ones counted by what is wrong."""
import math

import pytest

from pidoc_ros.nodes.controller.model_choice import NO_WINDOW, ModelChoice

LIMIT = 10.0


def test_the_parameter_answers_until_an_estimate_of_the_source_passes():
    model = ModelChoice("pinn", 1.3, LIMIT)
    assert (model.mu, model.window, str(model)) == (1.3, NO_WINDOW, "1.3 (parameter)")
    taken, refused = model.keep_estimates({"pinn": 1.4987, "least_squares": 1.2}, "1.4987", 2)
    assert (taken, refused) == ("mu_model 1.3 -> 1.4987 (pinn, window 2)", None)
    assert (model.mu, model.window, model.updates, model.rejected) == (1.4987, 2, 1, 0)


@pytest.mark.parametrize("mu, written, problem", [
    (math.nan, "nan", "not_finite"), (-1.0, "-1.0", "negative"),
    (1e9, "1e9", "beyond_limit"), ("not_a_number", "one", "not_a_number")])
def test_an_impossible_estimate_is_refused_and_counted_and_the_one_in_use_stays(
        mu, written, problem):
    model = ModelChoice("pinn", 1.0, LIMIT)
    model.keep_estimates({"pinn": 1.5}, "1.5", 1)
    taken, refused = model.keep_estimates({"pinn": mu}, written, None)
    assert taken is None
    assert refused == (f"refused the pinn estimate {written!r} of window {NO_WINDOW}: "
                       f"{problem}; mu_model stays 1.5 (pinn, window 1) (1 refused in all)")
    assert (model.mu, model.updates, model.rejected) == (1.5, 1, 1)


def test_with_the_parameter_as_source_estimates_change_and_count_nothing():
    model = ModelChoice("parameter", 1.3, LIMIT)
    assert model.keep_estimates({"pinn": 1.5, "least_squares": math.nan}, "", 1) == (None, None)
    assert (model.mu, model.updates, model.rejected) == (1.3, 0, 0)


def test_a_switch_of_source_takes_the_latest_estimate_of_the_new_one_at_once():
    model = ModelChoice("pinn", 2.0, LIMIT)
    model.keep_estimates({"pinn": 1.5, "least_squares": 1.2}, "1.5", 1)
    # 1.2 of window 1 stays
    model.keep_estimates({"pinn": 1.6, "least_squares": math.nan}, "1.6", 2)
    note = model.set("least_squares", 2.0, LIMIT, {"mu_source"})
    assert note == "mu_source least_squares: mu_model 1.6 -> 1.2 (least_squares, window 1)"
    assert model.mu == 1.2 and model.updates == 2       # counted for the source in use then
    note = model.set("parameter", 2.0, LIMIT, {"mu_source"})
    assert note == "mu_source parameter: mu_model 1.2 -> 2 (parameter)"
    assert (model.mu, model.window) == (2.0, NO_WINDOW)


def test_the_parameter_set_while_an_estimate_is_in_use_changes_nothing_and_says_so():
    model = ModelChoice("pinn", 1.0, LIMIT)
    model.keep_estimates({"pinn": 1.5}, "1.5", 3)
    assert model.set("pinn", 2.0, LIMIT, {"mu_model"}) == (
        "mu_model parameter set to 2: not in use while mu_source = pinn; mu_model stays "
        "1.5 (pinn, window 3)")
    assert model.mu == 1.5
    assert model.set("pinn", 2.0, LIMIT, {"kp"}) is None


def test_the_parameter_set_while_it_is_in_use_is_the_model_from_then_on():
    model = ModelChoice("parameter", 1.0, LIMIT)
    assert model.set("parameter", 1.25, LIMIT, {"mu_model"}) == "mu_model 1 -> 1.25 (parameter)"
    assert model.mu == 1.25


def test_the_limit_applies_to_the_estimates_that_come_after_it_is_set():
    model = ModelChoice("pinn", 1.0, LIMIT)
    model.keep_estimates({"pinn": 5.0}, "5.0", 1)
    model.set("pinn", 1.0, 4.0, {"model_mu_limit"})
    assert model.mu == 5.0
    assert model.keep_estimates({"pinn": 5.0}, "5.0", 2)[1].startswith(
        "refused the pinn estimate '5.0' of window 2: beyond_limit")


def test_a_message_without_the_sources_estimate_and_a_window_sent_again_change_nothing():
    model = ModelChoice("output_error", 1.0, LIMIT)
    assert model.keep_estimates({"pinn": None, "output_error": 1.5}, "1.5", 4) == (
        "mu_model 1 -> 1.5 (output_error, window 4)", None)
    assert model.keep_estimates({"pinn": 1.4, "output_error": 1.5}, "1.5", 4) == (None, None)
    unreadable = "not_a_number"
    assert model.keep_estimates({"pinn": None, "output_error": unreadable}, "x", 5)[1] is not None
    assert model.keep_estimates({"pinn": 1.4, "output_error": unreadable}, "x", 5) == (None, None)
    assert (model.mu, model.updates, model.rejected) == (1.5, 1, 1)
    model.set("pinn", 1.0, LIMIT, {"mu_source"})
    assert (model.mu, model.window) == (1.4, 5)


def test_a_windows_second_message_after_the_next_windows_first_does_not_undo_it():
    """Least squares' estimates of windows 3 and 4 came first; the network's message of
    window 3, late behind its training, carries window 3's again: the model stays window 4's."""
    model = ModelChoice("least_squares", 1.0, LIMIT)
    model.keep_estimates({"pinn": None, "least_squares": 1.4998}, "1.4998", 3)
    model.keep_estimates({"pinn": None, "least_squares": 1.4997}, "1.4997", 4)
    assert model.keep_estimates({"pinn": 1.51, "least_squares": 1.4998}, "1.4998", 3) == \
        (None, None)
    assert (model.mu, model.window, model.updates) == (1.4997, 4, 2)
