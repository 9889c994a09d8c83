"""The semantic voxel map: Bayes fusion, staleness, the obstacle / clearing split, centroids."""

import numpy as np
import pytest

from trav_nav.base.classes import ARTIFICIAL, GROUND, PLANT, TRAVERSABLE_PLANT_COLOUR
from trav_nav.base.geometry import voxel_keys
from trav_nav.mapping import Observation, VoxelMap, VoxelMapConfig
from trav_nav.mapping import voxel_map as voxel_map_module

#: P(z | l) indexed [l, z].
CLASS_LIK = np.array([[0.8, 0.1, 0.1], [0.2, 0.7, 0.1], [0.1, 0.2, 0.7]])
#: P(bin | tau) indexed [tau, bin]: tau=0 uniform, tau=1 increasing with the bin.
TRAV_LIK = np.stack([np.full(20, 0.05), np.arange(1, 21) / np.arange(1, 21).sum()])


def exact_config(**kwargs) -> VoxelMapConfig:
    """A config whose clamps do not touch the hand-computed numbers."""
    kwargs.setdefault("likelihood_floor", 0.0)
    kwargs.setdefault("min_probability", 1e-12)
    return VoxelMapConfig(**kwargs)


def obs(points, labels, trav, origin=(0.0, 0.0, 0.0)) -> Observation:
    return Observation(np.asarray(points, np.float32).reshape(-1, 3), np.asarray(labels, np.uint8), np.asarray(trav, np.float32), origin)


def voxel_of(snapshot, point, size=0.1) -> int:
    key = voxel_keys(np.asarray([point]), size)[0]
    i = int(np.searchsorted(snapshot.keys, key))
    assert i < len(snapshot) and snapshot.keys[i] == key, f"no voxel at {point}"
    return i


def test_class_bayes_update_matches_hand_computed_posterior():
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    p = [0.05, 0.05, 0.05]
    m.integrate(obs([p], [PLANT], [0.5]))
    s = m.snapshot()
    # uniform prior * P(z=0 | l) = [0.8, 0.2, 0.1] / 1.1
    np.testing.assert_allclose(s.class_probs[0], [0.8 / 1.1, 0.2 / 1.1, 0.1 / 1.1], rtol=1e-6)
    m.integrate(obs([p], [ARTIFICIAL], [0.5]))
    s = m.snapshot()
    # [0.8 * 0.1, 0.2 * 0.7, 0.1 * 0.2] / 0.24 = [1/3, 7/12, 1/12]
    np.testing.assert_allclose(s.class_probs[0], [1 / 3, 7 / 12, 1 / 12], rtol=1e-6)
    assert s.labels[0] == ARTIFICIAL


def test_class_observation_is_the_histogram_mode_with_ties_to_the_lower_class():
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    # voxel A: labels plant, ground, ground -> observation ground; voxel B: tie plant/artificial -> plant.
    a, b = [0.05, 0.05, 0.05], [1.05, 0.05, 0.05]
    m.integrate(obs([a, a, a, b, b], [PLANT, GROUND, GROUND, ARTIFICIAL, PLANT], [0.5] * 5))
    s = m.snapshot()
    lik_ground = CLASS_LIK[:, GROUND] / CLASS_LIK[:, GROUND].sum()
    lik_plant = CLASS_LIK[:, PLANT] / CLASS_LIK[:, PLANT].sum()
    np.testing.assert_allclose(s.class_probs[voxel_of(s, a)], lik_ground, rtol=1e-6)
    np.testing.assert_allclose(s.class_probs[voxel_of(s, b)], lik_plant, rtol=1e-6)


def test_traversability_bayes_update_uses_the_mean_and_the_bin_table():
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    p = [0.05, 0.05, 0.05]
    m.integrate(obs([p, p], [PLANT, PLANT], [0.8, 0.92]))  # mean 0.86 -> bin 17
    l0, l1 = TRAV_LIK[0], TRAV_LIK[1]
    expected = l1[17] / (l1[17] + l0[17])
    assert m.snapshot().p_traversable[0] == pytest.approx(expected, rel=1e-6)
    m.integrate(obs([p], [PLANT], [0.12]))  # bin 2
    expected = l1[17] * l1[2] / (l1[17] * l1[2] + l0[17] * l0[2])
    assert m.snapshot().p_traversable[0] == pytest.approx(expected, rel=1e-6)
    m.integrate(obs([p], [PLANT], [1.0]))  # 1.0 falls into the last bin (19)
    expected = l1[17] * l1[2] * l1[19] / (l1[17] * l1[2] * l1[19] + l0[17] * l0[2] * l0[19])
    assert m.snapshot().p_traversable[0] == pytest.approx(expected, rel=1e-6)


def test_posteriors_are_clamped_so_a_voxel_can_change_its_mind():
    cfg = VoxelMapConfig(min_probability=1e-3)
    m = VoxelMap(cfg, CLASS_LIK, TRAV_LIK)
    p = [0.05, 0.05, 0.05]
    for _ in range(200):
        m.integrate(obs([p], [PLANT], [0.99]))
    s = m.snapshot()
    assert s.class_probs[0].min() >= 0.9e-3
    assert s.p_traversable[0] <= 1 - 0.9e-3
    flipped_after = None
    for i in range(20):
        m.integrate(obs([p], [ARTIFICIAL], [0.01]))
        if m.snapshot().labels[0] == ARTIFICIAL:
            flipped_after = i + 1
            break
    assert flipped_after is not None and flipped_after <= 10


def test_likelihood_floor_keeps_impossible_observations_finite():
    lik = np.eye(3)
    m = VoxelMap(VoxelMapConfig(likelihood_floor=1e-3), lik, TRAV_LIK)
    p = [0.05, 0.05, 0.05]
    m.integrate(obs([p], [PLANT], [0.5]))
    m.integrate(obs([p], [GROUND], [0.5]))
    probs = m.snapshot().class_probs[0]
    assert np.all(np.isfinite(probs)) and probs.sum() == pytest.approx(1.0, abs=1e-5)


def test_stale_voxels_are_removed_after_n_unobserved_frames():
    m = VoxelMap(exact_config(stale_frames=10), CLASS_LIK, TRAV_LIK)
    a, b = [0.05, 0.05, 0.05], [2.05, 0.05, 0.05]
    m.integrate(obs([a, b], [PLANT, PLANT], [0.5, 0.5]))
    for _ in range(9):  # frames 1..9 see only b; an empty frame counts too
        m.integrate(obs([b], [PLANT], [0.5]))
    assert len(m) == 2
    r = m.integrate(Observation.empty())  # the 10th consecutive frame without a
    assert r.num_removed_voxels == 1 and len(m) == 1
    assert m.snapshot().keys[0] == voxel_keys(np.asarray([b]), 0.1)[0]
    # b was last seen 1 frame ago: it survives 8 more empty frames, then goes too
    for _ in range(8):
        m.integrate(Observation.empty())
    assert len(m) == 1
    m.integrate(Observation.empty())
    assert len(m) == 0


def test_reobserved_voxel_restarts_its_stale_count():
    m = VoxelMap(exact_config(stale_frames=3), CLASS_LIK, TRAV_LIK)
    a = [0.05, 0.05, 0.05]
    m.integrate(obs([a], [PLANT], [0.5]))
    m.integrate(Observation.empty())
    m.integrate(Observation.empty())
    m.integrate(obs([a], [PLANT], [0.5]))
    m.integrate(Observation.empty())
    m.integrate(Observation.empty())
    assert len(m) == 1
    m.integrate(Observation.empty())
    assert len(m) == 0


def test_obstacle_and_clearing_split():
    cfg = exact_config(threshold=0.75)
    m = VoxelMap(cfg, CLASS_LIK, TRAV_LIK)
    trav_plant, stem, post, ground = [0.05, 0.05, 1.05], [1.05, 0.05, 0.55], [2.05, 0.05, 0.55], [3.05, 0.05, 0.05]
    for _ in range(3):
        m.integrate(obs([trav_plant, stem, post, ground], [PLANT, PLANT, ARTIFICIAL, GROUND], [0.99, 0.02, 0.99, 0.99]))
    s = m.snapshot()
    i_leaf, i_stem, i_post, i_ground = (voxel_of(s, p) for p in (trav_plant, stem, post, ground))
    assert s.p_traversable[i_leaf] > 0.75 and s.p_traversable[i_post] > 0.75
    assert s.free.tolist() == [i == i_leaf for i in range(4)]
    # Obstacles: everything but the traversable plant (a traversable-looking post stays an obstacle).
    assert sorted(np.flatnonzero(s.obstacle)) == sorted([i_stem, i_post, i_ground])
    # Clearing: traversable plant and ground.
    assert sorted(np.flatnonzero(s.clearing)) == sorted([i_leaf, i_ground])
    np.testing.assert_allclose(s.obstacle_points, s.centroids[s.obstacle])
    rgb = s.colours()
    assert tuple(rgb[i_leaf]) == TRAVERSABLE_PLANT_COLOUR
    assert tuple(rgb[i_stem]) == (0, 0, 255) and tuple(rgb[i_post]) == (255, 0, 0) and tuple(rgb[i_ground]) == (255, 255, 0)


def test_threshold_decides_free_plant():
    p = [0.05, 0.05, 1.05]
    for threshold, free in ((0.5, True), (0.99, False)):
        m = VoxelMap(exact_config(threshold=threshold), CLASS_LIK, TRAV_LIK)
        m.integrate(obs([p], [PLANT], [0.9]))  # P(trav) = l1[18] / (l1[18] + 0.05) ~ 0.64
        assert bool(m.snapshot().free[0]) is free


def test_geometry_only_mode_makes_every_voxel_an_obstacle_and_a_clearing_point():
    m = VoxelMap(exact_config(geometry_only=True), CLASS_LIK, TRAV_LIK)
    pts = [[0.05, 0.05, 1.05], [1.05, 0.05, 0.55], [3.05, 0.05, 0.05]]
    for _ in range(3):
        m.integrate(obs(pts, [PLANT, ARTIFICIAL, GROUND], [0.99, 0.99, 0.99]))
    s = m.snapshot()
    assert s.obstacle.all() and s.clearing.all() and not s.free.any()
    assert s.obstacle_points.shape == (3, 3)
    assert s.labels.tolist() == [PLANT, ARTIFICIAL, GROUND]  # classes still fused for display


def test_centroid_is_the_mean_of_all_points_ever_seen():
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    m.integrate(obs([[0.01, 0.02, 0.03], [0.03, 0.02, 0.01]], [PLANT, PLANT], [0.5, 0.5]))
    m.integrate(obs([[0.08, 0.08, 0.08]], [PLANT], [0.5]))
    s = m.snapshot()
    assert len(s) == 1 and s.num_points[0] == 3
    np.testing.assert_allclose(s.centroids[0], [0.04, 0.04, 0.04], atol=1e-6)


def test_negative_coordinates_floor_into_the_right_voxel():
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    m.integrate(obs([[-0.05, -0.05, -0.05], [0.05, 0.05, 0.05]], [PLANT, GROUND], [0.5, 0.5]))
    assert len(m) == 2


def test_ground_labels_above_the_floor_band_cast_no_class_vote():
    cfg = exact_config(ground_max_height=0.2)
    m = VoxelMap(cfg, CLASS_LIK, TRAV_LIK)
    # a voxel high up seen as ground (leaf edges against the floor): no class evidence
    m.integrate(obs([[0.05, 0.05, 0.55]] * 3, [GROUND] * 3, [0.5] * 3))
    # a floor voxel seen as ground: ground evidence as before
    m.integrate(obs([[0.05, 0.05, 0.05]] * 3 + [[0.05, 0.05, 0.55]], [GROUND] * 3 + [GROUND], [0.5] * 4))
    s = m.snapshot()
    high, floor = (0, 1) if s.centroids[0, 2] > 0.3 else (1, 0)
    np.testing.assert_allclose(s.class_probs[high], np.full(3, 1 / 3), rtol=1e-6)  # never voted
    assert s.num_points[high] == 4  # the points still count for the centroid and traversability
    assert s.labels[floor] == GROUND
    # a high voxel that also sees plant pixels follows them
    m.integrate(obs([[0.05, 0.05, 0.55]] * 3, [PLANT, GROUND, GROUND], [0.5] * 3))
    s = m.snapshot()
    assert s.labels[np.argmax(s.centroids[:, 2])] == PLANT
    # inf restores the paper's fusion: every label votes
    m = VoxelMap(exact_config(ground_max_height=float("inf")), CLASS_LIK, TRAV_LIK)
    m.integrate(obs([[0.05, 0.05, 0.55]] * 3, [GROUND] * 3, [0.5] * 3))
    assert m.snapshot().labels[0] == GROUND
    with pytest.raises(ValueError, match="ground_max_height"):
        VoxelMapConfig(ground_max_height=0.0)


def naive_fusion(frames, cfg, class_lik, trav_lik):
    """Per-voxel Python reference of the paper's update (probabilities, not log-probabilities),
    plus the ground-height check: ground points above ``ground_max_height`` do not vote."""
    state = {}
    for f, (points, labels, trav) in enumerate(frames):
        keys = voxel_keys(points, cfg.voxel_size)
        votes = (labels != GROUND) | (points[:, 2] <= cfg.ground_max_height)
        for key in np.unique(keys):
            sel = keys == key
            hist = np.bincount(labels[sel & votes], minlength=cfg.num_classes)
            b = min(int(trav[sel].mean() * cfg.trav_bins), cfg.trav_bins - 1)
            prior, p_trav, xyz, n, _ = state.get(key, (np.full(cfg.num_classes, 1 / cfg.num_classes), 0.5, np.zeros(3), 0, f))
            post = prior
            if hist.any():
                post = prior * class_lik[:, int(np.argmax(hist))]
                post /= post.sum()
            t1, t0 = p_trav * trav_lik[1, b], (1 - p_trav) * trav_lik[0, b]
            state[key] = (post, t1 / (t1 + t0), xyz + points[sel].astype(np.float64).sum(0), n + int(sel.sum()), f)
        for key in [k for k, v in state.items() if f - v[4] >= cfg.stale_frames]:
            del state[key]
    return state


@pytest.mark.parametrize("dense", [True, False])
def test_vectorised_map_matches_a_per_voxel_reference(dense, monkeypatch):
    if not dense:
        monkeypatch.setattr(voxel_map_module, "_DENSE_BINNING_MAX_CELLS", 0)
    rng = np.random.default_rng(3)
    cfg = exact_config(stale_frames=3)
    frames = []
    for f in range(8):
        centre = np.array([0.1 * f, -0.05 * f, 0.0])
        points = (centre + rng.uniform(-0.35, 0.35, size=(300, 3))).astype(np.float32)
        frames.append((points, rng.integers(0, 3, 300).astype(np.uint8), rng.random(300).astype(np.float32)))
    m = VoxelMap(cfg, CLASS_LIK, TRAV_LIK)
    for points, labels, trav in frames:
        m.integrate(obs(points, labels, trav))
        assert np.all(np.diff(m.snapshot().keys) > 0), "keys must stay sorted and unique"
    ref = naive_fusion(frames, cfg, CLASS_LIK, TRAV_LIK)
    s = m.snapshot()
    assert sorted(ref) == s.keys.tolist()
    for i, key in enumerate(s.keys.tolist()):
        post, p_trav, xyz, n, _ = ref[key]
        np.testing.assert_allclose(s.class_probs[i], post, rtol=1e-5)
        assert s.p_traversable[i] == pytest.approx(p_trav, rel=1e-5)
        assert s.num_points[i] == n
        np.testing.assert_allclose(s.centroids[i], xyz / n, atol=1e-5)


def test_reset_forgets_everything():
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    m.integrate(obs([[0.05, 0.05, 0.05]], [PLANT], [0.5]))
    m.reset()
    assert len(m) == 0 and m.frame == 0 and len(m.snapshot()) == 0
    assert m.snapshot().obstacle_points.shape == (0, 3)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="class_likelihood"):
        VoxelMap(VoxelMapConfig(), np.ones((2, 2)), TRAV_LIK)
    with pytest.raises(ValueError, match="trav_likelihood"):
        VoxelMap(VoxelMapConfig(), CLASS_LIK, np.ones((2, 10)))
    with pytest.raises(ValueError, match="stale_frames"):
        VoxelMapConfig(stale_frames=0)
    m = VoxelMap(VoxelMapConfig(), CLASS_LIK, TRAV_LIK)
    with pytest.raises(ValueError, match="num_classes"):
        m.integrate(obs([[0.0, 0.0, 0.0]], [7], [0.5]))
    with pytest.raises(ValueError, match="disagree"):
        Observation(np.zeros((2, 3), np.float32), np.zeros(1, np.uint8), np.zeros(2, np.float32), np.zeros(3))


# ------------------------------------------------------------------ the standing-column safety net
def _column(x, y, z_from, z_to, step=0.1):
    """Points at the voxel centres of one column from z_from to z_to (inclusive) [m]."""
    return [[x, y, z] for z in np.arange(z_from, z_to + 1e-6, step)]


def _foot(x, y, n=20):
    """``n`` points of an object's foot: between the floor's noise and the band (0.04-0.1 m);
    20 = ``standing_foot_points``."""
    return [[x, y, 0.06]] * n


def _floor(xs, ys):
    return [[x, y, 0.005] for x in xs for y in ys]


def _traversable_plant_everywhere(points):
    """The bundle that the issue met: everything is plant with traversability 1."""
    return obs(points, [PLANT] * len(points), [1.0] * len(points))


def test_a_floor_standing_column_stays_an_obstacle_while_a_hanging_leaf_is_freed():
    floor = _floor((0.05, 0.15, 0.25, 0.35), (0.05, 0.15))
    post = _column(0.05, 0.05, 0.15, 1.45)  # stands on the floor: its foot is seen ...
    foot = _foot(0.05, 0.05, 7)  # ... 7 points per frame: 21 >= standing_foot_points after 3 frames
    leaf = _column(0.25, 0.05, 0.35, 0.75)  # hangs from 0.3 m: the band 0.1-0.3 under it is empty
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    for _ in range(3):
        m.integrate(_traversable_plant_everywhere(floor + post + foot + leaf))
    s = m.snapshot()
    post_i = [voxel_of(s, p) for p in post]
    leaf_i = [voxel_of(s, p) for p in leaf]
    assert s.standing[post_i].all() and s.obstacle[post_i].all() and not s.free[post_i].any()
    assert not s.clearing[post_i].any()  # a standing voxel never clears the costmap either
    assert s.free[leaf_i].all() and not s.standing[leaf_i].any()
    # The floor voxel under the post is part of its column (and an obstacle, as every non-free voxel).
    assert s.standing[voxel_of(s, [0.05, 0.05, 0.05])]
    assert not s.standing[voxel_of(s, [0.35, 0.05, 0.05])]


def test_the_net_off_frees_the_post_as_the_paper_does():
    post = _column(0.05, 0.05, 0.15, 1.45) + _foot(0.05, 0.05)
    m = VoxelMap(exact_config(standing_net=False), CLASS_LIK, TRAV_LIK)
    for _ in range(3):
        m.integrate(_traversable_plant_everywhere(post))
    s = m.snapshot()
    assert s.free.all() and not s.standing.any()


def test_a_column_stands_only_with_a_foot_and_every_band_cell_filled():
    # 0.1-0.3 m is the cells z = 1 and 2.
    low_leaf = _column(0.05, 0.05, 0.25, 0.65)  # reaches down to 0.2 m: cell 1 empty
    tip_in_band = _column(1.05, 0.05, 0.15, 0.65)  # fills the band, but its tip hangs 0.1 m over the floor: no foot
    touching = _column(2.05, 0.05, 0.15, 0.65) + _foot(2.05, 0.05)  # hangs down to the floor: stands (the net's cost)
    short_box = _column(3.05, 0.05, 0.15, 0.25) + _foot(3.05, 0.05)  # a 0.3 m bucket: exactly fills the band
    few_feet = _column(4.05, 0.05, 0.15, 0.65) + _foot(4.05, 0.05, 19)  # 19 foot points < standing_foot_points 20
    floor = _floor((0.05, 1.05, 2.05, 3.05, 4.05), (0.05,))  # floor points (z ~ 0) are no foot
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    m.integrate(_traversable_plant_everywhere(low_leaf + tip_in_band + touching + short_box + few_feet + floor))
    s = m.snapshot()
    def stands(points):
        return s.standing[[voxel_of(s, p) for p in points]]
    assert not stands(low_leaf).any() and not stands(tip_in_band).any() and not stands(few_feet).any()
    assert stands(touching).all() and stands(short_box).all()
    # A wider band (up to 0.5 m) needs cells 1-4: the bucket no longer stands, the touching leaf still does.
    m = VoxelMap(exact_config(standing_max_height=0.5), CLASS_LIK, TRAV_LIK)
    m.integrate(_traversable_plant_everywhere(touching + short_box))
    s = m.snapshot()
    assert stands(touching).all() and not stands(short_box).any()


def test_the_foot_top_separates_a_leaf_tip_over_the_floor_from_a_foot_on_it():
    leaf = _column(0.05, 0.05, 0.15, 0.65) + [[0.05, 0.05, 0.08]] * 20  # its tip hangs down to 0.08 m
    post = _column(1.05, 0.05, 0.15, 1.45) + [[1.05, 0.05, 0.05]] * 20  # seen down to 0.05 m
    floor = _floor((0.05, 1.05), (0.05,))

    def standing(**overrides):
        m = VoxelMap(exact_config(**overrides), CLASS_LIK, TRAV_LIK)
        m.integrate(_traversable_plant_everywhere(leaf + post + floor))
        s = m.snapshot()
        return [bool(s.standing[voxel_of(s, points[0])]) for points in (leaf, post)]

    assert standing() == [True, True]  # the default foot, 0.04-0.1 m, holds both
    assert standing(standing_foot_top=0.07) == [False, True]  # the leaf's tip is no foot
    assert standing(standing_foot_height=0.06, standing_foot_top=0.1) == [True, False]


def test_standing_columns_are_found_per_column_in_negative_coordinates_too():
    from trav_nav.base.geometry import pack_voxel_keys
    from trav_nav.mapping.voxel_map import standing_columns

    idx = np.array([[-3, -2, 1], [-3, -2, 2], [-3, -2, 7], [-3, -1, 1], [0, 0, 2], [0, 0, 1], [5, -9, 0], [7, 7, 1], [7, 7, 2]])
    foot = np.array([0, 0, 0, 5, 2, 2, 9, 0, 0])
    sticky = np.array([False] * 8 + [True])
    keys = pack_voxel_keys(idx)
    order = np.argsort(keys)
    assert standing_columns(keys[order], 1, 3).tolist() == np.array([1, 1, 1, 0, 1, 1, 0, 1, 1], bool)[order].tolist()
    with_foot = standing_columns(keys[order], 1, 3, foot=foot[order], min_foot=3)
    assert with_foot.tolist() == np.array([0, 0, 0, 0, 1, 1, 0, 0, 0], bool)[order].tolist()  # the column sums its feet
    remembered = standing_columns(keys[order], 1, 3, foot=foot[order], min_foot=3, sticky=sticky[order])
    assert remembered.tolist() == np.array([0, 0, 0, 0, 1, 1, 0, 1, 1], bool)[order].tolist()
    assert standing_columns(np.zeros(0, np.int64), 1, 3).shape == (0,)


def test_standing_band_is_validated():
    with pytest.raises(ValueError, match="standing_min_height"):
        VoxelMapConfig(standing_min_height=0.3, standing_max_height=0.3)
    with pytest.raises(ValueError, match="standing_min_height"):
        VoxelMapConfig(standing_min_height=-0.1)
    with pytest.raises(ValueError, match="standing_foot_height"):
        VoxelMapConfig(standing_foot_height=0.1)
    with pytest.raises(ValueError, match="standing_foot_top"):
        VoxelMapConfig(standing_foot_height=0.05, standing_foot_top=0.05)
    # The foot ends at the band's bottom where that is lower than its own top.
    assert VoxelMapConfig().foot_band() == (0.04, 0.1)
    assert VoxelMapConfig(standing_foot_top=0.15).foot_band() == (0.04, 0.1)
    assert VoxelMapConfig(standing_min_height=0.05).foot_band() == (0.04, 0.05)
    assert VoxelMapConfig(standing_foot_top=0.07).foot_band() == (0.04, 0.07)
    with pytest.raises(ValueError, match="standing_foot_points"):
        VoxelMapConfig(standing_foot_points=0)
    assert VoxelMapConfig().standing_cells() == (1, 3)
    assert VoxelMapConfig(voxel_size=0.05, standing_min_height=0.1, standing_max_height=0.32).standing_cells() == (2, 7)


def test_a_column_seen_standing_stays_standing_when_its_foot_goes_out_of_view():
    # Close to the robot the camera sees only the post's upper part: the foot's voxels go stale
    # and are removed, the upper voxels are still observed and must stay obstacles.
    post = _column(0.05, 0.05, 0.15, 1.05) + _foot(0.05, 0.05)
    upper = [p for p in post if p[2] > 0.5]
    m = VoxelMap(exact_config(stale_frames=2), CLASS_LIK, TRAV_LIK)
    m.integrate(_traversable_plant_everywhere(post))
    for _ in range(4):
        m.integrate(_traversable_plant_everywhere(upper + [[0.05, 0.05, 1.15]]))  # and a new voxel on top
    s = m.snapshot()
    assert len(s) == len(upper) + 1  # the foot is gone
    assert s.standing.all() and not s.free.any()
    # Once every voxel of the column is gone, the memory is gone too.
    for _ in range(3):
        m.integrate(_traversable_plant_everywhere([[3.05, 0.05, 0.55]]))
    m.integrate(_traversable_plant_everywhere(upper))
    assert not m.snapshot().standing.any() and m.snapshot().free.all()


def test_the_roof_of_a_standing_crate_stands_but_a_leaf_over_the_seen_floor_does_not():
    # A crate 0.3 m tall from x = 1.0 to 1.3: its front face (column x 1.05) stands; behind it the
    # camera sees only the lid (z 0.25), nothing below. Beside the front face a leaf hangs at
    # 0.25 m over floor that was seen.
    face = _column(1.05, 0.05, 0.15, 0.25) + _foot(1.05, 0.05)
    lid = [[x, 0.05, 0.25] for x in (1.15, 1.25)]
    leaf = [[1.05, 0.15, 0.25], [1.05, 0.15, 0.35]]
    floor = _floor((1.05,), (0.15,))
    m = VoxelMap(exact_config(), CLASS_LIK, TRAV_LIK)
    m.integrate(_traversable_plant_everywhere(face + lid + leaf + floor))
    s = m.snapshot()
    assert s.standing[[voxel_of(s, p) for p in face + lid]].all()
    assert not s.standing[[voxel_of(s, p) for p in leaf]].any() and s.free[[voxel_of(s, p) for p in leaf]].all()
    # Without the roof rule only the face stands.
    m = VoxelMap(exact_config(standing_roof_rings=0), CLASS_LIK, TRAV_LIK)
    m.integrate(_traversable_plant_everywhere(face + lid + leaf + floor))
    s = m.snapshot()
    assert not s.standing[[voxel_of(s, p) for p in lid]].any()


def test_a_lid_on_a_layer_boundary_stands_with_its_crate_but_a_leaf_across_the_boundary_does_not():
    # The crate of issue 15's A5 run: 0.4 m tall, its lid's points straddle the boundary between
    # voxel layers 3 and 4 (0.38-0.42 m), so each lid column holds two voxels. Beside the front
    # face, a leaf crosses the same boundary (0.32-0.48 m), its column two voxels too, the floor
    # under it unseen.
    face = _column(1.05, 0.05, 0.15, 0.35) + [[1.05, 0.05, 0.41]] + _foot(1.05, 0.05)
    lid = [[x, 0.05, z] for x in (1.15, 1.25) for z in (0.38, 0.42)]
    leaf = [[1.05, 0.15, 0.32], [1.05, 0.15, 0.48]]
    points = face + lid + leaf

    def standing(**kwargs):
        m = VoxelMap(exact_config(**kwargs), CLASS_LIK, TRAV_LIK)
        m.integrate(_traversable_plant_everywhere(points))
        s = m.snapshot()
        return [bool(s.standing[voxel_of(s, p)]) for p in lid], [bool(s.standing[voxel_of(s, p)]) for p in leaf]

    assert standing(standing_lid_thickness=0.05) == ([True] * 4, [False, False])
    # One-voxel lids only, or lids thinner than this one's 0.04 m (the default, 0.03): the lid is freed.
    assert standing(standing_lid_thickness=0.0) == ([False] * 4, [False, False])
    assert standing() == ([False] * 4, [False, False])
    # The leaf's centroids lie 0.16 m apart: thicker than any lid.
    assert standing(standing_lid_thickness=0.09) == ([True] * 4, [False, False])


def test_lid_thickness_is_checked():
    from trav_nav.base.geometry import pack_voxel_keys
    from trav_nav.mapping.voxel_map import spread_to_roofs

    with pytest.raises(ValueError, match="standing_lid_thickness"):
        VoxelMapConfig(standing_lid_thickness=0.1)
    with pytest.raises(ValueError, match="standing_lid_thickness"):
        VoxelMapConfig(standing_lid_thickness=-0.01)
    keys = pack_voxel_keys(np.array([[0, 0, 1], [0, 0, 2], [1, 0, 2]]))
    with pytest.raises(ValueError, match="centroid_z"):
        spread_to_roofs(keys, np.array([True, True, False]), 0, 6, 1, lid_thickness=0.05)


def test_roofs_spread_one_voxel_per_ring_and_only_below_the_roof_height():
    from trav_nav.base.geometry import pack_voxel_keys
    from trav_nav.mapping.voxel_map import spread_to_roofs

    # A standing column (0, 0) with its top at z 2; a lid along +x at z 2; beside the column's side
    # (z 1) a lone voxel; a two-voxel column (a canopy) at the lid's height; a lid too high.
    idx = np.array([[0, 0, 1], [0, 0, 2], [1, 0, 2], [2, 0, 2], [3, 0, 2], [-1, 0, 1], [0, 1, 2], [0, 1, 3], [0, -1, 7]])
    keys = pack_voxel_keys(idx)
    order = np.argsort(keys)
    standing = np.array([True, True] + [False] * 7)
    def spread(rings, top=6):
        out = np.empty(len(idx), bool)
        out[order] = spread_to_roofs(keys[order], standing[order], 0, top, rings)
        return out.tolist()
    assert spread(2) == [True, True, True, True, False, False, False, False, False]
    assert spread(5) == [True, True, True, True, True, False, False, False, False]
    assert spread(5, top=8)[-1] is False  # beside the column's side, not its top
    assert spread(0) == standing.tolist()
    assert spread_to_roofs(np.zeros(0, np.int64), np.zeros(0, bool), 0, 6, 3).shape == (0,)


def test_two_voxel_lids_stand_when_thin_and_level_with_a_standing_top():
    from trav_nav.base.geometry import pack_voxel_keys
    from trav_nav.mapping.voxel_map import spread_to_roofs

    # A standing column (0, 0), z 1-3; beside it three two-voxel columns: (1, 0) z 2-3, a lid on
    # the layer boundary (centroids 0.29 / 0.31 m), and (2, 0) behind it; (0, 1) z 2-3, a leaf
    # (0.25 / 0.35 m); (-1, 0) z 3-4, thin but its top above the column's (a leaf sloping up).
    idx = np.array([[0, 0, 1], [0, 0, 2], [0, 0, 3], [1, 0, 2], [1, 0, 3], [2, 0, 2], [2, 0, 3],
                    [0, 1, 2], [0, 1, 3], [-1, 0, 3], [-1, 0, 4]])
    z = np.array([0.15, 0.25, 0.35, 0.29, 0.31, 0.29, 0.31, 0.25, 0.35, 0.39, 0.41])
    keys = pack_voxel_keys(idx)
    order = np.argsort(keys)
    standing = np.arange(len(idx)) < 3

    def spread(thickness, rings=2):
        out = np.empty(len(idx), bool)
        out[order] = spread_to_roofs(keys[order], standing[order], 0, 6, rings, z[order], thickness)
        return out[3:].tolist()

    assert spread(0.05) == [True, True, True, True, False, False, False, False]
    assert spread(0.05, rings=1) == [True, True, False, False, False, False, False, False]
    assert spread(0.01) == [False] * 8
    assert spread(0.0) == [False] * 8

