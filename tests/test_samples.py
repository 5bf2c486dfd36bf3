"""Reading samples and commands by the contract, and telling a reset from a stray stamp."""
import math

import pytest

from pidoc_ros.online.samples import (
    CONFIRM_SAMPLES,
    JUMP_SPACINGS,
    Sample,
    Timeline,
    force_problem,
    read_command,
    read_reference,
    read_sample,
)

BOUND = 1e3


def read(sec=1, nanosec=0, names=("vdp",), positions=(0.5,), velocities=(0.25,),
         efforts=(0.0,)):
    return read_sample(sec, nanosec, list(names), list(positions), list(velocities),
                       list(efforts), joint="vdp", bound=BOUND)


def test_a_good_sample_is_read_with_its_stamp_and_values():
    assert read(2, 500_000_000) == Sample(2.5, 0.5, 0.25, 0.0)


def test_the_joint_is_found_by_name_among_several():
    sample = read(names=("other", "vdp"), positions=(9.0, 0.5), velocities=(8.0, 0.25),
                  efforts=())
    assert (sample.x, sample.x_dot) == (0.5, 0.25) and math.isnan(sample.effort)


def test_velocities_may_be_absent():
    assert math.isnan(read(velocities=()).x_dot)


@pytest.mark.parametrize("fields, reason", [
    ({"names": ("other",)}, "no_joint"),
    ({"names": ()}, "no_joint"),
    ({"positions": ()}, "malformed"),
    ({"velocities": (0.1, 0.2)}, "malformed"),
    ({"names": ("vdp", "other"), "positions": (0.5,)}, "malformed"),
    ({"positions": (math.nan,)}, "not_finite"),
    ({"positions": (math.inf,)}, "not_finite"),
    ({"velocities": (-math.inf,)}, "not_finite"),
    ({"velocities": (math.nan,)}, "not_finite"),
    ({"efforts": (math.inf,)}, "not_finite"),
    ({"efforts": (math.nan,)}, "not_finite"),
    ({"positions": (1e39,)}, "out_of_range"),
    ({"velocities": (-1e308,)}, "out_of_range"),
    ({"sec": -1}, "bad_stamp"),
    ({"nanosec": 1_000_000_000}, "bad_stamp"),
    ({"nanosec": -1}, "bad_stamp"),
])
def test_what_cannot_be_a_sample_is_named_by_its_reason(fields, reason):
    assert read(**fields) == reason


def test_a_zero_stamp_is_the_first_sample_of_an_episode():
    assert read(0, 0).t == 0.0


@pytest.mark.parametrize("names, efforts, expected", [
    (["vdp"], [2.5], 2.5), (["x", "vdp"], [9.0, -1.0], -1.0), (["x"], [1.0], "no_joint"),
    (["vdp"], [], "malformed"), (["vdp"], [math.nan], "not_finite"),
    (["vdp"], [1e300], "out_of_range")])
def test_commands_are_read_by_joint_and_bounded(names, efforts, expected):
    assert read_command(1, 0, names, efforts, joint="vdp", limit=BOUND) == expected


@pytest.mark.parametrize("names, positions, expected", [
    (["vdp"], [0.5], 0.5), (["vdp"], [], math.nan), (["x"], [0.5], "no_joint"),
    (["vdp"], [0.5, 1.0], "malformed"), (["vdp"], [math.inf], "not_finite")])
def test_a_commands_reference_is_read_by_joint_and_nan_when_none_was_in_force(
        names, positions, expected):
    reference = read_reference(1, 0, names, positions, joint="vdp")
    if isinstance(expected, str):
        assert reference == expected
    else:
        assert reference.t == 1.0 and reference.x == pytest.approx(expected, nan_ok=True)


def test_forces_beyond_the_limit_or_not_finite_are_refused():
    assert force_problem(999.0, BOUND) is None
    assert force_problem(-1001.0, BOUND) == "out_of_range"
    assert force_problem(math.inf, BOUND) == "not_finite"


def admit_all(timeline, times):
    """Every sample handed on, and whether a restart came before it."""
    out = []
    for t in times:
        restarted, samples = timeline.admit(Sample(t, 0.0, 0.0, 0.0))
        out += [(restarted and i == 0, s.t) for i, s in enumerate(samples)]
    return out


def test_a_stray_old_stamp_is_dropped_and_the_stream_goes_on():
    timeline = Timeline()
    out = admit_all(timeline, [10.0, 10.1, 0.5, 10.2, 10.3])
    assert [t for _, t in out] == [10.0, 10.1, 10.2, 10.3]
    assert timeline.dropped == {"stray_stamp": 1} and timeline.restarts == 0


def test_a_stray_far_future_stamp_is_dropped_too():
    timeline = Timeline()
    far = 10.1 + 2 * JUMP_SPACINGS * 0.1
    out = admit_all(timeline, [10.0, 10.1, far, 10.2])
    assert [t for _, t in out] == [10.0, 10.1, 10.2]
    assert timeline.dropped == {"stray_stamp": 1}


def test_strays_between_real_samples_never_restart_and_never_lose_real_samples():
    timeline = Timeline()
    times = []
    for k in range(40):
        times.append(50.0 + 0.01 * k)
        if k % 3 == 0:
            times.append(0.0)                      # a rogue publisher's zero stamp
    out = admit_all(timeline, times + [50.4])
    assert len(out) == 41 and timeline.restarts == 0
    assert timeline.dropped["stray_stamp"] + timeline.dropped["duplicate_stamp"] == 14


def test_a_reset_is_believed_once_enough_samples_agree_and_none_of_them_is_lost():
    timeline = Timeline()
    reset = [0.01 * k for k in range(CONFIRM_SAMPLES)]
    out = admit_all(timeline, [50.0, 50.01, *reset, 0.05])
    assert out[:2] == [(False, 50.0), (False, 50.01)]
    assert out[2:] == [(True, 0.0)] + [(False, t) for t in reset[1:]] + [(False, 0.05)]
    assert timeline.restarts == 1 and not timeline.dropped


def test_a_gap_is_counted_as_missing_samples_once_the_samples_after_it_confirm_it():
    timeline = Timeline()
    after = [round(0.6 + 0.1 * k, 9) for k in range(CONFIRM_SAMPLES)]
    out = admit_all(timeline, [0.0, 0.1, 0.2, *after])
    assert [t for _, t in out] == [0.0, 0.1, 0.2, *after]
    assert timeline.missing == 3 and timeline.restarts == 0


def test_a_duplicate_stamp_is_dropped():
    timeline = Timeline()
    admit_all(timeline, [0.0, 0.1, 0.1])
    assert timeline.dropped == {"duplicate_stamp": 1}
