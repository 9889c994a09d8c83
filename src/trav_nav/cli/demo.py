"""``trav_nav demo``: the closed-loop forward-motion demo, headless on the simulated greenhouse.

The paper's first navigation experiment: the robot drives a leaf-covered path at 0.1 m/s and
stops for obstacle points in front of it. The traversability-aware map lets it drive through the
leaves; the geometry-only baseline stops. Prints the table and writes ``report.md``,
``report.json`` and ``topdown.png`` (map, trajectory, stops) to ``--out``.
"""

import argparse
import logging
import sys

from .common import add_common_arguments, run_closed_loop


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, trials=3, out="out/demo")
    parser.add_argument("--baseline-trials", type=int, default=1, help="trials of the geometry-only baseline (default: %(default)s)")
    parser.add_argument("--replot", action="store_true",
                        help="run no trial: redraw <out>/topdown.png from the report.json and topdown.npz of an earlier run")


def run(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from ..experiments.closed_loop import forward_motion_plan, plot_report

    if args.replot:
        try:
            print(f"figure: {plot_report(args.out)}")
        except FileNotFoundError as e:
            sys.stderr.write(f"trav_nav demo --replot: {e}; run the demo into {args.out} first\n")
            return 2
        return 0
    return run_closed_loop(
        args, "demo",
        lambda **overrides: forward_motion_plan(args.trials, args.seed, args.variant, args.path_length,
                                                baseline_trials=args.baseline_trials, **overrides),
        f"Forward motion through leaf-covered paths (greenhouse {args.variant})")
