"""``trav_nav`` subcommands of the training pipeline (one module per subcommand, registered in
:data:`trav_nav.cli.SUBCOMMANDS`); each is a thin shell around :mod:`trav_nav.training.pipeline`.

Every subcommand reads the configuration the same way (:func:`config_from_args`) and checks all
of it (:func:`trav_nav.training.config.validate_config`) before its first step starts.
"""

import logging
from pathlib import Path
from typing import Any, Callable, Dict, Tuple

from ..training.config import DEFAULT_CONFIG_PATH, ConfigError, TrainingConfig, load_config, update_config, validate_config


def add_config_arguments(parser) -> None:
    """The options every training subcommand shares."""
    parser.add_argument("--config", default=None, help=f"YAML file overriding the defaults ({DEFAULT_CONFIG_PATH.name})")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override one setting, e.g. --set ssm.fit.epochs=2 (repeatable)")
    parser.add_argument("--work-dir", default=None, help="folder for all intermediate outputs (config: work_dir)")
    parser.add_argument("--device", default=None, help="cpu (default), cuda, cuda:N; multi-GPU: launch with torchrun")
    parser.add_argument("--resume", action="store_true", help="continue interrupted training from <step>/checkpoints/last.pt")


def config_from_args(args) -> TrainingConfig:
    """Defaults <- ``--config`` <- ``--set`` overrides <- ``--work-dir`` / ``--device`` (and the
    ``--recording`` / ``--trajectory`` of make-masks, the ``--bag`` / ``--trajectory`` of build-model)."""
    cfg = load_config(args.config, list(args.overrides))
    flags: Dict[str, Any] = {}
    if getattr(args, "work_dir", None):
        flags["work_dir"] = args.work_dir
    if getattr(args, "device", None):
        flags["device"] = args.device
    masks = {k: getattr(args, k) for k in ("recording", "trajectory") if getattr(args, k, None)}
    if masks:
        flags["masks"] = masks
    if getattr(args, "bag", None):
        flags["drive"] = {"bag": args.bag}
    return update_config(cfg, flags)


def _convert_bag(cfg: TrainingConfig) -> Dict:
    """The convert-bag step of ``build-model --bag``; a bag that cannot be read ends the command
    with its message (exit status 1) rather than a traceback."""
    from ..ros.bag_recording import step_convert_bag

    try:
        return step_convert_bag(cfg)
    except (ImportError, OSError, ValueError) as exc:
        raise SystemExit(f"trav_nav build-model: {exc}") from exc


def make(step: str) -> Tuple[Callable, Callable]:
    """(add_arguments, run) of the subcommand that runs pipeline step ``step``."""

    def add_arguments(parser) -> None:
        add_config_arguments(parser)
        if step == "pseudo-label":
            parser.add_argument("--target", default=None, help="target images: recording folder or image folder")
            parser.add_argument("--out", default=None, help="output folder (default <work_dir>/pseudo_labels)")
        if step == "make-masks":
            parser.add_argument("--recording", default=None, help="recording folder of the traversal (config: masks.recording)")
            parser.add_argument("--trajectory", default=None, help="TUM file of base_link in the map frame (e.g. from RTAB-Map)")
        if step == "build-model":
            parser.add_argument("--bag", default=None, help="train from a robot's drive: the rosbag (RGB, registered depth, "
                                "camera_info, tf) whose frames are the target images and the traversal (config: drive.*)")
            parser.add_argument("--trajectory", default=None, help="with --bag: TUM file of base_link in the map frame "
                                "(e.g. RTAB-Map's) in place of the bag's tf")
            parser.add_argument("--skip-simulate", action="store_true", help="use the data already in <work_dir>/data "
                                "(with --bag: the source datasets; the bag is still converted)")

    def run(args) -> int:
        from ..datagen.simdata import step_simulate, step_source_stand_ins
        from ..training import pipeline

        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
        try:
            cfg = config_from_args(args)
            validate_config(cfg, require_data=step == "build-model" and args.skip_simulate)
        except ConfigError as exc:
            print(f"trav_nav {step}: {exc}")
            return 2
        if step == "build-model":
            if cfg.drive.bag:
                before = {"convert-bag": _convert_bag}
                if not args.skip_simulate:
                    before["source-stand-ins"] = step_source_stand_ins
            else:
                before = {} if args.skip_simulate else {"simulate-data": step_simulate}
            times = pipeline.build_model(cfg, resume=args.resume, before=before)
            print(f"build-model: {sum(times.values()):.0f} s in total; bundle {pipeline.bundle_path(cfg)}")
            return 0
        fn = step_simulate if step == "simulate-data" else pipeline.STEPS[step]
        if step in pipeline.RESUMABLE:
            fn(cfg, resume=args.resume)
        elif step == "pseudo-label":
            fn(cfg, Path(args.target) if args.target else None, Path(args.out) if args.out else None)
        else:
            fn(cfg)
        return 0

    return add_arguments, run
