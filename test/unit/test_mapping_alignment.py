"""The date alignment of the TEM's output: plant levels, the running shift, the pipeline, the bundle's level."""

import json
import zipfile

import numpy as np
import pytest

from trav_nav.base.classes import PLANT
from trav_nav.base.levels import LOGIT_EPS, MIN_PLANT_PIXELS, logit, plant_level
from trav_nav.mapping import VoxelMap, VoxelMapConfig
from trav_nav.mapping.alignment import TraversabilityAligner, drive_plant_levels
from trav_nav.mapping.pipeline import PerceptionPipeline, alignment_note, alignment_off_reason, make_aligner

OTHER_CLASS = 1 if PLANT != 1 else 0


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-np.asarray(x, dtype=np.float64)))


def frame_of(plant_logits, other_logits=(), shape=None):
    """(labels, traversability) of a frame whose plant pixels have the given logits and the rest other classes."""
    values = np.concatenate([np.asarray(plant_logits, float), np.asarray(other_logits, float)])
    labels = np.concatenate([np.full(len(plant_logits), PLANT), np.full(len(other_logits), OTHER_CLASS)]).astype(np.uint8)
    shape = shape or (1, values.size)
    return labels.reshape(shape), sigmoid(values).astype(np.float32).reshape(shape)


def test_logit_inverts_the_sigmoid_and_clips_the_ends():
    x = np.array([-3.0, 0.0, 2.5])
    np.testing.assert_allclose(logit(sigmoid(x)), x, atol=1e-9)
    end = np.log(LOGIT_EPS / (1 - LOGIT_EPS))
    np.testing.assert_allclose(logit(np.array([0.0, 1.0])), [end, -end])
    assert logit(np.array([0.5]), np.float32).dtype == np.float32


def test_plant_level_is_the_median_logit_of_the_plant_pixels_only():
    labels, trav = frame_of(np.linspace(-1.0, 3.0, 201), other_logits=np.full(300, -8.0))
    assert plant_level(labels, trav) == pytest.approx(1.0, abs=1e-5)  # the other classes' low outputs do not count
    few_labels, few_trav = frame_of(np.zeros(MIN_PLANT_PIXELS - 1), other_logits=np.zeros(50))
    assert plant_level(few_labels, few_trav) is None
    assert plant_level(few_labels, few_trav, min_pixels=10) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="differ in shape"):
        plant_level(labels, trav[:, :-1])


def test_aligner_brings_a_frame_to_the_reference_and_keeps_its_ranking():
    labels, trav = frame_of(np.linspace(-2.0, 2.0, 401), shape=(1, 401))  # level 0
    aligner = TraversabilityAligner(reference=1.5, window=5)
    out, shift = aligner(labels, trav)
    assert shift == pytest.approx(1.5, abs=1e-5) and out.dtype == np.float32 and out.shape == trav.shape
    assert plant_level(labels, out) == pytest.approx(1.5, abs=1e-4)
    np.testing.assert_allclose(logit(out), logit(trav) + 1.5, atol=1e-4)
    assert np.all(np.diff(out.ravel()) > 0)  # the order within the frame is unchanged
    ends = aligner(labels, np.where(np.arange(401) % 2, 1.0, 0.0).astype(np.float32).reshape(1, 401))[0]
    assert set(np.unique(ends)) == {0.0, 1.0}  # saturated outputs stay saturated


def test_aligner_follows_the_running_median_and_holds_over_frames_without_plant():
    aligner = TraversabilityAligner(reference=2.0, window=3)
    shifts = []
    for level in (1.0, 1.0, 5.0, 5.0):
        labels, trav = frame_of(np.full(200, level))
        shifts.append(aligner(labels, trav)[1])
    # medians of [1], [1, 1], [1, 1, 5], [1, 5, 5]: one outlying frame does not move it
    np.testing.assert_allclose(shifts, [1.0, 1.0, 1.0, -3.0], atol=1e-4)
    labels, trav = frame_of(np.full(5, 0.0), other_logits=np.zeros(300))  # too few plant pixels: no new level
    out, shift = aligner(labels, trav)
    assert shift == pytest.approx(-3.0, abs=1e-4)
    np.testing.assert_allclose(logit(out), -3.0, atol=1e-4)
    aligner.reset()
    out, shift = aligner(labels, trav)  # after a reset and before any level: the input, unshifted
    assert shift == 0.0 and np.array_equal(out, trav)


def test_aligner_rejects_bad_settings():
    with pytest.raises(ValueError, match="window"):
        TraversabilityAligner(1.0, window=0)
    with pytest.raises(ValueError, match="finite"):
        TraversabilityAligner(float("nan"))


def test_map_config_checks_and_turns_the_alignment_off():
    with pytest.raises(ValueError, match="trav_align_window"):
        VoxelMapConfig(trav_align_window=-1)
    with pytest.raises(ValueError, match="trav_align_offset"):
        VoxelMapConfig(trav_align_offset=float("inf"))
    cfg = VoxelMapConfig()
    aligner = make_aligner(1.4, cfg)
    assert aligner.reference == pytest.approx(1.4 + cfg.trav_align_offset)
    assert make_aligner(None, cfg) is None  # a bundle without a level
    assert make_aligner(1.4, VoxelMapConfig(trav_align_window=0)) is None
    assert make_aligner(1.4, VoxelMapConfig(geometry_only=True)) is None
    assert "no trav_level" in alignment_note(None, cfg)
    assert "trav_align_window 0" in alignment_note(1.4, VoxelMapConfig(trav_align_window=0))
    assert alignment_note(1.4, VoxelMapConfig(trav_align_offset=0.5)).startswith("date alignment on: the plant level brought to 1.90")
    # one reason decides both: the aligner is built exactly where the note says it is on
    for level, c in [(None, cfg), (1.4, cfg), (1.4, VoxelMapConfig(trav_align_window=0)), (1.4, VoxelMapConfig(geometry_only=True))]:
        reason = alignment_off_reason(level, c)
        assert (make_aligner(level, c) is None) == (reason is not None)
        assert alignment_note(level, c).startswith("date alignment on" if reason is None else f"date alignment off ({reason})")


# ------------------------------------------------------------------ with a real (untrained) bundle
INPUT_SIZE = (120, 64)


@pytest.fixture(scope="module")
def bundle_path(tmp_path_factory):
    from trav_nav.model.bundle import init_bundle

    path = tmp_path_factory.mktemp("bundle") / "init.bundle"
    init_bundle(path, scale=0.5, input_size=INPUT_SIZE)
    return path


def _frame():
    from trav_nav.base.camera import PinholeCamera
    from trav_nav.base.geometry import R_BODY_OPTICAL, planar_transform

    cam = PinholeCamera.from_fov(160, 120, 80.0)
    rgb = np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8)
    depth = np.full((120, 160), 2.0, np.float32)
    T = planar_transform(0.0, 0.0, 0.0, z=0.5)
    T[:3, :3] = T[:3, :3] @ R_BODY_OPTICAL
    return rgb, depth, cam, T


def test_pipeline_aligns_a_bundle_with_a_level_and_reports_the_shift(bundle_path, tmp_path):
    from trav_nav.model.bundle import load_bundle, set_trav_level

    plain = load_bundle(bundle_path, warmup=1)
    assert plain.trav_level is None
    rgb, depth, cam, T = _frame()
    pred = plain.predict(rgb)
    raw_level = plant_level(pred.labels, pred.traversability, min_pixels=1)
    assert raw_level is not None

    meta = plain.meta
    off = PerceptionPipeline(plain, VoxelMap(VoxelMapConfig(), meta.class_likelihood, meta.trav_likelihood))
    out = off.process(rgb, depth, cam, T, stamp=1.0)
    assert off.aligner is None and out.trav_shift is None and np.array_equal(out.traversability, pred.traversability)

    leveled = tmp_path / "level.bundle"
    set_trav_level(bundle_path, leveled, raw_level - 1.0, {"how": "test"})
    b = load_bundle(leveled, warmup=1)
    assert b.trav_level == pytest.approx(raw_level - 1.0) and b.meta.provenance["trav_level"] == {"how": "test"}
    cfg = VoxelMapConfig(trav_align_offset=0.25)
    pipe = PerceptionPipeline(b, VoxelMap(cfg, meta.class_likelihood, meta.trav_likelihood))
    assert plant_level(pred.labels, pred.traversability) is not None  # enough plant pixels (seeded network)
    out = pipe.process(rgb, depth, cam, T, stamp=1.0)
    # one frame: brought to the bundle's level + the offset, 0.75 below where it was
    assert out.trav_shift == pytest.approx(-0.75, abs=1e-3)
    assert plant_level(out.labels, out.traversability) == pytest.approx(raw_level - 0.75, abs=1e-3)
    pipe.reset()
    assert pipe.aligner.shift == 0.0


def _rewrite_meta(src, dst, edit) -> None:
    """Copy the bundle ``src`` to ``dst`` with ``edit(meta.json dict)`` applied (the weights as they are)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "meta.json":
                doc = json.loads(data)
                edit(doc)
                data = json.dumps(doc).encode()
            zout.writestr(item, data)


def test_bundle_level_is_optional_checked_and_round_trips(bundle_path, tmp_path):
    from trav_nav.model.bundle import BundleError, load_bundle, read_meta, set_trav_level

    old = tmp_path / "old.bundle"
    _rewrite_meta(bundle_path, old, lambda doc: doc.pop("trav_level", None))  # written before trav_level existed
    assert read_meta(old).trav_level is None
    set_trav_level(old, old, 1.25, {"how": "test"})
    assert read_meta(old).trav_level == 1.25
    bad = tmp_path / "bad.bundle"
    _rewrite_meta(old, bad, lambda doc: doc.update(trav_level="high"))
    with pytest.raises(BundleError, match="trav_level"):
        load_bundle(bad, warmup=0)


def test_drive_levels_and_the_bundle_level_command(bundle_path, tmp_path, capsys):
    from trav_nav.base.camera import PinholeCamera
    from trav_nav.base.geometry import planar_transform
    from trav_nav.cli import main
    from trav_nav.data.recording import RecordedFrame, Recording, RecordingWriter
    from trav_nav.model.bundle import load_bundle, read_meta

    rec_dir = tmp_path / "drive"
    rng = np.random.default_rng(1)
    with RecordingWriter(rec_dir, PinholeCamera.from_fov(160, 120, 80.0), np.eye(4)) as w:
        for k in range(3):
            T = planar_transform(0.1 * k, 0.0, 0.0)
            w.add(RecordedFrame(0.5 * k, rng.integers(0, 255, (120, 160, 3), dtype=np.uint8), np.full((120, 160), 2.0, np.float32), T, T))
    rec = Recording(rec_dir)
    b = load_bundle(bundle_path, warmup=1)
    levels = drive_plant_levels(b, rec)
    expected = [plant_level(*(lambda p: (p.labels, p.traversability))(b.predict(rec.rgb(i)))) for i in range(3)]
    np.testing.assert_allclose(levels, [np.nan if e is None else e for e in expected])

    out = tmp_path / "out.bundle"
    assert main(["bundle-level", str(bundle_path), "--recording", str(rec_dir), "--out", str(out)]) == 0
    meta = read_meta(out)
    assert meta.trav_level == pytest.approx(float(np.nanmedian(levels)))
    assert meta.provenance["trav_level"]["frames"] == int(np.isfinite(levels).sum())
    assert read_meta(bundle_path).trav_level is None  # --out: the source is left as it was
    assert main(["bundle-level", str(bundle_path), "--recording", str(tmp_path / "missing")]) == 1
    assert "trav_nav bundle-level" in capsys.readouterr().err
