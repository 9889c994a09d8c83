"""``trav_nav unseen-objects``: do objects that no training step saw stop the robot?

The recognition network frees whatever it calls traversable plant, and a greenhouse always holds
objects and colours that no training image showed. This experiment places such objects
(:mod:`trav_nav.sim.unseen`: posts, poles, crates, buckets, a person's legs, of random colours
and textures) in and beside the paths of houses the bundle was not trained on, and measures,
for each bundle, with the map's standing-column safety net on and off:

* **forward motion**: the share of frames in which an object inside the safety controller's box
  yields at least ``min_points`` obstacle points (points of the obstacle cloud inside the box
  and within ``attribution_radius`` of the object's footprint). The object counts as inside the
  box when a reference map, fed the same frames but the simulator's part ids, holds at least
  ``min_points`` of its voxels there: the object as a voxel map can see it (the box reaches
  0.5 m ahead of the body's front; voxel centroids lie up to half a voxel behind a surface);
* **move_base's costmap**: the share of frames in which the object has at least one obstacle
  point inside one of the costmap's marking bands (``config/costmap_common_params.yaml``: the
  obstacle layer 0.1-0.6 m, the low layer 0.07-0.2 m), over the frames in which its footprint
  lies within 0.5 m (and, separately, 1.5 m) of the body's front edge and the reference map has
  a voxel of it in a band;
* **closed loop**: forward-motion trials (the controller of
  :mod:`trav_nav.control.safety`) on paths with objects in them: collisions.

One drive per object, alone in the house: the robot starts ``approach`` metres before it on the
path's centre line and drives open-loop at the controller's speed, a frame every
``perception_period``, until its front edge touches the object's footprint (objects in the body's
way) or the object is behind the box. The voxel maps with and without the net are fed the same predictions.

A stand-in for "a network that calls everything traversable plant" (:class:`PlantEverywhere`)
measures the net alone: with it, the map without the net frees every object.
"""

import logging
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from trav_nav.base.classes import PLANT
from trav_nav.base.geometry import invert, transform_points
from trav_nav.control.safety import SafetyConfig
from trav_nav.experiments.closed_loop import GroundTruthPerception, GroundTruthPrediction, TrialConfig, TrialWorld
from trav_nav.mapping.pipeline import PerceptionPipeline
from trav_nav.mapping.voxel_map import VoxelMap, VoxelMapConfig

log = logging.getLogger(__name__)

#: Houses none of the bundles was trained on (house 0: the default bundle's) nor tuned on (house 1).
DEFAULT_HOUSES: Tuple[Tuple[str, int], ...] = (("A", 2), ("B", 2), ("A", 3), ("B", 3), ("A", 4), ("B", 4), ("A", 5), ("B", 5))
#: Marking bands of the costmap layers fed by the obstacle cloud [m] (config/costmap_common_params.yaml).
COSTMAP_BANDS: Tuple[Tuple[float, float], ...] = ((0.1, 0.6), (0.07, 0.2))


class PlantEverywhere(GroundTruthPerception):
    """A network that calls every pixel traversable plant (confident likelihood tables): what the
    safety net must survive. Pixels with no depth are dropped by the map as always."""

    name = "plant_everywhere"

    def predict(self, rgb: np.ndarray) -> GroundTruthPrediction:
        h, w = self._frame.cls.shape
        return GroundTruthPrediction(np.full((h, w), PLANT, np.uint8), np.ones((h, w), np.float32))


@dataclass
class UnseenConfig:
    """The drives and what is scored (distances in metres, times in seconds)."""

    houses: Sequence[Tuple[str, int]] = DEFAULT_HOUSES
    look_seed: Optional[int] = None  # another look of every house (trav_nav.sim.greenhouse)
    objects_per_house: int = 5
    object_seed: int = 0
    in_path_fraction: float = 0.6
    x_range: Tuple[float, float] = (1.5, 6.5)  # object centres along the path
    approach: float = 2.2  # start this far before the object's centre
    perception_period: float = 0.3  # sim time between frames, as the closed-loop trials
    attribution_radius: float = 0.1  # an obstacle point this close to the footprint is the object's
    near: float = 0.5  # the box's reach ahead of the front edge (x_max 0.8 - body half length 0.3)
    far: float = 1.5  # costmap: also scored within this distance
    seed: int = 0  # sensor noise
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    voxel_map: VoxelMapConfig = field(default_factory=VoxelMapConfig)

    def __post_init__(self) -> None:
        if isinstance(self.safety, dict):
            self.safety = SafetyConfig(**self.safety)
        if isinstance(self.voxel_map, dict):
            self.voxel_map = VoxelMapConfig(**self.voxel_map)
        self.houses = tuple((str(v), int(s)) for v, s in self.houses)
        if not self.houses or self.objects_per_house < 1:
            raise ValueError("need at least one house and one object per house")
        if not 0 < self.near <= self.far:
            raise ValueError(f"need 0 < near <= far, got {self.near}, {self.far}")


def house_objects(cfg: UnseenConfig, variant: str, house_seed: int, path_index: int = 0) -> List[Dict[str, Any]]:
    """The objects of one house (dicts of :class:`~trav_nav.sim.unseen.UnseenObject` fields)."""
    from trav_nav.sim.greenhouse import GreenhouseConfig
    from trav_nav.sim.unseen import sample_unseen_objects

    house = GreenhouseConfig(seed=house_seed, variant=variant)
    rng = np.random.default_rng([cfg.object_seed, house_seed, ord(variant)])
    objs = sample_unseen_objects(house, rng, cfg.objects_per_house, path_index=path_index, x_range=tuple(cfg.x_range),
                                 in_path_fraction=cfg.in_path_fraction)
    return [o.as_dict() for o in objs]


def _footprint_halfplanes(footprint: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Outward unit normals (K, 2) and offsets (K,) of a counter-clockwise convex polygon:
    ``max(n . p - c)`` is the distance of a point outside it (a lower bound at the corners)."""
    a = np.asarray(footprint, np.float64)
    e = np.roll(a, -1, axis=0) - a
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return n, np.einsum("ij,ij->i", n, a)


def _near_footprint(points_xy: np.ndarray, planes: Tuple[np.ndarray, np.ndarray], radius: float) -> np.ndarray:
    n, c = planes
    if points_xy.shape[0] == 0:
        return np.zeros(0, bool)
    return (points_xy @ n.T - c).max(axis=1) <= radius


@dataclass
class FrameScore:
    """One frame of one drive, per map (``net`` True / False). The reference is a map of the
    simulator's part ids fed the same frames (same voxels, same staleness): it says where the
    object is as a map can see it."""

    house: str
    kind: str
    object_index: int
    in_path: bool
    net: bool
    gap: float  # front edge -> footprint [m]
    truth_box_points: int  # voxels of the object (part map) inside the box
    truth_costmap_points: int  # voxels of the object (part map) in a costmap marking band
    box_points: int  # obstacle points in the box attributed to the object
    costmap_points: int  # obstacle points in a costmap marking band attributed to the object


def _in_box(points_base: np.ndarray, s: SafetyConfig) -> np.ndarray:
    p = points_base
    return ((p[:, 0] >= s.x_min) & (p[:, 0] <= s.x_max) & (p[:, 1] >= s.y_min) & (p[:, 1] <= s.y_max)
            & (p[:, 2] >= s.z_min) & (p[:, 2] <= s.z_max))


def _in_costmap_bands(z: np.ndarray) -> np.ndarray:
    band = np.zeros(z.shape, bool)
    for lo, hi in COSTMAP_BANDS:
        band |= (z >= lo) & (z <= hi)
    return band


def drive_to_object(cfg: UnseenConfig, perception, variant: str, house_seed: int, objects: List[Dict[str, Any]],
                    index: int) -> List[FrameScore]:
    """Drive at object ``index`` of ``objects`` (placed alone in the house) and score every frame."""
    from trav_nav.base.parts import PART_IDS
    from trav_nav.experiments.map_threshold import _PartPrediction, part_map
    from trav_nav.sim.unseen import UnseenObject, front_edge_distance

    target = UnseenObject(**objects[index])
    footprint = target.footprint()  # (K, 2) world
    trial = TrialConfig(scenario="unseen", seed=cfg.seed, variant=variant, house_seed=house_seed, path_index=0,
                        start_jitter=0.0, unseen_objects=[objects[index]], look_seed=cfg.look_seed)
    world = TrialWorld(trial)
    try:
        path = world.path
        heading = path.heading
        along = np.array([math.cos(heading), math.sin(heading)])
        lateral = (footprint - path.start[:2]) @ np.array([-along[1], along[0]])  # left of the centre line
        s_object = float((np.array([target.x, target.y]) - path.start[:2]) @ along)
        start = path.start[:2] + along * max(s_object - cfg.approach, -1.0)
        world.sim.reset(float(start[0]), float(start[1]), heading)
        maps = {}
        for net in (True, False):
            vmap = VoxelMap(replace(cfg.voxel_map, standing_net=net, geometry_only=False), perception.class_likelihood,
                            perception.trav_likelihood)
            maps[net] = PerceptionPipeline(perception, vmap, clouds_in_camera_frame=False)
        parts = _PartPrediction()
        truth = PerceptionPipeline(parts, part_map(cfg.voxel_map), clouds_in_camera_frame=False)
        unseen_part = PART_IDS["unseen"]
        s = cfg.safety
        hl, hw = world.robot.config.length / 2, world.robot.config.width / 2
        planes = _footprint_halfplanes(footprint)
        footprint_3d = np.c_[footprint, np.zeros(len(footprint))]
        blocks = bool(lateral.min() < hw and lateral.max() > -hw)  # in the body's way
        in_path = bool(abs(float(np.mean([lateral.min(), lateral.max()]))) <= 0.2 + 1e-6)
        dt = trial.control_period
        steps = max(1, int(round(cfg.perception_period / dt)))
        label = f"{variant}{house_seed}"
        out: List[FrameScore] = []
        for k in range(int(math.ceil((cfg.approach + 2.0) / (s.speed * cfg.perception_period)))):
            T_world_base = world.robot.T_world_base
            T_base_world = invert(T_world_base)
            gap = front_edge_distance(footprint, T_world_base, hl, hw)
            if transform_points(T_base_world, footprint_3d)[:, 0].max() < s.x_min:  # behind the box: done
                break
            frame = world.render()
            if hasattr(perception, "set_frame"):
                perception.set_frame(frame)
            parts.frame = frame
            t = k * cfg.perception_period
            truth.process(frame.rgb, frame.depth, frame.camera, frame.T_world_camera, t)
            ts = truth.map.snapshot()
            obj = ts.centroids[ts.labels == unseen_part]
            truth_box = int(_in_box(transform_points(T_base_world, obj), s).sum())
            truth_band = int(_in_costmap_bands(obj[:, 2]).sum())
            for net, pipeline in maps.items():
                pipeline.process(frame.rgb, frame.depth, frame.camera, frame.T_world_camera, t)
                pts = pipeline.map.snapshot().obstacle_points  # world frame
                mine = pts[_near_footprint(pts[:, :2].astype(np.float64), planes, cfg.attribution_radius)]
                out.append(FrameScore(label, target.kind, index, in_path, net, round(float(gap), 3), truth_box, truth_band,
                                      int(_in_box(transform_points(T_base_world, mine), s).sum()),
                                      int(_in_costmap_bands(mine[:, 2]).sum())))
            if blocks and gap <= 0.02:
                break
            if any(world.step(s.speed, 0.0, dt) is not None for _ in range(steps)):
                break  # touched something
        return out
    finally:
        world.close()


def score(frames: List[FrameScore], cfg: UnseenConfig) -> Dict[str, Any]:
    """Shares per net setting, overall and per object kind; also the worst object."""
    out: Dict[str, Any] = {}
    for net in (True, False):
        fs = [f for f in frames if f.net == net]
        row: Dict[str, Any] = {}
        groups = {"all": fs}
        for f in fs:
            groups.setdefault(f.kind, []).append(f)
        for name, g in groups.items():
            in_box = [f for f in g if f.truth_box_points >= cfg.safety.min_points]
            near = [f for f in g if f.gap <= cfg.near and f.truth_costmap_points >= 1]
            far = [f for f in g if f.gap <= cfg.far and f.truth_costmap_points >= 1]
            per_object: Dict[Tuple[str, int], List[bool]] = {}
            for f in in_box:
                per_object.setdefault((f.house, f.object_index), []).append(f.box_points >= cfg.safety.min_points)
            row[name] = {
                "objects": len({(f.house, f.object_index) for f in g}),
                "box_frames": len(in_box),
                "box_detected": sum(f.box_points >= cfg.safety.min_points for f in in_box),
                "near_frames": len(near),
                "costmap_near_marked": sum(f.costmap_points >= 1 for f in near),
                "far_frames": len(far),
                "costmap_far_marked": sum(f.costmap_points >= 1 for f in far),
                "worst_object_box_share": min((float(np.mean(v)) for v in per_object.values()), default=None),
            }
        out["net_on" if net else "net_off"] = row
    return out


def _share(n: int, d: int) -> str:
    return "-" if d == 0 else f"{100.0 * n / d:.1f} %"


def _pct(n: int, d: int) -> str:
    return "-" if d == 0 else f"{_share(n, d)} ({n}/{d})"


def markdown(results: Dict[str, Dict[str, Any]]) -> str:
    """One row per bundle and net setting, then per-kind rows."""
    lines = ["| perception | safety net | objects | forward: box frames with >= min_points | costmap: marked within 0.5 m "
             "| costmap: marked within 1.5 m | worst object (box) | closed loop: trials, collisions |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name, r in results.items():
        for key, label in (("net_on", "on"), ("net_off", "off (paper)")):
            a = r["scores"][key]["all"]
            worst = a["worst_object_box_share"]
            cl = r.get("closed_loop", {}).get(key)
            closed = "-" if cl is None else f"{cl['trials']}, {cl['collisions']}"
            lines.append(f"| {name} | {label} | {a['objects']} | {_pct(a['box_detected'], a['box_frames'])} | "
                         f"{_pct(a['costmap_near_marked'], a['near_frames'])} | {_pct(a['costmap_far_marked'], a['far_frames'])} | "
                         f"{'-' if worst is None else f'{100 * worst:.0f} %'} | {closed} |")
    lines += ["", "Per kind (forward box detection, net on / net off):", "",
              "| perception | " + " | ".join(("post", "pole", "crate", "bucket", "legs")) + " |", "|---|" + "---:|" * 5]
    for name, r in results.items():
        cells = []
        for kind in ("post", "pole", "crate", "bucket", "legs"):
            on, off = r["scores"]["net_on"].get(kind), r["scores"]["net_off"].get(kind)
            if on is None:
                cells.append("-")
            else:
                cells.append(f"{_share(on['box_detected'], on['box_frames'])} / {_share(off['box_detected'], off['box_frames'])}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(results: Dict[str, Dict[str, Any]], path, title: str) -> None:
    """PNG: forward-box detection share per kind, per perception, net on vs off."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from trav_nav.base.io_utils import save_figure

    kinds = ["all", "post", "pole", "crate", "bucket", "legs"]
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.6), squeeze=False)
    for ax, (name, r) in zip(axes[0], results.items()):
        x = np.arange(len(kinds))
        for j, (key, colour, label) in enumerate((("net_on", "tab:green", "net on"), ("net_off", "tab:red", "net off (paper)"))):
            vals = []
            for kind in kinds:
                g = r["scores"][key].get(kind)
                vals.append(np.nan if not g or not g["box_frames"] else 100.0 * g["box_detected"] / g["box_frames"])
            ax.bar(x + (j - 0.5) * 0.38, vals, 0.38, color=colour, label=label)
        ax.set_xticks(x)
        ax.set_xticklabels(kinds, fontsize=8)
        ax.set_ylim(0, 118)
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("% frames: object in box yields >= min_points")
        ax.axhline(100, color="0.5", lw=0.6, ls="--")
        ax.legend(fontsize=7, loc="upper center", ncol=2, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def closed_loop(cfg: UnseenConfig, perception, net: bool, houses: Sequence[Tuple[str, int]]) -> Dict[str, Any]:
    """Forward-motion trials with the safety controller, one per house, objects in the path; collisions."""
    from trav_nav.experiments.closed_loop import run_trial

    trials = collisions = stopped = 0
    details = []
    for variant, house_seed in houses:
        objects = house_objects(replace(cfg, in_path_fraction=1.0), variant, house_seed)
        tc = TrialConfig(scenario="unseen", seed=cfg.seed, variant=variant, house_seed=house_seed, unseen_objects=objects,
                         look_seed=cfg.look_seed, safety=cfg.safety, stuck_time=15.0, settle_time=6.0,
                         voxel_map=replace(cfg.voxel_map, standing_net=net))
        res = run_trial(tc, perception)
        trials += 1
        collisions += res.collisions
        stopped += bool(res.stopped_before_post)
        details.append({"house": f"{variant}{house_seed}", "collisions": res.collisions, "stopped_before_object": res.stopped_before_post,
                        "stopping_distance": res.stopping_distance, "distance": res.distance})
    return {"trials": trials, "collisions": collisions, "stopped_before_object": stopped, "details": details}


def evaluate(cfg: UnseenConfig, perceptions: Dict[str, Any], out_dir, closed_loop_houses: Sequence[Tuple[str, int]] = (),
             progress: bool = True) -> Dict[str, Any]:
    """Drive every object of every house with each perception; write ``unseen_objects.{md,json,png}``."""
    from trav_nav.base.io_utils import write_json_atomic, write_text_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = [(v, h, house_objects(cfg, v, h)) for v, h in cfg.houses]
    results: Dict[str, Dict[str, Any]] = {}
    for name, perception in perceptions.items():
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=sum(len(o) for _, _, o in plan), desc=f"{name}: objects", unit="object")
        frames: List[FrameScore] = []
        for variant, house_seed, objects in plan:
            for i in range(len(objects)):
                frames += drive_to_object(cfg, perception, variant, house_seed, objects, i)
                if bar is not None:
                    bar.update(1)
        if bar is not None:
            bar.close()
        results[name] = {"scores": score(frames, cfg), "frames": [asdict(f) for f in frames]}
        if closed_loop_houses:
            results[name]["closed_loop"] = {("net_on" if net else "net_off"): closed_loop(cfg, perception, net, closed_loop_houses)
                                            for net in (True, False)}
    houses = ", ".join(f"{v}{h}" for v, h in cfg.houses)
    look = "default look" if cfg.look_seed is None else f"look {cfg.look_seed}"
    title = (f"Objects no training saw: houses {houses} ({look}), {cfg.objects_per_house} objects each, "
             f"box {cfg.safety.x_min:g}-{cfg.safety.x_max:g} m, min_points {cfg.safety.min_points}")
    report = {"title": title, "config": {**asdict(cfg), "houses": [list(h) for h in cfg.houses]},
              "closed_loop_houses": [list(h) for h in closed_loop_houses],
              "results": {k: {kk: vv for kk, vv in v.items() if kk != "frames"} for k, v in results.items()}}
    write_json_atomic(out / "unseen_objects.json", report)
    write_json_atomic(out / "unseen_objects_frames.json", {k: v["frames"] for k, v in results.items()})
    write_text_atomic(out / "unseen_objects.md", f"# {title}\n\n" + markdown(results))
    plot(results, out / "unseen_objects.png", title)
    return report
