"""``trav_nav navigation-report``: every closed-loop experiment of the simulator in one table.

Forward motion through leaf-covered paths (traversability-aware and geometry-only), a post in
the path (stop before contact; stopping distance) and perception killed mid-run (stop within
the watchdog timeout). Writes ``report.md``, ``report.json`` and ``topdown.png`` to ``--out``.
"""

import argparse
import logging

from .common import add_common_arguments, comma_words, run_closed_loop


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, trials=5, out="out/navigation")
    parser.add_argument("--scenarios", type=comma_words, default=["leaves", "post", "kill"],
                        help="comma-separated subset of leaves (forward motion, both methods), post, kill (default: all)")


def run(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from ..experiments.closed_loop import full_plan

    return run_closed_loop(
        args, "navigation-report",
        lambda **overrides: full_plan(args.trials, args.seed, args.variant, args.path_length, scenarios=args.scenarios, **overrides),
        f"Closed-loop navigation experiments (greenhouse {args.variant})")
