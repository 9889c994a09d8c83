"""The evaluation test set rendered from the simulator's Greenhouse A."""

import numpy as np
import pytest

from trav_nav.base.classes import PLANT
from trav_nav.data.recording import Recording
from trav_nav.experiments.evaluate import load_test_set
from trav_nav.experiments.test_set import make_test_set


def test_make_test_set_writes_views_with_ground_truth(tmp_path):
    out = make_test_set(tmp_path / "test_A", frames=2, width=160, height=120)
    rec = Recording(out)
    assert len(rec) == 2 and rec.has_ground_truth and rec.meta["purpose"] == "evaluation"
    cls, trav = rec.ground_truth(0)
    assert cls.shape == (120, 160) and trav.dtype == bool
    assert np.all(cls[trav] == PLANT)  # only plant parts are traversable
    images = load_test_set(out, size=(96, 64))
    assert images[1].rgb.shape == (64, 96, 3)
    with pytest.raises(FileExistsError):
        make_test_set(out, frames=2)
