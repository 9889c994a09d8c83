"""``trav_nav unseen-objects``: see :mod:`trav_nav.experiments.unseen_objects`."""

import logging
import sys
from pathlib import Path
from typing import Any, Dict, Tuple

from ..base.constants import DEFAULT_BUNDLE
from ..experiments.closed_loop import GroundTruthPerception
from ..experiments.unseen_objects import PlantEverywhere, UnseenConfig, evaluate
from ..mapping.voxel_map import VoxelMapConfig
from .common import map_settings


def _houses(text: str) -> Tuple[Tuple[str, int], ...]:
    out = []
    for item in (t.strip() for t in str(text).split(",") if t.strip()):
        if item[0] not in "AB" or not item[1:].isdigit():
            raise ValueError(f"houses are <variant><seed> items like A2,B3; got {item!r}")
        out.append((item[0], int(item[1:])))
    return tuple(out)


def add_arguments(parser) -> None:
    d = UnseenConfig()
    parser.add_argument("--model", action="append", default=None,
                        help="model bundle(s), 'ground_truth' or 'plant_everywhere' (repeatable; default: the shipped bundle "
                             f"{DEFAULT_BUNDLE.name} and plant_everywhere)")
    parser.add_argument("--houses", default=",".join(f"{v}{s}" for v, s in d.houses),
                        help="houses as <variant><seed> (default: %(default)s; the bundle was trained on house 0, tuned on 1)")
    parser.add_argument("--look-seed", type=int, default=None, help="another look of every house (default: the default look)")
    parser.add_argument("--objects", type=int, default=d.objects_per_house, help="objects per house (default: %(default)s)")
    parser.add_argument("--object-seed", type=int, default=d.object_seed, help="seed of the objects (default: %(default)s)")
    parser.add_argument("--closed-loop-houses", default="A2,B3",
                        help="houses of the closed-loop trials, objects in the path ('' = none; default: %(default)s)")
    parser.add_argument("--map", dest="map_settings", action="append", default=[], metavar="KEY=VALUE",
                        help="a setting of the voxel map (a field of trav_nav.mapping.voxel_map.VoxelMapConfig), e.g. "
                             "--map standing_foot_top=0.07; repeatable; not standing_net: the command measures the map "
                             "with the safety net on and off")
    parser.add_argument("--out", default="out/unseen_objects", help="output folder (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")


def run(args) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        settings = map_settings(args.map_settings)
        if "standing_net" in settings:
            raise ValueError("--map standing_net: the command measures the map with the safety net on and off")
        cfg = UnseenConfig(houses=_houses(args.houses), look_seed=args.look_seed, objects_per_house=args.objects,
                           object_seed=args.object_seed, voxel_map=VoxelMapConfig(**settings))
        closed_houses = _houses(args.closed_loop_houses)
    except ValueError as e:
        sys.stderr.write(f"trav_nav unseen-objects: {e}\n")
        return 2
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    perceptions: Dict[str, Any] = {}
    for model in args.model or [str(DEFAULT_BUNDLE), "plant_everywhere"]:
        if model == "plant_everywhere":
            perceptions[model] = PlantEverywhere()
        elif model == "ground_truth":
            perceptions[model] = GroundTruthPerception()
        else:
            from trav_nav.experiments.closed_loop import BundlePerception
            from trav_nav.model.bundle import BundleError, load_bundle

            try:
                perceptions[Path(model).stem] = BundlePerception(load_bundle(model))
            except BundleError as e:
                sys.stderr.write(f"trav_nav unseen-objects: {e}\n")
                return 2
    evaluate(cfg, perceptions, args.out, closed_houses)
    print((Path(args.out) / "unseen_objects.md").read_text())
    print(f"figure: {Path(args.out) / 'unseen_objects.png'}, data: {Path(args.out) / 'unseen_objects.json'}")
    return 0

