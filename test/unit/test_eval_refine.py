"""Refinement of TEM's traversability by object classes, the TEM rows of the table and the report files."""

import json

import numpy as np
import pytest

from trav_nav.base.classes import ARTIFICIAL, GROUND, OTHER, PLANT
from trav_nav.experiments.evaluate import (
    ROW_ORDER,
    EvalImage,
    TemMaps,
    evaluate_tem,
    markdown_table,
    refine,
    refine_with_gt_classes,
    write_report,
)


def test_refine_sets_artificial_and_ground_non_traversable_only():
    trav = np.array([[0.9, 0.9, 0.9, 0.9]], dtype=np.float32)
    labels = np.array([[PLANT, ARTIFICIAL, GROUND, OTHER]], dtype=np.uint8)
    refined = refine(trav, labels)
    assert (refined >= 0.75).tolist() == [[True, False, False, True]]
    assert (refined >= 0.0).tolist() == [[True, False, False, True]]  # removed pixels never come back
    assert refined[0, 0] == pytest.approx(0.9)
    gt_refined = refine_with_gt_classes(trav, labels)
    assert (gt_refined >= 0.75).tolist() == [[True, False, False, False]]
    with pytest.raises(ValueError, match="shape"):
        refine(trav, labels.T)


def _scene(seed):
    """A 20x30 test image: left third plant (half of it traversable), the rest ground/artificial."""
    rng = np.random.default_rng(seed)
    gt_class = np.full((20, 30), GROUND, dtype=np.uint8)
    gt_class[:, :10] = PLANT
    gt_class[:5, 10:] = ARTIFICIAL
    gt_trav = np.zeros((20, 30), dtype=bool)
    gt_trav[:10, :10] = True
    rgb = rng.integers(0, 255, (20, 30, 3), dtype=np.uint8)
    return EvalImage(rgb, gt_trav, gt_class, seed)


def _predictor(images, c=0.5):
    """A deterministic TEM stand-in driven by the scene layout: high traversability on the true
    traversable region and on a strip of ground; SSM labels that are right except one plant column."""
    lookup = {im.rgb.tobytes(): im for im in images}

    def predict(rgb):
        im = lookup[rgb.tobytes()]
        trav = np.where(im.gt_trav, 0.9, 0.1).astype(np.float32)
        trav[15:, 10:20] = 0.95  # false positives on ground
        labels = im.gt_class.copy()
        labels[labels == 3] = GROUND
        labels[:, 9] = GROUND  # SSM wrongly calls a plant column ground -> refinement loses its TPs
        sigmoid = np.minimum(trav * c, 1.0)
        return TemMaps(labels, trav, sigmoid)

    return predict


def test_tem_rows_raw_refined_gt_and_without_c():
    images = [_scene(s) for s in range(3)]
    results, kept = evaluate_tem(_predictor(images), images, threshold=0.75, keep=[1])
    raw, ref, ref_gt, no_c = (results[n].counts for n in ("Raw", "Refined", "Refined (GT classes)", "PU without c"))
    # per image: 100 true traversable pixels, 50 ground false positives
    assert (raw.tp, raw.fp, raw.fn) == (300, 150, 0)
    # refinement removes the ground false positives but also 10 TPs of the mislabelled column
    assert (ref.tp, ref.fp, ref.fn) == (270, 0, 30)
    assert (ref_gt.tp, ref_gt.fp, ref_gt.fn) == (300, 0, 0)
    assert ref_gt.iou >= ref.iou and ref.precision > raw.precision
    # without c the sigmoid is at most 0.95 * 0.5 < 0.75: nothing is traversable at 0.75
    assert no_c.tp == 0 and no_c.fp == 0
    # the same ranking of pixels: the best IoU is the same, at a threshold scaled by c
    best_no_c, best_raw = results["PU without c"].best(), results["Raw"].best()
    assert best_no_c[1] == pytest.approx(best_raw[1])
    assert 0.05 < best_no_c[0] <= 0.45 and 0.1 < best_raw[0] <= 0.9
    refined_diag, raw_diag = results["Refined"].diagnostics, results["Raw"].diagnostics
    assert refined_diag["traversable_pixels_ssm_calls_plant"] == pytest.approx(0.9)
    assert raw_diag["false_positives_by_true_class"]["ground"] == pytest.approx(1.0)
    assert raw_diag["saturated_fraction_of_pixels"] == 0.0
    assert set(kept) == {1} and kept[1]["Raw"].shape == (20, 30) and kept[1]["Raw"].dtype == bool


def test_report_files(tmp_path):
    images = [_scene(s) for s in range(2)]
    results, _ = evaluate_tem(_predictor(images), images)
    paths = write_report(results, tmp_path, provenance={"bundle": "test"})
    for name in ("table.md", "table.json", "pr_curve.png", "iou_recall.png"):
        assert (tmp_path / name).is_file(), name
    doc = json.loads((tmp_path / "table.json").read_text())
    rows = {r["name"]: r for r in doc["rows"]}
    assert rows["Raw"]["metrics_percent"]["recall"] == pytest.approx(100.0)
    assert rows["Raw"]["paper_percent"]["iou"] == pytest.approx(44.69)
    assert rows["PU without c"]["metrics_percent"]["precision"] is None  # 0/0 -> null in strict JSON
    md = markdown_table(results)
    assert "| Raw | " in md and "(44.69)" in md
    assert [n for n in ROW_ORDER if f"| {n} |" in md] == ["Raw", "Refined", "Refined (GT classes)", "PU without c"]
    assert paths["pr_curve.png"].stat().st_size > 1000
