"""Fine-grained part ids of the simulator's segmentation output.

Every rendered pixel carries a part id. From it follow the trav_nav class (for ground truth),
the ground-truth traversability, and (through :mod:`trav_nav.data.sources`) the native labels
of the source-domain stand-ins for CamVid, Cityscapes and Freiburg Forest.
"""

from typing import NamedTuple, Tuple

import numpy as np

from .classes import ARTIFICIAL, GROUND, OTHER, PLANT


class Part(NamedTuple):
    id: int
    name: str
    cls: int  #: trav_nav.base.classes value
    traversable: bool  #: the robot may push through it


PARTS: Tuple[Part, ...] = (
    Part(0, "void", OTHER, False),
    Part(1, "soil", GROUND, False),
    Part(2, "path", GROUND, False),  # the walkway between rows (concrete, mulch, plastic sheet)
    Part(3, "stem", PLANT, False),  # main stems and trunks of the plants
    Part(4, "leaf", PLANT, True),
    Part(5, "branch", PLANT, True),  # thin side shoots and leaf stalks
    Part(6, "fruit", PLANT, False),
    Part(7, "pipe", ARTIFICIAL, False),  # heating pipes along the rows
    Part(8, "post", ARTIFICIAL, False),  # posts and poles of the structure
    Part(9, "wall", ARTIFICIAL, False),
    Part(10, "roof_frame", ARTIFICIAL, False),
    Part(11, "crate", ARTIFICIAL, False),
    Part(12, "hose", ARTIFICIAL, False),
    Part(13, "road", GROUND, False),
    Part(14, "sidewalk", GROUND, False),
    Part(15, "building", ARTIFICIAL, False),
    Part(16, "car", ARTIFICIAL, False),
    Part(17, "pole", ARTIFICIAL, False),
    Part(18, "fence", ARTIFICIAL, False),
    Part(19, "trunk", PLANT, False),  # tree trunks (forest / street trees)
    Part(20, "foliage", PLANT, True),
    Part(21, "grass", PLANT, True),
    Part(22, "trail", GROUND, False),  # dirt trail
    Part(23, "sky", OTHER, False),
    Part(24, "person", OTHER, False),
    Part(25, "roof_glass", OTHER, False),  # greenhouse roof and side glazing
    Part(26, "unseen", ARTIFICIAL, False),  # rigid objects no training image shows (sim/unseen.py; evaluation only)
)
NUM_PARTS = len(PARTS)
PART_IDS = {p.name: p.id for p in PARTS}

assert all(p.id == i for i, p in enumerate(PARTS)), "part ids must be 0..N-1 in order"

#: (NUM_PARTS,) uint8 lookup tables: part id -> class, part id -> traversable (0/1).
PART_TO_CLASS = np.array([p.cls for p in PARTS], dtype=np.uint8)
PART_TO_TRAVERSABLE = np.array([p.traversable for p in PARTS], dtype=np.uint8)


def part_classes(part_ids: np.ndarray) -> np.ndarray:
    """(H, W) uint8 trav_nav classes of an (H, W) part-id image."""
    return PART_TO_CLASS[part_ids]


def part_traversable(part_ids: np.ndarray) -> np.ndarray:
    """(H, W) bool ground-truth traversability of an (H, W) part-id image."""
    return PART_TO_TRAVERSABLE[part_ids].astype(bool)
