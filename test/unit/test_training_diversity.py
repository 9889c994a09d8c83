"""Diversity in training: camera effects on the crops, target views in several looks of the
house, source stand-ins in several scenes with other light and ground. Known answers on tiny inputs."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import hashlib  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import trav_nav.sim.sources as sources  # noqa: E402
from trav_nav.data.recording import Recording  # noqa: E402
from trav_nav.datagen.simdata import export_source_domain, record_random_views, source_scene_seeds, split_frames, target_look_seeds  # noqa: E402
from trav_nav.training.common import photometric_jitter  # noqa: E402
from trav_nav.training.config import TrainingConfig, config_problems, update_config  # noqa: E402


# ----------------------------------------------------------------------------- camera effects
def test_photometric_strength_zero_is_the_identity():
    imgs = np.random.default_rng(0).integers(0, 256, (3, 8, 10, 3), dtype=np.uint8)
    assert photometric_jitter(imgs, np.random.default_rng(1), 0.0) is imgs


def test_photometric_jitter_spreads_exposure_and_white_balance_as_stated():
    grey = np.full((600, 4, 4, 3), 110, dtype=np.uint8)  # flat crops: contrast has nothing to act on
    out = photometric_jitter(grey, np.random.default_rng(2), 1.0).astype(np.float64)
    assert out.shape == grey.shape and out.dtype == np.float64
    level = np.log(out.mean(axis=(1, 2)) + 1.0)  # (N, 3) per crop and channel
    # exposure log-std 0.4, white balance 0.12 per channel, gamma on top: the brightness spreads ...
    assert 0.3 < level.mean(axis=1).std() < 0.75
    # ... and the channels move apart by the white balance: log(R/G) has std 0.12 * sqrt(2) = 0.17
    assert 0.12 < (level[:, 0] - level[:, 1]).std() < 0.24
    half = photometric_jitter(grey, np.random.default_rng(2), 0.5).astype(np.float64)
    assert np.log(half.mean(axis=(1, 2, 3)) + 1.0).std() < level.mean(axis=1).std()  # weaker at half strength


def test_photometric_jitter_is_seeded_and_keeps_structure():
    rng = np.random.default_rng(3)
    img = np.zeros((2, 16, 16, 3), dtype=np.uint8)
    img[:, :, 8:] = 200  # an edge: it stays where it is
    a = photometric_jitter(img, np.random.default_rng(4), 0.6)
    b = photometric_jitter(img, np.random.default_rng(4), 0.6)
    assert np.array_equal(a, b)
    assert np.all(a[:, :, 12:].astype(int).mean(axis=(1, 2, 3)) > a[:, :, :4].astype(int).mean(axis=(1, 2, 3)) + 50)
    with pytest.raises(ValueError, match="strength"):
        photometric_jitter(img, rng, 1.5)
    with pytest.raises(ValueError, match="uint8"):
        photometric_jitter(img.astype(np.float32), rng, 0.5)


# ----------------------------------------------------------------------------- how data is split
def test_frames_split_into_blocks_and_seeds_of_looks_and_scenes():
    assert split_frames(10, 3) == [4, 3, 3] and split_frames(2, 2) == [1, 1] and sum(split_frames(400, 8)) == 400
    with pytest.raises(ValueError):
        split_frames(3, 0)
    assert target_look_seeds(1) == [None] and target_look_seeds(3) == [None, 1, 2]
    assert source_scene_seeds(5, 3) == [(5, False), (105, True), (205, True)]


def test_config_checks_the_diversity_settings():
    assert config_problems(TrainingConfig()) == []
    bad = update_config(TrainingConfig(), {"simulate": {"target_looks": 0, "source_scenes": 300},
                                           "ssm": {"fit": {"photometric": 2.0}}})
    problems = "\n".join(config_problems(bad))
    for text in ("simulate.target_looks must be at least 1", "simulate.source_scenes (300) must not exceed",
                 "ssm.fit.photometric must be in [0, 1]"):
        assert text in problems


# ----------------------------------------------------------------------------- target views in several looks
def test_target_views_in_two_looks(tmp_path):
    one = record_random_views("A", tmp_path / "one", 2, seed=3, width=64, height=48)
    two = record_random_views("A", tmp_path / "two", 2, seed=3, width=64, height=48, looks=2)
    assert one == two == 2
    a, b = Recording(tmp_path / "one"), Recording(tmp_path / "two")
    assert "looks" not in a.meta["greenhouse"] and b.meta["greenhouse"]["looks"] == [None, 1]
    # the same poses; the first view in the default look, the second in look 1
    for i in range(2):
        assert np.allclose(a[i].T_map_camera, b[i].T_map_camera)
    assert np.array_equal(a[0].rgb, b[0].rgb)
    assert np.abs(a[1].rgb.astype(int) - b[1].rgb.astype(int)).mean() > 5


# ----------------------------------------------------------------------------- source stand-ins with other light and ground
def _xml_digest(domain: str, look: bool, seed: int = 1) -> str:
    """sha256 of a source scene's MJCF text and of each texture it names."""
    scene = sources.build_source_scene(sources.SourceDomainConfig(domain=domain, look=look), seed=seed)
    textures = "".join(f"{name}:{hashlib.sha256(data).hexdigest()}" for name, data in sorted(scene.assets.items()))
    return hashlib.sha256((scene.xml + textures).encode()).hexdigest()


#: sha256 of each domain's default scene (seed 1, the pipeline's first source seed): the scenes every
#: committed source model learnt from. Changed only for a deliberate change of the stand-ins.
DEFAULT_SOURCE_SHA256 = {
    "camvid": "f850219e45adbcb88448905f70ec7a919ab6725bf9cbc4efcefa705470da9847",
    "cityscapes": "62952a6d9ea43a7233ed011b5427e95f9b7feee719c3c64f37f2ce1a62254602",
    "freiburg_forest": "410ad72ede69a0eb584d8752f7291566dcca2583d304f8336c71fa2f6b94b588",
}


@pytest.mark.parametrize("domain", sources.DOMAINS)
def test_default_source_scenes_are_unchanged_and_a_look_changes_them(domain):
    assert _xml_digest(domain, look=False) == DEFAULT_SOURCE_SHA256[domain]
    assert _xml_digest(domain, look=True) != DEFAULT_SOURCE_SHA256[domain]
    assert _xml_digest(domain, look=True) == _xml_digest(domain, look=True)  # deterministic
    look = sources.source_look(1, domain)
    assert look != sources.source_look(2, domain)
    assert all(0.0 < v < 1.0 for c in [look["road"], look["trail"], *look["walk"]] for v in c)
    assert look["light_dir"][2] < 0  # the sun shines down


def test_source_stand_in_in_several_scenes(tmp_path):
    from trav_nav.data.sources import open_source_dataset

    assert export_source_domain("freiburg_forest", tmp_path / "ff", 3, seed=1, width=64, height=48, scenes=3) == 3
    data = open_source_dataset("freiburg_forest", tmp_path / "ff")
    assert len(data) == 3
    first = data[0].rgb.astype(int)
    assert all(np.abs(data[i].rgb.astype(int) - first).mean() > 3 for i in (1, 2))


def test_simulated_data_records_the_extra_dates_like_greenhouse_b(tmp_path):
    # simulate.extra_traversals: [A] drives the same house's date A as B's traversal is driven,
    # into data/traversal_A; a rerun with the same settings keeps it (marker), as every part.
    from trav_nav.datagen.simdata import simulate_training_data

    cfg = update_config(TrainingConfig(), {
        "input_width": 32, "input_height": 24,
        "simulate": {"target_frames": 1, "source_frames": 1, "camera_width": 32, "camera_height": 24, "traversal_rate": 2.0,
                     "traversal_max_time": 0.6, "extra_traversals": ["A"]},
    })
    summary = simulate_training_data(cfg, tmp_path)
    b, a = Recording(tmp_path / "greenhouse_B"), Recording(tmp_path / "traversal_A")
    assert summary["traversal_A"] == len(a) == len(b) > 0  # the same drive and rate, another date
    assert a.meta["greenhouse"] == "A" and b.meta["greenhouse"] == "B"
    np.testing.assert_allclose(np.stack([f.T_map_base for f in a]), np.stack([f.T_map_base for f in b]))
    stamp = (tmp_path / "traversal_A" / ".simulated.json").stat().st_mtime_ns
    simulate_training_data(cfg, tmp_path)
    assert (tmp_path / "traversal_A" / ".simulated.json").stat().st_mtime_ns == stamp
