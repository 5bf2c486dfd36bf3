"""pidoc-reproduce on a tiny budget: tables, figures, report, resuming, failures."""
import csv
import math
import re
from pathlib import Path

import pytest

from pidoc_ros.cli.reproduce import main
from pidoc_ros.core.config import PidocConfig
from pidoc_ros.paper.experiments import EXPERIMENTS, experiment_configs, paper_tables
from pidoc_ros.paper.sweep import load_result, planned_runs, run_key, sweep

PAPER_MD = Path(__file__).resolve().parent.parent.parent / "shared" / "PAPER.md"
TINY = ["--max-iter", "3", "--jobs", "2"]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "not" / "yet"     # --out is created
    assert main(TINY + ["--out", str(out)]) == 0
    return out


def test_every_experiment_gets_tables_figures_and_the_report(swept):
    for name in EXPERIMENTS:
        text = (swept / "tables" / f"{name}.md").read_text()
        assert text.count("\n") == 2 + len(EXPERIMENTS[name]["rows"])
        with open(swept / "tables" / f"{name}.csv") as handle:
            rows = list(csv.DictReader(handle))
        assert [r["row"] for r in rows] == list(EXPERIMENTS[name]["rows"])
        assert all(r["iterations"] == "3.0" for r in rows)
        assert (swept / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    report = (swept / "REPORT.md").read_text()
    assert "## Findings" in report and "lam = 1e3 and inf collapse" in report
    assert re.search(r"\*\*(reproduced|partly reproduced|not reproduced)\.\*\*", report)


def test_resuming_skips_finished_runs(swept, capsys):
    runs = sorted((swept / "runs").glob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in runs]
    assert main(TINY + ["--out", str(swept), "--experiment", "lambda"]) == 0
    assert "0 to run" in capsys.readouterr().out
    assert [p.stat().st_mtime_ns for p in runs] == stamps
    assert not list((swept / "runs").glob("*.partial.*"))


def test_benchmark_rows_are_one_run():
    cells, distinct = planned_runs(list(EXPERIMENTS), PidocConfig(), [0])
    assert len(cells) == sum(len(e["rows"]) for e in EXPERIMENTS.values()) == 29
    assert len(distinct) == 24
    benchmark = run_key(PidocConfig())
    assert sum(run_key(cfg) == benchmark for *_, cfg in cells) == 5


def test_lam_inf_keeps_only_mse_d_and_lam_zero_drops_it(swept):
    configs = experiment_configs("lambda", PidocConfig(max_iter=3, threads=1))
    infinite = load_result(swept / "runs", configs["inf"])
    zero = load_result(swept / "runs", configs["0"])
    assert infinite["config"]["lam"] == math.inf
    assert infinite["final_loss"] == pytest.approx(infinite["loss_terms"]["desired"], rel=1e-6)
    terms = zero["loss_terms"]
    assert zero["final_loss"] == pytest.approx(terms["nn"] + terms["ic"], rel=1e-6)


def test_a_failed_run_is_reported_and_the_others_go_on(tmp_path):
    good = PidocConfig(layers=1, neurons=4, max_iter=2, threads=1)
    diverging = good.replace(amplitude=1e39)          # x_D overflows float32: the loss is inf
    failures = sweep({run_key(good): good, run_key(diverging): diverging}, tmp_path, 2,
                     lambda line: None)
    assert list(failures) == [run_key(diverging)]
    assert "TrainingDiverged" in failures[run_key(diverging)]
    assert load_result(tmp_path, good) is not None
    assert load_result(tmp_path, diverging) is None


@pytest.mark.skipif(not PAPER_MD.exists(), reason="../shared/PAPER.md is not beside this checkout")
def test_paper_values_file_matches_paper_md():
    section = PAPER_MD.read_text().split("## What the paper reports")[1].split("Qualitative")[0]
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
