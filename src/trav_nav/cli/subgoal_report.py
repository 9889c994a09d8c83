"""``trav_nav subgoal-report``: see :mod:`trav_nav.experiments.subgoal_trials`."""

import logging
from pathlib import Path
from typing import List

from ..experiments.subgoal_trials import SubgoalTrialConfig, full_plan, run_report
from .common import comma_ints, comma_words


def add_arguments(parser) -> None:
    parser.add_argument("--houses", default="2,3,4", help="house seeds, comma-separated (default: %(default)s; the bundle "
                        "was trained on house 0 and the costmap settings were tuned on house 1)")
    parser.add_argument("--variants", default="A,B", help="greenhouse dates, comma-separated (default: %(default)s)")
    parser.add_argument("--paths", default="0,1,2", help="paths of each house, comma-separated (default: %(default)s)")
    parser.add_argument("--extra", default="5A0,5B0", help="more (house, date, path) cells as HOUSE DATE PATH, e.g. 5A0 "
                        "(default: %(default)s: 20 trials in all)")
    parser.add_argument("--baseline-trials", type=int, default=0,
                        help="geometry-only baseline on the first N of the same goals (default: 0 = all; -1 = none)")
    parser.add_argument("--no-safety", action="store_true", help="skip the post and kill scenarios")
    parser.add_argument("--real-time-factor", type=float, default=1.0, help="sim seconds per wall second (default: %(default)s)")
    parser.add_argument("--stuck-time", type=float, default=40.0, help="[s] sim time without progress before the "
                        "intervention, and again before 'stuck' (default: %(default)s)")
    parser.add_argument("--bundle", default="", help="model bundle (default: the package's models/trav_nav_default.bundle)")
    parser.add_argument("--out", default="out/navigation", help="output folder (default: %(default)s)")


def plan_from_args(args) -> List[SubgoalTrialConfig]:
    extra = []
    for cell in str(args.extra).split(","):
        cell = cell.strip()
        if not cell:
            continue
        if len(cell) < 3 or cell[-2] not in "AB" or not cell[-1].isdigit() or not cell[:-2].isdigit():
            raise ValueError(f"--extra cells look like 5A0 (house 5, date A, path 0), got {cell!r}")
        extra.append((int(cell[:-2]), cell[-2], int(cell[-1])))
    return full_plan(houses=tuple(comma_ints(args.houses)), variants=tuple(comma_words(args.variants)),
                     paths=tuple(comma_ints(args.paths)), extra=extra,
                     baseline=args.baseline_trials >= 0, baseline_trials=max(args.baseline_trials, 0), safety=not args.no_safety,
                     real_time_factor=args.real_time_factor, stuck_time=args.stuck_time, bundle=args.bundle)


def run(args) -> int:
    import sys

    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        plan = plan_from_args(args)
    except ValueError as e:
        sys.stderr.write(f"trav_nav subgoal-report: {e}\n")
        return 2
    if args.bundle and not Path(args.bundle).is_file():
        sys.stderr.write(f"trav_nav subgoal-report: model bundle {args.bundle} not found\n")
        return 2
    try:
        report = run_report(plan, Path(args.out), "Subgoal navigation with move_base (simulated greenhouse, ROS nodes)")
    except RuntimeError as e:
        sys.stderr.write(f"trav_nav subgoal-report: {e}\n")
        return 2
    print((Path(args.out) / "subgoal_report.md").read_text())
    print(f"report: {Path(args.out) / 'subgoal_report.md'}, figures: {Path(args.out) / 'subgoal_trials'}/*.png")
    return 0 if report["trials"] else 1

