"""The repository is a ROS 2 package too: colcon builds it (ament_python) into the layout that
`ros2 run pidoc_ros pidoc-node` reads, and package.xml says what rosdep needs.

The build runs on a copy of the working tree in a temporary folder, so that nothing is
written into the repository (setuptools leaves `*.egg-info` beside the sources). About ten
seconds on 2 cores.
"""
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package
from test_layering import PACKAGES, imports_of, module_name

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
COLCON = Path(sys.executable).with_name("colcon")
RUN_S = 120


def working_tree_copy(destination: Path) -> set[str]:
    """The files git would commit from the working tree (tracked and new, not ignored)."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT, capture_output=True, text=True, check=True, timeout=RUN_S)
    files = {name for name in listed.stdout.split("\0") if name and (ROOT / name).is_file()}
    for name in files:
        (destination / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, destination / name)
    return files


def files_under(folder: Path) -> set[str]:
    return {str(path.relative_to(folder)) for path in folder.rglob("*") if path.is_file()}


def sourced_environment(setup_script: Path) -> dict[str, str]:
    """The environment after `. setup_script`, as a user's shell has it."""
    done = subprocess.run(["sh", "-c", '. "$1" && env -0', "sh", str(setup_script)],
                          capture_output=True, text=True, check=True, timeout=RUN_S)
    return dict(entry.split("=", 1) for entry in done.stdout.split("\0") if "=" in entry)


@pytest.fixture(scope="module")
def colcon_build(tmp_path_factory):
    """colcon build of a copy of the working tree: source copy, files copied, install base, and
    what colcon logged."""
    work = tmp_path_factory.mktemp("colcon")
    source = work / "src" / "pidoc_ros"
    copied = working_tree_copy(source)
    install = work / "install"
    done = subprocess.run(
        [str(COLCON), "--log-base", str(work / "log"), "build", "--base-paths", str(source),
         "--build-base", str(work / "build"), "--install-base", str(install),
         "--packages-select", "pidoc_ros"],
        cwd=work, capture_output=True, text=True, timeout=RUN_S)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    return source, copied, install, done.stderr


def test_colcon_writes_nothing_into_the_sources(colcon_build):
    source, copied, *_ = colcon_build
    assert files_under(source) == copied


def test_the_package_installs_its_marker_and_manifest_itself(colcon_build):
    """colcon-ros adds both when a package does not, with a warning that it will stop."""
    assert "doesn't explicitly install" not in colcon_build[3], colcon_build[3]


def test_the_install_has_the_marker_the_manifest_the_benchmark_and_the_dds_profile(colcon_build):
    prefix = colcon_build[2] / "pidoc_ros"
    assert (prefix / "share/ament_index/resource_index/packages/pidoc_ros").is_file()
    assert (prefix / "share/pidoc_ros/package.xml").read_text() == \
        (ROOT / "package.xml").read_text()
    assert (prefix / "share/pidoc_ros/config/benchmark.yaml").is_file()
    site = prefix / f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"
    assert (site / "pidoc_ros/ros/fastdds.xml").is_file()


def test_every_console_script_is_an_executable_where_ros2_run_looks(colcon_build):
    executables = colcon_build[2] / "pidoc_ros" / "lib" / "pidoc_ros"
    found = {path.name for path in executables.iterdir() if os.access(path, os.X_OK)}
    assert found == set(PROJECT["scripts"])


def test_the_installed_node_runs_from_the_install_not_the_editable_checkout(colcon_build):
    """As `ros2 run` does: the package's prefix from the ament index, then its lib/pidoc_ros."""
    install = colcon_build[2]
    env = sourced_environment(install / "local_setup.sh")
    where = subprocess.run(
        [sys.executable, "-c", "from ament_index_python.packages import get_package_prefix;"
         "import pidoc_ros; print(get_package_prefix('pidoc_ros')); print(pidoc_ros.__file__)"],
        env=env, cwd=install.parent, capture_output=True, text=True, timeout=RUN_S)
    assert where.returncode == 0, where.stderr
    prefix, module = map(Path, where.stdout.split())
    assert prefix == install / "pidoc_ros"
    assert module.is_relative_to(prefix)
    done = subprocess.run([str(prefix / "lib/pidoc_ros/pidoc-node"), "--help"], env=env,
                          cwd=install.parent, capture_output=True, text=True, timeout=RUN_S)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: pidoc-node")


def test_package_xml_is_format_3_and_agrees_with_pyproject():
    package = parse_package(str(ROOT))
    package.validate()
    assert package.package_format == 3
    assert package.get_build_type() == "ament_python"
    assert (package.name, package.version, package.description, package.licenses) == \
        (PROJECT["name"], PROJECT["version"], PROJECT["description"], [PROJECT["license"]])


def test_package_xml_declares_every_ros_package_the_code_imports():
    ros_packages = set(os.listdir(Path(sys.prefix) / "share/ament_index/resource_index/packages"))
    sources = [path for package in PACKAGES for path in (ROOT / package).rglob("*.py")]
    imported = {name.split(".")[0] for path in sources
                for name in imports_of(path, module_name(path, ROOT))}
    declared = {dependency.name for dependency in parse_package(str(ROOT)).exec_depends}
    assert imported & ros_packages
    assert imported & ros_packages <= declared, sorted((imported & ros_packages) - declared)
