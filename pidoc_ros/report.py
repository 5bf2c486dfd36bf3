"""Tables, figures and REPORT.md of a `pidoc-reproduce` sweep, from the stored runs."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .experiments import EXPERIMENTS, paper_tables
from .metrics import paper_error_as_published

COLUMNS = [
    ("row", None), ("paper |E|", ".4e"), ("our |E| as published", ".4e"),
    ("our |E|, paper's x_ref", ".4e"),
    ("paper T (s)", ".4g"), ("our T (s)", ".3g"), ("paper L_bar", ".4g"),
    ("our L_bar", ".4g"), ("paper T_tilde", ".4g"), ("our T_tilde", ".3g"),
    ("rmse_x", ".3g"), ("rmse_x''", ".3g"), ("amplitude", ".3g"), ("radius", ".3g"),
    ("period (s)", ".3g"), ("phase lag (s)", ".3g"), ("iterations", ".0f"),
    ("final loss", ".4g"), ("stop reason", None),
]
STOP_REASONS = {"CONVERGENCE: RELATIVE REDUCTION OF F <= FACTR*EPSMCH": "ftol",
                "CONVERGENCE: NORM OF PROJECTED GRADIENT <= PGTOL": "gtol",
                "STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT": "max_iter"}


def table_rows(name: str, results: dict[str, list[dict]], arrays: dict, paper: dict) -> list[dict]:
    """One row per table row: the paper's four columns, ours beside them (median over seeds),
    then the honest figures. T_tilde is per iteration, relative to the row the paper sets to 1."""
    paper_rows = {entry["row"]: entry for entry in paper["tables"][name]}
    reference = next(row for row, entry in paper_rows.items() if entry["T_tilde"] == 1.0)

    def median(row, pick):
        values = [pick(r) for r in results.get(row, [])]
        return float(np.median(values)) if values else math.nan

    def metric(row, key):
        return median(row, lambda r: r["metrics"][key])

    def per_iteration(row):
        return median(row, lambda r: r["train_time_s"] / max(r["iterations"], 1))

    reference_fn = np.cos if EXPERIMENTS[name]["paper_reference"] == "cos" else np.sin

    def with_paper_reference(row):
        if row not in arrays:
            return math.nan
        data = arrays[row]
        amplitude = float(np.max(np.abs(data["x_desired"])))
        return paper_error_as_published(data["x"], amplitude * reference_fn(data["t"]), amplitude)

    rows = []
    for row, entry in paper_rows.items():
        reasons = sorted({STOP_REASONS.get(r["stop_reason"], r["stop_reason"])
                          for r in results.get(row, [])})
        rows.append({
            "row": row, "paper |E|": entry["abs_mean_rel_error"],
            "our |E| as published": metric(row, "paper_error_as_published"),
            "our |E|, paper's x_ref": with_paper_reference(row),
            "paper T (s)": entry["T_s"], "our T (s)": median(row, lambda r: r["train_time_s"]),
            "paper L_bar": entry["L_bar"], "our L_bar": median(row, lambda r: r["mean_loss"]),
            "paper T_tilde": entry["T_tilde"],
            "our T_tilde": per_iteration(row) / per_iteration(reference),
            "rmse_x": metric(row, "rmse_x"), "rmse_x''": metric(row, "rmse_xddot"),
            "amplitude": metric(row, "amplitude"), "radius": metric(row, "radius_mean"),
            "period (s)": metric(row, "period_s"), "phase lag (s)": metric(row, "phase_lag_s"),
            "iterations": median(row, lambda r: r["iterations"]),
            "final loss": median(row, lambda r: r["final_loss"]),
            "stop reason": ", ".join(reasons) or "failed",
        })
    return rows


def _cell(value, spec) -> str:
    if spec is None or isinstance(value, str):
        return str(value)
    return "nan" if value is None or math.isnan(value) else format(value, spec)


def markdown_table(rows: list[dict]) -> str:
    names = [name for name, _ in COLUMNS]
    lines = ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
    lines += ["| " + " | ".join(_cell(r[n], spec) for n, spec in COLUMNS) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=[name for name, _ in COLUMNS])
        writer.writeheader()
        writer.writerows(rows)


def plot_experiment(path: Path, name: str, arrays: dict, amplitudes: dict[str, float]) -> None:
    """Per row: phase portrait (desired, controlled, free plant), x(t), x''(t), loss curve."""
    from .plotting import draw_trajectory, new_figure

    rows = [row for row in EXPERIMENTS[name]["rows"] if row in arrays]
    fig = new_figure(3.4 * max(len(rows), 1), 12.5)
    axes = fig.subplots(4, max(len(rows), 1), squeeze=False)
    for column, row in enumerate(rows):
        data = arrays[row]
        draw_trajectory(axes[:, column], data["t"], [data["x"], data["x_dot"], data["x_ddot"]],
                        data["x_free"], data["v_free"], amplitudes[row], data["loss_history"],
                        label=row)
    fig.suptitle(f"{name}: {EXPERIMENTS[name]['title']} (the paper's "
                 f"{EXPERIMENTS[name]['figure']})")
    fig.savefig(path, dpi=80)


def _verdict(holds: bool, partly: bool = False) -> str:
    return "reproduced" if holds else "partly reproduced" if partly else "not reproduced"


def findings(results: dict, arrays: dict, tables: dict) -> list[tuple[str, str, str, str]]:
    """(claim, verdict, what our runs show, figure) for PAPER.md's qualitative findings."""
    out = []

    def rows(name, key):
        return {row: float(np.median([r["metrics"][key] for r in runs]))
                for row, runs in results.get(name, {}).items() if runs}

    if "amplitude" in results and results["amplitude"].get("2"):
        m = results["amplitude"]["2"][0]["metrics"]
        circle = abs(m["radius_mean"] - 2.0) < 0.2
        lag = abs(m["phase_lag_s"]) > 0.1
        out.append((
            "The benchmark's controlled phase portrait converges to the circle of radius Lam, "
            "with a phase lag and a noisy x''.", _verdict(circle and lag, circle),
            f"Mean radius {m['radius_mean']:.3f} (Lam = 2), amplitude {m['amplitude']:.3f}, "
            f"phase lag {m['phase_lag_s']:.2f} s. x'' is smooth here: our plant data are "
            "noise-free (noise = 0), where the authors' stored data sets carry multiplicative "
            f"noise; rmse of x'' against -2 sin t is {m['rmse_xddot']:.3f}. What the phase "
            f"portrait hides: the period is {m['period_s']:.3f} s, not 2 pi = 6.283 s (the free "
            f"plant's is ~6.66 s), so the trajectory drifts against 2 sin t and its rmse_x "
            f"{m['rmse_x']:.3f} is no better than x = 0 would score (2 / sqrt 2 = 1.414).",
            "figures/amplitude.png, column 2"))
    if "amplitude" in results:
        rmse = rows("amplitude", "rmse_x")
        ordered = [rmse[r] for r in ("1", "2", "3", "4", "5") if r in rmse]
        rising = sum(b > a for a, b in zip(ordered, ordered[1:]))
        out.append((
            "A higher Lam gives a larger mismatch.",
            _verdict(rising == len(ordered) - 1, rising >= len(ordered) - 2),
            "rmse_x by Lam = " + ", ".join(f"{r}: {v:.3f}" for r, v in rmse.items()) +
            "; relative to Lam: " + ", ".join(f"{v / float(r):.3f}" for r, v in rmse.items()) + ".",
            "figures/amplitude.png"))
    if "initial" in arrays:
        parts, ok = [], True
        for row, data in arrays["initial"].items():
            radius = np.hypot(data["x"], data["x_dot"])
            t = data["t"]
            early = t < t[0] + (t[-1] - t[0]) / 3
            start, rest = (float(np.mean(np.abs(radius[part] - 2.0))) for part in (early, ~early))
            ok &= row == "(1,0)" or (rest < 0.2 and start > rest)
            parts.append(f"I = {row}: mean |radius - Lam| {start:.3f} over the first third, "
                         f"{rest:.3f} after")
        out.append(("Far initial points disturb the start only.", _verdict(ok),
                    "; ".join(parts) + ".", "figures/initial.png"))
    if "mu" in results:
        rmse, radius = rows("mu", "rmse_x"), rows("mu", "radius_mean")
        deviation = {r: abs(v - 2.0) for r, v in radius.items()}
        worse = deviation.get("9", 0) > deviation.get("1", 0) and rmse.get("9", 0) >= rmse.get("1", 0)
        out.append((
            "A higher mu degrades control (\"vortex\" lobes near x ~ 1.2 for mu = 5).",
            _verdict(worse, deviation.get("9", 0) > deviation.get("1", 0)),
            "radius by mu = " + ", ".join(f"{r}: {v:.3f}" for r, v in radius.items()) +
            "; rmse_x = " + ", ".join(f"{r}: {v:.3f}" for r, v in rmse.items()) +
            ". The lobes are to be judged on the mu = 5 phase portrait.", "figures/mu.png"))
    for name, title in (("structure", "mu = 1"), ("structure_mu5", "mu = 5")):
        if name in results:
            radius, rmse = rows(name, "radius_mean"), rows(name, "rmse_x")
            spreads = [(max(v.values()) - min(v.values())) / max(float(np.median(list(v.values()))), 1e-12)
                       for v in (radius, rmse)]
            middle = float(np.median(list(radius.values())))
            agreeing = [r for r, v in radius.items() if abs(v - middle) <= 0.05 * middle]
            out.append((
                f"The network structure matters little ({title}).",
                _verdict(max(spreads) < 0.15, len(agreeing) >= len(radius) - 1),
                "radius by structure = " + ", ".join(f"{r}: {v:.3f}" for r, v in radius.items()) +
                f" (spread {spreads[0]:.0%} of the median; {len(agreeing)} of {len(radius)} "
                f"within 5% of it); rmse_x spread {spreads[1]:.0%}.", f"figures/{name}.png"))
    if "lambda" in results:
        amplitude = rows("lambda", "amplitude")
        big = {r: amplitude[r] for r in ("1e3", "inf") if r in amplitude}
        out.append((
            "lam = 1e3 and inf collapse the trajectory to ~1e-4.",
            _verdict(all(v < 1e-3 for v in big.values()), all(v < 0.1 for v in big.values())),
            "amplitude " + ", ".join(f"lam = {r}: {v:.2e}" for r, v in big.items()) +
            " (x = 0 minimises MSE_D alone: x'' + x = 0 fixes the frequency, not the amplitude).",
            "figures/lambda.png"))
        if "0" in arrays.get("lambda", {}):
            data = arrays["lambda"]["0"]
            fit = float(np.sqrt(np.mean((data["x"] - data["x_data"]) ** 2)))   # 2/Lam = 1 at Lam = 2
            out.append((
                "lam = 0 is plain curve fitting of the (scaled) plant data.",
                _verdict(fit < 0.05), f"rms of x - (Lam / 2) x_data = {fit:.4f}.",
                "figures/lambda.png, column 0"))
    printed = [(row["paper |E|"], row["our |E|, paper's x_ref"])
               for table in tables.values() for row in table
               if not math.isnan(row["our |E|, paper's x_ref"])]
    if printed:
        near = sum(abs(ours - paper) <= 0.2 * paper for paper, ours in printed)
        out.append((
            "The printed errors |E| ~ 2.2e-4 (the paper's measure of control quality).",
            _verdict(near >= 0.8 * len(printed), near >= 0.5 * len(printed)),
            f"{near} of {len(printed)} rows within 20% of the paper's value with its real formula "
            "mean |x - x_ref| / Lam / N and the x_ref each table used (Lam sin t or Lam cos t). "
            "That formula scores x = 0 at 2.13e-4, better than the benchmark: it does not "
            "measure control.", "tables/*.md"))
    return out


def differences(tables: dict[str, list[dict]]) -> list[str]:
    items = []
    times = [(r["paper T (s)"], r["our T (s)"]) for rows in tables.values() for r in rows
             if not math.isnan(r["our T (s)"])]
    if times:
        ratio = float(np.median([paper / max(ours, 1e-9) for paper, ours in times]))
        items.append(f"T: the paper's runs took hours (TensorFlow 1 on Colab), ours seconds "
                     f"(median ratio {ratio:.0f}x); compare T only within one table.")
    items.append("L_bar averages the loss over the whole path, early values of ~6e3 included, "
                 "so it swings by large factors between runs that end at the same loss (the "
                 "paper's own 3x30 row reads 3.8e5); only its order of magnitude compares.")
    items.append("T_tilde (time per iteration relative to the table's reference row) grows here "
                 "with the network's size, as arithmetic says it must; the paper's values (6.99 "
                 "for 9x30 but 5.45 for 15x30) carry its platform's noise.")
    items.append("The printed |E| of the initial-position, mu = 5 structure and lam tables were "
                 "computed against Lam cos t, the others against Lam sin t (PAPER.md); the "
                 "column \"our |E|, paper's x_ref\" uses the same reference per table, the column "
                 "beside it Lam sin t everywhere.")
    if "lambda" in tables:
        lam1 = next((r for r in tables["lambda"] if r["row"] == "1"), None)
        if lam1 is not None:
            items.append(f"The paper's lam = 1 row (T {lam1['paper T (s)']:.4g} s, L_bar "
                         f"{lam1['paper L_bar']:.4g}) is a separate run of the benchmark; here "
                         "it is the benchmark run itself, shared by five tables.")
    items.append("x'' is smooth in our runs: the plant data are noise-free (noise = 0, the "
                 "paper's text), while the authors' stored data sets carry multiplicative noise; "
                 "`pidoc-train --noise 0.1` gives that setting.")
    return items


def write_outputs(out: Path, names: list[str], cells, runs_dir: Path, failures: dict,
                  wall_s: float, args) -> None:
    from .reproduce import load_result, run_key

    paper = paper_tables()
    results: dict = {}
    arrays: dict = {}
    amplitudes: dict = {}
    timings: dict[str, tuple[float, str]] = {}      # by run key: a shared run counts once
    for name, row, seed, cfg in cells:
        result = load_result(runs_dir, cfg)
        results.setdefault(name, {}).setdefault(row, [])
        if result is None:
            continue
        results[name][row].append(result)
        timings.setdefault(run_key(cfg), (result["train_time_s"], f"{name} {row} (seed {seed})"))
        if seed == args.seeds[0]:
            arrays.setdefault(name, {})[row] = dict(np.load(runs_dir / f"{run_key(cfg)}.npz"))
            amplitudes.setdefault(name, {})[row] = cfg.amplitude
    (out / "tables").mkdir(exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    tables = {}
    for name in names:
        rows = table_rows(name, results[name], arrays.get(name, {}), paper)
        tables[name] = rows
        text = markdown_table(rows)
        (out / "tables" / f"{name}.md").write_text(text)
        write_csv(out / "tables" / f"{name}.csv", rows)
        print(f"\n{name}: {EXPERIMENTS[name]['title']}\n{text}", flush=True)
        if arrays.get(name):
            plot_experiment(out / "figures" / f"{name}.png", name, arrays[name], amplitudes[name])
    slowest = sorted(timings.values(), reverse=True)
    distinct = {run_key(cfg) for *_, cfg in cells}
    total_train = sum(t for t, _ in timings.values())
    lines = [
        "# PIDOC reproduction report", "",
        f"`pidoc-reproduce --experiment {args.experiment} --jobs {args.jobs} --max-iter "
        f"{args.max_iter} --dtype {args.dtype} --reduction {args.reduction} --seeds "
        + " ".join(map(str, args.seeds)) + "`", "",
        f"{len(distinct)} distinct runs ({len(failures)} failed); this invocation took "
        f"{wall_s:.1f} s of wall time; the runs' training times add up to {total_train:.1f} s. "
        "Slowest: " + ", ".join(f"{label} {t:.1f} s" for t, label in slowest[:5]) + ".", "",
        "Paper's values: " + paper["source"] + ". Our |E| is `paper_error_as_published`, "
        "the formula the paper's printed values come from (PAPER.md); our T_tilde is time per "
        "iteration relative to the row the paper normalises to 1.", "",
        "## Findings", "",
    ]
    for claim, verdict, evidence, figure in findings(results, arrays, tables):
        lines += [f"### {claim}", "", f"**{verdict}.** {evidence} ({figure})", ""]
    lines += ["## Where our figures differ from the paper's, and why", ""] + [
        f"- {item}" for item in differences(tables)] + [""]
    lines += ["## Tables", ""]
    for name in names:
        lines += [f"### {name}: {EXPERIMENTS[name]['title']}", "", markdown_table(tables[name]),
                  f"![{name}](figures/{name}.png)", ""]
    if failures:
        lines += ["## Failed runs", ""] + [f"- {key}: {why}" for key, why in failures.items()]
    (out / "REPORT.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'REPORT.md'}, tables/ and figures/ ({wall_s:.1f} s)")
