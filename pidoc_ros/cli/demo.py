"""`pidoc-demo`: the nodes as separate processes, one consistent set of parameters.

Starts pidoc_monitor, pidoc and vdp_sim in their own ROS domain with localhost discovery,
with pidoc-record recording the run into OUTPUT_DIR/bag, follows /diagnostics until N windows
are trained and measured (or a timeout, or a node dies), prints a summary, and shuts every
process down: SIGINT, then SIGTERM, then kill.
Each child also gets SIGTERM from the kernel should the demo itself die. With
`--closed-loop`, vdp_controller joins them and the demo runs episodes (`closed_loop`); with
`--adaptive`, pidoc identifies the plant and the controller adapts to it (`adaptive`).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pidoc_ros.core.identification import CHANNELS, ESTIMATORS
from pidoc_ros.lifecycle import ExitCode, OneLineParser
from pidoc_ros.ros import tables

from .episodes import LoopSpec
from .flags import add_setting_flags
from .graph_runner import (
    PIDOC_FLAGS,
    SIM_FLAGS,
    add_run_flags,
    begin,
    children,
    demo_settings,
    follow,
    print_failed_logs,
    print_summary,
    summary_rows,
    write_summary,
)
from .processes import (
    BAG,
    Child,
    graph_environment,
    print_recording,
    recorder_child,
    start,
    stop_all,
)
from .refusals import ADAPTIVE_RUN, CLOSED_LOOP_RUN, DEMO_RUN, SUMMARY

CONTROLLER_FLAGS = demo_settings(tables.CONTROLLER_PARAMETERS,
                                 ("law", "kp", "kd", "mu_model", "u_max"))


def closed_loop_spec(args: argparse.Namespace, out: Path, recorder: Child) -> LoopSpec:
    """The graph of `--closed-loop`: the demo's flags, the controller following PIDOC,
    recorded."""
    sim = {s.name: getattr(args, s.name) for s in SIM_FLAGS}
    sim.update(lockstep=args.lockstep)
    controller = {s.name: getattr(args, s.name) for s in CONTROLLER_FLAGS}
    controller.update(reference="trajectory", amplitude=args.amplitude)
    pidoc = {s.name: getattr(args, s.name) for s in PIDOC_FLAGS}
    pidoc.update(hop=args.window)                          # one window per episode
    return LoopSpec(sim, controller, args.window, episodes=args.episodes, pidoc=pidoc,
                    monitor_dir=out, recorder=recorder)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="pidoc-demo", description=__doc__.splitlines()[0])
    add_run_flags(parser.add_argument_group("the demo"), 110.0,
                  "figures, reports, the recording and node logs",
                  "out/demo; out/closed_loop with --closed-loop, out/adaptive with --adaptive")
    loop = parser.add_argument_group("the closed loop (docs/closed_loop.md)")
    loop.add_argument("--closed-loop", action="store_true",
                      help="run episodes: episode 0 free, then each episode resets the sim and "
                      "vdp_controller follows the trajectory PIDOC trained on the one before")
    loop.add_argument("--episodes", type=int, default=3,
                      help="controlled episodes after episode 0 (default: 3); one window each")
    loop.add_argument("--lockstep", action=argparse.BooleanOptionalAction, default=True,
                      help="the sim waits for each sample's command (default: on)")
    add_setting_flags(loop, CONTROLLER_FLAGS)
    learn = parser.add_argument_group("learning the plant (docs/identification.md)")
    learn.add_argument("--adaptive", action="store_true",
                       help="one episode of --windows windows: pidoc identifies each window "
                       "and vdp_controller takes its mu from the estimates (try --mu 1.5 "
                       "--window 1000 --windows 3 --layers 3 --max-iter 1500)")
    learn.add_argument("--mu-source", choices=ESTIMATORS, default="pinn",
                       help="the estimate the controller takes (default: pinn)")
    learn.add_argument("--identify-from", choices=CHANNELS, default=CHANNELS[0],
                       help=f"what pidoc fits (default: {CHANNELS[0]})")
    add_setting_flags(parser.add_argument_group(tables.SIM_NODE), SIM_FLAGS)
    add_setting_flags(parser.add_argument_group(tables.PIDOC_NODE), PIDOC_FLAGS)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1 (got {args.episodes})")
    kind = ADAPTIVE_RUN if args.adaptive else CLOSED_LOOP_RUN if args.closed_loop else DEMO_RUN
    if args.closed_loop and args.adaptive:
        parser.error("--closed-loop and --adaptive are two different runs: give one")
    out, domain, stopping = begin(parser, args, SIM_FLAGS + PIDOC_FLAGS + CONTROLLER_FLAGS,
                                  kind)
    try:
        recorder = recorder_child(out / BAG, out / "logs")
    except ValueError as error:
        parser.error(f"--output-dir {out}: {error}")
    if args.adaptive:
        from .adaptive import adaptive_spec, run_adaptive

        spec = adaptive_spec(*({s.name: getattr(args, s.name) for s in flags} for flags in
                               (SIM_FLAGS, PIDOC_FLAGS, CONTROLLER_FLAGS)), args, recorder)
        return run_adaptive(spec, args, out, domain, stopping)
    if args.closed_loop:
        from .closed_loop import run_closed_loop

        return run_closed_loop(closed_loop_spec(args, out, recorder), args, out, domain,
                               stopping)

    env = graph_environment(domain)
    kids = children(args, out, recorded=True)
    print(f"pidoc-demo: domain {domain}, {args.windows} window(s) of {args.window} samples, "
          f"real_time_factor {args.real_time_factor}; logs in {out / 'logs'}", flush=True)
    started = time.monotonic()
    try:
        start(recorder, env)            # first, and the nodes wait for it: it misses nothing
        for child in kids:
            start(child, env)
        seen, outcome = follow(args, kids, domain, stopping.is_set, recorder=recorder)
    finally:
        stop_all(kids)
        stop_all([recorder])            # last, once the nodes' final statuses are out
    kids = [recorder, *kids]
    rows = summary_rows(seen)
    print_summary(rows, seen, kids)
    codes = {c.name: c.exit_code for c in kids}
    print(f"exit codes: {codes}; {outcome} after {time.monotonic() - started:.1f} s")
    write_summary(out / SUMMARY, DEMO_RUN, outcome, rows, seen, kids)
    print(f"figures and reports: {out}")
    print_recording(out / BAG, recorder)
    if outcome != "done":
        print_failed_logs(kids, outcome)
    if stopping.is_set():
        return ExitCode.INTERRUPTED
    well = outcome == "done" and all(code == ExitCode.OK for code in codes.values())
    return ExitCode.OK if well else ExitCode.FAILED


if __name__ == "__main__":
    sys.exit(main())
