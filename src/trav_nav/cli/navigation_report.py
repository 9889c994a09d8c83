"""``trav_nav navigation-report``: every closed-loop experiment of the simulator in one table.

Forward motion through leaf-covered paths (traversability-aware and geometry-only), a post in
the path (stop before contact; stopping distance) and perception killed mid-run (stop within
the watchdog timeout). Writes ``report.md``, ``report.json`` and ``topdown.png`` to ``--out``.
"""

import argparse
import logging
import sys
from pathlib import Path

from .common import add_common_arguments, load, plan_overrides


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, trials=5, out="out/navigation")


def run(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from trav_nav.experiments.closed_loop import full_plan, markdown_table, run_experiments

    perception = load(args)
    if perception is None:
        return 2
    try:
        plan = full_plan(args.trials, args.seed, args.variant, args.path_length, **plan_overrides(args))
    except ValueError as e:
        sys.stderr.write(f"trav_nav navigation-report: {e}\n")
        return 2
    report = run_experiments(plan, perception, args.out, f"Closed-loop navigation experiments (greenhouse {args.variant})")
    print(markdown_table(report["rows"], plan[0].safety.cloud_timeout))
    print(f"report: {Path(args.out) / 'report.md'}, figure: {Path(args.out) / 'topdown.png'}")
    return 0
