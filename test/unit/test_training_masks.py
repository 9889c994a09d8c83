import numpy as np
import pytest

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.classes import PLANT
from trav_nav.base.geometry import R_BODY_OPTICAL, pack_voxel_keys, planar_transform, voxel_centres
from trav_nav.data.recording import RecordedFrame, RecordingError, RecordingWriter
from trav_nav.training.masks import (
    NEGATIVE_DIR,
    MaskConfig,
    evaluate_masks,
    evaluate_negatives,
    frame_mask,
    make_masks,
    read_mask,
    read_negative,
    resample_poses,
    standing_voxels,
    swept_corridor,
    swept_voxels,
)


def _grid_keys(lo, hi):
    idx = np.stack(np.meshgrid(*[np.arange(a, b) for a, b in zip(lo, hi)], indexing="ij"), -1).reshape(-1, 3)
    return pack_voxel_keys(idx)


def _expected_swept(keys, cfg, xs, yaw):
    """Brute force: voxels whose centre is in the body box at one of many poses along the segment."""
    c = voxel_centres(keys, cfg.voxel_size).astype(np.float64)
    inside = np.zeros(len(keys), dtype=bool)
    for x in xs:
        T = planar_transform(x, 0.0, yaw)
        p = (c - T[:3, 3]) @ T[:3, :3]
        inside |= ((np.abs(p[:, 0] - cfg.body_x_offset) <= cfg.body_length / 2) & (np.abs(p[:, 1]) <= cfg.body_width / 2)
                   & (p[:, 2] >= cfg.body_z_min) & (p[:, 2] <= cfg.body_z_max))
    return np.sort(keys[inside])


def test_swept_voxels_are_exactly_the_voxels_inside_the_body():
    cfg = MaskConfig(voxel_size=0.1, body_length=0.6, body_width=0.4, body_z_min=0.05, body_z_max=0.5, sweep_step=0.01)
    keys = _grid_keys((-10, -10, -2), (30, 10, 10))
    # straight drive along +x from 0 to 1.5 m; poses only every 0.5 m, resampled inside
    poses = np.stack([planar_transform(x, 0.0, 0.0) for x in (0.0, 0.5, 1.0, 1.5)])
    got = swept_voxels(keys, poses, cfg)
    want = _expected_swept(keys, cfg, np.arange(0.0, 1.5 + 1e-9, 0.01), 0.0)
    assert got.tolist() == want.tolist()
    idx = (voxel_centres(got, 0.1))
    # x from -0.3 to 1.8, |y| <= 0.2, z in [0.05, 0.5]: centres -0.25..1.75, -0.15..0.15, 0.05..0.45
    assert idx[:, 0].min() == np.float32(-0.25) and idx[:, 0].max() == np.float32(1.75)
    assert np.abs(idx[:, 1]).max() <= 0.2 and idx[:, 2].min() >= 0.05 and idx[:, 2].max() <= 0.5
    assert len(got) == 21 * 4 * 5


def test_swept_voxels_follow_the_heading():
    cfg = MaskConfig(voxel_size=0.1, body_length=0.8, body_width=0.2, body_z_min=0.0, body_z_max=0.3, sweep_step=0.02)
    keys = _grid_keys((-10, -10, 0), (10, 10, 4))
    poses = np.stack([planar_transform(0.0, 0.0, np.pi / 2)])  # facing +y: the long side is along y
    got = voxel_centres(swept_voxels(keys, poses, cfg), 0.1)
    assert np.abs(got[:, 0]).max() < 0.1 and np.abs(got[:, 1]).max() > 0.3


def test_resample_poses_bounds_the_step():
    poses = np.stack([planar_transform(0, 0, 0), planar_transform(1.0, 0, 0.5)])
    out = resample_poses(poses, 0.1)
    steps = np.linalg.norm(np.diff(out[:, :3, 3], axis=0), axis=1)
    assert len(out) == 11 and steps.max() <= 0.1 + 1e-9
    np.testing.assert_allclose(out[-1], poses[-1], atol=1e-9)


def _corridor_recording(root, n=6):
    """A camera at 0.5 m height looking along +x at a curtain at x = 2 m; the robot drives through it."""
    cam = PinholeCamera(20.0, 20.0, 15.5, 11.5, 32, 24)
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = R_BODY_OPTICAL
    T_base_cam[:3, 3] = (0.0, 0.0, 0.5)
    with RecordingWriter(root, cam, T_base_cam, source="test") as w:
        for i in range(n):
            x = 0.1 * i
            T_map_base = planar_transform(x, 0.0, 0.0)
            depth = np.full((24, 32), 2.0 - x, dtype=np.float32)  # fronto-parallel curtain at x = 2 m
            gt_trav = np.zeros((24, 32), np.uint8)
            u = np.arange(32)
            y_left = -(u - cam.cx) / cam.fx * (2.0 - x)
            gt_trav[:, np.abs(y_left) < 0.5] = 1  # the curtain is traversable plant within |y| < 0.5
            w.add(RecordedFrame(0.1 * i, np.zeros((24, 32, 3), np.uint8), depth, T_map_base @ T_base_cam, T_map_base),
                  gt_class=np.zeros((24, 32), np.uint8), gt_trav=gt_trav)
    return cam, T_base_cam


def test_masks_label_the_traversed_part_of_the_curtain(tmp_path):
    _corridor_recording(tmp_path / "rec")
    # the body sweeps x in [-0.3, 2.8] (the trajectory ends 2.5 m along x) only with a long trajectory
    with open(tmp_path / "traj.txt", "w") as f:
        for i, x in enumerate(np.linspace(0.0, 2.5, 26)):
            f.write(f"{0.1 * i * 0.2:.3f} {x:.3f} 0 0 0 0 0 1\n")
    cfg = MaskConfig(voxel_size=0.05, body_length=0.6, body_width=0.5, body_z_min=0.05, body_z_max=1.0, map_pixel_stride=1)
    make_masks(tmp_path / "rec", cfg, tmp_path / "masks", trajectory=tmp_path / "traj.txt", show=False)
    mask = read_mask(tmp_path / "masks", 0)
    # pixel rays: y_left = -(u - cx)/fx * 2, height = 0.5 - (v - cy)/fy * 2
    u, v = np.meshgrid(np.arange(32), np.arange(24))
    y = -(u - 15.5) / 20.0 * 2.0
    z = 0.5 - (v - 11.5) / 20.0 * 2.0
    inside = (np.abs(y) < 0.2) & (z > 0.1) & (z < 0.95)
    outside = (np.abs(y) > 0.3) | (z < 0.0) | (z > 1.1)
    assert mask[inside].all() and not mask[outside].any()
    ev = evaluate_masks(tmp_path / "rec", tmp_path / "masks")
    assert ev["precision"] == 1.0 and 0.0 < ev["coverage"] < 1.0


def test_frame_mask_depth_test_hides_occluded_voxels():
    cam = PinholeCamera(10.0, 10.0, 3.5, 3.5, 8, 8)
    cfg = MaskConfig(voxel_size=0.1)
    T = np.eye(4)  # camera = map frame
    far = np.full((8, 8), 3.0, np.float32)
    traversed = np.sort(np.unique(pack_voxel_keys(np.floor(np.array([[x, y, 3.0] for x in np.arange(-2, 2, 0.05)
                                                                       for y in np.arange(-2, 2, 0.05)]) / 0.1).astype(np.int64))))
    assert frame_mask(cam, far, T, traversed, cfg).all()
    near = far.copy()
    near[:, :4] = 1.0  # an obstacle in front of the left half
    m = frame_mask(cam, near, T, traversed, cfg)
    assert not m[:, :4].any() and m[:, 4:].all()


def _column(x, y, z_range):
    return [(x, y, z) for z in z_range]


def test_standing_voxels_follow_the_maps_safety_net_rule():
    # 5 cm voxels: the default band 0.1-0.3 m is z cells 2..5 and the foot needs 20 points.
    stem = _column(10, 0, range(0, 30))  # from the floor to 1.5 m, a foot of 30 points
    leaf = _column(12, 0, range(6, 20))  # hangs from above: nothing in the band
    footless = _column(14, 0, range(0, 10))  # fills the band, but only 5 foot points
    gap = [k for k in _column(16, 0, range(0, 10)) if k[2] != 4]  # foot, one band cell empty
    crossed = _column(18, 0, range(0, 30))  # stands; the body swept its cells 5..19
    keys_idx = np.array(stem + leaf + footless + gap + crossed, dtype=np.int64)
    order = np.argsort(pack_voxel_keys(keys_idx))
    keys = pack_voxel_keys(keys_idx)[order]
    foot = np.zeros(len(keys_idx), np.int64)
    z = keys_idx[:, 2]
    foot[(keys_idx[:, 0] == 10) & (z == 1)] = 30
    foot[(keys_idx[:, 0] == 14) & (z == 1)] = 5
    foot[(keys_idx[:, 0] == 16) & (z == 1)] = 25
    foot[(keys_idx[:, 0] == 18) & (z == 1)] = 40
    foot = foot[order]
    traversed = np.sort(pack_voxel_keys(np.array(_column(18, 0, range(5, 20)), dtype=np.int64)))
    got = standing_voxels(keys, foot, traversed, 0.05)
    want = np.sort(pack_voxel_keys(np.array(stem + [k for k in crossed if not 5 <= k[2] < 20], dtype=np.int64)))
    assert got.tolist() == want.tolist()
    assert standing_voxels(keys[:0], foot[:0], traversed, 0.05).size == 0


def _wall_recording(root):
    """A camera at 0.3 m height drives along +x from 0 to 2.5 m through a wall of plant at x = 2 m,
    traversable within |y| < 0.5; it sees the wall from 2 m to 1 m away (a nearer wall is out of view)."""
    cam = PinholeCamera(80.0, 80.0, 63.5, 47.5, 128, 96)
    T_base_cam = np.eye(4)
    T_base_cam[:3, :3] = R_BODY_OPTICAL
    T_base_cam[:3, 3] = (0.0, 0.0, 0.3)
    u = np.arange(128)
    with RecordingWriter(root, cam, T_base_cam, source="test") as w:
        for i in range(26):
            x = 0.1 * i
            T_map_base = planar_transform(x, 0.0, 0.0)
            d = 2.0 - x if x < 1.05 else 0.0
            depth = np.full((96, 128), d, dtype=np.float32)
            gt_trav = np.zeros((96, 128), np.uint8)
            gt_trav[:, np.abs(-(u - cam.cx) / cam.fx * d) < 0.5] = 1
            w.add(RecordedFrame(0.1 * i, np.zeros((96, 128, 3), np.uint8), depth, T_map_base @ T_base_cam, T_map_base),
                  gt_class=np.full((96, 128), PLANT, np.uint8), gt_trav=gt_trav)
    return cam


def test_make_masks_writes_negatives_where_the_wall_stands_and_the_body_never_went(tmp_path):
    _wall_recording(tmp_path / "rec")
    cfg = MaskConfig(voxel_size=0.05, body_length=0.6, body_width=0.5, body_z_min=0.05, body_z_max=1.0)
    result = make_masks(tmp_path / "rec", cfg, tmp_path / "masks", show=False)
    assert result.num_standing_voxels > 0 and 0 < result.negative_fraction < 1
    mask, negative = read_mask(tmp_path / "masks", 0), read_negative(tmp_path / "masks", 0)
    u, v = np.meshgrid(np.arange(128), np.arange(96))
    y = -(u - 63.5) / 80.0 * 2.0
    z = 0.3 - (v - 47.5) / 80.0 * 2.0
    assert not (mask & negative).any()
    beside = (np.abs(y) > 0.35) & (np.abs(y) < 1.0)  # the wall beside the corridor, seen in every frame up to 1 m
    assert negative[beside].all()  # stands: every pixel of it
    assert not negative[np.abs(y) > 1.45].any()  # its ends, seen in the first frames only: too few foot points
    swept = (np.abs(y) < 0.2) & (z > 0.1) & (z < 0.95)
    assert mask[swept].all() and not negative[swept].any()
    assert negative[(np.abs(y) < 0.2) & (z > 1.1)].all()  # above the body: the same column, never swept
    ev = evaluate_negatives(tmp_path / "rec", tmp_path / "masks")
    assert 0.5 < ev["coverage"] < 1.0 and ev["plant_share"] == 1.0  # the non-traversable pixels: |y| >= 0.5
    assert 0.0 < ev["precision"] < 1.0 and 0.0 < ev["traversable_hit"] < 1.0


def test_read_negative_names_the_remedy_for_old_mask_folders(tmp_path):
    _corridor_recording(tmp_path / "rec", n=2)
    make_masks(tmp_path / "rec", MaskConfig(voxel_size=0.05), tmp_path / "masks", show=False)
    import shutil

    shutil.rmtree(tmp_path / "masks" / NEGATIVE_DIR)
    with pytest.raises(RecordingError, match="make-masks.*tem.negatives: none"):
        read_negative(tmp_path / "masks", 0)


def test_swept_corridor_is_the_footprint_union_between_the_body_heights():
    cfg = MaskConfig(body_length=0.6, body_width=0.4, body_z_min=0.05, body_z_max=0.5, sweep_step=0.01)
    # along +x from 0 to 1 m, then a quarter turn on the spot at x = 1 m (poses every 0.5 m, resampled)
    poses = np.stack([planar_transform(0.0, 0.0, 0.0), planar_transform(0.5, 0.0, 0.0), planar_transform(1.0, 0.0, 0.0),
                      planar_transform(1.0, 0.0, np.pi / 2)])
    corridor = swept_corridor(poses, cfg)
    assert corridor.resolution == 0.01 and (corridor.z_min, corridor.z_max) == (0.05, 0.5)
    pts = np.array([
        [-0.28, 0.18, 0.3],   # inside the first footprint, near its corner
        [0.7, -0.19, 0.06],   # along the straight part, just above the lower face
        [1.0, 0.28, 0.3],     # beside x = 1 m: only the turned footprint (0.6 m along y) reaches it
        [1.18, 0.18, 0.3],    # a corner of the footprint in between the two headings
        [0.7, 0.0, 0.03],     # below the body's lower face
        [0.7, 0.0, 0.52],     # above its upper face
        [-0.32, 0.0, 0.3],    # behind the first footprint
        [0.5, 0.22, 0.3],     # beside the straight part
        [1.0, 0.32, 0.3],     # beyond the turned footprint's end
        [5.0, 5.0, 0.3],      # off the raster
    ])
    assert corridor.contains(pts).tolist() == [True] * 4 + [False] * 6


def test_swept_corridor_raster_is_bounded_for_long_drives():
    from trav_nav.training import masks

    poses = np.stack([planar_transform(0.0, 0.0, 0.0), planar_transform(400.0, 300.0, 0.6)])
    corridor = swept_corridor(poses, MaskConfig(sweep_step=1.0))
    assert corridor.grid.size <= 1.01 * masks.CORRIDOR_MAX_CELLS and corridor.resolution > 0.05
    assert corridor.contains(np.array([[200.0, 150.0, 0.5]])).tolist() == [True]


def test_evaluate_masks_measures_the_swept_corridor(tmp_path):
    cam = _wall_recording(tmp_path / "rec")
    cfg = MaskConfig(voxel_size=0.05, body_length=0.6, body_width=0.5, body_z_min=0.05, body_z_max=1.0)
    make_masks(tmp_path / "rec", cfg, tmp_path / "masks", show=False)
    # the wall at x = 2 m is in the corridor where |y| <= 0.25 and 0.05 <= z <= 1.0 (the drive ends at 2.5 m)
    u, v = np.meshgrid(np.arange(128), np.arange(96))
    inner = outer = hits_inner = hits_outer = 0
    for i in range(11):  # frames that see the wall: 2.0 m .. 1.0 m away
        d = 2.0 - 0.1 * i
        y = -(u - cam.cx) / cam.fx * d
        z = 0.3 - (v - cam.cy) / cam.fy * d
        trav = np.abs(y) < 0.5
        band = (z >= 0.05) & (z <= 1.0)
        sure = trav & band & (np.abs(y) < 0.24)
        maybe = trav & band & (np.abs(y) < 0.26)
        mask = read_mask(tmp_path / "masks", i).astype(bool)
        inner, outer = inner + sure.sum(), outer + maybe.sum()
        hits_inner, hits_outer = hits_inner + (mask & sure).sum(), hits_outer + (mask & maybe).sum()
    ev = evaluate_masks(tmp_path / "rec", tmp_path / "masks")
    gt = ev["gt_traversable_pixels"]  # every frame's, also those beyond the wall (no depth there)
    assert inner <= ev["corridor_traversable_pixels"] <= outer
    assert inner / gt <= ev["corridor_share"] <= outer / gt
    assert hits_inner / outer <= ev["corridor_coverage"] <= hits_outer / inner
    assert 0.8 < ev["corridor_coverage"] < 1.0 and ev["coverage"] < 0.5 * ev["corridor_coverage"]
    assert ev["corridor_mask_share"] > 0.9
    (tmp_path / "masks" / "masks.json").unlink()  # masks of other origin: the corridor is unknown
    ev2 = evaluate_masks(tmp_path / "rec", tmp_path / "masks")
    assert np.isnan(ev2["corridor_coverage"]) and ev2["corridor_traversable_pixels"] == -1
    assert ev2["coverage"] == ev["coverage"]
