import numpy as np
import pytest

from pidoc_ros.nodes.trainer.windowing import Windower
from pidoc_ros.online.samples import CONFIRM_SAMPLES, Sample


def feed(windower, times, x=None):
    x = np.cos(times) if x is None else x
    return [w for t, value in zip(times, x)
            for w in windower.add(Sample(float(t), float(value), 0.0, 0.0))]


@pytest.mark.parametrize("size, hop, starts", [(4, 4, [0, 4, 8]), (4, 2, [0, 2, 4, 6, 8]),
                                               (3, 5, [0, 5, 10])])
def test_windows_start_every_hop_samples_and_hold_size_samples(size, hop, starts):
    times = 0.1 * np.arange(13)
    windows = feed(Windower(size, hop), times)
    assert [w.index for w in windows] == list(range(len(starts)))
    for window, start in zip(windows, starts):
        np.testing.assert_array_equal(window.t, times[start:start + size])
        np.testing.assert_array_equal(window.x, np.cos(times[start:start + size]))


def test_rejected_samples_are_counted_by_reason_beside_the_timelines_drops():
    windower = Windower(3, 3)
    windower.drop("no_joint")
    windower.drop("no_joint")
    feed(windower, [0.0, 0.1, 0.1])
    assert dict(windower.dropped) == {"no_joint": 2, "duplicate_stamp": 1}
    assert windower.accepted == 2


def test_a_reset_starts_a_new_buffer_with_its_first_samples_and_counts_what_it_discards():
    windower = Windower(CONFIRM_SAMPLES + 1, CONFIRM_SAMPLES + 1)
    feed(windower, [5.0, 5.1, 5.2])
    reset = 0.1 * np.arange(CONFIRM_SAMPLES + 1)
    (window,) = feed(windower, reset)
    assert windower.restarts == 1 and windower.dropped["discarded_on_restart"] == 3
    np.testing.assert_array_equal(window.t, reset)
    assert windower.accepted == 3 + len(reset)


def test_a_new_time_base_can_complete_several_windows_at_once():
    windower = Windower(2, 2)
    feed(windower, [5.0])
    windows = feed(windower, 0.1 * np.arange(CONFIRM_SAMPLES))
    assert len(windows) == CONFIRM_SAMPLES // 2


def test_a_resize_applies_from_the_next_window_and_bad_sizes_are_refused():
    windower = Windower(4, 4)
    feed(windower, [0.0, 0.1])
    windower.resize(2, 2)
    assert len(feed(windower, [0.2])[0].t) == 2
    with pytest.raises(ValueError, match="window must be >= 2"):
        windower.resize(1, 1)
    with pytest.raises(ValueError, match="hop must be >= 1"):
        windower.resize(3, 0)
