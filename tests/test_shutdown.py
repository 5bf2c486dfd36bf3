"""A teardown that hangs (Fast DDS can deadlock destroying a participant) does not keep a
stopped node alive: past the runner's limit, or on a second signal, the process ends with the
exit code it had decided, and says so on stderr. What a stopping node could not hand on is
reported, not lost without a word."""
import contextlib
import select
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node
from rosgraph import count, listening, start_node, statuses, stop
from sensor_msgs.msg import JointState

from pidoc_ros.ros.graph import DIAGNOSTICS_QOS, SAMPLE_QOS

pytestmark = pytest.mark.graph

# A node whose close() decides exit code 1 and whose teardown never returns.
STUCK_NODE = """
import sys, threading
from rclpy.node import Node
from pidoc_ros.ros import runner
from pidoc_ros.lifecycle import ExitCode

class Stuck(Node):
    NAME, PARAMETERS = "stuck_teardown", []
    def __init__(self):
        super().__init__(self.NAME)
        print("spinning", flush=True)
    def close(self):
        return ExitCode.FAILED

def retire(spinner, node):
    print("tearing down", flush=True)
    threading.Event().wait()

runner.retire = retire
runner.TEARDOWN_LIMIT_S = float(sys.argv[1])
sys.exit(runner.run_node(Stuck, ["stuck"]))
"""
ENDS_WITHIN_S = 60.0        # a bound on a hang, not a speed check


def start_stuck(limit_s: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", STUCK_NODE, str(limit_s)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_line(process: subprocess.Popen, expected: str) -> None:
    deadline = time.monotonic() + ENDS_WITHIN_S
    while True:
        remaining = deadline - time.monotonic()
        assert remaining > 0, f"no {expected!r} from the node"
        if select.select([process.stdout], [], [], remaining)[0]:
            line = process.stdout.readline()
            assert line, f"the node ended before {expected!r}: {process.stderr.read()}"
            if line.strip() == expected:
                return


def ended(process: subprocess.Popen) -> tuple[int | None, str]:
    try:
        return process.wait(ENDS_WITHIN_S), process.stderr.read()
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return None, process.stderr.read()


@pytest.fixture
def stuck():
    processes = []

    def start(limit_s: float) -> subprocess.Popen:
        processes.append(start_stuck(limit_s))
        wait_for_line(processes[-1], "spinning")
        return processes[-1]
    yield start
    for process in processes:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_a_teardown_that_hangs_ends_with_the_decided_exit_code(stuck):
    process = stuck(1.0)
    process.send_signal(signal.SIGINT)
    code, stderr = ended(process)
    assert code == 1, f"exit {code}: {stderr}"
    assert "stuck_teardown: ending the ROS teardown unfinished, as it had not returned " \
           "within 1 s" in stderr
    assert "Traceback" not in stderr


def test_a_second_signal_during_the_teardown_ends_it_at_once(stuck):
    process = stuck(3600.0)
    process.send_signal(signal.SIGTERM)
    wait_for_line(process, "tearing down")
    process.send_signal(signal.SIGINT)
    code, stderr = ended(process)
    assert code == 1, f"exit {code}: {stderr}"
    assert "ending the ROS teardown unfinished, as SIGINT came" in stderr


def test_samples_a_reader_had_not_taken_at_the_stop_are_reported_as_lost():
    """A reader that never takes its samples: at the stop the simulator's last status and log
    say that its readers had not acknowledged everything, and what was never published."""
    with listening((DiagnosticArray, "/diagnostics", DIAGNOSTICS_QOS)) as listener, \
            stalled_reader():
        sim = start_node("vdp_sim", real_time_factor=0.0, wait_for_subscribers=1)
        listener.wait_for(lambda m: any(count(s, "held_back") for s in statuses(
            m, "vdp_sim: plant")), 60, "the stalled reader to hold stepping back")
        code, output = stop(sim, timeout=ENDS_WITHIN_S)
        last = listener.wait_for(lambda m: any(s.get("unacknowledged_at_stop") for s in statuses(
            m, "vdp_sim: plant")), 10, "the last status")
    status = statuses(last, "vdp_sim: plant")[-1]
    assert status["unacknowledged_at_stop"] == "/vdp/charge"
    assert int(status["unsent_at_stop"]) in (1, 2)
    assert code == 0 and "had not acknowledged everything within 3 s" in output, output


@contextlib.contextmanager
def stalled_reader():
    """A subscriber of vdp/charge in a context nobody spins: its queue fills and stays full."""
    context = Context()
    rclpy.init(context=context)
    node = Node("stalled_reader", context=context, start_parameter_services=False)
    node.create_subscription(JointState, "/vdp/charge", lambda _: None, SAMPLE_QOS)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
