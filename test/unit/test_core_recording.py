import json

import numpy as np
import pytest

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.geometry import make_transform, planar_transform
from trav_nav.data.recording import RecordedFrame, Recording, RecordingError, RecordingWriter, read_tum


def _write(tmp_path, n=3, gt=True):
    cam = PinholeCamera(50.0, 50.0, 15.5, 11.5, 32, 24)
    rng = np.random.default_rng(0)
    frames = []
    with RecordingWriter(tmp_path / "rec", cam, np.eye(4), source="test") as writer:
        for i in range(n):
            depth = rng.uniform(0.5, 5.0, (24, 32)).astype(np.float32)
            depth[0, 0] = np.nan
            frame = RecordedFrame(0.1 * i, rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), depth,
                                  make_transform([i, 0, 1], [0, 0, 0.2, 0.98]), planar_transform(i, 0, 0.1))
            writer.add(frame, gt_class=np.full((24, 32), 2, np.uint8) if gt else None,
                       gt_trav=np.ones((24, 32), np.uint8) if gt else None)
            frames.append(frame)
    return frames


def test_round_trip(tmp_path):
    frames = _write(tmp_path)
    rec = Recording(tmp_path / "rec")
    assert len(rec) == 3 and rec.camera.width == 32 and rec.meta["source"] == "test"
    for orig, back in zip(frames, rec):
        np.testing.assert_array_equal(back.rgb, orig.rgb)
        expected = np.nan_to_num(orig.depth)
        np.testing.assert_allclose(back.depth, expected, atol=6e-4)
        np.testing.assert_allclose(back.T_map_camera, orig.T_map_camera, atol=1e-6)
        np.testing.assert_allclose(back.T_map_base, orig.T_map_base, atol=1e-6)
        assert back.depth[0, 0] == 0.0
    cls, trav = rec.ground_truth(1)
    assert rec.has_ground_truth and cls.dtype == np.uint8 and trav.dtype == bool and trav.all()
    with pytest.raises(IndexError):
        rec.rgb(3)


def test_interrupted_and_corrupt_recordings_are_rejected(tmp_path):
    _write(tmp_path)
    (tmp_path / "rec" / "meta.json").unlink()
    with pytest.raises(RecordingError, match="interrupted"):
        Recording(tmp_path / "rec")
    _write(tmp_path)
    meta = json.loads((tmp_path / "rec" / "meta.json").read_text())
    meta["num_frames"] = 5
    (tmp_path / "rec" / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(RecordingError, match="5 frames"):
        Recording(tmp_path / "rec")


def test_read_tum_reports_bad_lines(tmp_path):
    p = tmp_path / "t.txt"
    p.write_text("# comment\n1.0 0 0 0 0 0 0 1\n2.0 0 0\n")
    with pytest.raises(RecordingError, match="t.txt:3"):
        read_tum(p)


def test_atomic_writes_get_the_usual_permissions(tmp_path):
    import os

    from trav_nav.base.io_utils import write_text_atomic

    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
