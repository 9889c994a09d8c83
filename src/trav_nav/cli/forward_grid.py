"""``trav_nav forward-grid``: forward motion on every path of several houses, dates and looks; see
:mod:`trav_nav.experiments.forward_grid`."""

import logging
import sys
from pathlib import Path

from ..base.constants import DEFAULT_BUNDLE
from .common import add_map_arguments, comma_ints, comma_words, load, map_overrides
from .map_threshold import parse_looks


def add_arguments(parser) -> None:
    parser.add_argument("--model", default=str(DEFAULT_BUNDLE),
                        help="model bundle, or 'ground_truth' for perfect perception (default: %(default)s)")
    parser.add_argument("--houses", default="0,1,2", help="house seeds, comma-separated (default: %(default)s; "
                        "the default bundle was trained on 0, its map threshold chosen on 1)")
    parser.add_argument("--variants", default="A,B", help="dates, comma-separated (default: %(default)s)")
    parser.add_argument("--paths", default="0,1,2", help="paths of each house, comma-separated (default: %(default)s)")
    parser.add_argument("--looks", default="default", help="looks, comma-separated seeds, 'default' for the house's own "
                        "(default: %(default)s)")
    parser.add_argument("--trials", type=int, default=10, help="trials per path (default: %(default)s, as the goal counts them)")
    parser.add_argument("--seed", type=int, default=0, help="seed of each path's first trial (default: %(default)s)")
    parser.add_argument("--path-length", type=float, default=7.5, help="path length [m] (default: %(default)s, as in the paper)")
    add_map_arguments(parser)
    parser.add_argument("--no-resume", action="store_true",
                        help="drive every path anew (default: read back the paths an earlier run finished with the same settings)")
    parser.add_argument("--out", default="out/forward_grid", help="output folder (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")


def run(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from ..experiments.forward_grid import grid_cells, run_grid

    try:
        paths = comma_ints(args.paths)
        cells = grid_cells(comma_ints(args.houses), comma_words(args.variants), paths, parse_looks(args.looks))
        if args.trials < 1:
            raise ValueError(f"--trials must be >= 1, got {args.trials}")
        overrides = map_overrides(args)
        from ..sim.world import GreenhouseConfig

        n_paths = GreenhouseConfig().num_paths
        bad = [p for p in paths if not 0 <= p < n_paths]
        if bad:
            raise ValueError(f"--paths must be 0-{n_paths - 1} (the house has {n_paths} paths), got {bad}")
    except ValueError as e:
        sys.stderr.write(f"trav_nav forward-grid: {e}\n")
        return 2
    perception = load(args)
    if perception is None:
        return 2
    if args.model == "ground_truth":
        label = identity = "ground_truth"
    else:
        label, identity = Path(args.model).name, perception.bundle.weights_sha256
    summary = run_grid(cells, perception, args.out, args.trials, args.seed, args.path_length, label=label, identity=identity,
                       resume=not args.no_resume, **overrides)
    print((Path(args.out) / "forward_grid_summary.md").read_text())
    print(f"figure: {Path(args.out) / 'forward_grid_summary.png'}; per path: {args.out}/house<seed>_<date>[_look<seed>]_path<index>/")
    t = summary["totals"]
    print(f"{t['traversed']} of {t['trials']} trials traversed, {t['collisions']} collisions, {t['interventions']} interventions; "
          f"goal met on {t['cells_goal_met']} of {t['cells']} paths")
    return 0
