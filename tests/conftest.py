"""Every test run gets its own block of ROS domains, with discovery kept on the loopback.

The run's domain is ROS_DOMAIN_ID; tests that start a second graph beside it use the next
ones (the demo + 1, the episodes + 2 to + 4, the hosts + 5 and + 6), all within the block.
An exported ROS_DOMAIN_ID is honoured as the first domain (so that `ros2 topic echo` on it
sees the tests' graphs); otherwise a free block is picked. With pytest-xdist each worker has
a block of its own, the next ones. A domain is claimed with a lock that lasts as long as this
process, so that test runs side by side on one machine never share one. Set before anything
imports rclpy (`pytest_configure`): child processes inherit it.
"""
import atexit
import fcntl
import os
import sys
import tempfile
import time
from pathlib import Path

import pytest

FIRST_DOMAIN, LAST_DOMAIN, BLOCK = 10, 99, 8
LAST_ROS_DOMAIN = 232                     # the highest ROS_DOMAIN_ID Fast DDS takes on Linux
EXPORTED = "PIDOC_TESTS_EXPORTED_DOMAIN"  # what the user exported, for pytest-xdist's workers
_LOCKS = []
DOMAINS = pytest.StashKey[str]()


def _claim(first: int) -> bool:
    """Lock the block from `first` for this process; False if another test run holds any."""
    locks = Path(tempfile.gettempdir()) / "pidoc_ros_domains"
    locks.mkdir(exist_ok=True)
    held = []
    for domain in range(first, first + BLOCK):
        lock = open(locks / f"domain{domain}.lock", "w")
        held.append(lock)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            for taken in held:
                taken.close()
            return False
    _LOCKS.extend(held)
    return True


def _claim_domain_block() -> tuple[int, str]:
    """The first domain of this process's block, and how it was chosen."""
    exported = os.environ.setdefault(EXPORTED, os.environ.get("ROS_DOMAIN_ID", ""))
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0")[2:])
    if exported:
        first = int(exported) + worker * BLOCK
        if not 0 <= first <= LAST_ROS_DOMAIN - BLOCK + 1:
            raise pytest.UsageError(f"ROS_DOMAIN_ID={exported}: the tests need domains "
                                    f"{first} to {first + BLOCK - 1}, beyond 0-"
                                    f"{LAST_ROS_DOMAIN}")
        if not _claim(first):
            raise pytest.UsageError(f"ROS_DOMAIN_ID={exported}: domains {first} to "
                                    f"{first + BLOCK - 1} are in use by another test run")
        return first, f"from the exported ROS_DOMAIN_ID={exported}"
    blocks = (LAST_DOMAIN - FIRST_DOMAIN + 1) // BLOCK
    start = (os.getpid() + int(time.time())) % blocks
    for k in range(blocks):
        first = FIRST_DOMAIN + (start + k) % blocks * BLOCK
        if _claim(first):
            return first, "a free block (export ROS_DOMAIN_ID to choose it)"
    raise RuntimeError(f"all {blocks} blocks of ROS domains are taken by other test runs")


def pytest_configure(config):
    """Before collection, which imports rclpy: xdist's controller runs no tests, its workers
    claim their own blocks."""
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        return
    first, chosen = _claim_domain_block()
    atexit.register(lambda: [lock.close() for lock in _LOCKS])
    os.environ["ROS_DOMAIN_ID"] = str(first)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    config.stash[DOMAINS] = f"ROS domains {first} to {first + BLOCK - 1}: {chosen}"


def pytest_report_header(config):
    return config.stash.get(DOMAINS, "ROS domains: one block per xdist worker")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed test's report carries the output of the nodes it stopped (tests/rosgraph.py)."""
    report = (yield).get_result()
    rosgraph = sys.modules.get("rosgraph")
    if rosgraph is None or call.when == "setup":
        return
    if report.failed:
        for command, code, output in rosgraph.STOPPED:
            report.sections.append((f"{command} (exit code {code})", output))
    if call.when == "teardown" or report.failed:
        rosgraph.STOPPED.clear()


os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


class UnmarkedGraphTest(Exception):
    """A test outside the `graph` tier started a process or a ROS node."""


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """A test not marked `graph` may start no process (a node, a command, a compiler, a
    worker) and no rclpy context, nor may the fixtures it sets up: `-m "not graph"` is then
    the unit tier, by construction."""
    if item.get_closest_marker("graph") is not None:
        yield
        return
    import multiprocessing.util
    import subprocess

    import rclpy.context

    def refuse(*_args, **_kwargs):
        raise UnmarkedGraphTest(f"{item.nodeid} starts a process or a ROS node: mark it "
                                "@pytest.mark.graph (or its module: pytestmark)")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(subprocess.Popen, "_execute_child", refuse)
        patch.setattr(os, "fork", refuse)
        patch.setattr(multiprocessing.util, "spawnv_passfds", refuse)
        patch.setattr(rclpy.context.Context, "init", refuse)
        yield


# the network's two paths, for the tests that run on both (torch imported only here)
def fused_available():
    """Skips the test where the kernel cannot be (no C compiler to build it at install, or
    PIDOC_KERNELS=torch); a kernel that was not built, or is not this checkout's, fails it,
    with the reason."""
    from pidoc_ros.core import kernel_build, kernels

    if os.environ.get("PIDOC_KERNELS") == "torch":
        pytest.skip("PIDOC_KERNELS=torch switches the network kernel off")
    if kernel_build.compiler() is None:
        pytest.skip("no C compiler for the network kernel")
    kernels.loaded_library()


@pytest.fixture
def tensor_operations(monkeypatch):
    """PIDOC_KERNELS=torch, as a user sets it: the CPU runs the tensor operations."""
    import torch

    from pidoc_ros.core import kernels

    monkeypatch.setenv("PIDOC_KERNELS", "torch")
    kernels._library.cache_clear()
    assert kernels.path(torch.float64) == "torch"
    yield
    kernels._library.cache_clear()


@pytest.fixture(params=["kernel", "tensor"])
def network_path(request, monkeypatch):
    """The test runs on the C kernel (and checks that it did) and on tensor operations."""
    if request.param == "tensor":
        request.getfixturevalue("tensor_operations")
        yield request.param
        return
    from pidoc_ros.core import kernels

    fused_available()
    calls = []
    real_forward = kernels.network_forward
    monkeypatch.setattr(kernels, "network_forward",
                        lambda *args: calls.append(args) or real_forward(*args))
    yield request.param
    assert calls, "the network never ran on the kernel"


@pytest.fixture
def sim_in_process(monkeypatch):
    """vdp_sim built in process, its publishes through a stand-in for `try_publish` that
    refuses (as a full reader's queue does) the topics this test lists, once per entry;
    (the node, what was sent as (topic, step), the topics to refuse)."""
    import rclpy
    from rclpy.context import Context

    import pidoc_ros.nodes.sim.node
    from pidoc_ros.online.wire import NANO, decode_joint_state

    context = Context()
    rclpy.init(context=context)
    sim = pidoc_ros.nodes.sim.node.VdpSim(context=context)
    dt = sim.get_parameter("dt").value
    sent, refuse = [], []

    def try_publish(publisher, msg, failures):
        if refuse and refuse[0] == publisher.topic_name:
            refuse.pop(0)
            return False
        stamp = decode_joint_state(msg).stamp_nanoseconds / NANO
        sent.append((publisher.topic_name, round(stamp / dt)))
        return True
    monkeypatch.setattr(pidoc_ros.nodes.sim.node, "try_publish", try_publish)
    try:
        yield sim, sent, refuse
    finally:
        sim.destroy_node()
        rclpy.try_shutdown(context=context)
