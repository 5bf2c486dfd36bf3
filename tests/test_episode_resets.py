"""The episode runner's resets survive what rmw_fastrtps does to a service call under a slow
discovery (ros2/rmw_fastrtps#390): a reply that never comes, and a request that never
arrives. The runner waits for the reset's effect, the sim in the next episode; it sends the
reset again only when the first cannot have arrived, since a second reset would skip an
episode. The graph is real (the simulator and the controller in lock-step); only the
runner's own service client is made to lose the first call."""
import os
from pathlib import Path

import pytest
from rclpy.client import Client
from rclpy.task import Future

from pidoc_ros.cli import episodes
from pidoc_ros.cli.episodes import LoopSpec, run_loop
from pidoc_ros.core.plant import PAPER_DT

pytestmark = pytest.mark.graph

SAMPLES = 300
EPISODES = 2
TIMEOUT_S = 60.0                     # the runner's own is 300 s; a lost reply waited it out


def spec() -> LoopSpec:
    sim = {"mu": 1.0, "x0": 1.0, "v0": 0.0, "dt": PAPER_DT, "lockstep": True,
           "real_time_factor": 0.0}
    controller = {"law": "feedback_linearization", "reference": "desired", "amplitude": 2.0,
                  "mu_model": 1.0}
    return LoopSpec(sim, controller, SAMPLES, episodes=EPISODES)


@pytest.fixture
def first_call(monkeypatch):
    """Make the first service call of this process lose its reply ("reply") or its request
    ("request"): either way its future never completes. The calls made, in order."""
    calls = []

    def losing(mode: str):
        real = Client.call_async

        def call_async(client, request):
            calls.append(client.service_name)
            if len(calls) > 1:
                return real(client, request)
            if mode == "reply":
                real(client, request)
            return Future()
        monkeypatch.setattr(Client, "call_async", call_async)
        monkeypatch.setattr(episodes, "EPISODE_TIMEOUT_S", TIMEOUT_S)
        return calls
    return losing


def _resets_logged(out: Path) -> list[str]:
    log = (out / "logs" / "vdp_sim.log").read_text()
    return [line.split("reset: ")[1].split(" starts")[0] for line in log.splitlines()
            if "reset: episode" in line]


@pytest.mark.parametrize("lost, sent", [("reply", 2), ("request", 3)])
def test_a_lost_first_reset_call_costs_the_run_nothing(first_call, tmp_path, lost, sent):
    calls = first_call(lost)
    domain = int(os.environ["ROS_DOMAIN_ID"]) + 2
    run = run_loop(spec(), tmp_path, domain)
    assert run.outcome == "done", run.failed_logs()
    assert [episode.index for episode in run.episodes] == list(range(EPISODES + 1))
    assert all(episode.t.size == SAMPLES and episode.t[0] == 0.0 for episode in run.episodes)
    # one reset per episode reached the sim: none was sent twice where one had arrived
    assert _resets_logged(tmp_path) == [f"episode {n}" for n in range(1, EPISODES + 1)]
    assert calls == ["/vdp_sim/reset"] * sent
