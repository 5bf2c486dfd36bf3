"""The architecture as a test: each layer imports only the layers below it, the pure layers
never touch ROS, and no module imports itself back through others.

    cli  >  nodes/X  >  ros  >  online, paper  >  plots  >  core

(plots: the figures, which the paper's report and the commands and nodes all draw), and
every layer may use `pidoc_ros.lifecycle` (exit codes, stop signals), which uses none. In
a node's folder (`pidoc_ros/nodes/X`) only `node.py` touches ROS: the folder's other modules
are pure, on core, online, plots and each other alone, and the commands (cli) may run them in
process.
"""
import ast
import subprocess
import sys
from pathlib import Path

import pytest
from sources import PACKAGES, imports_of, module_name

ROOT = Path(__file__).resolve().parent.parent
SHARED = "pidoc_ros.lifecycle"
ALLOWED = {                       # a module under the key may import project modules under these
    "pidoc_ros.core": ("pidoc_ros.core", SHARED),
    "pidoc_ros.online": ("pidoc_ros.core", "pidoc_ros.online", SHARED),
    "pidoc_ros.plots": ("pidoc_ros.core", SHARED),
    "pidoc_ros.paper": ("pidoc_ros.core", "pidoc_ros.plots", "pidoc_ros.paper", SHARED),
    "pidoc_ros.ros": ("pidoc_ros.core", "pidoc_ros.online", "pidoc_ros.plots", "pidoc_ros.paper",
                      "pidoc_ros.ros", SHARED),
    "pidoc_ros.cli": ("pidoc_ros.core", "pidoc_ros.online", "pidoc_ros.plots", "pidoc_ros.paper",
                      "pidoc_ros.ros", "pidoc_ros.cli", SHARED),
    "pidoc_ros": (SHARED,),          # the package's start-up guard, the console scripts
}
PURE = ("pidoc_ros.core", "pidoc_ros.online", "pidoc_ros.plots", "pidoc_ros.paper")
WINGS = sorted(path.parent.name for path in (ROOT / "pidoc_ros/nodes").glob("*/node.py"))


def wing_rules(wing: str) -> tuple[dict[str, tuple[str, ...]], tuple[str, ...]]:
    """A node's folder: its node (and __init__) may use the layers below cli and the
    folder; each other module is pure, on core, online, plots (the monitor's figures) and
    the folder's pure modules; (rules, the pure modules)."""
    folder = f"pidoc_ros.nodes.{wing}"
    pure = tuple(sorted(f"{folder}.{path.stem}" for path in
                        (ROOT / "pidoc_ros/nodes" / wing).glob("*.py")
                        if path.stem not in ("node", "__init__")))
    rules = {folder: ("pidoc_ros.core", "pidoc_ros.online", "pidoc_ros.plots",
                      "pidoc_ros.paper", "pidoc_ros.ros", folder, SHARED)}
    rules.update({module: ("pidoc_ros.core", "pidoc_ros.online", "pidoc_ros.plots", *pure,
                           SHARED) for module in pure})
    return rules, pure


for _wing in WINGS:
    _rules, _pure = wing_rules(_wing)
    ALLOWED.update(_rules)
    # the commands may run a node's pure parts in their own process (pidoc-identify)
    ALLOWED["pidoc_ros.cli"] += _pure
    PURE += _pure
ROS_PACKAGES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "rosidl_runtime_py")


def project_graph(root: Path) -> tuple[dict[str, set[str]], dict[str, Path]]:
    """Module -> the project modules it imports; module -> its source file."""
    sources = {module_name(path, root): path for package in PACKAGES
               for path in (root / package).rglob("*.py")}
    return {module: {name for name in imports_of(path, module) if name in sources}
            for module, path in sources.items()}, sources


def layer(module: str) -> str:
    return max((key for key in ALLOWED if module == key or module.startswith(key + ".")),
               key=len)


def violations(root: Path) -> list[str]:
    graph, sources = project_graph(root)
    found = []
    for module, imported in sorted(graph.items()):
        allowed = ALLOWED[layer(module)]
        for name in sorted(imported):
            if not any(name == a or name.startswith(a + ".") for a in allowed):
                found.append(f"{module} imports {name}")
        if layer(module) in PURE:
            for name in sorted(imports_of(sources[module], module)):
                top = name.split(".")[0]
                if top in ROS_PACKAGES or top.endswith(("_msgs", "_srvs")):
                    found.append(f"{module} imports the ROS package {name}")
    return found


def cycles(root: Path) -> list[list[str]]:
    graph, _ = project_graph(root)
    found, state = [], {}

    def visit(module, path):
        state[module] = "open"
        for name in sorted(graph[module]):
            if state.get(name) == "open":
                found.append(path[path.index(name):] + [name])
            elif name not in state:
                visit(name, path + [name])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    return found


def test_every_import_follows_the_layering():
    assert violations(ROOT) == []


def test_there_are_no_import_cycles():
    assert cycles(ROOT) == []


def test_the_checks_catch_a_core_module_that_imports_rclpy_and_a_cycle(tmp_path):
    for package in ("pidoc_ros/core", "pidoc_ros/nodes/sim"):
        (tmp_path / package).mkdir(parents=True)
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "pidoc_ros" / "__init__.py").write_text("")
    (tmp_path / "pidoc_ros/nodes/__init__.py").write_text("")
    (tmp_path / "pidoc_ros/core/a.py").write_text("import rclpy\nfrom . import b\n")
    (tmp_path / "pidoc_ros/core/b.py").write_text("from pidoc_ros.core import a\n")
    (tmp_path / "pidoc_ros/core/c.py").write_text("from pidoc_ros.nodes.sim import node\n")
    (tmp_path / "pidoc_ros/nodes/sim/node.py").write_text("")
    (tmp_path / "pidoc_ros/nodes/sim/stepping.py").write_text("from . import node\n")
    assert violations(tmp_path) == ["pidoc_ros.core.a imports the ROS package rclpy",
                                    "pidoc_ros.core.c imports pidoc_ros.nodes.sim",
                                    "pidoc_ros.core.c imports pidoc_ros.nodes.sim.node",
                                    "pidoc_ros.nodes.sim.stepping imports pidoc_ros.nodes.sim",
                                    "pidoc_ros.nodes.sim.stepping imports "
                                    "pidoc_ros.nodes.sim.node"]
    assert cycles(tmp_path) == [["pidoc_ros.core.a", "pidoc_ros.core.b", "pidoc_ros.core.a"]]


@pytest.mark.graph
@pytest.mark.parametrize("layer_name", PURE)
def test_the_pure_layers_import_without_rclpy(layer_name):
    graph, _ = project_graph(ROOT)
    modules = sorted(m for m in graph if m == layer_name or m.startswith(layer_name + "."))
    probe = "; ".join([f"import {m}" for m in modules] + [
        "import sys",
        "ros = sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy' or "
        "m.split('.')[0].endswith(('_msgs', '_srvs')))",
        "print(ros); assert not ros"])
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr


NODE_LINES_LIMIT = 150           # a node reads like ros2/examples plus its parameters


def node_classes(root: Path) -> dict[str, int]:
    """Every GraphNode subclass of the project, by module and name: its length in lines."""
    found = {}
    for module, path in project_graph(root)[1].items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and any(
                    ast.unparse(base).split(".")[-1] == "GraphNode" for base in node.bases):
                found[f"{module}.{node.name}"] = node.end_lineno - node.lineno + 1
    return found


def test_every_node_is_thin():
    """The logic lives in the pure layers; a node turns messages into arrays and back,
    holds parameters and schedules work."""
    nodes = node_classes(ROOT)
    assert len(nodes) >= 5, nodes
    assert {name: lines for name, lines in nodes.items() if lines > NODE_LINES_LIMIT} == {}


def test_no_test_module_imports_another():
    """Shared helpers live in conftest or a helper module (rosgraph, sources, textbook)."""
    tests = ROOT / "tests"
    importing = {path.name: sorted(name for name in imports_of(path, path.stem)
                                   if name.split(".")[0].startswith("test_"))
                 for path in tests.glob("test_*.py")}
    assert {name: found for name, found in importing.items() if found} == {}
