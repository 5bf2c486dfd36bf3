import json
import subprocess
import sys

import numpy as np
import pytest

from pidoc_ros.cli.train import main
from pidoc_ros.core.files import why_unwritable

SMALL = ["--layers", "1", "--neurons", "6", "--max-iter", "25", "--quiet"]


def strict_json(text: str):
    """JSON as the standard has it: a bare NaN or Infinity is an error."""
    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")
    return json.loads(text, parse_constant=refuse)


def test_cli_end_to_end_writes_json_arrays_and_plot(tmp_path, capsys):
    json_path, npz_path, png_path = tmp_path / "r.json", tmp_path / "r.npz", tmp_path / "r.png"
    assert main(SMALL + ["--amplitude", "3", "--json", str(json_path), "--save", str(npz_path),
                         "--plot", str(png_path)]) == 0
    result = strict_json(json_path.read_text())
    assert set(result) == {"config", "kernel", "iterations", "evaluations", "stop_reason",
                           "train_time_s", "evaluation_time_s", "mean_loss", "final_loss",
                           "loss_terms", "metrics"}
    assert 0 < result["evaluation_time_s"] < result["train_time_s"]
    assert result["kernel"] in ("c", "torch")
    assert result["config"]["amplitude"] == 3.0 and result["config"]["layers"] == 1
    assert result["iterations"] == 25
    assert set(result["loss_terms"]) == {"nn", "ic", "desired"}
    assert set(result["metrics"]) == {
        "abs_mean_rel_error", "paper_error_as_published", "rmse_x", "rmse_xdot", "rmse_xddot",
        "amplitude", "radius_mean", "period_s", "phase_lag_s"}
    arrays = np.load(npz_path)
    for name in ("t", "x_data", "x", "x_dot", "x_ddot", "x_desired", "loss_history"):
        assert name in arrays
    assert arrays["x"].shape == (3000,) and arrays["loss_history"].shape == (26,)
    np.testing.assert_allclose(arrays["x_desired"], 3.0 * np.sin(arrays["t"]))
    png = png_path.read_bytes()
    assert png[:4] == b"\x89PNG"
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert (width, height) == (1400, 1000)          # 7 x 5 in at 200 dpi: a page's width
    assert "stopped after 25 iterations" in capsys.readouterr().out


def test_lam_inf_flag_and_no_adam_step(tmp_path):
    json_path = tmp_path / "r.json"
    assert main(SMALL + ["--lam", "inf", "--no-adam-step", "--json", str(json_path)]) == 0
    result = strict_json(json_path.read_text())
    assert result["config"]["lam"] == "inf" and result["config"]["adam_step"] is False
    assert result["final_loss"] == result["loss_terms"]["desired"]


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "pidoc_ros.cli.train", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.graph
def test_bad_values_get_one_clear_line():
    for args, expected in [(["--layers", "0"], "layers must be an integer >= 1 (got 0)"),
                           (["--reduction", "max"], "invalid choice: 'max'"),
                           (["--mu", "abc"], "invalid float value: 'abc'"),
                           (["--no-such-flag"], "unrecognized arguments")]:
        done = run_cli(*args)
        assert done.returncode == 2
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and expected in lines[0] and "Traceback" not in done.stderr


@pytest.mark.graph
def test_progress_lines_go_to_stderr():
    done = run_cli("--layers", "1", "--neurons", "6", "--max-iter", "5")
    assert done.returncode == 0
    assert "iteration" in done.stderr and "loss" in done.stderr


def test_json_dash_writes_the_result_to_stdout_with_null_for_nan(capsys):
    # 25 iterations of a 1x6 network stay near zero: no period to measure (nan)
    assert main(SMALL + ["--json", "-"]) == 0
    captured = capsys.readouterr()
    result = strict_json(captured.out)
    assert result["metrics"]["period_s"] is None
    assert "stopped after 25 iterations" in captured.err


def test_a_result_that_cannot_be_written_is_one_line_exit_1_and_printed(capsys):
    if why_unwritable("/dev/full", "file") is not None:
        pytest.skip("/dev/full cannot be opened for writing here")
    assert main(SMALL + ["--json", "/dev/full"]) == 1
    captured = capsys.readouterr()
    assert captured.err == ("pidoc-train: cannot write --json /dev/full: No space left on "
                            "device; the result follows on stdout\n")
    result = strict_json(captured.out[captured.out.index("\n{\n"):])
    assert result["iterations"] == 25 and result["config"]["layers"] == 1
