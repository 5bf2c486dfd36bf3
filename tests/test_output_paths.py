"""Output paths are tried before the work: an unwritable one is refused in one line with exit
code 2, and nothing is written. Not-writable is made with what root cannot write either (a
path under a regular file, /proc): root passes chmod."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pidoc_ros.core.files import why_unwritable

PROGS = {"pidoc_ros.cli.train": "pidoc-train", "pidoc_ros.cli.reproduce": "pidoc-reproduce",
         "pidoc_ros.cli.compare": "pidoc-compare"}


@pytest.fixture
def tmp(tmp_path):
    """tmp_path with a regular file, file.txt, and an empty directory, a_dir, in it."""
    (tmp_path / "file.txt").write_text("")
    (tmp_path / "a_dir").mkdir()
    return tmp_path


def tree(root) -> list[str]:
    return sorted(str(path.relative_to(root)) for path in root.rglob("*"))


def test_a_writable_file_is_accepted_and_the_probe_is_gone(tmp):
    assert why_unwritable(tmp / "r.json", "file") is None
    assert why_unwritable(str(tmp / "a_dir" / "r.npz"), "file") is None
    assert tree(tmp) == ["a_dir", "file.txt"]


def test_a_missing_directory_is_created_and_accepted(tmp):
    assert why_unwritable(tmp / "new" / "out", "directory") is None
    assert why_unwritable(tmp / "a_dir", "directory") is None
    assert tree(tmp) == ["a_dir", "file.txt", "new", "new/out"]


@pytest.mark.parametrize("path, kind, reason", [
    ("{tmp}/missing/r.json", "file", "directory {tmp}/missing does not exist"),
    ("{tmp}/file.txt/r.json", "file", "cannot write in {tmp}/file.txt: Not a directory"),
    ("{tmp}/a_dir", "file", "it is a directory"),
    ("/proc/r.json", "file", "cannot write in /proc: "),
    ("{tmp}/file.txt", "directory", "it is not a directory"),
    ("{tmp}/file.txt/out", "directory", "cannot create it: Not a directory"),
    ("/proc/out", "directory", "cannot create it: "),
    ("/proc", "directory", "cannot write in it: "),
])
def test_an_unwritable_path_gets_the_reason(tmp, path, kind, reason):
    assert why_unwritable(path.format(tmp=tmp), kind).startswith(reason.format(tmp=tmp))
    assert tree(tmp) == ["a_dir", "file.txt"]


@pytest.mark.graph
@pytest.mark.parametrize("module, flag, path, reason", [
    ("pidoc_ros.cli.train", "--json", "{tmp}/missing/r.json", "directory {tmp}/missing does"),
    ("pidoc_ros.cli.train", "--json", "{tmp}/file.txt/r.json", "cannot write in {tmp}/file"),
    ("pidoc_ros.cli.train", "--save", "{tmp}/a_dir", "it is a directory"),
    ("pidoc_ros.cli.train", "--plot", "/proc/r.png", "cannot write in /proc: "),
    ("pidoc_ros.cli.reproduce", "--out", "{tmp}/file.txt/out", "cannot create it: "),
    ("pidoc_ros.cli.reproduce", "--out", "{tmp}/file.txt", "it is not a directory"),
    ("pidoc_ros.cli.reproduce", "--out", "/proc", "cannot write in it: "),
    ("pidoc_ros.cli.compare", "--output-dir", "{tmp}/file.txt/out", "cannot create it: "),
    ("pidoc_ros.cli.compare", "--output-dir", "/proc/out", "cannot create it: "),
])
def test_a_command_refuses_an_unwritable_output_before_its_work(tmp, module, flag, path,
                                                                 reason):
    path = path.format(tmp=tmp)
    # run in tmp, so that anything a command started to write, its defaults too, lands there
    done = subprocess.run([sys.executable, "-m", module, "--max-iter", "1", flag, path],
                          capture_output=True, text=True, timeout=120, cwd=tmp)
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"{PROGS[module]}: error: {flag} {path}: "
                               + reason.format(tmp=tmp))
    assert done.stdout == ""                                     # no progress, no summary
    assert tree(tmp) == ["a_dir", "file.txt"]


DEMO_KINDS = [([], "demo"), (["--closed-loop"], "closed_loop"), (["--adaptive"], "adaptive")]
# each command that writes an output directory: how it is run, its flag, its kind, the file
# its results leave
WRITERS = {
    "demo": (["pidoc_ros.cli.demo"], "--output-dir", "summary.json"),
    "closed_loop": (["pidoc_ros.cli.demo", "--closed-loop"], "--output-dir", "summary.json"),
    "adaptive": (["pidoc_ros.cli.demo", "--adaptive"], "--output-dir", "summary.json"),
    "hosts": (["pidoc_ros.cli.hosts"], "--output-dir", "summary.json"),
    "compare": (["pidoc_ros.cli.compare"], "--output-dir", "comparison.json"),
    "identify": (["pidoc_ros.cli.identify"], "--output-dir", "results.json"),
    "reproduce": (["pidoc_ros.cli.reproduce"], "--out", "REPORT.md"),
}
PROG = {"pidoc_ros.cli.demo": "pidoc-demo", "pidoc_ros.cli.hosts": "pidoc-hosts",
        "pidoc_ros.cli.compare": "pidoc-compare", "pidoc_ros.cli.identify": "pidoc-identify",
        "pidoc_ros.cli.reproduce": "pidoc-reproduce"}


def refusal(command: list[str], cwd: Path, env: dict | None = None) -> str:
    """The one line a command refuses with (exit code 2, nothing on stdout): it is refused
    before anything starts."""
    done = subprocess.run([sys.executable, "-m", *command], capture_output=True, text=True,
                          timeout=60, cwd=cwd, env=env)
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stdout == ""
    (line,) = done.stderr.splitlines()
    return line


def leave_results(directory: Path, kind: str) -> None:
    """What a finished run of `kind` leaves that tells its kind."""
    directory.mkdir(exist_ok=True)
    name = WRITERS[kind][2]
    (directory / name).write_text(json.dumps({"run": kind}) if name == "summary.json" else "{}")


@pytest.mark.graph
@pytest.mark.parametrize("kind", list(WRITERS))
@pytest.mark.parametrize("path, reason", [
    ("{tmp}/file.txt/out", "cannot create it: Not a directory"),
    ("{tmp}/file.txt", "it is not a directory"),
    ("/proc/nope", "cannot create it: No such file or directory"),
])
def test_every_command_refuses_an_impossible_output_directory(tmp, kind, path, reason):
    command, flag, _ = WRITERS[kind]
    path = path.format(tmp=tmp)
    assert refusal([*command, flag, path], tmp) == \
        f"{PROG[command[0]]}: error: {flag} {path}: {reason} (see --help)"
    assert tree(tmp) == ["a_dir", "file.txt"]


@pytest.mark.graph
@pytest.mark.parametrize("kind", list(WRITERS))
def test_every_command_refuses_a_directory_that_holds_another_kind_of_run(tmp, kind):
    command, flag, _ = WRITERS[kind]
    other = "compare" if kind != "compare" else "demo"
    leave_results(tmp / "a_dir", other)
    written = tree(tmp)
    assert refusal([*command, flag, str(tmp / "a_dir")], tmp) == (
        f"{PROG[command[0]]}: error: {flag} {tmp}/a_dir holds the results of a {other} run "
        f"({WRITERS[other][2]} says so), which this {kind} run would overwrite in part: give "
        f"another {flag}, or remove that one (see --help)")
    assert tree(tmp) == written


@pytest.mark.parametrize("kind", list(WRITERS))
def test_a_directory_of_the_same_kind_of_run_is_taken(tmp, kind):
    from pidoc_ros.cli.refusals import run_kind

    leave_results(tmp / "a_dir", kind)
    assert run_kind(tmp / "a_dir") == kind


def test_a_summary_that_does_not_say_its_run_is_an_unknown_run(tmp):
    from pidoc_ros.cli.refusals import run_kind

    (tmp / "a_dir" / "summary.json").write_text("[not json")
    assert run_kind(tmp / "a_dir") == "unknown"
    assert run_kind(tmp / "file.txt") is None            # through a file: no run there


@pytest.mark.graph
@pytest.mark.parametrize("command", [["pidoc_ros.cli.demo"], ["pidoc_ros.cli.demo", "--adaptive"],
                                     ["pidoc_ros.cli.hosts"], ["pidoc_ros.cli.compare"]])
def test_a_domain_fast_dds_cannot_open_is_refused(tmp, command):
    assert refusal([*command, "--domain-id", "300"], tmp) == (
        f"{PROG[command[0]]}: error: --domain-id 300 is not a ROS domain Fast DDS can open: "
        "give one from 0 to 232 (see --help)")
    assert refusal([*command, "--domain-id", "-1"], tmp).endswith(
        "--domain-id -1 is not a ROS domain Fast DDS can open: give one from 0 to 232 "
        "(see --help)")
    assert tree(tmp) == ["a_dir", "file.txt"]


@pytest.mark.graph
@pytest.mark.parametrize("module", ["pidoc_ros.cli.demo", "pidoc_ros.cli.compare"])
def test_an_exported_domain_fast_dds_cannot_open_is_refused(tmp, module):
    env = {**os.environ, "ROS_DOMAIN_ID": "300"}
    assert refusal([module], tmp, env) == (
        f"{PROG[module]}: error: ROS_DOMAIN_ID 300 is not a ROS domain Fast DDS can open: "
        "give one from 0 to 232 (see --help)")
    assert tree(tmp) == ["a_dir", "file.txt"]


@pytest.mark.graph
@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
@pytest.mark.parametrize("command", [["pidoc_ros.cli.demo"],
                                     ["pidoc_ros.cli.demo", "--closed-loop"],
                                     ["pidoc_ros.cli.hosts"]])
def test_a_device_this_machine_lacks_is_refused_before_any_node_starts(tmp, command):
    line = refusal([*command, "--device", "cuda"], tmp)
    assert line.startswith(f"{PROG[command[0]]}: error: device: cuda was asked for but "
                           "torch.cuda.is_available() is False (this torch build: ")
    assert tree(tmp) == ["a_dir", "file.txt"]


@pytest.mark.parametrize("flags, kind", DEMO_KINDS)
def test_each_kind_of_demo_run_has_its_own_default_directory(flags, kind):
    from pidoc_ros.cli.demo import build_parser
    from pidoc_ros.cli.graph_runner import output_directory

    args = build_parser().parse_args(flags)
    assert output_directory(args.output_dir, kind) == Path("out") / kind


@pytest.mark.graph
def test_the_refusal_names_the_other_run_with_its_article(tmp):
    leave_results(tmp / "a_dir", "identify")
    assert "holds the results of an identify run (results.json says so)" in refusal(
        ["pidoc_ros.cli.demo", "--output-dir", str(tmp / "a_dir")], tmp)
