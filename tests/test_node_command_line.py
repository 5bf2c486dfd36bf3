"""The nodes' command lines, as a user types them: --help, and start-up failures as one line
on stderr with exit code 2."""
import os
import subprocess
import sys

import pytest
from rosgraph import NODES, one_line_refusal, run

from pidoc_ros.ros.runner import outside_ros_arguments

COMMANDS = {"vdp_sim": "pidoc-sim", "pidoc": "pidoc-node", "pidoc_monitor": "pidoc-monitor"}


@pytest.mark.graph
@pytest.mark.parametrize("node", sorted(NODES))
@pytest.mark.parametrize("flag", ["--help", "-h"])
def test_help_prints_the_parameters_without_joining_a_graph(node, flag):
    # an impossible domain: joining any graph would fail, so exit 0 proves none was joined
    done = run(node, flag, env={**os.environ, "ROS_DOMAIN_ID": "300"})
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"usage: python -m {NODES[node]} [--ros-args")
    assert "parameters:" in done.stdout and done.stderr == ""


@pytest.mark.graph
def test_help_lists_every_parameter_with_default_rule_and_meaning():
    text = run("pidoc", "--help").stdout
    rows = {line.split()[0]: line for line in text.splitlines()[5:]}
    assert "3000" in rows["window"] and "an integer >= 2" in rows["window"]
    assert "samples per training window" in rows["window"]
    assert ".nan" in rows["x0"] and "read-only" in rows["threads"]
    assert set(rows) >= {"amplitude", "lam", "layers", "neurons", "window", "hop", "max_iter",
                         "reduction", "data_scale", "dtype", "x0", "seed", "warm_start",
                         "threads"}


@pytest.fixture
def bad_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("vdp_sim:\n  ros__parameters:\n    mu: [1.0,\n")
    return path


@pytest.fixture
def flat_yaml(tmp_path):
    path = tmp_path / "flat.yaml"
    path.write_text("mu: 2.0\n")
    return path


@pytest.fixture
def nested_yaml(tmp_path):
    """A map where a number belongs: ROS reads it as the parameter force_limit.a."""
    path = tmp_path / "nested.yaml"
    path.write_text("/**:\n  ros__parameters:\n    window: 3000\n"
                    "vdp_sim:\n  ros__parameters:\n    force_limit: {a: 1}\n")
    return path


@pytest.mark.graph
@pytest.mark.parametrize("args, expected", [
    (["-p", "mu:=-1.0"], "vdp_sim: refused parameters:"),
    (["-p", "dt:=0.0"], "dt: must be a finite number > 0 (got 0.0)"),
    (["-p", "mu:=abc"], "expecting type 'DOUBLE'"),
    (["-p", "mu"], "malformed parameter rule -p 'mu': expected NAME:=VALUE"),
    (["-p", "mu:=[1,"], "malformed value in -p 'mu:=[1,'"),
    (["-p"], "-p needs a value"),
    (["--params-file", "{bad_yaml}"], "is not valid YAML"),
    (["--params-file", "{flat_yaml}"], "must map node names to"),
    (["--params-file", "/no/such/file.yaml"], "cannot read params file /no/such/file.yaml"),
    (["--no-such-ros-flag"], "unknown ROS arguments"),
    (["-p", "forcelimit:=0.0"], "no parameter 'forcelimit' (did you mean 'force_limit'?)"),
    (["--params-file", "{nested_yaml}"], "no parameter 'force_limit.a'"),
])
def test_a_start_up_failure_is_one_line_and_exit_code_2(args, expected, bad_yaml, flat_yaml,
                                                          nested_yaml):
    args = [arg.format(bad_yaml=bad_yaml, flat_yaml=flat_yaml, nested_yaml=nested_yaml)
            for arg in args]
    line = one_line_refusal(run("vdp_sim", "--ros-args", *args))
    assert expected in line
    assert line.startswith("vdp_sim: ")


@pytest.mark.graph
def test_an_unusable_output_directory_is_one_line_and_exit_code_2(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    line = one_line_refusal(run("pidoc_monitor", "--ros-args", "-p",
                                f"output_dir:={blocker / 'reports'}"))
    assert line.startswith("pidoc_monitor: output_dir") and "cannot be written" in line


@pytest.mark.graph
def test_a_bad_pidoc_value_is_refused_with_the_core_rule():
    line = one_line_refusal(run("pidoc", "--ros-args", "-p", "reduction:=max"))
    assert "reduction: must be one of sum, mean (got 'max')" in line


@pytest.mark.graph
def test_a_word_yaml_reads_as_a_boolean_is_refused_with_how_to_quote_it():
    line = one_line_refusal(run("vdp_controller", "--ros-args", "-p", "law:=off"))
    assert "expecting type 'STRING'" in line and "-p NAME:=\"'off'\"" in line


@pytest.mark.graph
def test_the_quoted_word_is_taken():
    """`-p law:="'off'"` starts the controller with law off (its --help-free start-up log)."""
    process = subprocess.Popen([sys.executable, "-m", NODES["vdp_controller"], "--ros-args",
                                "-p", "law:='off'"], stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        first_line = process.stdout.readline()
    finally:
        process.send_signal(2)
        process.wait(10)
    assert "off on /vdp/charge -> /vdp/command" in first_line, first_line


@pytest.mark.parametrize("args, outside", [
    (["-p", "window:=500"], ["-p", "window:=500"]), (["extra"], ["extra"]),
    (["--ros-args", "-p", "seed:=1", "--", "extra"], ["extra"]),
    (["--ros-args", "-p", "seed:=1", "-r", "__ns:=/a"], [])])
def test_what_lies_outside_every_ros_args_section_is_found(args, outside):
    assert outside_ros_arguments(args) == outside


@pytest.mark.graph
@pytest.mark.parametrize("node, args", [
    ("pidoc", ["-p", "window:=500"]), ("vdp_sim", ["extra"]),
    ("pidoc_monitor", ["--ros-args", "-p", "seed:=1", "--", "extra"]),
    ("vdp_controller", ["-p", "law:=off"])])
def test_arguments_outside_ros_args_are_refused_with_the_usage_line(node, args):
    done = run(node, *args, timeout=30)
    assert done.returncode == 2, done.stdout + done.stderr
    usage_line, reason = done.stderr.strip().splitlines()
    assert usage_line.startswith(f"usage: python -m {NODES[node]} [--ros-args")
    others = " ".join(args[args.index("--") + 1:] if "--" in args else args)
    assert reason == (f"{node}: unknown arguments {others} (ROS arguments go after "
                      "--ros-args; --help lists the parameters)")
