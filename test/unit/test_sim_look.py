"""Greenhouse looks: look_seed=None keeps today's house bit for bit; an int gives another, deterministic look."""

import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from dataclasses import replace  # noqa: E402

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from trav_nav.cli import record as record_cli  # noqa: E402
from trav_nav.datagen.contact_sheet import contact_sheet  # noqa: E402
from trav_nav.datagen.record import TraversalConfig, record  # noqa: E402
from trav_nav.sim.greenhouse import _look, _palette  # noqa: E402
from trav_nav.sim.render import Renderer, SensorRig  # noqa: E402
from trav_nav.sim.simulator import SimulatorConfig  # noqa: E402
from trav_nav.sim.world import GreenhouseConfig, build_greenhouse, build_scene, look_pose  # noqa: E402

W, H = 96, 72
SMALL = dict(seed=3, num_paths=1, path_length=3.0)

#: sha256 of the MJCF text of ``GreenhouseConfig(seed=3, num_paths=1, path_length=3.0, variant=v)``
#: with the default look. A change here changes every house users have recorded and trained on;
#: update it only for a deliberate change of the default greenhouse.
DEFAULT_XML_SHA256 = {
    "A": "cda51a406a3f7db8c9dd55fc523a406dd0d29302b56eda55eecee55b5967e980",
    "B": "2ec25e1de67bee377df48a1b0215deadec9d45cf117d25d8de61fc11d968acef",
}


def _render(scene):
    T = look_pose([-0.6, 0.0, 0.7], 0.0, math.radians(12.0))
    with Renderer(scene, W, H) as r:
        return r.render(T, None)


def _material_rgba(scene, name):
    return scene.model.mat_rgba[mujoco.mj_name2id(scene.model, mujoco.mjtObj.mjOBJ_MATERIAL, name)]


@pytest.mark.parametrize("variant", ["A", "B"])
def test_default_look_is_unchanged(variant):
    scene = build_greenhouse(GreenhouseConfig(variant=variant, look_seed=None, **SMALL))
    assert hashlib.sha256(scene.xml.encode()).hexdigest() == DEFAULT_XML_SHA256[variant]
    assert _look(variant, None)[0] == _palette(variant)
    again = build_greenhouse(GreenhouseConfig(variant=variant, **SMALL))
    assert again.xml == scene.xml and again.assets == scene.assets


def test_a_look_seed_changes_the_look_not_the_house():
    default = build_greenhouse(GreenhouseConfig(**SMALL))
    a = build_greenhouse(GreenhouseConfig(look_seed=7, **SMALL))
    b = build_greenhouse(GreenhouseConfig(look_seed=7, **SMALL))
    other = build_greenhouse(GreenhouseConfig(look_seed=8, **SMALL))
    assert a.xml == b.xml and a.assets == b.assets, "deterministic"
    assert a.xml != default.xml and a.xml != other.xml
    # same geometry and parts: only materials and light differ
    for name in ("geom_type", "geom_size", "geom_pos", "geom_conaffinity"):
        np.testing.assert_array_equal(getattr(a.model, name), getattr(default.model, name), err_msg=name)
    np.testing.assert_array_equal(a.geom_part, default.geom_part)
    assert not np.allclose(a.model.light_dir, default.model.light_dir)
    fd, fa, fb = _render(default), _render(a), _render(b)
    np.testing.assert_array_equal(fa.rgb, fb.rgb)
    np.testing.assert_array_equal(fa.part, fd.part)
    assert np.abs(fa.rgb.astype(int) - fd.rgb.astype(int)).mean() > 8.0, "a clearly different look"


def test_looks_vary_within_plausible_greenhouses():
    floors, pipes, hues = set(), set(), []
    default_leaf = cv2.cvtColor(np.float32([[_palette("A")["leaf"][0]]]), cv2.COLOR_RGB2HSV)[0, 0, 0]
    for seed in range(16):
        pal, surfaces = _look("A", seed)
        floors.add(tuple(np.round(surfaces["floor"]["rgb"], 1)))
        pipes.add(tuple(np.round(surfaces["pipe"][:3], 1)))
        hsv = cv2.cvtColor(np.float32([pal["leaf"] + [pal["branch"], pal["stem"]]]), cv2.COLOR_RGB2HSV)[0]
        assert np.all((hsv[:, 0] >= 55) & (hsv[:, 0] <= 150)), "plant colours stay green to yellow-green"
        assert np.all(hsv[:, 1] > 0.3) and np.all(hsv[:, 2] > 0.2)
        hues.append(hsv[0, 0])
        assert pal["light_dir"][2] < -0.4 and 0.4 < max(pal["light_diffuse"]) <= 0.9
        assert pal["ripe_frac"] == _palette("A")["ripe_frac"], "the plants' growth stays the variant's"
    assert len(floors) >= 4 and len(pipes) >= 3
    assert np.ptp(hues) > 15.0 and np.any(np.abs(np.array(hues) - default_leaf) > 5.0)
    # the same seed on both dates: the same surfaces, the variant's own plants
    pa, sa = _look("A", 5)
    pb, sb = _look("B", 5)
    assert sa == sb and pa["leaf"] != pb["leaf"]


def test_plumbing_build_scene_simulator_record_and_sheet(tmp_path, monkeypatch):
    from trav_nav.sim import world

    asked = []

    def small_house(cfg):  # the named houses, built small: only the config they receive matters here
        asked.append(cfg)
        return build_greenhouse(replace(cfg, num_paths=1, path_length=3.0))

    monkeypatch.setattr(world, "build_greenhouse", small_house)
    build_scene("B", seed=3, look_seed=4)
    build_scene(GreenhouseConfig(**SMALL), look_seed=5)
    sheet = contact_sheet(["greenhouse_A", "camvid"], per_scene=1, width=32, height=24, look_seed=9)
    assert sheet.shape == (2 * 24, 4 * 32, 3)
    assert [(c.variant, c.seed, c.look_seed) for c in asked] == [("B", 3, 4), ("A", 3, 5), ("A", 0, 9)]
    with pytest.raises(ValueError, match="look_seed"):
        build_scene("camvid", look_seed=1)
    assert SimulatorConfig(look_seed=6).greenhouse_config().look_seed == 6
    assert SimulatorConfig().greenhouse_config().look_seed is None
    parser = argparse.ArgumentParser()
    record_cli.add_arguments(parser)
    assert parser.parse_args(["--out", "x", "--look-seed", "9"]).look_seed == 9
    assert parser.parse_args(["--out", "x"]).look_seed is None
    cfg = SimulatorConfig(seed=2, num_paths=1, look_seed=9, rig=SensorRig(width=32, height=24))
    n = record(cfg, TraversalConfig(camera_rate=5.0, max_time=0.4), str(tmp_path / "rec"), progress=False)
    meta = json.loads((tmp_path / "rec" / "meta.json").read_text())
    assert n >= 1 and meta["look_seed"] == 9
