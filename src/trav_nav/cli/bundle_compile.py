"""``trav_nav bundle-compile``: compile a model bundle's network for this machine (AOTInductor)
into the cache that ``runtime: auto`` / ``aoti`` read (:mod:`trav_nav.model.compiled`), and time
it against the eager runtime."""

import argparse
import sys
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bundle", default="", help="model bundle (default: the package's models/trav_nav_default.bundle)")
    parser.add_argument("--cache", default="", help="cache folder (default: $TRAV_NAV_CACHE/aoti or ~/.cache/trav_nav/aoti)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads for the timing (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=20, help="timed frames per runtime; 0 = no timing (default: %(default)s)")
    parser.add_argument("--force", action="store_true", help="rebuild the package even where the cache has one")


def _median_ms(bundle, frames: int) -> float:
    import numpy as np

    w, h = bundle.input_size
    rgb = np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)
    bundle.predict(rgb)
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        bundle.predict(rgb)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1000


def run(args) -> int:
    from trav_nav.base.constants import DEFAULT_BUNDLE
    from trav_nav.model import compiled
    from trav_nav.model.bundle import BundleError, load_bundle, read_meta, weights_sha256

    path = Path(args.bundle) if args.bundle else DEFAULT_BUNDLE
    cache = Path(args.cache) if args.cache else compiled.default_cache_dir()
    reason = compiled.unsupported_reason()
    if reason:
        sys.stderr.write(f"trav_nav bundle-compile: {reason}; the eager runtime still runs the bundle\n")
        return 2
    try:
        package = compiled.package_path(cache, weights_sha256(path), read_meta(path).input_size)
        if args.force and package.exists():
            package.unlink()
        existed = package.exists()
        t0 = time.monotonic()
        fast = load_bundle(path, threads=args.threads, runtime="aoti", compiled_cache=cache)
        took = time.monotonic() - t0
    except BundleError as e:
        sys.stderr.write(f"trav_nav bundle-compile: {e}\n")
        return 1
    print(f"{path}: compiled package {package} ({'from the cache, checked' if existed else f'built in {took:.0f} s'}; "
          f"outputs within {compiled.TOLERANCE:g} of the eager network)")
    if args.frames > 0:
        eager = load_bundle(path, threads=args.threads)
        t_eager, t_aoti = _median_ms(eager, args.frames), _median_ms(fast, args.frames)
        print(f"median ms per {eager.input_size[0]}x{eager.input_size[1]} frame, {args.threads} threads: "
              f"eager {t_eager:.1f}, aoti {t_aoti:.1f} ({t_aoti / t_eager:.2f}x)")
    print("the perception node runs it with runtime: auto (the default) or aoti")
    return 0
