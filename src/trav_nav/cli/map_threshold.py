"""``trav_nav map-threshold``: see :mod:`trav_nav.experiments.map_threshold`."""

import logging
import sys
from pathlib import Path
from typing import List, Optional

from ..base.constants import DEFAULT_BUNDLE, GREENHOUSE_DATES
from ..experiments.map_threshold import MapThresholdConfig, evaluate, evaluate_houses
from ..mapping.voxel_map import VoxelMapConfig
from .common import add_map_settings_argument, comma_ints, comma_words, load, map_settings


def add_arguments(parser) -> None:
    d = MapThresholdConfig()
    parser.add_argument("--model", default=str(DEFAULT_BUNDLE),
                        help="model bundle, or 'ground_truth' for perfect perception (default: %(default)s)")
    parser.add_argument("--variant", default=d.variant, choices=GREENHOUSE_DATES, help="greenhouse variant (default: %(default)s)")
    parser.add_argument("--house-seed", type=int, default=d.house_seed, help="house layout seed (default: %(default)s; the demo uses 0)")
    parser.add_argument("--houses", default=None, help="several house seeds, comma-separated (with --variants: every pair); "
                        "each gets its own folder under --out, and a summary table and PNG compare them")
    parser.add_argument("--variants", default=None, help="several variants (dates), comma-separated, e.g. A,B")
    parser.add_argument("--look-seed", type=int, default=None,
                        help="another look of the house (floor, soil, paints, plant hue, light) drawn from this seed "
                             "(default: the house's default look)")
    parser.add_argument("--looks", default=None, help="several looks, comma-separated seeds, 'default' for the default look "
                        "(with --houses/--variants: every combination), e.g. default,1002,1003")
    parser.add_argument("--paths", default=",".join(str(i) for i in d.paths), help="paths to drive, comma-separated (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=d.seed, help="sensor noise seed (default: %(default)s)")
    parser.add_argument("--threshold", type=float, default=d.voxel_map.threshold,
                        help="the map's configured threshold, marked in the outputs (default: %(default)s)")
    parser.add_argument("--standing-net", default="on", choices=("on", "off"),
                        help="the map's standing-column safety net (default: %(default)s; off = the paper's map)")
    parser.add_argument("--standing-max-height", type=float, default=d.voxel_map.standing_max_height,
                        help="top of the band a standing column fills [m] (default: %(default)s)")
    add_map_settings_argument(parser)
    parser.add_argument("--max-frames", type=int, default=0, help="frames per path, 0 = the whole path (default: %(default)s)")
    parser.add_argument("--out", default="out/map_threshold", help="output folder (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")


def parse_looks(text: str) -> List[Optional[int]]:
    """``"default,1002"`` -> ``[None, 1002]``; ValueError names a value that is neither."""
    looks: List[Optional[int]] = []
    for item in (t.strip() for t in str(text).split(",")):
        if not item:
            continue
        if item == "default":
            looks.append(None)
            continue
        try:
            looks.append(int(item))
        except ValueError:
            raise ValueError(f"unknown look {item!r}: give a seed (an integer) or 'default'") from None
    return looks


def run(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        paths = tuple(comma_ints(args.paths))
        settings = map_settings(args.map_settings)
        for key in ("threshold", "standing_net", "standing_max_height"):
            if key in settings:
                raise ValueError(f"--map {key}=...: use --{key.replace('_', '-')}")
        cfg = MapThresholdConfig(variant=args.variant, house_seed=args.house_seed, look_seed=args.look_seed, paths=paths, seed=args.seed,
                                 max_frames=args.max_frames,
                                 voxel_map=VoxelMapConfig(threshold=args.threshold, standing_net=args.standing_net == "on",
                                                          standing_max_height=args.standing_max_height, **settings))
        several = args.houses is not None or args.variants is not None or args.looks is not None
        houses = comma_ints(args.houses if args.houses is not None else args.house_seed)
        variants = comma_words(args.variants if args.variants is not None else args.variant)
        for v in variants:
            if v not in GREENHOUSE_DATES:
                raise ValueError(f"unknown variant {v!r}; choose from {', '.join(GREENHOUSE_DATES)}")
        looks = parse_looks(args.looks) if args.looks is not None else [args.look_seed]
        if not houses or not variants or not looks:
            raise ValueError("--houses, --variants and --looks need at least one value each")
    except ValueError as e:
        sys.stderr.write(f"trav_nav map-threshold: {e}\n")
        return 2
    perception = load(args)
    if perception is None:
        return 2
    if several:
        summary = evaluate_houses(cfg, perception, [(h, v, k) for h in houses for v in variants for k in looks], args.out,
                                  label=Path(args.model).name if args.model != "ground_truth" else "ground_truth")
        print((Path(args.out) / "map_threshold_summary.md").read_text())
        print(f"figure: {Path(args.out) / 'map_threshold_summary.png'}; per house and date: {args.out}/house<seed>_<date>[_look<seed>]/")
        return 0 if all(r["frames"] for r in summary["rows"]) else 1
    report = evaluate(cfg, perception, args.out)
    print((Path(args.out) / "map_threshold.md").read_text())
    print(f"figure: {Path(args.out) / 'map_threshold.png'}, data: {Path(args.out) / 'map_threshold.json'}")
    return 0 if report["frames"] else 1
