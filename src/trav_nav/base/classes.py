"""Object classes of the semantic segmentation module (SSM) and their display colours.

The SSM predicts three classes, as in the paper: plant, artificial object and ground.
Ground truth from the simulator and pseudo-labels also use ``OTHER`` (sky, roof glass,
people, void), which training ignores (``IGNORE_INDEX``).
"""

from typing import Dict, Tuple

import numpy as np

PLANT = 0
ARTIFICIAL = 1
GROUND = 2
OTHER = 3

#: Classes the network predicts, in output-channel order.
SSM_CLASSES: Tuple[str, ...] = ("plant", "artificial", "ground")
NUM_SSM_CLASSES = len(SSM_CLASSES)

#: Classes that appear in label images (ground truth, pseudo-labels).
LABEL_CLASSES: Tuple[str, ...] = SSM_CLASSES + ("other",)

#: Label value that losses and metrics skip (pseudo-label disagreement, "other").
IGNORE_INDEX = 255

#: Paper colours (RGB, uint8): plant blue, artificial red, ground yellow; traversable
#: plant voxels are green.
CLASS_COLOURS: Dict[str, Tuple[int, int, int]] = {
    "plant": (0, 0, 255),
    "artificial": (255, 0, 0),
    "ground": (255, 255, 0),
    "other": (128, 128, 128),
}
TRAVERSABLE_PLANT_COLOUR: Tuple[int, int, int] = (0, 255, 0)


def colour_table() -> np.ndarray:
    """Return a (256, 3) uint8 lookup table from label value to RGB colour.

    Values without a class (including ``IGNORE_INDEX``) map to black.
    """
    table = np.zeros((256, 3), dtype=np.uint8)
    for index, name in enumerate(LABEL_CLASSES):
        table[index] = CLASS_COLOURS[name]
    return table


def colourize(labels: np.ndarray) -> np.ndarray:
    """Map an (H, W) integer label image to an (H, W, 3) uint8 RGB image."""
    return colour_table()[np.asarray(labels, dtype=np.uint8)]
