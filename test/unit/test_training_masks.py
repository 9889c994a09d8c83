import numpy as np

from trav_nav.base.camera import PinholeCamera
from trav_nav.base.geometry import R_BODY_OPTICAL, pack_voxel_keys, planar_transform, voxel_centres
from trav_nav.data.recording import RecordedFrame, RecordingWriter
from trav_nav.training.masks import MaskConfig, evaluate_masks, frame_mask, make_masks, read_mask, resample_poses, swept_voxels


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
