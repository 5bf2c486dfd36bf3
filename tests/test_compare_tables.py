"""pidoc-compare's tables from runs' results: medians over seeds with the min-max, one line
per failed row, the three tables apart."""
from pidoc_ros.cli import compare
from pidoc_ros.cli.compare_tables import tables_text


def run(row, seed, rmse, **more):
    episode = {"episode": 1, "plant_rmse_x": rmse, "true_plant_rmse_x": rmse / 2,
               "plant_max_abs_error": 0.1, "plant_reference_rmse_x": 0.001, "effort_rms": 1.0,
               "effort_max": 2.0, "saturations": 0, "reference_missing": 0,
               "commands_missed": 0, "steps_per_s": 1000.0}
    return {"row": row, "label": compare.ROWS[row].label, "seed": seed, "outcome": "done",
            "episodes": [episode], "windows": [], "models": {}, **more}


def test_a_seeded_row_gives_the_median_and_the_min_max():
    results = {"pidoc_paper": [run("pidoc_paper", seed, rmse) for seed, rmse in
                               enumerate((0.02, 0.06, 0.04))]}
    text = tables_text(list(compare.ROWS.values()), results, 1.5)
    line = next(line for line in text.splitlines() if "(3 seeds)" in line)
    # RMSE / Lam (Lam = 2) and on the true state: median (min-max)
    assert "| 2% (1-3) | 1% (0.5-1.5) |" in line


def test_a_failed_seed_fails_its_row_with_the_reason():
    runs = [run("pidoc_paper", 0, 0.02), {**run("pidoc_paper", 1, 0.02), "outcome": "timed out"}]
    text = tables_text(list(compare.ROWS.values()), {"pidoc_paper": runs}, 1.5)
    assert "| failed: seed 1: timed out |" in text


def test_identification_rows_compare_every_estimator_per_seed():
    def identified(seed, pinn, least_squares, weak_form, output_error):
        return run("identify_charge_5", seed, 0.0, models={"0": {
            "mu_pinn": pinn, "mu_least_squares": least_squares, "mu_weak_form": weak_form,
            "mu_output_error": output_error, "mu_output_error_standard_error": 0.0015}})
    results = {"identify_charge_5": [identified(0, 1.515, 1.35, 1.485, 1.5006),
                                     identified(1, 1.47, 1.365, 1.491, 1.4997)]}
    text = tables_text(list(compare.ROWS.values()), results, 1.5)
    assert "### Identification" in text and "### Control" not in text
    line = next(line for line in text.splitlines() if line.startswith("| charge alone, 5%"))
    # |mu_hat - mu| / mu: the network 1% and 2%, least squares 10% and 9%, the weak form 1%
    # and 0.6%, output error 0.04% and 0.02%; output error's standard error 0.1% of mu
    assert line.split(" | ")[1:] == ["1.5% (1-2)", "9.5% (9-10)", "0.8% (0.6-1)",
                                     "0.03% (0.02-0.04)", "0.1% (0.1-0.1) |"]
