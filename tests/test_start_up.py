"""Ctrl-C or SIGTERM while a node or a command is still importing (torch, rclpy) ends it with
exit code 130 and one line, by its console script and by `python -m`, as the commands start
the nodes.

The signal comes while the import is held half done: a `sitecustomize` on PYTHONPATH adds an
import finder that, asked for the module named in BLOCK_AT (torch._C, which torch's own
`__init__` imports midway), writes BLOCK_MARK and sleeps, in short steps: the signal may
reach one of the threads that numpy and torch have started by then, and Python runs its
handler in the main thread only once that thread runs Python again. The test waits for that
file, so the signal lands inside the import whatever the machine's load."""
import importlib.util
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from pidoc_ros import entry_points
from pidoc_ros.entry_points import MODULES

HOOK = """
import os, sys, time

class HoldImport:
    def find_spec(self, name, path=None, target=None):
        if name == os.environ.get("BLOCK_AT"):
            open(os.environ["BLOCK_MARK"], "w").close()
            for _ in range(12000):
                time.sleep(0.01)
        return None

sys.meta_path.insert(0, HoldImport())
"""
BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parent.parent
REACH_S = 120.0             # a loaded machine takes seconds to reach the import
END_S = 20.0


def held_in_import(command: list[str], module: str, tmp_path: Path) -> subprocess.Popen:
    """`command` started and held inside the import of `module`."""
    (tmp_path / "sitecustomize.py").write_text(HOOK)
    mark = tmp_path / "importing"
    env = {**os.environ, "BLOCK_AT": module, "BLOCK_MARK": str(mark),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path),
                                                       os.environ.get("PYTHONPATH")]))}
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + REACH_S
    while not mark.exists():
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"{command} never reached the import of {module}: "
                        f"{process.communicate()}")
        time.sleep(0.01)
    return process


@pytest.mark.graph
@pytest.mark.parametrize("command, program, module", [
    ([str(BIN / "pidoc-node")], "pidoc-node", "torch._C"),
    ([sys.executable, "-m", "pidoc_ros.nodes.trainer.node"],
     "python -m pidoc_ros.nodes.trainer.node", "torch._C"),
    ([sys.executable, "-m", "pidoc_ros.nodes.sim.node"], "python -m pidoc_ros.nodes.sim.node",
     "rclpy._rclpy_pybind11"),
    ([str(BIN / "pidoc-echo"), "/vdp/charge"], "pidoc-echo", "rclpy._rclpy_pybind11"),
    ([str(BIN / "pidoc-train")], "pidoc-train", "torch._C"),      # torch, from inside main
], ids=["pidoc-node", "python-m-pidoc_node", "python-m-sim-node", "pidoc-echo", "pidoc-train"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_during_the_start_up_import_is_one_line_and_130(command, program, module,
                                                                      sig, tmp_path):
    process = held_in_import(command, module, tmp_path)
    process.send_signal(sig)
    try:
        _, stderr = process.communicate(timeout=END_S)
    finally:
        process.kill()
    assert process.returncode == 130, stderr
    assert stderr.splitlines() == [
        f"{program}: stopped by {sig.name} while starting, before anything had started "
        "(exit code 130)"], stderr
    with pytest.raises(ProcessLookupError):
        os.killpg(process.pid, 0)            # nothing of it left


def test_every_console_script_imports_its_module_under_the_guard():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {name: f"pidoc_ros.entry_points:{name.replace('-', '_')}"
                       for name in scripts}
    assert set(MODULES) == {name.replace("-", "_") for name in scripts}
    for module in MODULES.values():
        source = Path(importlib.util.find_spec(module).origin).read_text()
        assert "\ndef main(" in source, module
    with pytest.raises(AttributeError):
        entry_points.pidoc_nothing  # noqa: B018
