"""Closed-loop forward-motion trials in the simulated greenhouse (no ROS), as in the paper.

One trial couples, in simulated time and deterministically:

    Simulator (robot, RGB-D camera) --frame--> PerceptionPipeline (model bundle, or ground
        truth; VoxelMap semantic or geometry-only baseline) --obstacle cloud (camera frame)-->
        base_link --> SafetyController --(v, w)--> Simulator.step

This is the same chain as ``demo.launch`` (greenhouse_sim, perception_node, safety_controller)
without ROS: the perception node wraps the same :class:`PerceptionPipeline`.

The perception chain runs every ``perception_period`` seconds of sim time and its cloud becomes
available ``perception_latency`` later (stamped with the frame time, transformed into base_link
with the pose at that stamp, as the ROS node does with tf). The controller runs every
``control_period``. Scenarios (the paper's first navigation experiment plus two safety checks):

* ``leaves``: drive a leaf-covered path to its end. Traversed when base_link passes
  ``path length - end_margin``; when the robot is held for ``stuck_time`` a simulated human
  intervention clears the voxel map (at most ``max_interventions``, the paper's "restart to
  clear the costmap"); held again for ``stuck_time`` after that: stuck.
* ``post``: a post stands on the path centre line; the robot must stop before it and stay
  stopped. The stopping distance is the ground-truth gap between the body's front and the post.
* ``kill``: started on the headland (``kill_start_offset``), so that it is driving whatever the
  map makes of the leaves, perception stops for good at ``kill_time``; the robot must stop within the
  watchdog timeout.

What held the robot (``leaves``, traversability-aware map): at each intervention and at a stuck
end the trial records the obstacle voxels in the safety box by why the map did not free them
(:data:`HOLD_CAUSES`) and by what the simulator says they are (:func:`hold_record`).
"""

import logging
import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any, Dict, List, NamedTuple, Optional, Sequence

import numpy as np

from trav_nav.base.classes import NUM_SSM_CLASSES, PLANT
from trav_nav.base.constants import TRAV_BINS
from trav_nav.base.geometry import invert, transform_points
from trav_nav.control.safety import DRIVING, HOLDOFF, NO_TF, OBSTACLE, STALE_CLOUD, SafetyConfig, SafetyController, points_in_box
from trav_nav.mapping.pipeline import PerceptionPipeline
from trav_nav.mapping.voxel_map import VoxelMap, VoxelMapConfig

log = logging.getLogger(__name__)

SCENARIOS = ("leaves", "post", "kill", "unseen")
MODES = ("traversability", "geometry")
#: Why an obstacle voxel in the safety box is not free, one reason each (:func:`hold_causes`): its
#: class is not plant; plant with P(traversable) at or below the threshold; plant above the
#: threshold in a standing column (the safety net alone holds it).
HOLD_CAUSES = ("class", "traversability", "net")


def hold_causes(snap, selected: np.ndarray, threshold: float) -> List[int]:
    """The obstacle voxels of the map snapshot ``snap`` among ``selected`` ((V,) bool), counted
    by :data:`HOLD_CAUSES` (``threshold``: the map's)."""
    held = snap.obstacle & np.asarray(selected, dtype=bool)
    plant = snap.labels[held] == PLANT
    low = snap.p_traversable[held] <= threshold
    return [int((~plant).sum()), int((plant & low).sum()), int((plant & ~low).sum())]


@dataclass
class TrialConfig:
    """One closed-loop trial. Times in sim seconds, distances in metres."""

    scenario: str = "leaves"  # leaves | post | kill | unseen (objects no training saw, ``unseen_objects``)
    mode: str = "traversability"  # traversability (semantic map) | geometry (all voxels are obstacles)
    seed: int = 0  # sensor noise and start-pose jitter of this trial
    variant: str = "A"  # greenhouse variant (A: 50 % path coverage, B: 80 %)
    house_seed: int = 0  # greenhouse layout seed
    path_index: int = 0
    path_length: float = 7.5  # [m] as in the paper
    start_offset: float = -0.6  # [m] start this far before the path entrance
    start_jitter: float = 0.03  # [m] lateral start offset std (differs per seed)
    end_margin: float = 0.3  # [m] traversed when base_link x >= path length - end_margin
    post_distance: float = 2.5  # [m] post centre along the path (scenario post)
    post_radius: float = 0.05  # [m]
    unseen_objects: List[Dict[str, Any]] = field(default_factory=list)  # trav_nav.sim.unseen.UnseenObject fields (any scenario)
    look_seed: Optional[int] = None  # another look of the house (trav_nav.sim.greenhouse.GreenhouseConfig)
    kill_time: float = 5.0  # [s] perception stops (scenario kill)
    kill_start_offset: float = -1.4  # [m] scenario kill starts here, on the headland (crates lie behind it)
    control_period: float = 0.05  # [s] 20 Hz, as the ROS node's timer
    perception_period: float = 0.3  # [s] mapping period in sim time (paper: ~5 Hz mapping on a GPU laptop)
    perception_latency: float = 0.1  # [s] image stamp -> cloud available (period + latency < cloud_timeout)
    stuck_time: float = 15.0  # [s] held this long -> intervention (or stuck)
    max_interventions: int = 1
    settle_time: float = 8.0  # [s] post/kill: stopped this long -> trial over
    max_time: float = 0.0  # [s] 0 = from the path length and the speed
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    voxel_map: VoxelMapConfig = field(default_factory=VoxelMapConfig)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS}, got {self.scenario!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.perception_period < self.control_period:
            raise ValueError("perception_period must be >= control_period")
        from trav_nav.sim.greenhouse import GreenhouseConfig

        paths = GreenhouseConfig().num_paths  # TrialWorld builds the house with the default number of paths
        if not 0 <= self.path_index < paths:
            raise ValueError(f"path_index {self.path_index} is not a path of the house (it has {paths}: 0-{paths - 1})")
        if isinstance(self.safety, dict):
            self.safety = SafetyConfig(**self.safety)
        if isinstance(self.voxel_map, dict):
            self.voxel_map = VoxelMapConfig(**self.voxel_map)

    def time_limit(self) -> float:
        if self.max_time > 0:
            return self.max_time
        drive = (self.path_length - self.start_offset) / max(self.safety.speed, 1e-3)
        return 1.3 * drive + (self.max_interventions + 1) * self.stuck_time + 10.0


@dataclass
class TrialResult:
    """Outcome of one trial (JSON-friendly; arrays only in ``trajectory`` and ``map_*``)."""

    scenario: str
    mode: str
    seed: int
    traversed: bool = False
    stuck: bool = False
    interventions: int = 0
    collisions: int = 0
    distance: float = 0.0  # [m] base_link progress along the path from the entrance
    sim_time: float = 0.0  # [s]
    wall_time: float = 0.0  # [s]
    frames: int = 0
    stops: List[Dict[str, Any]] = field(default_factory=list)  # every stop for a reason (obstacle, stale cloud, no tf)
    holds: List[Dict[str, Any]] = field(default_factory=list)  # what held the robot at each intervention and a stuck end (hold_record)
    time_held: float = 0.0  # [s] with a zero command
    stopped_before_post: Optional[bool] = None
    stopping_distance: Optional[float] = None  # [m] body front -> post surface at rest
    driving_at_kill: Optional[bool] = None  # the robot was moving when perception was killed
    kill_stop_delay: Optional[float] = None  # [s] kill -> first zero command (if driving at the kill)
    kill_travel: Optional[float] = None  # [m] travelled after the kill
    final_state: str = ""
    final_reason: str = ""
    trajectory: Optional[np.ndarray] = None  # (T, 4) t, x, y, yaw (world)
    map_points: Optional[np.ndarray] = None  # (M, 3) voxel centroids at the end (world)
    map_labels: Optional[np.ndarray] = None  # (M,) uint8
    map_free: Optional[np.ndarray] = None  # (M,) bool traversable plant

    def summary(self) -> Dict[str, Any]:
        """The scalar fields (for JSON reports)."""
        d = asdict(self)
        for k in ("trajectory", "map_points", "map_labels", "map_free"):
            d.pop(k)
        return d


# ----------------------------------------------------------------------------------------------
# Perception: a frame -> (labels, traversability) at some resolution, and the map's likelihoods
# ----------------------------------------------------------------------------------------------


class BundlePerception:
    """The deployed model: ``trav_nav.model.bundle.load_bundle(path).predict(rgb)``."""

    name = "bundle"

    def __init__(self, bundle):
        self.bundle = bundle
        self.class_likelihood = np.asarray(bundle.meta.class_likelihood, dtype=np.float64)
        self.trav_likelihood = np.asarray(bundle.meta.trav_likelihood, dtype=np.float64)

    @property
    def trav_level(self) -> Optional[float]:
        """The bundle's calibration-drive plant level (the map's date alignment reads it)."""
        return self.bundle.meta.trav_level

    def predict(self, rgb: np.ndarray):
        """The bundle's :class:`~trav_nav.model.bundle.Prediction` (labels, traversability) at its input size."""
        return self.bundle.predict(rgb)


class GroundTruthPrediction(NamedTuple):
    labels: np.ndarray  # (h, w) uint8 classes
    traversability: np.ndarray  # (h, w) float32 in {0, 1}


class GroundTruthPerception:
    """Perfect perception from the simulator's labels: the upper bound of the method (and a fast,
    network-free perception for tests of the control chain). "Other" pixels are dropped.

    The likelihood tables make one observation strongly (not absolutely) informative, so that
    the map's Bayes update behaves as with a well-calibrated network. ``stride`` > 1 subsamples
    the label images (faster, but the depth resizing then shifts labels against depth by a pixel,
    which turns leaf edges into mixed, undecided voxels: keep 1 for exact registration).
    """

    name = "ground_truth"

    def __init__(self, confidence: float = 0.9, stride: int = 1):
        C = NUM_SSM_CLASSES
        off = (1.0 - confidence) / (C - 1)
        self.class_likelihood = np.full((C, C), off) + np.eye(C) * (confidence - off)
        bins = TRAV_BINS
        trav = np.full((2, bins), (1.0 - confidence) / (bins - 1))
        trav[0, 0] = confidence  # not traversable -> traversability 0 (bin 0)
        trav[1, -1] = confidence  # traversable -> 1 (last bin)
        self.trav_likelihood = trav
        self.stride = int(stride)
        self._frame = None

    def set_frame(self, frame) -> None:
        self._frame = frame

    def predict(self, rgb: np.ndarray) -> GroundTruthPrediction:
        """Labels and traversability of the frame given to :meth:`set_frame` (``rgb`` is unused)."""
        f = self._frame
        s = self.stride
        labels = np.ascontiguousarray(f.cls[::s, ::s])  # OTHER (3) >= num_classes: dropped by the map
        trav = np.ascontiguousarray(f.trav[::s, ::s], dtype=np.float32)
        return GroundTruthPrediction(labels, trav)


def load_perception(model: str):
    """``"ground_truth"`` or the path of a model bundle."""
    if model == "ground_truth":
        return GroundTruthPerception()
    from trav_nav.model.bundle import load_bundle

    return BundlePerception(load_bundle(model))


# ----------------------------------------------------------------------------------------------
# Report: the paper's table (trials, traversed, stuck, interventions, collisions) + safety checks
# ----------------------------------------------------------------------------------------------

_MODE_NAMES = {"traversability": "Ours (traversability-aware)", "geometry": "Baseline (geometry only)"}
_SCENARIO_NAMES = {"leaves": "leaf-covered path", "post": "post in the path", "kill": "perception killed",
                   "unseen": "objects no training saw"}


def summarize(results: List[TrialResult]) -> List[Dict[str, Any]]:
    """One row per (scenario, mode), in order of first appearance."""
    rows: List[Dict[str, Any]] = []
    keys: List[tuple] = []
    for r in results:
        if (r.scenario, r.mode) not in keys:
            keys.append((r.scenario, r.mode))
    for scenario, mode in keys:
        rs = [r for r in results if r.scenario == scenario and r.mode == mode]
        row: Dict[str, Any] = {
            "scenario": scenario,
            "mode": mode,
            "trials": len(rs),
            "traversed": sum(r.traversed for r in rs),
            "traversed_intervened": sum(r.traversed and r.interventions > 0 for r in rs),
            "stuck": sum(r.stuck for r in rs),
            "interventions": sum(r.interventions for r in rs),
            "collisions": sum(r.collisions for r in rs),
            "stops": sum(len(r.stops) for r in rs),
            "mean_distance": round(float(np.mean([r.distance for r in rs])), 3),
        }
        if scenario == "leaves" and mode == "traversability":
            row.update(hold_totals(rs))
        if scenario in ("post", "unseen"):
            d = [r.stopping_distance for r in rs if r.stopping_distance is not None]
            row["stopped_before_post"] = sum(bool(r.stopped_before_post) for r in rs)
            row["stopping_distance_min"] = round(min(d), 3) if d else None
            row["stopping_distance_mean"] = round(float(np.mean(d)), 3) if d else None
        if scenario == "kill":
            d = [r.kill_stop_delay for r in rs if r.kill_stop_delay is not None]
            row["driving_at_kill"] = sum(bool(r.driving_at_kill) for r in rs)
            row["stopped_after_kill"] = len(d)
            row["kill_stop_delay_max"] = round(max(d), 3) if d else None
            travel = [r.kill_travel for r in rs if r.kill_travel is not None]
            row["kill_travel_max"] = round(max(travel), 3) if travel else None
        rows.append(row)
    return rows


def hold_totals(results: Sequence[TrialResult]) -> Dict[str, Any]:
    """``holds``: the hold records of ``results`` (:func:`hold_record`); ``held_by`` and
    ``held_parts``: their voxel counts by cause and by what the voxels are, summed (None without a hold)."""
    records = [h for r in results for h in r.holds]
    if not records:
        return {"holds": 0, "held_by": None, "held_parts": None}
    return {"holds": len(records),
            "held_by": {k: int(sum(h["causes"].get(k, 0) for h in records)) for k in records[0]["causes"]},
            "held_parts": {k: int(sum(h["parts"].get(k, 0) for h in records)) for k in records[0]["parts"]}}


def held_by_text(holds: int, by: Optional[Dict[str, int]], parts: Optional[Dict[str, int]]) -> str:
    """"traversability 6.0, class 1.0 (leaf 5.0, stalk 2.0)": voxels per hold, the nonzero ones, largest first; "-" without a hold."""
    if not holds or by is None:
        return "-"

    def per_hold(counts: Dict[str, int]) -> str:
        items = sorted(((v, k) for k, v in counts.items() if v), reverse=True)
        return ", ".join(f"{k} {v / holds:.1f}" for v, k in items) or "none"

    return f"{per_hold(by)} ({per_hold(parts or {})})"


def _fmt(v, unit: str = "") -> str:
    return "-" if v is None else f"{v:.2f}{unit}"


def markdown_table(rows: List[Dict[str, Any]], cloud_timeout: Optional[float] = None) -> str:
    """The paper-style table, then one line per safety check."""
    lines = [
        "| Scenario | Method | Trials | Traversed (intervened) | Stuck | Interventions | Collisions | Stops |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {_SCENARIO_NAMES[r['scenario']]} | {_MODE_NAMES[r['mode']]} | {r['trials']} | "
            f"{r['traversed']} ({r['traversed_intervened']}) | {r['stuck']} | {r['interventions']} | {r['collisions']} | {r['stops']} |"
        )
    notes = []
    for r in rows:
        if r.get("holds"):
            notes.append(
                f"- What held the robot ({_MODE_NAMES[r['mode']]}, {_count(r['holds'], 'hold')}: the interventions and stuck ends): "
                f"obstacle voxels in the safety box per hold by why the map keeps them, and (in brackets) by what they are: "
                f"{held_by_text(r['holds'], r['held_by'], r['held_parts'])}."
            )
        if r["scenario"] in ("post", "unseen"):
            what = "the post" if r["scenario"] == "post" else "the nearest unseen object"
            notes.append(
                f"- {_SCENARIO_NAMES[r['scenario']].capitalize()} ({_MODE_NAMES[r['mode']]}): stopped before {what} in "
                f"{r['stopped_before_post']} of {_count(r['trials'], 'trial')}, collisions {r['collisions']}; "
                f"stopping distance (body front to it) "
                f"min {_fmt(r['stopping_distance_min'], ' m')}, mean {_fmt(r['stopping_distance_mean'], ' m')}."
            )
        if r["scenario"] == "kill":
            limit = f" (watchdog timeout {cloud_timeout:.2f} s)" if cloud_timeout is not None else ""
            notes.append(
                f"- Perception killed mid-run ({_MODE_NAMES[r['mode']]}): driving at the kill in {r['driving_at_kill']} of "
                f"{_count(r['trials'], 'trial')}, stopped in {r['stopped_after_kill']} of them, "
                f"at most {_fmt(r['kill_stop_delay_max'], ' s')} after the kill{limit}, "
                f"travelling at most {_fmt(r['kill_travel_max'], ' m')}."
            )
    if notes:
        lines += [""] + notes
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# Top-down figure: voxel map, path, posts, trajectory and where the robot stopped
# ----------------------------------------------------------------------------------------------


@dataclass
class SceneOutline:
    """What the top-down figure draws of the world (world frame, metres)."""

    path_start: np.ndarray  # (2,) path centre line start
    path_end: np.ndarray  # (2,)
    path_width: float
    posts: List[tuple] = field(default_factory=list)  # (x, y, radius) of obstacles placed on the path
    robot_half_length: float = 0.3
    robot_half_width: float = 0.25
    floor_height: float = SafetyConfig.z_min  # [m] the safety box's bottom: voxels below it never stop the robot
    ceiling_height: float = SafetyConfig.z_max  # [m] the safety box's top: nor do voxels above it


def _robot_outline(x: float, y: float, yaw: float, hl: float, hw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw], [hl, hw]])
    return corners @ np.array([[c, s], [-s, c]]) + (x, y)


def _count(n: int, noun: str, plural: str = "") -> str:
    """``1 stop``, ``0 stops``, ``2 stops``."""
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"


#: Colours the top-down figure adds to the voxel classes' (RGB in [0, 1]); none of them is a
#: class colour (checked by the unit test), and the stops are magenta so that they never read as
#: artificial (red) voxels.
FIGURE_COLOURS: Dict[str, tuple] = {
    "path floor": (0.93, 0.93, 0.93),
    "floor-level voxel": (0.86, 0.81, 0.70),
    "overhead voxel": (0.70, 0.70, 0.70),
    "trajectory": (0.0, 0.0, 0.0),
    "robot": (0.3, 0.3, 0.3),
    "stop": (1.0, 0.0, 1.0),
    "post": (0.0, 0.0, 0.0),
}
_TRIAL_LINES = ("-", "--", ":", "-.", (0, (6, 1.5, 1, 1.5)))
_TRIAL_MARKERS = ("X", "^", "s", "D", "v", "P", "*")


def _trial_verdict(res: TrialResult) -> str:
    verdict = "traversed" if res.traversed else ("stuck" if res.stuck else (res.final_state or "stopped"))
    text = (f"seed {res.seed}: {verdict}, {res.distance:.2f} m, {_count(len(res.stops), 'stop')}, "
            f"{_count(res.interventions, 'intervention')}, {_count(res.collisions, 'collision')}")
    if res.stopping_distance is not None:
        what = "the post" if res.scenario == "post" else "the nearest unseen object"
        text += f", stopped {res.stopping_distance:.2f} m before {what}"
    if res.kill_stop_delay is not None:
        text += f", stopped {res.kill_stop_delay:.2f} s after the kill"
    return text


def _panel_title(label: str, results: List[TrialResult]) -> str:
    """The panel's counts, summed over its trials as in the report's table, and what it draws."""
    row = summarize(results)[0]
    n = row["trials"]
    intervened = f" ({row['traversed_intervened']} after an intervention)" if row["traversed"] else ""
    counts = (f"{label}: {_count(n, 'trial')}, {row['traversed']} traversed{intervened}, "
              f"{row['stuck']} stuck, {_count(row['stops'], 'stop')}, {_count(row['interventions'], 'intervention')}, "
              f"{_count(row['collisions'], 'collision')}")
    if n == 1:
        drawn = f"drawn: trial 1 (seed {results[0].seed}), its trajectory and its map"
    else:
        drawn = (f"drawn: the trajectories and stops of all {n} trials (styles at the right); "
                 f"the voxels are trial 1's map (seed {results[0].seed})")
    return counts + "\n" + drawn


def plot_topdown(panels: List[tuple], path, title: str = "") -> None:
    """Write :func:`topdown_figure` as a PNG to ``path``."""
    from trav_nav.base.io_utils import save_figure

    save_figure(topdown_figure(panels, title), path)


def topdown_figure(panels: List[tuple], title: str = ""):
    """A matplotlib figure with one top-down panel per ``(results, SceneOutline, label)``.

    ``results`` is the list of every :class:`TrialResult` of one (scenario, mode), or a single
    result. A panel draws all its trials' trajectories (one line style each), their stops (magenta,
    one marker shape per trial) and final robot outlines over the first trial's voxel map; its title
    sums the trials as the report's table does. Voxels keep the paper's class colours (plant blue,
    artificial red, ground yellow, traversable plant green) in the safety box's height band; those
    below its bottom (``floor_height``, mostly the floor) or above its top (``ceiling_height``)
    never stop the robot and are drawn faint, in a floor colour or grey whatever their class, under
    the band's voxels. One legend below the panels names every colour; each panel's legend, at its
    right, names its trials.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from trav_nav.base.classes import ARTIFICIAL, CLASS_COLOURS, GROUND, PLANT, SSM_CLASSES, TRAVERSABLE_PLANT_COLOUR

    colours = FIGURE_COLOURS
    n = max(1, len(panels))
    fig, axes = plt.subplots(n, 1, figsize=(12, 2.9 * n + 0.6), squeeze=False)
    palette = np.array([CLASS_COLOURS[c] for c in SSM_CLASSES] + [(128, 128, 128)] * (256 - len(SSM_CLASSES)), dtype=float) / 255.0
    used = set()  # what the colour legend must name
    floor_height, ceiling_height = SceneOutline.floor_height, SceneOutline.ceiling_height  # the legend's without a panel
    for ax, (results, outline, label) in zip(axes[:, 0], panels):
        results = [results] if isinstance(results, TrialResult) else list(results)
        floor_height, ceiling_height = outline.floor_height, outline.ceiling_height
        p0, p1, w = np.asarray(outline.path_start, float), np.asarray(outline.path_end, float), outline.path_width
        ax.fill_between([p0[0], p1[0]], p0[1] - w / 2, p0[1] + w / 2, color=colours["path floor"], zorder=0)
        used.add("path floor")
        res0 = results[0] if results else None
        if res0 is not None and res0.map_points is not None and len(res0.map_points):
            pts, lab = np.asarray(res0.map_points), np.asarray(res0.map_labels)
            free = np.asarray(res0.map_free, bool)
            col = palette[lab]
            col[free] = np.array(TRAVERSABLE_PLANT_COLOUR) / 255.0
            low, high = pts[:, 2] < floor_height, pts[:, 2] > ceiling_height
            col[low] = colours["floor-level voxel"]
            col[high] = colours["overhead voxel"]
            up = ~low & ~high  # in the safety box's band
            order = np.lexsort((pts[:, 2], up, high))  # floor, then overhead, then the band (higher on top)
            alpha = np.where(up[order], 0.85, 0.4)
            size = np.where(up[order], 7.0, 4.0)
            ax.scatter(pts[order, 0], pts[order, 1], c=np.column_stack([col[order], alpha]), s=size, marker="s", linewidths=0, zorder=1)
            for name, mask in (("plant", up & ~free & (lab == PLANT)), ("artificial", up & (lab == ARTIFICIAL)),
                               ("ground", up & (lab == GROUND)), ("traversable plant", up & free),
                               ("floor-level voxel", low), ("overhead voxel", high), ("other", up & (lab >= len(SSM_CLASSES)))):
                if mask.any():
                    used.add(name)
        for x, y, r in outline.posts:
            ax.add_patch(plt.Circle((x, y), r, color=colours["post"], zorder=3))
            used.add("post")
        handles = []
        for i, res in enumerate(results):
            ls, mk = _TRIAL_LINES[i % len(_TRIAL_LINES)], _TRIAL_MARKERS[i % len(_TRIAL_MARKERS)]
            if res.trajectory is not None and len(res.trajectory):
                tr = np.asarray(res.trajectory)
                ax.plot(tr[:, 1], tr[:, 2], linestyle=ls, color=colours["trajectory"], lw=1.2, zorder=4)
                box = _robot_outline(tr[-1, 1], tr[-1, 2], tr[-1, 3], outline.robot_half_length, outline.robot_half_width)
                ax.plot(box[:, 0], box[:, 1], linestyle=ls, color=colours["robot"], lw=1.3, zorder=5)
                used.update(("trajectory", "robot"))
            stops = [s for s in res.stops if s.get("state") != DRIVING]
            if stops:
                ax.plot([s["x"] for s in stops], [s["y"] for s in stops], linestyle="none", marker=mk, ms=7, mfc=colours["stop"],
                        mec="white", mew=0.8, zorder=6 + i)
                used.add("stop")
            handles.append(Line2D([], [], linestyle=ls, color=colours["trajectory"], lw=1.2, marker=mk, ms=7, mfc=colours["stop"],
                                  mec="white", mew=0.8, label=_trial_verdict(res)))
        ax.set_aspect("equal")
        ax.set_xlim(min(p0[0], p1[0]) - 1.0, max(p0[0], p1[0]) + 0.6)
        ax.set_ylim(p0[1] - w / 2 - 0.7, p0[1] + w / 2 + 0.7)
        ax.set_title(_panel_title(label, results) if results else label, fontsize=9, loc="left")
        ax.set_xlabel("x along the path [m]")
        ax.set_ylabel("y [m]")
        if handles:  # outside the data: at the right of the panel
            ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=7, title="trials (line, stop marker)",
                      title_fontsize=7, frameon=False)
    # One colour legend for the whole figure, below the panels.
    square = dict(marker="s", linestyle="none", ms=7, mec="none")
    band = f"{floor_height:.2f}-{ceiling_height:.2f} m high"
    entries = [
        ("plant", Line2D([], [], mfc=palette[PLANT], **square), f"plant voxel, {band}: an obstacle"),
        ("traversable plant", Line2D([], [], mfc=np.array(TRAVERSABLE_PLANT_COLOUR) / 255.0, **square),
         f"traversable plant voxel, {band}: free, driven through"),
        ("artificial", Line2D([], [], mfc=palette[ARTIFICIAL], **square), f"artificial voxel (pipes, posts, wall), {band}: an obstacle"),
        ("ground", Line2D([], [], mfc=palette[GROUND], **square), f"ground voxel, {band}: an obstacle"),
        ("other", Line2D([], [], mfc=palette[len(SSM_CLASSES)], **square), f"voxel of no class, {band}"),
        ("floor-level voxel", Line2D([], [], mfc=colours["floor-level voxel"], **square),
         f"voxel below {floor_height:.2f} m (mostly floor), any class: under the safety box, never stops the robot"),
        ("overhead voxel", Line2D([], [], mfc=colours["overhead voxel"], **square),
         f"voxel above {ceiling_height:.2f} m, any class: over the safety box, never stops the robot"),
        ("path floor", Patch(color=colours["path floor"]), "path floor (concrete)"),
        ("post", Line2D([], [], marker="o", linestyle="none", ms=7, mfc=colours["post"], mec="none"), "post on the path (true position)"),
        ("trajectory", Line2D([], [], color=colours["trajectory"], lw=1.2), "trajectory (base_link)"),
        ("robot", Line2D([], [], color=colours["robot"], lw=1.3), "robot outline at the end of the trial"),
        ("stop", Line2D([], [], marker="X", linestyle="none", ms=7, mfc=colours["stop"], mec="white", mew=0.8),
         "stop: the safety controller held the robot (obstacle, stale cloud or no tf)"),
    ]
    shown = [(h, text) for key, h, text in entries if key in used]
    fig.legend([h for h, _ in shown], [t for _, t in shown], loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=3, fontsize=8,
               frameon=False, title="colours", title_fontsize=8)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def _write_figure_data(path, results: List[TrialResult], panels: List[tuple]) -> None:
    """``topdown.npz``: what ``topdown.png`` draws and ``report.json`` lacks (every trajectory,
    each panel's map and scene outline), so that :func:`plot_report` can redraw the figure."""
    import json

    from trav_nav.base.io_utils import atomic_path

    arrays: Dict[str, np.ndarray] = {}
    index = {id(r): i for i, r in enumerate(results)}  # by identity: results with arrays do not compare
    for i, res in enumerate(results):
        if res.trajectory is not None:
            arrays[f"trial{i}_trajectory"] = np.asarray(res.trajectory, np.float64)
    meta = []
    for group, outline, label in panels:
        first = index[id(group[0])]
        for key in ("map_points", "map_labels", "map_free"):
            value = getattr(group[0], key)
            if value is not None:
                arrays[f"trial{first}_{key}"] = np.asarray(value)
        o = {k: (np.asarray(v).tolist() if k in ("path_start", "path_end") else v) for k, v in asdict(outline).items()}
        meta.append({"trials": [index[id(r)] for r in group], "label": label, "outline": o})
    arrays["panels"] = np.array(json.dumps(meta))
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(str(tmp), **arrays)


def plot_report(out_dir, png=None):
    """Redraw ``topdown.png`` (or ``png``) from ``report.json`` and ``topdown.npz`` in ``out_dir``
    (as ``run_experiments`` wrote them), without running a trial. Returns the PNG's path."""
    import dataclasses
    import json
    from pathlib import Path

    out = Path(out_dir)
    report = json.loads((out / "report.json").read_text())
    names = {f.name for f in dataclasses.fields(TrialResult)}
    results = [TrialResult(**{k: v for k, v in s.items() if k in names}) for s in report["trials"]]
    with np.load(out / "topdown.npz") as data:
        for i, res in enumerate(results):
            for key in ("trajectory", "map_points", "map_labels", "map_free"):
                if f"trial{i}_{key}" in data:
                    setattr(res, key, data[f"trial{i}_{key}"])
        meta = json.loads(str(data["panels"]))
    panels = []
    for p in meta:
        o = dict(p["outline"])
        o["path_start"], o["path_end"] = np.asarray(o["path_start"], float), np.asarray(o["path_end"], float)
        o["posts"] = [tuple(q) for q in o["posts"]]
        panels.append(([results[i] for i in p["trials"]], SceneOutline(**o), p["label"]))
    png = out / "topdown.png" if png is None else Path(png)
    plot_topdown(panels, png, report.get("title", ""))
    return png


# ----------------------------------------------------------------------------------------------
# The trial loop
# ----------------------------------------------------------------------------------------------


class TrialWorld:
    """The simulated greenhouse of one trial (:class:`trav_nav.sim.simulator.Simulator`)."""

    def __init__(self, cfg: TrialConfig):
        from trav_nav.sim.simulator import Simulator, SimulatorConfig
        from trav_nav.sim.world import GreenhouseConfig, Obstacle, build_greenhouse

        house = GreenhouseConfig(seed=cfg.house_seed, variant=cfg.variant, path_length=cfg.path_length,
                                 unseen_objects=list(cfg.unseen_objects), look_seed=cfg.look_seed)
        if cfg.scenario == "post":
            house.obstacles = [Obstacle("post", x=cfg.post_distance, y=house.path_y(cfg.path_index), size=cfg.post_radius, height=1.5)]
        scene = build_greenhouse(house)
        # The trial seed drives the sensor noise; the house is the same for every seed.
        start = cfg.kill_start_offset if cfg.scenario == "kill" else cfg.start_offset
        sim_cfg = SimulatorConfig(seed=cfg.seed, greenhouse=cfg.variant, start_path=cfg.path_index, start_offset=start)
        self.sim = Simulator(sim_cfg, scene=scene)
        self.scene = scene
        self.robot = self.sim.robot
        self.path = scene.paths[cfg.path_index]
        if cfg.start_jitter > 0:
            x, y, yaw = self.robot.pose
            jitter = float(np.random.default_rng([cfg.seed, 77]).normal(0.0, cfg.start_jitter))
            self.sim.reset(x - math.sin(yaw) * jitter, y + math.cos(yaw) * jitter, yaw)
        self.outline = SceneOutline(
            path_start=np.asarray(self.path.start[:2], float),
            path_end=np.asarray(self.path.end[:2], float),
            path_width=float(self.path.width),
            posts=[(o.x, o.y, o.size) for o in scene.obstacles],
            robot_half_length=self.robot.config.length / 2,
            robot_half_width=self.robot.config.width / 2,
            floor_height=cfg.safety.z_min,
            ceiling_height=cfg.safety.z_max,
        )

    def progress(self) -> float:
        """base_link distance along the path from its entrance [m] (negative before it)."""
        d = self.path.end[:2] - self.path.start[:2]
        d = d / np.linalg.norm(d)
        return float(np.dot(np.array([self.robot.x, self.robot.y]) - self.path.start[:2], d))

    def render(self):
        """The camera frame at the current pose and sim time (world-frame pose in the frame)."""
        return self.sim.render_camera()

    def step(self, v: float, w: float, dt: float):
        return self.sim.step(v, w, dt)

    def post_gap(self) -> Optional[float]:
        """Ground-truth gap between the body's front edge and the nearest post surface or unseen
        object footprint [m] (None without either)."""
        from trav_nav.sim.unseen import front_edge_distances

        hl = self.robot.config.length / 2
        T_base_world = invert(self.robot.T_world_base)
        gaps = []
        for o in self.scene.obstacles:
            p = T_base_world @ np.array([o.x, o.y, 0.0, 1.0])
            gaps.append(float(p[0] - hl - o.size))
        if self.scene.unseen_objects:
            gaps.extend(front_edge_distances(self.scene.unseen_objects, self.robot.T_world_base, hl, self.robot.config.width / 2).tolist())
        return min(gaps) if gaps else None

    def close(self) -> None:
        self.sim.close()


def run_trial(cfg: TrialConfig, perception, progress: bool = False) -> TrialResult:
    """Run one closed-loop trial (see the module docstring); deterministic for a given config."""
    t_wall = time.perf_counter()
    world = TrialWorld(cfg)
    try:
        return _run(cfg, perception, world, t_wall, progress)
    finally:
        world.close()


def hold_record(event: str, t: float, distance: float, vmap: VoxelMap, frame, T_base_camera: np.ndarray,
                cfg: TrialConfig) -> Dict[str, Any]:
    """What holds the robot now: the map's obstacle voxels in the safety box (the box at the pose
    of ``frame``, the map's latest) by :data:`HOLD_CAUSES`, and the same voxels by what they are
    (:data:`~trav_nav.experiments.map_threshold.HOLD_TRUTH`, from the simulator's part ids of
    ``frame`` alone: a voxel that frame does not see counts as "other")."""
    from trav_nav.experiments.map_threshold import HOLD_TRUTH, truth_groups  # it imports this module

    snap = vmap.snapshot()
    in_box = points_in_box(transform_points(invert(frame.T_world_camera @ invert(T_base_camera)), snap.centroids), cfg.safety)
    held = snap.obstacle & in_box
    return {"event": event, "t": round(t, 3), "distance": round(distance, 3),
            "causes": dict(zip(HOLD_CAUSES, hold_causes(snap, in_box, cfg.voxel_map.threshold))),
            "parts": dict(zip(HOLD_TRUTH, truth_groups(frame, cfg.voxel_map, snap.keys[held]).tolist()))}


def _run(cfg: TrialConfig, perception, world: TrialWorld, t_wall: float, progress: bool) -> TrialResult:
    mcfg = VoxelMapConfig(**{**asdict(cfg.voxel_map), "geometry_only": cfg.mode == "geometry"})
    vmap = VoxelMap(mcfg, perception.class_likelihood, perception.trav_likelihood)
    # The perception node's pipeline: clouds in the camera optical frame, as published.
    pipeline = PerceptionPipeline(perception, vmap, clouds_in_camera_frame=True)
    T_base_camera = world.sim.rig.T_base_camera  # what tf gives the node for the rigid camera mount
    ctrl = SafetyController(cfg.safety)
    res = TrialResult(cfg.scenario, cfg.mode, cfg.seed)
    dt = cfg.control_period
    steps_per_frame = max(1, int(round(cfg.perception_period / dt)))
    latency_steps = int(round(cfg.perception_latency / dt))
    goal = world.path.length - cfg.end_margin
    limit = cfg.time_limit()
    n_steps = int(math.ceil(limit / dt))
    history = _MapHistory()
    frame = None  # the latest rendered frame
    pending: deque = deque()  # (available step, stamp, obstacle points in base_link at the stamp)
    cloud = None
    traj = []
    held_since: Optional[float] = None
    stopped_since: Optional[float] = None
    last_state = None
    in_collision = False
    in_stop = False  # held for a reason since the last time the robot drove
    killed = False
    kill_step = int(round(cfg.kill_time / dt))
    x_at_kill = None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, desc=f"{cfg.scenario}/{cfg.mode}/seed {cfg.seed}", unit="step", leave=False)
    for k in range(n_steps):
        t = k * dt
        killed = cfg.scenario == "kill" and k >= kill_step
        if killed and x_at_kill is None:
            x_at_kill = world.progress()
            res.driving_at_kill = abs(world.robot.v) > 1e-6
        # Perception: a frame every perception_period, its cloud usable after the latency.
        if k % steps_per_frame == 0 and not killed:
            frame = world.render()
            if hasattr(perception, "set_frame"):
                perception.set_frame(frame)
            out = pipeline.process(frame.rgb, frame.depth, frame.camera, frame.T_world_camera, t)
            res.frames += 1
            history.add(vmap.snapshot())
            pending.append((k + latency_steps, t, transform_points(T_base_camera, out.obstacle_points)))
        while pending and pending[0][0] <= k:
            cloud = pending.popleft()
        if cloud is None:
            cmd = ctrl.update(t, None, None, True)
        else:
            _, stamp, points_base = cloud
            cmd = ctrl.update(t, points_base, stamp, True)
        # Bookkeeping: stops, held time, kill response.
        if cmd.state != last_state:
            if cmd.state in (OBSTACLE, STALE_CLOUD, NO_TF) and not in_stop:
                in_stop = True
                stop = {"t": round(t, 3), "x": round(world.robot.x, 3), "y": round(world.robot.y, 3), "state": cmd.state}
                stop["reason"] = cmd.reason
                res.stops.append(stop)
            last_state = cmd.state
            in_stop = in_stop and cmd.state != DRIVING
        if cmd.v == 0.0:
            res.time_held += dt
        if killed and res.driving_at_kill and res.kill_stop_delay is None and cmd.v == 0.0:
            res.kill_stop_delay = round(t - cfg.kill_time, 3)
        event = world.step(cmd.v, cmd.w, dt)
        if event is not None and not in_collision:
            res.collisions += 1
            log.info("collision at t=%.2f s with %s", t, event.part)
        in_collision = event is not None
        traj.append((t + dt, world.robot.x, world.robot.y, world.robot.yaw))
        if bar is not None:
            bar.update(1)
        # Trial end conditions.
        progress_m = world.progress()
        if progress_m >= goal:
            res.traversed = True
            break
        moving = abs(world.robot.v) > 1e-6
        stopped_since = None if moving else (t if stopped_since is None else stopped_since)
        still = 0.0 if stopped_since is None else t - stopped_since
        if cfg.scenario == "kill" and killed and still >= cfg.settle_time:
            break
        if cfg.scenario in ("post", "unseen") and (still >= cfg.stuck_time or (still >= cfg.settle_time and world.post_gap() < 1.0)):
            break
        if cfg.scenario == "leaves":
            held = cmd.state in (OBSTACLE, HOLDOFF)
            held_since = (t if held_since is None else held_since) if held else None
            if held_since is not None and t - held_since >= cfg.stuck_time:
                if cfg.mode == "traversability" and frame is not None:
                    event = "intervention" if res.interventions < cfg.max_interventions else "stuck"
                    res.holds.append(hold_record(event, t, progress_m, vmap, frame, T_base_camera, cfg))
                if res.interventions < cfg.max_interventions:
                    res.interventions += 1  # a person clears the map (the paper restarts move_base)
                    pipeline.reset()
                    pending.clear()
                    cloud = None
                    ctrl.reset()
                    held_since = None
                else:
                    res.stuck = True
                    break
    if bar is not None:
        bar.close()
    res.sim_time = round(traj[-1][0] if traj else 0.0, 3)
    res.wall_time = round(time.perf_counter() - t_wall, 2)
    res.distance = round(world.progress(), 3)
    res.final_state = last_state or ""
    res.final_reason = cmd.reason if n_steps else ""
    if cfg.scenario in ("post", "unseen"):
        gap = world.post_gap()
        res.stopping_distance = None if gap is None else round(gap, 3)
        res.stopped_before_post = gap is not None and gap > 0 and res.collisions == 0 and not res.traversed
    if cfg.scenario == "kill" and x_at_kill is not None:
        res.kill_travel = round(world.progress() - x_at_kill, 3)
    res.trajectory = np.asarray(traj, dtype=np.float64).reshape(-1, 4)
    res.map_points, res.map_labels, res.map_free = history.arrays()
    return res


class _MapHistory:
    """Every voxel the local map ever held, with its latest state (for the top-down figure only:
    the map itself forgets voxels that left the view)."""

    def __init__(self):
        self.keys = np.zeros(0, np.int64)
        self.points = np.zeros((0, 3), np.float32)
        self.labels = np.zeros(0, np.uint8)
        self.free = np.zeros(0, bool)

    def add(self, snap) -> None:
        keys = np.concatenate([snap.keys, self.keys])  # newest first: np.unique keeps the first
        _, first = np.unique(keys, return_index=True)
        self.keys = keys[first]
        self.points = np.concatenate([snap.centroids, self.points])[first]
        self.labels = np.concatenate([snap.labels, self.labels])[first]
        self.free = np.concatenate([snap.free, self.free])[first]

    def arrays(self):
        return self.points, self.labels, self.free


# ----------------------------------------------------------------------------------------------
# Experiment sets (the CLI's `demo` and `navigation-report`)
# ----------------------------------------------------------------------------------------------


def run_experiments(
    plan: List[TrialConfig],
    perception,
    out_dir,
    title: str,
    progress: bool = True,
) -> Dict[str, Any]:
    """Run ``plan`` in order; write ``report.md``, ``report.json`` and ``topdown.png`` to ``out_dir``.

    The figure has one panel per (scenario, mode) with every trial's trajectory and stops over the
    first trial's map; ``topdown.npz`` keeps what it draws (:func:`plot_report` redraws it).
    Returns the JSON report.
    """
    from pathlib import Path

    from tqdm import tqdm

    from trav_nav.base.io_utils import write_json_atomic, write_text_atomic

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results: List[TrialResult] = []
    groups: Dict[tuple, tuple] = {}  # (scenario, mode) -> (its results, outline, label), in order of first appearance
    bar = tqdm(plan, desc="trials", unit="trial", disable=not progress)
    for cfg in bar:
        res = run_trial(cfg, perception)
        results.append(res)
        log.info("%s/%s seed %d: %s", cfg.scenario, cfg.mode, cfg.seed, res.summary())
        if (cfg.scenario, cfg.mode) not in groups:
            world = TrialWorld(cfg)
            outline = world.outline
            world.close()
            groups[(cfg.scenario, cfg.mode)] = ([], outline, f"{_SCENARIO_NAMES[cfg.scenario]}, {_MODE_NAMES[cfg.mode]}")
        groups[(cfg.scenario, cfg.mode)][0].append(res)
        bar.set_postfix_str(f"{cfg.scenario}/{cfg.mode}: {'traversed' if res.traversed else res.final_state}")
    rows = summarize(results)
    cloud_timeout = plan[0].safety.cloud_timeout if plan else None
    table = markdown_table(rows, cloud_timeout)
    first = plan[0] if plan else TrialConfig()
    setup = {
        "perception": getattr(perception, "name", "?"),
        "model": str(getattr(getattr(perception, "bundle", None), "path", "ground truth")),
        "variant": first.variant,
        "house_seed": first.house_seed,
        "path_index": first.path_index,
        "path_length_m": first.path_length,
        "speed_mps": first.safety.speed,
        "perception_period_s": first.perception_period,
        "perception_latency_s": first.perception_latency,
        "stuck_time_s": first.stuck_time,
        "max_interventions": first.max_interventions,
        "safety": asdict(first.safety),
        "voxel_map": asdict(first.voxel_map),
    }
    report = {"title": title, "setup": setup, "rows": rows, "trials": [r.summary() for r in results]}
    write_json_atomic(out / "report.json", report)
    md = [f"# {title}", "", table, "", "Setup: " + ", ".join(f"{k} {v}" for k, v in setup.items() if k not in ("safety", "voxel_map")), ""]
    md.append("Paper (real greenhouse, same controller): forward motion 5 of 5 trials traversed without interventions with the "
              "traversability-aware map; the geometry-only baseline failed consistently.")
    md.append("")
    md.append("Definitions: traversed = base_link reached the path end minus the end margin; a stop = a transition from driving "
              "to held; an intervention = the voxel map is cleared after the robot was held for the stuck time (at most "
              f"{first.max_interventions}, as the paper's costmap reset); stuck = held again for the stuck time afterwards.")
    write_text_atomic(out / "report.md", "\n".join(md) + "\n")
    panels = list(groups.values())
    _write_figure_data(out / "topdown.npz", results, panels)
    plot_topdown(panels, out / "topdown.png", title)
    return report


def forward_motion_plan(trials: int, seed: int = 0, variant: str = "A", path_length: float = 7.5, baseline_trials: Optional[int] = None,
                        **overrides) -> List[TrialConfig]:
    """The paper's forward-motion experiment: ``trials`` runs with the traversability-aware map and
    ``baseline_trials`` (default: the same number) with the geometry-only baseline."""
    base = trials if baseline_trials is None else baseline_trials
    plan = [TrialConfig(scenario="leaves", mode="traversability", seed=seed + i, variant=variant, path_length=path_length, **overrides)
            for i in range(trials)]
    plan += [TrialConfig(scenario="leaves", mode="geometry", seed=seed + i, variant=variant, path_length=path_length, **overrides)
             for i in range(base)]
    return plan


#: The experiments of :func:`full_plan`, in its order (the unseen objects have a plan of their own).
PLAN_SCENARIOS = ("leaves", "post", "kill")


def full_plan(trials: int, seed: int = 0, variant: str = "A", path_length: float = 7.5, scenarios: Sequence[str] = PLAN_SCENARIOS,
              **overrides) -> List[TrialConfig]:
    """Of ``scenarios``: forward motion (both modes: "leaves"), a post in the path ("post"),
    perception killed mid-run ("kill"). ValueError on an unknown or empty choice."""
    unknown = [s for s in scenarios if s not in PLAN_SCENARIOS]
    if unknown or not scenarios:
        raise ValueError(f"scenarios must be some of {', '.join(PLAN_SCENARIOS)}, got {', '.join(scenarios) or 'none'}")
    plan = forward_motion_plan(trials, seed, variant, path_length, **overrides) if "leaves" in scenarios else []
    for scenario in ("post", "kill"):
        if scenario in scenarios:
            plan += [TrialConfig(scenario=scenario, mode="traversability", seed=seed + i, variant=variant, path_length=path_length,
                                 **overrides) for i in range(trials)]
    return plan

