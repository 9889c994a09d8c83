"""The typed training configuration: defaults, key and type checks, overrides, validation."""

import time

import pytest
import yaml

from trav_nav.base.constants import DEFAULT_BUNDLE_NAME
from trav_nav.training import pipeline
from trav_nav.training.common import FitConfig
from trav_nav.training.config import (
    DEFAULT_CONFIG_PATH,
    ConfigError,
    TrainingConfig,
    apply_overrides,
    config_dict,
    config_problems,
    load_config,
    save_resolved,
    update_config,
    validate_config,
)
from trav_nav.training.masks import MaskConfig
from trav_nav.training.tem import TemConfig


def test_training_yaml_holds_exactly_the_dataclass_defaults():
    # every setting is in the YAML, with the dataclass default's value and type (1 is no 1.0)
    raw = yaml.safe_load(DEFAULT_CONFIG_PATH.read_text())

    def typed(d):
        return {k: typed(v) if isinstance(v, dict) else (type(v).__name__, v) for k, v in d.items()}

    assert typed(raw) == typed(config_dict(TrainingConfig()))
    assert load_config() == TrainingConfig()
    assert TrainingConfig().tem == TemConfig() and TrainingConfig().masks.mask_config() == MaskConfig()


def test_the_bce_config_holds_the_papers_tem_and_nothing_else():
    # config/training_bce.yaml: the paper's TEM loss (SCAR's c), no known negatives, the paper's
    # table, its own work folder and bundle; every other setting is training.yaml's
    cfg = load_config(DEFAULT_CONFIG_PATH.parent / "training_bce.yaml")
    assert config_problems(cfg) == []
    assert cfg == apply_overrides(load_config(), [
        "work_dir=build/model_run_bce", "tem.negatives=none", "tem.loss=bce", "calibration.negative_share=0",
        "bundle.path=build/model_run_bce/trav_nav_bce.bundle"])


def test_no_contradicting_defaults():
    with pytest.raises(TypeError):
        FitConfig()  # sources.fit and ssm.fit have their own values; FitConfig has none
    cfg = TrainingConfig()
    assert (cfg.sources.fit.epochs, cfg.ssm.fit.epochs, cfg.tem.epochs, cfg.tem.unlabeled) == (15, 16, 120, "plant")
    # the default TEM since 2026-12-24: the mask pixels against the drive's known negatives
    assert (cfg.tem.loss, cfg.tem.negatives, cfg.calibration.negative_share) == ("pn", "standing", 0.5)
    assert config_problems(cfg) == []
    assert pipeline.bundle_path(cfg).as_posix() == DEFAULT_BUNDLE_NAME
    assert pipeline.report_path(cfg).as_posix() == DEFAULT_BUNDLE_NAME.replace(".bundle", ".report.json")
    assert pipeline.report_path(update_config(cfg, {"bundle": {"path": "/x/a.bundle"}})).as_posix() == "/x/a.report.json"


@pytest.mark.parametrize("override, message", [
    ("tem.epoch=3", "unknown config key tem.epoch; tem has epochs,"),
    ("sources.fit.epoch=3", "unknown config key sources.fit.epoch;"),
    ("masks.voxel=0.1", "unknown config key masks.voxel;"),
    ("simulate.traversal_rat=1", "unknown config key simulate.traversal_rat;"),
    ("bundl.path=x", "unknown config key bundl;"),
    ("tem.seed=1", "tem.seed is not a setting"),
    ("ssm.fit.seed=1", "ssm.fit.seed is not a setting"),
    ("tem.epochs=2.5", "tem.epochs must be an integer, got 2.5"),
    ("tem.epochs=many", "tem.epochs must be an integer, got 'many'"),
    ("tem.lr=fast", "tem.lr must be a number, got 'fast'"),
    ("sources.fit.hflip=2", "sources.fit.hflip must be true or false, got 2"),
    ("device=true", "device must be a string, got True"),
    ("sources.domains={a: 1}", "sources.domains must be a list"),
    ("tem=3", "tem must be a mapping of epochs,"),
    ("tem.unlabeled=leaves", "tem.unlabeled must be one of all, plant"),
    ("noequals", "must look like section.key=value"),
])
def test_bad_keys_and_values_name_the_full_key(override, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(".", r"\.")):
        load_config(overrides=[override])


def test_bad_keys_in_a_user_file_name_the_file_and_key(tmp_path):
    path = tmp_path / "user.yaml"
    path.write_text("tem:\n  epochs: 3\nmasks:\n  body_lenght: 0.5\n")
    with pytest.raises(ConfigError, match=r"user\.yaml: unknown config key masks\.body_lenght"):
        load_config(path)


def test_overrides_are_typed_and_merge():
    cfg = load_config(overrides=["tem.lr=5e-5", "tem.lr_up_epochs=3", "sources.fit={epochs: 1, batch_size: 4}",
                                 "sources.fit.epochs=2", "sources.roots.camvid=/data/camvid", "sources.domains=camvid",
                                 "pseudo_labels.target=", "masks.trajectory=run.tum", "threads=1"])
    assert cfg.tem.lr == 5e-5 and isinstance(cfg.tem.lr, float)  # YAML reads 5e-5 as a string
    assert cfg.tem.lr_up_epochs == 3.0 and isinstance(cfg.tem.lr_up_epochs, float)
    assert (cfg.sources.fit.epochs, cfg.sources.fit.batch_size, cfg.sources.fit.lr) == (2, 4, 1e-3)  # the rest kept
    assert cfg.sources.roots == {"camvid": "/data/camvid"} and cfg.sources.domains == ["camvid"]
    assert cfg.pseudo_labels.target == "" and cfg.masks.trajectory == "run.tum" and cfg.threads == 1
    assert TrainingConfig().sources.roots == {}  # the defaults are not touched
    assert apply_overrides(cfg, ["tem.epochs=4"]).tem.epochs == 4 and cfg.tem.epochs == 120


def test_save_resolved_round_trips(tmp_path):
    cfg = load_config(overrides=["tem.epochs=7", "sources.roots.cityscapes=/c", "bundle.path=/b/x.bundle"])
    save_resolved(cfg, tmp_path / "config.train-tem.yaml")
    text = (tmp_path / "config.train-tem.yaml").read_text()
    assert "seed: 0" in text and "epochs: 7" in text
    assert load_config(tmp_path / "config.train-tem.yaml") == cfg


def test_validation_lists_every_problem(tmp_path):
    assert config_problems(TrainingConfig()) == []
    bad = load_config(overrides=[
        "device=gpu", "sources.domains=[camvid, kitti]", "ssm.init_from=cityscapes", f"masks.recording={tmp_path / 'none'}",
        f"pseudo_labels.target={tmp_path / 'none'}", "pseudo_labels.heldout_fraction=0", "pseudo_labels.mode=most",
        "sources.label_formats.camvid=rgb", "tem.lr_down_epochs=0", "masks.body_z_max=0.01", "ssm.fit.batch_size=0",
        "scale=3.0", "bundle.threshold=1.5"])
    problems = "\n".join(config_problems(bad))
    for text in ("device must be cpu, cuda or cuda:N, got 'gpu'", "unknown source domain 'kitti'", "ssm.init_from must be one of",
                 "masks.recording: no such folder", "pseudo_labels.target: no such folder", "pseudo_labels.heldout_fraction",
                 "pseudo_labels.mode must be one of majority, unanimous", "sources.label_formats.camvid must be one of colour, segnet11",
                 "tem.lr_down_epochs must be positive", "masks.body_z_max", "ssm.fit.batch_size must be at least 1",
                 "scale must be one of", "bundle.threshold"):
        assert text in problems
    with pytest.raises(ConfigError, match="invalid training configuration"):
        validate_config(bad)
    missing = config_problems(update_config(TrainingConfig(), {"work_dir": str(tmp_path)}), require_data=True)
    assert len(missing) == 5 and all("no such folder" in m for m in missing)  # 3 source datasets, Greenhouse A and B
    more = config_problems(update_config(TrainingConfig(), {"work_dir": str(tmp_path), "simulate": {"extra_traversals": ["A"]}}),
                           require_data=True)
    assert len(more) == 6 and f"simulate.extra_traversals: A (default): no such folder {tmp_path / 'data' / 'traversal_A'}" in more


def test_further_drives_are_checked_and_resolved_in_order(tmp_path):
    from trav_nav.base.constants import GREENHOUSE_DATES
    from trav_nav.sim.greenhouse import _VARIANTS

    assert tuple(_VARIANTS) == GREENHOUSE_DATES  # the dates extra_traversals may name are the simulator's
    problems = "\n".join(config_problems(load_config(overrides=[
        "simulate.extra_traversals=[B, C]", f"masks.more_recordings=[{tmp_path}, {tmp_path}, {tmp_path / 'none'}]"])))
    for text in ("simulate.extra_traversals: 'B' is not a further date of the house; choose from A",
                 "simulate.extra_traversals: 'C' is not", f"masks.more_recordings[2]: no such folder {tmp_path / 'none'}",
                 "masks.more_recordings names a folder twice"):
        assert text in problems
    assert "names a date twice" in "\n".join(config_problems(load_config(overrides=["simulate.extra_traversals=[A, A]"])))
    work = tmp_path / "run"
    cfg = load_config(overrides=[f"work_dir={work}", "simulate.extra_traversals=[A]", f"masks.more_recordings=[{tmp_path / 'x'}]"])
    assert pipeline.traversal_dirs(cfg) == [work / "data" / "greenhouse_B", work / "data" / "traversal_A", tmp_path / "x"]
    assert pipeline.mask_dirs(cfg) == [work / "masks", work / "masks_1", work / "masks_2"]
    # a drive of one's own as the first: the simulator's other dates are of another house, so they do not join
    own = apply_overrides(cfg, [f"masks.recording={tmp_path / 'own'}"])
    assert pipeline.traversal_dirs(own) == [tmp_path / "own", tmp_path / "x"]
    assert pipeline.traversal_dirs(apply_overrides(cfg, ["drive.bag=run.bag"])) == [work / "data" / "drive", tmp_path / "x"]
    assert pipeline.traversal_dirs(TrainingConfig()) == [pipeline.traversal_dir(TrainingConfig())]


def test_the_drives_join_the_target_images_once(tmp_path):
    # pseudo_labels.with_drives: the target views first, then each drive the masks learn from
    work = tmp_path / "run"
    cfg = load_config(overrides=[f"work_dir={work}", "simulate.extra_traversals=[A]"])
    assert pipeline.target_dirs(cfg) == [work / "data" / "greenhouse_A"]  # off: the paper's target images alone
    on = apply_overrides(cfg, ["pseudo_labels.with_drives=true"])
    assert pipeline.target_dirs(on) == [work / "data" / "greenhouse_A", work / "data" / "greenhouse_B", work / "data" / "traversal_A"]
    # a drive that is the target already (a bag's drive is both) or named twice joins once
    assert pipeline.target_dirs(apply_overrides(on, ["drive.bag=run.bag"])) == [work / "data" / "drive"]
    same = apply_overrides(on, [f"pseudo_labels.target={work / 'data' / 'greenhouse_B'}"])
    assert pipeline.target_dirs(same) == [work / "data" / "greenhouse_B", work / "data" / "traversal_A"]
    with pytest.raises(ConfigError, match="pseudo_labels.with_drives must be true or false"):
        apply_overrides(cfg, ["pseudo_labels.with_drives=3"])


def test_build_model_rejects_a_bad_config_before_any_step(tmp_path, capsys):
    from trav_nav.cli import main

    work = tmp_path / "run"
    t0 = time.time()
    rc = main(["build-model", "--work-dir", str(work), "--set", "tem.unlabeled=plant", "--set", "sources.domains=[camvid, kitti]",
               "--set", f"masks.recording={tmp_path / 'missing'}"])
    assert rc == 2 and time.time() - t0 < 30
    out = capsys.readouterr().out
    assert "unknown source domain 'kitti'" in out and "masks.recording: no such folder" in out
    assert not work.exists()  # nothing simulated nor written
    assert main(["build-model", "--work-dir", str(work), "--set", "tem.epochz=3"]) == 2
    assert "unknown config key tem.epochz" in capsys.readouterr().out
    assert main(["build-model", "--work-dir", str(work), "--skip-simulate"]) == 2
    assert "pseudo_labels.target (default): no such folder" in capsys.readouterr().out


def test_command_line_flags_override_the_config(tmp_path):
    import argparse

    from trav_nav.cli.pipeline_steps import add_config_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_config_arguments(parser)
    parser.add_argument("--recording", default=None)
    parser.add_argument("--trajectory", default=None)
    args = parser.parse_args(["--set", "work_dir=a", "--work-dir", "b", "--set", "device=cuda", "--device", "cpu",
                              "--recording", "yes", "--set", "masks.trajectory=t.tum"])
    cfg = config_from_args(args)
    assert (cfg.work_dir, cfg.device, cfg.masks.recording, cfg.masks.trajectory) == ("b", "cpu", "yes", "t.tum")
