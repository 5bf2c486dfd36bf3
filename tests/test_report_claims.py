"""Characterization of report.findings: the same inputs must give the same findings, word for word.

Three synthetic sweeps, "good", "partial" and "bad". Between them every claim comes out reproduced
and not reproduced, and each claim whose logic has a "partly" comes out partly reproduced (the
mu = 5 structure instance excepted: its mu = 1 twin covers that branch). EXPECTED was recorded
from the inline findings() before it became a registry of claims.
"""
import math

import numpy as np
import pytest

from pidoc_ros.paper.report import CLAIMS, Finding, findings

LAM = 2.0


def runs(metrics_by_row: dict[str, list[dict]]) -> dict[str, list[dict]]:
    """results[experiment]: one stored run per metrics dict, keyed by row."""
    return {row: [{"metrics": m} for m in ms] for row, ms in metrics_by_row.items()}


def ring(early_offset: float, late_offset: float) -> dict[str, np.ndarray]:
    """A phase portrait whose radius is Lam + early_offset over the first third, then
    Lam + late_offset: the shape the initial-position claim judges."""
    t = np.linspace(0.0, 9.0, 91)
    radius = np.where(t < 3.0, LAM + early_offset, LAM + late_offset)
    return {"t": t, "x": radius * np.cos(t), "x_dot": -radius * np.sin(t)}


def fitted(offset: float) -> dict[str, np.ndarray]:
    """A lam = 0 run whose x sits `offset` above its (scaled) plant data."""
    t = np.linspace(0.0, 6.0, 61)
    return {"t": t, "x": np.sin(t) + offset, "x_data": np.sin(t)}


def table(pairs: list[tuple[float, float]]) -> list[dict]:
    return [{"paper |E|": paper, "our |E|, paper's x_ref": ours} for paper, ours in pairs]


def benchmark(radius, lag, rmse_x):
    return {"radius_mean": radius, "phase_lag_s": lag, "amplitude": 2.1, "rmse_xddot": 0.02,
            "period_s": 6.5, "rmse_x": rmse_x}


def sweep(quality: str) -> tuple[dict, dict, dict]:
    """(results, arrays, tables) of a sweep whose claims hold fully, partly or not at all."""
    rmse_by_lam = {"good": [0.5, 1.5, 2.0, 2.5, 3.0], "partial": [0.5, 1.5, 1.2, 2.5, 3.0],
                   "bad": [3.0, 2.5, 2.0, 1.5, 0.5]}[quality]
    radius, lag = {"good": (2.05, 0.3), "partial": (2.1, 0.05), "bad": (2.5, 0.5)}[quality]
    amplitude = runs({str(lam): [{"rmse_x": v}] for lam, v in enumerate(rmse_by_lam, 1)})
    amplitude["2"] = [{"metrics": benchmark(radius, lag, rmse_by_lam[1])}]
    amplitude["3"] = [{"metrics": {"rmse_x": rmse_by_lam[2] - 0.1}},
                      {"metrics": {"rmse_x": rmse_by_lam[2] + 0.1}}]
    mu = {"good": ((2.0, 0.1), (2.2, 0.3), (2.5, 0.5)),
          "partial": ((2.0, 0.6), (2.2, 0.3), (2.5, 0.5)),
          "bad": ((2.4, 0.1), (2.2, 0.3), (2.1, 0.5))}[quality]
    structure_radii = {"good": (2.0, 2.02, 2.05), "partial": (2.0, 2.02, 3.0),
                       "bad": (1.0, 2.0, 3.0)}[quality]
    lambda_amplitudes = {"good": (5e-4, 1e-4), "partial": (0.05, 1e-4),
                         "bad": (0.5, 1e-4)}[quality]
    near_rows = {"good": 5, "partial": 3, "bad": 1}[quality]
    results = {
        "amplitude": amplitude,
        "mu": {**runs({row: [{"radius_mean": r, "rmse_x": e}]
                       for row, (r, e) in zip(("1", "5", "9"), mu)}), "3": []},
        "structure": runs({row: [{"radius_mean": r, "rmse_x": 0.7 * r}]
                           for row, r in zip(("3x30", "5x30", "9x30"), structure_radii)}),
        "structure_mu5": runs({row: [{"radius_mean": r, "rmse_x": 1.4}]
                               for row, r in zip(("3x30", "9x30"), structure_radii[1:])}),
        "lambda": runs({row: [{"amplitude": a}] for row, a in
                        zip(("0", "1", "1e3", "inf"), (1.9, 2.0, *lambda_amplitudes))}),
    }
    late_offset = {"good": 0.05, "partial": 0.15, "bad": 0.3}[quality]
    arrays = {"initial": {"(1,0)": ring(0.5, 0.5), "(3,0)": ring(0.8, late_offset),
                          "(0,3)": ring(-0.6, -late_offset)},
              "lambda": {} if quality == "partial" else
              {"0": fitted(0.01 if quality == "good" else 0.1)}}
    printed = [(2.2e-4, 2.2e-4 * (1.1 if i < near_rows else 1.5)) for i in range(5)]
    tables = {"amplitude": table(printed[:3] + [(2.2e-4, math.nan)]), "mu": table(printed[3:])}
    return results, arrays, tables


EXPECTED = {
    "good": [
        (
            "The benchmark's controlled phase portrait converges to the circle of radius Lam, "
            "with a phase lag and a noisy x''.",
            "reproduced",
            "Mean radius 2.050 (Lam = 2), amplitude 2.100, phase lag 0.30 s. x'' is smooth here: "
            "our plant data are noise-free (noise = 0), where the authors' stored data sets carry "
            "multiplicative noise; rmse of x'' against -2 sin t is 0.020. What the phase portrait "
            "hides: the period is 6.500 s, not 2 pi = 6.283 s (the free plant's is ~6.66 s), so "
            "the trajectory drifts against 2 sin t and its rmse_x 1.500 is no better than x = 0 "
            "would score (2 / sqrt 2 = 1.414).",
            "figures/amplitude.png, row Lam = 2",
        ),
        (
            "A higher Lam gives a larger mismatch.",
            "reproduced",
            "rmse_x by Lam = 1: 0.500, 2: 1.500, 3: 2.000, 4: 2.500, 5: 3.000; relative to Lam: "
            "0.500, 0.750, 0.667, 0.625, 0.600.",
            "figures/amplitude.png",
        ),
        (
            "Far initial points disturb the start only.",
            "reproduced",
            "I = (1,0): mean |radius - Lam| 0.500 over the first third, 0.500 after; I = (3,0): "
            "mean |radius - Lam| 0.800 over the first third, 0.050 after; I = (0,3): mean |radius "
            "- Lam| 0.600 over the first third, 0.050 after.",
            "figures/initial.png",
        ),
        (
            'A higher mu degrades control ("vortex" lobes near x ~ 1.2 for mu = 5).',
            "reproduced",
            "radius by mu = 1: 2.000, 5: 2.200, 9: 2.500; rmse_x = 1: 0.100, 5: 0.300, 9: 0.500. "
            "The lobes are to be judged on the mu = 5 phase portrait.",
            "figures/mu.png",
        ),
        (
            "The network structure matters little (mu = 1).",
            "reproduced",
            "radius by structure = 3x30: 2.000, 5x30: 2.020, 9x30: 2.050 (spread 2% of the "
            "median; 3 of 3 within 5% of it); rmse_x spread 2%.",
            "figures/structure.png",
        ),
        (
            "The network structure matters little (mu = 5).",
            "reproduced",
            "radius by structure = 3x30: 2.020, 9x30: 2.050 (spread 1% of the median; 2 of 2 "
            "within 5% of it); rmse_x spread 0%.",
            "figures/structure_mu5.png",
        ),
        (
            "lam = 1e3 and inf collapse the trajectory to ~1e-4.",
            "reproduced",
            "amplitude lam = 1e3: 5.00e-04, lam = inf: 1.00e-04 (x = 0 minimises MSE_D alone: x'' "
            "+ x = 0 fixes the frequency, not the amplitude).",
            "figures/lambda.png",
        ),
        (
            "lam = 0 is plain curve fitting of the (scaled) plant data.",
            "reproduced",
            "rms of x - (Lam / 2) x_data = 0.0100.",
            "figures/lambda.png, row lam = 0",
        ),
        (
            "The printed errors |E| ~ 2.2e-4 (the paper's measure of control quality).",
            "reproduced",
            "5 of 5 rows within 20% of the paper's value with its real formula mean |x - x_ref| / "
            "Lam / N and the x_ref each table used (Lam sin t or Lam cos t). That formula scores "
            "x = 0 at 2.13e-4, better than the benchmark: it does not measure control.",
            "tables/*.md",
        ),
    ],
    "partial": [
        (
            "The benchmark's controlled phase portrait converges to the circle of radius Lam, "
            "with a phase lag and a noisy x''.",
            "partly reproduced",
            "Mean radius 2.100 (Lam = 2), amplitude 2.100, phase lag 0.05 s. x'' is smooth here: "
            "our plant data are noise-free (noise = 0), where the authors' stored data sets carry "
            "multiplicative noise; rmse of x'' against -2 sin t is 0.020. What the phase portrait "
            "hides: the period is 6.500 s, not 2 pi = 6.283 s (the free plant's is ~6.66 s), so "
            "the trajectory drifts against 2 sin t and its rmse_x 1.500 is no better than x = 0 "
            "would score (2 / sqrt 2 = 1.414).",
            "figures/amplitude.png, row Lam = 2",
        ),
        (
            "A higher Lam gives a larger mismatch.",
            "partly reproduced",
            "rmse_x by Lam = 1: 0.500, 2: 1.500, 3: 1.200, 4: 2.500, 5: 3.000; relative to Lam: "
            "0.500, 0.750, 0.400, 0.625, 0.600.",
            "figures/amplitude.png",
        ),
        (
            "Far initial points disturb the start only.",
            "reproduced",
            "I = (1,0): mean |radius - Lam| 0.500 over the first third, 0.500 after; I = (3,0): "
            "mean |radius - Lam| 0.800 over the first third, 0.150 after; I = (0,3): mean |radius "
            "- Lam| 0.600 over the first third, 0.150 after.",
            "figures/initial.png",
        ),
        (
            'A higher mu degrades control ("vortex" lobes near x ~ 1.2 for mu = 5).',
            "partly reproduced",
            "radius by mu = 1: 2.000, 5: 2.200, 9: 2.500; rmse_x = 1: 0.600, 5: 0.300, 9: 0.500. "
            "The lobes are to be judged on the mu = 5 phase portrait.",
            "figures/mu.png",
        ),
        (
            "The network structure matters little (mu = 1).",
            "partly reproduced",
            "radius by structure = 3x30: 2.000, 5x30: 2.020, 9x30: 3.000 (spread 50% of the "
            "median; 2 of 3 within 5% of it); rmse_x spread 50%.",
            "figures/structure.png",
        ),
        (
            "The network structure matters little (mu = 5).",
            "not reproduced",
            "radius by structure = 3x30: 2.020, 9x30: 3.000 (spread 39% of the median; 0 of 2 "
            "within 5% of it); rmse_x spread 0%.",
            "figures/structure_mu5.png",
        ),
        (
            "lam = 1e3 and inf collapse the trajectory to ~1e-4.",
            "partly reproduced",
            "amplitude lam = 1e3: 5.00e-02, lam = inf: 1.00e-04 (x = 0 minimises MSE_D alone: x'' "
            "+ x = 0 fixes the frequency, not the amplitude).",
            "figures/lambda.png",
        ),
        (
            "The printed errors |E| ~ 2.2e-4 (the paper's measure of control quality).",
            "partly reproduced",
            "3 of 5 rows within 20% of the paper's value with its real formula mean |x - x_ref| / "
            "Lam / N and the x_ref each table used (Lam sin t or Lam cos t). That formula scores "
            "x = 0 at 2.13e-4, better than the benchmark: it does not measure control.",
            "tables/*.md",
        ),
    ],
    "bad": [
        (
            "The benchmark's controlled phase portrait converges to the circle of radius Lam, "
            "with a phase lag and a noisy x''.",
            "not reproduced",
            "Mean radius 2.500 (Lam = 2), amplitude 2.100, phase lag 0.50 s. x'' is smooth here: "
            "our plant data are noise-free (noise = 0), where the authors' stored data sets carry "
            "multiplicative noise; rmse of x'' against -2 sin t is 0.020. What the phase portrait "
            "hides: the period is 6.500 s, not 2 pi = 6.283 s (the free plant's is ~6.66 s), so "
            "the trajectory drifts against 2 sin t and its rmse_x 2.500 is no better than x = 0 "
            "would score (2 / sqrt 2 = 1.414).",
            "figures/amplitude.png, row Lam = 2",
        ),
        (
            "A higher Lam gives a larger mismatch.",
            "not reproduced",
            "rmse_x by Lam = 1: 3.000, 2: 2.500, 3: 2.000, 4: 1.500, 5: 0.500; relative to Lam: "
            "3.000, 1.250, 0.667, 0.375, 0.100.",
            "figures/amplitude.png",
        ),
        (
            "Far initial points disturb the start only.",
            "not reproduced",
            "I = (1,0): mean |radius - Lam| 0.500 over the first third, 0.500 after; I = (3,0): "
            "mean |radius - Lam| 0.800 over the first third, 0.300 after; I = (0,3): mean |radius "
            "- Lam| 0.600 over the first third, 0.300 after.",
            "figures/initial.png",
        ),
        (
            'A higher mu degrades control ("vortex" lobes near x ~ 1.2 for mu = 5).',
            "not reproduced",
            "radius by mu = 1: 2.400, 5: 2.200, 9: 2.100; rmse_x = 1: 0.100, 5: 0.300, 9: 0.500. "
            "The lobes are to be judged on the mu = 5 phase portrait.",
            "figures/mu.png",
        ),
        (
            "The network structure matters little (mu = 1).",
            "not reproduced",
            "radius by structure = 3x30: 1.000, 5x30: 2.000, 9x30: 3.000 (spread 100% of the "
            "median; 1 of 3 within 5% of it); rmse_x spread 100%.",
            "figures/structure.png",
        ),
        (
            "The network structure matters little (mu = 5).",
            "not reproduced",
            "radius by structure = 3x30: 2.000, 9x30: 3.000 (spread 40% of the median; 0 of 2 "
            "within 5% of it); rmse_x spread 0%.",
            "figures/structure_mu5.png",
        ),
        (
            "lam = 1e3 and inf collapse the trajectory to ~1e-4.",
            "not reproduced",
            "amplitude lam = 1e3: 5.00e-01, lam = inf: 1.00e-04 (x = 0 minimises MSE_D alone: x'' "
            "+ x = 0 fixes the frequency, not the amplitude).",
            "figures/lambda.png",
        ),
        (
            "lam = 0 is plain curve fitting of the (scaled) plant data.",
            "not reproduced",
            "rms of x - (Lam / 2) x_data = 0.1000.",
            "figures/lambda.png, row lam = 0",
        ),
        (
            "The printed errors |E| ~ 2.2e-4 (the paper's measure of control quality).",
            "not reproduced",
            "1 of 5 rows within 20% of the paper's value with its real formula mean |x - x_ref| / "
            "Lam / N and the x_ref each table used (Lam sin t or Lam cos t). That formula scores "
            "x = 0 at 2.13e-4, better than the benchmark: it does not measure control.",
            "tables/*.md",
        ),
    ],
}


@pytest.mark.parametrize("quality", EXPECTED)
def test_findings_match_the_recorded_output(quality):
    got = findings(*sweep(quality))
    assert got == EXPECTED[quality]
    assert all(isinstance(finding, Finding) for finding in got)


def test_the_sweeps_cover_every_verdict():
    verdicts = {verdict for recorded in EXPECTED.values() for _, verdict, _, _ in recorded}
    assert verdicts == {"reproduced", "partly reproduced", "not reproduced"}


def test_no_experiment_gives_no_finding():
    assert findings({}, {}, {}) == []
    assert all(claim.check({}, {}, {}) is None for claim in CLAIMS)


@pytest.mark.parametrize("experiment", ["amplitude", "initial", "mu", "structure",
                                        "structure_mu5", "lambda"])
def test_a_missing_experiment_drops_only_its_findings(experiment):
    results, arrays, tables = sweep("good")
    results.pop(experiment, None)
    arrays.pop(experiment, None)
    kept = [f for f in EXPECTED["good"] if not f[3].startswith(f"figures/{experiment}.png")]
    assert findings(results, arrays, tables) == kept


def test_missing_tables_drop_the_printed_error_finding():
    results, arrays, _ = sweep("good")
    assert findings(results, arrays, {}) == [f for f in EXPECTED["good"] if f[3] != "tables/*.md"]


def test_a_benchmark_row_without_runs_keeps_the_amplitude_trend():
    results, arrays, tables = sweep("good")
    results["amplitude"]["2"] = []
    got = findings(results, arrays, tables)
    assert [f.claim for f in got] == [f[0] for f in EXPECTED["good"][1:]]
    assert got[0].evidence == ("rmse_x by Lam = 1: 0.500, 3: 2.000, 4: 2.500, 5: 3.000; "
                               "relative to Lam: 0.500, 0.667, 0.625, 0.600.")
