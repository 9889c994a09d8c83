"""Evaluation of traversability estimation: the paper's "Performance of TEM" table and curves.

Test set: frames of Greenhouse A (the date the SSM saw unlabeled; TEM is trained on Greenhouse B)
with the simulator's ground-truth traversability and classes (the paper hand-labelled 33 images).
All images are evaluated at the network's input size (480x256); ground truth is resized with
nearest-neighbour interpolation. Metrics are of the traversable class, pooled over all pixels.

Rows of the table:

* **Raw**: TEM's calibrated traversability ``clamp(sigmoid / c, 0, 1) >= 0.75``.
* **Refined**: as Raw, and every pixel that SSM calls artificial or ground is non-traversable.
* **Refined (GT classes)**: the refinement with the simulator's true classes (every non-plant
  pixel non-traversable): the upper bound of what the refinement step can do.
* **PU without c**: the same TEM without the division by c, i.e. ``sigmoid >= 0.75``. Training
  does not depend on c (c is estimated after training, from held-out mask pixels), so this is
  exactly the model trained by PU learning without the Elkan-Noto correction; it shows what the
  calibration does at a fixed threshold.
* **Segmentation**: the 4-class segmentation baseline, traversable where argmax is
  "traversable plant" (:mod:`trav_nav.experiments.baselines.segmentation`).
* **Kim et al.**: superpixel colour/texture classifier, 10-fold cross-validation on the test
  images with ground-truth labels, best-IoU threshold per fold, metrics averaged over folds
  (:mod:`trav_nav.experiments.baselines.kim`).
"""

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..base.classes import ARTIFICIAL, GROUND, LABEL_CLASSES, NUM_SSM_CLASSES, PLANT
from ..base.constants import PAPER_THRESHOLD
from ..base.io_utils import PathLike, save_figure, write_json_atomic, write_text_atomic
from .metrics import DEFAULT_THRESHOLDS, BinaryCounts, SweepResult, ThresholdSweep

log = logging.getLogger(__name__)

#: The paper's Table "Performance of TEM" (percent), threshold 0.75.
PAPER_TABLE: Dict[str, Dict[str, float]] = {
    "Raw": dict(iou=44.69, accuracy=82.73, precision=50.39, recall=81.41),
    "Refined": dict(iou=45.03, accuracy=83.05, precision=51.00, recall=81.04),
    "Segmentation": dict(iou=2.97, accuracy=82.76, precision=45.45, recall=3.10),
    "Kim et al.": dict(iou=30.95, accuracy=80.42, precision=35.87, recall=72.12),
}
ROW_ORDER = ("Raw", "Refined", "Refined (GT classes)", "PU without c", "Segmentation", "Kim et al.")
METRIC_KEYS = ("iou", "accuracy", "precision", "recall")
EVAL_SIZE = (480, 256)  #: default (W, H) of evaluation; the run uses the bundle's input size

#: Classes that the refinement sets non-traversable (the paper: artificial objects and ground).
REFINE_CLASSES = (ARTIFICIAL, GROUND)


def refine(traversability: np.ndarray, labels: np.ndarray, classes: Sequence[int] = REFINE_CLASSES) -> np.ndarray:
    """Refined score: ``traversability`` with pixels of ``classes`` set to -inf (never traversable).

    Args:
        traversability: (H, W) float traversability in [0, 1].
        labels: (H, W) int predicted (or true) classes (trav_nav.base.classes).

    Returns:
        (H, W) float32; ``refine(...) >= t`` is the refined binary image at threshold ``t``.
    """
    if traversability.shape != labels.shape:
        raise ValueError(f"traversability {traversability.shape} and labels {labels.shape} differ in shape")
    return np.where(np.isin(labels, classes), -np.inf, traversability).astype(np.float32)


def refine_with_gt_classes(traversability: np.ndarray, gt_class: np.ndarray) -> np.ndarray:
    """Refinement with the true classes: every pixel that is not a plant is never traversable.

    All truly traversable pixels are plant pixels, so this removes false positives only.
    """
    if traversability.shape != gt_class.shape:
        raise ValueError(f"traversability {traversability.shape} and classes {gt_class.shape} differ in shape")
    return np.where(gt_class != PLANT, -np.inf, traversability).astype(np.float32)


# ----------------------------------------------------------------------------------------------
# Test images


@dataclass
class EvalImage:
    """One test frame at evaluation size.

    rgb (H, W, 3) uint8; gt_trav (H, W) bool; gt_class (H, W) uint8 (trav_nav.base.classes);
    index: frame index in the recording.
    """

    rgb: np.ndarray
    gt_trav: np.ndarray
    gt_class: np.ndarray
    index: int


def load_test_set(root: PathLike, size: Tuple[int, int] = EVAL_SIZE, max_frames: Optional[int] = None) -> List[EvalImage]:
    """Read a recording folder with ground truth and resize every frame to ``size`` (W, H)."""
    from ..data.recording import Recording, RecordingError
    from ..training.images import resize_labels, resize_rgb

    rec = Recording(root)
    if not rec.has_ground_truth:
        raise RecordingError(f"{root} has no ground truth (gt_class/, gt_trav/): record it with the simulator")
    n = len(rec) if max_frames is None else min(len(rec), max_frames)
    if n == 0:
        raise RecordingError(f"{root} has no frames")
    w, h = size
    images = []
    for i in range(n):
        rgb = rec.rgb(i)
        cls, trav = rec.ground_truth(i)
        # the training pipeline's resizing (INTER_AREA for RGB), nearest neighbour for labels
        rgb = resize_rgb(rgb, w, h)
        cls = resize_labels(cls, w, h)
        trav = resize_labels(trav.astype(np.uint8), w, h).astype(bool)
        images.append(EvalImage(rgb, trav, cls, i))
    return images


# ----------------------------------------------------------------------------------------------
# Results


@dataclass
class MethodResult:
    """One row of the table.

    counts: confusion counts at the operating point (pooled), or None where per-fold averages
    are reported (``fold_metrics``). sweep: counts at every threshold (for the curves).
    """

    name: str
    threshold: Optional[float]
    counts: Optional[BinaryCounts] = None
    sweep: Optional[SweepResult] = None
    fold_metrics: Optional[Dict[str, float]] = None
    note: str = ""
    diagnostics: Dict[str, object] = field(default_factory=dict)

    def metrics(self) -> Dict[str, float]:
        """Fractions in [0, 1]."""
        if self.fold_metrics is not None:
            return {k: float(self.fold_metrics[k]) for k in METRIC_KEYS}
        if self.counts is None:
            raise ValueError(f"{self.name}: no counts")
        return self.counts.metrics()

    def best(self) -> Optional[Tuple[float, float]]:
        """(threshold, IoU) of the best-IoU threshold of the sweep, if any."""
        if self.sweep is None:
            return None
        k = self.sweep.best_iou_index()
        return float(self.sweep.thresholds[k]), float(self.sweep.iou[k])

    def to_dict(self) -> Dict:
        d = dict(name=self.name, threshold=self.threshold, note=self.note,
                 metrics_percent={k: 100.0 * v for k, v in self.metrics().items()})
        if self.counts is not None:
            d["counts"] = dict(tp=self.counts.tp, fp=self.counts.fp, fn=self.counts.fn, tn=self.counts.tn)
        best = self.best()
        if best is not None:
            d["best_iou_threshold"], d["best_iou_percent"] = best[0], 100.0 * best[1]
        if self.name in PAPER_TABLE:
            d["paper_percent"] = PAPER_TABLE[self.name]
        if self.diagnostics:
            d["diagnostics"] = self.diagnostics
        return d


@dataclass
class TemMaps:
    """TEM outputs of one image (evaluation size): labels (H, W) uint8 SSM classes,
    traversability (H, W) float32 calibrated, label_probability (H, W) float32 = sigmoid (no c)."""

    labels: np.ndarray
    traversability: np.ndarray
    label_probability: np.ndarray


#: rgb (H, W, 3) uint8 at evaluation size -> TemMaps
TemPredictor = Callable[[np.ndarray], TemMaps]


KeptMaps = Dict[int, Dict[str, np.ndarray]]


def evaluate_tem(predict: TemPredictor, images: Sequence[EvalImage], threshold: float = PAPER_THRESHOLD,
                 thresholds: np.ndarray = DEFAULT_THRESHOLDS, keep: Sequence[int] = ()) -> Tuple[Dict[str, MethodResult], KeptMaps]:
    """Rows Raw, Refined, Refined (GT classes), PU without c, at ``threshold`` and over ``thresholds``.

    Args:
        keep: positions in ``images`` whose binary maps are returned (for the qualitative figure).

    Returns:
        (results by row name, {position: {"Raw": (H, W) bool, "Refined": ...}}).
    """
    from tqdm import tqdm

    names = ("Raw", "Refined", "Refined (GT classes)", "PU without c")
    sweeps = {n: ThresholdSweep(thresholds) for n in names}
    kept: Dict[int, Dict[str, np.ndarray]] = {}
    n_gt = len(LABEL_CLASSES)
    ssm_confusion = np.zeros((n_gt, n_gt), dtype=np.int64)  # [true class, SSM class]
    fp_by_class = np.zeros(n_gt, dtype=np.int64)  # raw false positives at the threshold, by true class
    saturated = np.zeros(2, dtype=np.int64)  # pixels with traversability 1 (clamped): [all, truly traversable]
    trav_ssm = np.zeros(n_gt, dtype=np.int64)  # SSM classes of the truly traversable pixels
    n_pixels = n_trav = 0
    for pos, im in enumerate(tqdm(images, desc="TEM on test images", unit="img")):
        maps = predict(im.rgb)
        if maps.traversability.shape != im.gt_trav.shape:
            raise ValueError(f"prediction {maps.traversability.shape} does not match the test image {im.gt_trav.shape}")
        scores = {
            "Raw": maps.traversability,
            "Refined": refine(maps.traversability, maps.labels),
            "Refined (GT classes)": refine_with_gt_classes(maps.traversability, im.gt_class),
            "PU without c": maps.label_probability,
        }
        for n in names:
            sweeps[n].add(scores[n], im.gt_trav)
        gt_cls = np.minimum(im.gt_class, n_gt - 1).astype(np.int64)
        ssm_confusion += np.bincount((gt_cls * n_gt + np.minimum(maps.labels, n_gt - 1)).ravel(),
                                     minlength=n_gt * n_gt).reshape(n_gt, n_gt)
        fp_by_class += np.bincount(gt_cls[(maps.traversability >= threshold) & ~im.gt_trav], minlength=n_gt)
        trav_ssm += np.bincount(np.minimum(maps.labels[im.gt_trav], n_gt - 1).astype(np.int64), minlength=n_gt)
        sat = maps.traversability >= 1.0
        saturated += [int(sat.sum()), int((sat & im.gt_trav).sum())]
        n_pixels += im.gt_trav.size
        n_trav += int(im.gt_trav.sum())
        if pos in keep:
            kept[pos] = {n: scores[n] >= threshold for n in names}
            kept[pos]["traversability"] = maps.traversability
    notes = {
        "Raw": f"clamp(sigmoid / c, 0, 1) >= {threshold}",
        "Refined": "raw, minus pixels SSM calls artificial or ground",
        "Refined (GT classes)": "raw, minus every pixel that is not a plant in the ground truth (upper bound of refinement)",
        "PU without c": f"sigmoid >= {threshold} (same TEM, no division by c)",
    }
    results = {}
    for n in names:
        res = sweeps[n].result()
        results[n] = MethodResult(n, threshold, res.counts_at(threshold), res, note=notes[n])
    # where TEM and the refinement go wrong (fractions)
    known = ssm_confusion[:NUM_SSM_CLASSES]
    results["Raw"].diagnostics = {
        "false_positives_by_true_class": dict(zip(LABEL_CLASSES, (fp_by_class / max(fp_by_class.sum(), 1)).round(4).tolist())),
        "saturated_fraction_of_pixels": saturated[0] / max(n_pixels, 1),
        "saturated_fraction_of_traversable": saturated[1] / max(n_trav, 1),
    }
    results["Refined"].diagnostics = {
        "ssm_pixel_accuracy_vs_gt_classes": float(np.trace(known[:, :NUM_SSM_CLASSES]) / max(known.sum(), 1)),
        # the refinement keeps only these: an upper bound of its recall
        "traversable_pixels_ssm_calls_plant": trav_ssm[PLANT] / max(n_trav, 1),
        "ssm_confusion_rows_true_cols_predicted": {LABEL_CLASSES[i]: ssm_confusion[i, :NUM_SSM_CLASSES].tolist() for i in range(n_gt)},
    }
    return results, kept


def evaluate_kim(images: Sequence[EvalImage], config=None, thresholds: np.ndarray = DEFAULT_THRESHOLDS,
                 keep: Sequence[int] = ()) -> Tuple[MethodResult, Dict[int, np.ndarray]]:
    """Row "Kim et al.": k-fold cross-validation on the test images with their ground truth.

    Returns:
        (result with fold-averaged metrics and the pooled held-out sweep,
         {position: (H, W) bool binary map at that image's fold threshold} for ``keep``).
    """
    from tqdm import tqdm

    from .baselines.kim import KimConfig, cross_validate, prepare_image

    config = config or KimConfig()
    prepared = [prepare_image(im.rgb, config, im.gt_trav) for im in tqdm(images, desc="Kim et al. features", unit="img")]
    cv = cross_validate(prepared, [im.gt_trav for im in images], config, thresholds)
    m = cv.mean_metrics()
    note = (f"{len(cv.folds)}-fold CV on the test images with GT labels, SLIC ~{config.n_segments} superpixels, "
            f"{config.classifier} classifier, best-IoU threshold per fold; metrics = mean over folds "
            f"(fold thresholds {', '.join(f'{f.threshold:.2f}' for f in cv.folds)})")
    result = MethodResult("Kim et al.", m["threshold"], sweep=cv.sweep.result(), fold_metrics=m, note=note)
    kept = {p: cv.probabilities[p] >= cv.thresholds[p] for p in keep}
    return result, kept


# ----------------------------------------------------------------------------------------------
# Report: table (Markdown + JSON) and plots


def _fmt(v: float) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.2f}"


def markdown_table(results: Dict[str, MethodResult], provenance: Optional[Dict] = None) -> str:
    """The table as Markdown: each cell "ours (paper)" in percent."""
    lines = [
        "| Method | IoU (%) | Accuracy (%) | Precision (%) | Recall (%) | Threshold | Best-IoU threshold (IoU %) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in ROW_ORDER:
        if name not in results:
            continue
        r = results[name]
        m = r.metrics()
        paper = PAPER_TABLE.get(name)
        cells = []
        for k in METRIC_KEYS:
            cell = _fmt(100.0 * m[k])
            if paper is not None:
                cell += f" ({paper[k]:.2f})"
            cells.append(cell)
        if r.threshold is None:
            thr = "argmax"
        else:
            thr = f"{r.threshold:.2f}" if r.fold_metrics is None else f"per fold (mean {r.threshold:.2f})"
        best = r.best()
        best_s = "" if best is None or r.fold_metrics is not None else f"{best[0]:.2f} ({100.0 * best[1]:.2f})"
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {thr} | {best_s} |")
    lines.append("")
    lines.append("Cells: ours (paper, Matsuzaki et al. 2022, Table \"Performance of TEM\"). Metrics of the traversable class,")
    lines.append("pooled over all pixels of the test images; Kim et al.: mean over the cross-validation folds.")
    for name in ROW_ORDER:
        if name in results and results[name].note:
            lines.append(f"- {name}: {results[name].note}")
    for name in ROW_ORDER:
        if name in results and results[name].diagnostics:
            items = []
            for k, v in results[name].diagnostics.items():
                if isinstance(v, float):
                    items.append(f"{k} {v:.3f}")
                elif isinstance(v, dict) and all(isinstance(x, float) for x in v.values()):
                    items.append(f"{k} " + ", ".join(f"{a} {x:.3f}" for a, x in v.items()))
            if items:
                lines.append(f"- {name} diagnostics: " + "; ".join(items))
    if provenance:
        lines.append("")
        for k, v in provenance.items():
            lines.append(f"- {k}: {v}")
    return "\n".join(lines) + "\n"


CURVE_STYLE = {
    "Raw": dict(color="tab:blue"),
    "Refined": dict(color="tab:green"),
    "Refined (GT classes)": dict(color="tab:olive", linestyle="--"),
    "PU without c": dict(color="tab:purple", linestyle=":"),
    "Segmentation": dict(color="tab:red"),
    "Kim et al.": dict(color="tab:orange"),
}


def plot_curves(results: Dict[str, MethodResult], out_dir: Path) -> List[Path]:
    """pr_curve.png (precision vs recall) and iou_recall.png (IoU vs recall), with operating points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for fname, ykey, ylabel in (("pr_curve.png", "precision", "Precision"), ("iou_recall.png", "iou", "IoU")):
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        for name in ROW_ORDER:
            r = results.get(name)
            if r is None or r.sweep is None:
                continue
            s = r.sweep
            rec, y = s.recall, getattr(s, ykey)
            ok = np.isfinite(rec) & np.isfinite(y)
            style = CURVE_STYLE.get(name, {})
            ax.plot(rec[ok], y[ok], label=name, **style)
            m = r.metrics()
            ax.plot([m["recall"]], [m[ykey]], marker="o", color=style.get("color"), markersize=5)
            if name in ("Raw", "Refined"):
                k = s.best_iou_index()
                ax.plot([rec[k]], [y[k]], marker="*", color=style.get("color"), markersize=10)
        ax.set_xlabel("Recall")
        ax.set_ylabel(ylabel)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.set_title(f"{ylabel}-recall of traversability (o: operating point, *: best IoU)", fontsize=9)
        ax.legend(fontsize=8, loc="best")
        path = out_dir / fname
        save_figure(fig, path)
        paths.append(path)
    return paths


def plot_qualitative(images: Sequence[EvalImage], rows: Dict[str, Dict[int, np.ndarray]], out_path: Path) -> Path:
    """The paper's qualitative figure: one column per image; rows camera, GT, then each method's binary map.

    Args:
        rows: {row title: {image position: (H, W) bool or float map}} in display order.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    positions = sorted({p for r in rows.values() for p in r})
    titles = ["Camera", "Ground truth"] + list(rows)
    ncol, nrow = len(positions), len(titles)
    fig, axes = plt.subplots(nrow, ncol, figsize=(2.4 * ncol, 1.45 * nrow), squeeze=False)
    for j, p in enumerate(positions):
        im = images[p]
        panels = [im.rgb, im.gt_trav] + [rows[t].get(p) for t in rows]
        for i, (title, panel) in enumerate(zip(titles, panels)):
            ax = axes[i, j]
            ax.set_xticks([])
            ax.set_yticks([])
            if panel is not None:
                ax.imshow(panel if panel.ndim == 3 else panel.astype(np.float32), cmap=None if panel.ndim == 3 else "gray", vmin=0, vmax=1)
            if j == 0:
                ax.set_ylabel(title, fontsize=7)
    fig.subplots_adjust(wspace=0.03, hspace=0.05)
    save_figure(fig, out_path)
    return out_path


def _finite(obj):
    """Replace nan/inf floats by None (strict JSON) recursively."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_report(results: Dict[str, MethodResult], out_dir: PathLike, provenance: Optional[Dict] = None) -> Dict[str, Path]:
    """table.md, table.json, pr_curve.png, iou_recall.png (and the sweeps in curves.json)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = markdown_table(results, provenance)
    write_text_atomic(out_dir / "table.md", md)
    payload = dict(rows=[results[n].to_dict() for n in ROW_ORDER if n in results], paper_threshold=PAPER_THRESHOLD,
                   provenance=provenance or {})
    write_json_atomic(out_dir / "table.json", _finite(payload))
    curves = {n: r.sweep.to_dict() for n, r in results.items() if r.sweep is not None}
    write_json_atomic(out_dir / "curves.json", _finite(curves))
    pr, iou = plot_curves(results, out_dir)
    return {"table.md": out_dir / "table.md", "table.json": out_dir / "table.json", "pr_curve.png": pr, "iou_recall.png": iou}


# ----------------------------------------------------------------------------------------------
# Predictors from bundles


class BundleNetwork:
    """The network of a model bundle for batch evaluation: eager, CPU or GPU, on images at its input size.

    Evaluates the bundle's weights with :class:`~trav_nav.model.network.DeployModel` at c = 1,
    i.e. (softmax of the fused logits, sigmoid of the TEM logit). The deployed traversability
    is ``clamp(sigmoid / c, 0, 1)`` with the bundle's c (``BundleMeta.c``).
    """

    def __init__(self, path: PathLike, device: str = "cpu") -> None:
        import torch

        from ..model.bundle import load_network
        from ..model.network import DeployModel

        net, self.meta = load_network(path)
        self.device = torch.device(device)
        self._module = DeployModel(net, c=1.0, mean=self.meta.mean, std=self.meta.std).to(self.device).eval()

    @property
    def c(self) -> float:
        return float(self.meta.c)

    @property
    def classes(self) -> List[str]:
        return list(self.meta.classes)

    def forward(self, rgb: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """rgb (H, W, 3) uint8 at the input size -> (class_probs (C, H, W), sigmoid (H, W)) float32."""
        import torch

        w, h = self.meta.input_size
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"evaluation images must be ({h}, {w}, 3) uint8 (the network input size), got {rgb.shape} {rgb.dtype}")
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].to(self.device)
        with torch.inference_mode():
            probs, sig = self._module(x)
        return probs[0].cpu().numpy(), sig[0, 0].cpu().numpy()


class BundleTemPredictor:
    """TEM rows from a model bundle: SSM labels, calibrated traversability and the sigmoid without c."""

    def __init__(self, path: PathLike, device: str = "cpu") -> None:
        self.network = BundleNetwork(path, device)
        self.c = self.network.c

    def __call__(self, rgb: np.ndarray) -> TemMaps:
        probs, sigmoid = self.network.forward(rgb)
        labels = np.argmax(probs, axis=0).astype(np.uint8)
        return TemMaps(labels, np.clip(sigmoid / np.float32(self.c), 0.0, 1.0).astype(np.float32), sigmoid)


def evaluate_segmentation_bundle(path: PathLike, images: Sequence[EvalImage], thresholds: np.ndarray = DEFAULT_THRESHOLDS,
                                 keep: Sequence[int] = (), device: str = "cpu") -> Tuple[MethodResult, Dict[int, np.ndarray]]:
    """Row "Segmentation": traversable where the 4-class argmax is "traversable plant".

    The curves use the softmax probability of "traversable plant" as the score.
    """
    from tqdm import tqdm

    from ..model.bundle import BundleError
    from .baselines.segmentation import SEGMENTATION_CLASSES, TRAVERSABLE_PLANT

    network = BundleNetwork(path, device)
    if network.classes != list(SEGMENTATION_CLASSES):
        raise BundleError(f"{path} is not a segmentation-baseline bundle: classes {network.classes}, expected {list(SEGMENTATION_CLASSES)}")
    counts = BinaryCounts()
    sweep = ThresholdSweep(thresholds)
    kept = {}
    for pos, im in enumerate(tqdm(images, desc="segmentation baseline", unit="img")):
        probs, _ = network.forward(im.rgb)
        binary = np.argmax(probs, axis=0) == TRAVERSABLE_PLANT
        counts = counts + BinaryCounts.from_masks(binary, im.gt_trav)
        sweep.add(probs[TRAVERSABLE_PLANT], im.gt_trav)
        if pos in keep:
            kept[pos] = binary
    note = "argmax of the 4-class network == traversable plant (curve: its softmax probability)"
    return MethodResult("Segmentation", None, counts, sweep.result(), note=note), kept
