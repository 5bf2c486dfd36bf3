"""A stray stamp ahead of the stream, against a real gap: what the Timeline believes, and what
the windows are made of (the many variants here; the nodes' catalogue is test_bad_inputs)."""
import numpy as np
import pytest

from pidoc_ros.nodes.trainer.windowing import Windower
from pidoc_ros.online.samples import CONFIRM_SAMPLES, JUMP_SPACINGS, Sample, Timeline

DT, WINDOW, STRAY_X = 0.01, 10, 999.0
AHEAD = [2, 10, 50, 99]                     # spacings ahead of the last real sample


def real(k: int) -> Sample:
    return Sample(round(k * DT, 9), float(np.sin(k * DT)), 0.0, 0.0)


def admit_all(timeline: Timeline, samples) -> list[Sample]:
    return [s for sample in samples for s in timeline.admit(sample)[1]]


@pytest.mark.parametrize("slot", [WINDOW // 2, WINDOW - 1], ids=["mid_window", "last_slot"])
@pytest.mark.parametrize("ahead", AHEAD)
def test_a_stray_ahead_is_dropped_and_never_fills_or_ends_a_window(ahead, slot):
    """The stray comes when the buffer holds `slot` samples (WINDOW - 1: it would complete
    the window); the real stream goes on behind it."""
    windower = Windower(WINDOW, WINDOW)
    stream = [real(k) for k in range(3 * WINDOW)]
    stray = Sample(stream[slot - 1].t + ahead * DT, STRAY_X, 0.0, 0.0)
    windows = [w for s in stream[:slot] + [stray] + stream[slot:] for w in windower.add(s)]
    assert len(windows) == 3
    for index, window in enumerate(windows):
        np.testing.assert_array_equal(window.t, [s.t for s in stream[index * WINDOW:
                                                                     (index + 1) * WINDOW]])
        assert STRAY_X not in window.x
    assert dict(windower.dropped) == {"stray_stamp": 1}
    assert (windower.timeline.missing, windower.restarts, windower.timeline.pending) == (0, 0, 0)


@pytest.mark.parametrize("ahead", AHEAD)
def test_the_real_stream_going_on_behind_a_stray_keeps_the_whole_buffer(ahead):
    """1001 real samples buffered, a stray ahead, the stream goes on: nothing thrown away."""
    windower = Windower(2000, 2000)
    stream = [real(k) for k in range(1001 + CONFIRM_SAMPLES)]
    for s in stream[:1001]:
        windower.add(s)
    windower.add(Sample(stream[1000].t + ahead * DT, STRAY_X, 0.0, 0.0))
    for s in stream[1001:]:
        windower.add(s)
    assert windower.buffered == len(stream) and windower.restarts == 0
    assert dict(windower.dropped) == {"stray_stamp": 1} and windower.timeline.missing == 0


@pytest.mark.parametrize("ahead", AHEAD)
def test_a_real_gap_is_believed_once_the_samples_after_it_follow_and_none_is_lost(ahead):
    timeline = Timeline()
    before = [real(k) for k in range(5)]
    after = [real(4 + ahead + k) for k in range(CONFIRM_SAMPLES)]
    assert admit_all(timeline, before) == before
    assert admit_all(timeline, after[:-1]) == []
    assert timeline.pending == CONFIRM_SAMPLES - 1
    assert timeline.admit(after[-1]) == (False, after)
    assert (timeline.missing, timeline.restarts, timeline.pending) == (ahead - 1, 0, 0)
    assert not timeline.dropped


def test_a_jump_beyond_jump_spacings_is_a_new_time_base_once_confirmed():
    timeline = Timeline()
    admit_all(timeline, [real(k) for k in range(5)])
    after = [real(4 + 2 * JUMP_SPACINGS + k) for k in range(CONFIRM_SAMPLES)]
    admit_all(timeline, after[:-1])
    assert timeline.admit(after[-1]) == (True, after)
    assert (timeline.restarts, timeline.missing) == (1, 0)


def test_samples_still_held_when_the_stream_ends_are_pending_neither_used_nor_dropped():
    timeline = Timeline()
    admit_all(timeline, [real(k) for k in range(5)] + [real(50), real(51)])
    assert timeline.pending == 2 and not timeline.dropped


def test_a_stray_between_a_lost_sample_and_the_stream_going_on_is_still_dropped():
    """Real 0..4, stray 50 ahead, then the stream resumes after a lost sample (k = 6)."""
    timeline = Timeline()
    before = [real(k) for k in range(5)]
    after = [real(6 + k) for k in range(CONFIRM_SAMPLES)]
    used = admit_all(timeline, before + [real(54)] + after)
    assert used == before + after
    assert timeline.dropped == {"stray_stamp": 1} and timeline.missing == 1
