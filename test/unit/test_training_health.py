"""Training health checks: each fires on a crafted weak report, none on a committed bundle's."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from trav_nav.base.classes import ARTIFICIAL, GROUND, IGNORE_INDEX, OTHER, PLANT
from trav_nav.training import health
from trav_nav.training.health import TrainingWarning, check_report, trav_separation
from trav_nav.training.pseudo_labels import VoteStatistics, vote

DEFAULT_REPORT = Path(__file__).resolve().parents[2] / "models" / "trav_nav_default.report.json"
#: The bce bundle's report (the default until 2026-12-24): the real report that the weak-report
#: tests edit, their messages naming its epochs (TEM 103, SSM 14).
BCE_REPORT = DEFAULT_REPORT.parent / "trav_nav_bce.report.json"


def _bce():
    return json.loads(BCE_REPORT.read_text())


def _default():
    return json.loads(DEFAULT_REPORT.read_text())


def _derived_vote_statistics(labelled, agreement):
    """(source_agreement_all, source_agreement_pairwise) of three models under a majority vote from
    labelled_fraction and model_agreement_with_labels: every labelled pixel has 2 or 3 votes for
    its label and every unlabelled one 3 different votes, so the share of unanimous labelled pixels
    is sum(agreement) - 2, and a pair agrees where the third model is the dissenter or none is."""
    a = np.asarray(agreement, dtype=np.float64)
    unanimous = a.sum() - 2.0
    pairwise = np.ones((3, 3))
    for i, j, k in ((0, 1, 2), (0, 2, 1), (1, 2, 0)):
        pairwise[i, j] = pairwise[j, i] = labelled * (unanimous + 1.0 - a[k])
    return labelled * unanimous, pairwise


def _bce_with_vote_statistics():
    """The bce report plus the statistics it predates, derived from what it has."""
    r = _bce()
    p = r["pseudo_labels"]
    all_agree, pairwise = _derived_vote_statistics(p["labelled_fraction"], p["model_agreement_with_labels"])
    p.update(source_agreement_all=all_agree, source_agreement_pairwise=pairwise.tolist(),
             source_domains=["camvid", "cityscapes", "freiburg_forest"])
    r["train_tem"]["last_epoch"] = len(r["train_tem"]["history"]["val_loss"])
    r["train_ssm"]["last_epoch"] = len(r["train_ssm"]["history"]["val_loss"])
    return r


def _codes(report):
    return sorted((w.step, w.code) for w in check_report(report))


def test_committed_bce_report_has_no_warning():
    assert check_report(_bce()) == []
    r = _bce_with_vote_statistics()
    assert 0.1 < r["pseudo_labels"]["source_agreement_all"] < 0.15  # 0.131
    assert check_report(r) == []


def test_committed_default_report_has_no_warning():
    report = _default()
    assert report["warnings"] == [] and check_report(report) == []
    assert report["train_tem"]["loss"] == "pn"


@pytest.mark.parametrize("load", [_bce_with_vote_statistics, _default], ids=["bce", "default"])
def test_committed_values_keep_a_margin_to_every_threshold(load):
    r = load()
    p = r["pseudo_labels"]
    ssm = p["class_fractions_of_labelled"][:3]
    assert p["labelled_fraction"] > 1.5 * health.MIN_LABELLED_FRACTION
    assert p["source_agreement_all"] > 2 * health.MIN_ALL_AGREE_FRACTION
    assert min(p["model_agreement_with_labels"]) > 1.5 * health.MIN_MODEL_AGREEMENT
    assert max(ssm) < 0.7 * health.MAX_CLASS_FRACTION and min(ssm) > 3 * health.MIN_CLASS_FRACTION
    assert r["masks"]["positive_pixel_fraction"] > 3 * health.MIN_MASK_POSITIVE_FRACTION
    assert r["train_tem"]["c"] > 4 * health.MIN_C
    if r["train_tem"].get("negatives", "none") == "standing":
        assert r["train_tem"]["negative_pixel_fraction"] > 3 * health.MIN_NEGATIVE_FRACTION
    assert trav_separation(np.asarray(r["calibration"]["trav_likelihood"])) > 2 * health.MIN_TRAV_SEPARATION
    assert np.diag(r["calibration"]["class_likelihood"]).min() > 1 / 3 + 2 * health.MIN_CLASS_DIAGONAL_ABOVE_CHANCE


def _set(step, **values):
    def edit(r):
        r[step].update(values)
    return edit


def _tem_last_epoch_best(r):
    r["train_tem"]["best_epoch"] = len(r["train_tem"]["history"]["val_loss"])
    del r["train_tem"]["last_epoch"]  # from the history's length, as in reports without last_epoch


def _near_uniform_trav(r):
    r["calibration"]["trav_likelihood"] = [[0.05] * 20, [0.045] * 10 + [0.055] * 10]


def _near_chance_ground(r):
    cl = np.asarray(r["calibration"]["class_likelihood"])
    cl[GROUND] = [0.35, 0.25, 0.40]
    r["calibration"]["class_likelihood"] = cl.tolist()


WEAK = {
    "few_labelled": (_set("pseudo_labels", labelled_fraction=0.31), [("pseudo_labels", "few_labelled")]),
    "sources_disagree": (_set("pseudo_labels", source_agreement_all=0.021), [("pseudo_labels", "sources_disagree")]),
    "one_model_disagrees": (_set("pseudo_labels", model_agreement_with_labels=[0.12, 0.9, 0.95]),
                            [("pseudo_labels", "source_model_disagrees")]),
    "plant_dominant": (_set("pseudo_labels", class_fractions_of_labelled=[0.85, 0.05, 0.05, 0.05]),
                       [("pseudo_labels", "class_dominant")]),
    "ground_absent": (_set("pseudo_labels", class_fractions_of_labelled=[0.6, 0.1, 0.004, 0.296]),
                      [("pseudo_labels", "class_absent")]),
    "few_mask_pixels": (_set("masks", positive_pixel_fraction=0.008), [("masks", "few_mask_pixels")]),
    "small_c": (_set("train_tem", c=0.0187), [("train_tem", "small_c")]),
    "few_negatives": (_set("train_tem", negatives="standing", negative_pixel_fraction=0.0004), [("train_tem", "few_negatives")]),
    "tem_not_converged": (_tem_last_epoch_best, [("train_tem", "not_converged")]),
    "tem_weak_separation": (_set("train_tem", loss="pn", best_loss=0.3515), [("train_tem", "weak_separation")]),
    "tem_weak_separation_hidden": (_set("train_tem", loss="pn", best_loss=0.3515, hidden=16), [("train_tem", "weak_separation")]),
    "tem_not_converged_last_epoch": (_set("train_tem", best_epoch=120, last_epoch=120), [("train_tem", "not_converged")]),
    "ssm_not_converged": (_set("train_ssm", best_epoch=14), [("train_ssm", "not_converged")]),
    "trav_not_separated": (_near_uniform_trav, [("calibration", "trav_not_separated")]),
    "class_near_chance": (_near_chance_ground, [("calibration", "class_near_chance")]),
    "trav_table_in_sample": (_set("calibration", calibration_frames="heldout", trav_table_frames=295, mask_frames=295),
                             [("calibration", "trav_table_in_sample")]),
}


@pytest.mark.parametrize("name", sorted(WEAK))
def test_each_check_fires_on_its_weak_report_only(name):
    edit, expected = WEAK[name]
    r = _bce_with_vote_statistics()
    edit(r)
    assert _codes(r) == sorted(expected)


@pytest.mark.parametrize("name, measured, threshold", [
    ("few_labelled", "31.0 %", "50.0 %"),
    ("sources_disagree", "2.1 %", "5.0 %"),
    ("one_model_disagrees", "12.0 %", "20.0 %"),
    ("plant_dominant", "85.0 %", "80.0 %"),
    ("ground_absent", "0.40 %", "1.0 %"),
    ("few_mask_pixels", "0.80 %", "1.0 %"),
    ("small_c", "0.0187", "0.05"),
    ("few_negatives", "0.04 %", "0.10 %"),
    ("tem_not_converged", "epoch 103 of 103", "--resume --set tem.epochs="),
    ("tem_weak_separation", "0.3515", "threshold 0.3;"),
    ("tem_weak_separation", "0.3515", "--set tem.hidden=16"),
    ("tem_weak_separation", "0.3515", "forward motion before deploying it"),
    ("tem_weak_separation", "0.3515", "`trav_nav train-ssm --set seed=1`"),
    ("tem_weak_separation_hidden", "0.3515", "`trav_nav train-ssm --set seed=1`"),
    ("tem_weak_separation_hidden", "0.3515", "check the masks' and the known negatives' warnings"),
    ("ssm_not_converged", "epoch 14 of 14", "--set ssm.fit.epochs="),
    ("trav_not_separated", "0.050", "0.15"),
    ("class_near_chance", "0.400", "0.533"),
    ("trav_table_in_sample", "the held-out frames hold no mask pixel", "tem.heldout_fraction"),
])
def test_messages_name_the_value_and_the_threshold(name, measured, threshold):
    edit, _ = WEAK[name]
    r = _bce_with_vote_statistics()
    edit(r)
    (w,) = check_report(r)
    assert measured in w.message and threshold in w.message, w.message
    assert w.message.endswith(".") and w.message.count(". ") == 0  # one sentence
    assert str(w) == f"{w.step}: {w.message}"


def test_a_disagreeing_model_is_named_by_its_domain():
    r = _bce_with_vote_statistics()
    r["pseudo_labels"]["model_agreement_with_labels"] = [0.9, 0.1, 0.95]
    (w,) = check_report(r)
    assert "source model cityscapes" in w.message


def test_the_greenhouse_of_unusual_colours():
    r = _bce_with_vote_statistics()
    r["pseudo_labels"].update(labelled_fraction=0.901, class_fractions_of_labelled=[0.88, 0.03, 0.006, 0.084])
    r["masks"]["positive_pixel_fraction"] = 0.008
    r["train_tem"].update(c=0.0187, best_epoch=120, last_epoch=120)
    assert _codes(r) == [("masks", "few_mask_pixels"), ("pseudo_labels", "class_absent"), ("pseudo_labels", "class_dominant"),
                         ("train_tem", "not_converged"), ("train_tem", "small_c")]
    assert [w.step for w in check_report(r)] == ["pseudo_labels", "pseudo_labels", "masks", "train_tem", "train_tem"]


def test_missing_and_malformed_entries_skip_their_checks():
    assert check_report({}) == []
    assert check_report({"pseudo_labels": {}, "masks": {}, "train_tem": {}, "train_ssm": {}, "calibration": {}}) == []
    assert check_report({"pseudo_labels": "oops", "masks": None, "train_tem": [1, 2], "warnings": []}) == []
    bad = {
        "pseudo_labels": {"labelled_fraction": "high", "class_fractions_of_labelled": [[0.5]], "model_agreement_with_labels": None,
                          "source_agreement_all": True},
        "masks": {"positive_pixel_fraction": None},
        "train_tem": {"c": float("nan"), "best_epoch": 3, "history": {"val_loss": "x"}},
        "train_ssm": {"best_epoch": -1, "epochs_run": 0},
        "calibration": {"trav_likelihood": [[0.5, 0.5]], "class_likelihood": [[1.0, 0.0]]},
    }
    assert check_report(bad) == []


def test_ssm_without_a_held_out_split_is_not_judged():
    r = _bce_with_vote_statistics()
    r["train_ssm"].update(best_epoch=14, val_images=0)
    assert check_report(r) == []


def test_warning_is_frozen():
    w = TrainingWarning("masks", "few_mask_pixels", "x.")
    with pytest.raises(dataclasses.FrozenInstanceError):
        w.step = "other"  # type: ignore[misc]
    assert health.warning_dicts([w]) == [{"step": "masks", "code": "few_mask_pixels", "message": "x."}]


def test_trav_separation():
    assert trav_separation(np.array([[0.5, 0.5], [0.5, 0.5]])) == pytest.approx(0.0)
    assert trav_separation(np.array([[1.0, 0.0], [0.0, 1.0]])) == pytest.approx(1.0)
    assert trav_separation(np.array([[2.0, 2.0], [1.0, 3.0]])) == pytest.approx(0.25)


def test_vote_statistics():
    preds = np.array([
        [[PLANT, PLANT, GROUND, PLANT]],
        [[PLANT, ARTIFICIAL, GROUND, GROUND]],
        [[PLANT, PLANT, OTHER, ARTIFICIAL]],
    ], dtype=np.uint8)
    labels = vote(preds, "majority")
    assert labels.tolist() == [[PLANT, PLANT, GROUND, IGNORE_INDEX]]
    acc = VoteStatistics(3)
    acc.add(preds, labels)
    acc.add(preds, labels)  # accumulates: same fractions
    s = acc.summary()
    assert s["labelled_fraction"] == pytest.approx(0.75)
    assert s["class_fractions_of_labelled"] == pytest.approx([2 / 3, 0, 1 / 3, 0])
    assert s["model_agreement_with_labels"] == pytest.approx([1.0, 2 / 3, 2 / 3])
    assert s["source_agreement_all"] == pytest.approx(0.25)
    np.testing.assert_allclose(s["source_agreement_pairwise"], [[1, 0.5, 0.5], [0.5, 1, 0.25], [0.5, 0.25, 1]])
    np.testing.assert_allclose(s["model_class_fractions"], [[0.75, 0, 0.25, 0], [0.25, 0.25, 0.5, 0], [0.5, 0.25, 0, 0.25]])
    with pytest.raises(ValueError, match="pixels"):
        acc.add(preds, labels[:, :2])


def test_the_bce_reports_derivation_matches_vote_statistics():
    rng = np.random.default_rng(0)
    preds = rng.choice(4, size=(3, 40, 50), p=[0.5, 0.1, 0.25, 0.15]).astype(np.uint8)
    acc = VoteStatistics(3)
    acc.add(preds, vote(preds, "majority"))
    s = acc.summary()
    all_agree, pairwise = _derived_vote_statistics(s["labelled_fraction"], s["model_agreement_with_labels"])
    assert s["source_agreement_all"] == pytest.approx(all_agree)
    np.testing.assert_allclose(s["source_agreement_pairwise"], pairwise)


def _weak_report():
    r = _bce_with_vote_statistics()
    r["masks"]["positive_pixel_fraction"] = 0.008
    r["train_tem"]["c"] = 0.0187
    return r


def test_update_report_refreshes_the_warnings(tmp_path):
    from trav_nav.training.config import TrainingConfig
    from trav_nav.training.pipeline import update_report

    cfg = TrainingConfig(work_dir=str(tmp_path))
    r = _bce()
    for step in ("pseudo_labels", "train_ssm", "train_tem", "calibration"):
        assert update_report(cfg, step, r[step]) == []
    masks = dict(r["masks"], positive_pixel_fraction=np.float64(0.008))
    (w,) = update_report(cfg, "masks", masks)
    assert (w.step, w.code) == ("masks", "few_mask_pixels")
    stored = json.loads((tmp_path / "report.json").read_text())
    assert stored["warnings"] == [{"step": "masks", "code": "few_mask_pixels", "message": w.message}]
    assert update_report(cfg, "masks", r["masks"]) == []
    assert json.loads((tmp_path / "report.json").read_text())["warnings"] == []


@pytest.mark.parametrize("weak", [False, True])
def test_training_report_lists_the_warnings(tmp_path, weak):
    from trav_nav.training.config import TrainingConfig
    from trav_nav.training.pipeline import write_training_report

    report = _weak_report() if weak else _bce()
    (tmp_path / "report.json").write_text(json.dumps(report))
    out = tmp_path / "bundle.report.json"
    write_training_report(TrainingConfig(work_dir=str(tmp_path)), out)
    md = out.with_suffix(".md").read_text()
    compact = json.loads(out.read_text())
    without, against = "## Measured without ground truth", "## Against the simulator's ground truth (evaluation only)"
    assert md.index("## Warnings") < md.index(without) < md.index("- Masks: 295 frames") < md.index(against)
    assert md.index(against) < md.index("- Masks: coverage of traversable plant pixels")
    warnings = check_report(report)
    assert compact["warnings"] == health.warning_dicts(warnings)
    if weak:
        assert len(warnings) == 2 and "No warnings" not in md
        for w in warnings:
            assert f"- **{w.step}** ({w.code}): {w.message}" in md
    else:
        assert warnings == [] and "No warnings." in md


def test_few_labelled_suggests_majority_only_under_a_unanimous_vote():
    r = _bce_with_vote_statistics()
    r["pseudo_labels"]["labelled_fraction"] = 0.2
    assert "mode=majority" not in check_report(r)[0].message
    r["pseudo_labels"]["mode"] = "unanimous"
    assert "use pseudo_labels.mode=majority" in check_report(r)[0].message


def test_tem_summary_counts_the_epochs_across_a_resume(tmp_path):
    import torch

    from trav_nav.model.network import TravNet
    from trav_nav.training.distributed import DistContext
    from trav_nav.training.tem import TemConfig, train_tem

    rng = np.random.default_rng(0)
    feats = rng.standard_normal((4, 32, 6, 6)).astype(np.float16)
    masks = (rng.random((4, 6, 6)) < 0.3).astype(np.uint8)
    ctx = DistContext(0, 1, torch.device("cpu"))
    torch.manual_seed(0)
    net = TravNet(num_classes=3, scale=0.5, tem_kernel=1)
    cfg = dict(batch_size=2, patience=0, heldout_fraction=0.5, heldout_block=1, loss="bce", negatives="none")
    first = train_tem(net, feats, masks, TemConfig(epochs=2, **cfg), tmp_path, ctx)
    assert (first["epochs_run"], first["last_epoch"]) == (2, 2)
    second = train_tem(net, feats, masks, TemConfig(epochs=3, **cfg), tmp_path, ctx, resume=True)
    assert (second["epochs_run"], second["last_epoch"]) == (1, 3) and len(second["history"]["val_loss"]) == 3
    fired = [w.code for w in check_report({"train_tem": second})]
    assert ("not_converged" in fired) == (second["best_epoch"] == 3)
