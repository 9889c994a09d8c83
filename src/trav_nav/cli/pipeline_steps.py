"""``trav_nav`` subcommands of the training pipeline (one module per subcommand, registered in
:data:`trav_nav.cli.SUBCOMMANDS`); each is a thin shell around :mod:`trav_nav.training.pipeline`."""

import logging
from pathlib import Path
from typing import Callable, Tuple

from ..training.config import ConfigError, add_config_arguments, config_from_args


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
            parser.add_argument("--skip-simulate", action="store_true", help="use the data already in <work_dir>/data")

    def run(args) -> int:
        from ..datagen.simdata import step_simulate
        from ..training import pipeline

        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
        try:
            cfg = config_from_args(args)
        except ConfigError as exc:
            print(f"trav_nav {step}: {exc}")
            return 2
        if step == "make-masks":
            if args.recording:
                cfg["masks"]["recording"] = args.recording
            if args.trajectory:
                cfg["masks"]["trajectory"] = args.trajectory
        if step == "build-model":
            before = {} if args.skip_simulate else {"simulate-data": step_simulate}
            times = pipeline.build_model(cfg, resume=args.resume, before=before)
            print(f"build-model: {sum(times.values()):.0f} s in total; bundle {cfg['bundle']['path']}")
            return 0
        fn = step_simulate if step == "simulate-data" else pipeline.STEPS[step]
        if step in ("train-sources", "train-ssm", "train-tem"):
            fn(cfg, resume=args.resume)
        elif step == "pseudo-label":
            fn(cfg, Path(args.target) if args.target else None, Path(args.out) if args.out else None)
        else:
            fn(cfg)
        return 0

    return add_arguments, run
