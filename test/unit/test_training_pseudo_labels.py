import numpy as np
import pytest

from trav_nav.base.classes import ARTIFICIAL, GROUND, IGNORE_INDEX, OTHER, PLANT
from trav_nav.training.pseudo_labels import required_votes, vote


def test_vote_majority_and_unanimous():
    preds = np.array([
        [[PLANT, PLANT, GROUND, PLANT]],
        [[PLANT, ARTIFICIAL, GROUND, GROUND]],
        [[PLANT, PLANT, OTHER, ARTIFICIAL]],
    ])
    assert vote(preds, "majority").tolist() == [[PLANT, PLANT, GROUND, IGNORE_INDEX]]
    assert vote(preds, "unanimous").tolist() == [[PLANT, IGNORE_INDEX, IGNORE_INDEX, IGNORE_INDEX]]


def test_required_votes():
    assert [required_votes(m, "majority") for m in (1, 2, 3, 4)] == [1, 2, 2, 3]
    assert required_votes(3, "unanimous") == 3
    with pytest.raises(ValueError, match="vote mode"):
        required_votes(3, "plurality")


def test_invalid_predictions_do_not_vote():
    preds = np.array([[PLANT], [IGNORE_INDEX], [IGNORE_INDEX]])
    assert vote(preds, "majority").tolist() == [IGNORE_INDEX]
    assert vote(preds[:1], "unanimous").tolist() == [PLANT]
