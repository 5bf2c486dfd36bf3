"""The repository is a ROS 2 package too: colcon builds it (ament_python) into the layout that
`ros2 run pidoc_ros pidoc-node` reads, and package.xml says what rosdep needs.

The build runs on a copy of the working tree in a temporary folder, so that nothing is
written into the repository (setuptools leaves `*.egg-info` beside the sources), once with
the .venv's colcon and setuptools and once with each setuptools of Jazzy's platforms, which a
stock machine's colcon runs setup.py with: colcon as in the .venv, in a venv of its own that
pip makes once and pytest's cache keeps. About ten seconds a build on 2 cores.
"""
import configparser
import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package
from test_layering import PACKAGES, imports_of, module_name

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
SETUP_CFG = configparser.ConfigParser(interpolation=None)
SETUP_CFG.read(ROOT / "setup.cfg")
COLCON = Path(sys.executable).with_name("colcon")
SITE_PACKAGES = f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"
RUN_S = 120
# Ubuntu 24.04's python3-setuptools, and an older one (Debian 12 has 66)
STOCK_SETUPTOOLS = ("68.1.2", "65.5.1")
COLCON_PACKAGES = ("colcon-core", "colcon-ros", "colcon-python-setup-py",
                   "colcon-package-selection")
PIP_S = 600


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


def venv_with_setuptools(setuptools: str, cache: Path) -> Path:
    """A venv of the .venv's colcon and this setuptools, made once and kept in `cache`; the
    test skips where pip cannot reach a package index."""
    requirements = [f"setuptools=={setuptools}",
                    *(f"{name}=={metadata.version(name)}" for name in COLCON_PACKAGES)]
    key = hashlib.sha256("\n".join([sys.version, *requirements]).encode()).hexdigest()[:16]
    venv = cache / f"setuptools-{setuptools}-{key}"
    ready = venv / "ready"
    with open(cache / f"{venv.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)            # one maker at a time; the others wait
        if ready.exists():
            return venv
        shutil.rmtree(venv, ignore_errors=True)     # what a killed run left half made
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=RUN_S)
        done = subprocess.run(
            [str(venv / "bin/python"), "-m", "pip", "install", "--quiet", "--retries", "1",
             "--timeout", "30", *requirements], capture_output=True, text=True, timeout=PIP_S)
        said = done.stdout + done.stderr
        if done.returncode != 0 and "connection broken by" in said:
            pytest.skip(f"no package index reachable to install {' '.join(requirements)}")
        assert done.returncode == 0, said[-4000:]
        ready.touch()
    return venv


@pytest.fixture(scope="module", params=[None, *STOCK_SETUPTOOLS],
                ids=["venv", *(f"setuptools-{version}" for version in STOCK_SETUPTOOLS)])
def colcon_build(request, tmp_path_factory):
    """colcon build of a copy of the working tree, with the .venv's colcon or one with a
    stock setuptools: source copy, files copied, install base, and what colcon logged."""
    colcon = COLCON
    if request.param is not None:
        cache = request.config.cache.mkdir("colcon-venvs") if hasattr(
            request.config, "cache") else tmp_path_factory.mktemp("colcon-venvs")  # no cache
        venv = venv_with_setuptools(request.param, cache)
        used = subprocess.run([str(venv / "bin/python"), "-c",
                               "import setuptools; print(setuptools.__version__)"],
                              capture_output=True, text=True, check=True, timeout=RUN_S)
        assert used.stdout.strip() == request.param
        colcon = venv / "bin/colcon"
    work = tmp_path_factory.mktemp("colcon")
    source = work / "src" / "pidoc_ros"
    copied = working_tree_copy(source)
    install = work / "install"
    done = subprocess.run(
        [str(colcon), "--log-base", str(work / "log"), "build", "--base-paths", str(source),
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
    site = prefix / SITE_PACKAGES
    assert (site / "pidoc_ros/ros/fastdds.xml").is_file()


def test_the_install_has_the_metadata_of_pyproject_and_setup_cfg(colcon_build):
    prefix = colcon_build[2] / "pidoc_ros"
    site = prefix / SITE_PACKAGES
    (installed,) = metadata.distributions(path=[str(site)])
    assert (installed.version, installed.metadata["Summary"], installed.metadata["License"]) \
        == (PROJECT["version"], PROJECT["description"], SETUP_CFG["metadata"]["license"])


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
    # its shebang names the Python colcon ran, which has the dependencies on a stock machine;
    # here only the .venv's has them
    done = subprocess.run([sys.executable, str(prefix / "lib/pidoc_ros/pidoc-node"), "--help"],
                          env=env, cwd=install.parent, capture_output=True, text=True,
                          timeout=RUN_S)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: pidoc-node")


def test_package_xml_is_format_3_and_agrees_with_pyproject():
    package = parse_package(str(ROOT))
    package.validate()
    assert package.package_format == 3
    assert package.get_build_type() == "ament_python"
    assert (package.name, package.version, package.description, package.licenses) == \
        (PROJECT["name"], PROJECT["version"], PROJECT["description"],
         [SETUP_CFG["metadata"]["license"]])


def test_package_xml_declares_every_ros_package_the_code_imports():
    ros_packages = set(os.listdir(Path(sys.prefix) / "share/ament_index/resource_index/packages"))
    sources = [path for package in PACKAGES for path in (ROOT / package).rglob("*.py")]
    imported = {name.split(".")[0] for path in sources
                for name in imports_of(path, module_name(path, ROOT))}
    declared = {dependency.name for dependency in parse_package(str(ROOT)).exec_depends}
    assert imported & ros_packages
    assert imported & ros_packages <= declared, sorted((imported & ros_packages) - declared)
