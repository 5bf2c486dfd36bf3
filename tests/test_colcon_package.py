"""The repository is a ROS 2 package too: colcon builds it (ament_python) into the layout that
`ros2 run pidoc_ros pidoc-node` reads, and package.xml says what rosdep needs.

The build runs on a copy of the working tree in a temporary folder, so that nothing is
written into the repository (setuptools leaves `*.egg-info` beside the sources), once with
the .venv's colcon and setuptools and once with each setuptools of Jazzy's platforms, which a
stock machine's colcon runs setup.py with: colcon as in the .venv, in a venv of its own that
pip makes once and pytest's cache keeps. About ten seconds a build on 2 cores.

One more build follows docs/colcon.md's steps as far as this machine goes: a venv made with
`--system-site-packages`, colcon run by its Python, the ROS packages from a stand-in for
/opt/ros/jazzy (the .venv's ROS wheels, linked into a prefix of their own with a setup.sh);
its installed node then runs as `ros2 run` runs it, by its shebang. The venv, with torch in
it, is made once too (25 to 35 seconds) and kept in pytest's cache. ros2cli, and with it
`ros2 run` itself, has no wheels on PyPI.
"""
import configparser
import fcntl
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version
from sources import PACKAGES, imports_of, module_name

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
# docs/colcon.md's pip lines, in the venv that the page makes (the test checks that it has them)
DOCS_PIP_LINES = ("pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu",
                  "pip install 'setuptools<80' threadpoolctl rosbags")
ROSDEP_PYPI_NAMES = {"python3-yaml": "pyyaml"}   # the other python3-* keys: the name after it
# the wheels' stand-in for sourcing a setup.sh: its .pth re-executes Python with LD_LIBRARY_PATH
# set; a Jazzy install has no such package, and the stand-in for one here has a setup.sh
ROS_WHEELS_BOOTSTRAPPER = "ros-wheels-bootstrapper"
# a stock machine's login environment: nothing of this test run's Python or ROS
STOCK_PATH = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
# the Python the .venv is made from, whose site-packages a venv of it with
# --system-site-packages sees: the stand-in for a stock machine's /usr/bin/python3
SYSTEM_PYTHON = Path(sys.base_prefix) / "bin" / Path(SITE_PACKAGES).parent.name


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


def sourced_environment(*setup_scripts: Path, env: dict[str, str] | None = None
                        ) -> dict[str, str]:
    """The environment after `. setup_script` of each, as a user's shell has it."""
    sourced = "".join(f". {shlex.quote(str(script))} && " for script in setup_scripts)
    done = subprocess.run(["sh", "-c", f"{sourced}env -0"], env=env,
                          capture_output=True, text=True, check=True, timeout=RUN_S)
    return dict(entry.split("=", 1) for entry in done.stdout.split("\0") if "=" in entry)


def pinned(name: str) -> str:
    """The requirement of the .venv's version of `name` (its public part: a CUDA build of torch
    pins as the CPU one)."""
    return f"{name}=={Version(metadata.version(name)).public}"


def pip_install(python: Path, arguments: list[str]) -> None:
    """`python -m pip install arguments`; the test skips where pip cannot reach a package
    index."""
    done = subprocess.run(
        [str(python), "-m", "pip", "install", "--quiet", "--retries", "1", "--timeout", "30",
         *arguments], capture_output=True, text=True, timeout=PIP_S)
    said = done.stdout + done.stderr
    if done.returncode != 0 and "connection broken by" in said:
        pytest.skip(f"no package index reachable to install {' '.join(arguments)}")
    assert done.returncode == 0, said[-4000:]


def cached_venv(cache: Path, name: str, installs: list[list[str]],
                venv_options: tuple[str, ...] = ()) -> Path:
    """A venv that `python -m venv venv_options` makes and each of `installs` (pip's arguments)
    fills, one after the other; made once and kept in `cache`, under a name that changes with
    what it holds."""
    recipe = "\n".join([sys.version, *venv_options, *map(" ".join, installs)])
    venv = cache / f"{name}-{hashlib.sha256(recipe.encode()).hexdigest()[:16]}"
    ready = venv / "ready"
    with open(cache / f"{venv.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)            # one maker at a time; the others wait
        if ready.exists():
            return venv
        shutil.rmtree(venv, ignore_errors=True)     # what a killed run left half made
        subprocess.run([sys.executable, "-m", "venv", *venv_options, str(venv)], check=True,
                       timeout=RUN_S)
        for arguments in installs:
            pip_install(venv / "bin/python", arguments)
        ready.touch()
    return venv


def venv_with_setuptools(setuptools: str, cache: Path) -> Path:
    """A venv of the .venv's colcon and this setuptools."""
    return cached_venv(cache, f"setuptools-{setuptools}",
                       [[f"setuptools=={setuptools}", *map(pinned, COLCON_PACKAGES)]])


def venv_cache(request, tmp_path_factory) -> Path:
    """pytest's cache, where the venvs are kept between runs (a temporary folder without it)."""
    if hasattr(request.config, "cache"):
        return request.config.cache.mkdir("colcon-venvs")
    return tmp_path_factory.mktemp("colcon-venvs")


def rosdep_python_packages() -> list[str]:
    """The PyPI names of what rosdep installs for package.xml's python3-* keys."""
    keys = [dependency.name for dependency in parse_package(str(ROOT)).exec_depends
            if dependency.name.startswith("python3-")]
    return [ROSDEP_PYPI_NAMES.get(key, key.removeprefix("python3-")) for key in keys]


def as_run_here(pip_line: str) -> list[str]:
    """pip's arguments for a pip line of the docs, as this machine runs it: what names no
    version at the .venv's, and PyTorch's index, which may not answer here, left to pip's
    configuration, or to PIDOC_TORCH_INDEX_URL as scripts/setup-venv takes it."""
    words = iter(shlex.split(pip_line)[2:])
    arguments = []
    for word in words:
        if word == "--index-url":
            next(words)
            if os.environ.get("PIDOC_TORCH_INDEX_URL"):
                arguments += ["--index-url", os.environ["PIDOC_TORCH_INDEX_URL"]]
        elif word.startswith("-"):
            arguments.append(word)
        else:
            requirement = Requirement(word)
            arguments.append(word if requirement.specifier else pinned(requirement.name))
    return arguments


def venv_as_the_docs_make_it(cache: Path) -> Path:
    """`python3 -m venv --system-site-packages`, as docs/colcon.md says, with the base Python's
    site-packages for the system's. First what a stock machine has from apt, here in the venv:
    its colcon (colcon as in the .venv, with Ubuntu 24.04's setuptools) and what rosdep
    installs, at the .venv's versions; then the docs' pip lines (torch needs setuptools 77 or
    newer, so pip replaces 68.1.2 in the venv, as it puts a newer one before apt's)."""
    from_apt = [f"setuptools=={STOCK_SETUPTOOLS[0]}", *map(pinned, COLCON_PACKAGES),
                *map(pinned, rosdep_python_packages())]
    venv = cached_venv(cache, "ros2-run", [from_apt, *map(as_run_here, DOCS_PIP_LINES)],
                       ("--system-site-packages",))
    (venv / "COLCON_IGNORE").touch()
    return venv


def ros_distributions() -> set[str]:
    """The .venv's ROS distributions: what pyproject's ros-jazzy-* requirements pull in."""
    todo = [Requirement(line) for line in PROJECT["dependencies"]
            if line.startswith("ros-jazzy-")]
    found = set()
    while todo:
        requirement = todo.pop()
        name = canonicalize_name(requirement.name)
        if name in found or name == ROS_WHEELS_BOOTSTRAPPER:
            continue
        found.add(name)
        for needed in map(Requirement, metadata.requires(name) or []):
            if needed.name.startswith("ros-") and (needed.marker is None or any(
                    needed.marker.evaluate({"extra": extra})
                    for extra in requirement.extras or {""})):
                todo.append(needed)
    return found


def jazzy_stand_in(prefix: Path) -> Path:
    """A stand-in for /opt/ros/jazzy, with only ROS in it: each file of the .venv's ROS
    distributions linked at its place under `prefix` (the wheels install to lib/, share/ and
    site-packages as Jazzy's packages do), and a setup.sh that sets what Jazzy's sets for them.
    The libraries of the wheels' own ros_*.libs go on LD_LIBRARY_PATH too, as their
    bootstrapper puts them. Returns the setup.sh."""
    for name in sorted(ros_distributions()):
        for file in metadata.distribution(name).files:
            path = Path(os.path.normpath(file.locate()))
            place = prefix / path.relative_to(sys.prefix)
            if "__pycache__" in place.parts:
                continue
            place.parent.mkdir(parents=True, exist_ok=True)
            if not place.is_symlink():
                place.symlink_to(path)
    site = prefix / SITE_PACKAGES
    libraries = ":".join(map(str, [prefix / "lib", *sorted(site.glob("ros_*.libs"))]))
    (prefix / "local_setup.sh").write_text(
        f'export AMENT_PREFIX_PATH="{prefix}${{AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}}"\n'
        f'export PYTHONPATH="{site}${{PYTHONPATH:+:$PYTHONPATH}}"\n'
        f'export LD_LIBRARY_PATH="{libraries}${{LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}}"\n'
        f'export PATH="{prefix / "bin"}:$PATH"\n')
    (prefix / "setup.sh").write_text(f'. "{prefix / "local_setup.sh"}"\n')
    return prefix / "setup.sh"


def stock_environment() -> dict[str, str]:
    """A user's shell on a stock machine, before it sources anything: no venv active, nothing
    of this test run's Python (the .venv's PATH, the LD_LIBRARY_PATH its ROS wheels set); the
    run's ROS domain, on the loopback."""
    kept = {name: os.environ[name] for name in ("HOME", "LANG", "TMPDIR", "CC")
            if name in os.environ}
    return {**kept, "PATH": STOCK_PATH, "ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"],
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def assert_prints_the_node_usage(node: list[str], env: dict[str, str], cwd: Path) -> None:
    """`node --help` (node: the command that starts pidoc-node) exits 0 with its usage."""
    done = subprocess.run([*node, "--help"], env=env, cwd=cwd, capture_output=True, text=True,
                          timeout=RUN_S)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: pidoc-node")


def build_a_copy(colcon: list[str], work: Path, env: dict[str, str] | None = None):
    """`colcon build` (colcon: the command that starts it) of a copy of the working tree in
    work/src: source copy, files copied, install base, and what colcon logged."""
    source = work / "src" / "pidoc_ros"
    copied = working_tree_copy(source)
    install = work / "install"
    done = subprocess.run(
        [*colcon, "--log-base", str(work / "log"), "build", "--base-paths", str(source),
         "--build-base", str(work / "build"), "--install-base", str(install),
         "--packages-select", "pidoc_ros"],
        cwd=work, env=env, capture_output=True, text=True, timeout=RUN_S)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    return source, copied, install, done.stderr


@pytest.fixture(scope="module", params=[None, *STOCK_SETUPTOOLS],
                ids=["venv", *(f"setuptools-{version}" for version in STOCK_SETUPTOOLS)])
def colcon_build(request, tmp_path_factory):
    """colcon build of a copy of the working tree, with the .venv's colcon or one with a
    stock setuptools: source copy, files copied, install base, and what colcon logged."""
    colcon = COLCON
    if request.param is not None:
        venv = venv_with_setuptools(request.param, venv_cache(request, tmp_path_factory))
        used = subprocess.run([str(venv / "bin/python"), "-c",
                               "import setuptools; print(setuptools.__version__)"],
                              capture_output=True, text=True, check=True, timeout=RUN_S)
        assert used.stdout.strip() == request.param
        colcon = venv / "bin/colcon"
    return build_a_copy([str(colcon)], tmp_path_factory.mktemp("colcon"))


@pytest.fixture(scope="module")
def built_as_the_docs_say(request, tmp_path_factory):
    """docs/colcon.md's steps: in a shell that has sourced Jazzy's setup.sh, the venv activated
    and `python -m colcon build`; the venv, the Jazzy stand-in's prefix, the install base,
    and the environment of a shell that sources both setup.sh files, without the venv."""
    venv = venv_as_the_docs_make_it(venv_cache(request, tmp_path_factory))
    work = tmp_path_factory.mktemp("ros2-run")
    jazzy = work / "jazzy"
    setup = jazzy_stand_in(jazzy)
    env = stock_environment()
    colcon = ["sh", "-c", '. "$1" && . "$2" && shift 2 && exec python -m colcon "$@"', "sh",
              str(setup), str(venv / "bin/activate")]
    install = build_a_copy(colcon, work / "ws", env)[2]
    return venv, jazzy, install, sourced_environment(setup, install / "setup.sh", env=env)


@pytest.mark.graph
def test_colcon_writes_nothing_into_the_sources(colcon_build):
    source, copied, *_ = colcon_build
    assert files_under(source) == copied


@pytest.mark.graph
def test_the_package_installs_its_marker_and_manifest_itself(colcon_build):
    """colcon-ros adds both when a package does not, with a warning that it will stop."""
    assert "doesn't explicitly install" not in colcon_build[3], colcon_build[3]


@pytest.mark.graph
def test_the_install_has_the_marker_the_manifest_the_benchmark_and_the_dds_profile(colcon_build):
    prefix = colcon_build[2] / "pidoc_ros"
    assert (prefix / "share/ament_index/resource_index/packages/pidoc_ros").is_file()
    assert (prefix / "share/pidoc_ros/package.xml").read_text() == \
        (ROOT / "package.xml").read_text()
    assert (prefix / "share/pidoc_ros/config/benchmark.yaml").is_file()
    site = prefix / SITE_PACKAGES
    assert (site / "pidoc_ros/ros/fastdds.xml").is_file()


@pytest.mark.graph
def test_the_install_has_the_metadata_of_pyproject_and_setup_cfg(colcon_build):
    prefix = colcon_build[2] / "pidoc_ros"
    site = prefix / SITE_PACKAGES
    (installed,) = metadata.distributions(path=[str(site)])
    assert (installed.version, installed.metadata["Summary"], installed.metadata["License"]) \
        == (PROJECT["version"], PROJECT["description"], SETUP_CFG["metadata"]["license"])


@pytest.mark.graph
def test_every_console_script_is_an_executable_where_ros2_run_looks(colcon_build):
    executables = colcon_build[2] / "pidoc_ros" / "lib" / "pidoc_ros"
    found = {path.name for path in executables.iterdir() if os.access(path, os.X_OK)}
    assert found == set(PROJECT["scripts"])


@pytest.mark.graph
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
    # with the Python named, as `ros2 run --prefix` does: its shebang names the Python colcon
    # ran, which has no torch in the stock setuptools' venvs (the docs' way to a shebang whose
    # Python has it: the tests below)
    assert_prints_the_node_usage([sys.executable, str(prefix / "lib/pidoc_ros/pidoc-node")],
                                 env, install.parent)


@pytest.mark.graph
def test_the_scripts_that_colcon_installs_from_the_docs_venv_name_its_python(
        built_as_the_docs_say):
    """The Python that ran colcon, whose venv has torch: not the one of `colcon` on PATH."""
    venv, _, install, _ = built_as_the_docs_say
    scripts = sorted((install / "pidoc_ros/lib/pidoc_ros").iterdir())
    assert {path.name for path in scripts} == set(PROJECT["scripts"])
    assert {path.read_text().splitlines()[0] for path in scripts} == {f"#!{venv}/bin/python"}


@pytest.mark.graph
def test_the_node_runs_as_ros2_run_runs_it_after_the_docs_steps(built_as_the_docs_say):
    """`ros2 run pidoc_ros pidoc-node` executes lib/pidoc_ros/pidoc-node of the package's
    prefix in the ament index (ros2cli runs on the system's Python), as it is: its shebang
    picks the Python. In a shell that has sourced Jazzy's setup.sh and the install's, no venv
    active."""
    _, _, install, env = built_as_the_docs_say
    found = subprocess.run(
        [str(SYSTEM_PYTHON), "-c", "from ament_index_python.packages import get_package_prefix;"
         "print(get_package_prefix('pidoc_ros'))"], env=env, capture_output=True, text=True,
        timeout=RUN_S)
    assert found.returncode == 0, found.stderr
    assert Path(found.stdout.strip()) == install / "pidoc_ros"
    assert_prints_the_node_usage([str(install / "pidoc_ros/lib/pidoc_ros/pidoc-node")], env,
                                 install.parent)


@pytest.mark.graph
def test_the_docs_node_takes_pidoc_ros_from_the_install_torch_from_the_venv_ros_from_jazzy(
        built_as_the_docs_say):
    """Its Python (the shebang's) in the same shell: the package from the install, not the
    editable checkout; torch from the venv, not the .venv; rclpy and the messages from the
    Jazzy stand-in."""
    venv, jazzy, install, env = built_as_the_docs_say
    python = (install / "pidoc_ros/lib/pidoc_ros/pidoc-node").read_text().splitlines()[0][2:]
    where = subprocess.run(
        [python, "-c", "import pidoc_ros.nodes.trainer.node, torch, rclpy, diagnostic_msgs;"
         "print(pidoc_ros.nodes.trainer.node.__file__, torch.__file__, rclpy.__file__,"
         "diagnostic_msgs.__file__)"],
        env=env, cwd=install.parent, capture_output=True, text=True, timeout=RUN_S)
    assert where.returncode == 0, where.stderr
    node, torch, rclpy, messages = map(Path, where.stdout.split())
    assert node.is_relative_to(install / "pidoc_ros")
    assert torch.is_relative_to(venv)
    assert rclpy.is_relative_to(jazzy) and messages.is_relative_to(jazzy)


def test_rosdep_and_the_docs_pip_lines_install_every_dependency_but_ros():
    """What the venv of the tests above gets from rosdep's stand-in and the docs' pip lines is
    what pyproject.toml asks for, and the docs have those lines."""
    docs = (ROOT / "docs/colcon.md").read_text()
    assert [line for line in DOCS_PIP_LINES if line not in docs] == []
    by_pip = {canonicalize_name(Requirement(word).name) for line in DOCS_PIP_LINES
              for word in shlex.split(line)[2:] if not word.startswith("-") and ":" not in word}
    needed = {canonicalize_name(Requirement(line).name) for line in PROJECT["dependencies"]
              if not line.startswith("ros-jazzy-")}
    assert (by_pip - {"setuptools"}) | set(rosdep_python_packages()) == needed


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
