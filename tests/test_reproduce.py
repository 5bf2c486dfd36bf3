"""pidoc-reproduce on a tiny budget: tables, figures, report, resuming, progress, failures."""
import csv
import io
import math
import re
from pathlib import Path

import pytest

from pidoc_ros.cli.reproduce import main
from pidoc_ros.core.config import PidocConfig
from pidoc_ros.paper.experiments import EXPERIMENTS, experiment_configs, paper_tables, row_label
from pidoc_ros.paper.report import CUT_SHORT, CUT_SHORT_NOTE, write_outputs
from pidoc_ros.paper.sweep import SweepOutcome, load_result, planned_runs, run_key, sweep

PAPER_RESULTS = Path(__file__).resolve().parent.parent / "docs" / "paper_results.md"
TINY = ["--max-iter", "3", "--jobs", "2"]
VERDICT = re.compile(r"\*\*(reproduced|partly reproduced|not reproduced)\.\*\*( †)?")


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "not" / "yet"     # --out is created
    assert main(TINY + ["--out", str(out)]) == 0
    return out


@pytest.mark.graph
def test_every_experiment_gets_tables_figures_and_the_report(swept):
    report = (swept / "REPORT.md").read_text()
    for name in EXPERIMENTS:
        text = (swept / "tables" / f"{name}.md").read_text()
        table = [line for line in text.splitlines() if line.startswith("|")]
        assert len(table) == 2 + len(EXPERIMENTS[name]["rows"])
        assert text.endswith(f"\n{CUT_SHORT_NOTE}\n")        # 3 iterations: every run is cut short
        with open(swept / "tables" / f"{name}.csv") as handle:
            rows = list(csv.DictReader(handle))
        assert [r["row"] for r in rows] == list(EXPERIMENTS[name]["rows"])
        assert all(r["iterations"] == "3.0" for r in rows)
        for figure in (f"{name}.png", f"{name}_summary.png"):
            assert (swept / "figures" / figure).read_bytes()[:4] == b"\x89PNG"
            assert f"- `figures/{figure}`: " in report and f"](figures/{figure})" in report
    assert "## Findings" in report and "lam = 1e3 and inf collapse" in report
    assert VERDICT.search(report)
    assert "PAPER.md" not in report and "DESIGN.md" not in report


def test_rows_are_named_by_their_parameter_and_value():
    assert [row_label("lambda", row) for row in EXPERIMENTS["lambda"]["rows"]] == [
        "lam = 0", "lam = 1", "lam = 10", "lam = 1e3", "lam = inf"]
    assert row_label("amplitude", "2") == "Lam = 2" and row_label("mu", "5") == "mu = 5"
    assert row_label("initial", "(5,0)") == "I = (5,0)"
    assert row_label("structure_mu5", "50x30") == "50x30 network"


def report_of_tiny_lambda_runs(out: Path, max_iter: int) -> tuple[str, list[str]]:
    """REPORT.md of the lam experiment on 1x4 networks (they converge in < 500 iterations),
    and the runs' stop reasons."""
    cells, distinct = planned_runs(["lambda"], PidocConfig(layers=1, neurons=4,
                                                           max_iter=max_iter, threads=1), [0])
    (out / "runs").mkdir(parents=True)
    assert sweep(distinct, out / "runs", 2, io.StringIO()) == {}
    write_outputs(out, ["lambda"], SweepOutcome(cells, out / "runs", {}, 0.0), "test")
    reasons = [load_result(out / "runs", cfg)["stop_reason"] for cfg in distinct.values()]
    return (out / "REPORT.md").read_text(), reasons


def table_row_labels(report: str) -> list[str]:
    return [line.split("|")[1].strip() for line in report.splitlines()
            if line.startswith("| ") and not line.startswith("| row |")]


@pytest.mark.graph
def test_verdicts_and_rows_from_runs_stopped_by_max_iter_are_marked(tmp_path):
    report, reasons = report_of_tiny_lambda_runs(tmp_path, max_iter=2)
    assert set(reasons) == {"STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT"}
    verdicts = VERDICT.findall(report)
    assert len(verdicts) == 3 and all(mark == " †" for _, mark in verdicts)
    assert table_row_labels(report) == [f"{row} {CUT_SHORT}"
                                        for row in EXPERIMENTS["lambda"]["rows"]]
    assert report.count(CUT_SHORT_NOTE) == 2            # under the header and over the tables


@pytest.mark.graph
def test_verdicts_and_rows_from_converged_runs_are_not_marked(tmp_path):
    report, reasons = report_of_tiny_lambda_runs(tmp_path, max_iter=200_000)
    assert all(reason.startswith("CONVERGENCE") for reason in reasons)
    verdicts = VERDICT.findall(report)
    assert len(verdicts) == 3 and all(mark == "" for _, mark in verdicts)
    assert table_row_labels(report) == list(EXPERIMENTS["lambda"]["rows"])
    assert CUT_SHORT not in report


@pytest.mark.graph
def test_resuming_skips_finished_runs(swept, capsys):
    runs = sorted((swept / "runs").glob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in runs]
    assert main(TINY + ["--out", str(swept), "--experiment", "lambda"]) == 0
    progress = capsys.readouterr().err
    assert progress == "5 distinct runs, 5 already done, 0 to run on 2 process(es)\n"
    assert [p.stat().st_mtime_ns for p in runs] == stamps
    assert not list((swept / "runs").glob("*.partial.*"))


def test_benchmark_rows_are_one_run():
    cells, distinct = planned_runs(list(EXPERIMENTS), PidocConfig(), [0])
    assert len(cells) == sum(len(e["rows"]) for e in EXPERIMENTS.values()) == 29
    assert len(distinct) == 24
    benchmark = run_key(PidocConfig())
    assert sum(run_key(cfg) == benchmark for *_, cfg in cells) == 5


@pytest.mark.graph
def test_lam_inf_keeps_only_mse_d_and_lam_zero_drops_it(swept):
    configs = experiment_configs("lambda", PidocConfig(max_iter=3, threads=1))
    infinite = load_result(swept / "runs", configs["inf"])
    zero = load_result(swept / "runs", configs["0"])
    assert infinite["config"]["lam"] == math.inf
    assert infinite["final_loss"] == pytest.approx(infinite["loss_terms"]["desired"], rel=1e-6)
    terms = zero["loss_terms"]
    assert zero["final_loss"] == pytest.approx(terms["nn"] + terms["ic"], rel=1e-6)


@pytest.mark.graph
def test_a_failed_run_is_reported_and_the_others_go_on(tmp_path):
    good = PidocConfig(layers=1, neurons=4, max_iter=2, threads=1)
    diverging = good.replace(amplitude=1e39)          # x_D overflows float32: the loss is inf
    failures = sweep({run_key(good): good, run_key(diverging): diverging}, tmp_path, 2,
                     io.StringIO())
    assert list(failures) == [run_key(diverging)]
    assert "TrainingDiverged" in failures[run_key(diverging)]
    assert load_result(tmp_path, good) is not None
    assert load_result(tmp_path, diverging) is None


def two_tiny_runs() -> dict:
    first = PidocConfig(layers=1, neurons=4, max_iter=2, threads=1)
    return {run_key(cfg): cfg for cfg in (first, first.replace(seed=1))}


@pytest.mark.graph
def test_progress_lines_count_the_runs_found_done_and_give_an_eta(tmp_path):
    runs = two_tiny_runs()
    first_key = next(iter(runs))
    sweep({first_key: runs[first_key]}, tmp_path, 1, io.StringIO())
    stream = io.StringIO()
    assert sweep(runs, tmp_path, 1, stream) == {}
    lines = stream.getvalue().splitlines()
    assert lines[0] == "2 distinct runs, 1 already done, 1 to run on 1 process(es)"
    (second_key,) = set(runs) - {first_key}
    assert len(lines) == 2 and re.fullmatch(
        rf"run 2/2 done: 1x4 .* seed=1 \[{second_key}\] in \d+\.\d s, 2 iterations, "
        r"STOP: TOTAL NO\. OF ITERATIONS REACHED LIMIT; ETA 0 s", lines[1])


@pytest.mark.graph
def test_the_progress_bar_counts_every_run_and_keeps_the_run_lines(tmp_path):
    stream = io.StringIO()
    assert sweep(two_tiny_runs(), tmp_path, 2, stream, bar=True) == {}
    shown = stream.getvalue()
    assert "2/2" in shown and ("run/s" in shown or "s/run" in shown)
    assert shown.count("done: 1x4 ") == 2 and "ETA" not in shown


def test_paper_values_file_matches_the_table_in_docs():
    section = PAPER_RESULTS.read_text().split("## What the paper reports")[1].split("\n## ")[0]
    names = {"Lam": "amplitude", "I": "initial", "mu": "mu", "mu=1 structure": "structure",
             "mu=5 structure": "structure_mu5", "lam": "lambda"}
    expected = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and cells[0] in names:
            error = float(cells[2].split()[0])
            expected.setdefault(names[cells[0]], []).append(
                (cells[1].replace(" (benchmark)", ""), error, float(cells[3]), float(cells[4]),
                 float(cells[5])))
    stored = {name: [(e["row"], e["abs_mean_rel_error"], e["T_s"], e["L_bar"], e["T_tilde"])
                     for e in rows] for name, rows in paper_tables()["tables"].items()}
    assert stored == expected
    assert list(stored) == list(EXPERIMENTS)
    for name, rows in stored.items():
        assert [r[0] for r in rows] == list(EXPERIMENTS[name]["rows"])
    assert "Mathematics 10(3):453" in paper_tables()["source"]
