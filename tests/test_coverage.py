"""What a stream's stamps say a reader never received (`online.coverage`)."""
import numpy as np
import pytest

from pidoc_ros.nodes.recorder.coverage import Missed, missed_stamps, missed_text

DT_NS = 10_003_334                 # the paper's dt, 30 / 2999 s, as whole nanoseconds


def stamps(*steps) -> np.ndarray:
    return np.array(steps, dtype=np.int64) * DT_NS


def test_a_whole_stream_misses_nothing():
    assert missed_stamps(stamps(*range(100))) == Missed(0, 0, 0.0, 1)


def test_a_reader_that_joined_late_misses_the_stamps_before_its_first():
    missed = missed_stamps(stamps(*range(4, 100)))
    assert (missed.at_start, missed.in_gaps, missed.total) == (4, 0, 4)
    assert missed.first_stamp_s == pytest.approx(4 * DT_NS * 1e-9)


def test_a_gap_of_three_steps_left_two_out_and_one_of_eleven_ten():
    missed = missed_stamps(stamps(0, 1, 2, 5, 6, 17, 18))
    assert (missed.at_start, missed.in_gaps) == (0, 2 + 10)


def test_episodes_that_start_again_at_zero_miss_nothing_one_that_starts_late_does():
    assert missed_stamps(stamps(0, 1, 2, 0, 1, 2, 0, 1)).total == 0
    missed = missed_stamps(stamps(0, 1, 2, 3, 2, 3, 4))       # the second began at 2 dt
    assert (missed.at_start, missed.episodes) == (2, 2)


def test_fewer_than_two_distinct_stamps_give_no_spacing():
    assert missed_stamps(stamps()) is None
    assert missed_stamps(stamps(7)) is None
    assert missed_stamps(stamps(7, 7)) is None


def test_the_words_name_the_topic_the_count_and_where():
    assert missed_text("/vdp/command", missed_stamps(stamps(4, 5, 6, 9))) == (
        "/vdp/command: about 6 missed (4 before its first stamp (t = 0.04001 s), 2 in gaps "
        "between stamps)")
    assert missed_text("/vdp/charge", missed_stamps(stamps(3, 4, 5, 2, 3))) == (
        "/vdp/charge: about 5 missed (5 before the first stamps of its 2 episodes)")
