"""The training pipeline, step by step, and all of it (``trav_nav build-model``):

    simulate-data -> train-sources -> pseudo-label -> train-ssm -> make-masks -> train-tem
    -> calibrate -> bundle

On a robot's own drive (``build-model --bag``, the config's ``drive`` section) the first steps
are convert-bag (:func:`trav_nav.ros.bag_recording.step_convert_bag`: the bag to ``data/drive``,
whose frames are both the target images and the traversal) and source-stand-ins (the simulator's
stand-ins of the source domains without a ``sources.roots`` folder).

Every step reads its inputs from and writes its outputs to ``work_dir``; a step can be rerun
alone (``trav_nav train-tem --set tem.epochs=100``) and an interrupted training step continues
with ``--resume``. No step reads a ground-truth label of a target (greenhouse) image; the
simulator's ground truth is only read by :func:`~trav_nav.training.masks.evaluate_masks` and
the pseudo-label report, which evaluate.

Layout of ``work_dir``::

    data/sources/<domain>/      labelled source datasets (simulator stand-ins, published formats)
    data/greenhouse_A/          recording of Greenhouse A (its RGB = the unlabeled target images)
    data/greenhouse_B/          recording of the traversal of Greenhouse B (TEM training)
    data/traversal_<date>/      simulate.extra_traversals: the same traversal on another date (TEM training)
    data/drive/                 with drive.bag: the bag's recording, in place of both greenhouses
    source_models/<domain>/     model.pt + checkpoints/
    pseudo_labels/              <frame>.png, split.json, stats.json (pseudo_labels.with_drives: d<k>_<frame>.png of the drives)
    ssm/                        model.pt + checkpoints/
    masks/                      <frame>.png, masks.json, report.json; standing/<frame>.png (negative masks)
    masks_<k>/                  the same for the k-th further drive (traversal_dirs; masks_summary.json: all drives)
    tem/                        features.npy (cache), model.pt + checkpoints/
    calibration.json            c, P(z_o | l), P(z_tau | tau)
    report.json                 summaries of all steps, ``warnings`` about weak steps
                                (:mod:`trav_nav.training.health`); config.<step>.yaml: resolved configs
"""

import json
import logging
import math
import re
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import torch

from ..base.classes import IGNORE_INDEX, NUM_SSM_CLASSES
from ..base.constants import DEFAULT_BUNDLE_NAME
from ..base.io_utils import write_json_atomic, write_text_atomic
from ..base.levels import level_summary
from .calibration import ClassLikelihoodAccumulator, mix_negative_likelihood
from .checkpoint import load_checkpoint, save_checkpoint
from .common import SegmentationArrays, seed_everything, set_threads
from .config import TrainingConfig, config_dict, save_resolved
from .distributed import DistContext, barrier, init_distributed
from .health import TrainingWarning, check_report, warning_dicts
from .images import load_source_arrays, load_target_images
from .masks import evaluate_masks, evaluate_negatives, make_masks, mask_frames
from .pseudo_labels import generate_pseudo_labels, load_pseudo_labels, predict_classes
from .sources import MODEL_FILE, load_model_file, train_source_model
from .ssm import train_ssm
from .tem import (
    cache_features,
    heldout_blocks,
    known_negatives_only,
    load_masks,
    mask_plant_share,
    plant_levels,
    split_blocks,
    ssm_plant_mask,
    tem_targets,
    train_tem,
    traversability_counts,
)

log = logging.getLogger(__name__)

Config = TrainingConfig


# ----------------------------------------------------------------------------- helpers
def work_dir(cfg: Config) -> Path:
    return Path(cfg.work_dir)


def input_size(cfg: Config) -> Tuple[int, int]:
    return cfg.input_width, cfg.input_height


def drive_dir(cfg: Config) -> Path:
    """The recording of the drive's bag (``drive.bag``), written by the convert-bag step."""
    return work_dir(cfg) / "data" / "drive"


def target_dir(cfg: Config) -> Path:
    """``pseudo_labels.target``, else the drive's recording (``drive.bag``), else Greenhouse A's views."""
    if cfg.pseudo_labels.target:
        return Path(cfg.pseudo_labels.target)
    return drive_dir(cfg) if cfg.drive.bag else work_dir(cfg) / "data" / "greenhouse_A"


def target_dirs(cfg: Config) -> List[Path]:
    """The folders of the SSM's target images: :func:`target_dir`, then (``pseudo_labels.with_drives``)
    every drive of :func:`traversal_dirs` that is not that folder (with ``drive.bag`` the drive is
    already the target)."""
    dirs = [target_dir(cfg)]
    if cfg.pseudo_labels.with_drives:
        for d in traversal_dirs(cfg):
            if all(d.resolve() != t.resolve() for t in dirs):
                dirs.append(d)
    return dirs


def folder_image_name(k: int, stem: str) -> str:
    """The name under which image ``stem`` of the k-th of several folders is kept beside the
    others' (pseudo-labels of target folders, or of drives): ``stem`` for the first, ``d<k>_<stem>`` after."""
    return stem if k == 0 else f"d{k}_{stem}"


def recording_image_of(name: str) -> Tuple[int, str]:
    """(folder index, name in its folder) of a :func:`folder_image_name` ``name`` of recording
    folders, whose own names (``000000``) never look like ``d<k>_...``."""
    m = re.fullmatch(r"d(\d+)_(.+)", name)
    return (int(m.group(1)), m.group(2)) if m else (0, name)


def load_targets(roots: List[Path], width: int, height: int, show: bool) -> Tuple[List[str], np.ndarray, List[int]]:
    """Names (:func:`folder_image_name`: the first folder's as they are, the k-th's prefixed
    ``d<k>_``), (N, height, width, 3) uint8 RGB and the number of images per folder of the target
    images of ``roots``."""
    names: List[str] = []
    images = []
    for k, root in enumerate(roots):
        local, im = load_target_images(root, width, height, show=show)
        names += [folder_image_name(k, n) for n in local]
        images.append(im)
    return names, images[0] if len(images) == 1 else np.concatenate(images), [len(im) for im in images]


def _split_roots(split: Dict) -> List[Path]:
    """The target folders of a ``pseudo_labels/split.json`` (one folder before ``with_drives``)."""
    return [Path(p) for p in split.get("targets", [split["target"]])]


def traversal_dir(cfg: Config) -> Path:
    """``masks.recording``, else the drive's recording (``drive.bag``), else Greenhouse B's traversal."""
    if cfg.masks.recording:
        return Path(cfg.masks.recording)
    return drive_dir(cfg) if cfg.drive.bag else work_dir(cfg) / "data" / "greenhouse_B"


def traversal_dirs(cfg: Config) -> List[Path]:
    """Every drive the masks and the TEM learn from: :func:`traversal_dir` first, then the
    simulator's traversals of the house's other dates (``simulate.extra_traversals``,
    ``data/traversal_<date>``; only where the first drive is the simulator's, neither
    ``masks.recording`` nor ``drive.bag`` set), then ``masks.more_recordings``."""
    dirs = [traversal_dir(cfg)]
    if not cfg.masks.recording and not cfg.drive.bag:
        dirs += [work_dir(cfg) / "data" / f"traversal_{v}" for v in cfg.simulate.extra_traversals]
    return dirs + [Path(r) for r in cfg.masks.more_recordings]


def mask_dirs(cfg: Config) -> List[Path]:
    """The masks folder of each drive of :func:`traversal_dirs`: ``masks/``, ``masks_1/``, ``masks_2/``, ..."""
    return [work_dir(cfg) / ("masks" if k == 0 else f"masks_{k}") for k in range(len(traversal_dirs(cfg)))]


def drive_masks(cfg: Config, hint: str = "run `trav_nav make-masks` first") -> List[Tuple[Path, Path, List[int]]]:
    """(recording, masks folder, frames that have a mask) of every drive (:func:`traversal_dirs`,
    :func:`mask_dirs`), in order; FileNotFoundError with ``hint`` for the first drive without masks."""
    out = []
    for recording, mask_dir in zip(traversal_dirs(cfg), mask_dirs(cfg)):
        frames = list(mask_frames(mask_dir))
        if not frames:
            raise FileNotFoundError(f"no masks in {mask_dir}; {hint}")
        out.append((recording, mask_dir, frames))
    return out


def source_root(cfg: Config, domain: str) -> Path:
    return Path(cfg.sources.roots.get(domain) or work_dir(cfg) / "data" / "sources" / domain)


def bundle_path(cfg: Config) -> Path:
    """``bundle.path``, or the package's default bundle (relative to the working folder, as ``work_dir``)."""
    return Path(cfg.bundle.path or DEFAULT_BUNDLE_NAME)


def report_path(cfg: Config) -> Path:
    """``bundle.report``, or ``<bundle path without .bundle>.report.json`` beside the bundle."""
    return Path(cfg.bundle.report) if cfg.bundle.report else bundle_path(cfg).with_suffix(".report.json")


def _json(obj):
    if isinstance(obj, dict):
        return {str(k): _json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return None if not math.isfinite(float(obj)) else float(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def update_report(cfg: Config, step: str, summary: Dict) -> List[TrainingWarning]:
    """Merge ``summary`` into ``<work_dir>/report.json`` under ``step`` and refresh its ``warnings``
    (:func:`~trav_nav.training.health.check_report` of the merged report); returns the warnings."""
    path = work_dir(cfg) / "report.json"
    report = json.loads(path.read_text()) if path.is_file() else {}
    report[step] = _json(summary)
    warnings = check_report(report)
    report["warnings"] = warning_dicts(warnings)
    write_json_atomic(path, report)
    return warnings


def print_warnings(warnings: List[TrainingWarning], step: Optional[str] = None) -> None:
    """Print ``warnings`` (those of ``step`` only, if given), one line each."""
    for w in warnings:
        if step is None or w.step == step:
            print(f"WARNING {w}", flush=True)


def start_step(cfg: Config, step: str) -> DistContext:
    """Threads, seeds and the distributed context of a step; rank 0 saves the resolved config."""
    set_threads(cfg.threads)
    seed_everything(cfg.seed)
    ctx = init_distributed(cfg.device)
    if ctx.is_main:
        save_resolved(cfg, work_dir(cfg) / f"config.{step}.yaml")
    return ctx


def _split(n: int, fraction: float, seed: int) -> Tuple[np.ndarray, np.ndarray]:
    if n < 5 or fraction <= 0:
        return np.arange(n), np.zeros(0, dtype=np.int64)
    order = np.random.default_rng(seed).permutation(n)
    k = max(1, int(round(fraction * n)))
    return np.sort(order[k:]), np.sort(order[:k])


# ----------------------------------------------------------------------------- steps
def step_train_sources(cfg: Config, resume: bool = False) -> Dict:
    """One source model per domain on its labelled dataset (mapped to 4 trav_nav classes)."""
    ctx = start_step(cfg, "train-sources")
    w, h = input_size(cfg)
    sc = cfg.sources
    out: Dict[str, Any] = {}
    for k, domain in enumerate(sc.domains):
        data = load_source_arrays(domain, source_root(cfg, domain), sc.split, w, h, sc.label_formats.get(domain) or None,
                                  limit=sc.limit, show=ctx.is_main)
        train_idx, val_idx = _split(len(data), sc.val_fraction, cfg.seed + k)
        fit = replace(sc.fit, seed=cfg.seed + 100 * k)
        summary = train_source_model(data.subset(train_idx), data.subset(val_idx) if val_idx.size else None, fit,
                                     work_dir(cfg) / "source_models" / domain, ctx, cfg.scale, resume, domain)
        out[domain] = summary
        log.info("source model %s: best held-out loss %.4f (epoch %d), %.0f s", domain, summary["best_loss"], summary["best_epoch"],
                 summary["seconds"])
    if ctx.is_main:
        update_report(cfg, "train_sources", out)
    return out


def _source_models(cfg: Config, device: torch.device) -> List[torch.nn.Module]:
    models = []
    for domain in cfg.sources.domains:
        path = work_dir(cfg) / "source_models" / domain / MODEL_FILE
        models.append(load_model_file(path, device))
    return models


def step_pseudo_label(cfg: Config, target: Optional[Path] = None, out_dir: Optional[Path] = None) -> Dict:
    """Pseudo-label the target images (``target``, else :func:`target_dirs`) by the source models'
    vote; write the SSM train/held-out split."""
    ctx = start_step(cfg, "pseudo-label")
    w, h = input_size(cfg)
    roots = [Path(target)] if target is not None else target_dirs(cfg)
    out_dir = Path(out_dir) if out_dir is not None else work_dir(cfg) / "pseudo_labels"
    names, images, per_folder = load_targets(roots, w, h, show=ctx.is_main)
    pc = cfg.pseudo_labels
    stats: Dict[str, Any] = {}
    if ctx.is_main:
        stats = generate_pseudo_labels(_source_models(cfg, ctx.device), images, names, out_dir, ctx.device, pc.mode, pc.batch_size)
        train_idx, held_idx = split_blocks(len(names), pc.heldout_fraction, 10)
        write_json_atomic(out_dir / "split.json", {"target": str(roots[0]), "targets": [str(r) for r in roots],
                                                   "train": [names[i] for i in train_idx], "heldout": [names[i] for i in held_idx]})
        stats.update(target=str(roots[0]), train_images=int(len(train_idx)), heldout_images=int(len(held_idx)),
                     source_domains=list(cfg.sources.domains))
        if len(roots) > 1:
            stats.update(targets=[str(r) for r in roots], target_images=per_folder)
        stats.update(_pseudo_label_accuracy(roots, out_dir, names, w, h))
        write_json_atomic(out_dir / "stats.json", _json(stats))
        print_warnings(update_report(cfg, "pseudo_labels", stats), "pseudo_labels")
    barrier(ctx)
    return stats


def _ground_truth_of(roots: List[Path], w: int, h: int) -> Optional[Callable[[str], np.ndarray]]:
    """EVALUATION ONLY: the (h, w) simulator class labels of a target image by its pseudo-label
    name, or None unless every target folder is a recording with ground truth (a mix would not be
    the same measure)."""
    from ..data.recording import Recording
    from .images import resize_labels

    recs = [Recording(r) if (r / "meta.json").is_file() else None for r in roots]
    if not all(rec is not None and rec.has_ground_truth for rec in recs):
        return None

    def labels(name: str) -> np.ndarray:
        k, n = recording_image_of(name)
        return resize_labels(recs[k].ground_truth(int(n))[0], w, h)

    return labels


def _pseudo_label_accuracy(roots: List[Path], label_dir: Path, names: List[str], w: int, h: int) -> Dict:
    """EVALUATION ONLY: agreement of the pseudo-labels with the simulator ground truth, if present."""
    truth = _ground_truth_of(roots, w, h)
    if truth is None:
        return {}
    correct = labelled = 0
    for name in names:
        gt = truth(name)
        lab = load_pseudo_labels(label_dir, [name], w, h)[0]
        m = (lab != IGNORE_INDEX) & (lab < NUM_SSM_CLASSES) & (gt < NUM_SSM_CLASSES)
        correct += int((lab[m] == gt[m]).sum())
        labelled += int(m.sum())
    return {"eval_pseudo_label_accuracy_vs_gt": correct / max(labelled, 1)}


def _target_arrays(cfg: Config, which: str, show: bool) -> Tuple[List[str], SegmentationArrays]:
    w, h = input_size(cfg)
    label_dir = work_dir(cfg) / "pseudo_labels"
    split = json.loads((label_dir / "split.json").read_text())
    names_all, images, _ = load_targets(_split_roots(split), w, h, show)
    index = {n: i for i, n in enumerate(names_all)}
    names = split[which]
    sel = np.array([index[n] for n in names], dtype=np.int64)
    return names, SegmentationArrays(images[sel], load_pseudo_labels(label_dir, names, w, h))


def step_train_ssm(cfg: Config, resume: bool = False) -> Dict:
    """The SSM on the pseudo-labelled target images (uncertainty-weighted loss)."""
    ctx = start_step(cfg, "train-ssm")
    _, data = _target_arrays(cfg, "train", ctx.is_main)
    train_idx, val_idx = _split(len(data), 0.1, cfg.seed + 7)
    sc = cfg.ssm
    init = work_dir(cfg) / "source_models" / sc.init_from / MODEL_FILE if sc.init_from else None
    summary = train_ssm(data.subset(train_idx), data.subset(val_idx) if val_idx.size else None,
                        replace(sc.fit, seed=cfg.seed + 1000), work_dir(cfg) / "ssm", ctx, cfg.scale, cfg.tem_kernel, init, resume)
    if ctx.is_main:
        print_warnings(update_report(cfg, "train_ssm", summary), "train_ssm")
    return summary


def step_make_masks(cfg: Config) -> Dict:
    """Traversability masks of every drive (:func:`traversal_dirs`, each into its folder of
    :func:`mask_dirs`); coverage/precision against the simulator's GT where a drive has it.
    Several drives: :func:`combine_mask_summaries`.

    Distributed: rank 0 makes them, the others wait and return its summary."""
    ctx = start_step(cfg, "make-masks")
    summary_path = work_dir(cfg) / "masks_summary.json"
    if ctx.is_main:
        drives = list(zip(traversal_dirs(cfg), mask_dirs(cfg)))
        per = [_make_masks(cfg, rec, out, (cfg.masks.trajectory or None) if k == 0 else None, k, len(drives))
               for k, (rec, out) in enumerate(drives)]
        summary = per[0] if len(per) == 1 else combine_mask_summaries(per)
        write_json_atomic(summary_path, _json(summary))
        print_warnings(update_report(cfg, "masks", summary), "masks")
    barrier(ctx)
    return summary if ctx.is_main else json.loads(summary_path.read_text())


#: Counts of a drive's masks summary that :func:`combine_mask_summaries` adds up.
_SUMMED_MASK_KEYS = ("frames", "map_voxels", "traversed_voxels", "standing_voxels", "seconds")
#: Pixel fractions that it averages over the drives, weighted by their frames.
_AVERAGED_MASK_KEYS = ("positive_pixel_fraction", "negative_pixel_fraction")


def combine_mask_summaries(per: List[Dict[str, Any]]) -> Dict[str, Any]:
    """One masks summary of several drives: the first drive's, with the counts of
    :data:`_SUMMED_MASK_KEYS` summed and the fractions of :data:`_AVERAGED_MASK_KEYS` averaged
    weighted by frames (what the TEM trains on); ``recordings`` and ``drives`` (every drive's own
    summary) added. The ground-truth figures (``eval_*``) stay the first drive's; ``drives`` has
    each one's."""
    if not per:
        raise ValueError("no drives to combine")
    out = dict(per[0])
    frames = np.array([float(d["frames"]) for d in per])
    for k in _SUMMED_MASK_KEYS:
        out[k] = type(per[0][k])(sum(d[k] for d in per))
    for k in _AVERAGED_MASK_KEYS:
        out[k] = float(np.dot(frames, [float(d[k]) for d in per]) / max(frames.sum(), 1.0))
    out["recordings"] = [d["recording"] for d in per]
    out["drives"] = per
    return out


def _make_masks(cfg: Config, recording: Path, out: Path, trajectory: Optional[str], drive: int = 0, drives: int = 1) -> Dict:
    """The masks of drive ``drive`` (of ``drives``, from 0): ``recording`` into ``out``, its summary (``report.json`` there)."""
    t0 = time.time()
    result = make_masks(recording, cfg.masks.mask_config(), out, trajectory)
    summary: Dict[str, Any] = {"recording": str(recording), "frames": int(len(result.frames)), "map_voxels": result.num_map_voxels,
                               "traversed_voxels": result.num_traversed_voxels, "positive_pixel_fraction": result.positive_fraction,
                               "standing_voxels": result.num_standing_voxels, "negative_pixel_fraction": result.negative_fraction,
                               "seconds": time.time() - t0}
    from ..data.recording import Recording

    which = f" (drive {drive + 1} of {drives}: {recording})" if drives > 1 else ""
    if Recording(recording).has_ground_truth:
        ev = evaluate_masks(recording, out)
        summary.update({f"eval_{k}": v for k, v in ev.items()})
        print(f"masks{which}: {ev['frames']} frames, coverage of traversable plant pixels {100 * ev['coverage']:.1f} % "
              f"(paper: 40-50 %), precision {100 * ev['precision']:.1f} %; in the swept corridor "
              f"({_pct(_json(ev['corridor_share']))} of them) {_pct(_json(ev['corridor_coverage']))}")
        neg = evaluate_negatives(recording, out)
        summary.update({f"eval_negative_{k}": v for k, v in neg.items()})
        print(f"negative masks{which}: {100 * neg['coverage']:.1f} % of the non-traversable plant pixels, precision "
              f"{100 * neg['precision']:.1f} %, {100 * neg['traversable_hit']:.2f} % of the traversable plant pixels")
    elif which:
        print(f"masks{which}: {summary['frames']} frames, {100 * summary['positive_pixel_fraction']:.2f} % of their pixels")
    write_json_atomic(out / "report.json", _json(summary))
    return summary


def _tem_data(cfg: Config, net, ctx: DistContext,
              negatives: bool = False) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray], int]:
    """Cached TEM features, the masks of the traversal frames, (``negatives``) their negative
    masks, else None (features computed once), and the number of recorded frames. The frames are
    those of every drive (:func:`traversal_dirs`), in order, each with its masks
    (:func:`mask_dirs`). With ``tem.photometric`` > 0 the cache holds the frames and then
    ``tem.photometric_copies`` camera-effect copies of them
    (:func:`~trav_nav.training.tem.copy_split`), and the masks repeat for the copies: the first
    rows, as many as the recorded frames, are those frames."""
    from .common import photometric_jitter

    w, h = input_size(cfg)
    drives = drive_masks(cfg)
    copies = cfg.tem.copies
    masks = np.tile(np.concatenate([load_masks(d, f, w, h) for _, d, f in drives]), (copies + 1, 1, 1))
    if negatives:
        negatives = np.tile(np.concatenate([load_masks(d, f, w, h, negative=True) for _, d, f in drives]), (copies + 1, 1, 1))
    else:
        negatives = None
    n = sum(len(f) for _, _, f in drives)
    path = work_dir(cfg) / "tem" / "features.npy"
    meta_path = path.with_suffix(".json")
    ssm_path = work_dir(cfg) / "ssm" / MODEL_FILE
    key = {"frames": drives[0][2], "ssm_mtime": ssm_path.stat().st_mtime, "size": [w, h],
           **({"photometric": cfg.tem.photometric, "copies": copies, "seed": cfg.seed} if copies else {}),
           **({"drives": [[str(r), f] for r, _, f in drives]} if len(drives) > 1 else {})}
    if path.is_file() and meta_path.is_file() and json.loads(meta_path.read_text()) == key:
        return np.load(str(path), mmap_mode="r"), masks, negatives, n
    if ctx.is_main:
        from ..data.recording import Recording
        from .images import resize_rgb

        images = np.stack([resize_rgb(rec.rgb(i), w, h) for r, _, f in drives for rec in [Recording(r)] for i in f])
        if copies:  # the same frames through other cameras: one draw per copy and frame, seeded
            images = np.concatenate([images] + [photometric_jitter(images, np.random.default_rng([cfg.seed, 3000, k]),
                                                                   cfg.tem.photometric) for k in range(copies)])
        cache_features(net, images, path, ctx.device)
        write_json_atomic(meta_path, key)
    barrier(ctx)
    return np.load(str(path), mmap_mode="r"), masks, negatives, n


def step_train_tem(cfg: Config, resume: bool = False) -> Dict:
    """TEM on cached frozen-SSM features with the traversability masks (PU learning); c from a held-out split."""
    ctx = start_step(cfg, "train-tem")
    net = load_model_file(work_dir(cfg) / "ssm" / MODEL_FILE, ctx.device)
    net.freeze_ssm()
    features, masks, negatives, n = _tem_data(cfg, net, ctx, negatives=cfg.tem.negatives == "standing")
    tem_cfg = replace(cfg.tem, seed=cfg.seed + 2000)
    if net.tem_hidden != tem_cfg.hidden:  # the SSM step built the paper's TEM; this one has a hidden layer (or back)
        torch.manual_seed(tem_cfg.seed)
        net.set_tem(net.tem_kernel, tem_cfg.hidden)  # train_tem moves it to the device
    plant = ssm_plant_mask(net, features, ctx.device)  # for the unlabelled set and the masks' check, computed once
    targets = tem_targets(net, features, masks, tem_cfg.unlabeled, ctx.device, negatives, plant)
    summary = train_tem(net, features, targets, tem_cfg, work_dir(cfg) / "tem" / "checkpoints", ctx, resume, frames=n)
    summary["unlabeled"] = tem_cfg.unlabeled
    summary["negatives"] = tem_cfg.negatives
    summary["hidden"] = tem_cfg.hidden
    summary["photometric"] = tem_cfg.photometric
    summary["mask_plant_share"] = mask_plant_share(plant[:n], masks[:n])
    if ctx.is_main:
        save_checkpoint(work_dir(cfg) / "tem" / MODEL_FILE, {"model": net.state_dict(), "net_config": net.config(), "c": summary["c"]})
        loss = "nnPU risk" if tem_cfg.loss == "nnpu" else "BCE"
        print(f"TEM: c = {summary['c']:.4f}, best held-out {loss} {summary['best_loss']:.4f} at epoch {summary['best_epoch']}")
        print_warnings(update_report(cfg, "train_tem", summary), "train_tem")
    barrier(ctx)  # tem/model.pt exists for every rank once this returns
    return summary


@torch.no_grad()
def step_calibrate(cfg: Config) -> Dict:
    """P(z_o | l) on the held-out pseudo-labelled target images, P(z_tau | tau) and the plant level (trav_level) over the mask frames."""
    ctx = start_step(cfg, "calibrate")
    state = load_checkpoint(work_dir(cfg) / "tem" / MODEL_FILE, map_location=ctx.device)
    from ..model.network import TravNet

    net = TravNet(**state["net_config"])
    net.load_state_dict(state["model"])
    net.to(ctx.device).eval()
    c = float(state["c"])
    prior = cfg.calibration.prior
    names, held = _target_arrays(cfg, "heldout", ctx.is_main)
    if not len(held):
        raise ValueError("no held-out target images for P(z_o | l); raise pseudo_labels.heldout_fraction")
    cls_acc = ClassLikelihoodAccumulator(NUM_SSM_CLASSES)
    pred = predict_classes(net, held.images, ctx.device, cfg.pseudo_labels.batch_size, desc="calibration")
    cls_acc.add(held.labels, pred)
    share = cfg.calibration.negative_share
    features, masks, negatives, n = _tem_data(cfg, net, ctx, negatives=cfg.tem.negatives == "standing" or share > 0)
    features, masks = features[:n], masks[:n]  # the tables are of the recorded frames, not of their camera-effect copies
    negatives = None if negatives is None else negatives[:n]
    unlabeled = cfg.tem.unlabeled
    targets = tem_targets(net, features, masks, unlabeled, ctx.device, negatives)
    frames = calibration_frames(cfg, targets)
    # one TEM pass over the frames fills the table's histograms and (share > 0) the known negatives'
    trav_acc, *more = traversability_counts(net, features, [targets] + ([known_negatives_only(targets)] if share > 0 else []),
                                            c, frames, ctx.device)
    trav_likelihood = trav_acc.likelihood(prior)
    extra: Dict[str, Any] = {}
    if share > 0:
        (neg_acc,) = more
        trav_likelihood = mix_negative_likelihood(trav_likelihood, neg_acc.likelihood(prior), share)
        extra["trav_negative_counts"] = neg_acc.counts
    # the plant level of the same frames, which the map's date alignment brings every frame near
    drive_level = level_summary(plant_levels(net, features, c, frames, ctx.device))
    if drive_level is not None:
        extra["trav_level"], lo, hi, _ = drive_level
        extra["trav_level_spread"] = [lo, hi]
    extra["trav_level_frames"] = 0 if drive_level is None else drive_level[3]
    ev = _ssm_accuracy(cfg, names, pred)
    summary = {"c": c, "class_likelihood": cls_acc.likelihood(prior), "class_counts": cls_acc.counts, **ev,
               "trav_likelihood": trav_likelihood, "trav_counts": trav_acc.counts, **extra, "prior": prior, "tem_unlabeled": unlabeled,
               "tem_negatives": cfg.tem.negatives, "negative_share": share, "calibration_frames": cfg.calibration.frames,
               "heldout_images": len(names), "mask_frames": int(len(features)), "trav_table_frames": int(len(frames)),
               "pseudo_label_agreement_heldout": float(np.trace(cls_acc.counts) / max(cls_acc.counts.sum(), 1))}
    if ctx.is_main:
        write_json_atomic(work_dir(cfg) / "calibration.json", _json(summary))
        print_warnings(update_report(cfg, "calibration", {k: v for k, v in summary.items() if not k.endswith("counts")}),
                       "calibration")
    barrier(ctx)
    return summary


def calibration_frames(cfg: Config, targets: np.ndarray) -> np.ndarray:
    """The traversal frames whose pixels make P(z_tau | tau) (``calibration.frames``): every one
    (``all``), or the TEM's held-out blocks (``heldout``, the split of ``train_tem``), which its
    weights never fitted: their outputs are those of frames it never saw, as in deployment.
    Without a mask pixel in those blocks (a very short drive) the tables fall back on every frame,
    with a warning, as the TEM's early stopping does (the health check sees it: a heldout table of
    every frame)."""
    n = len(targets)
    if cfg.calibration.frames == "all":
        return np.arange(n)
    _, held = heldout_blocks(targets, n, cfg.tem.heldout_fraction, cfg.tem.heldout_block)
    if held.size:
        return held
    log.warning("calibration: the TEM's held-out frames hold no mask pixel; P(z_tau | tau) is made from every frame")
    return np.arange(n)


def _ssm_accuracy(cfg: Config, names: List[str], pred: np.ndarray) -> Dict:
    """EVALUATION ONLY: pixel accuracy of the SSM on the held-out target images against the simulator GT, if present."""
    roots = _split_roots(json.loads((work_dir(cfg) / "pseudo_labels" / "split.json").read_text()))
    truth = _ground_truth_of(roots, *input_size(cfg))
    if truth is None:
        return {}
    correct = total = 0
    for name, p in zip(names, pred):
        gt = truth(name)
        m = gt < NUM_SSM_CLASSES
        correct += int((p[m] == gt[m]).sum())
        total += int(m.sum())
    return {"eval_ssm_accuracy_vs_gt_heldout": correct / max(total, 1)}


def training_machine(cfg: Config) -> Dict[str, Any]:
    """What the weights' floating-point results depend on beyond the code, data and seeds: the same
    run gives bit-identical weights on one kind of CPU, other weights on another (vector kernels
    sum in another order: the first source model already differs, README: Training). ``key`` is the
    compiled runtime's machine key (torch version, architecture, CPU flags)."""
    from ..model.compiled import cpu_model, machine_key

    return {"cpu": cpu_model(), "cpu_capability": torch.backends.cpu.get_cpu_capability(), "key": machine_key(),
            "threads": cfg.threads, "device": cfg.device}


def step_bundle(cfg: Config) -> Dict:
    """Write the model bundle (weights + c + likelihood tables + provenance + the training
    warnings of ``report.json``) and the training report. Distributed: rank 0 writes, the others wait."""
    ctx = start_step(cfg, "bundle")
    if ctx.is_main:
        summary = _bundle(cfg)
    barrier(ctx)
    return summary if ctx.is_main else {"path": str(bundle_path(cfg))}


def _bundle(cfg: Config) -> Dict:
    from ..model.bundle import BundleMeta, save_bundle
    from ..model.network import TravNet

    state = load_checkpoint(work_dir(cfg) / "tem" / MODEL_FILE)
    net = TravNet(**state["net_config"])
    net.load_state_dict(state["model"])
    cal = json.loads((work_dir(cfg) / "calibration.json").read_text())
    report = json.loads((work_dir(cfg) / "report.json").read_text())
    if cfg.drive.bag:
        sources = report.get("source_data") or {}
        data = (f"rosbag {Path(cfg.drive.bag).name} (its frames: the unlabeled target images and the traversal of the masks), "
                "source domains " + ", ".join(f"{d} ({sources.get(d, 'unknown')})" for d in cfg.sources.domains)
                + "; no target ground truth used in training")
    else:
        data = ("simulator stand-ins: Greenhouse A (unlabeled target images), Greenhouse B (traversal + masks"
                + (", its frames also target images" if cfg.pseudo_labels.with_drives else "") + "), "
                f"source domains {cfg.sources.domains}; no target ground truth used in training")
    provenance = {
        "data": data,
        "seeds": {"seed": cfg.seed, "greenhouse_seed": cfg.simulate.greenhouse_seed},
        "training": {k: config_dict(getattr(cfg, k)) for k in (("drive",) if cfg.drive.bag else ())
                     + ("sources", "pseudo_labels", "ssm", "masks", "tem", "calibration")},
        "report": {k: report.get(k) for k in ("drive", "masks", "pseudo_labels") if k in report},
        "machine": training_machine(cfg),
    }
    meta = BundleMeta(input_size=input_size(cfg), c=float(cal["c"]), threshold=cfg.bundle.threshold,
                      class_likelihood=np.asarray(cal["class_likelihood"]), trav_likelihood=np.asarray(cal["trav_likelihood"]),
                      provenance=_json(provenance), training_warnings=[str(w) for w in check_report(report)],
                      trav_level=cal.get("trav_level"))
    path = bundle_path(cfg)
    save_bundle(path, net, meta)
    size = path.stat().st_size
    summary = {"path": str(path), "bytes": size, "c": float(cal["c"]), "validated": validate_bundle(path, traversal_dir(cfg))}
    update_report(cfg, "bundle", summary)
    write_training_report(cfg, report_path(cfg))
    print(f"bundle: {path} ({size / 1e6:.1f} MB), c = {cal['c']:.4f}, {len(meta.training_warnings)} training warning(s)")
    return summary


def validate_bundle(path: Path, recording: Path) -> Dict:
    """Load the written bundle as the perception node does (format, weights' checksum, metadata)
    and predict the recording's middle frame; raises if an output is not finite or out of range.
    Returns the frame and the shares of its pixels called plant and traversable (refined, at the
    bundle's threshold), a first look at what the robot will see."""
    from ..base.classes import PLANT
    from ..data.recording import Recording
    from ..model.bundle import BundleError, load_bundle

    bundle = load_bundle(path, tune_memory=False, warmup=0, limit_blas=False)
    rec = Recording(recording)
    frame = len(rec) // 2
    pred = bundle.predict(rec.rgb(frame))
    trav = pred.traversability
    if not (np.isfinite(pred.class_probs).all() and np.isfinite(trav).all() and trav.min() >= 0.0 and trav.max() <= 1.0):
        raise BundleError(f"{path}: the bundle's outputs on frame {frame} of {recording} are not finite probabilities")
    plant = pred.labels == PLANT
    return {"frame": frame, "plant_share": float(plant.mean()),
            "traversable_share": float((plant & (trav > bundle.meta.threshold)).mean())}


def write_training_report(cfg: Config, path: Path) -> None:
    """A compact JSON + Markdown summary of the run beside the bundle, with the warnings of
    :func:`~trav_nav.training.health.check_report` (JSON ``warnings``, Markdown "Warnings")."""
    report = json.loads((work_dir(cfg) / "report.json").read_text())
    warnings = check_report(report)
    compact: Dict[str, Any] = {}
    for step, s in report.items():
        if isinstance(s, dict):
            compact[step] = {k: v for k, v in s.items() if k not in ("history",)} if step != "train_sources" else {
                d: {k: v for k, v in ds.items() if k != "history"} for d, ds in s.items()}
            if "history" in s:
                compact[step]["history"] = s["history"]
    compact["warnings"] = warning_dicts(warnings)
    write_json_atomic(path, compact)
    write_text_atomic(path.with_suffix(".md"), training_report_markdown(report, f"{cfg.work_dir}/config.*.yaml",
                                                                        cfg.tem.negative_weight))


def _pct(v: Optional[float], digits: int = 1) -> str:
    """A share as percent; NaN (nothing to count) is written to JSON as null: "n/a"."""
    return "n/a" if v is None else f"{100 * v:.{digits}f} %"


def _loss(v: Any) -> str:
    return f"{v:.4f}" if isinstance(v, (int, float)) and not isinstance(v, bool) else "n/a"


def training_report_markdown(report: Dict[str, Any], config: str, negative_weight: float) -> str:
    """The Markdown training report of ``report`` (the content of ``report.json``): its warnings,
    what the run measured without ground truth (all a robot's own drive has), then, where the data
    came from the simulator, the comparison with its ground truth (evaluation only)."""
    from .health import trav_separation

    warnings = check_report(report)
    drive = report.get("drive") or {}
    bundle_name = Path((report.get("bundle") or {}).get("path") or DEFAULT_BUNDLE_NAME).name
    title = (f"trav_nav model from the drive {Path(drive['bag']).name}" if drive.get("bag")
             else "trav_nav default model" if bundle_name == Path(DEFAULT_BUNDLE_NAME).name else f"trav_nav model {bundle_name}")
    lines = [f"# {title}: training report", "", f"Config: `{config}`.", "", "## Warnings", ""]
    lines += [f"- **{w.step}** ({w.code}): {w.message}" for w in warnings] or ["No warnings."]
    lines += ["", "## Measured without ground truth", ""]
    if drive:
        lines.append(f"- Drive: {drive.get('frames')} RGB-D frames of `{drive.get('bag')}`, {drive.get('duration_s', 0):.1f} s, "
                     f"{drive.get('path_length_m', 0):.2f} m of {drive.get('map_frame', '?')} <- {drive.get('base_frame', '?')}; "
                     f"dropped {drive.get('skipped_no_tf', 0)} pairs without tf, {drive.get('skipped_size_mismatch', 0)} of "
                     "another size.")
    sources = report.get("source_data") or {}
    if sources:
        lines.append("- Source data: " + ", ".join(f"{d}: {v}" for d, v in sources.items()) + ".")
    for d, s in report.get("train_sources", {}).items():
        lines.append(f"- Source model {d}: best held-out loss {_loss(s.get('best_loss'))}, {s.get('seconds', 0):.0f} s.")
    p = report.get("pseudo_labels", {})
    if p:
        line = f"- Pseudo-labels ({p.get('mode')} vote, {p.get('images')} images): {_pct(p.get('labelled_fraction', 0))} of pixels labelled"
        if isinstance(p.get("target_images"), list):  # pseudo_labels.with_drives
            line += " (" + " + ".join(str(n) for n in p["target_images"]) + " images of the target views and the drives)"
        if "source_agreement_all" in p:
            line += f"; all source models agree on {_pct(p['source_agreement_all'])}"
        agreement, domains = p.get("model_agreement_with_labels"), p.get("source_domains")
        if isinstance(agreement, list) and isinstance(domains, list) and len(agreement) == len(domains):
            line += "; each model votes the label on " + ", ".join(f"{_pct(a)} ({d})" for d, a in zip(domains, agreement))
        lines.append(line + ".")
    ssm = report.get("train_ssm", {})
    if ssm:
        lines.append(f"- SSM: best held-out loss {_loss(ssm.get('best_loss'))} at epoch {ssm.get('best_epoch')}, "
                     f"{ssm.get('seconds', 0):.0f} s.")
    m = report.get("masks", {})
    if m:
        line = f"- Masks: {m.get('frames')} frames, {_pct(m.get('positive_pixel_fraction'), 2)} of their pixels"
        if "traversed_voxels" in m:
            line += f"; {m['traversed_voxels']} of the traversal map's {m.get('map_voxels')} voxels swept by the body"
        if "standing_voxels" in m:
            line += (f"; negative (standing) masks: {m['standing_voxels']} voxels, "
                     f"{_pct(m.get('negative_pixel_fraction'), 2)} of the pixels")
        lines.append(line + ".")
        drives = m.get("drives") or []
        if len(drives) > 1:
            lines.append(f"- The masks' {len(drives)} drives (the TEM and P(z_tau | tau) learn from all of them): "
                         + "; ".join(f"`{d.get('recording')}` {d.get('frames')} frames, {_pct(d.get('positive_pixel_fraction'), 2)} "
                                     "of their pixels" for d in drives) + ".")
    t = report.get("train_tem", {})
    if t:
        if t.get("loss") == "nnpu":
            lines.append(f"- TEM (nnPU, prior {t.get('prior'):.3f}): best held-out risk {_loss(t.get('best_loss'))} at epoch "
                         f"{t.get('best_epoch')}, {t.get('seconds', 0):.0f} s; c = 1 (the output is p(traversable)); mean output "
                         f"over held-out mask pixels {t.get('c_estimate', float('nan')):.4f}.")
        elif t.get("loss") == "pn":
            lines.append(f"- TEM (pn: mask pixels against the known negatives, the unlabelled pixels left out): best held-out "
                         f"loss {_loss(t.get('best_loss'))} at epoch {t.get('best_epoch')}, {t.get('seconds', 0):.0f} s; both "
                         f"classes weigh the same in total; c = 1; mean output over held-out mask pixels "
                         f"{t.get('c_estimate', float('nan')):.4f}.")
        else:
            lines.append(f"- TEM: best held-out loss {_loss(t.get('best_loss'))} at epoch {t.get('best_epoch')}, "
                         f"{t.get('seconds', 0):.0f} s; c = {t.get('c'):.4f} (mean sigmoid over held-out mask pixels)"
                         + (f"; the prior it implies (mask pixels {_pct(t['labelled_share'], 2)} of the counted ones / c): "
                            f"{t['implied_prior']:.3f}." if "implied_prior" in t else "."))
        if t.get("hidden"):
            lines.append(f"- TEM head: a 1x1 conv to {t['hidden']} channels and a ReLU before the paper's conv (tem.hidden).")
        if t.get("mask_plant_share") is not None:
            lines.append(f"- Mask pixels that the SSM calls plant: {_pct(t['mask_plant_share'])}.")
        if "unlabeled" in t:
            lines.append(f"- TEM unlabelled set: {t['unlabeled']} ({_pct(t.get('ignored_pixel_fraction', 0.0))} of the pixels "
                         + ("left out of the loss: with pn the unlabelled ones as well as those outside the set)."
                            if t.get("loss") == "pn" else "left out of the loss, c and P(z_tau | tau))."))
        if t.get("negatives") == "none":
            lines.append("- TEM known negatives: none (the paper's PU loss).")
        elif "negatives" in t:
            lines.append(f"- TEM known negatives: {t['negatives']} ({_pct(t.get('negative_pixel_fraction', 0.0), 2)} of the "
                         f"pixels, weight {t.get('negative_weight', negative_weight):g}).")
    cal = report.get("calibration", {})
    if cal:
        line = f"- Calibration: the SSM agrees with the pseudo-labels of {cal.get('heldout_images')} held-out images on " \
               f"{_pct(cal.get('pseudo_label_agreement_heldout', 0))} of their labelled pixels"
        trav = cal.get("trav_likelihood")
        if trav is not None:
            line += f"; P(z_tau | tau) rows {trav_separation(np.asarray(trav)):.3f} apart (total variation)"
            if "calibration_frames" in cal:
                line += (f", made from {cal.get('trav_table_frames')} of the {cal.get('mask_frames')} traversal frames "
                         f"(calibration.frames: {cal['calibration_frames']})")
        table = cal.get("class_likelihood")
        if table is not None:
            t_ = np.asarray(table, dtype=np.float64)
            diag = np.diag(t_) / np.maximum(t_.sum(axis=1), 1e-300)
            line += "; P(z_o = l | l) " + ", ".join(f"{diag[k]:.3f}" for k in range(diag.size))
        if cal.get("trav_level") is not None:
            lo, hi = cal.get("trav_level_spread") or (float("nan"), float("nan"))
            line += (f"; plant level {cal['trav_level']:.2f} logit over {cal.get('trav_level_frames')} frames (10-90 %: "
                     f"{lo:.2f} to {hi:.2f}; the map's date alignment brings frames near it)")
        lines.append(line + ".")
    b = report.get("bundle", {})
    if b:
        line = f"- Bundle: `{b['path']}`, {b['bytes'] / 1e6:.1f} MB"
        v = b.get("validated")
        if v:
            line += (f"; loaded and checked: on frame {v['frame']} of the traversal {_pct(v['plant_share'])} of the pixels are "
                     f"plant, {_pct(v['traversable_share'])} traversable plant")
        lines.append(line + ".")
    evaluation = []
    if "eval_coverage" in m:
        first = " (the first drive)" if len(m.get("drives") or []) > 1 else ""
        line = (f"- Masks{first}: coverage of traversable plant pixels {_pct(m['eval_coverage'])} (paper: 40-50 %), "
                f"precision {_pct(m.get('eval_precision'))}")
        if m.get("eval_corridor_coverage") is not None:
            line += (f"; within the corridor the body swept, which holds {_pct(m.get('eval_corridor_share'))} of those pixels, "
                     f"{_pct(m['eval_corridor_coverage'])} (of the mask pixels {_pct(m.get('eval_corridor_mask_share'))} lie in it)")
        evaluation.append(line + ".")
    for d in (m.get("drives") or [])[1:]:
        if "eval_coverage" in d:
            evaluation.append(f"- Masks of `{d.get('recording')}`: coverage {_pct(d['eval_coverage'])}, precision "
                              f"{_pct(d.get('eval_precision'))}, in the swept corridor {_pct(d.get('eval_corridor_coverage'))}.")
    if "eval_negative_coverage" in m:
        evaluation.append(f"- Negative (standing) masks: {_pct(m.get('eval_negative_coverage'))} of the non-traversable plant "
                          f"pixels, precision {_pct(m.get('eval_negative_precision'))}, "
                          f"{_pct(m.get('eval_negative_traversable_hit'), 2)} of the traversable plant pixels.")
    if "eval_pseudo_label_accuracy_vs_gt" in p:
        evaluation.append(f"- Pseudo-labels agree with the simulator's ground truth on {_pct(p['eval_pseudo_label_accuracy_vs_gt'])} "
                          "of their pixels.")
    if "eval_ssm_accuracy_vs_gt_heldout" in cal:
        evaluation.append(f"- SSM pixel accuracy on the held-out target images: {_pct(cal['eval_ssm_accuracy_vs_gt_heldout'])}.")
    if evaluation:
        lines += ["", "## Against the simulator's ground truth (evaluation only)", ""] + evaluation
    return "\n".join(lines) + "\n"


#: The steps that take ``resume`` (they train from checkpoints).
RESUMABLE = ("train-sources", "train-ssm", "train-tem")

#: The training steps, in order: recordings and images -> bundle. The simulator's data step
#: (:func:`trav_nav.datagen.simdata.step_simulate`) runs before them when ``build-model`` simulates.
STEPS: Dict[str, Callable] = {
    "train-sources": step_train_sources,
    "pseudo-label": step_pseudo_label,
    "train-ssm": step_train_ssm,
    "make-masks": step_make_masks,
    "train-tem": step_train_tem,
    "calibrate": step_calibrate,
    "bundle": step_bundle,
}


def build_model(cfg: Config, resume: bool = False, before: Optional[Dict[str, Callable[[Config], Dict]]] = None) -> Dict:
    """Run the steps ``before`` (e.g. the simulator's data), then every training step; returns {step: seconds}."""
    times: Dict[str, float] = {}
    for name, fn in {**(before or {}), **STEPS}.items():
        t0 = time.time()
        if name in RESUMABLE:
            fn(cfg, resume=resume)
        else:
            fn(cfg)
        times[name] = time.time() - t0
        log.info("step %s: %.0f s", name, times[name])
        print(f"== {name}: {times[name]:.0f} s", flush=True)
    if not init_distributed(cfg.device).is_main:  # rank 0 writes the report and prints
        return times
    warnings = update_report(cfg, "timing_seconds", dict(times, total=sum(times.values())))
    write_training_report(cfg, report_path(cfg))
    if warnings:
        print(f"build-model: {len(warnings)} warning(s) about weak steps (also in {report_path(cfg)}, its .md and "
              "the bundle):", flush=True)
        print_warnings(warnings)
    else:
        print("build-model: no warnings about weak steps", flush=True)
    return times
