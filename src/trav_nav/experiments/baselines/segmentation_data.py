"""Training data and schedule of the segmentation baseline, taken from the training pipeline's work folder.

Data (as in the paper, the TEM training set): the frames of the traversal that have
traversability masks (``<work_dir>/masks``), and those of every further drive the TEM learns from
(:func:`~trav_nav.training.pipeline.traversal_dirs`, masks in ``masks_1/``, ...), their RGB from
the recordings, and their pseudo-labels by the pipeline's source models (the same vote as for the
SSM's target images; written to ``<work_dir>/baseline_segmentation/pseudo_labels_B`` once, then
reused; a further drive's frames are named ``d<k>_<frame>`` there).

Schedule: the paper trains the baseline with a constant learning rate of 1e-4 for 50 epochs and
the SSM with a constant 5e-5 for 200 epochs. The pipeline scales the SSM's schedule to this
machine (``ssm.fit``); the baseline keeps the paper's ratios to it: twice the SSM's learning
rate and a quarter of its epochs (at least 2), no early stop. Crops, batch size and weight decay
are the SSM's. The SSM's schedule is read from the TEM bundle's provenance (the one that trained
the SSM inside it), falling back to the pipeline configuration.
"""

import json
import logging
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import numpy as np

from ...base.io_utils import PathLike, write_json_atomic

if TYPE_CHECKING:
    from ...training.common import FitConfig
    from ...training.config import TrainingConfig

log = logging.getLogger(__name__)

#: paper: baseline LR / SSM LR = 1e-4 / 5e-5, baseline epochs / SSM epochs = 50 / 200
LR_RATIO = 2.0
EPOCH_RATIO = 0.25
MIN_EPOCHS = 2


def baseline_fit_config(cfg: "TrainingConfig") -> "FitConfig":
    """The baseline's :class:`~trav_nav.training.common.FitConfig` from the pipeline config's ``ssm.fit``."""
    fit = cfg.ssm.fit
    return replace(fit, lr=fit.lr * LR_RATIO, epochs=max(MIN_EPOCHS, int(round(fit.epochs * EPOCH_RATIO))), patience=0,
                   seed=cfg.seed + 3000)


def load_training_data(cfg: "TrainingConfig", device: str = "cpu"):
    """(frames, images (N, H, W, 3) uint8, pseudo-labels (N, H, W) uint8, masks (N, H, W) uint8, stats), the
    drives in the TEM's order; ``frames``: (drive index, frame index) per row."""
    import torch

    from ...data.recording import Recording
    from ...training.images import resize_rgb
    from ...training.pipeline import drive_masks, folder_image_name, input_size, work_dir
    from ...training.pseudo_labels import generate_pseudo_labels, load_pseudo_labels
    from ...training.sources import MODEL_FILE, load_model_file
    from ...training.tem import load_masks

    work = work_dir(cfg)
    w, h = input_size(cfg)
    frames, masks, images, names = [], [], [], []
    drives = drive_masks(cfg, "run the training pipeline first (make model / trav_nav build-model), or pass --segmentation "
                              "with an existing baseline bundle")
    for k, (recording, mask_dir, drive) in enumerate(drives):
        rec = Recording(recording)
        frames += [(k, int(f)) for f in drive]
        masks.append(load_masks(mask_dir, drive, w, h))
        images += [resize_rgb(rec.rgb(int(f)), w, h) for f in drive]
        names += [folder_image_name(k, f"{int(f):06d}") for f in drive]
    masks, images = np.concatenate(masks), np.stack(images)
    label_dir = work / "baseline_segmentation" / "pseudo_labels_B"
    stats_path = label_dir / "stats.json"
    if stats_path.is_file() and all((label_dir / f"{n}.png").is_file() for n in names):
        stats = json.loads(stats_path.read_text())
    else:
        dev = torch.device(device)
        models = [load_model_file(work / "source_models" / d / MODEL_FILE, dev) for d in cfg.sources.domains]
        stats = generate_pseudo_labels(models, images, names, label_dir, dev, cfg.pseudo_labels.mode, cfg.pseudo_labels.batch_size)
        write_json_atomic(stats_path, stats)
    pseudo = load_pseudo_labels(label_dir, names, w, h)
    return frames, images, pseudo, masks, stats


def train_from_pipeline(tem_bundle: PathLike, out_path: PathLike, cfg: Optional["TrainingConfig"] = None, device: str = "cpu",
                        resume: bool = True) -> Path:
    """Train the segmentation baseline on the pipeline's traversal data (every drive of the TEM); writes the bundle ``out_path``.

    Args:
        tem_bundle: the trained TEM bundle; its SSM (trained on Greenhouse A) initializes the baseline.
        cfg: the training pipeline's configuration (:func:`trav_nav.training.config.load_config`);
            default: the shipped defaults.
        resume: continue from the checkpoints in ``<work_dir>/baseline_segmentation/checkpoints``.
    """
    from ...model.bundle import read_meta
    from ...training.common import FitConfig, set_threads
    from ...training.config import load_config, setting_names, update_config
    from ...training.pipeline import work_dir
    from .segmentation import train_segmentation_baseline

    cfg = cfg if cfg is not None else load_config()
    set_threads(cfg.threads)
    # the schedule follows the SSM that is in the bundle (its training config travels in the provenance;
    # keys that FitConfig no longer has are left out)
    ssm_fit = read_meta(tem_bundle).provenance.get("training", {}).get("ssm", {}).get("fit")
    if isinstance(ssm_fit, dict):
        known = set(setting_names(FitConfig))
        cfg = update_config(cfg, {"ssm": {"fit": {k: v for k, v in ssm_fit.items() if k in known}}})
    frames, images, pseudo, masks, stats = load_training_data(cfg, device)
    fit = baseline_fit_config(cfg)
    log.info("segmentation baseline: %d traversal frames, %d epochs at constant lr %.2g", len(frames), fit.epochs, fit.lr)
    drives = len({k for k, _ in frames})
    provenance = {"data": f"traversal frames with masks ({len(frames)}, {drives} drive{'s' if drives > 1 else ''}), pseudo-labels by "
                          "the source models",
                  "pseudo_labels": {k: stats.get(k) for k in ("labelled_fraction", "mode")},
                  "schedule": f"paper ratios to the SSM: lr x{LR_RATIO}, epochs x{EPOCH_RATIO} (min {MIN_EPOCHS})"}
    ckpt = work_dir(cfg) / "baseline_segmentation" / "checkpoints"
    return train_segmentation_baseline(tem_bundle, images, pseudo, masks, out_path, fit, ckpt, device, resume,
                                       provenance=provenance)
