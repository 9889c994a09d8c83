"""The evaluation test set: views of Greenhouse A with the simulator's ground truth.

The paper hand-labelled 33 images of its Greenhouse A dataset (the date whose unlabeled images
train the SSM; TEM is trained on Greenhouse B). Here the simulator renders ``frames`` random,
robot-like camera views (``Scene.sample_camera_pose``) of the same house the model was trained
on (``greenhouse_seed``), from a view seed of their own, so the test views are not the SSM's
training views. Written as a recording folder with ``gt_class/`` and ``gt_trav/``
(:class:`trav_nav.data.recording.RecordingWriter`), which the training code never reads.
"""

import logging
import shutil
from pathlib import Path
from typing import Optional

import numpy as np
from tqdm import tqdm

from ..base.geometry import invert
from ..base.io_utils import PathLike
from ..data.recording import RecordedFrame, RecordingWriter

log = logging.getLogger(__name__)

#: seed of the test views (the training pipeline's target images use the greenhouse seed)
DEFAULT_VIEW_SEED = 1000


def make_test_set(out: PathLike, frames: int = 40, seed: int = DEFAULT_VIEW_SEED, greenhouse_seed: int = 0, variant: str = "A",
                  width: int = 640, height: int = 480, look_seed: Optional[int] = None) -> Path:
    """Render the test set into ``out`` (replaced if it exists without ``meta.json``, i.e. incomplete).

    Args:
        frames: number of views (the paper: 33 labelled images).
        seed: seed of the camera poses and sensor noise.
        greenhouse_seed: the house (layout and plants); the training pipeline's ``simulate.greenhouse_seed``.
        variant: "A" (the paper's test date).
        width, height: camera image size [px] (the pipeline records 640x480).
        look_seed: None: the house's default look; an int: another look of the same house
            (:class:`trav_nav.sim.greenhouse.GreenhouseConfig`), recorded in the metadata.
    """
    from ..datagen.sampling import sample_frames
    from ..sim.greenhouse import GreenhouseConfig, build_greenhouse
    from ..sim.render import SensorRig

    if frames < 2:
        raise ValueError(f"a test set needs at least 2 frames (cross-validation of Kim et al.), got {frames}")
    out = Path(out)
    if (out / "meta.json").is_file():
        raise FileExistsError(f"{out} already holds a recording; remove it to render a new test set")
    if out.exists():
        log.warning("removing the incomplete test set %s", out)
        shutil.rmtree(out)
    scene = build_greenhouse(GreenhouseConfig(seed=greenhouse_seed, variant=variant, look_seed=look_seed))
    house = dict(seed=greenhouse_seed, variant=variant, **({} if look_seed is None else dict(look_seed=int(look_seed))))
    look = "" if look_seed is None else f", look {look_seed}"
    rig = SensorRig(width=width, height=height)
    T_camera_base = invert(rig.T_base_camera)
    rng = np.random.default_rng([seed, 29])
    with RecordingWriter(out, rig.camera, rig.T_base_camera, source=f"simulator: evaluation views of greenhouse {variant}{look}",
                         greenhouse=house, view_seed=seed, purpose="evaluation") as writer:
        for i, f in enumerate(tqdm(sample_frames(scene, frames, rng, width, height), total=frames, desc=f"test set {variant}",
                                   mininterval=2.0)):
            writer.add(RecordedFrame(float(i), f.rgb, f.depth, f.T_world_camera, f.T_world_camera @ T_camera_base),
                       gt_class=f.cls, gt_trav=f.trav)
    return out
