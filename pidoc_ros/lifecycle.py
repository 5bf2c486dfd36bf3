"""How every process of the project ends, and how it hears that it should: one list of exit
codes for the nodes and the commands, the stop signals as an event, and a parser whose usage
errors are one line and exit code 2.

A script that runs them reads the code: 0 all went well, 1 something it ran did not, 2 it
could not start as asked, 130 a signal stopped it first.

Start-up too: every console script imports its module under `guard_start_up` (`launcher`),
as does `python -m MODULE` (the packages' `__init__` call `guard_module_start`), so that
Ctrl-C or SIGTERM while it imports torch or rclpy is one line and 130, not a traceback from
wherever the KeyboardInterrupt landed. Before that guard, in the interpreter's own start-up
(tens of milliseconds), Python's defaults hold: SIGINT a traceback, SIGTERM a silent end.
"""
from __future__ import annotations

import argparse
import enum
import importlib
import os
import signal
import sys
import threading
from collections.abc import Callable

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# A node's stop, by design: its last samples or commands, then its last status, each waited
# on until its readers have them (FINAL_ACK_S), then the executor, node and context
# (TEARDOWN_LIMIT_S, past which the process ends at once). Whoever stops a node gives it
# that long before a harder signal.
FINAL_ACK_S = 3.0
TEARDOWN_LIMIT_S = 5.0
NODE_STOP_LIMIT_S = 2 * FINAL_ACK_S + TEARDOWN_LIMIT_S


class ExitCode(enum.IntEnum):
    OK = 0
    FAILED = 1                  # it ran, and what it ran did not go well
    BAD_START = 2               # it could not start as asked (argparse's code for a usage error)
    NO_NAMESPACES = 3           # pidoc-hosts: this machine cannot make network namespaces
    INTERRUPTED = 130           # Ctrl-C or SIGTERM stopped it before the end (128 + SIGINT)


def guard_start_up() -> None:
    """SIGINT and SIGTERM end the process at once, one line and 130, until it takes them
    itself (`stop_on_signals`, `start_up_done`): it is still importing or checking its
    arguments, and has started nothing that would need stopping."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, _stopped_starting)


def guard_module_start() -> None:
    """`guard_start_up` for `python -m MODULE`, from the packages' `__init__`: Python imports
    MODULE's packages before it runs MODULE, and sys.argv[0] is "-m" meanwhile."""
    if sys.argv[:1] == ["-m"]:
        guard_start_up()


def start_up_done() -> None:
    """Python's own handling back from the start-up guard, for a command that stops on
    KeyboardInterrupt (pidoc-train, pidoc-reproduce): SIGTERM then ends it at once."""
    for sig, default in zip(STOP_SIGNALS, (signal.default_int_handler, signal.SIG_DFL)):
        if signal.getsignal(sig) is _stopped_starting:
            signal.signal(sig, default)


def launcher(module: str) -> Callable[[], int]:
    """A console script: `module`'s main, imported once the start-up guard is in place (the
    script itself imports only this)."""
    def launch() -> int:
        guard_start_up()
        return importlib.import_module(module).main()
    return launch


def _stopped_starting(signum, _frame) -> None:
    # os.write, not print: the code interrupted may hold sys.stderr's lock
    os.write(2, f"{_program()}: stopped by {signal.Signals(signum).name} while starting, before "
                f"anything had started (exit code {ExitCode.INTERRUPTED})\n".encode())
    os._exit(ExitCode.INTERRUPTED)


def _program() -> str:
    """The command as typed: pidoc-node, or python -m pidoc_ros.nodes.trainer.node (whose name
    only sys.orig_argv has while Python looks for it)."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None:
        return f"python -m {spec.name}"
    if sys.argv[:1] == ["-m"]:
        return f"python -m {sys.orig_argv[sys.orig_argv.index('-m') + 1]}"
    return os.path.basename(sys.argv[0])


def stop_on_signals() -> threading.Event:
    """SIGINT and SIGTERM set the event returned rather than raise, so that the work stops in
    order at its next check: a KeyboardInterrupt could land anywhere, even inside a library's
    own waits or a file half written."""
    stop = threading.Event()
    for sig in STOP_SIGNALS:
        signal.signal(sig, lambda *_: stop.set())
    return stop


def ignore_stop_signals() -> None:
    """For the interpreter's own teardown, once the work has stopped: a second signal would
    end it with -2 and a traceback instead of the exit code already decided."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


class OneLineParser(argparse.ArgumentParser):
    """argparse, with an error as one line on stderr and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")
