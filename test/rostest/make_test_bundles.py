#!/usr/bin/env python3
"""Write the model bundles that the rostests need and the repository does not ship.

``plant_everywhere.bundle``: a real bundle (small ESPNetv2, the node loads and runs it like any
other) whose classifiers and TEM have zero weights and biases that make every pixel plant with
traversability 1, and confident likelihood tables, so that the map frees every voxel it can: the
network that the safety net must survive, one that calls a post, a crate or a person's legs
traversable plant.

Usage: make_test_bundles.py OUT_DIR   (run by test/run_rostests.sh into .ws/test_bundles; a second
run rewrites them, so that they always match the code's bundle format)
"""

import sys
from pathlib import Path

import numpy as np
import torch

from trav_nav.base.classes import PLANT, SSM_CLASSES
from trav_nav.base.constants import TRAV_BINS
from trav_nav.model.bundle import BundleMeta, save_bundle
from trav_nav.model.network import TravNet


def plant_everywhere(path: Path) -> None:
    """Write the bundle that calls every pixel traversable plant (see the module doc)."""
    net = TravNet(num_classes=len(SSM_CLASSES), scale=0.5, tem_kernel=1)
    with torch.no_grad():
        for head in (net.decoder.head.classify, net.decoder.aux_head.classify):
            head.weight.zero_()
            head.bias.fill_(-10.0)
            head.bias[PLANT] = 10.0
        net.tem.weight.zero_()
        net.tem.bias.fill_(20.0)  # sigmoid = 1: traversability clamp(1 / c) = 1
    # Confident likelihood tables (as a well-calibrated bundle's): with uniform ones an observation
    # would not move the map's posteriors, and nothing would be freed.
    C, bins = len(SSM_CLASSES), TRAV_BINS
    class_likelihood = np.full((C, C), 0.1 / (C - 1)) + np.eye(C) * (0.9 - 0.1 / (C - 1))
    trav_likelihood = np.full((2, bins), 0.1 / (bins - 1))
    trav_likelihood[0, 0] = trav_likelihood[1, -1] = 0.9
    meta = BundleMeta(c=1.0, class_likelihood=class_likelihood, trav_likelihood=trav_likelihood,
                      provenance={"data": "none: constant output, every pixel traversable plant (rostest fixture)"})
    save_bundle(path, net, meta)
    from trav_nav.model.bundle import load_bundle

    pred = load_bundle(path, warmup=1).predict(np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8))
    if not (np.all(pred.labels == PLANT) and np.all(pred.traversability == 1.0)):
        raise RuntimeError(f"{path}: the bundle does not call every pixel traversable plant")


def main(argv) -> int:
    if len(argv) != 2:
        sys.stderr.write(__doc__)
        return 2
    out = Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    path = out / "plant_everywhere.bundle"
    plant_everywhere(path)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
