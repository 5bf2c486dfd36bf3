"""`pidoc-identify`'s deterministic figures as docs/identification.md prints them: every cell
of the textbook estimators in the accuracy tables, and every row of the adaptive table but the
network's (whose figures depend on the CPU), recomputed here and compared digit for digit."""
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pidoc_ros.cli import identify
from pidoc_ros.core.identification import BASELINES

PAGE = Path(__file__).parents[1] / "docs" / "identification.md"
SEEDS = range(10, 15)


def tables_in(text: str) -> dict[str, list[dict[str, str]]]:
    """The tables under `####` headings: heading -> rows, each header -> cell."""
    found, heading, header = {}, None, None
    for line in text.splitlines():
        if line.startswith("#### "):
            heading, header = line[5:], None
        elif heading and line.startswith("|") and not line.startswith("|---"):
            cells = [cell.strip() for cell in line.strip("|").split("|")]
            if header is None:
                header = cells
                found[heading] = []
            else:
                found[heading].append(dict(zip(header, cells)))
        elif not line.strip() and header is not None:
            heading, header = None, None
    return found


def page_tables() -> dict[str, list[dict[str, str]]]:
    return tables_in(PAGE.read_text())


def computed_tables(lines: list[str]) -> dict[str, list[dict[str, str]]]:
    return tables_in("\n".join(lines))


@pytest.fixture(scope="module")
def accuracy() -> list[dict]:
    return [identify.case_result(identify.Case(plant, channels, noise, samples, seed),
                                 BASELINES)
            for plant in identify.PLANTS for samples in identify.WINDOWS
            for channels in ("charge_and_current", "charge") for noise in identify.NOISE_OF_LAM
            for seed in SEEDS]


def test_every_textbook_cell_of_the_accuracy_tables_is_the_pages(accuracy):
    page = page_tables()
    computed = computed_tables(identify.accuracy_lines(accuracy, BASELINES))
    assert len(computed) == 4
    for heading, rows in computed.items():
        assert len(page[heading]) == len(rows) == 8, heading
        for ours, theirs in zip(rows, page[heading]):
            assert ours == {key: theirs[key] for key in ours}, heading


def test_output_errors_one_sigma_holds_the_true_mu_as_the_page_says(accuracy):
    (row,) = [r for r in computed_tables(identify.cost_lines(accuracy, BASELINES))[
        "Cost and stated uncertainty"] if r["estimator"] == "output error"]
    page = next(r for r in page_tables()["Cost and stated uncertainty"]
                if r["estimator"] == "output error")
    assert row["one sigma holds mu"] == page["one sigma holds mu"]
    held, stated = map(int, row["one sigma holds mu"].split("/"))
    assert 0.55 <= held / stated <= 0.8


@pytest.mark.parametrize("channels", ["charge_and_current", "charge"])
def test_over_50_seeds_output_errors_one_sigma_holds_mu_in_55_to_80_percent(channels):
    """At 5% of Lam on the controlled loop: the figures of docs/identification.md."""
    held = 0
    for seed in range(100, 150):
        found = identify.case_result(identify.Case("controlled loop", channels, 0.05, 3000,
                                                   seed), ("output_error",))
        estimate = found["estimates"]["output_error"]
        held += abs(estimate["mu"] - identify.PLANT_MU) <= estimate["standard_error"]
    assert held == {"charge_and_current": 35, "charge": 33}[channels]


def test_every_adaptive_row_but_the_networks_is_the_pages():
    sources = ("parameter", *BASELINES, identify.ORACLE)
    results = [identify.adaptive_result(row, source) for row in identify.ADAPTIVE_ROWS
               for source in sources]
    (computed,) = computed_tables(identify.adaptive_lines(results)).values()
    page = [row for row in page_tables()[
        "The controller's mu from each estimator, window by window"]
        if row["mu_source"] != "pinn"]
    assert computed == page


def test_output_error_lands_within_5_percent_of_the_oracle_where_the_page_says():
    """Every window of the mismatch row; after a drift, from the first window whose model
    was identified on the new plant alone and had a window to settle."""
    for row, settled_from in zip(identify.ADAPTIVE_ROWS, (0, 5, 5)):
        ours, oracle = (identify.adaptive_result(row, source)["windows"]
                        for source in ("output_error", identify.ORACLE))
        ratios = [a["true_plant_rmse_x"] / b["true_plant_rmse_x"] for a, b in zip(ours, oracle)
                  if math.isfinite(b["true_plant_rmse_x"])]
        assert all(abs(r - 1) < 0.05 for r in ratios[settled_from:]), (row.name, ratios)


@pytest.mark.graph
def test_bad_flags_are_one_line_and_exit_2(tmp_path):
    for flags, message in ((["--estimators", "kalman"], "--estimators: "),
                           (["--tables", "speed"], "--tables must be"),
                           (["--seeds", "0"], "--seeds must be >= 1"),
                           (["--output-dir", "/proc/nope"], "--output-dir /proc/nope: ")):
        done = subprocess.run([sys.executable, "-m", "pidoc_ros.cli.identify", *flags],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and re.search(re.escape(message), done.stderr), flags
        assert len(done.stderr.strip().splitlines()) == 1, done.stderr


@pytest.mark.graph
def test_the_command_writes_its_table_and_results(tmp_path, capsys):
    assert identify.main(["--tables", "adaptive", "--estimators", "output_error", "--jobs", "1",
                          "--output-dir", str(tmp_path)]) == 0
    table = (tmp_path / "table.md").read_text()
    assert table in capsys.readouterr().out
    (rows,) = tables_in(table).values()
    # windows of 1000: 3 of the mismatch, 6 of each drift; parameter, output error, oracle
    assert len(rows) == (3 + 6 + 6) * 3
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["accuracy"] == [] and {r["source"] for r in results["adaptive"]} == {
        "parameter", "output_error", identify.ORACLE}
