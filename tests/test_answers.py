"""The controller's answers: the law's force toward the reference in force, none outside a
trajectory's span, and the samples and trajectories it refuses, counted by reason."""
import math

import numpy as np
import pytest

from pidoc_ros.core.control import Gains, control, desired_reference
from pidoc_ros.nodes.controller.answers import Answers
from pidoc_ros.online.samples import Sample
from pidoc_ros.online.trajectories import Trajectory

GAINS = Gains(kp=25.0, kd=10.0, mu_model=1.0, u_max=0.0)


def answers(reference: str = "trajectory", law: str = "feedback_linearization") -> Answers:
    made = Answers()
    made.set(law, reference, 2.0, GAINS)
    return made


def trajectory(start: float, points: int = 11, dt: float = 0.01) -> Trajectory:
    t = start + dt * np.arange(points)
    return Trajectory(t, np.vstack([np.sin(t), np.cos(t), -np.sin(t)]))


def sample(t: float, x: float = 0.1, x_dot: float = 0.2) -> Sample:
    return Sample(t, x, x_dot, math.nan)


def test_the_desired_reference_is_answered_with_the_law_and_counted():
    desired = answers("desired", law="pd")
    positions, velocities, efforts = desired.answer(sample(0.5))
    ref = desired_reference(0.5, 2.0)
    assert (positions, velocities) == ((ref.r,), (ref.r_dot,))
    assert efforts == (control("pd", ref, 0.1, 0.2, GAINS)[0],)
    assert (desired.answered, desired.reference_missing) == (1, 0)


def test_a_saturated_force_is_counted():
    saturating = Answers()
    saturating.set("pd", "desired", 2.0, Gains(u_max=0.5))
    assert saturating.answer(sample(0.5, x=-3.0))[2] == (0.5,)
    assert saturating.saturations == 1


def test_without_a_trajectory_or_outside_its_span_no_force_and_counted_missing():
    following = answers()
    assert following.answer(sample(0.0)) == ((), (), (0.0,))
    info, warning = following.follow(trajectory(1.0))
    assert (info, warning) == ("following trajectory 1 over t = 1.00-1.10 s", None)
    assert following.answer(sample(2.0)) == ((), (), (0.0,))
    assert following.reference_missing == 2 and following.answered == 2
    positions, _, _ = following.answer(sample(1.05))
    assert positions == pytest.approx((math.sin(1.05),), abs=1e-6)


def test_a_refused_trajectory_leaves_the_one_followed_in_force_and_is_counted_by_reason():
    following = answers()
    assert following.follow("not_finite") == (
        None, "refusing a reference trajectory: not_finite (1 refused in all); no reference")
    following.follow(trajectory(0.0))
    assert following.admit(sample(0.05)) is not None
    info, warning = following.follow(trajectory(5.0))        # far ahead of the samples
    assert info is None and warning == ("refusing a reference trajectory: ahead_of_samples "
                                        "(2 refused in all); following the last one")
    assert following.trajectories_rejected == {"not_finite": 1, "ahead_of_samples": 1}
    assert following.trajectories == 1 and following.answer(sample(0.05))[0] != ()


def test_samples_without_a_velocity_or_refused_are_dropped():
    taking = answers()
    assert not taking.seen
    assert taking.admit("out_of_range") is None
    assert taking.admit(sample(0.0, x_dot=math.nan)) is None
    assert taking.seen and (taking.dropped, taking.taken) == (2, 0)
    assert taking.latest_sample == -math.inf
    assert taking.admit(sample(0.3)) == sample(0.3)
    assert (taking.taken, taking.latest_sample) == (1, 0.3)


def test_the_description_names_the_reference_and_where_it_comes_from():
    assert answers("desired", law="pd").described("/a", "/b", "/c") == \
        "pd on /a -> /b, reference desired (2 sin t)"
    assert answers().described("/a", "/b", "/c") == \
        "feedback_linearization on /a -> /b, reference trajectory (/c)"
