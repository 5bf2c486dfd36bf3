"""`pidoc-compare`: PIDOC beside deterministic control on one plant, on the real graph.

Every row is a graph of its own (vdp_sim, vdp_controller, and for the rows with a network
pidoc), in lock-step unless the row says otherwise, on the same plant (mu = 1, I = (1, 0),
Lam = 2, the benchmark's dt): the plant's RMSE against Lam sin t over t >= 2 pi of each
episode, on the measured and on the true state, its largest error there, its RMSE against
the row's own reference, the force, and what the loop counted. Two tables (`tables`):
control (references and laws), and learning the plant (the controller's mu from a parameter,
or identified per window, on a plant whose mu is off or drifts). The identification accuracy
of every estimator is `pidoc-identify`'s, in one process on the same loop.
A row with a network runs once per seed (`--seeds`). Runs go `--jobs` at a time in separate
domains (a row whose figures depend on CPU load runs alone), or as tasks on a Dask cluster
(`--scheduler`, docs/cluster.md), each graph on its worker's host in a domain of its own.
"""
from __future__ import annotations

import argparse
import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pidoc_ros.core.config import SETTINGS
from pidoc_ros.core.files import from_json, to_json, write_whole
from pidoc_ros.core.identification import BASELINES
from pidoc_ros.core.plant import PAPER_DT
from pidoc_ros.lifecycle import ExitCode, OneLineParser, stop_on_signals
from pidoc_ros.paper.cluster import Cluster, ClusterError
from pidoc_ros.paper.sweep import SweepProgress

from .compare_tables import tables_text, write_figure
from .episodes import MODEL_WAIT_S, LoopSpec, run_loop, window_figures
from .flags import add_setting_flags, check_setting_flags
from .processes import Child, start, stop_all
from .refusals import (
    COMPARE_RUN,
    LAST_ROS_DOMAIN,
    check_domain,
    check_output_directory,
    check_security,
    checked_domain,
)

AMPLITUDE = 2.0
POLL_S = 0.2
LOCAL_JOBS = 2
CLUSTER_FIRST_DOMAIN = 101           # past the test suite's 10-99 (tests/conftest.py)
# where the runs on one host claim their domains (`claimed_domain`)
DOMAIN_LOCKS = Path(tempfile.gettempdir()) / "pidoc_ros_domains"


@dataclass(frozen=True)
class Row:
    name: str
    label: str
    sim: dict = field(default_factory=dict)              # over the common plant
    controller: dict = field(default_factory=dict)       # over desired + feedback_linearization
    pidoc: dict | None = None                            # None: no network in this row
    alone: bool = False                                  # its figures depend on CPU load
    episodes: int = 0                                    # controlled episodes after episode 0
    samples: int | None = None                           # per episode; None: --samples
    drift: float | None = None     # the plant's mu from the step after sample `drift_at` on
    drift_at: float = 0.5          # as a fraction of the episode: its first half's last sample
    table: str = "control"                               # control, adaptive

    @property
    def seeded(self) -> bool:
        """Its figures depend on the network's seed: it runs once per seed. A controller fed
        by a baseline does not: the loop is the same whatever the network beside it."""
        return self.pidoc is not None and self.controller.get("mu_source") not in BASELINES


FOLLOW_PIDOC = {"reference": "trajectory"}
PLANT_MU = 1.5                       # the mismatch and drift rows' plant
ADAPT_WINDOWS = 3                    # identified windows per --samples in the learning rows
IDENTIFY = {"objective": "identify", "layers": 3, "neurons": 30}     # max_iter: its own flag
ADAPT_SOURCES = ("parameter", "least_squares", "output_error", "pinn")


def _adaptive(name: str, label: str, source: str, **row) -> Row:
    """A row of the learning table: the controller's mu from `source`, identified per
    window of --samples / ADAPT_WINDOWS (`loop_spec`; the controller holds each window's last
    answer until its model has come, so that the figures do not depend on how long the
    training takes)."""
    if source == "parameter":
        return Row(name, f"{label}, mu_model = 1", table="adaptive", **row)
    return Row(name, f"{label}, mu_source = {source}", table="adaptive",
               controller={"mu_source": source}, pidoc=IDENTIFY, **row)


ROWS = {row.name: row for row in (
    Row("uncontrolled", "uncontrolled", controller={"law": "off"}),
    Row("feedforward", "desired + feedforward", controller={"law": "feedforward"}),
    Row("pd", "desired + pd", controller={"law": "pd"}),
    Row("ff_pd", "desired + ff_pd", controller={"law": "ff_pd"}),
    Row("feedback_linearization", "desired + feedback_linearization"),
    Row("pidoc_paper", "PIDOC (paper loss) + feedback_linearization",
        controller=FOLLOW_PIDOC, pidoc={"desired_loss": "paper"}, episodes=3),
    Row("pidoc_decoupled", "PIDOC (decoupled loss) + feedback_linearization",
        controller=FOLLOW_PIDOC, pidoc={"desired_loss": "decoupled"}, episodes=8),
    Row("mismatch", "plant mu = 1.5, mu_model = 1: desired + feedback_linearization",
        sim={"mu": PLANT_MU}),
    Row("mu5_desired", "plant and mu_model = 5: desired + feedback_linearization",
        sim={"mu": 5.0}, controller={"mu_model": 5.0}),
    Row("mu5_pidoc", "plant and mu_model = 5: PIDOC (paper loss) + feedback_linearization",
        sim={"mu": 5.0}, controller={"mu_model": 5.0, **FOLLOW_PIDOC},
        pidoc={"desired_loss": "paper"}, episodes=3),
    Row("noise", "1% noise on both channels: desired + feedback_linearization",
        sim={"noise": 0.01, "noise_current": 0.01}),
    Row("noise_5", "5% noise on both channels: desired + feedback_linearization",
        sim={"noise": 0.05, "noise_current": 0.05}),
    Row("free_running", "no lock-step, real_time_factor 1: desired + feedback_linearization",
        sim={"lockstep": False, "real_time_factor": 1.0}, alone=True),
    *(_adaptive(f"mismatch_{source}", "plant mu = 1.5", source, sim={"mu": PLANT_MU})
      for source in ADAPT_SOURCES),
    *(_adaptive(f"drift_{source}", "plant mu 1 -> 1.5 at t = 30 s", source, samples=6000,
                drift=PLANT_MU) for source in ADAPT_SOURCES),
    # the step inside a window (20-30 s at the defaults): that window holds two plants
    *(_adaptive(f"drift_inside_{source}", "plant mu 1 -> 1.5 at t = 25 s", source,
                samples=6000, drift=PLANT_MU, drift_at=25 / 60) for source in ADAPT_SOURCES),
)}


# the networks' flags, from the core's settings (rules, defaults and help as pidoc-train has)
NETWORK_SETTINGS = [
    SETTINGS["layers"].replace(help="PIDOC's hidden tanh layers (the identifying network has "
                                    "3)"),
    SETTINGS["neurons"].replace(help="PIDOC's neurons per hidden layer"),
    SETTINGS["max_iter"].replace(help="PIDOC's L-BFGS-B iteration cap per window"),
    SETTINGS["max_iter"].replace(name="identify_max_iter", default=20_000,
                                 help="the identifying network's L-BFGS-B iteration cap per "
                                      "window (its tolerance stopped 25 runs on these windows "
                                      "within 12 640: docs/identification.md)"),
    SETTINGS["optimizer"],
]


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="pidoc-compare", description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default=",".join(ROWS),
                        help=f"comma-separated rows (default: all: {', '.join(ROWS)})")
    parser.add_argument("--episodes", type=int, default=None,
                        help="controlled episodes of the rows that follow PIDOC's trajectory "
                        "(default: each row's own: 3, the decoupled loss 8)")
    parser.add_argument("--seeds", type=int, default=5,
                        help="runs of each row whose figures depend on the network, seeds "
                        "0 .. N-1; the tables give the median and the min-max (default: 5)")
    parser.add_argument("--jobs", type=int, default=None,
                        help=f"runs side by side on this machine, each in its own domain "
                        f"(default: {LOCAL_JOBS})")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run on the workers of this Dask scheduler (tcp://HOST:8786) "
                        "instead, each graph on its worker's host; results are written here "
                        "(docs/cluster.md)")
    parser.add_argument("--samples", type=int, default=3000,
                        help="samples per episode, dt = 30/2999 s (default: 3000, 30 s; the "
                        "drift rows twice as many)")
    add_setting_flags(parser, NETWORK_SETTINGS)
    parser.add_argument("--output-dir", type=Path, default=Path("out/compare"),
                        help="tables, figure, per-run results and node logs "
                        "(default: out/compare)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID of the first run slot; slot k uses it + k "
                        "(default: ROS_DOMAIN_ID if set, else one picked from the pid); with "
                        "--scheduler, the first of the domains each host's runs take "
                        f"(default: {CLUSTER_FIRST_DOMAIN})")
    parser.add_argument("--run-row", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    return parser


def _check(parser, args) -> list[Row]:
    unknown = [name for name in args.rows.split(",") if name not in ROWS]
    if unknown:
        parser.error(f"unknown row(s) {', '.join(unknown)}; the rows are {', '.join(ROWS)}")
    if args.scheduler is not None and args.jobs is not None:
        parser.error("--jobs is for runs on this machine; on a cluster each worker thread "
                     "takes a run")
    if args.scheduler is None and args.jobs is None:
        args.jobs = LOCAL_JOBS
    for name in ("episodes", "seeds", "jobs"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name} must be >= 1 (got {value})")
    check_setting_flags(parser, args, NETWORK_SETTINGS)
    if args.samples * PAPER_DT < 2.0 * np.pi + 1.0:
        parser.error(f"--samples must cover more than the first period, which is not "
                     f"measured (got {args.samples}: {args.samples * PAPER_DT:.2f} s)")
    return [ROWS[name] for name in args.rows.split(",")]


def _samples(row: Row, args: argparse.Namespace) -> int:
    return row.samples * args.samples // 3000 if row.samples else args.samples


def loop_spec(row: Row, args: argparse.Namespace) -> LoopSpec:
    samples = _samples(row, args)
    sim = {"mu": 1.0, "x0": 1.0, "v0": 0.0, "dt": PAPER_DT, "noise": 0.0, "lockstep": True,
           "real_time_factor": 0.0, **row.sim}
    controller = {"law": "feedback_linearization", "reference": "desired",
                  "amplitude": AMPLITUDE, "mu_model": 1.0, **row.controller}
    pidoc = None
    if row.pidoc is not None:
        identifying = row.pidoc.get("objective") == "identify"
        pidoc = {"amplitude": AMPLITUDE, "window": samples, "hop": samples,
                 "layers": args.layers, "neurons": args.neurons,
                 "max_iter": args.identify_max_iter if identifying else args.max_iter,
                 "optimizer": args.optimizer, "threads": 1, "seed": args.seed, **row.pidoc}
    if row.table == "adaptive" and pidoc is not None:
        window = args.samples // ADAPT_WINDOWS
        pidoc.update(window=window, hop=window)
        # the loop holds while a window trains
        controller.update(wait_for_model=window, model_wait_timeout=MODEL_WAIT_S)
        sim["lockstep_timeout"] = MODEL_WAIT_S
    episodes = (args.episodes or row.episodes) if row.episodes else 0
    # the new mu from the step after sample `drift_at` of the episode: the first half's last
    # (t = 30 s at the defaults), so that the windows either side of it see one plant each,
    # or one inside a window
    drift = None if row.drift is None else \
        ((round(samples * row.drift_at) - 1) * PAPER_DT, row.drift)
    return LoopSpec(sim, controller, samples, episodes=episodes, pidoc=pidoc, drift=drift)


def _run_dir(output_dir: Path, row: Row, seed: int) -> Path:
    return output_dir / "rows" / row.name / (f"seed_{seed}" if row.pidoc is not None else "")


def run_row(row: Row, args: argparse.Namespace) -> int:
    """One run of a row in this process (`--run-row`): its graph, its episodes, its result."""
    out = _run_dir(args.output_dir, row, args.seed)
    out.mkdir(parents=True, exist_ok=True)
    stopping = stop_on_signals()
    started = time.monotonic()
    spec = loop_spec(row, args)
    run = run_loop(spec, out, args.domain_id, stopping.is_set)
    episodes = run.episodes if row.episodes == 0 else run.episodes[1:]
    write_whole(out / "result.json", lambda path: path.write_text(to_json({
        "row": row.name, "label": row.label, "seed": args.seed, "outcome": run.outcome,
        "directory": str(out.relative_to(args.output_dir)),
        "wall_s": time.monotonic() - started,
        "exit_codes": {c.name: c.exit_code for c in run.kids},
        "episodes": [episode.figures(AMPLITUDE) for episode in episodes],
        "windows": window_figures(run.episodes[0], args.samples // ADAPT_WINDOWS, spec,
                                  AMPLITUDE)
        if row.table == "adaptive" and run.episodes else [],
        "models": run.models, "drift_applied_at_s": run.drift_applied_at,
        "training": [episode.training for episode in run.episodes if episode.training]})))
    np.savez(out / "episodes.npz", **{f"{name}_{episode.index}": getattr(episode, name)
                                      for episode in run.episodes
                                      for name in ("t", "x", "x_dot", "effort", "reference",
                                                   "x_true")})
    if not run.ok:
        print(f"{row.name}: {run.outcome}\n{run.failed_logs()}", file=sys.stderr)
    if stopping.is_set():
        return ExitCode.INTERRUPTED
    return ExitCode.OK if run.ok else ExitCode.FAILED


def run_rows(runs: list[tuple[Row, int]], args: argparse.Namespace, base_domain: int,
             stopping: threading.Event) -> dict[tuple[str, int], int]:
    """Each run (row, seed) as a process of this command, at most `--jobs` at a time; the
    exit codes."""
    pending, running, codes = list(runs), {}, {}
    progress = SweepProgress(len(runs), 0, sys.stdout, bar=False)
    while pending or running:
        for slot, (run, child) in list(running.items()):
            if child.exited():
                codes[run[0].name, run[1]] = code = child.process.wait()
                del running[slot]
                progress.run_finished(_ended(code, child.log_path), _run_name(*run))
        while pending and not stopping.is_set() and len(running) < args.jobs and not (
                running and (pending[0][0].alone or any(r.alone for (r, _), _ in
                                                        running.values()))):
            slot = min(set(range(args.jobs)) - set(running))
            run = pending.pop(0)
            domain = (base_domain + slot) % (LAST_ROS_DOMAIN + 1)
            running[slot] = (run, _row_child(*run, args, domain))
        if stopping.is_set():
            for _run, child in running.values():
                if child.process.poll() is None:
                    child.process.send_signal(signal.SIGINT)
            pending.clear()
        time.sleep(POLL_S)
    return codes


def _ended(code: int, log: Path) -> str:
    """How a run ended, in its progress line."""
    if code == ExitCode.OK:
        return "done"
    if code == ExitCode.INTERRUPTED:
        return "interrupted"
    return f"failed (exit {code}, see {log})"


def _run_name(row: Row, seed: int) -> str:
    return row.name if row.pidoc is None else f"{row.name} seed {seed}"


def _row_arguments(row: Row, seed: int, args: argparse.Namespace) -> list[str]:
    """The flags of one run's process (`--run-row`) but its domain and where it writes,
    which the machine that runs it decides."""
    arguments = ["--run-row", row.name, "--seed", str(seed), "--samples", str(args.samples),
                 "--layers", str(args.layers), "--neurons", str(args.neurons),
                 "--max-iter", str(args.max_iter),
                 "--identify-max-iter", str(args.identify_max_iter),
                 "--optimizer", args.optimizer]
    if args.episodes is not None:
        arguments += ["--episodes", str(args.episodes)]
    return arguments


def _row_command(arguments: list[str], domain: int, output_dir: Path) -> list[str]:
    return [sys.executable, "-m", "pidoc_ros.cli.compare", *arguments,
            "--domain-id", str(domain), "--output-dir", str(output_dir)]


def _row_child(row: Row, seed: int, args: argparse.Namespace, domain: int) -> Child:
    child = Child(_run_name(row, seed),
                  _row_command(_row_arguments(row, seed, args), domain, args.output_dir),
                  _run_dir(args.output_dir, row, seed) / "run.log")
    start(child, {**os.environ, "PYTHONUNBUFFERED": "1"})
    return child


class HostRun(NamedTuple):
    """What a run on a worker's host ended with, for the client to write."""
    exit_code: int
    files: dict[str, bytes]          # by path under --output-dir


def connected(args: argparse.Namespace) -> tuple[Cluster, range]:
    """The cluster of --scheduler, and the domains each host's runs take: from --domain-id
    on, as many as the busiest host has worker threads (raises ClusterError)."""
    cluster = Cluster(args.scheduler)
    first = args.domain_id if args.domain_id is not None else CLUSTER_FIRST_DOMAIN
    domains = range(first, first + cluster.most_threads_on_one_host())
    if domains[-1] > LAST_ROS_DOMAIN:
        cluster.close()
        raise ClusterError(f"a host there runs {len(domains)} graphs at once, on domains "
                           f"from {first} (--domain-id) beyond {LAST_ROS_DOMAIN}")
    return cluster, domains


def run_rows_on_cluster(runs: list[tuple[Row, int]], args: argparse.Namespace,
                        cluster: Cluster, domains: range,
                        stopping: threading.Event) -> dict[tuple[str, int], int]:
    """Each run (row, seed) as a task on `cluster`, its files written here as it ends; a row
    that runs alone gets the cluster once the others are done, one at a time. The exit codes
    of the runs that started."""
    progress = SweepProgress(len(runs), 0, sys.stdout, bar=False)
    codes = {}

    def finished(run: tuple[str, int], outcome: HostRun | None, failure: str | None) -> None:
        row, seed = ROWS[run[0]], run[1]
        if outcome is None and failure is None:
            return                                   # stopped before it started
        if failure is not None:
            codes[run] = ExitCode.FAILED
            progress.run_finished(f"failed on the cluster ({failure})", _run_name(row, seed))
            return
        codes[run] = outcome.exit_code
        # the result last: a run counts as written once it is there
        for name in sorted(outcome.files, key=lambda name: name.endswith("result.json")):
            path = args.output_dir / name
            path.parent.mkdir(parents=True, exist_ok=True)
            write_whole(path, lambda partial, data=outcome.files[name]: partial.write_bytes(data))
        log = _run_dir(args.output_dir, row, seed) / "run.log"
        progress.run_finished(_ended(outcome.exit_code, log), _run_name(row, seed))

    arguments = {(row.name, seed): (_row_arguments(row, seed, args),
                                    str(_run_dir(Path(), row, seed)), domains)
                 for row, seed in runs}
    waves = [{run: given for run, given in arguments.items() if not ROWS[run[0]].alone},
             *({run: given} for run, given in arguments.items() if ROWS[run[0]].alone)]
    cluster.run(run_on_worker_host, waves, finished, stop=stopping.is_set)
    return codes


def run_on_worker_host(arguments: list[str], run_dir: str, domains: range,
                       stop) -> HostRun | None:
    """A Dask task: one run's process (`--run-row`) on this worker's host, in a domain of
    `domains` that no other run on the host holds, discovery on the loopback, writing to a
    scratch directory whose files it returns; stopped with SIGINT, as at its own Ctrl-C,
    once `stop` is set. None if stopped before it started."""
    with claimed_domain(domains, stop) as claim, \
            tempfile.TemporaryDirectory(prefix="pidoc_compare_") as scratch:
        if claim is None:
            return None
        domain = claim.domain
        log = Path(scratch) / run_dir / "run.log"
        log.parent.mkdir(parents=True)
        # static peers would take discovery off this host
        env = {**{name: value for name, value in os.environ.items()
                  if name != "ROS_STATIC_PEERS"}, "ROS_DOMAIN_ID": str(domain),
               "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1"}
        child = Child(run_dir, _row_command(arguments, domain, Path(scratch)), log)
        with open(log, "w") as output:
            # a session of its own, without processes.start's preexec_fn: a worker has
            # threads, and Python code between fork and exec may deadlock there. It holds
            # the claim too, so that a run which outlives its worker keeps its domain
            child.process = subprocess.Popen(child.command, env=env, stdin=subprocess.DEVNULL,
                                             stdout=output, stderr=subprocess.STDOUT,
                                             start_new_session=True, pass_fds=(claim.lock,))
        try:
            interrupted = False
            while child.process.poll() is None:
                if stop.is_set() and not interrupted:
                    child.process.send_signal(signal.SIGINT)
                    interrupted = True
                time.sleep(POLL_S)
        finally:
            stop_all([child])                # nothing to do once it has exited by itself
        return HostRun(child.process.returncode,
                       {str(path.relative_to(scratch)): path.read_bytes()
                        for path in Path(scratch).rglob("*") if path.is_file()})


class Claim(NamedTuple):
    domain: int
    lock: int                        # the file descriptor that holds it


@contextmanager
def claimed_domain(domains: range, stop) -> Iterator[Claim | None]:
    """The first domain of `domains` that no run on this host holds, held until the block
    ends (and by the processes that inherit the lock), or None if `stop` is set first. A
    claim is an exclusive flock on the domain's lock file, which the kernel drops once no
    process has the file open, however they end; every run on a host, in any worker process
    or thread, of any command, asks the same files."""
    DOMAIN_LOCKS.mkdir(exist_ok=True)
    while not stop.is_set():
        for domain in domains:
            lock = open(DOMAIN_LOCKS / f"compare_domain{domain}.lock", "w")
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                lock.close()
                continue
            with lock:
                yield Claim(domain, lock.fileno())
            return
        time.sleep(POLL_S)
    yield None


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    rows = _check(parser, args)
    check_security(parser)
    if args.scheduler is None:
        base_domain = checked_domain(parser, args.domain_id, 101)
    elif args.domain_id is not None:
        check_domain(parser, args.domain_id, "--domain-id")
    check_output_directory(parser, "--output-dir", args.output_dir, COMPARE_RUN)
    if args.run_row is not None:
        return run_row(ROWS[args.run_row], args)
    runs = [(row, seed) for row in rows
            for seed in (range(args.seeds) if row.seeded else (0,))]
    plan = f"pidoc-compare: {len(rows)} rows in {len(runs)} runs ({args.seeds} seeds of each " \
           f"row with a network)"
    started = time.monotonic()
    if args.scheduler is None:
        print(f"{plan}, {args.jobs} at a time from ROS domain {base_domain}; results in "
              f"{args.output_dir}", flush=True)
        stopping = stop_on_signals()
        codes = run_rows(runs, args, base_domain, stopping)
    else:
        try:
            cluster, domains = connected(args)       # Ctrl-C here (no workers yet) raises
        except ClusterError as error:
            parser.error(f"--scheduler {args.scheduler}: {error}")
        with cluster:
            print(f"{plan}, on {cluster.description()}, on ROS domains {domains[0]} to "
                  f"{domains[-1]} of each host; results in {args.output_dir}", flush=True)
            stopping = stop_on_signals()
            codes = run_rows_on_cluster(runs, args, cluster, domains, stopping)
    elapsed = time.monotonic() - started
    results = {row.name: [_result(row, seed, args.output_dir) for seed in
                          sorted(seed for name, seed in codes if name == row.name)]
               for row in rows if any(name == row.name for name, _ in codes)}
    text = tables_text(rows, results)
    print("\n" + text)
    command = "pidoc-compare " + " ".join(argv if argv is not None else sys.argv[1:])
    write_whole(args.output_dir / "table.md", lambda path: path.write_text(
        f"`{command.strip()}`, {elapsed:.0f} s\n\n{text}\n"))
    write_whole(args.output_dir / "comparison.json", lambda path: path.write_text(
        to_json({"command": command.strip(), "wall_s": elapsed, "rows": results})))
    write_figure(args.output_dir / "comparison.png", rows, results, args.output_dir)
    failed = [_run_name(ROWS[name], seed) for (name, seed), code in codes.items()
              if code != ExitCode.OK and not (stopping.is_set() and
                                              code == ExitCode.INTERRUPTED)]
    print(f"\n{len(codes)} runs in {elapsed:.1f} s"
          + (f"; failed: {', '.join(failed)}" if failed else "")
          + f"; tables, figure and logs in {args.output_dir}")
    if stopping.is_set():
        return ExitCode.INTERRUPTED
    return ExitCode.OK if not failed and len(codes) == len(runs) else ExitCode.FAILED


def _result(row: Row, seed: int, out: Path) -> dict:
    path = _run_dir(out, row, seed) / "result.json"
    if not path.exists():
        return {"row": row.name, "label": row.label, "seed": seed,
                "outcome": "no result written", "episodes": [], "windows": [], "models": {}}
    return from_json(path.read_text())


if __name__ == "__main__":
    sys.exit(main())
