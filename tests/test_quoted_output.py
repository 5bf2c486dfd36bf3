"""The output the docs quote comes from runs, and these tests keep it honest: the README's demo
block against a run of the demo's small configuration, and docs/by_hand.md's `ros2 param
set` refusals against what the nodes' parameter services answer."""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter, get_parameter_value
from rosbags.rosbag2 import Reader
from rosgraph import Listener, reply, start_node, stop_cleanly

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parent.parent
NUMBER = re.compile(r"-?(\d+(\.\d+)?(e[-+]?\d+)?|nan|inf)")
EMPTY_CELL = re.compile(r"(?<=\| )-(?= \|)")
RECORDING = re.compile(r"recording: (\S+), (\d+) messages: (.*) \(pidoc-record's log: (\S+)\)")
# the nodes, by the name `ros2 param set` takes, and the processes they run in
NODES = {"/pidoc": "pidoc", "/vdp_sim": "vdp_sim", "/pidoc_monitor": "pidoc_monitor",
         "/vdp_controller": "vdp_controller"}


def indented_block(text: str, first: str) -> list[str]:
    """The indented block whose first line is `first`, unindented; blank lines kept."""
    lines = text.splitlines()
    start = lines.index(f"    {first}")
    block = []
    for line in lines[start:]:
        if line and not line.startswith("    "):
            break
        block.append(line[4:])
    while block and not block[-1]:
        block.pop()
    return block


def form(line: str) -> str:
    """A line with its numbers blanked (a table's "-" too, a figure a run did not have):
    what any run prints in that place."""
    return NUMBER.sub("#", EMPTY_CELL.sub("#", line))


def recording(line: str) -> tuple[int, dict[str, int]]:
    """(messages, {topic: messages}) of a `recording:` line; the topics in any order."""
    _bag, total, listed, _log = RECORDING.fullmatch(line).groups()
    topics = dict(item.rsplit(" ", 1) for item in listed.split(", "))
    return int(total), {topic: int(count) for topic, count in topics.items()}


def test_the_readme_demo_block_has_the_form_and_the_topics_of_a_run(tmp_path):
    quoted = indented_block((ROOT / "README.md").read_text(), "$ scripts/demo --domain-id 100")
    domain = str(int(os.environ["ROS_DOMAIN_ID"]) + 1)
    # out/demo, as the README's run: from a folder of its own
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "demo.py"), "--layers", "1", "--neurons", "8",
         "--window", "500", "--hop", "500", "--max-iter", "60", "--real-time-factor", "20",
         "--domain-id", domain, "--timeout", "90"],
        capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    printed = (done.stdout + done.stderr).splitlines()
    forms = {form(line) for line in printed}
    # pidoc's progress comes every 3 s: a short run need not print each kind of line
    for line in quoted[1:]:
        if not line.lstrip().startswith("pidoc:") and not line.startswith("recording:"):
            assert form(line) in forms, f"the README's line is not one a run prints: {line}"
    (quoted_line,) = [line for line in quoted if line.startswith("recording:")]
    (printed_line,) = [line for line in printed if line.startswith("recording:")]
    total, quoted_counts = recording(quoted_line)
    _, counts = recording(printed_line)
    assert total == sum(quoted_counts.values())
    assert quoted_counts.keys() == counts.keys()
    with Reader(tmp_path / "out" / "demo" / "bag") as bag:
        assert {c.topic for c in bag.connections} == counts.keys()
    # two windows: each window's samples and their truth, one trajectory and one desired
    # trajectory each (the README's of 3000 samples, the run's of 500)
    for samples, found in ((6000, quoted_counts), (1000, counts)):
        assert (found["/vdp/charge"], found["/vdp/truth"]) == (samples, samples)
        assert (found["/pidoc/control"], found["/pidoc/desired"]) == (2, 2)
    assert "samples: vdp_sim published 6000, pidoc accepted 6000, dropped 0, pidoc_monitor " \
           "received 6000; windows skipped 0" in quoted


def quoted_refusals() -> list[tuple[str, str, str, str]]:
    """docs/by_hand.md's `ros2 param set NODE NAME VALUE` and the line each printed."""
    lines = (ROOT / "docs" / "by_hand.md").read_text().splitlines()
    found = []
    for command, said in zip(lines, lines[1:]):
        if command.startswith("    $ ros2 param set "):
            node, name, value = command.split()[4:]
            found.append((node, name, value, said.strip()))
    return found


@pytest.fixture(scope="module")
def nodes():
    processes = {NODES[node]: start_node(NODES[node]) for node in
                 sorted({node for node, *_ in quoted_refusals()})}
    listener = Listener("test_param_set")
    yield listener
    listener.close()
    stop_cleanly(processes)


@pytest.mark.parametrize("node, name, value, said", quoted_refusals())
def test_by_hand_quotes_what_ros2_param_set_prints(nodes, node, name, value, said):
    """As Jazzy's `ros2 param set` does: the value through get_parameter_value, the
    node's set_parameters service, "Setting parameter failed: " and the reason."""
    client = nodes.node.create_client(SetParameters, f"{node}/set_parameters")
    try:
        assert client.wait_for_service(timeout_sec=30.0)
        request = SetParameters.Request(parameters=[
            Parameter(name).to_parameter_msg()])
        request.parameters[0].value = get_parameter_value(string_value=value)
        (result,) = reply(lambda: client.call_async(request), 30.0, f"{node}'s answer").results
    finally:
        nodes.node.destroy_client(client)
    assert not result.successful
    assert f"Setting parameter failed: {result.reason}" == said


def quoted_sessions(text: str, first: str) -> list[tuple[str, list[str]]]:
    """The `$ command` lines of the block that starts with `first`, each with the lines it
    printed."""
    sessions = []
    for line in indented_block(text, first):
        if line.startswith("$ "):
            sessions.append((line[2:], []))
        else:
            sessions[-1][1].append(line)
    return sessions


def test_by_hand_quotes_what_the_start_up_refusals_print(tmp_path):
    """Run as a user's shell runs them, in a folder of their own, with .venv/bin on PATH;
    each refusal is its one line and exit code 2."""
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    sessions = quoted_sessions((ROOT / "docs" / "by_hand.md").read_text(),
                               "$ pidoc-node --ros-args -p window:=1")
    assert len(sessions) == 5
    for command, said in sessions:
        done = subprocess.run(["bash", "-c", command], capture_output=True, text=True,
                              timeout=60, cwd=tmp_path, env=env)
        assert (done.stdout + done.stderr).splitlines() == said, command
        assert done.returncode == (2 if said else 0), command
