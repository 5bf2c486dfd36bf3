"""vdp_sim's stepping without ROS (`pidoc_ros.nodes.sim.stepping`, `inputs`, `pacing`, `outbox`,
`status`, `lockstep`): the pacing against its closed form, the lock-step's rules, the holds,
the held-back queue, the status levels, the samples against the batch run's draws and the
noise against its closed form. A fake wall clock stands in for time.monotonic."""
import sys

import numpy as np
import pytest

from pidoc_ros.core.plant import add_noise
from pidoc_ros.nodes.sim.inputs import Inputs
from pidoc_ros.nodes.sim.lockstep import lockstep
from pidoc_ros.nodes.sim.outbox import Outbox
from pidoc_ros.nodes.sim.pacing import Pacing
from pidoc_ros.nodes.sim.status import Stop, status_level, status_values
from pidoc_ros.nodes.sim.stepping import Episode, MeasurementNoise, Stepping, measured
from pidoc_ros.online.rises import Rises
from pidoc_ros.online.samples import to_nanoseconds
from pidoc_ros.ros.flow import PublishFailures

VALUES = {"mu": 1.0, "x0": 1.0, "v0": 0.0, "dt": 0.25, "real_time_factor": 0.0,
          "duration": 0.0, "noise": 0.0, "noise_current": 0.0, "noise_additive": 0.0,
          "noise_current_additive": 0.0, "seed": 0,
          "force_timeout": 1.0, "lockstep": False, "lockstep_timeout": 2.0,
          "force_limit": 10.0}
NO_LOSSES = Stop()


class Wall:
    """A wall clock that moves only when told."""

    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def stepping(refuse=(), **values):
    """A Stepping on a fake wall; what it publishes, the streams to refuse once each, and the
    events it reports."""
    wall, sent, events, refused = Wall(), [], [], list(refuse)

    def publish(stream, message):
        if refused and refused[0] == stream:
            refused.pop(0)
            return False
        sent.append((stream, round(message[0] / VALUES["dt"])))
        return True
    return (Stepping({**VALUES, **values}, publish, lambda *event: events.append(event), wall),
            wall, sent, events)


def test_the_pacing_is_its_closed_form_from_the_anchor_and_a_new_pace_does_not_make_up():
    pacing = Pacing(0.25, 2.0)
    pacing.restart(10.0, 0)
    # steps due: the one at the anchor, then one each dt / rtf = 0.125 s, less those taken
    assert [pacing.steps_due(10.0 + k * 0.125, 0) for k in range(4)] == [1, 2, 3, 4]
    assert pacing.steps_due(11.0, 5) == 0 + int(1.0 * 2.0 / 0.25) + 1 - 5 == 4
    pacing.restart(11.0, 5, 0.5)                  # 0.5 s a step from here, none made up
    assert pacing.real_time_factor == 0.5
    assert [pacing.steps_due(11.0 + s, 5) for s in (0.0, 0.49, 0.5, 1.5)] == [1, 1, 2, 4]
    pacing.restart(12.0, 7, 0.0)
    assert pacing.steps_due(12.0, 7) == sys.maxsize


def test_in_lockstep_only_the_answer_to_the_sample_waited_for_applies():
    inputs = Inputs({**VALUES, "lockstep": True})
    assert not inputs.take_command(0.5, 0, 1.0, None)          # nothing waited for yet
    inputs.sent(250_000_000, 1.0)
    for stale in (0, 240_000_000, 260_000_000):
        assert not inputs.take_command(0.5, stale, 1.1, 250_000_000)
    assert inputs.take_command(0.7, 250_000_000, 1.2, 250_000_000)
    assert (inputs.command, inputs.command_for) == (0.7, 250_000_000)
    assert (inputs.commands_received, inputs.commands_unmatched) == (1, 4)
    assert not inputs.take_command("out_of_range", 250_000_000, 1.3, 250_000_000)
    assert inputs.commands_rejected == 1 and inputs.command == 0.7


def test_running_free_a_command_applies_up_to_the_latest_and_none_older_than_the_one_applied():
    inputs = Inputs(VALUES)
    assert not inputs.answers_a_sample(0, None)                # no sample published yet
    assert inputs.take_command(0.1, 500, 1.0, 1000)
    assert not inputs.answers_a_sample(1001, 1000)              # newer than the latest
    assert not inputs.answers_a_sample(499, 1000)               # older than the one applied
    assert inputs.answers_a_sample(500, 1000) and inputs.answers_a_sample(1000, 1000)
    inputs.start_episode()                                      # a reset: any up to the latest
    assert inputs.answers_a_sample(0, 1000)


def test_the_force_and_the_command_hold_until_force_timeout_and_in_lockstep_the_command_stays():
    inputs = Inputs(VALUES)
    assert inputs.take_force(11.0, 0.0) == "out_of_range" and inputs.forces_rejected == 1
    assert inputs.take_force(float("nan"), 0.0) == "not_finite"
    assert inputs.take_force(2.0, 10.0) is None
    assert inputs.take_command(0.5, 0, 10.5, 0)
    assert [inputs.applied_force(t) for t in (10.5, 11.0, 11.5, 11.6)] == [2.5, 2.5, 0.5, 0.0]
    inputs.configure({**VALUES, "lockstep": True}, lockstep_set=True)
    assert inputs.applied_force(100.0) == 0.5                    # a missed command is held
    inputs.refuse(RuntimeError("LSODA failed"))
    assert (inputs.applied_force(10.5), inputs.integrator_failures) == (0.0, 1)
    assert inputs.last_failure == "LSODA failed"


def test_the_lockstep_turn_waits_for_the_answer_then_times_out_as_missed_but_not_at_the_end():
    inputs = Inputs({**VALUES, "lockstep": True})
    assert inputs.lockstep_turn(0.0, paced=False, last=False) == ""     # the pacing holds it
    assert inputs.lockstep_turn(0.0, paced=True, last=False) == "step"  # the first sample
    inputs.sent(0, 1.0)
    assert inputs.lockstep_turn(3.0, paced=True, last=False) == ""      # within the timeout
    assert inputs.lockstep_turn(3.01, paced=False, last=True) == "step"  # nothing to wait for
    assert inputs.commands_missed == 0
    assert inputs.lockstep_turn(3.01, paced=False, last=False) == "missed"
    assert inputs.commands_missed == 1
    inputs.take_command(0.2, 0, 3.1, 0)
    assert inputs.lockstep_turn(3.2, paced=True, last=False) == "step"
    inputs.configure({**VALUES, "lockstep": True}, lockstep_set=True)    # set again: no wait
    assert inputs.waiting_for is None


def test_a_lockstep_episode_steps_once_per_answer_and_once_past_the_timeout():
    sim, wall, sent, events = stepping(lockstep=True)
    sim.step_on(0.008)
    sim.step_on(0.008)                                      # waits for the answer to sample 0
    assert sent == [("truth", 0), ("charge", 0)]
    assert sim.take_command(1.5, 0)                         # the answer steps at once
    assert sim.episode.step == 2 and sim.inputs.waiting_for == (250_000_000, wall.now)
    assert not sim.take_command(1.5, 0)                     # a late duplicate
    wall.now += 2.5
    sim.step_on(0.008)
    assert events == [("missed", None)] and sim.episode.step == 3
    assert sim.inputs.applied_force(wall.now) == 1.5        # the last command, held


def test_a_full_reader_holds_the_step_back_in_order_and_the_step_is_taken_when_all_is_out():
    sim, wall, sent, events = stepping(refuse=["truth", "charge"])
    assert not sim.advance() and not sim.advance() and sim.advance()
    assert sent == [("truth", 0), ("charge", 0)] and sim.episode.step == 1
    assert events == [("held", "truth"), ("held", "charge")]
    assert sim.outbox.held_back == {"truth": 1, "charge": 1}


def test_the_outbox_counts_the_wall_time_of_the_refused_tries():
    # the wall at each try's start, and at a refused one's end: 0.5 s, then 0.75 s refused
    times = iter([0.0, 0.5, 1.0, 1.25, 2.0, 3.0, 4.0])
    outbox = Outbox(lambda: next(times))
    outbox.load({"charge": "c", "truth": "t"})
    published = []
    assert outbox.send(lambda stream, message: False) == "truth"
    assert outbox.send(lambda stream, message: stream == "truth" and not published.append(
        message)) == "charge"
    assert outbox.send(lambda stream, message: not published.append(message)) is None
    assert (published, len(outbox), outbox.held_back_s) == (["t", "c"], 0, 1.25)


def test_stepping_stops_past_the_duration_and_a_reset_starts_at_t_0():
    sim, wall, sent, events = stepping(duration=0.5)
    sim.step_on(0.008)
    assert [k for stream, k in sent if stream == "charge"] == [0, 1, 2]
    assert events == [("finished", None)] and sim.episode.finished
    assert sim.clock_due() and not sim.clock_due()
    sim.reset()
    assert (sim.episodes, sim.episode.step, sim.episode.finished, sim.latest_ns()) == \
        (1, 0, False, None)


def test_the_samples_are_the_batch_runs_draws_the_charges_first():
    episode = Episode(1.0, 1.0, 0.0, 0.01, np.random.default_rng(7))
    samples = []
    for _ in range(50):
        samples.append(episode.sample(0.0, MeasurementNoise(noise=0.05)))
        episode.taken()
    x = np.array([s.x for s in samples])
    np.testing.assert_array_equal([s.charge for s in samples],
                                  add_noise(x, 0.05, np.random.default_rng(7)))
    assert [s.current for s in samples] == [s.x_dot for s in samples]
    both = Episode(1.0, 1.0, 0.0, 0.01, np.random.default_rng(7))
    draws = np.random.default_rng(7).standard_normal(2 * 3)
    for k in range(3):
        sample = both.sample(0.0, MeasurementNoise(noise=0.05, noise_current=0.02))
        both.taken()
        assert sample.charge == sample.x * (1.0 + 0.05 * draws[2 * k])
        assert sample.current == sample.x_dot * (1.0 + 0.02 * draws[2 * k + 1])
    assert to_nanoseconds(both.latest_s) == 20_000_000


DRAWS = 20000


def measured_many(noise: MeasurementNoise, x: float, x_dot: float, seed: int = 11):
    """`measured` DRAWS times from one generator: the charges, the currents and the
    generator's next draw after them."""
    rng = np.random.default_rng(seed)
    charges, currents = np.array([measured(x, x_dot, noise, rng) for _ in range(DRAWS)]).T
    return charges, currents, rng.standard_normal()


def test_additive_noise_has_its_standard_deviation_at_a_zero_crossing_and_elsewhere():
    """x + sigma N on each channel: mean x, standard deviation sigma, whatever x is; 3% is
    about 6 standard errors of a sample std over 20000 draws (1 / sqrt(2 x 20000) = 0.5%)."""
    for x, x_dot in ((0.0, 0.0), (1.7, -0.4)):
        charges, currents, _ = measured_many(
            MeasurementNoise(noise_additive=0.03, noise_current_additive=0.2), x, x_dot)
        for values, true, sigma in ((charges, x, 0.03), (currents, x_dot, 0.2)):
            assert (values - true).std() == pytest.approx(sigma, rel=0.03)
            assert abs((values - true).mean()) < 4 * sigma / np.sqrt(DRAWS)


def test_both_noises_on_a_channel_add_their_variances():
    """x (1 + r N1) + a N2: variance (r x)^2 + a^2, the two independent; at a zero crossing
    (the current here) the relative noise vanishes and the additive is all that is left."""
    charges, currents, _ = measured_many(MeasurementNoise(0.05, 0.05, 0.1, 0.1), 2.0, 0.0)
    assert charges.std() == pytest.approx(np.hypot(0.05 * 2.0, 0.1), rel=0.03)
    assert currents.std() == pytest.approx(0.1, rel=0.03)


def test_zero_additive_noise_draws_nothing():
    """With both additive noises at 0 every sample and the generator's state are the relative
    noises' alone: the charge's draw, then the current's, as before additive noise existed."""
    charges, currents, after = measured_many(MeasurementNoise(noise=0.05, noise_current=0.02),
                                             1.5, -0.5)
    draws = np.random.default_rng(11).standard_normal(2 * DRAWS + 1)
    assert charges.tolist() == (1.5 * (1.0 + 0.05 * draws[0:-1:2])).tolist()
    assert currents.tolist() == (-0.5 * (1.0 + 0.02 * draws[1:-1:2])).tolist()
    assert after == draws[-1]


def test_the_draws_come_charge_relative_charge_additive_current_relative_current_additive():
    rng = np.random.default_rng(5)
    charge, current = measured(2.0, -1.0, MeasurementNoise(0.1, 0.2, 0.3, 0.4), rng)
    draws = np.random.default_rng(5).standard_normal(4)
    assert charge == 2.0 * (1.0 + 0.1 * draws[0]) + 0.3 * draws[1]
    assert current == -1.0 * (1.0 + 0.2 * draws[2]) + 0.4 * draws[3]


def test_the_lockstep_loop_measures_the_charge_with_its_additive_noise():
    """5% is about 4.5 standard errors of a sample std over 4000 samples."""
    loop = lockstep(1.0, 4000, noise_additive=0.02, noise_current_additive=0.05)
    assert (loop.x - loop.x_true).std() == pytest.approx(0.02, rel=0.05)
    current_alone = lockstep(1.0, 4000, noise_current_additive=0.05)
    assert current_alone.x.tolist() == current_alone.x_true.tolist()


def test_the_status_level_errors_warns_and_settles():
    sim, wall, sent, events = stepping(refuse=["charge"])
    failures, problems = PublishFailures(), Rises()

    def level(stop=NO_LOSSES):
        return status_level(status_values(sim, False, failures, stop), problems, stop)
    assert level() == ("OK", "running")
    sim.advance()
    assert level() == ("WARN", "running; held back by a reader of vdp/charge or vdp/truth")
    sim.inputs.take_force(1e9, wall.now)
    assert level() == ("WARN", "running; 1 forces or commands refused")
    assert level() == ("OK", "running")                     # nothing new: it settles
    failures.record("/vdp/charge", RuntimeError("gone"))
    assert level() == ("ERROR", "running; 1 messages failed to publish: /vdp/charge: gone")
    sim.inputs.refuse(RuntimeError("LSODA failed"))
    assert level() == ("ERROR", "running; integrator failed: LSODA failed")
    stop = Stop(1, ("/vdp/truth",), 5.0)
    assert level(stop) == ("ERROR", f"running; {stop.losses()}")
    assert stop.losses().startswith("1 messages of the last step never published")
    assert "readers of /vdp/truth had not acknowledged everything within 5 s" in stop.losses()
    values = status_values(sim, True, failures, stop)
    assert (values["state"], values["held_back"], values["truth_held_back"],
            values["unacknowledged_at_stop"]) == ("waiting", 1, 0, "/vdp/truth")


@pytest.mark.parametrize("changed", [{"mu"}, {"real_time_factor"}, {"lockstep"}])
def test_a_parameter_set_reaches_the_part_it_drives(changed):
    sim, wall, sent, events = stepping()
    sim.configure(changed, {**VALUES, "mu": 2.0, "real_time_factor": 1.0, "lockstep": True,
                            "noise": 0.1})
    assert sim.episode.stepper.mu == (2.0 if "mu" in changed else 1.0)
    assert sim.pacing.real_time_factor == (1.0 if "real_time_factor" in changed else 0.0)
    assert sim.inputs.lockstep == ("lockstep" in changed)
    assert sim.measurement_noise == MeasurementNoise(noise=0.1)
