"""DDS-Security asked for through ROS 2's variables: decided by rcl's rules before rcl is asked
(`pidoc_ros.core.security`), a refusal in one line with exit code 2 before anything starts,
and a Permissive run that goes on unsecured saying so in one line.

The PyPI wheels' Fast DDS has no DDS-Security, so on them every way of asking for it ends in
one of those two; the rules for a middleware that has it are tested on the pure function."""
import os
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pidoc_ros.core.security import (
    ENCLAVE_FILES,
    FASTRTPS_LIBRARY,
    NO_SECURITY,
    Insecure,
    middleware_has_security,
    security_refusal,
    why_insecure,
)
from pidoc_ros.ros.runner import ros_enclave

BIN = Path(sys.executable).parent
ENFORCE = {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": "Enforce"}
REFUSED_WITHIN_S = 10.0
NO_KEYSTORE = "ROS_SECURITY_KEYSTORE is not set"
NO_SUPPORT = "this Fast DDS has no DDS-Security"


def enclave(keystore: Path, name: str = "", files=ENCLAVE_FILES) -> Path:
    directory = keystore / "enclaves" / name
    directory.mkdir(parents=True)
    for file in files:
        (directory / file).write_text("")
    return directory


# rcl_security_enabled: strcmp(ROS_SECURITY_ENABLE, "true") == 0, nothing else
@pytest.mark.parametrize("enable", [None, "", "false", "True", "TRUE", "1", "yes", " true",
                                    "true "])
def test_only_the_exact_word_true_asks_for_security(enable):
    environ = {"ROS_SECURITY_STRATEGY": "Enforce"}
    if enable is not None:
        environ["ROS_SECURITY_ENABLE"] = enable
    assert why_insecure(environ, "/", dds_security=False) is None


# rcl_get_enforcement_policy: strcmp(ROS_SECURITY_STRATEGY, "Enforce") == 0, else Permissive
@pytest.mark.parametrize("strategy, refused", [
    ("Enforce", True), ("enforce", False), ("ENFORCE", False), ("Permissive", False),
    ("", False), (None, False), ("Strict", False)])
@pytest.mark.parametrize("keystore", [None, ""])       # rcl takes an empty one as none
def test_without_a_keystore_only_enforce_refuses(strategy, refused, keystore):
    environ = {"ROS_SECURITY_ENABLE": "true"}
    for name, value in (("ROS_SECURITY_STRATEGY", strategy),
                        ("ROS_SECURITY_KEYSTORE", keystore)):
        if value is not None:
            environ[name] = value
    assert why_insecure(environ, "/", dds_security=True) == Insecure(NO_KEYSTORE, refused)


# exact_match_lookup: KEYSTORE/enclaves for "/", else KEYSTORE/enclaves/ + the name without
# its first character; ROS_SECURITY_ENCLAVE_OVERRIDE, when not empty, instead of --enclave
@pytest.mark.parametrize("name, override, directory", [
    ("/", None, ""), ("/vdp", None, "vdp"), ("/a/b", None, "a/b"),
    ("/vdp", "/other", "other"), ("/vdp", "", "vdp"), ("/", "/", ""),
    ("/", "other", "ther")])                  # rcl drops the first character, "/" or not
def test_the_enclave_directory_is_where_rcl_looks(tmp_path, name, override, directory):
    environ = {**ENFORCE, "ROS_SECURITY_KEYSTORE": str(tmp_path)}
    if override is not None:
        environ["ROS_SECURITY_ENCLAVE_OVERRIDE"] = override
    missing = why_insecure(environ, name, dds_security=True)
    shown = f"{tmp_path}/enclaves" + (f"/{directory}" if directory else "")
    assert missing.refused and f"({shown} is not a directory)" in missing.why
    enclave(tmp_path, directory)
    assert why_insecure(environ, name, dds_security=True) is None


@pytest.mark.parametrize("strategy, refused", [("Enforce", True), ("Permissive", False)])
def test_a_keystore_without_the_enclave(tmp_path, strategy, refused):
    enclave(tmp_path, "other")
    environ = {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": strategy,
               "ROS_SECURITY_KEYSTORE": str(tmp_path)}
    assert why_insecure(environ, "/vdp", dds_security=True) == Insecure(
        f"the keystore {tmp_path} has no enclave /vdp ({tmp_path}/enclaves/vdp is not a "
        "directory)", refused)
    (tmp_path / "enclaves" / "vdp").write_text("")                 # a file is no enclave
    assert why_insecure(environ, "/vdp", dds_security=True).refused is refused


@pytest.mark.parametrize("strategy", ["Enforce", "Permissive"])
def test_a_fast_dds_without_security_refuses_an_enclave_whatever_the_strategy(tmp_path,
                                                                             strategy):
    """rmw_fastrtps built without HAVE_SECURITY fails the participant once rcl has found an
    enclave, Permissive or not."""
    enclave(tmp_path)
    environ = {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": strategy,
               "ROS_SECURITY_KEYSTORE": str(tmp_path)}
    insecure = why_insecure(environ, "/", dds_security=False)
    assert insecure.refused and insecure.why.startswith(NO_SUPPORT)


def test_without_security_support_each_cause_says_so_too(tmp_path):
    environ = {**ENFORCE, "ROS_SECURITY_KEYSTORE": str(tmp_path)}
    assert why_insecure(ENFORCE, "/", dds_security=False).why == \
        f"{NO_KEYSTORE}, and {NO_SUPPORT} anyway"
    assert why_insecure(environ, "/", dds_security=False).why.endswith(f"{NO_SUPPORT} anyway")


# rmw_dds_common::get_security_files with rmw_fastrtps's file:// prefix: six regular files
@pytest.mark.parametrize("absent", ENCLAVE_FILES)
@pytest.mark.parametrize("strategy, refused", [("Enforce", True), ("Permissive", False)])
def test_an_enclave_lacking_a_file_that_rmw_needs(tmp_path, absent, strategy, refused):
    directory = enclave(tmp_path, files=[f for f in ENCLAVE_FILES if f != absent])
    environ = {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": strategy,
               "ROS_SECURITY_KEYSTORE": str(tmp_path)}
    assert why_insecure(environ, "/", dds_security=True) == Insecure(
        f"the enclave {directory} lacks {absent}", refused)
    (directory / absent).mkdir()                                   # a directory is no file
    assert why_insecure(environ, "/", dds_security=True) is not None
    (directory / absent).rmdir()
    (directory / absent).write_text("")
    assert why_insecure(environ, "/", dds_security=True) is None   # crl.pem is optional


def test_the_enclave_comes_from_the_ros_arguments():
    assert ros_enclave([]) == "/"
    assert ros_enclave(["--ros-args", "--enclave", "/a"]) == "/a"
    assert ros_enclave(["--ros-args", "-p", "mu:=1.0", "-e", "/b"]) == "/b"
    assert ros_enclave(["--enclave", "/a", "--ros-args", "--", "-e", "/b"]) == "/"


def test_the_wheels_fast_dds_has_no_security():
    """What docs/several_machines.md says of the PyPI wheels: rmw_fastrtps holds its refusal
    of a build without DDS-Security, and Fast DDS itself no builtin PKI-DH authentication."""
    assert not middleware_has_security(os.environ)
    libraries = [Path(d) for d in os.environ["LD_LIBRARY_PATH"].split(os.pathsep) if d]
    fastdds = next(path for d in libraries for path in sorted(d.glob("libfastrtps.so.*.*.*")))
    content = fastdds.read_bytes()
    assert b"PKI-DH" not in content and b"dds.sec.auth" not in content


def test_the_middleware_s_support_is_read_from_the_library_rcl_loads(tmp_path):
    without, built_with = tmp_path / "without", tmp_path / "with"
    for directory, content in ((without, b"..." + NO_SECURITY + b"..."), (built_with, b"...")):
        directory.mkdir()
        (directory / FASTRTPS_LIBRARY).write_bytes(content)
    path = os.pathsep.join
    assert not middleware_has_security({"LD_LIBRARY_PATH": path(["", str(without)])})
    assert middleware_has_security({"LD_LIBRARY_PATH": path([str(built_with), str(without)])})
    assert middleware_has_security({"LD_LIBRARY_PATH": str(tmp_path)})          # none found
    assert not middleware_has_security({"LD_LIBRARY_PATH": str(without),
                                        "RMW_IMPLEMENTATION": "rmw_fastrtps_dynamic_cpp"})
    assert middleware_has_security({"LD_LIBRARY_PATH": str(without),
                                    "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})


def test_a_permissive_process_warns_once_and_goes_on_without_asking(monkeypatch, capsys):
    monkeypatch.setenv("ROS_SECURITY_ENABLE", "true")
    monkeypatch.delenv("ROS_SECURITY_STRATEGY", raising=False)
    monkeypatch.delenv("ROS_SECURITY_KEYSTORE", raising=False)
    assert security_refusal("vdp_sim") is None
    assert security_refusal("vdp_sim") is None
    assert "ROS_SECURITY_ENABLE" not in os.environ
    assert capsys.readouterr().err.splitlines() == [
        "vdp_sim: warning: running unsecured although ROS_SECURITY_ENABLE=true, as "
        f"ROS_SECURITY_STRATEGY is not Enforce: {NO_KEYSTORE}, and {NO_SUPPORT} anyway "
        "(docs/several_machines.md)"]


def run(command: list[str], env: dict, **kwargs) -> tuple[subprocess.CompletedProcess, float]:
    started = time.monotonic()
    done = subprocess.run(command, env={**os.environ, **env}, capture_output=True, text=True,
                          timeout=60, start_new_session=True, **kwargs)
    return done, time.monotonic() - started


def one_line_refusal(done, elapsed: float) -> str:
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert elapsed < REFUSED_WITHIN_S, elapsed
    return lines[0]


@pytest.mark.graph
@pytest.mark.parametrize("command, node", [
    ([str(BIN / "pidoc-sim")], "vdp_sim"),
    ([sys.executable, "-m", "pidoc_ros.nodes.trainer.node"], "pidoc")],
    ids=["pidoc-sim", "python-m-pidoc_node"])
def test_enforce_without_a_keystore_refuses_a_node_in_one_line(command, node):
    done, elapsed = run(command, ENFORCE)
    line = one_line_refusal(done, elapsed)
    assert line.startswith(f"{node}: cannot start secured, as ROS_SECURITY_ENABLE=true asks: "
                           f"{NO_KEYSTORE}")
    assert NO_SUPPORT in line


@pytest.mark.graph
def test_enforce_with_a_keystore_that_lacks_the_enclave(tmp_path):
    enclave(tmp_path, "other")
    done, elapsed = run([str(BIN / "pidoc-sim"), "--ros-args", "--enclave", "/vdp"],
                        {**ENFORCE, "ROS_SECURITY_KEYSTORE": str(tmp_path)})
    assert f"the keystore {tmp_path} has no enclave /vdp ({tmp_path}/enclaves/vdp is not a " \
           "directory)" in one_line_refusal(done, elapsed)


@pytest.mark.graph
@pytest.mark.parametrize("strategy", ["Enforce", "Permissive"])
def test_a_whole_enclave_is_refused_for_want_of_security_in_fast_dds(tmp_path, strategy):
    enclave(tmp_path, "vdp")
    done, elapsed = run([str(BIN / "pidoc-sim")],
                        {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": strategy,
                         "ROS_SECURITY_KEYSTORE": str(tmp_path),
                         "ROS_SECURITY_ENCLAVE_OVERRIDE": "/vdp"})
    assert f"asks: {NO_SUPPORT} (built without it" in one_line_refusal(done, elapsed)


@pytest.mark.graph
@pytest.mark.parametrize("keystore", [None, "keystore"], ids=["no-keystore", "no-enclave"])
def test_permissive_warns_in_one_line_and_the_node_runs(tmp_path, keystore):
    """Without ROS_SECURITY_STRATEGY (Permissive); a keystore without the enclave would also
    leave rcutils printing nine lines of an error state, which the node spares."""
    env = {"ROS_SECURITY_ENABLE": "true", "ROS_SECURITY_STRATEGY": ""}
    if keystore is not None:
        (tmp_path / keystore).mkdir()              # no enclaves/, the enclave of "/"
        env["ROS_SECURITY_KEYSTORE"] = str(tmp_path / keystore)
    node = subprocess.Popen([str(BIN / "pidoc-sim"), "--ros-args", "-p", "duration:=0.5"],
                            env={**os.environ, **env}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    lines = []
    try:
        deadline = time.monotonic() + 60
        while not any("stepping stopped" in line for line in lines):
            assert time.monotonic() < deadline and node.poll() is None, lines
            if select.select([node.stderr], [], [], 1.0)[0]:
                lines.append(node.stderr.readline())
        node.send_signal(signal.SIGINT)
        lines += node.communicate(timeout=30)[1].splitlines()
    finally:
        node.kill()
    assert node.returncode == 0, lines
    warnings = [line for line in lines if "warning" in line]
    assert len(warnings) == 1 and warnings[0].startswith(
        "vdp_sim: warning: running unsecured although ROS_SECURITY_ENABLE=true"), lines
    assert not any("error" in line.lower() for line in lines), lines


@pytest.mark.graph
@pytest.mark.parametrize("command", [
    ["pidoc-demo"], ["pidoc-demo", "--closed-loop"], ["pidoc-demo", "--adaptive"],
    ["pidoc-hosts"], ["pidoc-compare"], ["pidoc-echo", "/vdp/charge"], ["pidoc-record"]],
    ids=["demo", "closed-loop", "adaptive", "hosts", "compare", "echo", "record"])
def test_every_command_that_starts_a_graph_refuses_before_it_starts(tmp_path, command):
    if command[0] == "pidoc-hosts" and shutil.which("ip") is None:
        pytest.skip("no `ip` (iproute2): pidoc-hosts says so first, with exit code 3")
    out = tmp_path / "out"
    where = [str(out)] if command[0] == "pidoc-record" else \
        ["--output-dir", str(out)] if command[0] != "pidoc-echo" else []
    done, elapsed = run([str(BIN / command[0]), *command[1:], *where], ENFORCE, cwd=tmp_path)
    line = one_line_refusal(done, elapsed)
    assert line.startswith(f"{command[0]}: cannot start secured") or \
        line.startswith("pidoc_record: cannot start secured"), line
    assert done.stdout == "" and not out.exists() and list(tmp_path.iterdir()) == []
