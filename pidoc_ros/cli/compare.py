"""`pidoc-compare`: PIDOC beside deterministic control on one plant, on the real graph.

Every row is a graph of its own (vdp_sim, vdp_controller, and for the PIDOC rows pidoc),
in lock-step unless the row says otherwise, on the same plant (mu = 1, I = (1, 0),
Lam = 2, the benchmark's dt): the plant's RMSE against Lam sin t over t >= 2 pi of each
episode, its largest error there, its RMSE against the row's own reference, the force, and
what the loop counted. Rows run one after another, or `--jobs` at a time in separate domains
(a row whose figures depend on CPU load runs alone).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pidoc_ros.core.files import from_json, to_json, why_unwritable, write_whole

from .episodes import LoopSpec, run_loop
from .flags import OneLineParser
from .processes import Child, start
from .text import cell

EXIT_OK, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 130
PAPER_DT = 30.0 / 2999.0
AMPLITUDE = 2.0
POLL_S = 0.2
DRAWN = ("uncontrolled", "pd", "feedback_linearization", "pidoc_paper", "pidoc_decoupled",
         "mismatch")


@dataclass(frozen=True)
class Row:
    name: str
    label: str
    sim: dict = field(default_factory=dict)              # over the common plant
    controller: dict = field(default_factory=dict)       # over desired + feedback_linearization
    pidoc: dict | None = None                            # None: no PIDOC in this row
    alone: bool = False                                  # its figures depend on CPU load


FOLLOW_PIDOC = {"reference": "trajectory"}
ROWS = {row.name: row for row in (
    Row("uncontrolled", "uncontrolled", controller={"law": "off"}),
    Row("feedforward", "desired + feedforward", controller={"law": "feedforward"}),
    Row("pd", "desired + pd", controller={"law": "pd"}),
    Row("ff_pd", "desired + ff_pd", controller={"law": "ff_pd"}),
    Row("feedback_linearization", "desired + feedback_linearization"),
    Row("pidoc_paper", "PIDOC (paper loss) + feedback_linearization",
        controller=FOLLOW_PIDOC, pidoc={"desired_loss": "paper"}),
    Row("pidoc_decoupled", "PIDOC (decoupled loss) + feedback_linearization",
        controller=FOLLOW_PIDOC, pidoc={"desired_loss": "decoupled"}),
    Row("mismatch", "plant mu = 1.5, mu_model = 1: desired + feedback_linearization",
        sim={"mu": 1.5}),
    Row("mu5_desired", "mu = 5: desired + feedback_linearization", sim={"mu": 5.0},
        controller={"mu_model": 5.0}),
    Row("mu5_pidoc", "mu = 5: PIDOC (paper loss) + feedback_linearization", sim={"mu": 5.0},
        controller={"mu_model": 5.0, **FOLLOW_PIDOC}, pidoc={"desired_loss": "paper"}),
    Row("noise", "1% measurement noise: desired + feedback_linearization",
        sim={"noise": 0.01}),
    Row("free_running", "no lock-step, real_time_factor 1: desired + feedback_linearization",
        sim={"lockstep": False, "real_time_factor": 1.0}, alone=True),
)}


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="pidoc-compare", description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default=",".join(ROWS),
                        help=f"comma-separated rows (default: all: {', '.join(ROWS)})")
    parser.add_argument("--episodes", type=int, default=3,
                        help="controlled episodes of the PIDOC rows (default: 3)")
    parser.add_argument("--jobs", type=int, default=1,
                        help="rows run side by side, each in its own domain (default: 1)")
    parser.add_argument("--samples", type=int, default=3000,
                        help="samples per episode, dt = 30/2999 s (default: 3000, 30 s)")
    parser.add_argument("--layers", type=int, default=6, help="PIDOC's hidden layers "
                        "(default: 6)")
    parser.add_argument("--neurons", type=int, default=30, help="PIDOC's neurons per layer "
                        "(default: 30)")
    parser.add_argument("--max-iter", type=int, default=200_000,
                        help="PIDOC's L-BFGS-B iteration cap per window (default: 200000)")
    parser.add_argument("--output-dir", type=Path, default=Path("out/compare"),
                        help="table, figure, per-row results and node logs "
                        "(default: out/compare)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID of the first row slot; slot k uses it + k "
                        "(default: one picked from the pid)")
    parser.add_argument("--run-row", default=None, help=argparse.SUPPRESS)
    return parser


def _check(parser, args) -> list[Row]:
    unknown = [name for name in args.rows.split(",") if name not in ROWS]
    if unknown:
        parser.error(f"unknown row(s) {', '.join(unknown)}; the rows are {', '.join(ROWS)}")
    for name, low in (("episodes", 1), ("jobs", 1), ("layers", 1), ("neurons", 1),
                      ("max_iter", 1)):
        if getattr(args, name) < low:
            parser.error(f"--{name.replace('_', '-')} must be >= {low} "
                         f"(got {getattr(args, name)})")
    if args.samples * PAPER_DT < 2.0 * np.pi + 1.0:
        parser.error(f"--samples must cover more than the first period, which is not "
                     f"measured (got {args.samples}: {args.samples * PAPER_DT:.2f} s)")
    return [ROWS[name] for name in args.rows.split(",")]


def loop_spec(row: Row, args: argparse.Namespace, out: Path) -> LoopSpec:
    sim = {"mu": 1.0, "x0": 1.0, "v0": 0.0, "dt": PAPER_DT, "noise": 0.0, "lockstep": True,
           "real_time_factor": 0.0, **row.sim}
    controller = {"law": "feedback_linearization", "reference": "desired",
                  "amplitude": AMPLITUDE, "mu_model": 1.0, **row.controller}
    pidoc = None if row.pidoc is None else {
        "amplitude": AMPLITUDE, "window": args.samples, "hop": args.samples,
        "layers": args.layers, "neurons": args.neurons, "max_iter": args.max_iter,
        "threads": 1, **row.pidoc}
    return LoopSpec(sim, controller, args.samples,
                    episodes=args.episodes if pidoc is not None else 0, pidoc=pidoc)


def run_row(row: Row, args: argparse.Namespace) -> int:
    """One row in this process (`--run-row`): its graph, its episodes, its result file."""
    out = args.output_dir / "rows" / row.name
    out.mkdir(parents=True, exist_ok=True)
    stopping: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda number, _frame: stopping.append(number))
    started = time.monotonic()
    run = run_loop(loop_spec(row, args, out), out, args.domain_id, lambda: bool(stopping))
    episodes = run.episodes if row.pidoc is None else run.episodes[1:]
    write_whole(out / "result.json", lambda path: path.write_text(to_json({
        "row": row.name, "label": row.label, "outcome": run.outcome,
        "wall_s": time.monotonic() - started,
        "exit_codes": {c.name: c.exit_code for c in run.kids},
        "episodes": [episode.figures(AMPLITUDE) for episode in episodes],
        "training": [episode.training for episode in run.episodes if episode.training]})))
    np.savez(out / "episodes.npz", **{f"{name}_{episode.index}": getattr(episode, name)
                                      for episode in run.episodes
                                      for name in ("t", "x", "x_dot", "effort", "reference")})
    if not run.ok:
        print(f"{row.name}: {run.outcome}\n{run.failed_logs()}", file=sys.stderr)
    return EXIT_INTERRUPTED if stopping else EXIT_OK if run.ok else EXIT_FAILED


def run_rows(rows: list[Row], args: argparse.Namespace, base_domain: int,
             stopping: list[int]) -> dict[str, int]:
    """Each row as a process of this command, at most `--jobs` at a time; the exit codes."""
    pending, running, codes = list(rows), {}, {}
    while pending or running:
        for slot, (row, child) in list(running.items()):
            if child.exited():
                codes[row.name] = child.process.wait()
                del running[slot]
                print(f"  {row.name}: " + ("done" if codes[row.name] == 0 else
                                            f"failed (exit {codes[row.name]}, see "
                                            f"{child.log_path})"), flush=True)
        while pending and not stopping and len(running) < args.jobs and not (
                running and (pending[0].alone or any(r.alone for r, _ in running.values()))):
            slot = min(set(range(args.jobs)) - set(running))
            row = pending.pop(0)
            running[slot] = (row, _row_child(row, args, (base_domain + slot) % 233))
        if stopping:
            for _row, child in running.values():
                if child.process.poll() is None:
                    child.process.send_signal(signal.SIGINT)
            pending.clear()
        time.sleep(POLL_S)
    return codes


def _row_child(row: Row, args: argparse.Namespace, domain: int) -> Child:
    command = [sys.executable, "-m", "pidoc_ros.cli.compare", "--run-row", row.name,
               "--domain-id", str(domain), "--episodes", str(args.episodes),
               "--samples", str(args.samples), "--layers", str(args.layers),
               "--neurons", str(args.neurons), "--max-iter", str(args.max_iter),
               "--output-dir", str(args.output_dir)]
    child = Child(row.name, command, args.output_dir / "rows" / f"{row.name}.log")
    start(child, {**os.environ, "PYTHONUNBUFFERED": "1"})
    return child


def table_lines(results: list[dict]) -> list[str]:
    lines = ["| row | episode | RMSE vs Lam sin t | / Lam | max abs e | RMSE vs own reference "
             "| effort RMS | effort max | saturations | commands missed | steps/s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for result in results:
        if result["outcome"] != "done":
            lines.append(f"| {result['label']} | failed: {result['outcome']} "
                         "| | | | | | | | | |")
            continue
        for e in result["episodes"]:
            rmse = e["plant_rmse_x"]
            lines.append(
                f"| {result['label']} | {e['episode']} | {cell(rmse, '.4g')} "
                f"| {cell(None if rmse is None else 100 * rmse / AMPLITUDE, '.3g')}% "
                f"| {cell(e['plant_max_abs_error'], '.3g')} "
                f"| {cell(e['plant_reference_rmse_x'], '.4g')} | {cell(e['effort_rms'], '.3g')} "
                f"| {cell(e['effort_max'], '.3g')} | {e['saturations']} "
                f"| {e['commands_missed']} | {cell(e['steps_per_s'], '.0f')} |")
    return lines


def write_figure(path: Path, results: list[dict], out: Path) -> None:
    from pidoc_ros.paper.plotting import plot_comparison

    traces, rmse = [], []
    for result in results:
        if result["outcome"] != "done":
            continue
        for e in result["episodes"]:
            suffix = f", episode {e['episode']}" if len(result["episodes"]) > 1 else ""
            rmse.append((result["label"] + suffix, e["plant_rmse_x"] / AMPLITUDE))
        if result["row"] in DRAWN:
            last = result["episodes"][-1]["episode"]
            arrays = np.load(out / "rows" / result["row"] / "episodes.npz")
            suffix = f" (episode {last})" if len(result["episodes"]) > 1 else ""
            traces.append((result["label"] + suffix,
                           *(arrays[f"{name}_{last}"] for name in ("t", "x", "x_dot"))))
    if rmse:
        plot_comparison(path, traces, rmse, AMPLITUDE)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    rows = _check(parser, args)
    if (problem := why_unwritable(args.output_dir, "directory")) is not None:
        parser.error(f"--output-dir {args.output_dir}: {problem}")
    if args.run_row is not None:
        return run_row(ROWS[args.run_row], args)
    base_domain = args.domain_id if args.domain_id is not None else 101 + os.getpid() % 100
    stopping: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda number, _frame: stopping.append(number))
    print(f"pidoc-compare: {len(rows)} rows, {args.episodes} PIDOC episodes, {args.samples} "
          f"samples per episode, {args.jobs} at a time; results in {args.output_dir}",
          flush=True)
    started = time.monotonic()
    codes = run_rows(rows, args, base_domain, stopping)
    elapsed = time.monotonic() - started
    results = [_result(row, args.output_dir) for row in rows if row.name in codes]
    lines = table_lines(results)
    print("\n" + "\n".join(lines))
    command = "pidoc-compare " + " ".join(argv if argv is not None else sys.argv[1:])
    write_whole(args.output_dir / "table.md", lambda path: path.write_text(
        f"`{command.strip()}`, {elapsed:.0f} s\n\n" + "\n".join(lines) + "\n"))
    write_whole(args.output_dir / "comparison.json", lambda path: path.write_text(
        to_json({"command": command.strip(), "wall_s": elapsed, "rows": results})))
    write_figure(args.output_dir / "comparison.png", results, args.output_dir)
    failed = [name for name, code in codes.items() if code != 0]
    print(f"\n{len(codes)} rows in {elapsed:.1f} s"
          + (f"; failed: {', '.join(failed)}" if failed else "")
          + f"; table, figure and logs in {args.output_dir}")
    if stopping:
        return EXIT_INTERRUPTED
    return EXIT_OK if not failed and len(codes) == len(rows) else EXIT_FAILED


def _result(row: Row, out: Path) -> dict:
    path = out / "rows" / row.name / "result.json"
    if not path.exists():
        return {"row": row.name, "label": row.label, "outcome": "no result written",
                "episodes": []}
    return from_json(path.read_text())


if __name__ == "__main__":
    sys.exit(main())
