"""``trav_nav bundle-level``: measure a model bundle's plant level on a recorded drive and write
it into the bundle (``trav_level``, read by the map's date alignment; see
:mod:`trav_nav.mapping.alignment`). ``trav_nav calibrate`` measures it for the bundles it makes;
this is for a bundle written before 2026-12-25, or to measure it on another drive."""

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bundle", help="the bundle to read")
    parser.add_argument("--recording", required=True,
                        help="recording folder of the drive whose frames measure it (the bundle's calibration drive: "
                             "its TEM's traversal, e.g. <work-dir>/data/greenhouse_B)")
    parser.add_argument("--out", default="", help="where to write the bundle (default: in place, atomically)")
    parser.add_argument("--dry-run", action="store_true", help="measure and print, write nothing")


def run(args) -> int:
    from trav_nav.base.levels import level_summary
    from trav_nav.data.recording import Recording, RecordingError
    from trav_nav.mapping.alignment import drive_plant_levels
    from trav_nav.model.bundle import BundleError, load_bundle, set_trav_level

    src = Path(args.bundle)
    dst = Path(args.out) if args.out else src
    try:
        bundle = load_bundle(src)
        rec = Recording(args.recording)
    except (BundleError, RecordingError) as e:
        sys.stderr.write(f"trav_nav bundle-level: {e}\n")
        return 1
    levels = drive_plant_levels(bundle, rec, progress=True)
    summary = level_summary(levels)
    if summary is None:
        sys.stderr.write(f"trav_nav bundle-level: none of the {len(levels)} frames of {args.recording} has enough pixels "
                         "that the SSM calls plant; is it a drive through the crop?\n")
        return 1
    level, lo, hi, counted = summary
    before = bundle.trav_level
    print(f"{src}: plant level {level:.3f} logit over {counted} of {len(levels)} frames of {args.recording} "
          f"(10-90 %: {lo:.2f} to {hi:.2f}); before: {'none' if before is None else f'{before:.3f}'}")
    if args.dry_run:
        return 0
    set_trav_level(src, dst, level, {"how": "trav_nav bundle-level", "recording": str(args.recording),
                                     "frames": counted, "spread_10_90": [lo, hi]})
    print(f"wrote {dst}")
    return 0
