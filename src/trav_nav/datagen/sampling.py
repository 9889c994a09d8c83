"""Random views of a scene: labeled source-domain images and unlabeled greenhouse images.

``sample_frames`` is the fast path (one renderer, frames yielded one by one); ``render_images``
builds the scene and writes or returns RGB + part ids. The training code converts part ids
into each dataset's native labels.
"""

from pathlib import Path
from typing import Iterator, Optional, Tuple, Union

import cv2
import numpy as np
from tqdm import tqdm

from ..base.io_utils import PathLike, atomic_path, write_json_atomic
from ..sim.greenhouse import GreenhouseConfig
from ..sim.render import Renderer, SimFrame
from ..sim.scene import Scene
from ..sim.sources import SourceDomainConfig


def sample_frames(
    scene: Scene, n: int, rng: np.random.Generator, width: int = 320, height: int = 240, noise: bool = True
) -> Iterator[SimFrame]:
    """Yield ``n`` frames from random plausible camera poses (``Scene.sample_camera_pose``).

    The renderer is created on first use and closed when the iterator is exhausted or closed.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    renderer = Renderer(scene, width, height)
    try:
        for _ in range(n):
            T = scene.sample_camera_pose(rng)
            yield renderer.render(T, rng if noise else None)
    finally:
        renderer.close()


def render_images(
    config: Union[str, GreenhouseConfig, SourceDomainConfig],
    n: int,
    out_dir: Optional[PathLike] = None,
    seed: int = 0,
    width: int = 320,
    height: int = 240,
    progress: bool = True,
) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """Render ``n`` random views of a scene.

    Args:
        config: a scene name ("greenhouse_A", "B", "camvid", ...) or a config.
        out_dir: if given, writes ``rgb/%06d.png`` (8-bit RGB) and ``part/%06d.png`` (uint8 part
            ids) plus ``meta.json``, and returns None; else returns the arrays.
    Returns:
        rgb (n, H, W, 3) uint8 and part (n, H, W) uint8, when ``out_dir`` is None.
    """
    from ..sim.world import build_scene

    scene = build_scene(config, seed=seed)
    rng = np.random.default_rng([seed, 4242])
    frames = sample_frames(scene, n, rng, width, height)
    if progress:
        frames = tqdm(frames, total=n, desc=f"render {scene.name}", unit="img")
    if out_dir is None:
        rgb = np.empty((n, height, width, 3), np.uint8)
        part = np.empty((n, height, width), np.uint8)
        for i, f in enumerate(frames):
            rgb[i] = f.rgb
            part[i] = f.part
        return rgb, part
    root = Path(out_dir)
    for sub in ("rgb", "part"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        for sub, img in (("rgb", cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR)), ("part", f.part)):
            with atomic_path(root / sub / f"{i:06d}.png") as tmp:
                if not cv2.imwrite(str(tmp), img):
                    raise OSError(f"could not write {root / sub}")
    cam = Renderer.default_camera(width, height)
    write_json_atomic(
        root / "meta.json",
        dict(
            scene=scene.name, seed=seed, num_images=n, camera=dict(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, width=width, height=height)
        ),
    )
    return None
