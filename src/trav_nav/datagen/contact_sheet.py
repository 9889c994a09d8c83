"""`trav_nav sim-sheet`: a contact sheet of the simulated scenes (RGB, depth, class, traversability).

One row per frame: greenhouse A, greenhouse B and every source domain, a few random views
each; class colours as in the paper (plant blue, artificial red, ground yellow), traversable
pixels white on black, depth in a colour map (black = missing).
"""

from typing import List, Optional, Sequence

import cv2
import numpy as np

from ..base.classes import colourize
from ..sim.world import SCENE_NAMES, build_scene
from .sampling import sample_frames


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    cv2.putText(out, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def depth_colour(depth: np.ndarray, max_depth: float = 8.0) -> np.ndarray:
    """(H, W, 3) uint8 RGB visualisation of depth [m]; missing depth (0) is black."""
    d8 = np.clip(depth / max_depth * 255.0, 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(d8, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    rgb[depth <= 0] = 0
    return rgb


def contact_sheet(
    scenes: Sequence[str] = SCENE_NAMES,
    per_scene: int = 2,
    width: int = 320,
    height: int = 240,
    seed: int = 0,
    look_seed: Optional[int] = None,
) -> np.ndarray:
    """(rows * H, 4 * W, 3) uint8 RGB sheet; ``look_seed`` gives the greenhouses another look."""
    rows: List[np.ndarray] = []
    for name in scenes:
        look = look_seed if name.startswith("greenhouse") else None
        scene = build_scene(name, seed=seed, look_seed=look)
        rng = np.random.default_rng([seed, 77])
        for i, f in enumerate(sample_frames(scene, per_scene, rng, width, height)):
            trav = np.repeat((f.trav * 255).astype(np.uint8)[..., None], 3, axis=2)
            rows.append(
                np.hstack(
                    [
                        _label(f.rgb, f"{scene.name} #{i}"),
                        _label(depth_colour(f.depth), "depth (noisy)"),
                        _label(colourize(f.cls), "class"),
                        _label(trav, "traversable"),
                    ]
                )
            )
    return np.vstack(rows)
