"""The safety net's settings on the tuning house: cost in leaves freed, protection against objects
no training saw (prints a table, asserts nothing).

For each setting of the standing-column net (:class:`trav_nav.mapping.voxel_map.VoxelMapConfig`):

* cost: with ground-truth perception (every leaf traversable, nothing else), the share of leaf and
  leaf-stalk voxel-frames ahead of the robot that the map frees at threshold 0.5, on paths 0 and 1
  of house 1 A and B (``trav_nav.experiments.map_threshold``);
* protection: with ``PlantEverywhere`` (a network that calls every pixel traversable plant), the
  frames in which an object no training saw, inside the safety box, yields ``min_points``
  obstacle points, over 6 objects per house on house 1 A and B (``trav_nav.experiments.unseen_objects``);
* forward motion (``--forward``): one ground-truth forward trial on each path of house 1 B, whose
  long leaves reach down to the floor (``trav_nav.experiments.forward_grid``): paths traversed
  without an intervention, of 3.

House 1 is where the settings were chosen; the default bundle was trained on house 0, and the
results in the README use houses 0 and 2-5. About 5 min per setting on 2 idle cores, 3 min more
with ``--forward``.

    .venv/bin/python bench/bench_safety_net.py [--settings default,off,foot_top07] [--forward]
"""

import argparse
import os
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from trav_nav.experiments import map_threshold as mt  # noqa: E402
from trav_nav.experiments.closed_loop import GroundTruthPerception  # noqa: E402
from trav_nav.experiments.forward_grid import grid_cells, run_grid  # noqa: E402
from trav_nav.experiments.unseen_objects import PlantEverywhere, UnseenConfig, drive_to_object, house_objects, score  # noqa: E402
from trav_nav.mapping.voxel_map import VoxelMapConfig  # noqa: E402

SETTINGS = {
    "off": dict(standing_net=False),
    "foot3_nolids": dict(standing_foot_points=3, standing_roof_rings=0),
    "foot3": dict(standing_foot_points=3),
    "default": dict(),
    "band04_foot3_nolids": dict(standing_max_height=0.4, standing_foot_points=3, standing_roof_rings=0),
    # The foot's top below the tips of leaves that hang down towards the floor (0.1 m is the default).
    "foot_top07": dict(standing_foot_top=0.07),
    "foot_top06": dict(standing_foot_top=0.06),
    "foot_top05": dict(standing_foot_top=0.05),
    "foot_top06_foot7": dict(standing_foot_top=0.06, standing_foot_points=7),
    "foot02_top06_foot7": dict(standing_foot_height=0.02, standing_foot_top=0.06, standing_foot_points=7),
    # Lids on the boundary between two voxel layers: two voxels whose centroids lie this close
    # (0.03 m is the default; 0: one-voxel lids only, the rule before 2026-12-24).
    "lid0": dict(standing_lid_thickness=0.0),
    "lid005": dict(standing_lid_thickness=0.05),
}


def forward(vm: VoxelMapConfig) -> str:
    """Ground-truth forward trials on paths 0-2 of house 1 B: traversed without an intervention, of 3 (stops)."""
    with tempfile.TemporaryDirectory() as tmp:
        rows = run_grid(grid_cells([1], ["B"], [0, 1, 2]), GroundTruthPerception(), tmp, trials=1, resume=False, progress=False,
                        voxel_map=vm)["rows"]
    clean = sum(r["traversed"] - r["traversed_intervened"] for r in rows)
    return f"{clean} / {len(rows)} ({sum(r['stops'] for r in rows)} stops, {sum(r['collisions'] for r in rows)} collisions)"


def measure(name: str, with_forward: bool) -> str:
    vm = replace(VoxelMapConfig(), **SETTINGS[name])
    freed = []
    for variant in ("A", "B"):
        cfg = mt.MapThresholdConfig(variant=variant, house_seed=1, paths=(0, 1), voxel_map=vm)
        s = mt.VoxelSamples.concatenate([mt.collect_samples(cfg, GroundTruthPerception(), p) for p in cfg.paths])
        c = mt.threshold_curve(s, [0.5])
        freed.append(f"{100 * c['groups']['leaf']['freed'][0]:.1f} / {100 * c['groups']['stalk']['freed'][0]:.1f}")
    ucfg = UnseenConfig(houses=(("A", 1), ("B", 1)), objects_per_house=6, object_seed=11, voxel_map=vm)
    frames = []
    for variant, house in ucfg.houses:
        objects = house_objects(ucfg, variant, house)
        for i in range(len(objects)):
            frames += drive_to_object(ucfg, PlantEverywhere(), variant, house, objects, i)
    # drive_to_object feeds a map with the net and one without: the configured one is "net_on"
    # unless the setting switches the net off.
    scores = score(frames, ucfg)["net_on" if vm.standing_net else "net_off"]
    a = scores["all"]
    crates = scores.get("crate", {"box_detected": 0, "box_frames": 0})
    row = (f"| {name} | {freed[0]} | {freed[1]} | {a['box_detected']} / {a['box_frames']} | "
           f"{crates['box_detected']} / {crates['box_frames']} |")
    return row + (f" {forward(vm)} |" if with_forward else "")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated names of %(default)s")
    p.add_argument("--forward", action="store_true", help="add ground-truth forward trials on house 1 B (3 min per setting)")
    args = p.parse_args()
    names = [n.strip() for n in args.settings.split(",") if n.strip()]
    unknown = [n for n in names if n not in SETTINGS]
    if unknown:
        p.error(f"unknown setting(s) {', '.join(unknown)}; known: {', '.join(SETTINGS)}")
    extra = " B forward, ground truth: clean / paths |" if args.forward else ""
    print("| setting | A: leaves / stalks freed % | B: leaves / stalks freed % | object frames held | of them crates |" + extra)
    print("| --- | ---: | ---: | ---: | ---: |" + (" ---: |" if args.forward else ""))
    for name in names:
        print(measure(name, args.forward), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
