"""`trav_nav evaluate` end to end on a tiny recording with untrained bundles (plumbing, not accuracy)."""

import json

import cv2
import numpy as np
import torch

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.classes import ARTIFICIAL, GROUND, PLANT
from trav_nav.cli import main
from trav_nav.data.recording import RecordedFrame, Recording, RecordingWriter
from trav_nav.experiments.baselines.segmentation import SEGMENTATION_CLASSES, file_sha256
from trav_nav.experiments.evaluate import ROW_ORDER, load_test_set
from trav_nav.model.bundle import init_bundle, read_meta
from trav_nav.model.network import TravNet
from trav_nav.training.checkpoint import save_checkpoint

W, H = 96, 64  # small network input: plumbing only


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


def _write_pipeline_work_dir(work):
    """What the training pipeline leaves behind that the segmentation baseline needs: the Greenhouse B
    traversal, its masks, and (untrained) source models; plus a config for a tiny run."""
    _write_recording(work / "data" / "greenhouse_B", n=3)
    (work / "masks").mkdir(parents=True)
    for i in range(3):
        m = np.zeros((240, 320), np.uint8)
        m[60:120, :100] = 1
        cv2.imwrite(str(work / "masks" / f"{i:06d}.png"), m)
    torch.manual_seed(0)
    for domain in ("camvid", "cityscapes", "freiburg_forest"):
        net = TravNet(num_classes=4, scale=0.5)
        save_checkpoint(work / "source_models" / domain / "model.pt", {"model": net.state_dict(), "net_config": net.config()})
    cfg = work / "training.yaml"
    cfg.write_text(f"work_dir: {work}\ninput_width: {W}\ninput_height: {H}\nscale: 0.5\n"
                   "ssm:\n  fit:\n    epochs: 1\n    batch_size: 2\n    crop_width: 48\n    crop_height: 32\n    max_steps_per_epoch: 1\n")
    return cfg


def test_evaluate_command_trains_baseline_and_writes_table_and_plots(tmp_path):
    test_set = tmp_path / "test_A"
    _write_recording(test_set)
    images = load_test_set(test_set)
    assert images[0].rgb.shape == (256, 480, 3) and images[0].gt_trav.shape == (256, 480)
    assert images[0].gt_trav[100, 10] and not images[0].gt_trav[200, 10]
    assert load_test_set(test_set, size=(W, H))[0].gt_class.shape == (H, W)

    tem = tmp_path / "tem.bundle"
    init_bundle(tem, scale=0.5, input_size=(W, H))
    cfg = _write_pipeline_work_dir(tmp_path / "work")
    seg = tmp_path / "seg.bundle"  # missing: evaluate trains it from the work folder
    out = tmp_path / "eval"
    rc = main(["evaluate", "--bundle", str(tem), "--test-set", str(test_set), "--out", str(out), "--segmentation", str(seg),
               "--training-config", str(cfg), "--kim-folds", "2", "--kim-segments", "20", "--qualitative", "2"])
    assert rc == 0
    meta = read_meta(seg)
    assert meta.classes == list(SEGMENTATION_CLASSES) and meta.input_size == (W, H)
    assert meta.provenance["init_sha256"] == file_sha256(tem)
    assert (tmp_path / "work" / "baseline_segmentation" / "pseudo_labels_B" / "000002.png").is_file()
    for name in ("table.md", "table.json", "curves.json", "pr_curve.png", "iou_recall.png", "qualitative.png"):
        assert (out / name).is_file(), name
    doc = json.loads((out / "table.json").read_text())
    assert [r["name"] for r in doc["rows"]] == list(ROW_ORDER)
    kim = next(r for r in doc["rows"] if r["name"] == "Kim et al.")
    assert kim["metrics_percent"]["iou"] > 50.0  # the green traversable block is easy for colour features
    md = (out / "table.md").read_text()
    assert "(44.69)" in md and "(30.95)" in md


def test_evaluate_on_another_house_and_date_renders_its_own_test_set(tmp_path, capsys):
    from trav_nav.cli.evaluate import test_set_greenhouse

    tem = tmp_path / "tem.bundle"
    init_bundle(tem, scale=0.5, input_size=(W, H))
    test_set, out = tmp_path / "test_2B", tmp_path / "eval_2B"
    common = ["--bundle", str(tem), "--segmentation", "none", "--no-kim", "--qualitative", "1", "--frames", "2"]
    assert main(["evaluate", *common, "--test-set", str(test_set), "--out", str(out), "--test-house", "2", "--test-variant", "B"]) == 0
    assert test_set_greenhouse(test_set) == (2, "B", None)
    doc = json.loads((out / "table.json").read_text())
    assert "of house 2, Greenhouse B" in json.dumps(doc)
    capsys.readouterr()
    # the same folder asked for another house or date is refused, not silently reused
    assert main(["evaluate", *common, "--test-set", str(test_set), "--out", str(out), "--test-house", "2"]) == 2
    assert "holds views of house 2, Greenhouse B, not house 2, Greenhouse A" in capsys.readouterr().out
    # another look of the same house and date is another test set
    assert main(["evaluate", *common, "--test-set", str(test_set), "--out", str(out), "--test-house", "2", "--test-variant", "B",
                 "--test-look", "1003"]) == 2
    assert "not house 2, Greenhouse B, look 1003" in capsys.readouterr().out
    looked = tmp_path / "test_2B_look1003"
    assert main(["evaluate", *common, "--test-set", str(looked), "--out", str(out), "--test-house", "2", "--test-variant", "B",
                 "--test-look", "1003"]) == 0
    assert test_set_greenhouse(looked) == (2, "B", 1003)
    assert "of house 2, Greenhouse B, look 1003" in json.dumps(json.loads((out / "table.json").read_text()))
    plain, other_look = Recording(test_set), Recording(looked)  # same views, other colours
    assert np.allclose(plain[0].T_map_camera, other_look[0].T_map_camera)
    assert np.abs(plain[0].rgb.astype(int) - other_look[0].rgb.astype(int)).mean() > 5
    # a recording that does not say which greenhouse it shows is taken as it is
    other = tmp_path / "other"
    _write_recording(other, n=2)
    assert test_set_greenhouse(other) is None
