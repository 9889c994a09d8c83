"""The ``trav_nav`` command line: one entry point, one module per subcommand.

Each subcommand module defines ``add_arguments(parser)`` and ``run(args) -> int``. Modules are
imported only when their subcommand runs, so ``trav_nav --help`` stays fast and a subcommand
that needs torch does not slow down one that does not.
"""

import argparse
import importlib
import sys
from typing import Dict, List, Optional, Tuple

#: name -> (module, one-line help)
SUBCOMMANDS: Dict[str, Tuple[str, str]] = {
    "demo": ("trav_nav.cli.demo", "closed-loop forward-motion demo on the simulated greenhouse (table + top-down PNG)"),
    "navigation-report": ("trav_nav.cli.navigation_report", "all closed-loop experiments: leaves, a post, perception killed"),
    "forward-grid": ("trav_nav.cli.forward_grid", "forward motion on every path of several houses, dates and looks (goal per path)"),
    "subgoal-report": ("trav_nav.cli.subgoal_report", "subgoal navigation with the real move_base and the ROS nodes (paper table)"),
    "rviz-screenshot": ("trav_nav.cli.rviz_screenshot", "headless screenshot of rviz (config/trav_nav.rviz) during a subgoal run"),
    "unseen-objects": ("trav_nav.cli.unseen_objects", "do objects no training saw stop the robot? (safety net on / off, per bundle)"),
    "map-threshold": ("trav_nav.cli.map_threshold", "voxel-level traversability vs the map's threshold, per part (stems, fruit, ...)"),
    "evaluate": ("trav_nav.cli.evaluate", "the paper's 'Performance of TEM' table, curves and baselines on Greenhouse A"),
    "simulate-data": ("trav_nav.cli.simulate_data", "record Greenhouse A/B and export the source-domain stand-ins"),
    "train-sources": ("trav_nav.cli.train_sources", "train one segmentation model per source dataset"),
    "pseudo-label": ("trav_nav.cli.pseudo_label", "pseudo-label target images by the source models' vote"),
    "train-ssm": ("trav_nav.cli.train_ssm", "train the SSM on pseudo-labels (uncertainty-weighted loss)"),
    "make-masks": ("trav_nav.cli.make_masks", "traversability masks from a recorded traversal"),
    "train-tem": ("trav_nav.cli.train_tem", "train the TEM on frozen SSM features and the masks (PU learning)"),
    "calibrate": ("trav_nav.cli.calibrate", "likelihood tables P(z_o|l), P(z_tau|tau) of the voxel map"),
    "bundle": ("trav_nav.cli.bundle", "write the model bundle from the trained network and calibration"),
    "bundle-compile": ("trav_nav.cli.bundle_compile", "compile a model bundle for this machine (AOTInductor) and time it"),
    "bundle-level": ("trav_nav.cli.bundle_level", "measure a bundle's plant level on its drive and write it in (the map's date alignment)"),
    "bundle-upgrade": ("trav_nav.cli.bundle_upgrade", "rewrite a model bundle of an older format (1: TorchScript) in the current one"),
    "build-model": ("trav_nav.cli.build_model", "the whole training pipeline from nothing (make model), or from a robot's drive (--bag)"),
    "bag-to-recording": ("trav_nav.cli.bag_to_recording", "convert a robot's rosbag (RGB, depth, camera_info, tf) to a recording folder"),
    "record": ("trav_nav.cli.record", "drive the simulated robot through every path once; write a recording folder and/or a rosbag"),
    "sim-sheet": ("trav_nav.cli.sim_sheet", "contact sheet (RGB, depth, class, traversability) of the simulated scenes"),
}


def _load(name: str):
    module_name, _ = SUBCOMMANDS[name]
    return importlib.import_module(module_name)


def build_parser(selected: Optional[str] = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="trav_nav", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (_, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == selected:
            _load(name).add_arguments(p)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    selected = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(selected if selected in SUBCOMMANDS else None)
    args = parser.parse_args(argv)
    return int(_load(args.command).run(args) or 0)

