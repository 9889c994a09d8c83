"""Warnings about weak training steps, from the step summaries in ``<work_dir>/report.json``.

:func:`check_report` reads only what the pipeline measures without ground truth (no ``eval_*``
key): for a drive's bag its frames, path length and dropped frames, and whether the source models
learnt from the simulator's stand-ins; the source models' votes, the class shares of the
pseudo-labels, the share of mask pixels and how much of it the SSM calls plant, c, whether the
SSM and the TEM stopped improving, and how well the likelihood tables separate.
Each threshold is a constant below, set with a margin around the report of the bce bundle, the
default until 2026-12-24 (``models/trav_nav_bce.report.json``, its value beside each constant as
"default"), which passes every check, as does today's default bundle's
(``models/trav_nav_default.report.json``: the pn TEM, c = 1). The SSM or the TEM counts as not
converged when its best held-out epoch is its last one. The source models are not judged on
that: two of the bce bundle's three have their best at their last epoch (15 of 15). A step or
key that a report lacks (older reports, steps not run yet) skips the checks that need it.
"""

import math
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence

import numpy as np

from ..base.classes import LABEL_CLASSES, NUM_SSM_CLASSES, SSM_CLASSES

#: Least RGB-D frames of a drive's bag (``build-model --bag``); the default's simulated drive has 295.
MIN_DRIVE_FRAMES = 50
#: Least path length of a drive's base [m]; the masks and the TEM learn from what the body drove
#: through. The default's drive as a bag (README, build-model --bag): 51.0 m.
MIN_DRIVE_LENGTH = 3.0
#: Largest share of a bag's RGB-D pairs (those that ``drive.every`` keeps) dropped for a missing
#: transform or a size mismatch; the default's drive as a bag: 0.
MAX_DRIVE_SKIPPED_SHARE = 0.2
#: Least share of the mask pixels that the SSM calls plant; default 0.965 (0.0400 of the pixels
#: are plant mask pixels, 0.0415 mask pixels).
MIN_MASK_PLANT_SHARE = 0.5
#: Least share of the target pixels that get a pseudo-label (enough votes); default 0.885.
MIN_LABELLED_FRACTION = 0.5
#: Least share of the target pixels where all source models vote the same class; default
#: 0.131 (derived from its per-model agreement: three models, majority vote). Three independent
#: uniform guesses over 4 classes agree on 1/16 = 0.0625 of the pixels.
MIN_ALL_AGREE_FRACTION = 0.05
#: Least share of the labelled pixels where one source model voted the label; default 0.312
#: (camvid; cityscapes 0.885, freiburg_forest 0.951).
MIN_MODEL_AGREEMENT = 0.2
#: Largest share of the labelled pixels one SSM class may take; default 0.481 (plant).
MAX_CLASS_FRACTION = 0.8
#: Least share of the labelled pixels each SSM class must take; default 0.038 (artificial).
MIN_CLASS_FRACTION = 0.01
#: Least share of the traversal frames' pixels inside the traversability masks; default 0.041.
MIN_MASK_POSITIVE_FRACTION = 0.01
#: Least c (mean TEM sigmoid over held-out mask pixels); default 0.217.
MIN_C = 0.05
#: Least share of the traversal frames' pixels that are known negatives (``tem.negatives: standing``);
#: 0.052 on the default drive (SSM plant pixels only, ``tem.unlabeled: plant``).
MIN_NEGATIVE_FRACTION = 0.001
#: Largest best held-out loss of a pn TEM (``tem.loss: pn``: mask pixels against the known
#: negatives, the classes weighing the same, so 0.693 is a constant output); the default bundle's
#: 0.1905. ``make model`` on a 2-core AMD EPYC (AVX2) trained an SSM on which the paper's one-conv
#: TEM reached 0.3515 (that bundle: refined IoU 42.95 against the default's 64.63), the same SSM's
#: TEM with ``tem.hidden: 16`` 0.2162 (README, "The TEM's hidden layer": its map holds the robot
#: more often; a low loss is needed, not enough).
MAX_PN_HELDOUT_LOSS = 0.3
#: Least total-variation distance between the rows of P(z_tau | tau); default 0.348.
MIN_TRAV_SEPARATION = 0.15
#: Least margin of each diagonal entry of P(z_o | l) above chance (1 / classes), i.e. 0.533 for
#: 3 classes; default: lowest diagonal 0.839 (artificial), 0.506 above chance.
MIN_CLASS_DIAGONAL_ABOVE_CHANCE = 0.2


@dataclass(frozen=True)
class TrainingWarning:
    """One weak-step finding.

    Attributes:
        step: the ``report.json`` key of the step (``pseudo_labels``, ``masks``, ...).
        code: short stable identifier of the check (``class_dominant``, ``not_converged``, ...).
        message: one sentence: the measured value, the threshold and what to do.
    """

    step: str
    code: str
    message: str

    def __str__(self) -> str:
        return f"{self.step}: {self.message}"


def _section(report: Mapping[str, Any], step: str) -> Mapping[str, Any]:
    s = report.get(step)
    return s if isinstance(s, Mapping) else {}


def _number(section: Mapping[str, Any], key: str) -> Optional[float]:
    """``section[key]`` as a finite float, or None if absent or not a number."""
    v = section.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _array(section: Mapping[str, Any], key: str, ndim: int) -> Optional[np.ndarray]:
    """``section[key]`` as a finite float array of ``ndim`` dimensions, or None."""
    v = section.get(key)
    if v is None:
        return None
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if a.ndim != ndim or a.size == 0 or not np.all(np.isfinite(a)):
        return None
    return a


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %" if v >= 0.01 or v == 0 else f"{100 * v:.2f} %"


def _check_drive(report: Mapping[str, Any]) -> List[TrainingWarning]:
    d = _section(report, "drive")
    out: List[TrainingWarning] = []
    frames, length = _number(d, "frames"), _number(d, "path_length_m")
    if frames is not None and frames < MIN_DRIVE_FRAMES:
        out.append(TrainingWarning("drive", "few_frames", f"the bag gave only {int(frames)} RGB-D frames (threshold "
                                   f"{MIN_DRIVE_FRAMES}): too few target images for the SSM and traversal frames for the TEM; "
                                   "record a longer drive, or lower drive.every."))
    if length is not None and length < MIN_DRIVE_LENGTH:
        out.append(TrainingWarning("drive", "short_drive", f"the base drove only {length:.2f} m (threshold {MIN_DRIVE_LENGTH} m): "
                                   "the masks come from what the body drove through; drive through the plants of the rows, "
                                   f"or check drive.map_frame ({d.get('map_frame', 'odom')}) <- drive.base_frame."))
    skipped = sum(_number(d, k) or 0.0 for k in ("skipped_no_tf", "skipped_size_mismatch"))
    tried = skipped + (frames or 0.0)  # the pairs kept by drive.every
    if tried and skipped / tried > MAX_DRIVE_SKIPPED_SHARE:
        out.append(TrainingWarning("drive", "frames_skipped", f"{_pct(skipped / tried)} of the bag's RGB-D pairs were dropped "
                                   f"(no transform at their stamp: {int(_number(d, 'skipped_no_tf') or 0)}, another size than "
                                   f"camera_info: {int(_number(d, 'skipped_size_mismatch') or 0)}; threshold "
                                   f"{_pct(MAX_DRIVE_SKIPPED_SHARE)}): check that the bag records /tf and /tf_static "
                                   "for the whole drive and that the depth is registered to the RGB camera."))
    return out


def _check_source_data(report: Mapping[str, Any]) -> List[TrainingWarning]:
    if not _section(report, "drive"):
        return []  # the simulator's own greenhouses are what the stand-ins are made for
    stand_ins = [d for d, v in _section(report, "source_data").items() if v == "stand-in"]
    if not stand_ins:
        return []
    return [TrainingWarning("source_data", "stand_in_sources", f"the source models of {', '.join(stand_ins)} learnt from the "
                            "simulator's stand-ins, not from the real datasets: on a real greenhouse the pseudo-labels will be "
                            "poor; set sources.roots.<domain> to the CamVid, Cityscapes and Freiburg Forest folders.")]


def _check_pseudo_labels(report: Mapping[str, Any]) -> List[TrainingWarning]:
    p = _section(report, "pseudo_labels")
    out: List[TrainingWarning] = []

    def warn(code: str, message: str) -> None:
        out.append(TrainingWarning("pseudo_labels", code, message))

    labelled = _number(p, "labelled_fraction")
    if labelled is not None and labelled < MIN_LABELLED_FRACTION:
        mode = p.get("mode")
        fix = "use pseudo_labels.mode=majority or" if mode == "unanimous" else "use"
        warn("few_labelled", f"only {_pct(labelled)} of the target pixels got a pseudo-label ({mode or 'unknown'} vote; "
             f"threshold {_pct(MIN_LABELLED_FRACTION)}): the source models rarely agree on these images; {fix} source "
             "datasets closer to the target scenes.")
    all_agree = _number(p, "source_agreement_all")
    if all_agree is not None and all_agree < MIN_ALL_AGREE_FRACTION:
        warn("sources_disagree", f"all source models vote the same class on only {_pct(all_agree)} of the target pixels "
             f"(threshold {_pct(MIN_ALL_AGREE_FRACTION)}): they read these images differently and the pseudo-labels are "
             "unreliable; compare model_class_fractions in report.json and check each dataset's class mapping "
             "(sources.label_formats).")
    agreement = _array(p, "model_agreement_with_labels", 1)
    if agreement is not None:
        domains = p.get("source_domains")
        for m in np.flatnonzero(agreement < MIN_MODEL_AGREEMENT):
            name = domains[m] if isinstance(domains, list) and m < len(domains) else f"#{m}"
            warn("source_model_disagrees", f"source model {name} votes the pseudo-label on only {_pct(agreement[m])} of the "
                 f"labelled pixels (threshold {_pct(MIN_MODEL_AGREEMENT)}): it disagrees with the others on these images; "
                 "check its dataset's label format or leave it out of sources.domains.")
    fractions = _array(p, "class_fractions_of_labelled", 1)
    if fractions is not None and fractions.size >= NUM_SSM_CLASSES and (labelled is None or labelled > 0):
        ssm = fractions[:NUM_SSM_CLASSES]
        top = int(np.argmax(ssm))
        if ssm[top] > MAX_CLASS_FRACTION:
            warn("class_dominant", f"{LABEL_CLASSES[top]} takes {_pct(ssm[top])} of the labelled pixels (threshold "
                 f"{_pct(MAX_CLASS_FRACTION)}): the source models probably give that class to other surfaces too, such as "
                 "the floor; look at a few pseudo-labels before training the SSM.")
        for k in np.flatnonzero(ssm < MIN_CLASS_FRACTION):
            warn("class_absent", f"{LABEL_CLASSES[k]} takes only {_pct(ssm[k])} of the labelled pixels (threshold "
                 f"{_pct(MIN_CLASS_FRACTION)}): the SSM will hardly learn it; check that the target images show it and "
                 "that the source models recognise it there.")
    return out


def _check_masks(report: Mapping[str, Any]) -> List[TrainingWarning]:
    positive = _number(_section(report, "masks"), "positive_pixel_fraction")
    if positive is None or positive >= MIN_MASK_POSITIVE_FRACTION:
        return []
    return [TrainingWarning("masks", "few_mask_pixels", f"only {_pct(positive)} of the traversal frames' pixels are in the "
                            f"traversability masks (threshold {_pct(MIN_MASK_POSITIVE_FRACTION)}): the TEM has few positives; "
                            "record a traversal that drives through more plants, or check the trajectory and the body box "
                            "(masks.body_*).")]


def _last_epoch(s: Mapping[str, Any]) -> Optional[int]:
    last = _number(s, "last_epoch")
    if last is not None:
        return int(last)
    history = s.get("history")
    if isinstance(history, Mapping) and isinstance(history.get("val_loss"), list):
        return len(history["val_loss"])
    epochs = _number(s, "epochs_run")
    return None if epochs is None else int(epochs)


def _check_converged(report: Mapping[str, Any], step: str, name: str, epochs_key: str, command: str) -> List[TrainingWarning]:
    s = _section(report, step)
    best, last = _number(s, "best_epoch"), _last_epoch(s)
    if best is None or last is None or best < 1 or _number(s, "val_images") == 0:
        return []  # no epoch run, or no held-out loss to pick the best epoch by
    if int(best) < last:
        return []
    return [TrainingWarning(step, "not_converged", f"the {name}'s best held-out loss came at its last epoch (epoch {int(best)} "
                            f"of {last}; a converged run has its best before the last): the loss was still falling; continue "
                            f"with `trav_nav {command} --resume --set {epochs_key}=<more epochs>`.")]


def _check_ssm(report: Mapping[str, Any]) -> List[TrainingWarning]:
    return _check_converged(report, "train_ssm", "SSM", "ssm.fit.epochs", "train-ssm")


def _check_tem(report: Mapping[str, Any]) -> List[TrainingWarning]:
    out = _check_converged(report, "train_tem", "TEM", "tem.epochs", "train-tem")
    c = _number(_section(report, "train_tem"), "c")
    if c is not None and c < MIN_C:
        out.append(TrainingWarning("train_tem", "small_c", f"c = {c:.4f} (threshold {MIN_C}): the TEM scores the held-out mask "
                                   "pixels low, so clamp(sigmoid / c, 0, 1) magnifies its noise; get more mask pixels "
                                   "(see the masks' warnings) and check that the TEM converged."))
    tem = _section(report, "train_tem")
    on_plant = _number(tem, "mask_plant_share")
    if on_plant is not None and on_plant < MIN_MASK_PLANT_SHARE:
        out.append(TrainingWarning("train_tem", "masks_off_plant", f"the SSM calls only {_pct(on_plant)} of the mask pixels plant "
                                   f"(threshold {_pct(MIN_MASK_PLANT_SHARE)}): the masks, which hold what the body pushed "
                                   "through, land on something else (floor, walls): check the trajectory's time against the "
                                   "images (masks.trajectory), the camera's transform to base_link and the masks.body_* box, "
                                   "or the SSM (its warnings)."))
    loss = _number(tem, "best_loss")
    if tem.get("loss") == "pn" and loss is not None and loss > MAX_PN_HELDOUT_LOSS:
        seed = ("the SSM's features, which the TEM reads out, move that far from one seed to the next: train the SSM and the "
                "steps after it again with another seed (`trav_nav train-ssm --set seed=1`, then make-masks, train-tem, calibrate "
                "and bundle with the same --set; README, \"Run-to-run spread\")")
        if tem.get("hidden"):
            hint = seed + "; check the masks' and the known negatives' warnings"
        else:
            hint = (seed + ", or `trav_nav train-tem --set tem.hidden=16` and the steps after it (a hidden layer before the "
                    "paper's one conv; that map held the robot more often, README, \"The TEM's hidden layer\"): judge the "
                    "bundle by its forward motion before deploying it")
        out.append(TrainingWarning("train_tem", "weak_separation", f"the TEM's best held-out loss is {loss:.4f} (threshold "
                                   f"{MAX_PN_HELDOUT_LOSS}; a constant output scores 0.693): it parts the mask pixels from the "
                                   f"known negatives (mostly stems) poorly on frames it did not train on; {hint}."))
    negatives = _number(tem, "negative_pixel_fraction")
    if tem.get("negatives") == "standing" and negatives is not None and negatives < MIN_NEGATIVE_FRACTION:
        out.append(TrainingWarning("train_tem", "few_negatives", f"only {_pct(negatives)} of the traversal frames' pixels are "
                                   f"known negatives (threshold {_pct(MIN_NEGATIVE_FRACTION)}): the traversal's map holds few "
                                   "plant parts standing on the floor (their feet hidden by leaves, or no floor at the map "
                                   "frame's z = 0?), so the TEM learns stems from the PU loss alone; check the map frame's "
                                   "height, or record closer to the rows."))
    return out


def trav_separation(trav_likelihood: np.ndarray) -> float:
    """Total-variation distance 0.5 * sum |P(bin | tau=0) - P(bin | tau=1)| of a (2, bins) table (rows renormalised)."""
    t = np.asarray(trav_likelihood, dtype=np.float64)
    t = t / np.maximum(t.sum(axis=1, keepdims=True), 1e-300)
    return float(0.5 * np.abs(t[0] - t[1]).sum())


def _check_calibration(report: Mapping[str, Any]) -> List[TrainingWarning]:
    cal = _section(report, "calibration")
    out: List[TrainingWarning] = []
    trav = _array(cal, "trav_likelihood", 2)
    if trav is not None and trav.shape[0] == 2:
        tv = trav_separation(trav)
        if tv < MIN_TRAV_SEPARATION:
            out.append(TrainingWarning("calibration", "trav_not_separated", f"P(z_tau | tau) barely tells traversable from "
                                       f"non-traversable pixels: total-variation distance {tv:.3f} between its rows "
                                       f"(threshold {MIN_TRAV_SEPARATION}); the map will learn little from the TEM; fix the "
                                       "masks and the TEM (see their warnings) before deploying."))
    used, frames = cal.get("trav_table_frames"), cal.get("mask_frames")
    if cal.get("calibration_frames") == "heldout" and used is not None and used == frames:  # the fallback: held-out frames can't be all
        out.append(TrainingWarning("calibration", "trav_table_in_sample", f"calibration.frames is heldout, but P(z_tau | tau) "
                                   f"was made from every frame ({used} of {frames}: the held-out frames hold no mask pixel), "
                                   "most of which the TEM trained on; record a longer drive or raise tem.heldout_fraction."))
    table = _array(cal, "class_likelihood", 2)
    if table is not None and table.shape[0] == table.shape[1]:
        n = table.shape[0]
        diag = np.diag(table) / np.maximum(table.sum(axis=1), 1e-300)
        threshold = 1.0 / n + MIN_CLASS_DIAGONAL_ABOVE_CHANCE
        names: Sequence[str] = SSM_CLASSES if n == NUM_SSM_CLASSES else [f"class {k}" for k in range(n)]
        for k in np.flatnonzero(diag < threshold):
            out.append(TrainingWarning("calibration", "class_near_chance", f"P(z_o = l | l) of {names[k]} is {diag[k]:.3f}, near "
                                       f"chance {1.0 / n:.3f} (threshold {threshold:.3f}): on held-out images the SSM rarely "
                                       "predicts that class where the pseudo-labels have it; check the pseudo-labels and the "
                                       "SSM's training."))
    return out


_CHECKS: Sequence[Callable[[Mapping[str, Any]], List[TrainingWarning]]] = (
    _check_drive, _check_source_data, _check_pseudo_labels, _check_ssm, _check_masks, _check_tem, _check_calibration)


def check_report(report: Mapping[str, Any]) -> List[TrainingWarning]:
    """Warnings about the weak steps in ``report`` (the content of ``report.json``), in pipeline order.

    Steps or keys that ``report`` lacks are skipped; never raises on missing or malformed entries.
    """
    out: List[TrainingWarning] = []
    for check in _CHECKS:
        out.extend(check(report))
    return out


def warning_dicts(warnings: Sequence[TrainingWarning]) -> List[Dict[str, str]]:
    """JSON form of ``warnings``: ``[{"step", "code", "message"}, ...]``."""
    return [{"step": w.step, "code": w.code, "message": w.message} for w in warnings]


__all__ = [
    "MAX_CLASS_FRACTION",
    "MAX_DRIVE_SKIPPED_SHARE",
    "MIN_ALL_AGREE_FRACTION",
    "MIN_C",
    "MIN_CLASS_DIAGONAL_ABOVE_CHANCE",
    "MIN_CLASS_FRACTION",
    "MIN_DRIVE_FRAMES",
    "MIN_DRIVE_LENGTH",
    "MIN_LABELLED_FRACTION",
    "MIN_MASK_PLANT_SHARE",
    "MIN_MASK_POSITIVE_FRACTION",
    "MIN_MODEL_AGREEMENT",
    "MIN_TRAV_SEPARATION",
    "TrainingWarning",
    "check_report",
    "trav_separation",
    "warning_dicts",
]
