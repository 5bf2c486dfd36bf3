"""A catalogue of bad inputs, one table row each: a bad sample, force, command, parameter value,
params file or flag gets a clear refusal, or is dropped and counted on /diagnostics; no node
dies, and the good input sent right after it is still used.

Long-lived nodes per topic group keep it fast: pidoc, pidoc_monitor and vdp_controller read a
stream of samples this test publishes on vdp/charge; a lock-step vdp_sim, stepped by this
test's commands, reads vdp/force and vdp/command (it steps only on a command for the sample it
waits for, so each good command is exactly one new sample, whose effort is the force applied).

Cases of the same catalogue that live elsewhere: start-up refusals of vdp_sim's flags and
params files (test_node_command_line), values refused when a node is built or set in process
(test_node_parameters), NaN and infinite forces in a free-running sim and non-finite samples
before a restart (test_ros_robustness).
"""
import math

import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rosgraph import (
    Listener,
    assert_alive,
    count,
    latest_status,
    one_line_refusal,
    reply,
    run,
    start_node,
    stop_cleanly_together,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from pidoc_ros.online.samples import CONFIRM_SAMPLES
from pidoc_ros.ros.graph import (
    COMMAND_QOS,
    DIAGNOSTICS_QOS,
    FORCE_QOS,
    LATCHED_QOS,
    SAMPLE_QOS,
)
from pidoc_ros.ros.messages import NANO, nanoseconds, seconds, to_time

pytestmark = pytest.mark.graph

DT, AMPLITUDE, WINDOW = 0.01, 2.0, 20
GOOD = 2                    # good samples sent after each case's bad ones
PRIME = 5                   # good samples that start the stream, so that it has a spacing
WAIT_S = 30.0               # bounds on hangs, not speed checks
READERS = {"pidoc": "pidoc: training", "pidoc_monitor": "pidoc_monitor: input",
           "vdp_controller": "vdp_controller: control"}
PLANT = "vdp_sim: plant"
LIMIT = 1e3                 # the default sample_bound and force_limit


def sample(t: float, name=("vdp",), position=None, velocity=None, effort=(0.0,), stamp=None):
    """A vdp/charge message as vdp_sim sends it (x = Lam sin t), with any field replaced."""
    msg = JointState(name=list(name), effort=list(effort),
                     position=[AMPLITUDE * math.sin(t)] if position is None else list(position),
                     velocity=[AMPLITUDE * math.cos(t)] if velocity is None else list(velocity))
    msg.header.stamp = to_time(t) if stamp is None else Time(sec=stamp[0], nanosec=stamp[1])
    return msg


def dropped_by_reason(after: dict, before: dict) -> dict[str, int]:
    """The dropped_<reason> counts that rose between two statuses, by how much."""
    keys = {k for k in (*after, *before) if k.startswith("dropped_")}
    rises = {k.removeprefix("dropped_"): count(after, k) - count(before, k) for k in keys}
    return {reason: rise for reason, rise in rises.items() if rise}


def parameter_clients(listener, names) -> dict[str, AsyncParameterClient]:
    clients = {name: AsyncParameterClient(listener.node, name) for name in names}
    for name, client in clients.items():
        assert client.wait_for_services(timeout_sec=WAIT_S), f"{name}'s parameter services"
    return clients


def assert_refused_at_run_time(client, name, value, reason):
    """Refused with the reason, and the value the node had is the value it keeps."""
    (before,) = reply(lambda: client.get_parameters([name]), what=f"{name}").values
    (result,) = reply(lambda: client.set_parameters([Parameter(name, value=value)]),
                      what=f"setting {name}").results
    assert not result.successful and reason in result.reason, result.reason
    (after,) = reply(lambda: client.get_parameters([name]), what=f"{name}").values
    assert parameter_value_to_python(after) == parameter_value_to_python(before)


# --- vdp/charge: pidoc, pidoc_monitor and vdp_controller read the same stream -------------

class Stream:
    """The real samples, one every DT: the next stamp, the last, and good samples on them."""

    def __init__(self):
        self.next = 0                       # index of the next real sample

    @property
    def t(self) -> float:
        return self.next * DT

    @property
    def last(self) -> float:
        return (self.next - 1) * DT

    def real(self, n: int = 1, skip: int = 0, **fields) -> list[JointState]:
        self.next += skip
        msgs = [sample((self.next + k) * DT, **fields) for k in range(n)]
        self.next += n
        return msgs


class Readers:
    """The three readers of vdp/charge, fed by this test, and the counts they report."""

    def __init__(self, listener, processes, publisher):
        self.listener, self.processes, self.publisher = listener, processes, publisher
        self.stream = Stream()

    def latest(self) -> dict[str, dict]:
        return {node: latest_status(self.listener.messages, name)
                for node, name in READERS.items()}

    def feed(self, msgs: list[JointState], taken: int) -> tuple[dict, dict]:
        """Publish `msgs` (`taken` of them usable by pidoc and the monitor) and GOOD good
        samples after them; the statuses (before, after) once every reader has seen all."""
        before = self.latest()
        msgs = msgs + self.stream.real(GOOD)
        for msg in msgs:
            self.publisher.publish(msg)
        target = {"pidoc": count(before["pidoc"], "samples_accepted") + taken + GOOD,
                  "pidoc_monitor": count(before["pidoc_monitor"], "samples_received")
                  + len(msgs),
                  "vdp_controller": sum(count(before["vdp_controller"], k) for k in
                                        ("samples_answered", "samples_dropped")) + len(msgs)}

        def seen(_messages):
            now = self.latest()
            return (count(now["pidoc"], "samples_accepted") >= target["pidoc"]
                    and count(now["pidoc_monitor"], "samples_received")
                    >= target["pidoc_monitor"]
                    and count(now["vdp_controller"], "samples_answered")
                    + count(now["vdp_controller"], "samples_dropped")
                    >= target["vdp_controller"])
        try:
            self.listener.wait_for(seen, WAIT_S, f"every reader to count {len(msgs)} samples")
        except AssertionError as error:           # say where each reader stopped
            raise AssertionError(f"{error}; their latest statuses: {self.latest()}") from None
        assert_alive(self.processes)
        return before, self.latest()


@pytest.fixture(scope="class")
def readers():
    listener = Listener("test_bad_samples")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    listener.subscribe(JointTrajectory, "/pidoc/control", LATCHED_QOS)
    processes = {"pidoc": start_node("pidoc", layers=1, neurons=4, window=WINDOW, hop=WINDOW,
                                     max_iter=5),
                 "pidoc_monitor": start_node("pidoc_monitor"),
                 "vdp_controller": start_node("vdp_controller")}
    try:
        publisher = listener.node.create_publisher(JointState, "/vdp/charge", SAMPLE_QOS)
        listener.wait_for(lambda _m: publisher.get_subscription_count() >= len(processes),
                          WAIT_S, "the three readers to subscribe to /vdp/charge")
        graph = Readers(listener, processes, publisher)
        graph.clients = parameter_clients(listener, processes)
        graph.feed(graph.stream.real(PRIME), taken=PRIME)
        yield graph
    finally:
        stop_cleanly_together(processes)
        listener.close()


def one(**fields):
    """One bad message on the next real stamp (if it were taken, the good one after it
    would be a duplicate)."""
    return lambda stream: [sample(stream.t, **fields)]


def at(when):
    """One well-formed sample at a stamp the stream did not come to."""
    return lambda stream: [sample(when(stream))]


def rogue_zeros(stream):
    """13 samples stamped 0 (a second, stale publisher), each between two real ones."""
    msgs = []
    for _ in range(13):
        msgs += [sample(0.0), *stream.real()]
    return msgs


def sample_case(id, messages, dropped=None, controller=0, missing=0, taken=0):
    """`dropped`: what pidoc and the monitor drop, by reason; `controller`: how many the
    controller drops (strays and duplicates it answers, counted out of sequence);
    `taken`: how many of the case's own messages pidoc and the monitor still use."""
    return pytest.param(messages, dropped or {}, controller, missing, taken, id=id)


SAMPLE_CASES = [
    sample_case("joint_missing", one(name=["other"]), {"no_joint": 1}, 1),
    sample_case("joint_missing_among_others", one(name=["a", "b"], position=[1.0, 2.0],
                velocity=[0.0, 0.0], effort=[0.0, 0.0]), {"no_joint": 1}, 1),
    sample_case("empty_message", lambda stream: [JointState()], {"no_joint": 1}, 1),
    sample_case("no_position", one(position=[]), {"malformed": 1}, 1),
    sample_case("velocity_longer_than_names", one(velocity=[0.0, 1.0]), {"malformed": 1}, 1),
    sample_case("effort_longer_than_names", one(effort=[0.0, 1.0]), {"malformed": 1}, 1),
    sample_case("names_longer_than_positions", one(name=["vdp", "other"], effort=[]),
                {"malformed": 1}, 1),
    sample_case("position_nan", one(position=[math.nan]), {"not_finite": 1}, 1),
    sample_case("position_inf", one(position=[math.inf]), {"not_finite": 1}, 1),
    sample_case("position_minus_inf", one(position=[-math.inf]), {"not_finite": 1}, 1),
    sample_case("velocity_nan", one(velocity=[math.nan]), {"not_finite": 1}, 1),
    sample_case("velocity_inf", one(velocity=[math.inf]), {"not_finite": 1}, 1),
    sample_case("effort_inf", one(effort=[math.inf]), {"not_finite": 1}, 1),
    sample_case("effort_nan", one(effort=[math.nan]), {"not_finite": 1}, 1),
    sample_case("burst_of_50_nan_positions", lambda stream: one(position=[math.nan])(stream)
                * 50, {"not_finite": 50}, 50),
    sample_case("position_just_beyond_the_bound", one(position=[LIMIT + 0.5]),
                {"out_of_range": 1}, 1),
    sample_case("position_1e39_finite_but_no_state", one(position=[1e39]),
                {"out_of_range": 1}, 1),
    sample_case("velocity_minus_1e308", one(velocity=[-1e308]), {"out_of_range": 1}, 1),
    sample_case("stamp_negative_seconds", one(stamp=(-1, 0)), {"bad_stamp": 1}, 1),
    sample_case("stamp_nanoseconds_1e9", one(stamp=(0, NANO)), {"bad_stamp": 1}, 1),
    sample_case("stamp_nanoseconds_max", one(stamp=(0, 2**32 - 1)), {"bad_stamp": 1}, 1),
    sample_case("duplicate_stamp", at(lambda s: s.last), {"duplicate_stamp": 1}),
    sample_case("one_stamp_back", at(lambda s: s.last - DT), {"stray_stamp": 1}),
    sample_case("stamp_101_spacings_ahead", at(lambda s: s.last + 101 * DT),
                {"stray_stamp": 1}),
    sample_case("far_future_stamp", at(lambda s: s.last + 1e6), {"stray_stamp": 1}),
    sample_case("four_stamps_from_zero_then_the_stream_goes_on",
                lambda stream: [sample(k * DT) for k in range(4)], {"stray_stamp": 4}),
    sample_case("thirteen_rogue_zero_stamps_interleaved", rogue_zeros, {"stray_stamp": 13},
                taken=13),
    sample_case("gap_of_three_samples_confirmed_by_those_after_it",
                lambda stream: stream.real(CONFIRM_SAMPLES - GOOD, skip=3), missing=3,
                taken=CONFIRM_SAMPLES - GOOD),
    sample_case("no_velocity_only_the_controller_needs_it",
                lambda stream: stream.real(velocity=[]), controller=1, taken=1),
]


class TestSamples:
    """vdp/charge: every reader drops the same samples for the same reasons."""

    @pytest.mark.parametrize("messages, dropped, controller, missing, taken", SAMPLE_CASES)
    def test_a_bad_sample_is_dropped_counted_and_the_next_good_one_used(
            self, readers, messages, dropped, controller, missing, taken):
        msgs = messages(readers.stream)
        before, after = readers.feed(msgs, taken)
        for node in ("pidoc", "pidoc_monitor"):
            rise = {k: count(after[node], k) - count(before[node], k)
                    for k in ("samples_accepted", "samples_dropped", "samples_missing",
                              "buffer_restarts")}
            assert rise == {"samples_accepted": taken + GOOD,
                            "samples_dropped": sum(dropped.values()),
                            "samples_missing": missing, "buffer_restarts": 0}, node
            assert dropped_by_reason(after[node], before[node]) == dropped, node
        ctl, ctl_before = after["vdp_controller"], before["vdp_controller"]
        assert count(ctl, "samples_dropped") - count(ctl_before, "samples_dropped") == controller
        assert count(ctl, "samples_answered") - count(ctl_before, "samples_answered") \
            == len(msgs) + GOOD - controller

    @pytest.mark.parametrize("slot", [WINDOW // 2, WINDOW - 1], ids=["mid_window", "last_slot"])
    @pytest.mark.parametrize("ahead", [2, 10, 50, 99])
    def test_a_stray_ahead_is_dropped_and_never_fills_or_ends_a_window(self, readers, ahead,
                                                                       slot):
        """x = 999 stamped `ahead` spacings on, when pidoc's buffer holds `slot` samples
        (WINDOW - 1: it would end the window); the real stream goes on behind it. The
        controller answers it (a lock-step simulator waits for no answer it cannot get),
        and counts it out of sequence, apart from pidoc's windows."""
        buffered = count(readers.latest()["pidoc"], "buffered")
        pad = readers.stream.real((slot - buffered) % WINDOW)
        stray = sample(readers.stream.last + ahead * DT, position=[999.0])
        rest = readers.stream.real(max(0, WINDOW - slot - GOOD))
        msgs = pad + [stray] + rest
        before, after = readers.feed(msgs, taken=len(msgs) - 1)
        for node in ("pidoc", "pidoc_monitor"):
            assert dropped_by_reason(after[node], before[node]) == {"stray_stamp": 1}, node
            assert {k: count(after[node], k) - count(before[node], k) for k in (
                "samples_missing", "buffer_restarts")} == {"samples_missing": 0,
                                                            "buffer_restarts": 0}, node
            assert count(after[node], "samples_pending") == 0, node
        assert count(after["pidoc"], "windows_filled") \
            == count(before["pidoc"], "windows_filled") + (buffered + len(msgs) - 1 + GOOD) \
            // WINDOW
        ctl, ctl_before = after["vdp_controller"], before["vdp_controller"]
        assert count(ctl, "samples_answered") - count(ctl_before, "samples_answered") \
            == len(msgs) + GOOD
        assert count(ctl, "samples_out_of_sequence_stray_stamp") \
            - count(ctl_before, "samples_out_of_sequence_stray_stamp") == 1

    def test_a_far_future_stamp_never_starts_a_window(self, readers):
        """The stray comes where the next window would start; the window starts with the
        real sample after it."""
        buffered = count(readers.latest()["pidoc"], "buffered")
        pad = readers.stream.real((WINDOW - buffered) % WINDOW)
        first = readers.stream.t
        stray = sample(readers.stream.last + 1e6)
        window = readers.stream.real(WINDOW - GOOD)
        before, after = readers.feed(pad + [stray] + window, taken=len(pad) + len(window))
        assert dropped_by_reason(after["pidoc"], before["pidoc"]) == {"stray_stamp": 1}

        def trained(m):
            return any(nanoseconds(c.header.stamp) == nanoseconds(to_time(first))
                       for c in m["/pidoc/control"])
        messages = readers.listener.wait_for(trained, WAIT_S, "the window after the stray")
        control = next(c for c in messages["/pidoc/control"]
                       if nanoseconds(c.header.stamp) == nanoseconds(to_time(first)))
        assert len(control.points) == WINDOW
        assert seconds(control.points[-1].time_from_start) == pytest.approx((WINDOW - 1) * DT)

    def test_a_bound_lowered_at_run_time_drops_what_it_now_exceeds(self, readers):
        """sample_bound is live on every reader: x = 10 is out of range under 5, and taken
        again under the default."""
        def set_bound(value):
            bound = [Parameter("sample_bound", value=value)]
            for client in readers.clients.values():
                (result,) = reply(lambda c=client: c.set_parameters(bound)).results
                assert result.successful, result.reason
        set_bound(5.0)
        try:
            before, after = readers.feed([sample(readers.stream.t, position=[10.0])], 0)
        finally:
            set_bound(LIMIT)
        for node in ("pidoc", "pidoc_monitor"):
            assert dropped_by_reason(after[node], before[node]) == {"out_of_range": 1}
        assert count(after["vdp_controller"], "samples_dropped") \
            == count(before["vdp_controller"], "samples_dropped") + 1
        before, after = readers.feed(readers.stream.real(position=[10.0]), taken=1)
        for node in ("pidoc", "pidoc_monitor"):
            assert count(after[node], "samples_accepted") \
                == count(before[node], "samples_accepted") + 1 + GOOD
            assert dropped_by_reason(after[node], before[node]) == {}

    @pytest.mark.parametrize("node, name, value, reason", [
        ("pidoc", "sample_bound", 0.0, "sample_bound: must be a finite number > 0 (got 0.0)"),
        ("pidoc_monitor", "sample_bound", -1.0, "Parameter sample_bound out of range"),
        ("vdp_controller", "sample_bound", math.nan, "Parameter sample_bound out of range"),
        ("pidoc", "hop", 0, "Parameter hop out of range"),
        ("pidoc", "window", "many", "expected 'Type.INTEGER' got 'Type.STRING'"),
        ("pidoc", "threads", 2, "read-only parameter: threads"),
        ("pidoc_monitor", "output_dir", "/tmp/elsewhere", "read-only parameter: output_dir"),
        ("pidoc_monitor", "rmse_error", 0.1, "rmse_warn must be <= rmse_error (got 0.25 > 0.1)"),
        ("vdp_controller", "reference_topic", "other", "read-only parameter: reference_topic"),
        ("vdp_controller", "wait_for_readers", 0, "Parameter wait_for_readers out of range"),
    ], ids=["pidoc_sample_bound_zero", "monitor_sample_bound_negative",
            "controller_sample_bound_nan", "pidoc_hop_zero", "pidoc_window_a_string",
            "pidoc_threads_read_only", "monitor_output_dir_read_only",
            "monitor_rmse_error_below_rmse_warn", "controller_reference_topic_read_only",
            "controller_wait_for_readers_zero"])
    def test_a_value_set_at_run_time_is_refused_and_the_node_goes_on(self, readers, node,
                                                                      name, value, reason):
        assert_refused_at_run_time(readers.clients[node], name, value, reason)
        before, after = readers.feed([], taken=0)
        assert count(after["pidoc"], "samples_accepted") \
            == count(before["pidoc"], "samples_accepted") + GOOD

    def test_every_window_is_made_of_real_samples_and_is_measured(self, readers):
        """After the whole catalogue: windows trained and reported, none holding a stray."""
        messages = readers.listener.wait_for(
            lambda m: count(latest_status(m, READERS["pidoc_monitor"]), "reports") >= 1
            and m["/pidoc/control"], WAIT_S, "a window, and the monitor's report of it")
        real = {nanoseconds(to_time(k * DT)) for k in range(readers.stream.next)}
        for control in messages["/pidoc/control"]:
            start = nanoseconds(control.header.stamp)
            assert {start + nanoseconds(p.time_from_start) for p in control.points} <= real
        assert count(latest_status(messages, READERS["pidoc"]), "windows_published") >= 1


# --- vdp/force and vdp/command: a lock-step vdp_sim that this test steps -------------------

class Plant:
    """vdp_sim in lock-step, with no deadline a test would reach: it publishes the next sample
    only when the command for the last one comes."""

    def __init__(self, listener, process):
        self.listener, self.process = listener, process
        self.force = listener.node.create_publisher(Float64, "/vdp/force", FORCE_QOS)
        self.command = listener.node.create_publisher(JointState, "/vdp/command", COMMAND_QOS)
        self.held = 0.0                     # the force in force, as the samples show it
        listener.wait_for(lambda m: self.force.get_subscription_count()
                          and self.command.get_subscription_count() and m["/vdp/charge"],
                          WAIT_S, "the simulator's first sample and its inputs matched")

    @property
    def samples(self) -> list[JointState]:
        return self.listener.messages["/vdp/charge"]

    @property
    def awaited(self) -> Time:
        return self.samples[-1].header.stamp

    def settled(self) -> dict:
        """The status that counts every sample so far: the counts a case starts from (the
        simulator steps only on this test's commands, so nothing changes after it)."""
        messages = self.listener.wait_for(
            lambda m: count(latest_status(m, PLANT), "samples_published") >= len(self.samples),
            WAIT_S, "the simulator's status to count every sample")
        return latest_status(messages, PLANT)

    def send_force(self, u: float) -> None:
        self.force.publish(Float64(data=u))

    def send_command(self, u: float, name=("vdp",), effort=None, stamp=None) -> None:
        msg = JointState(name=list(name), effort=[u] if effort is None else list(effort))
        msg.header.stamp = self.awaited if stamp is None else stamp
        self.command.publish(msg)

    def hold(self, u: float) -> dict:
        """A good force; the simulator's status once it holds it."""
        self.send_force(u)
        self.held = u
        messages = self.listener.wait_for(
            lambda m: float(latest_status(m, PLANT).get("force", "nan")) == u, WAIT_S,
            f"the simulator to hold the force {u}")
        return latest_status(messages, PLANT)

    def step(self, u: float) -> JointState:
        """A good command for the sample waited for: exactly one new sample, whose effort is
        the force held plus u."""
        published = len(self.samples)
        self.send_command(u)
        self.listener.wait_for(lambda m: len(m["/vdp/charge"]) > published, WAIT_S,
                               "the step the good command allows")
        new = self.samples[published]
        assert seconds(new.header.stamp) == pytest.approx(published * DT)
        assert_alive({"vdp_sim": self.process})
        return new

    def counted(self, before: dict, key: str, rise: int) -> dict:
        """The status once `key` rose by `rise` (and, exactly, by no more)."""
        messages = self.listener.wait_for(
            lambda m: count(latest_status(m, PLANT), key) >= count(before, key) + rise
            and count(latest_status(m, PLANT), "samples_published") >= len(self.samples),
            WAIT_S, f"{key} to rise by {rise}")
        status = latest_status(messages, PLANT)
        assert count(status, key) == count(before, key) + rise
        assert count(status, "samples_published") == len(self.samples)
        return status


@pytest.fixture(scope="class")
def plant():
    listener = Listener("test_bad_plant_inputs")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    listener.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    process = start_node("vdp_sim", lockstep=True, lockstep_timeout=600.0, force_timeout=600.0,
                         real_time_factor=0.0, wait_for_subscribers=1)
    try:
        sim = Plant(listener, process)
        (sim.client,) = parameter_clients(listener, ["vdp_sim"]).values()
        yield sim
    finally:
        stop_cleanly_together({"vdp_sim": process})
        listener.close()


FORCE_CASES = [pytest.param(bad, good, id=id) for id, bad, good in [
    ("force_nan", math.nan, 0.125), ("force_inf", math.inf, -0.25),
    ("force_minus_inf", -math.inf, 0.375), ("force_just_beyond_the_limit", LIMIT + 0.5, -0.5),
    ("force_minus_1e300", -1e300, 0.625)]]


def stale(plant):
    return to_time(seconds(plant.awaited) - DT)


COMMAND_CASES = [pytest.param(fields, key, id=id) for id, fields, key in [
    ("command_without_the_joint", {"name": ["other"]}, "commands_rejected"),
    ("command_without_names", {"name": []}, "commands_rejected"),
    ("command_without_effort", {"effort": []}, "commands_rejected"),
    ("command_effort_longer_than_names", {"effort": [0.5, 0.5]}, "commands_rejected"),
    ("command_nan", {"u": math.nan}, "commands_rejected"),
    ("command_minus_inf", {"u": -math.inf}, "commands_rejected"),
    ("command_just_beyond_the_limit", {"u": LIMIT + 0.5}, "commands_rejected"),
    ("command_1e300", {"u": 1e300}, "commands_rejected"),
    ("command_stamp_negative_seconds", {"stamp": lambda p: Time(sec=-1)},
     "commands_rejected"),
    ("command_stamp_nanoseconds_1e9", {"stamp": lambda p: Time(nanosec=NANO)},
     "commands_rejected"),
    ("command_for_the_sample_before", {"stamp": stale}, "commands_unmatched"),
    ("command_for_a_sample_not_yet_sent",
     {"stamp": lambda p: to_time(seconds(p.awaited) + 1.0)}, "commands_unmatched"),
]]


def test_running_free_a_command_applies_only_if_it_answers_a_sample_of_the_episode():
    """A controller that answered a stray sent a stamp the simulator never published: that
    command moves nothing, nor one older than the command applied."""
    listener = Listener("test_free_running_commands")
    listener.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)
    listener.subscribe(JointState, "/vdp/charge", SAMPLE_QOS)
    commands = listener.node.create_publisher(JointState, "/vdp/command", COMMAND_QOS)
    process = start_node("vdp_sim", real_time_factor=1.0, force_timeout=600.0,
                         wait_for_subscribers=1)

    def send(u: float, stamp: Time) -> None:
        msg = JointState(name=["vdp"], effort=[u])
        msg.header.stamp = stamp
        commands.publish(msg)

    def counted(received: int, unmatched: int) -> None:
        listener.wait_for(lambda m: (count(latest_status(m, PLANT), "commands_received"),
                                     count(latest_status(m, PLANT), "commands_unmatched"))
                          == (received, unmatched), WAIT_S,
                          f"{received} commands taken and {unmatched} unmatched")
    try:
        listener.wait_for(lambda m: len(m["/vdp/charge"]) >= 5 and
                          commands.get_subscription_count() >= 1, WAIT_S, "samples flowing")
        latest = listener.messages["/vdp/charge"][-1].header.stamp
        send(0.5, to_time(seconds(latest) + 10.0))          # the answer to a stray ahead
        counted(0, 1)
        send(0.25, latest)
        counted(1, 1)
        send(0.75, to_time(seconds(latest) - DT))           # older than the one applied
        counted(1, 2)
        applied = len(listener.messages["/vdp/charge"])
        listener.wait_for(lambda m: len(m["/vdp/charge"]) >= applied + 5, WAIT_S,
                          "samples after the commands")
    finally:
        stop_cleanly_together({"vdp_sim": process})
        listener.close()
    efforts = {sample.effort[0] for sample in listener.messages["/vdp/charge"]}
    assert efforts == {0.0, 0.25}


class TestPlantInputs:
    """vdp/force and vdp/command: refused and counted, the state and the stepping kept."""

    @pytest.mark.parametrize("bad, good", FORCE_CASES)
    def test_a_bad_force_is_refused_and_the_next_good_one_applies(self, plant, bad, good):
        before = plant.settled()
        plant.send_force(bad)
        held = plant.hold(good)               # one publisher: the bad force came first
        assert count(held, "forces_rejected") == count(before, "forces_rejected") + 1
        assert list(plant.step(0.0).effort) == [good]

    @pytest.mark.parametrize("fields, key", COMMAND_CASES)
    def test_a_bad_command_is_counted_and_the_next_good_one_steps(self, plant, fields, key):
        before = plant.settled()
        fields = dict(fields)
        stamp = fields.pop("stamp", None)
        plant.send_command(fields.pop("u", 0.5), stamp=stamp(plant) if stamp else None,
                           **fields)
        assert list(plant.step(0.25).effort) == [plant.held + 0.25]
        status = plant.counted(before, key, 1)
        assert count(status, "commands_received") == count(before, "commands_received") + 1

    @pytest.mark.parametrize("name, value, reason", [
        ("force_limit", 0.0, "force_limit: must be a finite number > 0 (got 0.0)"),
        ("force_limit", -1.0, "Parameter force_limit out of range"),
        ("force_limit", math.inf, "force_limit: must be a finite number > 0 (got inf)"),
        ("x0", 2.0, "read-only parameter: x0"),
        ("real_time_factor", -1.0, "Parameter real_time_factor out of range"),
        ("noise_current", -0.1, "Parameter noise_current out of range"),
        ("noise_current", math.nan, "Parameter noise_current out of range"),
    ], ids=["force_limit_zero", "force_limit_negative", "force_limit_inf",
            "x0_read_only", "real_time_factor_negative", "noise_current_negative",
            "noise_current_nan"])
    def test_a_value_set_at_run_time_is_refused_and_the_sim_goes_on(self, plant, name, value,
                                                                     reason):
        assert_refused_at_run_time(plant.client, name, value, reason)
        assert list(plant.step(0.0).effort) == [plant.held]


# --- start-up: one line on stderr, exit code 2, before anything joins ----------------------

STARTUP_CASES = [pytest.param(node, args, yaml, expected, id=id) for
                 id, node, args, yaml, expected in [
    ("sim_force_limit_zero", "vdp_sim", ["-p", "force_limit:=0.0"], None,
     "force_limit: must be a finite number > 0 (got 0.0)"),
    ("sim_force_limit_negative", "vdp_sim", ["-p", "force_limit:=-1.0"], None,
     "Parameter force_limit out of range"),
    ("sim_lockstep_not_a_boolean", "vdp_sim", ["-p", "lockstep:=maybe"], None,
     "expecting type 'BOOL'"),
    ("sim_noise_current_negative", "vdp_sim", ["-p", "noise_current:=-0.05"], None,
     "Parameter noise_current out of range"),
    ("pidoc_sample_bound_zero", "pidoc", ["-p", "sample_bound:=0.0"], None,
     "sample_bound: must be a finite number > 0 (got 0.0)"),
    ("monitor_sample_bound_negative", "pidoc_monitor", ["-p", "sample_bound:=-1.0"], None,
     "Parameter sample_bound out of range"),
    ("controller_sample_bound_nan", "vdp_controller", ["-p", "sample_bound:=.nan"], None,
     "sample_bound"),
    ("controller_wait_for_readers_zero", "vdp_controller", ["-p", "wait_for_readers:=0"],
     None, "Parameter wait_for_readers out of range"),
    ("controller_mu_source_unknown", "vdp_controller", ["-p", "mu_source:=kalman"], None,
     "mu_source: must be one of parameter, pinn, least_squares, weak_form, output_error "
     "(got 'kalman')"),
    ("controller_model_mu_limit_zero", "vdp_controller", ["-p", "model_mu_limit:=0.0"], None,
     "model_mu_limit: must be a finite number > 0 (got 0.0)"),
    ("params_file_window_a_double", "pidoc", [], "pidoc:\n  ros__parameters:\n"
     "    window: 3.5\n", "of type 'DOUBLE', expecting type 'INTEGER'"),
    ("params_file_kp_a_list", "vdp_controller", [], "vdp_controller:\n  ros__parameters:\n"
     "    kp: [1.0, 2.0]\n", "of type 'DOUBLE_ARRAY', expecting type 'DOUBLE'"),
    ("params_file_law_a_number", "vdp_controller", [], "vdp_controller:\n  ros__parameters:\n"
     "    law: 5\n", "of type 'INTEGER', expecting type 'STRING'"),
    ("params_file_thresholds_crossed", "pidoc_monitor", [], "pidoc_monitor:\n"
     "  ros__parameters:\n    rmse_warn: 2.0\n    rmse_error: 1.0\n",
     "rmse_warn must be <= rmse_error (got 2.0 > 1.0)"),
    ("params_file_wildcard_sample_bound_zero", "pidoc_monitor", [], "/**:\n"
     "  ros__parameters:\n    sample_bound: 0.0\n",
     "sample_bound: must be a finite number > 0 (got 0.0)"),
    ("params_file_a_list_of_nodes", "vdp_controller", [], "- vdp_controller\n",
     "must map node names to"),
]]


@pytest.mark.parametrize("node, args, yaml, expected", STARTUP_CASES)
def test_a_bad_start_up_value_is_one_line_and_exit_code_2(tmp_path, node, args, yaml,
                                                         expected):
    if yaml is not None:
        (tmp_path / "params.yaml").write_text(yaml)
        args = ["--params-file", str(tmp_path / "params.yaml")]
    line = one_line_refusal(run(node, "--ros-args", *args))
    assert line.startswith(f"{node}: ") and expected in line, line
