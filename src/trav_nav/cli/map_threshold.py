"""``trav_nav map-threshold``: see :mod:`trav_nav.experiments.map_threshold`."""

import logging
import sys
from pathlib import Path

from ..base.constants import DEFAULT_BUNDLE
from ..experiments.map_threshold import MapThresholdConfig, evaluate, evaluate_houses
from ..mapping.voxel_map import VoxelMapConfig
from .common import load


def add_arguments(parser) -> None:
    d = MapThresholdConfig()
    parser.add_argument("--model", default=str(DEFAULT_BUNDLE),
                        help="model bundle, or 'ground_truth' for perfect perception (default: %(default)s)")
    parser.add_argument("--variant", default=d.variant, choices=("A", "B"), help="greenhouse variant (default: %(default)s)")
    parser.add_argument("--house-seed", type=int, default=d.house_seed, help="house layout seed (default: %(default)s; the demo uses 0)")
    parser.add_argument("--houses", default=None, help="several house seeds, comma-separated (with --variants: every pair); "
                        "each gets its own folder under --out, and a summary table and PNG compare them")
    parser.add_argument("--variants", default=None, help="several variants (dates), comma-separated, e.g. A,B")
    parser.add_argument("--paths", default=",".join(str(i) for i in d.paths), help="paths to drive, comma-separated (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=d.seed, help="sensor noise seed (default: %(default)s)")
    parser.add_argument("--threshold", type=float, default=d.voxel_map.threshold,
                        help="the map's configured threshold, marked in the outputs (default: %(default)s)")
    parser.add_argument("--standing-net", default="on", choices=("on", "off"),
                        help="the map's standing-column safety net (default: %(default)s; off = the paper's map)")
    parser.add_argument("--standing-max-height", type=float, default=d.voxel_map.standing_max_height,
                        help="top of the band a standing column fills [m] (default: %(default)s)")
    parser.add_argument("--max-frames", type=int, default=0, help="frames per path, 0 = the whole path (default: %(default)s)")
    parser.add_argument("--out", default="out/map_threshold", help="output folder (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")


def run(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        paths = tuple(int(p) for p in str(args.paths).split(",") if p.strip())
        cfg = MapThresholdConfig(variant=args.variant, house_seed=args.house_seed, paths=paths, seed=args.seed,
                                 max_frames=args.max_frames,
                                 voxel_map=VoxelMapConfig(threshold=args.threshold, standing_net=args.standing_net == "on",
                                                          standing_max_height=args.standing_max_height))
        several = args.houses is not None or args.variants is not None
        houses = [int(h) for h in str(args.houses if args.houses is not None else args.house_seed).split(",") if h.strip()]
        variants = [v.strip() for v in str(args.variants if args.variants is not None else args.variant).split(",") if v.strip()]
        for v in variants:
            if v not in ("A", "B"):
                raise ValueError(f"unknown variant {v!r}; choose from A, B")
        if not houses or not variants:
            raise ValueError("--houses and --variants need at least one value each")
    except ValueError as e:
        sys.stderr.write(f"trav_nav map-threshold: {e}\n")
        return 2
    perception = load(args)
    if perception is None:
        return 2
    if several:
        summary = evaluate_houses(cfg, perception, [(h, v) for h in houses for v in variants], args.out,
                                  label=Path(args.model).name if args.model != "ground_truth" else "ground_truth")
        print((Path(args.out) / "map_threshold_summary.md").read_text())
        print(f"figure: {Path(args.out) / 'map_threshold_summary.png'}; per house and date: {args.out}/house<seed>_<date>/")
        return 0 if all(r["frames"] for r in summary["rows"]) else 1
    report = evaluate(cfg, perception, args.out)
    print((Path(args.out) / "map_threshold.md").read_text())
    print(f"figure: {Path(args.out) / 'map_threshold.png'}, data: {Path(args.out) / 'map_threshold.json'}")
    return 0 if report["frames"] else 1
