"""Arguments and loaders shared by the closed-loop subcommands (demo, navigation-report,
map-threshold, unseen-objects)."""

import argparse
import sys
from pathlib import Path
from typing import Callable, List

from ..base.constants import DEFAULT_BUNDLE, GREENHOUSE_DATES, PAPER_THRESHOLD
from ..mapping.voxel_map import VoxelMapConfig


def add_common_arguments(parser: argparse.ArgumentParser, trials: int, out: str) -> None:
    parser.add_argument("--model", default=str(DEFAULT_BUNDLE),
                        help="model bundle, or 'ground_truth' for perfect perception from the simulator (default: %(default)s)")
    parser.add_argument("--trials", type=int, default=trials, help="trials per method (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial (sensor noise, start jitter)")
    parser.add_argument("--variant", default="A", choices=GREENHOUSE_DATES, help="greenhouse variant (default: %(default)s)")
    parser.add_argument("--path-length", type=float, default=7.5, help="path length [m] (default: %(default)s, as in the paper)")
    parser.add_argument("--house-seed", type=int, default=0, help="greenhouse layout seed (default: %(default)s)")
    parser.add_argument("--path", type=int, default=0, help="which path of the house to drive, 0-2 (default: %(default)s)")
    add_map_arguments(parser)
    parser.add_argument("--out", default=out, help="output folder (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")


def add_map_arguments(parser: argparse.ArgumentParser) -> None:
    """``--threshold`` and ``--standing-net`` (read by :func:`map_overrides`)."""
    parser.add_argument("--threshold", type=float, default=None,
                        help=f"the voxel map's P(traversable) threshold (default: the map's, {VoxelMapConfig.threshold}; "
                             f"the paper: {PAPER_THRESHOLD})")
    parser.add_argument("--standing-net", default="on", choices=("on", "off"),
                        help="the map's standing-column safety net (default: %(default)s; off = the paper's map)")
    add_map_settings_argument(parser)


def add_map_settings_argument(parser: argparse.ArgumentParser) -> None:
    """``--map KEY=VALUE`` (repeatable; read by :func:`map_settings`)."""
    parser.add_argument("--map", dest="map_settings", action="append", default=[], metavar="KEY=VALUE",
                        help="any other setting of the voxel map (a field of trav_nav.mapping.voxel_map.VoxelMapConfig, "
                             "as config/perception.yaml's voxel_map names it), e.g. --map standing_foot_top=0.07; repeatable")


def comma_ints(text) -> List[int]:
    """``"0, 2,"`` -> ``[0, 2]`` (ValueError on a value that is not an integer)."""
    return [int(v) for v in str(text).split(",") if v.strip()]


def comma_words(text) -> List[str]:
    """``"A, B,"`` -> ``["A", "B"]``."""
    return [v.strip() for v in str(text).split(",") if v.strip()]


def load(args):
    """The perception of ``--model`` (exits with a clear message when the bundle is missing)."""
    from trav_nav.experiments.closed_loop import load_perception

    if args.model != "ground_truth" and not Path(args.model).is_file():
        sys.stderr.write(f"trav_nav: model bundle {args.model} not found; build it with `make model` "
                         "or pass --model ground_truth for perfect perception\n")
        return None
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    return load_perception(args.model)


def plan_overrides(args) -> dict:
    """TrialConfig fields set by the common arguments beyond trials, seed, variant and path length."""
    from trav_nav.sim.world import GreenhouseConfig

    paths = GreenhouseConfig().num_paths
    if not 0 <= args.path < paths:
        raise ValueError(f"--path must be 0-{paths - 1} (the house has {paths} paths), got {args.path}")
    return {"house_seed": args.house_seed, "path_index": args.path, **map_overrides(args)}


def map_settings(items) -> dict:
    """``["standing_foot_top=0.07", ...]`` (``--map``) -> VoxelMapConfig fields with values of the
    field's type; ValueError naming the item on an unknown key or a bad value."""
    import dataclasses

    types = {f.name: type(f.default) for f in dataclasses.fields(VoxelMapConfig)}
    out = {}
    for item in items:
        key, sep, text = str(item).partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key or not text:
            raise ValueError(f"--map {item!r}: expected KEY=VALUE")
        if key not in types:
            raise ValueError(f"--map {item!r}: unknown voxel map setting {key!r}; known: {', '.join(sorted(types))}")
        kind = types[key]
        try:
            if kind is bool:
                if text.lower() not in ("true", "false", "on", "off", "1", "0"):
                    raise ValueError(text)
                value = text.lower() in ("true", "on", "1")
            else:
                value = kind(float(text)) if kind is int and float(text).is_integer() else kind(text)
        except ValueError:
            wanted = {bool: "true or false", int: "an integer", float: "a number"}.get(kind, kind.__name__)
            raise ValueError(f"--map {item!r}: {key} takes {wanted}, got {text!r}") from None
        out[key] = value
    return out


def map_overrides(args) -> dict:
    """``{"voxel_map": VoxelMapConfig(...)}`` from ``--threshold``, ``--standing-net`` and ``--map``,
    or {} for the defaults; ValueError on a bad or contradictory setting."""
    voxel_map = map_settings(getattr(args, "map_settings", []))
    for key, value in (("threshold", args.threshold), ("standing_net", False if args.standing_net == "off" else None)):
        if value is None:
            continue
        if key in voxel_map and voxel_map[key] != value:
            raise ValueError(f"--map {key}={voxel_map[key]} contradicts --{key.replace('_', '-')}")
        voxel_map[key] = value
    return {"voxel_map": VoxelMapConfig(**voxel_map)} if voxel_map else {}


def run_closed_loop(args, command: str, make_plan: Callable[..., list], title: str) -> int:
    """Load ``--model``, build the plan (``make_plan(**plan_overrides(args))``), run it into
    ``--out`` and print the table; 2 with a message on a missing bundle or a bad argument."""
    from ..experiments.closed_loop import markdown_table, run_experiments

    perception = load(args)
    if perception is None:
        return 2
    try:
        plan = make_plan(**plan_overrides(args))
    except ValueError as e:
        sys.stderr.write(f"trav_nav {command}: {e}\n")
        return 2
    report = run_experiments(plan, perception, args.out, title)
    print(markdown_table(report["rows"], plan[0].safety.cloud_timeout))
    print(f"report: {Path(args.out) / 'report.md'}, figure: {Path(args.out) / 'topdown.png'}")
    return 0
