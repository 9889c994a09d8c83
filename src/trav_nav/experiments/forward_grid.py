"""Forward motion on every path: the paper's forward-motion experiment, traversability-aware map
only, in every (house, date, look, path) cell of a grid (``trav_nav forward-grid``, part of
``make navigation-report``).

Each cell runs ``trials`` trials of :func:`~trav_nav.experiments.closed_loop.forward_motion_plan`
(no geometry-only baseline) into ``out_dir/<cell folder>/`` (``report.md``, ``report.json``,
``topdown.png``, as ``trav_nav demo`` writes them), then ``forward_grid_summary.{md,json,png}`` in
``out_dir`` sums them up, one row per cell, with the forward-motion goal of issue 15 checked: at
least 90 % of the trials traversed, no collision, no intervention.

A finished cell also writes ``cell.json`` (what it was run with); a later run with the same
perception (``identity``: a bundle's weights digest, so a bundle retrained into the same file is
driven anew), trials, seed, settings and code version (a commit, or uncommitted changes, drive
it anew) reads the cell back instead of driving it again, so an interrupted grid continues where
it stopped (``resume=False`` drives every cell anew).
"""

import logging
import math
from dataclasses import asdict, dataclass
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from trav_nav.base.constants import GREENHOUSE_DATES
from trav_nav.experiments.closed_loop import held_by_text
from trav_nav.experiments.map_threshold import finish_figure, house_folder, look_name

log = logging.getLogger(__name__)

#: the goal: at least this share of a cell's trials traversed, with no collision and no intervention
GOAL_TRAVERSED_SHARE = 0.9


@dataclass(frozen=True)
class Cell:
    """One path of one house, on one date, in one look (None: the house's default look)."""

    house_seed: int
    variant: str
    path_index: int
    look_seed: Optional[int] = None

    def folder(self) -> str:
        """``house<seed>_<date>[_look<seed>]_path<index>``."""
        return f"{house_folder(self.house_seed, self.variant, self.look_seed)}_path{self.path_index}"


def grid_cells(houses: Sequence[int], variants: Sequence[str], paths: Sequence[int],
               looks: Sequence[Optional[int]] = (None,)) -> List[Cell]:
    """Every combination, houses outermost, paths innermost; ValueError on an empty list or an
    unknown date."""
    if not houses or not variants or not paths or not looks:
        raise ValueError("houses, dates, paths and looks need at least one value each")
    for v in variants:
        if v not in GREENHOUSE_DATES:
            raise ValueError(f"unknown date (variant) {v!r}; choose from {', '.join(GREENHOUSE_DATES)}")
    return [Cell(int(h), v, int(p), None if k is None else int(k)) for h in houses for v in variants for k in looks for p in paths]


def goal_met(row: Dict[str, Any]) -> bool:
    """At least :data:`GOAL_TRAVERSED_SHARE` of the trials traversed, 0 collisions, 0 interventions."""
    return (row["trials"] > 0 and row["traversed"] >= math.ceil(GOAL_TRAVERSED_SHARE * row["trials"] - 1e-9)
            and row["collisions"] == 0 and row["interventions"] == 0)


def cell_row(cell: Cell, forward_row: Dict[str, Any]) -> Dict[str, Any]:
    """The summary row of a cell from its report's forward-motion row (``summarize``'s)."""
    keys = ("trials", "traversed", "traversed_intervened", "stuck", "interventions", "collisions", "stops", "mean_distance")
    row: Dict[str, Any] = {**asdict(cell), **{k: forward_row[k] for k in keys}}
    for k in ("holds", "held_by", "held_parts"):  # a row of another scenario than the leaves has none
        row[k] = forward_row.get(k, 0 if k == "holds" else None)
    row["goal_met"] = goal_met(row)
    return row


def totals(rows: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """Trials, traversed, interventions, collisions summed over ``rows``, and the cells that meet the goal."""
    out = {k: int(sum(r[k] for r in rows)) for k in ("trials", "traversed", "interventions", "collisions", "stuck")}
    out["cells"] = len(rows)
    out["cells_goal_met"] = int(sum(bool(r["goal_met"]) for r in rows))
    return out


def summary_markdown(rows: Sequence[Dict[str, Any]]) -> str:
    """One line per cell and a total line."""
    lines = [f"Forward motion, traversability-aware map; goal per path: at least {GOAL_TRAVERSED_SHARE:.0%} of the trials "
             "traversed, 0 collisions, 0 interventions. Distance: mean progress along the path [m].", "",
             "Held by: at the interventions and stuck ends, the obstacle voxels in the safety box per hold, by why the map "
             "keeps them (class: not plant; traversability: plant at or below the threshold; net: a standing column) and, in "
             "brackets, by what the simulator says they are.", "",
             "| house | date | look | path | trials | traversed (intervened) | stuck | interventions | collisions | stops "
             "| distance | held by | goal |",
             "|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for r in rows:
        lines.append(f"| {r['house_seed']} | {r['variant']} | {look_name(r['look_seed'])} | {r['path_index']} | {r['trials']} | "
                     f"{r['traversed']} ({r['traversed_intervened']}) | {r['stuck']} | {r['interventions']} | {r['collisions']} | "
                     f"{r['stops']} | {r['mean_distance']:.2f} | {held_by_text(r['holds'], r['held_by'], r['held_parts'])} | "
                     f"{'met' if r['goal_met'] else 'not met'} |")
    t = totals(rows)
    lines.append(f"| all | | | | {t['trials']} | {t['traversed']} | {t['stuck']} | {t['interventions']} | {t['collisions']} | | | | "
                 f"{t['cells_goal_met']} of {t['cells']} |")
    return "\n".join(lines) + "\n"


#: The figure's short names of the hold causes.
_CAUSE_SHORT = {"traversability": "trav."}


def main_hold_cause(row: Dict[str, Any]) -> Optional[str]:
    """The cause (:data:`~trav_nav.experiments.closed_loop.HOLD_CAUSES`) of most of a cell's held
    voxels, the first of them on a tie; None without a hold or a held voxel."""
    by = row.get("held_by") or {}
    if not row.get("holds") or not any(by.values()):
        return None
    return max(by, key=lambda k: by[k])


def plot_summary(rows: Sequence[Dict[str, Any]], path, title: str = "") -> None:
    """PNG: per cell the share of trials traversed (without and with an intervention), the goal's
    line, and over the bar the count, the mean progress where a trial did not traverse, the
    collisions, and what held the robot most (:func:`main_hold_cause`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"h{r['house_seed']} {r['variant']}" + ("" if r["look_seed"] is None else f" L{r['look_seed']}") + f"\np{r['path_index']}"
              for r in rows]
    x = np.arange(len(rows))
    n = np.array([max(r["trials"], 1) for r in rows], dtype=float)
    clean = np.array([r["traversed"] - r["traversed_intervened"] for r in rows], dtype=float) / n
    helped = np.array([r["traversed_intervened"] for r in rows], dtype=float) / n
    fig, ax = plt.subplots(figsize=(max(5.0, 0.75 * len(rows) + 1.5), 3.8))
    ax.bar(x, 100 * clean, 0.7, color="tab:green", label="traversed, no intervention")
    ax.bar(x, 100 * helped, 0.7, bottom=100 * clean, color="tab:orange", label="traversed after an intervention")
    ax.hlines(100 * GOAL_TRAVERSED_SHARE, -0.5, len(rows) - 0.5, colors="k", linestyles="--", lw=0.8,
              label=f"goal: {GOAL_TRAVERSED_SHARE:.0%} without intervention")
    for i, r in enumerate(rows):
        note = f"{r['traversed']}/{r['trials']}" + ("" if r["traversed"] == r["trials"] else f"\n{r['mean_distance']:.1f} m")
        note += f"\n{r['collisions']} coll." if r["collisions"] else ""
        cause = main_hold_cause(r)
        note += f"\nheld: {_CAUSE_SHORT.get(cause, cause)}" if cause else ""
        ax.text(i, 101, note, ha="center", va="bottom", fontsize=7, color="tab:red" if r["collisions"] else "k")
    ax.set_xticks(x)
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_xlim(-0.5, len(rows) - 0.5)
    ax.set_ylim(0, 140 if any(main_hold_cause(r) for r in rows) else 125)
    ax.set_ylabel("% of trials")
    finish_figure(fig, ax, path, title, "upper left", ncol=3, frameon=False)


def _cell_key(label: str, identity: str, trials: int, seed: int, path_length: float, overrides: Dict[str, Any],
              code: str = "") -> Dict[str, Any]:
    """What a finished cell was run with (``cell.json``); equal keys -> the same trials. ``code``:
    the code's version (:func:`~trav_nav.model.bundle.code_version`), since the trials' outcome
    depends on the mapping and control code as much as on the bundle."""
    def plain(v):
        return asdict(v) if hasattr(v, "__dataclass_fields__") else v

    return {"perception": label, "identity": identity, "trials": int(trials), "seed": int(seed), "path_length": float(path_length),
            "overrides": {k: plain(v) for k, v in sorted(overrides.items())}, "code": code}


def run_grid(cells: Sequence[Cell], perception, out_dir, trials: int, seed: int = 0, path_length: float = 7.5,
             label: str = "", identity: str = "", resume: bool = True, progress: bool = True, **overrides) -> Dict[str, Any]:
    """Drive every cell (see the module's doc); ``label`` names the perception in the outputs,
    ``identity`` tells two perceptions of one label apart for resuming (e.g. a bundle's weights
    sha256); ``overrides`` are further ``TrialConfig`` fields (e.g. ``voxel_map``). Returns the
    summary (also written as ``forward_grid_summary.json``)."""
    import json
    from pathlib import Path

    from tqdm import tqdm

    from trav_nav.base.io_utils import write_json_atomic, write_text_atomic
    from trav_nav.experiments.closed_loop import forward_motion_plan, run_experiments

    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if not cells:
        raise ValueError("need at least one cell")
    for key in ("house_seed", "path_index", "variant", "look_seed"):
        if key in overrides:
            raise ValueError(f"{key} is set per cell, not as an override")
    name = label or getattr(perception, "name", "?")
    from trav_nav.model.bundle import code_version

    key = _cell_key(name, identity, trials, seed, path_length, overrides, code_version())
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: List[Dict[str, Any]] = []
    bar = tqdm(cells, desc="paths", unit="path", disable=not progress)
    for cell in bar:
        folder = out / cell.folder()
        done = folder / "cell.json"
        if resume and done.is_file():
            try:
                saved = json.loads(done.read_text())
            except (OSError, ValueError):
                saved = {}
            if saved.get("key") == key and "row" in saved:
                log.info("%s: already driven with the same settings, read back", cell.folder())
                rows.append(saved["row"])
                continue
        plan = forward_motion_plan(trials, seed, cell.variant, path_length, baseline_trials=0, house_seed=cell.house_seed,
                                   path_index=cell.path_index, look_seed=cell.look_seed, **overrides)
        report = run_experiments(plan, perception, folder,
                                 f"Forward motion: house {cell.house_seed}, date {cell.variant}, look {look_name(cell.look_seed)}, "
                                 f"path {cell.path_index} ({name})", progress=False)
        row = cell_row(cell, report["rows"][0])
        write_json_atomic(done, {"key": key, "row": row})
        rows.append(row)
        bar.set_postfix_str(f"{cell.folder()}: {row['traversed']}/{row['trials']}")
    summary = {"perception": name, "trials_per_path": int(trials), "seed": int(seed), "path_length": float(path_length),
               "goal_traversed_share": GOAL_TRAVERSED_SHARE, "rows": rows, "totals": totals(rows)}
    write_json_atomic(out / "forward_grid_summary.json", summary)
    write_text_atomic(out / "forward_grid_summary.md", f"# Forward motion on every path: {name}\n\n" + summary_markdown(rows))
    plot_summary(rows, out / "forward_grid_summary.png", f"{name}: forward motion, {trials} trial(s) per path")
    return summary
