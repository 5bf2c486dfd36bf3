"""Every test run gets its own block of ROS domains, with discovery kept on the loopback.

The run's domain is ROS_DOMAIN_ID; tests that start a second graph beside it use the next
ones (the demo + 1, the episodes + 2 to + 4, the hosts + 5 and + 6), all within the block.
A block is claimed with a lock that lasts as long as this process, so that test runs side by
side on one machine never share a domain. Set here, at import, before anything imports
rclpy: child processes inherit it.
"""
import atexit
import fcntl
import os
import tempfile
import time
from pathlib import Path

import pytest

FIRST_DOMAIN, LAST_DOMAIN, BLOCK = 10, 99, 8
BLOCKS = (LAST_DOMAIN - FIRST_DOMAIN + 1) // BLOCK


def _claim_domain_block():
    """The first domain of a free block, and the open lock file that holds it."""
    locks = Path(tempfile.gettempdir()) / "pidoc_ros_domains"
    locks.mkdir(exist_ok=True)
    start = (os.getpid() + int(time.time())) % BLOCKS
    for k in range(BLOCKS):
        block = (start + k) % BLOCKS
        lock = open(locks / f"block{block}.lock", "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        return FIRST_DOMAIN + block * BLOCK, lock
    raise RuntimeError(f"all {BLOCKS} blocks of ROS domains are taken by other test runs")


_DOMAIN, _DOMAIN_LOCK = _claim_domain_block()
atexit.register(_DOMAIN_LOCK.close)
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


# the network's two paths, for the tests that run on both (torch imported only here)
def fused_available():
    from pidoc_ros.core import kernels

    if kernels._library() is None:
        pytest.skip("no C compiler for the network kernel")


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
