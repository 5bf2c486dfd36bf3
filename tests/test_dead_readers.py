"""Readers killed with -9 in the setting `pidoc-compare` runs in: lock-step at real_time_factor
0, where the simulator waits for every reader of its samples. The run ends with the reason,
the other nodes stop cleanly, and nothing hangs: the dead reader's participant is given up
within the profile's lease (`fastdds.xml`: 2 s), so the writers it held go on.

Each run is a process of its own (this file, run as a script), as pidoc-compare runs each row:
the episode runner forks the nodes, which must come before rclpy is imported.
"""
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from pidoc_ros.cli.processes import RECORDER, STOP_GRACE_S

pytestmark = pytest.mark.graph

# an episode of ~10 s at the lock-step's ~2000 steps a second, ten of pidoc's status periods:
# the kill comes at its first status that counts samples, well inside the episode (at 2000
# samples a quiet machine ran the whole episode before that first status)
SAMPLES = 20000
EPISODE_S = 240.0              # a whole episode on a busy 2-core machine, with start-up
VICTIMS = ("vdp_controller", "pidoc", RECORDER)


def run(victim: str, out: Path, domain: int) -> None:
    """One lock-step episode with `victim` killed at pidoc's first status that counts samples
    (mid-episode); out/outcome.json says how the run ended and when the kill came."""
    from pidoc_ros.cli.episodes import LoopSpec, run_loop
    from pidoc_ros.cli.processes import recorder_child

    class Watched(LoopSpec):
        def children(self, logs):
            self.kids = {child.name: child for child in super().children(logs)}
            return list(self.kids.values())

    spec = Watched(sim={"dt": 0.01, "lockstep": True, "real_time_factor": 0.0},
                   controller={"law": "feedback_linearization", "reference": "desired"},
                   samples=SAMPLES,
                   pidoc={"window": SAMPLES, "hop": SAMPLES, "layers": 1, "neurons": 4,
                          "max_iter": 5},
                   recorder=recorder_child(out / "bag", out / "logs") if victim == RECORDER
                   else None)
    killed_at = []

    class KillMidEpisode:
        """Told each pidoc status by the runner: the kill, once samples are going in."""

        def update(self, status: dict) -> None:
            if not killed_at and status.get("samples_accepted", 0) > 0:
                killed_at.append(status["samples_accepted"])
                process = spec.kids[victim].process
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()

    result = run_loop(spec, out, domain, progress=KillMidEpisode())
    (out / "outcome.json").write_text(json.dumps({
        "outcome": result.outcome, "killed_at": killed_at,
        "exit_codes": {child.name: child.exit_code for child in result.kids}}))


@pytest.mark.parametrize("victim", VICTIMS)
def test_a_reader_killed_mid_episode_ends_the_run_with_the_reason(tmp_path, victim):
    domain = int(os.environ["ROS_DOMAIN_ID"]) + 3
    # the episode, then each survivor's whole stopping grace: a hang would run past it
    done = subprocess.run([sys.executable, __file__, victim, str(tmp_path), str(domain)],
                          capture_output=True, text=True,
                          timeout=EPISODE_S + 4 * sum(STOP_GRACE_S))
    assert done.returncode == 0, done.stdout + done.stderr
    ended = json.loads((tmp_path / "outcome.json").read_text())
    (accepted,) = ended["killed_at"]
    assert accepted < SAMPLES, "the kill came after the episode"
    assert ended["outcome"].startswith(f"{victim} exited early with code -9"), ended
    survivors = {name: code for name, code in ended["exit_codes"].items() if name != victim}
    # 0: each stopped on the first signal; a node that hung in its teardown has another code
    assert set(survivors.values()) == {0}, (ended, *[
        log.read_text()[-3000:] for log in (tmp_path / "logs").glob("*.log")])
    assert ended["exit_codes"][victim] == -signal.SIGKILL


if __name__ == "__main__":
    run(sys.argv[1], Path(sys.argv[2]), int(sys.argv[3]))
