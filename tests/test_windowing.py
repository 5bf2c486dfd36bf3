import math

import numpy as np
import pytest

from pidoc_ros.online.windowing import Windower


def feed(windower, times, x=None):
    x = np.cos(times) if x is None else x
    return [w for t, value in zip(times, x) if (w := windower.add(float(t), (value,), (0.0,)))]


@pytest.mark.parametrize("size, hop, starts", [(4, 4, [0, 4, 8]), (4, 2, [0, 2, 4, 6, 8]),
                                               (3, 5, [0, 5, 10])])
def test_windows_start_every_hop_samples_and_hold_size_samples(size, hop, starts):
    times = 0.1 * np.arange(13)
    windows = feed(Windower(size, hop), times)
    assert [w.index for w in windows] == list(range(len(starts)))
    for window, start in zip(windows, starts):
        np.testing.assert_array_equal(window.t, times[start:start + size])
        np.testing.assert_array_equal(window.x, np.cos(times[start:start + size]))


def test_bad_samples_are_dropped_by_reason_and_the_rest_kept():
    windower = Windower(3, 3)
    assert windower.add(0.0, (1.0,), (0.0,)) is None
    assert windower.add(math.nan, (1.0,), (0.0,)) is None
    assert windower.add(0.1, (math.inf,), (0.0,)) is None
    assert windower.add(0.1, (), ()) is None
    assert windower.add(0.1, (1.0,), (0.0, 1.0)) is None
    assert windower.add(0.0, (1.0,), (0.0,)) is None            # the same stamp again
    assert windower.add(0.1, (2.0,), ()) is None                # no velocity is allowed
    window = windower.add(0.2, (3.0,), (0.0,))
    assert dict(windower.dropped) == {"bad_stamp": 1, "not_finite": 1, "malformed": 2,
                                      "duplicate_stamp": 1}
    assert windower.accepted == 3
    np.testing.assert_array_equal(window.x, [1.0, 2.0, 3.0])
    assert math.isnan(window.x_dot[1])


def test_time_going_backwards_starts_a_new_buffer_and_counts_what_it_discards():
    windower = Windower(3, 3)
    feed(windower, [0.0, 0.1])
    assert windower.add(0.05, (1.0,), (0.0,)) is None
    assert windower.restarts == 1 and windower.dropped["discarded_on_restart"] == 2
    assert windower.buffered == 1
    window = feed(windower, [0.06, 0.07])[0]
    np.testing.assert_array_equal(window.t, [0.05, 0.06, 0.07])


def test_a_resize_applies_from_the_next_window_and_bad_sizes_are_refused():
    windower = Windower(4, 4)
    feed(windower, [0.0, 0.1])
    windower.resize(2, 2)
    assert len(feed(windower, [0.2])[0].t) == 2
    with pytest.raises(ValueError, match="window must be >= 2"):
        windower.resize(1, 1)
    with pytest.raises(ValueError, match="hop must be >= 1"):
        windower.resize(3, 0)
