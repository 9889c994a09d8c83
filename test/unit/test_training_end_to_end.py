"""The whole training pipeline on a few tiny simulator frames (about a minute on 2 cores).

Duration: ~30-60 s on the 2-core CI machine (rendering ~5 s, training steps the rest).
"""

import json

import numpy as np
import pytest

from trav_nav.datagen.simdata import export_source_domain, record_random_views, record_straight_drive
from trav_nav.model.bundle import load_bundle
from trav_nav.training import pipeline
from trav_nav.training.checkpoint import CheckpointError, load_checkpoint
from trav_nav.training.config import apply_overrides, load_config
from trav_nav.training.tem import split_blocks


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    work = tmp_path_factory.mktemp("model_run")
    data = work / "data"
    w, h = 96, 64
    for k, domain in enumerate(("camvid", "cityscapes", "freiburg_forest")):
        export_source_domain(domain, data / "sources" / domain, 3, 1 + k, w, h)
    record_random_views("A", data / "greenhouse_A", 8, 0, 128, 96)
    record_straight_drive("B", data / "greenhouse_B", 0, 128, 96, step=0.6, paths=1)
    fit = "{epochs: 1, batch_size: 4, crop_width: 64, crop_height: 48}"
    # The paper's TEM (tem.loss bce, no known negatives): the tests below switch one setting at a
    # time from it; test_the_pn_loss_... runs the default, tem.loss pn.
    cfg = load_config(overrides=[
        "tem.loss=bce", "tem.negatives=none", "calibration.negative_share=0",
        f"work_dir={work}", "threads=2", f"input_width={w}", f"input_height={h}", "scale=0.5",
        f"sources.fit={fit}", "sources.fit.epochs=3", f"ssm.fit={fit}", "ssm.fit.patience=0", "sources.val_fraction=0",
        "pseudo_labels.heldout_fraction=0.25", "tem.epochs=3", "tem.crop_width=0", "tem.heldout_fraction=0.3",
        "tem.heldout_block=2", "masks.voxel_size=0.1", f"bundle.path={work / 'test.bundle'}",
        f"bundle.report={work / 'test.report.json'}",
    ])
    times = pipeline.build_model(cfg)
    return cfg, times


def test_pipeline_writes_a_loadable_bundle(run):
    cfg, times = run
    work = pipeline.work_dir(cfg)
    assert set(times) == set(pipeline.STEPS)
    bundle = load_bundle(cfg.bundle.path)
    assert bundle.input_size == (96, 64)
    pred = bundle.predict(np.zeros((96, 128, 3), np.uint8))
    assert pred.labels.shape == (64, 96) and pred.traversability.shape == (64, 96)
    assert 0.0 < bundle.meta.c <= 1.0
    assert bundle.meta.class_likelihood.shape == (3, 3) and (bundle.meta.class_likelihood > 0).all()
    report = json.loads((work / "report.json").read_text())
    for key in ("train_sources", "pseudo_labels", "train_ssm", "masks", "train_tem", "calibration", "bundle"):
        assert key in report
    assert 0.0 <= report["masks"]["eval_coverage"] <= 1.0
    assert report["masks"]["eval_corridor_traversable_pixels"] >= 0  # measured: make-masks wrote masks.json
    assert (work / "config.train-tem.yaml").is_file()
    machine = bundle.meta.provenance["machine"]  # what bit-identical weights need besides code, data and seeds
    assert machine["threads"] == 2 and machine["device"] == "cpu" and machine["cpu"] and machine["cpu_capability"]
    # the report is titled with its bundle; only the package's default bundle is "the default model"
    assert (work / "test.report.md").read_text().startswith("# trav_nav model test.bundle: training report")
    default = pipeline.training_report_markdown({"bundle": {"path": "models/trav_nav_default.bundle", "bytes": 1}}, "c", 20.0)
    assert default.startswith("# trav_nav default model: training report")


def test_resume_continues_from_the_last_checkpoint(run):
    cfg, _ = run
    cfg = apply_overrides(cfg, ["tem.epochs=4"])
    summary = pipeline.step_train_tem(cfg, resume=True)
    assert len(summary["history"]["train_loss"]) == 4  # 3 epochs from the first run + 1


def test_plant_only_unlabeled_set_runs_through_training_and_calibration(run):
    # The tiny SSM here may call every pixel plant; the logic itself is tested in
    # test_training_calibration. This checks that both steps take the switch and count the same pixels.
    cfg, _ = run
    work = pipeline.work_dir(cfg)
    all_counts = np.asarray(json.loads((work / "calibration.json").read_text())["trav_counts"])
    cfg = apply_overrides(cfg, ["tem.unlabeled=plant", "tem.epochs=1"])
    summary = pipeline.step_train_tem(cfg)
    assert summary["unlabeled"] == "plant" and 0.0 <= summary["ignored_pixel_fraction"] < 1.0
    cal = pipeline.step_calibrate(cfg)
    assert cal["tem_unlabeled"] == "plant"
    counted = cal["trav_counts"].sum()  # raw counts, without the prior
    assert counted == pytest.approx((1.0 - summary["ignored_pixel_fraction"]) * all_counts.sum())


def test_known_negatives_run_through_training_and_calibration(run):
    # The masks step wrote negative masks (the drive's walls and posts stand on the floor); with
    # both switches on, the TEM's loss marks them and P(z_tau | tau = 0) counts only them.
    cfg, _ = run
    work = pipeline.work_dir(cfg)
    report = json.loads((work / "report.json").read_text())
    assert report["masks"]["standing_voxels"] > 0 and report["masks"]["negative_pixel_fraction"] > 0.0
    assert "eval_negative_precision" in report["masks"]  # null here: none of the tiny drive's negatives is plant
    cfg = apply_overrides(cfg, ["tem.unlabeled=all", "tem.negatives=standing", "tem.negative_weight=2", "tem.epochs=1",
                                "calibration.negative_share=1"])
    summary = pipeline.step_train_tem(cfg)
    assert summary["negatives"] == "standing" and 0.0 < summary["negative_pixel_fraction"] < 1.0
    cal = pipeline.step_calibrate(cfg)
    assert cal["negative_share"] == 1.0 and cal["tem_negatives"] == "standing"
    pixels = (summary["train_frames"] + summary["heldout_frames"]) * 64 * 96
    counts, negative_counts = cal["trav_counts"], cal["trav_negative_counts"]
    assert counts.sum() == pixels  # tem.unlabeled: all counts every pixel
    assert negative_counts[0].sum() == pytest.approx(summary["negative_pixel_fraction"] * pixels)
    assert negative_counts[1].sum() == counts[1].sum() == pytest.approx(summary["mask_pixel_fraction"] * pixels)
    # share 1: P(z_tau | tau = 0) is the known negatives' histogram, tau = 1 that of the mask pixels
    prior = cfg.calibration.prior
    row0 = (negative_counts[0] + prior) / (negative_counts[0] + prior).sum()
    np.testing.assert_allclose(cal["trav_likelihood"][0], row0)


def test_calibration_on_the_tems_held_out_frames_counts_their_pixels_alone(run):
    # calibration.frames heldout: P(z_tau | tau) of the frames the TEM did not train on, the
    # blocks of its split (tem.heldout_fraction 0.3, blocks of 2); tem.unlabeled all counts every pixel
    cfg, _ = run
    work = pipeline.work_dir(cfg)
    frames = len(pipeline.mask_frames(work / "masks"))
    _, held = split_blocks(frames, cfg.tem.heldout_fraction, cfg.tem.heldout_block)
    cal = pipeline.step_calibrate(apply_overrides(cfg, ["tem.unlabeled=all", "calibration.frames=heldout"]))
    assert cal["calibration_frames"] == "heldout" and cal["trav_table_frames"] == len(held) < frames == cal["mask_frames"]
    assert cal["trav_counts"].sum() == len(held) * 64 * 96
    everything = pipeline.step_calibrate(apply_overrides(cfg, ["tem.unlabeled=all", "calibration.frames=all"]))
    assert everything["trav_table_frames"] == frames and everything["trav_counts"].sum() == frames * 64 * 96


def test_camera_effect_copies_train_the_tem_and_stay_out_of_calibration(run):
    # tem.photometric: the cache holds the drive's frames, then one camera-effect copy of each;
    # the copies train, the held-out split and the likelihood tables are of the frames alone.
    cfg, _ = run
    work = pipeline.work_dir(cfg)
    frames = len(pipeline.mask_frames(work / "masks"))
    cfg = apply_overrides(cfg, ["tem.photometric=0.8", "tem.photometric_copies=1", "tem.epochs=1"])
    summary = pipeline.step_train_tem(cfg)
    feats = np.load(str(work / "tem" / "features.npy"), mmap_mode="r")
    assert len(feats) == 2 * frames and summary["copies_per_frame"] == 1 and summary["photometric"] == 0.8
    assert summary["train_frames"] + summary["heldout_frames"] == frames
    assert np.abs(feats[frames:].astype(np.float32) - feats[:frames].astype(np.float32)).mean() > 1e-3  # other cameras
    assert json.loads((work / "tem" / "features.json").read_text())["copies"] == 1
    cal = pipeline.step_calibrate(cfg)
    assert cal["mask_frames"] == frames


def test_the_nnpu_risk_runs_through_training_calibration_and_the_bundle(run, tmp_path):
    # tem.loss nnpu: the TEM's output is p(traversable) itself, so c is 1 from the TEM to the
    # bundle; the report names the loss and its prior; a bce run's report gives the implied prior.
    cfg, _ = run
    work = pipeline.work_dir(cfg)
    bce = json.loads((work / "report.json").read_text())["train_tem"]
    assert bce["loss"] == "bce" and bce["implied_prior"] == pytest.approx(min(bce["labelled_share"] / bce["c"], 1.0))
    cfg = apply_overrides(cfg, ["tem.loss=nnpu", "tem.epochs=2", "tem.unlabeled=all", "tem.negatives=none",
                                "calibration.negative_share=0", f"bundle.path={tmp_path / 'nnpu.bundle'}",
                                f"bundle.report={tmp_path / 'nnpu.report.json'}"])
    with pytest.raises(ValueError, match="tem.loss nnpu needs tem.prior"):
        pipeline.step_train_tem(cfg)
    cfg = apply_overrides(cfg, ["tem.prior=0.3"])
    summary = pipeline.step_train_tem(cfg)
    assert summary["loss"] == "nnpu" and summary["c"] == 1.0 and summary["prior"] == 0.3 and summary["best_loss"] >= 0.0
    assert 0.0 < summary["c_estimate"] < 1.0
    assert pipeline.step_calibrate(cfg)["c"] == 1.0
    pipeline.step_bundle(cfg)
    assert load_bundle(tmp_path / "nnpu.bundle").meta.c == 1.0
    assert "TEM (nnPU, prior 0.300): best held-out risk" in (tmp_path / "nnpu.report.md").read_text()


def test_the_pn_loss_runs_through_training_calibration_and_the_bundle(run, tmp_path):
    # tem.loss pn: the mask pixels against the drive's known negatives; c is 1 from the TEM to the
    # bundle, the report names the loss and the weight that balances the two classes.
    cfg, _ = run
    cfg = apply_overrides(cfg, ["tem.loss=pn", "tem.epochs=2", "tem.negatives=none", "calibration.negative_share=0.5",
                                f"bundle.path={tmp_path / 'pn.bundle'}", f"bundle.report={tmp_path / 'pn.report.json'}"])
    with pytest.raises(ValueError, match="set tem.negatives: standing"):
        pipeline.step_train_tem(cfg)
    cfg = apply_overrides(cfg, ["tem.negatives=standing"])
    summary = pipeline.step_train_tem(cfg)
    assert summary["loss"] == "pn" and summary["c"] == 1.0 and 0.0 < summary["c_estimate"] < 1.0
    assert summary["negative_weight"] > 0.0 and summary["negative_pixel_fraction"] > 0.0
    assert pipeline.step_calibrate(cfg)["c"] == 1.0
    pipeline.step_bundle(cfg)
    assert load_bundle(tmp_path / "pn.bundle").meta.c == 1.0
    text = (tmp_path / "pn.report.md").read_text()
    assert "TEM (pn: mask pixels against the known negatives" in text
    assert f"weight {summary['negative_weight']:g}" in text


def test_a_hidden_layer_tem_runs_through_training_calibration_and_the_bundle(run, tmp_path):
    # tem.hidden: train-tem puts a TEM with a hidden layer on the SSM (which the SSM step built
    # with the paper's); the bundle records the architecture and runs it, the fast path as the
    # reference; going back to tem.hidden 0 builds the paper's TEM again.
    cfg, _ = run
    cfg = apply_overrides(cfg, ["tem.hidden=8", "tem.epochs=2", f"bundle.path={tmp_path / 'mlp.bundle'}",
                                f"bundle.report={tmp_path / 'mlp.report.json'}"])
    summary = pipeline.step_train_tem(cfg)
    assert summary["hidden"] == 8 and len(summary["history"]["val_loss"]) == 2
    pipeline.step_calibrate(cfg)
    pipeline.step_bundle(cfg)
    fast, reference = load_bundle(tmp_path / "mlp.bundle"), load_bundle(tmp_path / "mlp.bundle", optimize=False)
    assert fast.meta.architecture["tem_hidden"] == 8 and fast.meta.provenance["training"]["tem"]["hidden"] == 8
    image = np.random.default_rng(0).integers(0, 256, (96, 128, 3), dtype=np.uint8)
    np.testing.assert_allclose(fast.predict(image).traversability, reference.predict(image).traversability, atol=1e-4)
    assert "TEM head: a 1x1 conv to 8 channels" in (tmp_path / "mlp.report.md").read_text()
    with pytest.raises(CheckpointError, match="does not fit this TEM"):  # a checkpoint of the other head is not resumed
        pipeline.step_train_tem(apply_overrides(cfg, ["tem.hidden=4", "tem.epochs=3"]), resume=True)
    paper = pipeline.step_train_tem(apply_overrides(cfg, ["tem.hidden=0", "tem.epochs=1"]))
    state = load_checkpoint(pipeline.work_dir(cfg) / "tem" / "model.pt")
    assert paper["hidden"] == 0 and state["net_config"]["tem_hidden"] == 0
    assert sorted(k for k in state["model"] if k.startswith("tem.")) == ["tem.bias", "tem.weight"]


def test_a_second_drive_joins_the_masks_the_tem_and_the_tables(run, tmp_path):
    # masks.more_recordings: the other date of the house, driven the same way; its masks go to
    # masks_1/, the TEM's cache and loss hold both drives' frames in order, the tables count both.
    cfg, _ = run
    work = pipeline.work_dir(cfg)
    second = tmp_path / "traversal_A"
    record_straight_drive("A", second, 0, 128, 96, step=0.9, paths=1)
    cfg = apply_overrides(cfg, [f"masks.more_recordings=[{second}]", "tem.epochs=1"])
    masks = pipeline.step_make_masks(cfg)
    first, other = (len(pipeline.mask_frames(d)) for d in pipeline.mask_dirs(cfg))
    assert pipeline.mask_dirs(cfg)[1] == work / "masks_1" and first > 0 and other > 0
    assert masks["frames"] == first + other and masks["recordings"] == [str(pipeline.traversal_dir(cfg)), str(second)]
    assert [d["frames"] for d in masks["drives"]] == [first, other]
    fractions = [d["positive_pixel_fraction"] for d in masks["drives"]]
    assert masks["positive_pixel_fraction"] == pytest.approx((first * fractions[0] + other * fractions[1]) / (first + other))
    assert json.loads((work / "masks_summary.json").read_text())["frames"] == first + other
    tem = pipeline.step_train_tem(cfg)
    assert tem["train_frames"] + tem["heldout_frames"] == first + other
    feats = np.load(str(work / "tem" / "features.npy"), mmap_mode="r")
    assert len(feats) == first + other
    assert [d[0] for d in json.loads((work / "tem" / "features.json").read_text())["drives"]] == masks["recordings"]
    cal = pipeline.step_calibrate(cfg)
    assert cal["mask_frames"] == first + other
    assert cal["trav_counts"].sum() == pytest.approx((first + other) * 64 * 96 * (1.0 - tem["ignored_pixel_fraction"]))
    report = (work / "test.report.md")
    pipeline.write_training_report(cfg, pipeline.report_path(cfg))
    assert "The masks' 2 drives" in report.read_text()
    # the segmentation baseline trains on the TEM's data: both drives, the second one's pseudo-labels named apart
    from trav_nav.experiments.baselines.segmentation_data import load_training_data

    frames, images, pseudo, base_masks, _ = load_training_data(cfg)
    assert len(frames) == len(images) == len(pseudo) == len(base_masks) == first + other
    assert [k for k, _ in frames] == [0] * first + [1] * other
    np.testing.assert_array_equal(base_masks[first:], pipeline.load_masks(pipeline.mask_dirs(cfg)[1],
                                                                          pipeline.mask_frames(pipeline.mask_dirs(cfg)[1]), 96, 64))
    assert (work / "baseline_segmentation" / "pseudo_labels_B" / f"d1_{frames[first][1]:06d}.png").is_file()


def test_the_drives_frames_join_the_ssms_target_images(run, tmp_path):
    # pseudo_labels.with_drives: Greenhouse B's traversal frames are pseudo-labelled beside the
    # target views (named d1_<frame>), split with them, and read back by the SSM and calibration.
    cfg, _ = run
    work = tmp_path / "with_drives"
    work.mkdir()
    for d in ("data", "source_models"):
        (work / d).symlink_to(pipeline.work_dir(cfg) / d)
    cfg = apply_overrides(cfg, [f"work_dir={work}", "pseudo_labels.with_drives=true"])
    views, drive = pipeline.target_dirs(cfg)
    from trav_nav.training.images import list_target_images, load_target_images

    n_views, n_drive = (len(list_target_images(d)[0]) for d in (views, drive))
    stats = pipeline.step_pseudo_label(cfg)
    assert stats["targets"] == [str(views), str(drive)] and stats["target_images"] == [n_views, n_drive]
    split = json.loads((work / "pseudo_labels" / "split.json").read_text())
    names = split["train"] + split["heldout"]
    assert len(names) == len(set(names)) == n_views + n_drive
    assert sum(n.startswith("d1_") for n in names) == n_drive
    assert (work / "pseudo_labels" / "d1_000000.png").is_file()
    # both folders are recordings with ground truth, so the evaluation-only agreement is measured
    # (0 here: the tiny source models label no pixel)
    assert 0.0 <= stats["eval_pseudo_label_accuracy_vs_gt"] <= 1.0
    held_names, held = pipeline._target_arrays(cfg, "heldout", False)
    assert held_names == split["heldout"] and len(held) == len(held_names)
    # the SSM trains on both folders' images and calibration's accuracy finds each image's ground truth
    pipeline.step_train_ssm(cfg)
    pred = np.zeros((len(held_names), 64, 96), np.uint8)
    assert 0.0 <= pipeline._ssm_accuracy(cfg, held_names, pred)["eval_ssm_accuracy_vs_gt_heldout"] <= 1.0
    # a drive's own frame equals what load_targets read under its prefixed name
    all_names, images, per_folder = pipeline.load_targets([views, drive], 96, 64, False)
    assert per_folder == [n_views, n_drive]
    assert pipeline.recording_image_of("d1_000007") == (1, "000007") and pipeline.recording_image_of("000007") == (0, "000007")
    np.testing.assert_array_equal(images[all_names.index("d1_000000")], load_target_images(drive, 96, 64, show=False)[1][0])


def test_calibration_measures_the_drives_plant_level_as_the_map_does(run, tmp_path):
    # trav_level: the median over the traversal frames of the plant level, from the cached
    # features; the bundle carries it, and the deployed bundle measures the same on the drive.
    # A pn TEM (c = 1): with the bce loss's c most outputs clamp to 1 and every level is the clip's.
    from trav_nav.base.levels import LOGIT_EPS, logit
    from trav_nav.data.recording import Recording
    from trav_nav.mapping.alignment import drive_plant_levels

    cfg, _ = run
    cfg = apply_overrides(cfg, ["tem.loss=pn", "tem.epochs=2", "tem.negatives=standing", "calibration.negative_share=0.5",
                                f"bundle.path={tmp_path / 'level.bundle'}", f"bundle.report={tmp_path / 'level.report.json'}"])
    pipeline.step_train_tem(cfg)
    cal = pipeline.step_calibrate(cfg)
    pipeline.step_bundle(cfg)
    bundle = load_bundle(tmp_path / "level.bundle")
    assert cal["trav_level_frames"] == cal["trav_table_frames"]
    assert bundle.trav_level == pytest.approx(cal["trav_level"])
    lo, hi = cal["trav_level_spread"]
    assert lo <= cal["trav_level"] <= hi < float(logit(1.0 - LOGIT_EPS)) - 1e-3  # not the clip's
    frames = json.loads((pipeline.work_dir(cfg) / "masks" / "masks.json").read_text())["frames"]
    deployed = drive_plant_levels(bundle, Recording(pipeline.traversal_dir(cfg)), frames)
    assert float(np.nanmedian(deployed)) == pytest.approx(cal["trav_level"], abs=0.01)
    assert "plant level" in (tmp_path / "level.report.md").read_text()
