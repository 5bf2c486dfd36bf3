"""The monitor's windows on their way to a report: paired in the order they came, bounded,
refused where the halves differ, and due once the plant's samples cover them or the wait
is over."""
import math

import numpy as np

from pidoc_ros.nodes.monitor.pairing import WindowPairs, covered_until
from pidoc_ros.nodes.monitor.plant_history import PlantHistory, ReferenceHistory
from pidoc_ros.online.samples import Sample
from pidoc_ros.online.trajectories import Trajectory

DT = 0.01
LIMIT, WAIT_S = 3, 5.0


def trajectory(start: float = 0.0, points: int = 100, amplitude: float = 2.0) -> Trajectory:
    t = start + np.arange(points) * DT
    return Trajectory(t, amplitude * np.stack([np.sin(t), np.cos(t), -np.sin(t)]))


def plant_until(end: float) -> PlantHistory:
    plant = PlantHistory(kept=10_000)
    for k in range(round(end / DT) + 1):
        plant.add_sample(Sample(k * DT, 0.0, 0.0, 0.0))
    return plant


def test_windows_of_the_same_stamp_pair_in_the_order_they_came():
    windows, plant = WindowPairs(LIMIT, WAIT_S), plant_until(0.0)
    first, second = trajectory(), trajectory()
    for kind, half in (("control", first), ("control", second), ("desired", first),
                       ("desired", second)):
        assert windows.add_trajectory(kind, 0.0, None, half, plant, now=0.0) == (True, None)
    pairs = windows.due(covered=math.inf, now=0.0)
    assert [(pair.control, pair.desired) for pair in pairs] == [(first, first),
                                                                 (second, second)]
    assert windows.received == 4 and windows.waiting == 0


def test_halves_pair_only_on_the_same_stamp_and_window_number():
    windows, plant = WindowPairs(LIMIT, WAIT_S), plant_until(0.0)
    windows.add_trajectory("control", 0.0, 1, trajectory(), plant, now=0.0)
    windows.add_trajectory("desired", 0.0, 2, trajectory(), plant, now=0.0)
    windows.add_trajectory("desired", 0.5, 1, trajectory(0.5), plant, now=0.0)
    assert windows.waiting == 0
    windows.add_trajectory("desired", 0.0, 1, trajectory(), plant, now=0.0)
    assert [(pair.start, pair.window) for pair in windows.due(math.inf, 0.0)] == [(0.0, 1)]


def test_past_the_limit_the_oldest_unpaired_half_goes_and_is_counted():
    windows, plant = WindowPairs(LIMIT, WAIT_S), plant_until(0.0)
    for window in range(LIMIT + 1):
        windows.add_trajectory("control", 0.0, window, trajectory(), plant, now=0.0)
    assert windows.unpaired_dropped == 1
    windows.add_trajectory("desired", 0.0, 0, trajectory(), plant, now=0.0)   # its control went
    windows.add_trajectory("desired", 0.0, 1, trajectory(), plant, now=0.0)
    assert [pair.window for pair in windows.due(math.inf, 0.0)] == [1]


def test_halves_whose_points_differ_are_both_refused():
    windows, plant = WindowPairs(LIMIT, WAIT_S), plant_until(0.0)
    windows.add_trajectory("control", 0.0, 4, trajectory(points=100), plant, now=0.0)
    taken, refused = windows.add_trajectory("desired", 0.0, 4, trajectory(points=90), plant,
                                            now=0.0)
    assert taken and refused == ("window 4's control and desired: mismatched_points "
                                 "(2 refused in all)")
    assert windows.refused == {"mismatched_points": 2} and windows.waiting == 0


def test_a_trajectory_that_cannot_be_measured_is_refused_and_not_taken():
    windows, plant = WindowPairs(LIMIT, WAIT_S), plant_until(1.0)
    assert windows.add_trajectory("control", 0.0, 0, "no_points", plant, now=0.0) == (
        False, "a control trajectory: no_points (1 refused in all)")
    flat = trajectory(amplitude=0.0)
    assert windows.add_trajectory("desired", 0.0, 0, flat, plant, now=0.0) == (
        False, "a desired trajectory: zero_amplitude (2 refused in all)")
    assert windows.add_trajectory("control", 5.0, 0, trajectory(5.0), plant, now=0.0) == (
        False, "a control trajectory: ahead_of_samples (3 refused in all)")
    assert windows.received == 0
    assert windows.refused == {"no_points": 1, "zero_amplitude": 1, "ahead_of_samples": 1}


def paired(windows: WindowPairs, start: float, now: float) -> None:
    plant = plant_until(start)
    for kind in ("control", "desired"):
        windows.add_trajectory(kind, start, None, trajectory(start), plant, now=now)


def test_a_pair_is_due_once_the_samples_cover_its_window():
    windows = WindowPairs(LIMIT, WAIT_S)
    paired(windows, 0.0, now=0.0)
    end = 99 * DT
    assert windows.due(covered=end - 0.5 * DT, now=1.0) == []
    assert [pair.control.end for pair in windows.due(covered=end, now=1.0)] == [end]


def test_a_pair_whose_samples_never_come_is_due_after_the_wait():
    windows = WindowPairs(LIMIT, WAIT_S)
    paired(windows, 0.0, now=10.0)
    assert windows.due(covered=-math.inf, now=10.0 + WAIT_S) == []
    assert len(windows.due(covered=-math.inf, now=10.0 + WAIT_S + 0.1)) == 1


def test_past_the_limit_the_oldest_waiting_pair_is_due_and_they_stay_in_order():
    windows = WindowPairs(LIMIT, WAIT_S)
    for k in range(LIMIT + 1):
        paired(windows, float(k), now=0.0)
    assert [pair.start for pair in windows.due(covered=-math.inf, now=0.0)] == [0.0]
    assert windows.waiting == LIMIT
    assert windows.due(covered=1.0 + 99 * DT, now=0.0)[0].start == 1.0   # the next in line
    assert windows.due(covered=math.inf, now=0.0) != [] and windows.waiting == 0


def test_the_samples_cover_what_every_stream_that_came_reaches():
    plant, truth, references = plant_until(2.0), PlantHistory(kept=100), ReferenceHistory(100)
    assert covered_until(plant, truth, references) == 2.0
    references.add_reference(Sample(1.5, 0.3, math.nan, math.nan))
    truth.add_sample(Sample(1.0, 0.0, 0.0, 0.0))
    assert covered_until(plant, truth, references) == 1.0
    only_none = ReferenceHistory(100)                        # a controller with no reference
    only_none.add_reference(Sample(0.5, math.nan, math.nan, math.nan))
    assert covered_until(plant, PlantHistory(kept=100), only_none) == 2.0
