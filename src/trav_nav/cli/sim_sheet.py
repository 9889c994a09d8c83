"""``trav_nav sim-sheet``: see :mod:`trav_nav.datagen.contact_sheet`."""

import argparse

import cv2

from ..base.io_utils import atomic_path
from ..datagen.contact_sheet import contact_sheet
from ..sim.world import SCENE_NAMES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/sim_contact_sheet.png", help="PNG to write (default out/sim_contact_sheet.png)")
    parser.add_argument("--per-scene", type=int, default=2, help="frames per scene (default 2)")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--look-seed", type=int, default=None, help="another look of the greenhouses from this seed")
    parser.add_argument("--scenes", nargs="+", default=list(SCENE_NAMES), choices=list(SCENE_NAMES))


def run(args: argparse.Namespace) -> int:
    sheet = contact_sheet(args.scenes, args.per_scene, args.width, args.height, args.seed, args.look_seed)
    with atomic_path(args.out, suffix=".png") as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
            raise SystemExit(f"could not write {args.out}")
    print(f"wrote {args.out} ({sheet.shape[1]}x{sheet.shape[0]})")
    return 0
