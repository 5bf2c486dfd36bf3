"""A node's command line and life: `--help`, one-line start-up errors, spin, ordered teardown.

    pidoc-node --help                  the parameters (name, default, rule, meaning); no node
    pidoc-node --ros-args -p window:=1 one line on stderr, exit code 2
    pidoc-node -p window:=500          the usage line and why, exit code 2 (no --ros-args)
    ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce pidoc-node
                                       why security cannot be had, one line, exit code 2

The signals only set a flag: the executor finishes the callback it is in, the node's
`close()` stops its worker, and only then does the context go (rclpy's own handlers would
invalidate the context under a publishing callback). By then the node's results and last
status are out, so a teardown that hangs (Fast DDS can deadlock destroying a participant)
costs nothing but time: one that has not returned within TEARDOWN_LIMIT_S, or that a second
signal interrupts, ends the process at once with the exit code already decided.
"""
from __future__ import annotations

import difflib
import os
import re
import select
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
import yaml
from rclpy._rclpy_pybind11 import RCLError, UnknownROSArgsError
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from pidoc_ros.core.security import security_refusal
from pidoc_ros.lifecycle import (
    STOP_SIGNALS,
    TEARDOWN_LIMIT_S,
    ExitCode,
    ignore_stop_signals,
    stop_on_signals,
)

from .flow import load_profiles
from .parameters import parameters_help

ROS_PARAMETERS = {"use_sim_time", "start_type_description_service"}   # every node has them
SPIN_PERIOD_S = 0.1
TEARDOWN_DONE = 0           # the byte that says retire returned; the wakeup fd writes signals


class StartupError(Exception):
    """A node cannot start as configured (an unusable output directory, say); one line."""


def executor(context=None):
    """The executor every process of the graph spins: rclpy's EventsExecutor takes a sample
    in a few microseconds where the wait-set executor needs hundreds, and a reader of a
    KEEP_ALL stream paces its writer (`flow`), so every reader's speed is the graph's."""
    return EventsExecutor(context=context)


def retire(spinner, node: Node | None) -> None:
    """The executor, then the node, then the context, in that order and before the
    interpreter's own teardown: an EventsExecutor left to it can hang the exit."""
    if spinner is not None:
        spinner.shutdown()
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()


def retire_watched(spinner, node: Node | None, name: str, code: int) -> None:
    """`retire`, with a watchdog that ends the process with `code` when it has not returned
    within TEARDOWN_LIMIT_S or a second signal comes meanwhile. Python runs no signal handler
    while the main thread is stuck in C, so the signal reaches the watchdog through the
    interpreter's wakeup fd, which its C-level handler writes."""
    wakeup, wake = os.pipe()
    os.set_blocking(wake, False)
    previous = signal.set_wakeup_fd(wake)
    watchdog = threading.Thread(target=_watch_teardown, args=(wakeup, name, code),
                                daemon=True)
    watchdog.start()
    try:
        retire(spinner, node)
    finally:
        signal.set_wakeup_fd(previous)
        os.write(wake, bytes([TEARDOWN_DONE]))
        watchdog.join()
        os.close(wake)
        os.close(wakeup)


def _watch_teardown(wakeup: int, name: str, code: int) -> None:
    deadline = time.monotonic() + TEARDOWN_LIMIT_S
    while (remaining := deadline - time.monotonic()) > 0:
        if select.select([wakeup], [], [], remaining)[0]:
            received = os.read(wakeup, 1)[0]
            if received == TEARDOWN_DONE:
                return
            if received in STOP_SIGNALS:
                _end_teardown(name, code, f"{signal.Signals(received).name} came")
    _end_teardown(name, code, f"it had not returned within {TEARDOWN_LIMIT_S:g} s")


def _end_teardown(name: str, code: int, why: str) -> None:
    print(f"{name}: ending the ROS teardown unfinished, as {why}; the results and the last "
          f"status were out before it began (exit code {code})", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(code)


def steady_timer(node: Node, period_s: float, callback):
    """A timer on the wall clock, which keeps running whatever use_sim_time says, so that
    periodic work (status, progress) is not multiplied by a fast simulation."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def _parameter_message(error: ParameterException) -> str:
    message = f"refused parameters: {error}"
    if "of type 'BOOL', expecting type 'STRING'" in message:      # -p law:=off
        message += (" (YAML reads off, on, yes and no as booleans: quote the word, "
                    "-p NAME:=\"'off'\")")
    return message


def run_node(node_class: type[Node], args: list[str] | None = None, *,
             arguments_parsed: bool = False) -> int:
    """The node's main(): the exit code (0 ok, 1 failed while running, 2 could not start).
    Arguments outside --ros-args are refused, as ROS would ignore them without a word
    (`pidoc-node -p window:=500`), unless the command has parsed them itself
    (`arguments_parsed`: pidoc-record's bag and topics)."""
    args = sys.argv if args is None else args
    prog = _program(args, node_class)
    if _wants_help(args[1:]):
        print(usage(node_class, prog))
        return ExitCode.OK
    name = node_class.NAME
    others = [] if arguments_parsed else outside_ros_arguments(args[1:])
    if others:
        print(usage(node_class, prog).splitlines()[0], file=sys.stderr)
        return _refuse(name, f"unknown arguments {' '.join(others)} (ROS arguments go after "
                             "--ros-args; --help lists the parameters)")
    problem = ros_arguments_problem(args[1:], name, {s.name for s in node_class.PARAMETERS}) \
        or security_refusal(name, ros_enclave(args[1:]))
    if problem is not None:
        return _refuse(name, problem)

    stop = stop_on_signals()
    node = spinner = None
    code = ExitCode.OK
    try:
        load_profiles()
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = node_class()
        spinner = executor()
        spinner.add_node(node)
        while not stop.is_set():
            spinner.spin_once(timeout_sec=SPIN_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterException, StartupError) as error:
        code = _refuse(name, _parameter_message(error) if isinstance(
            error, ParameterException) else str(error))
    except UnknownROSArgsError as error:
        code = _refuse(name, f"unknown ROS arguments {error}")
    except RCLError as error:
        code = _refuse(name, _rcl_message(error))
    finally:
        if node is not None:
            code = max(code, node.close())
        retire_watched(spinner, node, name, code)
        ignore_stop_signals()
    return code


def usage(node_class: type[Node], prog: str) -> str:
    summary = (sys.modules[node_class.__module__].__doc__ or "").strip().splitlines()[0]
    summary = summary.replace("`", "")
    return (f"usage: {prog} [--ros-args [-p NAME:=VALUE] [--params-file FILE] "
            f"[-r FROM:=TO] ...]\n\n{summary}\n\nparameters:\n"
            f"{parameters_help(node_class.PARAMETERS)}")


def outside_ros_arguments(args: list[str]) -> list[str]:
    """The arguments outside every --ros-args ... [--] section: none of them is ROS's."""
    outside, inside = [], False
    for arg in args:
        if arg == "--ros-args":
            inside = True
        elif inside and arg == "--":
            inside = False
        elif not inside:
            outside.append(arg)
    return outside


def ros_enclave(args: list[str]) -> str:
    """The enclave that `--ros-args --enclave NAME` (or -e) gives, as rcl reads it; "/"
    without, as rcl takes then."""
    enclave, inside = "/", False
    for index, arg in enumerate(args):
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in ("-e", "--enclave") and index + 1 < len(args):
            enclave = args[index + 1]
    return enclave


def ros_arguments_problem(args: list[str], node: str, known: set[str]) -> str | None:
    """What is wrong with the `-p` rules and params files among `args`, in one line, before
    rcl sees them (rcl says it in a multi-line error with source locations). A name the node
    does not declare is refused too: ROS would ignore it without a word (`-p forcelimit:=0`)."""
    inside = False
    for index, arg in enumerate(args):
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside and arg in ("-p", "--param", "--params-file"):
            if index + 1 >= len(args):
                return f"{arg} needs a value"
            value = args[index + 1]
            problem = _rule_problem(value, known) if arg != "--params-file" else \
                _file_problem(value, node, known)
            if problem is not None:
                return problem
    return None


def _unknown(names, known: set[str]) -> str | None:
    for name in names:
        if name not in known | ROS_PARAMETERS and not name.startswith("qos_overrides."):
            close = difflib.get_close_matches(name, sorted(known), n=1)
            return f"no parameter {name!r}" + (f" (did you mean {close[0]!r}?)" if close
                                                else " (--help lists them)")
    return None


def _rule_problem(rule: str, known: set[str]) -> str | None:
    name, separator, value = rule.partition(":=")
    if not separator or not name:
        return f"malformed parameter rule -p {rule!r}: expected NAME:=VALUE"
    try:
        yaml.safe_load(value)
    except yaml.YAMLError as error:
        return f"malformed value in -p {rule!r}: {_yaml_reason(error)}"
    return _unknown([name], known)


def _file_problem(path: str, node: str, known: set[str]) -> str | None:
    try:
        content = yaml.safe_load(Path(path).read_text())
    except OSError as error:
        return f"cannot read params file {path}: {error.strerror}"
    except yaml.YAMLError as error:
        return f"params file {path} is not valid YAML: {_yaml_reason(error)}"
    if not isinstance(content, dict) or not all(
            isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict)
            for section in content.values()):
        return (f"params file {path} must map node names to "
                "{ros__parameters: {NAME: VALUE, ...}}")
    for section, values in content.items():          # this node's own sections; not /**
        if str(section).lstrip("/").rpartition("/")[2] == node:
            problem = _unknown(_flat_names(values["ros__parameters"]), known)
            if problem is not None:
                return f"params file {path}, {section}: {problem}"
    return None


def _flat_names(values: dict, prefix: str = "") -> list[str]:
    """Parameter names as ROS reads a params file: nested maps are dotted names."""
    names = []
    for key, value in values.items():
        name = f"{prefix}{key}"
        names += _flat_names(value, f"{name}.") if isinstance(value, dict) else [name]
    return names


def _yaml_reason(error: yaml.YAMLError) -> str:
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    return f"{problem} (line {mark.line + 1})" if mark is not None else problem


def _rcl_message(error: Exception) -> str:
    """rcl's message without its source locations (", at src/rcl/arguments.c:352")."""
    return re.sub(r", at \S+:\d+", "", str(error)).strip()


def _program(args: list[str], node_class: type[Node]) -> str:
    """The command as it was typed: pidoc-node, or python -m pidoc_ros.nodes.trainer.node."""
    prog = Path(args[0]).name if args else ""
    if prog and not prog.endswith(".py"):
        return prog
    module = sys.modules[node_class.__module__]
    return f"python -m {module.__spec__.name if module.__spec__ else module.__name__}"


def _wants_help(args: list[str]) -> bool:
    before_ros_args = args[:args.index("--ros-args")] if "--ros-args" in args else args
    return any(arg in ("-h", "--help") for arg in before_ros_args)


def _refuse(node_name: str, message: str) -> int:
    print(f"{node_name}: {' '.join(message.split())}", file=sys.stderr)
    return ExitCode.BAD_START

