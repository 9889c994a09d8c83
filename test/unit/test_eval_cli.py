"""`trav_nav evaluate` end to end on a tiny recording with untrained bundles (plumbing, not accuracy)."""

import json

import numpy as np
import torch

from trav_nav.camera import PinholeCamera
from trav_nav.classes import ARTIFICIAL, GROUND, PLANT
from trav_nav.cli import main
from trav_nav.data.recording import RecordedFrame, RecordingWriter
from trav_nav.model.bundle import BundleMeta, init_bundle, save_bundle
from trav_nav.model.network import TravNet
from trav_nav.training.baselines.segmentation import SEGMENTATION_CLASSES, SEGMENTATION_COLOURS, init_from_ssm
from trav_nav.training.evaluate import ROW_ORDER, load_test_set


def _write_recording(root, n=4, width=320, height=240):
    rng = np.random.default_rng(0)
    cam = PinholeCamera(fx=200.0, fy=200.0, cx=width / 2, cy=height / 2, width=width, height=height)
    with RecordingWriter(root, cam, np.eye(4), source="test") as w:
        for i in range(n):
            cls = np.full((height, width), GROUND, np.uint8)
            cls[: height // 2] = PLANT
            cls[: height // 8] = ARTIFICIAL
            trav = np.zeros((height, width), bool)
            trav[height // 4: height // 2, : width // 2] = True
            rgb = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
            rgb[trav] = (30, 160, 30)
            frame = RecordedFrame(float(i), rgb, np.ones((height, width), np.float32), np.eye(4), np.eye(4))
            w.add(frame, gt_class=cls, gt_trav=trav)


def test_evaluate_command_writes_table_and_plots(tmp_path):
    test_set = tmp_path / "test_A"
    _write_recording(test_set)
    images = load_test_set(test_set)
    assert images[0].rgb.shape == (256, 480, 3) and images[0].gt_trav.shape == (256, 480)
    assert images[0].gt_trav[100, 10] and not images[0].gt_trav[200, 10]
    assert load_test_set(test_set, size=(96, 64))[0].gt_class.shape == (64, 96)

    tem = tmp_path / "tem.bundle"
    init_bundle(tem, scale=0.5, input_size=(96, 64))  # small input: plumbing only
    torch.manual_seed(0)
    seg = tmp_path / "seg.bundle"
    save_bundle(seg, init_from_ssm(TravNet(3, scale=0.5)), BundleMeta(classes=list(SEGMENTATION_CLASSES), colours=SEGMENTATION_COLOURS,
                                                                      input_size=(96, 64)))

    out = tmp_path / "eval"
    rc = main(["evaluate", "--bundle", str(tem), "--test-set", str(test_set), "--out", str(out), "--segmentation", str(seg),
               "--kim-folds", "2", "--kim-segments", "20", "--qualitative", "2"])
    assert rc == 0
    for name in ("table.md", "table.json", "curves.json", "pr_curve.png", "iou_recall.png", "qualitative.png"):
        assert (out / name).is_file(), name
    doc = json.loads((out / "table.json").read_text())
    assert [r["name"] for r in doc["rows"]] == list(ROW_ORDER)
    kim = next(r for r in doc["rows"] if r["name"] == "Kim et al.")
    assert kim["metrics_percent"]["iou"] > 50.0  # the green traversable block is easy for colour features
    md = (out / "table.md").read_text()
    assert "(44.69)" in md and "(30.95)" in md
