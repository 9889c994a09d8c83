"""``trav_nav map-threshold``: the voxel map's traversability threshold, measured where the
decision is made, per voxel.

The paper picks its threshold (0.75) from the pixel-level IoU of the TEM output on labelled
images and uses it for the voxel map too. In the map, the threshold is applied to something
else: the Bayes posterior P(traversable | z_1..t) of a voxel, built from the calibrated
likelihood tables. Its best value depends on those tables and on how many, and how noisy, the
observations of a voxel are, so it is measured here on the map itself.

The robot drives the centre line of paths of a simulated greenhouse (open loop, constant speed,
a frame every ``perception_period`` as in the closed-loop trials). Each frame feeds two maps with
the same points: the deployed one (the bundle's classes and traversability, the node's
:class:`~trav_nav.mapping.voxel_map.VoxelMapConfig`) and a ground-truth one that fuses the
simulator's part ids (leaf, branch, stem, post, ...). After every frame, every voxel of the
deployed map inside ``region`` (the space the robot is about to drive through, base_link) is one
sample: its fused class, its P(traversable) and the part that dominates it. The region spans
the path and the stem lines of both rows, so that stems and fruit are scored next to the leaves.
A voxel is free at threshold t when its class is plant, P(traversable) > t and (with the map's
safety net on) its column does not stand on the floor, as in the map.
Per t:

* traversable voxels (ground-truth leaf or branch) freed: true positives; kept as obstacles: false
  negatives (the robot stops for them);
* every other voxel (stems, fruit, posts, pipes, walls, floor patches above ``region``'s floor)
  freed: false positives (the robot would drive into them);
* IoU = TP / (TP + FP + FN), the paper's criterion, here over voxel-frames.

Voxel-frames weight a voxel by the time it spends ahead of the robot, which is what the safety
controller sees. Use a house that the demo does not use (``house_seed`` 1, the demo's is 0), so
that the threshold is not chosen on the trials that report it.

This is an evaluation with the simulator's labels, like the paper's 33 labelled test images:
it sets one scalar of the deployment, it trains nothing.
"""

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from trav_nav.base.classes import GROUND, PLANT
from trav_nav.base.constants import PAPER_THRESHOLD
from trav_nav.base.geometry import invert, transform_points
from trav_nav.base.parts import NUM_PARTS, PART_TO_TRAVERSABLE, PARTS
from trav_nav.control.safety import SafetyConfig, points_in_box
from trav_nav.experiments.closed_loop import HOLD_CAUSES, GroundTruthPrediction, TrialConfig, TrialWorld, hold_causes
from trav_nav.mapping.pipeline import PerceptionPipeline
from trav_nav.mapping.voxel_map import VoxelMap, VoxelMapConfig

#: Part groups whose freed fraction is reported separately: the traversable leaves and leaf stalks
#: (the simulator's "branch": thin side shoots and stalks), and the non-traversable parts.
PART_GROUPS: Dict[str, Tuple[str, ...]] = {
    "leaf": ("leaf", "foliage", "grass"),
    "stalk": ("branch",),
    "stem": ("stem", "trunk"),
    "fruit": ("fruit",),
    "artificial": ("pipe", "post", "wall", "roof_frame", "crate", "hose", "building", "car", "pole", "fence"),
}


@dataclass
class MapThresholdConfig:
    """Drives and the region whose voxels are scored (a base_link box [m] with the safety box's
    field names, tested with :func:`trav_nav.control.safety.points_in_box`)."""

    variant: str = "A"
    house_seed: int = 1  # not the demo's house (0)
    look_seed: Optional[int] = None  # None: the house's default look; an int: another look (trav_nav.sim.greenhouse)
    paths: Sequence[int] = (0, 1, 2)
    path_length: float = 7.5
    seed: int = 0  # sensor noise
    speed: float = 0.1  # [m/s] as the safety controller
    perception_period: float = 0.3  # [s] sim time between frames, as the closed-loop trials
    start_offset: float = -0.6  # [m] before the path entrance
    end_margin: float = 0.3  # [m] the drive ends this far before the path end
    x_min: float = 0.2  # region: from the safety box's back edge ...
    x_max: float = 2.0  # ... to 2 m ahead,
    y_min: float = -0.9  # across the path (1 m) and both rows' stems (at +-0.75 m),
    y_max: float = 0.9
    z_min: float = 0.1
    z_max: float = 1.0
    max_frames: int = 0  # per path, 0 = the whole path
    voxel_map: VoxelMapConfig = field(default_factory=VoxelMapConfig)
    #: the safety controller's box and min_points, for the holds (:func:`hold_summary`)
    safety: SafetyConfig = field(default_factory=SafetyConfig)

    def __post_init__(self) -> None:
        if isinstance(self.voxel_map, dict):
            self.voxel_map = VoxelMapConfig(**self.voxel_map)
        if isinstance(self.safety, dict):
            self.safety = SafetyConfig(**self.safety)
        self.safety.validate()
        if not (self.x_min < self.x_max and self.y_min < self.y_max and self.z_min < self.z_max):
            raise ValueError("region must have x_min < x_max, y_min < y_max, z_min < z_max")
        if self.speed <= 0 or self.perception_period <= 0:
            raise ValueError("speed and perception_period must be positive")
        if not len(self.paths):
            raise ValueError("need at least one path")


class _PartPrediction:
    """Ground truth for the part map: labels = the simulator's part ids of the frame."""

    def __init__(self) -> None:
        self.frame = None

    def predict(self, rgb: np.ndarray) -> GroundTruthPrediction:
        return GroundTruthPrediction(self.frame.part, self.frame.trav.astype(np.float32))


def part_map(voxel_map: VoxelMapConfig) -> VoxelMap:
    """A voxel map that fuses part ids (NUM_PARTS classes, one observation 99 % reliable),
    with ``voxel_map``'s grid, ranges and clamps, every label voting."""
    C = NUM_PARTS
    likelihood = np.full((C, C), 0.01 / (C - 1))
    np.fill_diagonal(likelihood, 0.99)
    cfg = replace(voxel_map, num_classes=C, geometry_only=False, ground_max_height=math.inf)
    return VoxelMap(cfg, likelihood, np.full((2, voxel_map.trav_bins), 1.0 / voxel_map.trav_bins))


#: (NUM_PARTS,) bool: parts the robot must stop for, in the safety box: neither traversable nor ground,
#: nor void, sky or roof glazing (which the box, 0.1-1 m high, does not hold).
PART_BLOCKS = np.array([not p.traversable and p.cls != GROUND and p.name not in ("void", "sky", "roof_glass") for p in PARTS])


#: What the ground truth says the obstacle voxels in the safety box are (their causes:
#: :data:`~trav_nav.experiments.closed_loop.HOLD_CAUSES`): the part groups of :data:`PART_GROUPS`, "floor"
#: (ground parts) and "other" (any other part, or no ground-truth voxel at that key).
HOLD_TRUTH = tuple(PART_GROUPS) + ("floor", "other")
_TRUTH_INDEX = np.array([next((i for i, members in enumerate(PART_GROUPS.values()) if p.name in members),
                              len(PART_GROUPS) if p.cls == GROUND else len(PART_GROUPS) + 1) for p in PARTS], np.int64)


def _no_frames() -> np.ndarray:
    return np.zeros(0, np.int32)


def _no_frames_by(columns: int):
    return lambda: np.zeros((0, columns), np.int32)


@dataclass
class VoxelSamples:
    """Scored voxel-frames: the deployed map's class and P(traversable), the ground-truth part;
    and per frame, in the safety controller's box: the deployed map's obstacle voxels and the
    ground-truth map's voxels of parts that block (:data:`PART_BLOCKS`)."""

    freeable: np.ndarray  # (N,) bool fused class plant and, with the map's safety net on, not in a standing column
    p_traversable: np.ndarray  # (N,) float32
    part: np.ndarray  # (N,) uint8 dominant ground-truth part (0 = void: not matched)
    frames: int = 0
    box_obstacles: np.ndarray = field(default_factory=_no_frames)  # (frames,) int32 obstacle-cloud voxels in the box
    box_blocking: np.ndarray = field(default_factory=_no_frames)  # (frames,) int32 ground-truth blocking voxels in the box
    box_causes: np.ndarray = field(default_factory=_no_frames_by(len(HOLD_CAUSES)))  # (frames, 3) obstacle voxels in the box by HOLD_CAUSES
    box_truth: np.ndarray = field(default_factory=_no_frames_by(len(HOLD_TRUTH)))  # (frames, G) the same voxels by HOLD_TRUTH

    @staticmethod
    def concatenate(items: List["VoxelSamples"]) -> "VoxelSamples":
        if not items:
            return VoxelSamples(np.zeros(0, bool), np.zeros(0, np.float32), np.zeros(0, np.uint8))
        return VoxelSamples(np.concatenate([s.freeable for s in items]), np.concatenate([s.p_traversable for s in items]),
                            np.concatenate([s.part for s in items]), sum(s.frames for s in items),
                            np.concatenate([s.box_obstacles for s in items]), np.concatenate([s.box_blocking for s in items]),
                            np.concatenate([s.box_causes for s in items]), np.concatenate([s.box_truth for s in items]))


def collect_samples(cfg: MapThresholdConfig, perception, path_index: int, progress: bool = False) -> VoxelSamples:
    """Drive path ``path_index`` and score the voxels in the region after every frame."""
    trial = TrialConfig(scenario="leaves", seed=cfg.seed, variant=cfg.variant, house_seed=cfg.house_seed, path_index=path_index,
                        path_length=cfg.path_length, start_offset=cfg.start_offset, start_jitter=0.0, look_seed=cfg.look_seed)
    world = TrialWorld(trial)
    try:
        mcfg = replace(cfg.voxel_map, geometry_only=False)
        deployed = PerceptionPipeline(perception, VoxelMap(mcfg, perception.class_likelihood, perception.trav_likelihood))
        parts = _PartPrediction()
        truth = PerceptionPipeline(parts, part_map(cfg.voxel_map))
        T_base_camera = world.sim.rig.T_base_camera
        goal = world.path.length - cfg.end_margin
        steps = max(1, int(round(cfg.perception_period / trial.control_period)))  # simulator steps per frame
        dt = cfg.perception_period / steps
        n_frames = int(math.ceil((goal - world.progress()) / (cfg.speed * cfg.perception_period)))
        if cfg.max_frames > 0:
            n_frames = min(n_frames, cfg.max_frames)
        out: List[VoxelSamples] = []
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=n_frames, desc=f"path {path_index}", unit="frame", leave=False)
        for k in range(n_frames):
            frame = world.render()
            t = k * cfg.perception_period
            if hasattr(perception, "set_frame"):
                perception.set_frame(frame)
            parts.frame = frame
            deployed.process(frame.rgb, frame.depth, frame.camera, frame.T_world_camera, t)
            truth.process(frame.rgb, frame.depth, frame.camera, frame.T_world_camera, t)
            out.append(_score(cfg, deployed.map.snapshot(), truth.map.snapshot(), frame.T_world_camera @ invert(T_base_camera)))
            for _ in range(steps):
                world.step(cfg.speed, 0.0, dt)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        return VoxelSamples.concatenate(out)
    finally:
        world.close()


def _truth_parts(truth, keys: np.ndarray) -> np.ndarray:
    """(K,) uint8 ground-truth part of each voxel key (0 = void where the ground-truth map has none)."""
    part = np.zeros(len(keys), np.uint8)
    if len(truth.keys) and len(keys):
        j = np.minimum(np.searchsorted(truth.keys, keys), len(truth.keys) - 1)
        matched = truth.keys[j] == keys
        part[matched] = truth.labels[j[matched]]
    return part


def _truth_groups_of(truth, keys: np.ndarray) -> np.ndarray:
    """(len(HOLD_TRUTH),) int64: the voxel ``keys`` counted by what the ground-truth part map ``truth`` (a snapshot) says they are."""
    return np.bincount(_TRUTH_INDEX[_truth_parts(truth, keys)], minlength=len(HOLD_TRUTH))


def truth_groups(frame, voxel_map: VoxelMapConfig, keys: np.ndarray) -> np.ndarray:
    """(len(HOLD_TRUTH),) int64: the voxel ``keys`` counted by what they are in the simulator
    ``frame`` alone (its part ids, fused as :func:`part_map` does; keys it does not see: "other")."""
    parts = _PartPrediction()
    parts.frame = frame
    truth = PerceptionPipeline(parts, part_map(voxel_map))
    truth.process(frame.rgb, frame.depth, frame.camera, frame.T_world_camera, 0.0)
    return _truth_groups_of(truth.map.snapshot(), keys)


def _score(cfg: MapThresholdConfig, snap, truth, T_map_base: np.ndarray) -> VoxelSamples:
    T_base_map = invert(T_map_base)
    base = transform_points(T_base_map, snap.centroids)
    inside = points_in_box(base, cfg)
    part = _truth_parts(truth, snap.keys[inside])
    freeable = (snap.labels[inside] == PLANT) & ~snap.standing[inside]
    in_box = snap.obstacle & points_in_box(base, cfg.safety)
    blocking = int((PART_BLOCKS[truth.labels] & points_in_box(transform_points(T_base_map, truth.centroids), cfg.safety)).sum())
    causes = hold_causes(snap, in_box, cfg.voxel_map.threshold)
    by_truth = _truth_groups_of(truth, snap.keys[in_box])
    return VoxelSamples(freeable, snap.p_traversable[inside].astype(np.float32), part, frames=1,
                        box_obstacles=np.array([int(in_box.sum())], np.int32), box_blocking=np.array([blocking], np.int32),
                        box_causes=np.array([causes], np.int32), box_truth=by_truth[None].astype(np.int32))


def hold_summary(samples: VoxelSamples, min_points: int) -> Dict[str, Any]:
    """How often the map would hold the robot, frame by frame, against the ground truth's need:
    the safety controller holds for ``min_points`` obstacle points in its box (one per voxel of
    the obstacle cloud), and the box needs a hold when it holds ``min_points`` voxels of blocking
    parts. ``false_hold``: share of the frames that need none in which the map holds (the robot
    stops for leaves); ``missed_hold``: share of the frames that need one in which it does not
    (the robot would drive on towards a blocking part). None without such frames. Open loop:
    the drive does not stop, so a closed-loop trial sees the first false hold and then a map
    made standing still."""
    held = samples.box_obstacles >= min_points
    needed = samples.box_blocking >= min_points
    free_frames, need_frames = int((~needed).sum()), int(needed.sum())
    false = held & ~needed
    n_false = int(false.sum())
    out = {"frames": int(len(held)), "min_points": int(min_points), "held_frames": int(held.sum()),
           "needed_frames": need_frames,
           "false_hold": float(n_false / free_frames) if free_frames else None,
           "missed_hold": float((~held & needed).sum() / need_frames) if need_frames else None}
    # What the false holds are made of: per cause, the share of them that need its voxels (without
    # them fewer than min_points are left), and the mean voxels per frame by cause and by truth
    if n_false and len(samples.box_causes) == len(held):
        causes, truth = samples.box_causes[false], samples.box_truth[false]
        total = samples.box_obstacles[false]
        out["false_hold_causes"] = {
            name: {"share_needing_it": float(((total - causes[:, i]) < min_points).mean()),
                   "mean_voxels": float(causes[:, i].mean())} for i, name in enumerate(HOLD_CAUSES)}
        out["false_hold_truth_mean_voxels"] = {name: float(truth[:, i].mean()) for i, name in enumerate(HOLD_TRUTH)}
    return out


def threshold_curve(samples: VoxelSamples, thresholds: Optional[np.ndarray] = None) -> Dict[str, Any]:
    """Per threshold: TP, FP, FN, IoU, recall, precision and the freed fraction of each part group.

    Samples whose part is void (no ground-truth voxel at that key) are left out.
    """
    if thresholds is None:
        thresholds = np.round(np.arange(0.05, 0.951, 0.05), 2)
    thresholds = np.asarray(thresholds, dtype=np.float64)
    known = samples.part > 0
    positive = PART_TO_TRAVERSABLE[samples.part].astype(bool) & known
    negative = ~positive & known

    def freed(mask: np.ndarray) -> np.ndarray:
        """(T,) voxel-frames of ``mask`` that are free at each threshold (freeable and p > t)."""
        p = np.sort(samples.p_traversable[mask & samples.freeable])
        return (len(p) - np.searchsorted(p, thresholds, side="right")).astype(np.int64)

    tp = freed(positive)
    fp = freed(negative)
    fn = int(positive.sum()) - tp
    with np.errstate(divide="ignore", invalid="ignore"):
        iou = np.where(tp + fp + fn > 0, tp / np.maximum(tp + fp + fn, 1), np.nan)
        recall = tp / max(int(positive.sum()), 1)
        precision = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), np.nan)
    groups = {}
    for name, members in PART_GROUPS.items():
        ids = np.isin(samples.part, [p.id for p in PARTS if p.name in members])
        n = int(ids.sum())
        groups[name] = {"voxel_frames": n, "freed": (freed(ids) / max(n, 1)).tolist()}
    return {
        "thresholds": thresholds.tolist(),
        "tp": tp.tolist(), "fp": fp.tolist(), "fn": fn.tolist(),
        "iou": iou.tolist(), "recall": recall.tolist(), "precision": precision.tolist(),
        "positives": int(positive.sum()), "negatives": int(negative.sum()), "groups": groups,
    }


def curve_thresholds(configured: float) -> np.ndarray:
    """The thresholds of a curve: 0.05, 0.10, ..., 0.95 and the map's ``configured`` one."""
    grid = np.round(np.arange(0.05, 0.951, 0.05), 2)
    return np.unique(np.append(grid, float(configured))) if np.abs(grid - configured).min() > 1e-9 else grid


def best_threshold(curve: Dict[str, Any]) -> float:
    """The threshold with the highest IoU (the highest one among ties: the conservative choice)."""
    iou = np.nan_to_num(np.asarray(curve["iou"], dtype=np.float64), nan=-1.0)
    best = np.flatnonzero(iou >= iou.max() - 1e-12)
    return float(np.asarray(curve["thresholds"])[best[-1]])


def markdown(curve: Dict[str, Any], marks: Dict[float, str]) -> str:
    """Table of the curve; thresholds in ``marks`` (value -> note) are marked."""
    lines = ["| threshold | IoU % | recall % | precision % | leaves freed % | stalks freed % | stems freed % | fruit freed % "
             "| artificial freed % |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    g = curve["groups"]
    for i, t in enumerate(curve["thresholds"]):
        notes = [note for value, note in marks.items() if abs(t - value) < 1e-9]
        mark = f" ({', '.join(notes)})" if notes else ""
        lines.append(f"| {t:.2f}{mark} | {100 * curve['iou'][i]:.1f} | {100 * curve['recall'][i]:.1f} | "
                     f"{100 * np.nan_to_num(curve['precision'][i]):.1f} | {100 * g['leaf']['freed'][i]:.1f} | "
                     f"{100 * g['stalk']['freed'][i]:.1f} | {100 * g['stem']['freed'][i]:.1f} | "
                     f"{100 * g['fruit']['freed'][i]:.1f} | {100 * g['artificial']['freed'][i]:.1f} |")
    lines.append("")
    lines.append(f"Voxel-frames: {curve['positives']} traversable (leaves {g['leaf']['voxel_frames']}, "
                 f"stalks {g['stalk']['voxel_frames']}), {curve['negatives']} not "
                 f"(stems {g['stem']['voxel_frames']}, fruit {g['fruit']['voxel_frames']}, artificial {g['artificial']['voxel_frames']}, "
                 "the rest floor and other parts).")
    return "\n".join(lines) + "\n"


def plot_curve(curve: Dict[str, Any], marks: Dict[float, str], path, title: str = "") -> None:
    """PNG: IoU, recall, precision and the freed fraction of leaf stalks, stems and artificial voxels vs threshold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    t = np.asarray(curve["thresholds"])
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(t, 100 * np.asarray(curve["iou"]), "k-o", ms=3, label="IoU (traversable voxels)")
    ax.plot(t, 100 * np.asarray(curve["recall"]), "-", color="tab:green", label="recall: leaves/branches freed")
    ax.plot(t, 100 * np.nan_to_num(np.asarray(curve["precision"], dtype=float)), "-", color="tab:blue", label="precision")
    ax.plot(t, 100 * np.asarray(curve["groups"]["stalk"]["freed"]), "--", color="tab:green", label="leaf stalks freed")
    ax.plot(t, 100 * np.asarray(curve["groups"]["stem"]["freed"]), "--", color="tab:red", label="stems freed")
    ax.plot(t, 100 * np.asarray(curve["groups"]["artificial"]["freed"]), ":", color="tab:red", label="artificial freed")
    for i, (value, note) in enumerate(sorted(marks.items())):
        ax.axvline(value, color="0.3", lw=0.8, ls="--")
        ax.text(value, 101 + 3 * (i % 2), f" {note} {value:.2f}", fontsize=7, va="bottom")
    ax.set_xlabel("threshold on the voxel's P(traversable)")
    ax.set_ylabel("% of voxel-frames")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 108)
    finish_figure(fig, ax, path, title, "center left")


def finish_figure(fig, ax, path, title: str, legend_loc: str, **legend: Any) -> None:
    """Legend (``legend``: more ``ax.legend`` options), title and layout of an experiment's figure,
    written to ``path`` (PNG)."""
    from trav_nav.base.io_utils import save_figure

    ax.legend(**{"fontsize": 7, "loc": legend_loc, **legend})
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)



def evaluate(cfg: MapThresholdConfig, perception, out_dir, progress: bool = True) -> Dict[str, Any]:
    """Collect samples on every path, write ``map_threshold.{md,json,png}`` to ``out_dir``; returns the JSON.

    Marked: the map's configured threshold (``cfg.voxel_map.threshold``), the paper's 0.75 and
    the threshold of the highest voxel IoU.
    """
    from pathlib import Path

    from trav_nav.base.io_utils import write_json_atomic, write_text_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    samples = VoxelSamples.concatenate([collect_samples(cfg, perception, i, progress) for i in cfg.paths])
    curve = threshold_curve(samples, curve_thresholds(cfg.voxel_map.threshold))
    best = best_threshold(curve)
    marks = {best: "best IoU"}
    for value, note in ((PAPER_THRESHOLD, "paper"), (cfg.voxel_map.threshold, "configured")):
        marks[value] = f"{marks[value]}, {note}" if value in marks else note
    look = "" if cfg.look_seed is None else f", look {cfg.look_seed}"
    title = (f"Voxel traversability vs threshold: greenhouse {cfg.variant}, house seed {cfg.house_seed}{look}, "
             f"paths {list(cfg.paths)}, {samples.frames} frames")
    holds = hold_summary(samples, cfg.safety.min_points)
    report = {"title": title, "config": {**asdict(cfg), "paths": list(cfg.paths)}, "perception": getattr(perception, "name", "?"),
              "frames": samples.frames, "best_iou_threshold": best, "configured_threshold": cfg.voxel_map.threshold,
              "curve": curve, "holds": holds}
    write_json_atomic(out / "map_threshold.json", report)
    write_text_atomic(out / "map_threshold.md", f"# {title}\n\n" + markdown(curve, marks) +
                      f"\nHighest IoU at {best:.2f}. Free = fused class plant, P(traversable) > threshold and, with the "
                      "safety net on, not in a standing column; rates over voxel-frames in the region ahead of the robot "
                      "(see trav_nav.experiments.map_threshold).\n\n" + holds_markdown(holds, cfg.voxel_map.threshold))
    plot_curve(curve, marks, out / "map_threshold.png", title)
    return report


def _share(value: Optional[float]) -> str:
    return "-" if value is None else f"{100 * value:.1f}"


def holds_markdown(holds: Dict[str, Any], threshold: float) -> str:
    """The sentence of :func:`hold_summary` in ``map_threshold.md``."""
    text = (f"Holds at the configured threshold {threshold:.2f}, frame by frame in the safety box ({holds['min_points']} "
            f"points hold the robot): {holds['needed_frames']} of {holds['frames']} frames need a hold (blocking parts); "
            f"the map holds {_share(holds['false_hold'])} % of the others (false holds) and misses "
            f"{_share(holds['missed_hold'])} % of those that need one.\n")
    causes = holds.get("false_hold_causes")
    if causes:
        text += ("\nIn the false holds, the obstacle voxels in the box by why they are not free (class: not plant; "
                 "traversability: plant at or below the threshold; net: plant above it in a standing column), the share of "
                 "those frames that need its voxels (without them fewer points than hold the robot are left), and the mean "
                 "voxels per frame:\n\n"
                 "| cause | false holds that need it % | voxels per frame |\n|---|---:|---:|\n")
        text += "".join(f"| {name} | {_share(c['share_needing_it'])} | {c['mean_voxels']:.1f} |\n" for name, c in causes.items())
        truth = holds.get("false_hold_truth_mean_voxels") or {}
        text += ("\nThe same voxels by what the ground truth says they are (voxels per frame): "
                 + ", ".join(f"{name} {v:.1f}" for name, v in truth.items()) + ".\n")
    return text


#: The map's goal (issue 15), in percent of voxel-frames: at most this share of stems freed, at
#: least this share of leaves, at most this share of artificial parts.
GOAL_STEMS_MAX, GOAL_LEAVES_MIN, GOAL_ARTIFICIAL_MAX = 20.0, 80.0, 1.0


def at_threshold(curve: Dict[str, Any], threshold: float) -> Dict[str, float]:
    """IoU, recall, precision and each part group's freed share (percent) at ``threshold``, one of
    the curve's thresholds (ValueError otherwise)."""
    t = np.asarray(curve["thresholds"], dtype=np.float64)
    hit = np.flatnonzero(np.abs(t - threshold) < 1e-9)
    if not hit.size:
        raise ValueError(f"threshold {threshold} is not one of the curve's ({t.tolist()})")
    i = int(hit[0])
    row = {k: 100 * float(np.nan_to_num(curve[k][i])) for k in ("iou", "recall", "precision")}
    row.update({name: 100 * float(g["freed"][i]) for name, g in curve["groups"].items()})
    row["goal_met"] = bool(row["stem"] <= GOAL_STEMS_MAX and row["leaf"] >= GOAL_LEAVES_MIN
                           and row["artificial"] <= GOAL_ARTIFICIAL_MAX)
    return row


def look_name(look_seed: Optional[int]) -> str:
    """How tables name a look: "default" or its seed."""
    return "default" if look_seed is None else str(look_seed)


def house_folder(house_seed: int, variant: str, look_seed: Optional[int] = None) -> str:
    """``house<seed>_<date>`` or, for another look, ``house<seed>_<date>_look<seed>``."""
    return f"house{house_seed}_{variant}" + ("" if look_seed is None else f"_look{look_seed}")


def summary_markdown(rows: Sequence[Dict[str, Any]], threshold: float) -> str:
    """One line per house and date at the map's threshold, with the map's goal checked."""
    lines = [f"At the map's threshold {threshold:.2f}; percent of voxel-frames; goal: stems freed <= {GOAL_STEMS_MAX:g}, "
             f"leaves freed >= {GOAL_LEAVES_MIN:g}, artificial freed <= {GOAL_ARTIFICIAL_MAX:g}.", "",
             "| house | date | look | frames | IoU | leaves freed | stalks freed | stems freed | fruit freed | artificial freed | goal "
             "| false holds % | missed holds % |",
             "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|"]
    for r in rows:
        holds = r.get("holds") or {}
        lines.append(f"| {r['house_seed']} | {r['variant']} | {look_name(r.get('look_seed'))} | {r['frames']} | {r['iou']:.1f} | "
                     f"{r['leaf']:.1f} | {r['stalk']:.1f} | {r['stem']:.1f} | {r['fruit']:.1f} | {r['artificial']:.1f} | "
                     f"{'met' if r['goal_met'] else 'not met'} | {_share(holds.get('false_hold'))} | "
                     f"{_share(holds.get('missed_hold'))} |")
    return "\n".join(lines) + "\n\nHolds: per frame in the safety box, the map's obstacle voxels against the ground truth's " \
        "blocking ones (trav_nav.experiments.map_threshold.hold_summary); false: the map holds where nothing blocks.\n"


def plot_summary(rows: Sequence[Dict[str, Any]], path, title: str = "") -> None:
    """PNG: leaves, stems and artificial parts freed per house and date, with the goal's lines, and the false holds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    labels = [f"house {r['house_seed']}\n{r['variant']}" + ("" if r.get("look_seed") is None else f" look {r['look_seed']}")
              for r in rows]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 * len(rows) + 1.5), 4.0))
    for k, (key, colour, goal, name) in enumerate((("leaf", "tab:green", GOAL_LEAVES_MIN, "leaves freed (goal >="),
                                                   ("stem", "tab:red", GOAL_STEMS_MAX, "stems freed (goal <="),
                                                   ("artificial", "0.3", GOAL_ARTIFICIAL_MAX, "artificial freed (goal <="))):
        ax.bar(x + (k - 1) * 0.27, [r[key] for r in rows], 0.25, color=colour, label=f"{name} {goal:g} %, dashed)")
        ax.hlines(goal, x.min() - 0.5, x.max() + 0.5, colors=colour, linestyles="--", lw=0.8)
    false_holds = [((r.get("holds") or {}).get("false_hold"), k) for k, r in enumerate(rows)]
    shown = [(100 * v, k) for v, k in false_holds if v is not None]
    if shown:
        ax.plot([k for _, k in shown], [v for v, _ in shown], "kD", ms=6, label="false holds (% of frames held, nothing blocking)")
    ax.set_xticks(x)
    ax.set_xticklabels(labels, fontsize=8)
    ax.set_ylabel("% of voxel-frames freed / of frames held")
    ax.set_ylim(0, 105)
    finish_figure(fig, ax, path, title, "upper right")


def evaluate_houses(cfg: MapThresholdConfig, perception, houses: Sequence[Tuple], out_dir,
                    progress: bool = True, label: str = "") -> Dict[str, Any]:
    """:func:`evaluate` for every (house seed, date) or (house seed, date, look seed) of ``houses``
    into ``out_dir/`` :func:`house_folder` (a look seed of None, or none given: the default look),
    then ``map_threshold_summary.{md,json,png}`` in ``out_dir``: one row per house, date and look at the
    map's threshold (:func:`at_threshold`); ``label`` names the perception (default its ``name``).
    Returns the summary."""
    from pathlib import Path

    from trav_nav.base.io_utils import write_json_atomic, write_text_atomic

    if not houses:
        raise ValueError("need at least one (house seed, date)")
    out = Path(out_dir)
    threshold = cfg.voxel_map.threshold
    rows = []
    for item in houses:
        house, variant = int(item[0]), item[1]
        look = None if len(item) < 3 or item[2] is None else int(item[2])
        report = evaluate(replace(cfg, house_seed=house, variant=variant, look_seed=look), perception,
                          out / house_folder(house, variant, look), progress)
        rows.append({"house_seed": house, "variant": variant, "look_seed": look, "frames": report["frames"],
                     **at_threshold(report["curve"], threshold), "holds": report["holds"]})
    name = label or getattr(perception, "name", "?")
    summary = {"perception": name, "threshold": threshold, "standing_net": cfg.voxel_map.standing_net,
               "paths": list(cfg.paths), "rows": rows}
    write_json_atomic(out / "map_threshold_summary.json", summary)
    write_text_atomic(out / "map_threshold_summary.md", f"# The map per house and date: {name}\n\n" + summary_markdown(rows, threshold))
    plot_summary(rows, out / "map_threshold_summary.png", f"{name}: freed at the map's threshold {threshold:.2f}")
    return summary
