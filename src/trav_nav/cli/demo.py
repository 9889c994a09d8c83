"""``trav_nav demo``: the closed-loop forward-motion demo, headless on the simulated greenhouse.

The paper's first navigation experiment: the robot drives a leaf-covered path at 0.1 m/s and
stops for obstacle points in front of it. The traversability-aware map lets it drive through the
leaves; the geometry-only baseline stops. Prints the table and writes ``report.md``,
``report.json`` and ``topdown.png`` (map, trajectory, stops) to ``--out``.
"""

import argparse
import logging
import sys
from pathlib import Path

from .common import add_common_arguments, load, plan_overrides


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, trials=3, out="out/demo")
    parser.add_argument("--baseline-trials", type=int, default=1, help="trials of the geometry-only baseline (default: %(default)s)")
    parser.add_argument("--replot", action="store_true",
                        help="run no trial: redraw <out>/topdown.png from the report.json and topdown.npz of an earlier run")


def run(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from trav_nav.experiments.closed_loop import forward_motion_plan, markdown_table, plot_report, run_experiments

    if args.replot:
        try:
            print(f"figure: {plot_report(args.out)}")
        except FileNotFoundError as e:
            sys.stderr.write(f"trav_nav demo --replot: {e}; run the demo into {args.out} first\n")
            return 2
        return 0
    perception = load(args)
    if perception is None:
        return 2
    try:
        plan = forward_motion_plan(args.trials, args.seed, args.variant, args.path_length, baseline_trials=args.baseline_trials,
                                   **plan_overrides(args))
    except ValueError as e:
        sys.stderr.write(f"trav_nav demo: {e}\n")
        return 2
    report = run_experiments(plan, perception, args.out, f"Forward motion through leaf-covered paths (greenhouse {args.variant})")
    print(markdown_table(report["rows"], plan[0].safety.cloud_timeout))
    print(f"report: {Path(args.out) / 'report.md'}, figure: {Path(args.out) / 'topdown.png'}")
    return 0
