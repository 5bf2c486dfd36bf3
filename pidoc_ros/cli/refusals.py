"""What a command refuses before it starts anything, each in one line: an output directory
it cannot write, or one that holds another kind of run's results; a ROS domain Fast DDS
cannot open; a device this machine does not have; security that rcl or Fast DDS would
refuse."""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from pidoc_ros.core.files import why_unwritable
from pidoc_ros.core.security import security_refusal
from pidoc_ros.lifecycle import ExitCode

from .processes import chosen_domain

LAST_ROS_DOMAIN = 232                # the highest ROS_DOMAIN_ID Fast DDS takes on Linux
SUMMARY = "summary.json"             # how a graph command's run went; its "run" names the kind
DEMO_RUN, CLOSED_LOOP_RUN, ADAPTIVE_RUN, HOSTS_RUN = "demo", "closed_loop", "adaptive", "hosts"
COMPARE_RUN, IDENTIFY_RUN, REPRODUCE_RUN = "compare", "identify", "reproduce"
# the file that tells each kind of run's output directory (the demo's kinds name theirs in
# the summary's "run")
RUN_FILES = {DEMO_RUN: SUMMARY, CLOSED_LOOP_RUN: SUMMARY, ADAPTIVE_RUN: SUMMARY,
             HOSTS_RUN: SUMMARY, COMPARE_RUN: "comparison.json", IDENTIFY_RUN: "results.json",
             REPRODUCE_RUN: "REPORT.md"}
DEVICE_PROBE = ("from pidoc_ros.core.config import ConfigError, resolve_device\n"
                "try:\n    resolve_device('cuda')\nexcept ConfigError as error:\n"
                "    print(error)")


def check_output_directory(parser: argparse.ArgumentParser, flag: str, directory: Path,
                           kind: str) -> None:
    """Refuse `directory` if it cannot be written (it is made otherwise), or if it holds the
    results of a kind of run other than `kind`, which this run would overwrite in part."""
    if (problem := why_unwritable(directory, "directory")) is not None:
        parser.error(f"{flag} {directory}: {problem}")
    if (earlier := run_kind(directory)) not in (None, kind):
        article = "an" if earlier[0] in "aeiou" else "a"
        parser.error(f"{flag} {directory} holds the results of {article} {earlier} run "
                     f"({RUN_FILES.get(earlier, SUMMARY)} says so), which this {kind} run "
                     f"would overwrite in part: give another {flag}, or remove that one")


def run_kind(directory: Path) -> str | None:
    """The kind of run whose results `directory` holds, if any: "unknown" for a summary
    that does not say."""
    summary = directory / SUMMARY
    if summary.is_file():
        try:
            return json.loads(summary.read_text()).get("run", "unknown")
        except (OSError, ValueError, AttributeError):
            return "unknown"
    return next((kind for kind, name in RUN_FILES.items()
                 if name != SUMMARY and (directory / name).is_file()), None)


def checked_domain(parser: argparse.ArgumentParser, given: int | None, base: int) -> int:
    """--domain-id if given, else the exported ROS_DOMAIN_ID or one picked from the pid
    (`chosen_domain`), refused where Fast DDS cannot open it."""
    domain, given_as = (given, "--domain-id") if given is not None else \
        (chosen_domain(base), "ROS_DOMAIN_ID")
    check_domain(parser, domain, given_as)
    return domain


def check_domain(parser: argparse.ArgumentParser, domain: int, given_as: str) -> None:
    if not 0 <= domain <= LAST_ROS_DOMAIN:
        parser.error(f"{given_as} {domain} is not a ROS domain Fast DDS can open: give one "
                     f"from 0 to {LAST_ROS_DOMAIN}")


def check_device(parser: argparse.ArgumentParser, device: str) -> None:
    """Refuse a cuda this machine's torch cannot use, asked of a child process: torch here
    could start threads before the nodes are forked (a child forked from a threaded process
    may deadlock before exec)."""
    if device != "cuda":
        return
    probe = subprocess.run([sys.executable, "-c", DEVICE_PROBE], capture_output=True,
                           text=True, stdin=subprocess.DEVNULL)
    said = (probe.stdout + probe.stderr).strip()
    if said:
        parser.error(said.splitlines()[-1])


def check_security(parser: argparse.ArgumentParser) -> None:
    """Refuse, in one line and before anything starts, the security settings that rcl or
    Fast DDS would refuse in every node of the graph (`security_refusal`)."""
    if (refusal := security_refusal(parser.prog)) is not None:
        parser.exit(ExitCode.BAD_START, f"{parser.prog}: {refusal}\n")
