"""The unit tier holds by construction: a test that is not marked `graph` and starts a
process or a ROS node, itself or through its fixtures, fails with the reason
(tests/conftest.py), so `pytest -m "not graph"` runs no process and no node."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph

PROBE = '''
import subprocess
import sys

import pytest
import rclpy


@pytest.fixture(scope="module")
def process():
    subprocess.run([sys.executable, "-c", "pass"], check=True)


def test_a_process():
    subprocess.run([sys.executable, "-c", "pass"], check=True)


def test_a_node():
    rclpy.init()


def test_a_fixture_that_starts_a_process(process):
    pass


@pytest.mark.graph
def test_marked():
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    rclpy.init()
    rclpy.shutdown()


def test_pure():
    assert sum(range(4)) == 6
'''


def test_an_unmarked_test_that_starts_a_process_or_a_node_fails(tmp_path):
    shutil.copy(Path(__file__).with_name("conftest.py"), tmp_path / "conftest.py")
    (tmp_path / "test_probe.py").write_text(PROBE)
    done = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-rfE",
                           "-W", "ignore::pytest.PytestUnknownMarkWarning", str(tmp_path)],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path)
    said = done.stdout + done.stderr
    assert "2 failed, 2 passed, 1 error" in said, said
    for name in ("test_a_process", "test_a_node", "test_a_fixture_that_starts_a_process"):
        assert f"UnmarkedGraphTest: test_probe.py::{name} starts a process or a ROS node: " \
               "mark it @pytest.mark.graph" in said, said
