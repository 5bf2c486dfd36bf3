import math

import numpy as np
import pytest

from pidoc_ros.core.metrics import (
    paper_error_as_published,
    period,
    phase_lag,
    plant_tracking,
    trajectory_metrics,
)

T = np.linspace(0.0, 10 * math.pi, 3000)     # whole periods: RMS values in closed form


@pytest.mark.parametrize("shift", [-2.0, -0.4, 0.0, 0.3, 1.2, 3.0])
def test_shifted_desired_gives_its_shift_as_phase_lag(shift):
    amplitude = 2.0
    x = amplitude * np.sin(T - shift)
    metrics = trajectory_metrics(T, x, amplitude * np.cos(T - shift), -x, amplitude)
    assert metrics["phase_lag_s"] == pytest.approx(shift, abs=1e-9)
    assert metrics["amplitude"] == pytest.approx(amplitude, abs=1e-3)
    assert metrics["radius_mean"] == pytest.approx(amplitude, abs=1e-12)
    assert metrics["period_s"] == pytest.approx(2 * math.pi, abs=1e-4)
    # |Lam sin(t - s) - Lam sin t| = 2 Lam |sin(s/2)| |cos(t - s/2)|: RMS 2 Lam |sin(s/2)| / sqrt 2
    expected_rmse = math.sqrt(2.0) * amplitude * abs(math.sin(shift / 2))
    assert metrics["rmse_x"] == pytest.approx(expected_rmse, rel=1e-3, abs=1e-12)
    assert metrics["rmse_xdot"] == pytest.approx(expected_rmse, rel=1e-3, abs=1e-12)
    assert metrics["rmse_xddot"] == pytest.approx(expected_rmse, rel=1e-3, abs=1e-12)


def test_phase_lag_is_independent_of_amplitude_and_spacing():
    t = np.sort(np.random.default_rng(0).uniform(3.0, 20.0, 700))
    assert phase_lag(t, 0.1 * np.sin(t - 0.7)) == pytest.approx(0.7, abs=1e-9)


def test_period_of_a_slower_oscillation():
    assert period(T, np.sin(2 * math.pi * T / 6.6)) == pytest.approx(6.6, abs=1e-3)
    assert math.isnan(period(T[:100], np.sin(T[:100])))


def test_zero_trajectory_scores():
    amplitude = 2.0
    zero = np.zeros_like(T)
    metrics = trajectory_metrics(T, zero, zero, None, amplitude)
    assert metrics["abs_mean_rel_error"] == pytest.approx(1.0)
    assert metrics["rmse_x"] == pytest.approx(amplitude / math.sqrt(2), rel=1e-3)
    assert math.isnan(metrics["rmse_xddot"]) and math.isnan(metrics["period_s"])
    assert metrics["amplitude"] == 0.0 and metrics["radius_mean"] == 0.0
    # the paper's printed figure, as docs/paper_results.md says: x = 0 scores 2.13e-4
    assert metrics["paper_error_as_published"] == pytest.approx(2.13e-4, abs=0.01e-4)


def test_paper_error_as_published_closed_form():
    x_reference = np.full(4, 2.0)
    assert paper_error_as_published(np.array([1.0, 3.0, 2.0, 2.0]), x_reference, 2.0) == \
        pytest.approx((2.0 / 4) / 2.0 / 4)


def test_relative_error_skips_the_zeros_of_the_desired_trajectory():
    x = 2.0 * np.sin(T) * 1.1
    metrics = trajectory_metrics(T, x, 2.2 * np.cos(T), -x, 2.0)
    assert metrics["abs_mean_rel_error"] == pytest.approx(0.1, rel=1e-9)


def test_plant_tracking_measures_after_the_first_period_and_the_whole_effort():
    t = np.linspace(0.0, 12.0, 1201)
    x = 2.0 * np.sin(t) + np.where(t < 2 * np.pi, 1.0, 0.01)      # off at first, then close
    effort = np.where(t < 1.0, 3.0, -1.0)
    figures = plant_tracking(t, x, effort, 2.0)
    assert figures["plant_rmse_x"] == pytest.approx(0.01)
    assert figures["plant_max_abs_error"] == pytest.approx(0.01)
    assert figures["effort_max"] == 3.0
    assert figures["effort_rms"] == pytest.approx(np.sqrt(np.mean(effort ** 2)))
    assert np.isnan(plant_tracking(t[:100], x[:100], effort[:100], 2.0)["plant_rmse_x"])


def test_plant_tracking_against_the_reference_in_force_only_where_there_was_one():
    t = np.linspace(0.0, 12.0, 1201)
    reference = 1.5 * np.sin(t)
    x = reference + 0.02
    reference[t > 10.0] = np.nan                      # the reference ran out
    x[t > 10.0] = 5.0                                 # what the plant did then does not count
    figures = plant_tracking(t, x, np.zeros_like(t), 2.0, reference)
    assert figures["plant_reference_rmse_x"] == pytest.approx(0.02)
    assert np.isnan(plant_tracking(t, x, np.zeros_like(t), 2.0)["plant_reference_rmse_x"])
