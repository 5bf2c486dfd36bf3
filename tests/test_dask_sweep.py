"""`--scheduler` of pidoc-reproduce and pidoc-compare on a Dask LocalCluster of two worker
processes: the same files as a local run (timings aside), the cache honoured, a failed run
reported beside the others, a stop that reaches the workers, and ROS domains that runs on one
host never share. The graphs' domains come from this test run's block (tests/conftest.py):
the local runs from + 2, the cluster's from + 4, discovery on the loopback."""
import importlib
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from pidoc_ros.cli import compare, reproduce
from pidoc_ros.core.config import PidocConfig
from pidoc_ros.core.files import from_json
from pidoc_ros.paper.cluster import Cluster
from pidoc_ros.paper.sweep import load_result, planned_runs, run_key, sweep

# what differs from run to run of the same figures: how long things took
TIMINGS = {"train_time_s", "evaluation_time_s", "wall_s", "steps_per_s", "latency_s"}
SWEEP = ["--experiment", "initial", "--max-iter", "3"]
COMPARE = ["--rows", "pidoc_paper", "--episodes", "1", "--samples", "800", "--layers", "1",
           "--neurons", "8", "--max-iter", "50", "--seeds", "2"]


def _domain(offset: int) -> str:
    return str(int(os.environ["ROS_DOMAIN_ID"]) + offset)


@pytest.fixture(scope="module")
def scheduler():
    """The address of a cluster of two single-threaded worker processes on the loopback, with
    training imported on each (as it is on a cluster's workers after their first run)."""
    from distributed import Client, LocalCluster

    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"      # the workers'
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        with Client(cluster.scheduler_address) as client:
            client.run(importlib.import_module, "pidoc_ros.core.offline")
        yield cluster.scheduler_address


def without_timings(value):
    if isinstance(value, dict):
        return {key: without_timings(item) for key, item in value.items()
                if key not in TIMINGS}
    if isinstance(value, list):
        return [without_timings(item) for item in value]
    return value


def assert_same_arrays(first, second) -> None:
    with np.load(first) as a, np.load(second) as b:
        assert a.files == b.files
        for name in a.files:
            assert np.array_equal(a[name], b[name], equal_nan=True), name


@pytest.mark.graph
def test_a_sweep_on_the_cluster_writes_what_a_local_one_does(scheduler, tmp_path, capsys):
    # the local runs as pidoc-reproduce plans them at its default --jobs (the cores, one
    # torch thread each), without its report
    jobs = os.cpu_count()
    base = reproduce.base_config(reproduce.build_parser().parse_args(
        SWEEP + ["--jobs", str(jobs)]))
    _, distinct = planned_runs(["initial"], base, [0])
    (tmp_path / "local" / "runs").mkdir(parents=True)
    assert sweep(distinct, tmp_path / "local" / "runs", jobs, io.StringIO()) == {}
    assert reproduce.main(SWEEP + ["--scheduler", scheduler,
                                   "--out", str(tmp_path / "cluster")]) == 0
    progress = capsys.readouterr().err
    assert f"3 to run on the Dask cluster at {scheduler} (2 worker threads now)" in progress
    local = sorted((tmp_path / "local" / "runs").glob("*.json"))
    assert len(local) == 3
    for path in local:
        on_cluster = tmp_path / "cluster" / "runs" / path.name
        assert without_timings(json.loads(on_cluster.read_text())) == \
            without_timings(json.loads(path.read_text()))
        assert_same_arrays(path.with_suffix(".npz"), on_cluster.with_suffix(".npz"))
    report = (tmp_path / "cluster" / "REPORT.md").read_text()
    assert f"pidoc-reproduce --experiment initial --scheduler {scheduler} --max-iter 3" in report


@pytest.mark.graph
def test_runs_done_are_not_sent_to_the_cluster(scheduler, tmp_path):
    _, distinct = planned_runs(["initial"], PidocConfig(max_iter=3, threads=1), [0])
    with Cluster(scheduler) as cluster:
        assert sweep(distinct, tmp_path, 1, io.StringIO(), cluster=cluster) == {}
        stamps = {path.name: path.stat().st_mtime_ns for path in tmp_path.iterdir()}
        missing = next(iter(distinct))
        (tmp_path / f"{missing}.json").unlink()
        stream = io.StringIO()
        assert sweep(distinct, tmp_path, 1, stream, cluster=cluster) == {}
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("3 distinct runs, 2 already done, 1 to run on the Dask cluster")
    assert len(lines) == 2 and f"[{missing}]" in lines[1]
    again = {path.name: path.stat().st_mtime_ns for path in tmp_path.iterdir()}
    assert {name for name in again if again[name] != stamps.get(name)} == {
        f"{missing}.json", f"{missing}.npz"}


@pytest.mark.graph
def test_a_failed_run_on_the_cluster_is_reported_and_the_others_go_on(scheduler, tmp_path):
    good = PidocConfig(layers=1, neurons=4, max_iter=2, threads=1)
    diverging = good.replace(amplitude=1e39)          # x_D overflows float32: the loss is inf
    with Cluster(scheduler) as cluster:
        failures = sweep({run_key(good): good, run_key(diverging): diverging}, tmp_path, 1,
                         io.StringIO(), cluster=cluster)
    assert list(failures) == [run_key(diverging)]
    assert "TrainingDiverged" in failures[run_key(diverging)]
    assert load_result(tmp_path, good) is not None
    assert load_result(tmp_path, diverging) is None


@pytest.mark.graph
def test_a_stop_reaches_a_training_on_its_worker(scheduler):
    from pidoc_ros.paper.sweep import execute

    endless = PidocConfig(max_iter=200_000, ftol=0.0, gtol=0.0, threads=1)
    ended = []
    with Cluster(scheduler) as cluster:
        cluster.run(execute, [{"endless": (endless.to_dict(),)}],
                    lambda key, files, failure: ended.append((key, files, failure)),
                    stop=lambda: True)
    ((key, files, failure),) = ended
    assert key == "endless" and files is None and failure.startswith("RunStopped")


@pytest.mark.graph
def test_ctrl_c_stops_the_runs_on_the_workers_too(scheduler, tmp_path):
    """SIGINT to the command's process group, as a terminal sends it, once its runs are on
    the workers: it ends with 130, every run file there is whole, and the workers are free
    again long before a run could have ended (a run of this experiment trains for 45 s or
    more on 2 cores, and a training left going would hold its worker's only thread)."""
    from distributed import Client

    command = subprocess.Popen([sys.executable, "-m", "pidoc_ros.cli.reproduce",
                                "--experiment", "lambda", "--scheduler", scheduler,
                                "--out", str(tmp_path)], stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    try:
        assert "to run on the Dask cluster" in command.stderr.readline()
        with Client(scheduler) as client:
            deadline = time.monotonic() + 30
            while not all(client.processing().values()):     # a run on every worker
                assert time.monotonic() < deadline, "the runs never reached the workers"
                time.sleep(0.05)
        os.killpg(command.pid, signal.SIGINT)
        assert command.wait(timeout=15) == 130
    finally:
        command.kill()
        command.wait()
    assert "interrupted" in command.stderr.read()
    runs = tmp_path / "runs"
    assert {path.stem for path in runs.glob("*.json")} == {path.stem for path in
                                                          runs.glob("*.npz")}
    assert not list(runs.glob(".*"))
    with Client(scheduler) as client:
        workers = list(client.nthreads())
        for worker in workers:
            assert client.submit(os.getpid, workers=[worker], pure=False).result(timeout=20)


def _compare(arguments: list[str]) -> str:
    """pidoc-compare as its own process, as a user runs it (it takes SIGINT for itself)."""
    done = subprocess.run([sys.executable, "-m", "pidoc_ros.cli.compare", *COMPARE,
                           *arguments], capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


@pytest.mark.graph
def test_compare_on_the_cluster_gives_the_figures_of_a_local_run(scheduler, tmp_path):
    _compare(["--jobs", "2", "--domain-id", _domain(2), "--output-dir", str(tmp_path / "local")])
    shown = _compare(["--scheduler", scheduler, "--domain-id", _domain(4),
                      "--output-dir", str(tmp_path / "cluster")])
    assert f"on ROS domains {_domain(4)} to {int(_domain(4)) + 1} of each host" in shown
    local, on_cluster = (from_json((tmp_path / where / "comparison.json").read_text())["rows"]
                         for where in ("local", "cluster"))
    assert [run["seed"] for run in on_cluster["pidoc_paper"]] == [0, 1]
    assert all(run["outcome"] == "done" for run in on_cluster["pidoc_paper"])
    assert without_timings(on_cluster) == without_timings(local)
    for run in local["pidoc_paper"]:
        assert_same_arrays(tmp_path / "local" / run["directory"] / "episodes.npz",
                           tmp_path / "cluster" / run["directory"] / "episodes.npz")
        logs = tmp_path / "cluster" / run["directory"] / "logs"
        assert {path.name for path in logs.iterdir()} >= {"pidoc.log", "vdp_sim.log"}


class Never:
    def is_set(self) -> bool:
        return False


def test_runs_on_one_host_never_share_a_domain():
    """Two claims in threads of one process (as two tasks of one worker) get two domains;
    a third waits until one is given back."""
    domains = range(int(_domain(4)), int(_domain(6)))
    third = []

    def claim_a_third():
        with compare.claimed_domain(domains, Never()) as claim:
            third.append(claim.domain)

    waiting = threading.Thread(target=claim_a_third, daemon=True)
    with compare.claimed_domain(domains, Never()) as first:
        with compare.claimed_domain(domains, Never()) as second:
            assert (first.domain, second.domain) == tuple(domains)
            waiting.start()
            waiting.join(timeout=1.0)
            assert third == []
        waiting.join(timeout=5.0)
        assert third == [second.domain]


class SetAfter:
    """A stop flag that is set from its n-th question on."""

    def __init__(self, questions: int):
        self.left = questions

    def is_set(self) -> bool:
        self.left -= 1
        return self.left < 0


@pytest.mark.graph
def test_a_run_that_outlives_its_task_keeps_its_domain():
    """The run's process inherits the claim: a graph left by a dead worker keeps its domain
    until it ends."""
    domains = range(int(_domain(4)), int(_domain(5)))
    with compare.claimed_domain(domains, Never()) as claim:
        child = subprocess.Popen(["sleep", "60"], pass_fds=(claim.lock,))
    try:
        with compare.claimed_domain(domains, SetAfter(3)) as taken:
            assert taken is None
    finally:
        child.kill()
        child.wait()
    with compare.claimed_domain(domains, Never()) as claim:
        assert claim.domain == domains[0]


def test_the_optimizer_reaches_the_runs_settings_and_pidocs_parameters():
    args = reproduce.build_parser().parse_args(["--optimizer", "lbfgs", "--jobs", "1"])
    assert reproduce.base_config(args).optimizer == "lbfgs"
    assert "--optimizer lbfgs" in reproduce.command_line(args)
    args = compare.build_parser().parse_args(["--optimizer", "lbfgs"])
    for row in ("pidoc_paper", "mismatch_pinn"):
        assert compare.loop_spec(compare.ROWS[row], args).pidoc["optimizer"] == "lbfgs"
    arguments = compare._row_arguments(compare.ROWS["pidoc_paper"], 0, args)
    assert arguments[arguments.index("--optimizer") + 1] == "lbfgs"


@pytest.mark.parametrize("module", [reproduce, compare])
def test_jobs_are_refused_beside_a_scheduler(module, capsys):
    with pytest.raises(SystemExit) as stopped:
        module.main(["--scheduler", "tcp://127.0.0.1:1", "--jobs", "2"])
    assert stopped.value.code == 2
    assert "--jobs is for runs on this machine" in capsys.readouterr().err
