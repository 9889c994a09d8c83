"""Facts that more than one layer needs, each defined once.

- :data:`TRAV_BINS` and :func:`traversability_bins`: the binning of normalised traversability
  in [0, 1] used by the calibration tables P(bin | tau), the bundle and the voxel map.
- :data:`PAPER_THRESHOLD`: the pixel-level traversability threshold of the paper (its TEM table
  and the bundles' default), marked in the evaluation outputs.
- :data:`AUX_WEIGHT`: weight of the auxiliary segmentation branch in the fused SSM logits,
  in the network and in its training loss.
- :data:`DEFAULT_BUNDLE`: the shipped model bundle (``make model`` writes it); the launch files,
  the perception node and the command line all fall back to it.
- :data:`BUNDLE_RUNTIMES`: how a bundle's network can run (``load_bundle(runtime=...)``, the
  perception node's ``~runtime``).
"""

from pathlib import Path

import numpy as np

#: Equal-width bins of the normalised traversability in [0, 1]: bin b holds [b / 20, (b + 1) / 20).
TRAV_BINS = 20

#: The dates of a simulated house (:mod:`trav_nav.sim.greenhouse`): A the earlier, B the later, denser one.
GREENHOUSE_DATES = ("A", "B")

#: The paper's operating threshold of the TEM output (traversable above it).
PAPER_THRESHOLD = 0.75

#: Weight of the auxiliary branch: fused SSM logits = main + AUX_WEIGHT * aux (ESPNetv2's segmentation head).
AUX_WEIGHT = 0.5

#: The trav_nav package (source checkout or installed share folder): holds models/, config/, launch/.
PACKAGE_ROOT = Path(__file__).resolve().parents[3]

#: The shipped bundle, relative to :data:`PACKAGE_ROOT` and as an absolute path.
DEFAULT_BUNDLE_NAME = "models/trav_nav_default.bundle"
DEFAULT_BUNDLE = PACKAGE_ROOT / DEFAULT_BUNDLE_NAME

#: "auto": the package compiled for this machine where the cache has one, else eager PyTorch;
#: "eager": PyTorch; "aoti": the AOTInductor package (built when missing). See trav_nav.model.compiled.
BUNDLE_RUNTIMES = ("auto", "eager", "aoti")


def traversability_bins(traversability, bins: int = TRAV_BINS) -> np.ndarray:
    """Bin index (int64, same shape) of normalised traversability values in [0, 1]:
    floor(t * bins) clipped to [0, bins - 1], so 1.0 falls in the last bin; NaN maps to bin 0."""
    t = np.nan_to_num(np.asarray(traversability, dtype=np.float64), nan=0.0)
    return np.clip(np.floor(t * bins), 0, bins - 1).astype(np.int64)
