"""``trav_nav bundle-upgrade``: rewrite a model bundle in the current format (format 1, a
TorchScript module, -> format 2, the weights; see :mod:`trav_nav.model.bundle`)."""

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bundle", help="the bundle to read")
    parser.add_argument("--out", default="", help="where to write it (default: in place, atomically)")


def run(args) -> int:
    from trav_nav.model.bundle import FORMAT_VERSION, BundleError, read_meta, upgrade_bundle

    src = Path(args.bundle)
    dst = Path(args.out) if args.out else src
    try:
        before = read_meta(src).format_version
        if before == FORMAT_VERSION and dst == src:
            print(f"{src}: already format {FORMAT_VERSION}; nothing to do")
            return 0
        upgrade_bundle(src, dst)
    except BundleError as e:
        sys.stderr.write(f"trav_nav bundle-upgrade: {e}\n")
        return 1
    print(f"{src} (format {before}) -> {dst} (format {FORMAT_VERSION}): same weights and metadata")
    return 0
