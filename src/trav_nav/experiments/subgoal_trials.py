"""The paper's subgoal navigation experiment with the real move_base, through the ROS nodes.

Each trial is one ``roslaunch trav_nav subgoal_trial.launch`` (simulator, perception node, scan
filter, move_base, and the ``subgoal_trial`` node that plays the operator) on its own ROS master
port; this module plans the trials, runs them one after the other, and turns their JSON results
into the paper's table (Trials | Traversed (intervened) | Stuck), a JSON report and one top-down
PNG per trial (global costmap at the end, the last global plan, the trajectory, the subgoals).

Scenarios:

* ``leaves``: subgoals every ``subgoal_spacing`` metres along a leaf-covered path, from the
  headland to the path's end. Outcomes as in the paper: traversed; traversed after an
  intervention (one call of ``/move_base/clear_costmaps`` after ``stuck_time`` without progress,
  or after move_base aborted the goal; at most once); stuck.
* ``post``: a post stands on the path behind the leaves, a subgoal beyond it. Passed when the
  robot stopped before it, or passed it, without contact.
* ``kill``: the perception node is killed while the robot drives; move_base must stop the base
  ("Sensor data is out of date") within the cloud source's ``expected_update_rate`` plus one
  controller cycle after the last cloud arrived, without contact.

The outcome logic is :class:`SubgoalMonitor` (pure, unit-tested); the ROS side is
:mod:`trav_nav.ros.subgoal_trial`.
"""

import json
import logging
import math
import os
import shutil
import socket
import subprocess
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..base.constants import GREENHOUSE_DATES

log = logging.getLogger(__name__)

SCENARIOS = ("leaves", "post", "kill")
MODES = ("traversability", "geometry")
#: The paper's move_base experiment (Table "Results of navigation"): 12 trials, 8 traversed of
#: which 5 after an intervention, 4 stuck.
PAPER_ROW = {"trials": 12, "traversed": 8, "intervened": 5, "stuck": 4}
#: Collision events less than this far apart [s] belong to one contact (:func:`contact_episodes`, and
#: the ``subgoal_trial`` node's contact records).
CONTACT_GAP_S = 1.0


class SubgoalMonitor:
    """Subgoal sequencing and outcome of one trial, fed with ground-truth positions.

    Args:
        goals: subgoals (x, y) [m], in order.
        goal_tolerance: reached when this close [m].
        stuck_time: no progress for this long [s] -> intervention (or stuck).
        progress_distance: progress = the distance to the goal shrank by this much [m].
        max_interventions: interventions allowed in the trial.
    """

    def __init__(self, goals: Sequence[Tuple[float, float]], goal_tolerance: float = 0.3, stuck_time: float = 40.0,
                 progress_distance: float = 0.2, max_interventions: int = 1) -> None:
        if not goals:
            raise ValueError("need at least one subgoal")
        if goal_tolerance <= 0 or stuck_time <= 0 or progress_distance <= 0 or max_interventions < 0:
            raise ValueError("goal_tolerance, stuck_time and progress_distance must be > 0, max_interventions >= 0")
        self.goals = [tuple(map(float, g)) for g in goals]
        self.goal_tolerance = goal_tolerance
        self.stuck_time = stuck_time
        self.progress_distance = progress_distance
        self.max_interventions = max_interventions
        self.index = 0
        self.reached: List[float] = []
        self.interventions: List[float] = []
        self.outcome: Optional[str] = None
        self.end_time = 0.0
        self.end_xy: Tuple[float, float] = (math.nan, math.nan)
        self._best = math.inf
        self._t_best: Optional[float] = None

    @property
    def done(self) -> bool:
        return self.outcome is not None

    @property
    def current_goal(self) -> Tuple[float, float]:
        return self.goals[min(self.index, len(self.goals) - 1)]

    def update(self, t: float, xy: Tuple[float, float], aborted: bool = False) -> Optional[str]:
        """One observation at time ``t``; returns "next_goal", "intervene" or None (also when done)."""
        if self.done:
            return None
        self.end_time, self.end_xy = t, (float(xy[0]), float(xy[1]))
        gx, gy = self.current_goal
        d = math.hypot(xy[0] - gx, xy[1] - gy)
        if self._t_best is None:
            self._best, self._t_best = d, t
        if d <= self.goal_tolerance:
            self.reached.append(t)
            self.index += 1
            if self.index == len(self.goals):
                self.outcome = "traversed_intervened" if self.interventions else "traversed"
                return None
            self._t_best = None
            return "next_goal"
        if d < self._best - self.progress_distance:
            self._best, self._t_best = d, t
        if aborted or t - self._t_best >= self.stuck_time:
            if len(self.interventions) < self.max_interventions:
                self.interventions.append(t)
                self._best, self._t_best = d, t
                return "intervene"
            self.outcome = "stuck"
        return None

    def finish(self, reason: str) -> None:
        """End the trial from outside (``killed``, ``timeout``); keeps an outcome already set."""
        if self.outcome is None:
            self.outcome = reason

    def as_dict(self) -> Dict[str, Any]:
        return {
            "outcome": self.outcome,
            "goals": [list(g) for g in self.goals],
            "goals_reached": len(self.reached),
            "reached_at": [round(t, 2) for t in self.reached],
            "interventions": [round(t, 2) for t in self.interventions],
            "end_time": round(self.end_time, 2),
            "end_xy": [round(v, 3) for v in self.end_xy],
        }


class CostmapHistory:
    """The last ``window`` seconds of a costmap, to ask after a contact what it held at that point.

    A contact is known only when it happens, and by then the footprint's clearing
    (``footprint_clearing_enabled``) may have emptied the cell under the body's edge; what the
    planner saw is in the grids before. Each :meth:`add` keeps one grid (row = y, the
    OccupancyGrid's values: 100 lethal, 99 inscribed, -1 unknown) with its origin, both in the
    costmap's frame; grids older than ``window`` s before the newest are dropped.
    """

    def __init__(self, window: float = 3.0) -> None:
        if not window > 0:
            raise ValueError(f"window must be > 0 s, got {window}")
        self.window = float(window)
        self._grids: deque = deque()

    def __len__(self) -> int:
        return len(self._grids)

    def add(self, t: float, origin_xy: Tuple[float, float], resolution: float, grid: np.ndarray) -> None:
        """Keep ``grid`` (H, W), received at time ``t`` [s], whose cell (0, 0) starts at ``origin_xy`` [m]."""
        if grid.ndim != 2 or not resolution > 0:
            raise ValueError(f"a 2D grid with a resolution > 0 is needed, got shape {grid.shape}, resolution {resolution}")
        self._grids.append((float(t), float(origin_xy[0]), float(origin_xy[1]), float(resolution), grid))
        while self._grids and t - self._grids[0][0] > self.window:
            self._grids.popleft()

    def max_cost_near(self, xy: Tuple[float, float], radius: float = 0.1) -> List[Tuple[float, int]]:
        """(t, the highest known cost of the cell that holds ``xy`` and of the cells whose centre
        lies within ``radius`` of it (0: that cell alone)) per kept grid, oldest first; -1 where
        every such cell is unknown or off the grid."""
        out = []
        for t, ox, oy, res, grid in self._grids:
            h, w = grid.shape
            r = int(math.ceil(radius / res))
            ci, cj = int(math.floor((xy[1] - oy) / res)), int(math.floor((xy[0] - ox) / res))
            i0, i1, j0, j1 = max(ci - r, 0), min(ci + r + 1, h), max(cj - r, 0), min(cj + r + 1, w)
            best = -1
            if i0 < i1 and j0 < j1:
                ii, jj = np.mgrid[i0:i1, j0:j1]
                near = np.hypot(ox + (jj + 0.5) * res - xy[0], oy + (ii + 0.5) * res - xy[1]) <= radius + 1e-9
                near |= (ii == ci) & (jj == cj)
                vals = grid[i0:i1, j0:j1][near]
                if vals.size:
                    best = int(vals.max())
            out.append((t, best))
        return out


@dataclass
class SubgoalTrialConfig:
    """One trial. Positions in the simulator's world frame [m], times in sim seconds."""

    scenario: str = "leaves"
    mode: str = "traversability"
    variant: str = "A"  # greenhouse date
    house_seed: int = 2  # layout (and sensor noise) seed; the bundle was trained on house 0
    path_index: int = 0
    path_length: float = 7.5
    start_offset: float = -1.3  # [m] on the headland, clear of the crates along the front wall: the camera
    # sees the pipes' ends (x = -0.1) from here; from -0.8 they lie in its blind spot
    subgoal_spacing: float = 2.5  # [m]
    end_margin: float = 0.5  # [m] last subgoal this far before the path end
    post_x: float = 3.6  # [m] along the path (scenario post)
    kill_time: float = 15.0  # [s] after the first goal (scenario kill)
    goal_tolerance: float = 0.3
    stuck_time: float = 40.0
    timeout: float = 300.0
    real_time_factor: float = 1.0
    bundle: str = ""  # "" = the package's default bundle

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS}, got {self.scenario!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.variant not in GREENHOUSE_DATES:
            raise ValueError(f"variant must be one of {', '.join(GREENHOUSE_DATES)}, got {self.variant!r}")
        if not (0 <= self.path_index < 3):
            raise ValueError(f"path_index must be 0, 1 or 2 (the simulated house has 3 paths), got {self.path_index}")
        if self.subgoal_spacing <= 0 or self.real_time_factor <= 0:
            raise ValueError("subgoal_spacing and real_time_factor must be positive")

    @property
    def name(self) -> str:
        mode = "geom" if self.mode == "geometry" else "trav"
        return f"{self.scenario}_{mode}_{self.variant}_h{self.house_seed}_p{self.path_index}"

    @property
    def path_y(self) -> float:
        from trav_nav.sim.greenhouse import GreenhouseConfig

        return GreenhouseConfig(seed=self.house_seed, variant=self.variant).path_y(self.path_index)

    def subgoals(self) -> List[Tuple[float, float]]:
        """Subgoals on the path centre line, every ``subgoal_spacing`` from the entrance to the end."""
        end = self.path_length - self.end_margin
        if self.scenario == "post":
            end = min(end, self.post_x + 1.5)
        xs = list(np.arange(self.subgoal_spacing + self.start_offset, end, self.subgoal_spacing))
        if not xs or end - xs[-1] > 0.5:
            xs.append(end)
        else:
            xs[-1] = end
        return [(round(float(x), 3), round(self.path_y, 3)) for x in xs]

    def obstacles(self) -> List[Dict[str, Any]]:
        if self.scenario != "post":
            return []
        return [{"kind": "post", "x": self.post_x, "y": self.path_y, "size": 0.05, "height": 1.5}]

    def launch_args(self, result: Path) -> List[str]:
        args = {
            "greenhouse": self.variant,
            "seed": self.house_seed,
            "start_path": self.path_index,
            "start_offset": self.start_offset,
            "geometry_only": str(self.mode == "geometry").lower(),
            "obstacles": json.dumps(self.obstacles()),
            "real_time_factor": self.real_time_factor,
            "subgoals": json.dumps([list(g) for g in self.subgoals()]),
            "goal_tolerance": self.goal_tolerance,
            "stuck_time": self.stuck_time,
            "timeout": self.timeout,
            "kill_time": self.kill_time if self.scenario == "kill" else -1.0,
            "result": str(result),
        }
        if self.bundle:
            args["bundle"] = str(Path(self.bundle).resolve())  # the nodes run in ROS_HOME: an absolute path
        return [f"{k}:={v}" for k, v in args.items()]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_trial(cfg: SubgoalTrialConfig, out_dir: Path, wall_timeout: Optional[float] = None) -> Dict[str, Any]:
    """Run one trial in its own roslaunch (own master on a free local port); its result dict.

    The roslaunch output goes to ``out_dir/<name>.log``. A trial that produced no result (the
    launch failed, or ran past ``wall_timeout``) comes back with ``error`` set."""
    if shutil.which("roslaunch") is None:
        raise RuntimeError("roslaunch not found: source the catkin workspace (make setup) first")
    out_dir = Path(out_dir).resolve()  # roslaunch runs its nodes in ROS_HOME: pass absolute paths
    out_dir.mkdir(parents=True, exist_ok=True)
    result = out_dir / f"{cfg.name}.json"
    if result.exists():
        result.unlink()
    port = _free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_HOSTNAME="127.0.0.1")
    env.pop("ROS_IP", None)
    cmd = ["roslaunch", "-p", str(port), "trav_nav", "subgoal_trial.launch", *cfg.launch_args(result)]
    if wall_timeout is None:
        wall_timeout = cfg.timeout / cfg.real_time_factor + 180.0
    t0 = time.monotonic()
    with open(out_dir / f"{cfg.name}.log", "w") as logf:
        proc = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        try:
            proc.wait(timeout=wall_timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 2)  # SIGINT: roslaunch shuts its nodes down
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, 9)
                proc.wait()
    wall = time.monotonic() - t0
    if result.exists():
        data = json.loads(result.read_text())
    else:
        data = {"error": f"no result (roslaunch exit {proc.returncode}); see {out_dir / (cfg.name + '.log')}"}
    data["config"] = asdict(cfg)
    data["wall_s"] = round(wall, 1)
    data["summary"] = summarize(cfg, data)
    return data


def contact_episodes(collisions: List[Dict[str, Any]], gap: float = CONTACT_GAP_S) -> List[Dict[str, Any]]:
    """Collision events merged into episodes (events less than ``gap`` s apart)."""
    episodes: List[Dict[str, Any]] = []
    for e in sorted(collisions, key=lambda e: e.get("stamp", 0.0)):
        t = float(e.get("stamp", 0.0))
        if episodes and t - episodes[-1]["end"] <= gap:
            episodes[-1]["end"] = t
            episodes[-1]["events"] += 1
            episodes[-1]["parts"] = sorted(set(episodes[-1]["parts"]) | {e.get("part", "?")})
        else:
            episodes.append({"start": t, "end": t, "events": 1, "parts": [e.get("part", "?")], "position": e.get("position")})
    return episodes


def contact_cost_summary(entry: Dict[str, Any]) -> Dict[str, Any]:
    """What the costmaps held at a contact point (an entry of a trial's ``contact_costs``): per
    series (``local_cell``: the local costmap's cell under the point; ``local``, ``global``: the
    highest cost within ``radius``, the node's ``contact_radius``) the highest cost in the grids
    before the contact (``*_before``; None: no grid) and in the newest grid at it (``*_at``)."""
    out: Dict[str, Any] = {"part": entry.get("part", "?"), "stamp": entry.get("stamp"), "radius": entry.get("radius")}
    for name in ("local_cell", "local", "global"):
        series = [(float(dt), int(c)) for dt, c in entry.get(name) or []]
        before = [c for dt, c in series if dt < 0.0]
        out[f"{name}_before"] = max(before) if before else None
        out[f"{name}_at"] = series[-1][1] if series else None
    return out


def kill_latency(kill: Dict[str, Any]) -> Optional[float]:
    """Seconds from the last cloud before the kill to the first zero command after which move_base
    commanded nothing but zero; None when the base was never stopped."""
    cmds = kill.get("cmd_vel") or []
    last_cloud = kill.get("last_cloud")
    if last_cloud is None or not cmds:
        return None
    moving = [i for i, (_, v, w) in enumerate(cmds) if abs(v) > 1e-6 or abs(w) > 1e-6]
    first_zero = moving[-1] + 1 if moving else 0
    if first_zero >= len(cmds):
        return None
    return float(cmds[first_zero][0] - last_cloud)


def summarize(cfg: SubgoalTrialConfig, data: Dict[str, Any]) -> Dict[str, Any]:
    """The few numbers of a trial that go into the tables."""
    if "error" in data:
        return {"outcome": "error", "error": data["error"]}
    mon = data["monitor"]
    episodes = contact_episodes(data.get("collisions", []))
    s: Dict[str, Any] = {
        "outcome": mon["outcome"],
        "goals": f"{mon['goals_reached']}/{len(mon['goals'])}",
        "interventions": len(mon["interventions"]),
        "time_s": mon["end_time"],
        "end_xy": mon["end_xy"],
        "contacts": len(episodes),
        "contact_parts": sorted({p for e in episodes for p in e["parts"]}),
        "collision_events": len(data.get("collisions", [])),
    }
    if data.get("contact_costs"):
        s["contact_costs"] = [contact_cost_summary(e) for e in data["contact_costs"]]
    if cfg.scenario == "post":
        post_contact = any("post" in e["parts"] for e in episodes)
        s["post_contact"] = post_contact
        s["gap_to_post_m"] = round(cfg.post_x - 0.3 - mon["end_xy"][0], 3)  # body front to the post's centre line
    if cfg.scenario == "kill" and "kill" in data:
        latency = kill_latency(data["kill"])
        s["stop_latency_s"] = None if latency is None else round(latency, 3)
    return s


def full_plan(houses: Sequence[int] = (2, 3, 4), variants: Sequence[str] = GREENHOUSE_DATES, paths: Sequence[int] = (0, 1, 2),
              extra: Sequence[Tuple[int, str, int]] = ((5, "A", 0), (5, "B", 0)), baseline: bool = True,
              baseline_trials: int = 0, safety: bool = True, **overrides) -> List[SubgoalTrialConfig]:
    """The report's trials: leaves on every (house, date, path) plus ``extra`` (>= 20 in all by
    default), the geometry-only baseline on the first ``baseline_trials`` of the same goals (0 =
    all), a post behind the leaves and a kill, both on the first house."""
    cells = [(h, v, p) for h in houses for v in variants for p in paths] + list(extra)
    plan = [SubgoalTrialConfig(scenario="leaves", variant=v, house_seed=h, path_index=p, **overrides) for h, v, p in cells]
    if baseline:
        n = baseline_trials or len(cells)
        plan += [SubgoalTrialConfig(scenario="leaves", mode="geometry", variant=v, house_seed=h, path_index=p, **overrides)
                 for h, v, p in cells[:n]]
    if safety:
        h, v, p = cells[0]
        plan.append(SubgoalTrialConfig(scenario="post", variant=v, house_seed=h, path_index=p, **overrides))
        plan.append(SubgoalTrialConfig(scenario="kill", variant=v, house_seed=h, path_index=p, **overrides))
    return plan


def table_rows(results: List[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Rows of the paper's table: one per mode of the leaves scenario."""
    rows = []
    for mode in MODES:
        rs = [r for r in results if r["config"]["scenario"] == "leaves" and r["config"]["mode"] == mode]
        if not rs:
            continue
        outcomes = [r["summary"]["outcome"] for r in rs]
        rows.append({
            "mode": mode,
            "trials": len(rs),
            "traversed": sum(o in ("traversed", "traversed_intervened") for o in outcomes),
            "intervened": sum(o == "traversed_intervened" for o in outcomes),
            "stuck": sum(o not in ("traversed", "traversed_intervened") for o in outcomes),
            "errors": sum(o == "error" for o in outcomes),
            "contacts": sum(r["summary"].get("contacts", 0) for r in rs),
            "interventions": sum(r["summary"].get("interventions", 0) for r in rs),
        })
    return rows


def markdown(results: List[Dict[str, Any]], title: str) -> str:
    lines = [f"# {title}", "", "| Method | Trials | Traversed (intervened) | Stuck | Contacts | Interventions |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for r in table_rows(results):
        name = "Ours (move_base, traversability map)" if r["mode"] == "traversability" else "Geometry-only baseline"
        err = f" ({r['errors']} without result)" if r["errors"] else ""
        lines.append(f"| {name} | {r['trials']} | {r['traversed']} ({r['intervened']}) | {r['stuck']}{err} | {r['contacts']} "
                     f"| {r['interventions']} |")
    p = PAPER_ROW
    lines.append(f"| Paper (move_base) | {p['trials']} | {p['traversed']} ({p['intervened']}) | {p['stuck']} | - | - |")
    lines += ["", "| Trial | Outcome | Subgoals | Time [s] | End (x, y) | Contacts | Notes |",
              "| --- | --- | ---: | ---: | --- | ---: | --- |"]
    for r in results:
        s, c = r["summary"], r["config"]
        notes = []
        if c["scenario"] == "post":
            notes.append(f"post contact: {s.get('post_contact')}, gap body-post {s.get('gap_to_post_m')} m")
        if c["scenario"] == "kill":
            notes.append(f"stop {s.get('stop_latency_s')} s after the last cloud")
        if s.get("contact_parts"):
            notes.append("hit " + ", ".join(s["contact_parts"]))
        for cc in s.get("contact_costs", []):
            notes.append(f"{cc['part']} at {cc['stamp']:.1f} s: its cell {cc['local_cell_before']} before, {cc['local_cell_at']} at it, "
                         f"within {cc.get('radius')} m {cc['local_before']}, {cc['local_at']} (local); "
                         f"{cc['global_before']}, {cc['global_at']} (global)")
        if s["outcome"] == "error":
            notes.append(s.get("error", ""))
        end = s.get("end_xy") or ["-", "-"]
        trial = f"{c['scenario']} {c['mode']} {c['variant']} house {c['house_seed']} path {c['path_index']}"
        lines.append(f"| {trial} | {s['outcome']} | {s.get('goals', '-')} | {s.get('time_s', '-')} | ({end[0]}, {end[1]}) | "
                     f"{s.get('contacts', '-')} | {'; '.join(notes)} |")
    warnings: Dict[str, int] = {}
    for r in results:
        for k, v in r.get("move_base_warnings", {}).items():
            warnings[k] = warnings.get(k, 0) + v
    if warnings:
        lines += ["", "move_base warnings over all trials (numbers replaced by #):", ""]
        lines += [f"- {v} x `{k}`" for k, v in sorted(warnings.items(), key=lambda kv: -kv[1])]
    return "\n".join(lines) + "\n"


def plot_trial(result: Dict[str, Any], path: Path) -> None:
    """Top-down PNG: the global costmap at the end with the local costmap (dashed frame) over it,
    the last global plan, the trajectory, the subgoals, contacts (x)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from trav_nav.base.io_utils import save_figure

    cfg = result["config"]
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for cm in (result.get("costmap"), result.get("local_costmap")):
        if not cm:
            continue
        data = np.asarray(cm["data"], dtype=float)
        img = np.where(data < 0, np.nan, data)
        h, w = data.shape
        extent = (cm["x0"], cm["x0"] + w * cm["resolution"], cm["y0"], cm["y0"] + h * cm["resolution"])
        ax.imshow(img, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=100, interpolation="nearest")
        unknown = np.where(data < 0, 1.0, np.nan)
        ax.imshow(unknown, origin="lower", extent=extent, cmap="Blues", vmin=0, vmax=4, alpha=0.35, interpolation="nearest")
        if cm is result.get("local_costmap"):
            ax.add_patch(plt.Rectangle((extent[0], extent[2]), extent[1] - extent[0], extent[3] - extent[2], fill=False,
                                       ec="tab:blue", lw=0.8, ls="--"))
    if result.get("plan"):
        plan = np.asarray(result["plan"])
        ax.plot(plan[:, 0], plan[:, 1], "-", color="tab:green", lw=1.5, label="last global plan")
    if result.get("trajectory"):
        tr = np.asarray(result["trajectory"])
        ax.plot(tr[:, 1], tr[:, 2], "-", color="tab:red", lw=1.5, label="trajectory (ground truth)")
    goals = np.asarray((result.get("monitor") or {}).get("goals") or [[np.nan, np.nan]])
    ax.plot(goals[:, 0], goals[:, 1], "*", color="tab:orange", ms=12, label="subgoals")
    for e in contact_episodes(result.get("collisions", [])):
        if e.get("position"):
            ax.plot(e["position"][0], e["position"][1], "x", color="magenta", ms=9, mew=2)
    if cfg["scenario"] == "post":
        ax.add_patch(plt.Circle((cfg["post_x"], goals[0, 1]), 0.05, color="tab:purple"))
    s = result["summary"]
    ax.set_title(f"{cfg['scenario']} / {cfg['mode']} / greenhouse {cfg['variant']}, house {cfg['house_seed']}, path "
                 f"{cfg['path_index']}: {s['outcome']}, contacts {s.get('contacts', '-')}", fontsize=9)
    ax.set_xlabel("x [m] (world)")
    ax.set_ylabel("y [m]")
    y = goals[0, 1] if np.isfinite(goals[0, 1]) else 0.0
    ax.set_xlim(-1.5, cfg["path_length"] + 0.8)
    ax.set_ylim(y - 1.6, y + 1.6)
    ax.set_aspect("equal")
    ax.legend(loc="upper left", fontsize=7, ncol=3)
    save_figure(fig, path)
    plt.close(fig)


def run_report(plan: List[SubgoalTrialConfig], out_dir: Path, title: str, progress: bool = True) -> Dict[str, Any]:
    """Run ``plan``, write ``subgoal_report.md`` / ``.json`` and one PNG per trial; the report dict."""
    from trav_nav.base.io_utils import write_json_atomic, write_text_atomic

    out_dir = Path(out_dir)
    trials_dir = out_dir / "subgoal_trials"
    results: List[Dict[str, Any]] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(plan), desc="subgoal trials", unit="trial")
    for cfg in plan:
        r = run_trial(cfg, trials_dir)
        results.append(r)
        plot_trial(r, trials_dir / f"{cfg.name}.png")
        log.info("%s: %s", cfg.name, r["summary"])
        if bar is not None:
            bar.set_postfix_str(f"{cfg.name}: {r['summary']['outcome']}")
            bar.update(1)
        # partial report after each trial: an interrupted run keeps what it measured
        write_json_atomic(out_dir / "subgoal_report.json", {"title": title, "rows": table_rows(results), "trials": results})
    if bar is not None:
        bar.close()
    report = {"title": title, "rows": table_rows(results), "trials": results}
    write_json_atomic(out_dir / "subgoal_report.json", report)
    write_text_atomic(out_dir / "subgoal_report.md", markdown(results, title))
    return report


__all__ = [
    "MODES",
    "PAPER_ROW",
    "SCENARIOS",
    "CONTACT_GAP_S",
    "CostmapHistory",
    "SubgoalMonitor",
    "SubgoalTrialConfig",
    "contact_cost_summary",
    "contact_episodes",
    "full_plan",
    "kill_latency",
    "markdown",
    "plot_trial",
    "run_report",
    "run_trial",
    "summarize",
    "table_rows",
]
