"""``trav_nav build-model --bag``: one command from a robot's drive (a rosbag) to a checked bundle.

The drive is a simulated one written as a robot's driver would (:class:`~trav_nav.ros.sim_bag.SimBagWriter`);
its bag holds no ground truth, so the run sees only what a real drive gives. Needs Debian's
rosbag (skipped without it). About 30 s on 2 cores (recording ~8 s, tiny training ~12 s).
"""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import json  # noqa: E402

import pytest  # noqa: E402

rosbag = pytest.importorskip("rosbag", reason="Debian's python3-rosbag is needed to read a bag")

from trav_nav.cli import main  # noqa: E402
from trav_nav.data.recording import Recording  # noqa: E402
from trav_nav.datagen.record import TraversalConfig, record  # noqa: E402
from trav_nav.model.bundle import load_bundle  # noqa: E402
from trav_nav.ros.bag_recording import CONVERTED_MARKER, drive_summary, step_convert_bag  # noqa: E402
from trav_nav.ros.sim_bag import SimBagWriter  # noqa: E402
from trav_nav.sim.render import SensorRig  # noqa: E402
from trav_nav.sim.simulator import SimulatorConfig  # noqa: E402
from trav_nav.training.config import load_config  # noqa: E402

TINY = [
    "threads=2", "input_width=96", "input_height=64", "scale=0.5", "simulate.source_frames=3",
    "sources.fit={epochs: 2, batch_size: 4, crop_width: 64, crop_height: 48}", "sources.val_fraction=0",
    "ssm.fit={epochs: 1, batch_size: 4, crop_width: 64, crop_height: 48}", "ssm.fit.patience=0",
    "pseudo_labels.heldout_fraction=0.25", "tem.epochs=2", "tem.crop_width=0", "tem.heldout_fraction=0.3",
    "tem.heldout_block=2", "masks.voxel_size=0.1",
]


def _overrides(work):
    return [a for o in TINY + [f"bundle.path={work / 'drive.bundle'}"] for a in ("--set", o)]


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """An 8 s drive through Greenhouse B as a bag (and, for the known answers, as a folder with ground truth)."""
    root = tmp_path_factory.mktemp("drive")
    sim = SimulatorConfig(seed=0, greenhouse="B", num_paths=1, rig=SensorRig(width=128, height=96))
    n = record(sim, TraversalConfig(camera_rate=5.0, max_time=8.0), str(root / "folder"),
               lambda s: SimBagWriter(str(root / "drive.bag"), s), progress=False)
    return root, n


@pytest.fixture(scope="module")
def run(drive, tmp_path_factory):
    root, _ = drive
    work = tmp_path_factory.mktemp("bag_run")
    rc = main(["build-model", "--bag", str(root / "drive.bag"), "--work-dir", str(work)] + _overrides(work))
    return work, rc


def test_build_model_from_a_bag_writes_a_checked_bundle(run):
    work, rc = run
    assert rc == 0
    bundle = load_bundle(work / "drive.bundle")
    assert bundle.input_size == (96, 64) and 0.0 < bundle.meta.c <= 1.0
    provenance = bundle.meta.provenance
    assert "drive.bag" in provenance["data"] and "stand-in" in provenance["data"]
    assert provenance["training"]["drive"]["bag"].endswith("drive.bag")
    report = json.loads((work / "report.json").read_text())
    for step in ("drive", "source_data", "train_sources", "pseudo_labels", "train_ssm", "masks", "train_tem", "calibration", "bundle"):
        assert step in report, step
    validated = report["bundle"]["validated"]
    assert 0.0 <= validated["traversable_share"] <= validated["plant_share"] <= 1.0
    assert 0.0 <= report["train_tem"]["mask_plant_share"] <= 1.0


def test_the_bag_is_both_the_target_images_and_the_traversal(run, drive):
    work, _ = run
    root, frames = drive
    report = json.loads((work / "report.json").read_text())
    folder = Recording(root / "folder")
    rec = Recording(work / "data" / "drive")
    # every camera frame of the drive pairs with its depth and finds its transforms
    assert report["drive"]["frames"] == len(rec) == frames == len(folder)
    assert report["drive"]["skipped_no_tf"] == report["drive"]["skipped_size_mismatch"] == 0
    # the bag's odometry is the simulator's base trajectory: the same path as the folder's poses
    assert report["drive"]["path_length_m"] == pytest.approx(drive_summary(folder)["path_length_m"], rel=0.02)
    assert report["pseudo_labels"]["images"] == frames and report["masks"]["frames"] == frames
    assert report["pseudo_labels"]["target"] == str(work / "data" / "drive")
    assert report["masks"]["recording"] == str(work / "data" / "drive")


def test_the_report_says_how_it_went_without_ground_truth(run):
    work, _ = run
    report = json.loads((work / "report.json").read_text())
    for step in ("masks", "pseudo_labels", "calibration"):
        assert not [k for k in report[step] if k.startswith("eval_")], step  # a bag has no ground truth
    assert report["source_data"] == {d: "stand-in" for d in ("camvid", "cityscapes", "freiburg_forest")}
    codes = {(w["step"], w["code"]) for w in report["warnings"]}
    # 40 frames of an 8 s drive (fewer than MIN_DRIVE_FRAMES) are flagged, as are the simulated source datasets
    assert {("drive", "few_frames"), ("source_data", "stand_in_sources")} <= codes
    md = (work / "drive.report.md").read_text()
    assert md.startswith("# trav_nav model from the drive drive.bag: training report")
    assert "## Measured without ground truth" in md and "ground truth (evaluation only)" not in md
    assert "- Drive: " in md and "all source models agree on" in md and "loaded and checked" in md
    for w in report["warnings"]:
        assert f"({w['code']})" in md


def test_convert_bag_runs_once_per_bag_and_settings(run, drive):
    work, _ = run
    root, frames = drive
    cfg = load_config(overrides=[f"work_dir={work}", f"drive.bag={root / 'drive.bag'}"])
    meta = work / "data" / "drive" / "meta.json"
    before = meta.stat().st_mtime_ns
    assert step_convert_bag(cfg)["frames"] == frames
    assert meta.stat().st_mtime_ns == before  # kept: same bag, same settings
    every2 = load_config(overrides=[f"work_dir={work}", f"drive.bag={root / 'drive.bag'}", "drive.every=2"])
    (work / "data" / "drive.partial" / "rgb").mkdir(parents=True)  # what an interrupted conversion leaves
    (work / "data" / "drive.partial" / "rgb" / "999999.png").write_bytes(b"half")
    assert step_convert_bag(every2)["frames"] == (frames + 1) // 2  # converted again
    assert len(list((work / "data" / "drive" / "rgb").glob("*.png"))) == (frames + 1) // 2
    marker = json.loads((work / "data" / "drive" / CONVERTED_MARKER).read_text())
    assert marker["key"]["settings"]["every"] == 2
    assert not (work / "data" / "drive.partial").exists()
    step_convert_bag(cfg)  # back to the run's own recording for the other tests
    assert len(Recording(work / "data" / "drive")) == frames


def test_a_file_that_is_no_bag_fails_with_its_name(tmp_path):
    bad = tmp_path / "drive.bag"
    bad.write_bytes(b"not a bag")
    with pytest.raises(SystemExit, match="drive.bag: not a readable rosbag"):
        main(["build-model", "--bag", str(bad), "--work-dir", str(tmp_path / "work")] + _overrides(tmp_path))


def test_a_missing_bag_is_a_config_error(tmp_path, capsys):
    assert main(["build-model", "--bag", str(tmp_path / "none.bag"), "--work-dir", str(tmp_path)]) == 2
    assert "drive.bag: no such file" in capsys.readouterr().out


def test_the_drive_topics_are_checked(tmp_path, capsys):
    bag = tmp_path / "drive.bag"
    bag.write_bytes(b"")
    assert main(["build-model", "--bag", str(bag), "--work-dir", str(tmp_path), "--set", "drive.rgb_topic=",
                 "--set", "drive.every=0"]) == 2
    out = capsys.readouterr().out
    assert "drive.rgb_topic must not be empty" in out and "drive.every must be at least 1" in out


def test_health_flags_a_drive_with_dropped_frames():
    from trav_nav.training.health import check_report

    report = {"drive": {"frames": 400, "path_length_m": 20.0, "skipped_no_tf": 90, "skipped_size_mismatch": 11}}
    assert [w.code for w in check_report(report)] == ["frames_skipped"]  # 101 of 501 pairs
    report["drive"].update(skipped_no_tf=89)  # 100 of 500: at the threshold, not above it
    assert check_report(report) == []
    report["drive"].update(path_length_m=1.0)
    assert [w.code for w in check_report(report)] == ["short_drive"]
    # the simulator's own run (no drive) is not warned about its stand-in sources
    assert check_report({"source_data": {"camvid": "stand-in"}}) == []
    assert [w.code for w in check_report({"drive": {"frames": 400}, "source_data": {"camvid": "stand-in"}})] == ["stand_in_sources"]


def test_health_flags_masks_off_the_plants():
    from trav_nav.training.health import MIN_MASK_PLANT_SHARE, check_report

    assert [w.code for w in check_report({"train_tem": {"mask_plant_share": MIN_MASK_PLANT_SHARE - 0.01}})] == ["masks_off_plant"]
    assert check_report({"train_tem": {"mask_plant_share": 0.965}}) == []
    assert check_report({"train_tem": {"mask_plant_share": None}}) == []  # no mask pixel: few_mask_pixels says so
