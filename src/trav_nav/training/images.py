"""Loading image sets for training: target images (a recording folder or a folder of images)
and source datasets (:mod:`trav_nav.data.sources`), resized to the network's input size.
"""

from pathlib import Path
from typing import List, Optional, Tuple

import cv2
import numpy as np
from tqdm import tqdm

from ..base.classes import IGNORE_INDEX
from ..base.io_utils import PathLike
from ..data.recording import Recording
from ..data.sources import open_source_dataset
from .common import SegmentationArrays

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def resize_rgb(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    if rgb.shape[:2] == (height, width):
        return rgb
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)


def resize_labels(labels: np.ndarray, width: int, height: int) -> np.ndarray:
    if labels.shape[:2] == (height, width):
        return labels
    return cv2.resize(labels, (width, height), interpolation=cv2.INTER_NEAREST)


def list_target_images(root: PathLike) -> Tuple[List[str], Optional[Recording]]:
    """Names of the images of a target set: a recording folder (its rgb/) or a folder of images."""
    root = Path(root)
    if (root / "meta.json").is_file():
        rec = Recording(root)
        return [f"{i:06d}" for i in range(len(rec))], rec
    paths = sorted(p for p in root.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise FileNotFoundError(f"{root}: neither a recording folder nor a folder of images")
    return [p.name for p in paths], None


def load_target_images(root: PathLike, width: int, height: int, limit: int = 0, show: bool = True) -> Tuple[List[str], np.ndarray]:
    """Target images as (names, (N, height, width, 3) uint8 RGB). Never reads ground truth."""
    names, rec = list_target_images(root)
    if limit > 0:
        names = names[:limit]
    out = np.empty((len(names), height, width, 3), dtype=np.uint8)
    for j, name in enumerate(tqdm(names, desc=f"read {Path(root).name}", disable=not show, leave=False, mininterval=2.0)):
        if rec is not None:
            rgb = rec.rgb(int(name))
        else:
            bgr = cv2.imread(str(Path(root) / name), cv2.IMREAD_COLOR)
            if bgr is None:
                raise FileNotFoundError(f"unreadable image {Path(root) / name}")
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        out[j] = resize_rgb(rgb, width, height)
    return [n.rsplit(".", 1)[0] for n in names], out


def load_source_arrays(domain: str, root: PathLike, split: str, width: int, height: int, label_format: Optional[str] = None,
                       num_classes: int = 4, limit: int = 0, show: bool = True) -> SegmentationArrays:
    """A source dataset mapped to trav_nav classes: labels (N, H, W) uint8 in 0..num_classes-1 or 255."""
    ds = open_source_dataset(domain, root, split, label_format)
    n = len(ds) if limit <= 0 else min(limit, len(ds))
    images = np.empty((n, height, width, 3), dtype=np.uint8)
    labels = np.empty((n, height, width), dtype=np.uint8)
    for i in tqdm(range(n), desc=f"read {domain}/{split}", disable=not show, leave=False, mininterval=2.0):
        s = ds[i]
        images[i] = resize_rgb(s.rgb, width, height)
        lab = resize_labels(s.target, width, height)
        labels[i] = np.where(lab < num_classes, lab, IGNORE_INDEX)
    return SegmentationArrays(images, labels)
