"""The monitor's history of one plant stream: in order, bounded, started again at a reset,
and cut into spans by stamp; and of a controller's references: by stamp, nan where none was
in force, bounded, and started again with a new time base."""
import math

import numpy as np

from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory
from pidoc_ros.online.samples import Sample

DT = 0.01


def samples(first: int, count: int, effort=math.nan):
    return [Sample(k * DT, math.sin(k * DT), math.cos(k * DT), effort)
            for k in range(first, first + count)]


def test_samples_come_back_by_span_with_a_missing_force_as_zero():
    history = PlantHistory(kept=1000)
    for sample in samples(0, 50):
        history.add_sample(sample)
    t, values = history.over(0.1, 0.2)
    assert np.allclose(t, np.arange(10, 21) * DT)
    assert np.allclose(values[0], np.sin(t)) and np.allclose(values[1], np.cos(t))
    assert np.all(values[2] == 0.0)
    assert (history.received, history.accepted, history.oldest) == (50, 50, 0.0)
    assert history.latest == 49 * DT


def test_a_refused_sample_is_counted_by_its_reason_and_gives_nothing():
    history = PlantHistory(kept=1000)
    assert not history.add_sample("not_finite")
    assert history.dropped == {"not_finite": 1} and history.received == 1
    assert history.latest == -math.inf


def test_the_oldest_tenth_goes_once_the_history_is_full():
    history = PlantHistory(kept=100)
    for sample in samples(0, 101):
        history.add_sample(sample)
    assert len(history.t) == 91 and history.oldest == 10 * DT and history.latest == 100 * DT


def test_a_reset_of_the_simulator_starts_the_history_again():
    history = PlantHistory(kept=1000)
    for sample in samples(0, 300) + samples(0, 20):
        history.add_sample(sample)
    assert history.timeline.restarts == 1
    assert history.oldest == 0.0 and history.latest < 0.2


def commands(first: int, count: int, reference=0.5):
    return [Sample(k * DT, reference, math.nan, math.nan) for k in range(first, first + count)]


def test_the_reference_is_found_at_each_samples_stamp_and_nan_where_none_was():
    history = ReferenceHistory(kept=1000)
    for command in commands(0, 10) + commands(10, 5, reference=math.nan):
        assert history.add_reference(command)
    np.testing.assert_array_equal(history.at([0.0, 9 * DT, 12 * DT, 0.5 * DT]),
                                  [0.5, 0.5, math.nan, math.nan])       # nan equals nan here
    assert len(history) == 10 and history.latest == 14 * DT
    assert (history.received, history.timeline.pending) == (15, 0)


def test_commands_with_no_reference_keep_none_but_move_the_latest_stamp():
    history = ReferenceHistory(kept=1000)
    for command in commands(0, 3, reference=math.nan):
        history.add_reference(command)
    assert len(history) == 0 and history.latest == 2 * DT


def test_a_refused_command_is_counted_by_its_reason_and_gives_nothing():
    history = ReferenceHistory(kept=1000)
    assert not history.add_reference("not_finite")
    history.add_reference(Sample(0.0, 0.5, math.nan, math.nan))
    # the same stamp again
    assert not history.add_reference(Sample(0.0, 0.5, math.nan, math.nan))
    assert history.dropped == {"not_finite": 1, "duplicate_stamp": 1} and history.received == 3


def test_the_oldest_references_go_once_the_history_is_full():
    history = ReferenceHistory(kept=5)
    for command in commands(0, 8):
        history.add_reference(command)
    assert len(history) == 5 and math.isnan(history.at([2 * DT])[0])
    assert history.at([3 * DT]) == [0.5]


def test_a_new_time_base_starts_the_references_again():
    history = ReferenceHistory(kept=1000)
    for command in commands(0, 300) + commands(0, 10, reference=-0.5):
        history.add_reference(command)
    assert history.timeline.restarts == 1
    assert len(history) == 10 and history.at([0.0]) == [-0.5] and history.latest == 9 * DT
