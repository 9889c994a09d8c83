"""``trav_nav evaluate``: see :mod:`trav_nav.experiments.evaluate`."""

import logging
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from ..base.constants import DEFAULT_BUNDLE_NAME, GREENHOUSE_DATES, PAPER_THRESHOLD
from ..experiments.evaluate import (
    BundleTemPredictor,
    evaluate_kim,
    evaluate_segmentation_bundle,
    evaluate_tem,
    load_test_set,
    log,
    plot_qualitative,
    write_report,
)

DEFAULT_SEGMENTATION = "models/baseline_segmentation.bundle"


def add_arguments(parser) -> None:
    parser.add_argument("--bundle", default=DEFAULT_BUNDLE_NAME, help="TEM model bundle (default %(default)s)")
    parser.add_argument("--test-set", default="out/test_A",
                        help="recording folder with ground truth (Greenhouse A); rendered if missing (default %(default)s)")
    parser.add_argument("--out", default="out/eval", help="output folder for table.md/json and plots (default %(default)s)")
    parser.add_argument("--frames", type=int, default=40, help="frames of a newly rendered test set (default %(default)s)")
    parser.add_argument("--test-seed", type=int, default=1000, help="seed of a newly rendered test set (default %(default)s)")
    parser.add_argument("--test-house", type=int, default=None,
                        help="house seed of the test set (default: the bundle's training house); another one holds it out")
    parser.add_argument("--test-variant", default="A", choices=GREENHOUSE_DATES,
                        help="date of the test set (default %(default)s, the paper's test date)")
    parser.add_argument("--test-look", type=int, default=None,
                        help="look of the test set's house (floor, soil, paints, plant hue, light) drawn from this seed "
                             "(default: the house's default look)")
    parser.add_argument("--threshold", type=float, default=PAPER_THRESHOLD, help="operating threshold (default %(default)s)")
    parser.add_argument("--segmentation", default=DEFAULT_SEGMENTATION,
                        help="segmentation-baseline bundle; trained if missing (or with --retrain); 'none' skips the row")
    parser.add_argument("--retrain", action="store_true",
                        help="retrain the segmentation baseline from the training pipeline's work folder even if its bundle exists")
    parser.add_argument("--training-config", default=None, help="training pipeline YAML (default: config/training.yaml)")
    parser.add_argument("--work-dir", default=None, help="training pipeline work folder (default: the config's work_dir)")
    parser.add_argument("--kim-folds", type=int, default=10, help="cross-validation folds of Kim et al. (default %(default)s)")
    parser.add_argument("--kim-segments", type=int, default=300, help="SLIC superpixels per image (default %(default)s)")
    parser.add_argument("--kim-classifier", default="forest", choices=("forest", "logistic"))
    parser.add_argument("--no-kim", action="store_true", help="skip the Kim et al. row")
    parser.add_argument("--qualitative", type=int, default=5, help="columns (test images) of the qualitative figure")
    parser.add_argument("--device", default="cpu", help="torch device (default %(default)s)")


def _qualitative_positions(n: int, k: int) -> List[int]:
    if k <= 0 or n == 0:
        return []
    return sorted(set(np.linspace(0, n - 1, min(k, n)).round().astype(int).tolist()))


def _check_baseline_origin(seg_path: Path, tem_bundle: Path) -> None:
    """Warn when the segmentation baseline was initialized from another TEM bundle than the one evaluated."""
    from ..experiments.baselines.segmentation import file_sha256
    from ..model.bundle import read_meta

    origin = read_meta(seg_path).provenance.get("init_sha256")
    if origin is not None and origin != file_sha256(tem_bundle):
        log.warning("%s was initialized from another TEM bundle than %s (SHA-256 differs): rerun with --retrain", seg_path, tem_bundle)


def test_set_greenhouse(root: Path) -> Optional[Tuple[int, str, Optional[int]]]:
    """(house seed, date, look seed or None for the default look) of a rendered test set, from its
    recording's metadata; None for a recording that does not say (e.g. one not made by
    ``make_test_set``)."""
    from ..data.recording import Recording

    g = Recording(root).meta.get("greenhouse")
    if not isinstance(g, dict) or "seed" not in g or "variant" not in g:
        return None
    look = g.get("look_seed")
    return int(g["seed"]), str(g["variant"]), None if look is None else int(look)


def _describe(house: int, variant: str, look: Optional[int]) -> str:
    return f"house {house}, Greenhouse {variant}" + ("" if look is None else f", look {look}")


def run(args) -> int:
    from ..experiments.baselines.kim import KimConfig

    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    out = Path(args.out)
    test_root = Path(args.test_set)
    predictor = BundleTemPredictor(args.bundle, device=args.device)
    seeds = predictor.network.meta.provenance.get("seeds", {})
    house = args.test_house
    if house is None:
        house = int(seeds.get("greenhouse_seed", 0)) if isinstance(seeds, dict) else 0
    if not (test_root / "meta.json").is_file():
        from ..experiments.test_set import make_test_set

        log.info("test set %s not found: rendering %d views of %s (view seed %d)", test_root, args.frames,
                 _describe(house, args.test_variant, args.test_look), args.test_seed)
        make_test_set(test_root, frames=args.frames, seed=args.test_seed, greenhouse_seed=house, variant=args.test_variant,
                      look_seed=args.test_look)
    held = test_set_greenhouse(test_root)
    if held is not None and held != (house, args.test_variant, args.test_look):
        wanted = _describe(house, args.test_variant, args.test_look)
        print(f"trav_nav evaluate: {test_root} holds views of {_describe(*held)}, not {wanted}: "
              "give another --test-set (it is rendered if missing)")
        return 2
    size = tuple(predictor.network.meta.input_size)
    images = load_test_set(test_root, size=size)
    log.info("test set %s: %d images at %dx%d", test_root, len(images), *size)
    keep = _qualitative_positions(len(images), args.qualitative)

    results, kept_tem = evaluate_tem(predictor, images, threshold=args.threshold, keep=keep)

    kept_seg: Dict[int, np.ndarray] = {}
    if args.segmentation.lower() != "none":
        seg_path = Path(args.segmentation)
        if args.retrain or not seg_path.is_file():
            from ..experiments.baselines.segmentation_data import train_from_pipeline
            from ..training.config import load_config, update_config

            flags = {"device": args.device, **({"work_dir": args.work_dir} if args.work_dir else {})}
            cfg = update_config(load_config(args.training_config), flags)
            log.info("training the segmentation baseline into %s (work folder %s)", seg_path, cfg.work_dir)
            train_from_pipeline(args.bundle, seg_path, cfg, device=args.device, resume=not args.retrain)
        _check_baseline_origin(seg_path, Path(args.bundle))
        results["Segmentation"], kept_seg = evaluate_segmentation_bundle(seg_path, images, keep=keep, device=args.device)

    kept_kim: Dict[int, np.ndarray] = {}
    if not args.no_kim:
        config = KimConfig(n_segments=args.kim_segments, classifier=args.kim_classifier, folds=args.kim_folds)
        results["Kim et al."], kept_kim = evaluate_kim(images, config, keep=keep)

    provenance = {
        "bundle": str(args.bundle),
        "c": predictor.c,
        "test set": f"{test_root} ({len(images)} images"
                    + (f" of {_describe(*held)}" if held else "") + ", simulator ground truth)",
        "segmentation baseline": args.segmentation,
        "command": "trav_nav evaluate " + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in sorted(vars(args).items())
                                                   if k != "command" and v is not None and not isinstance(v, bool))
                   + (" --retrain" if args.retrain else ""),
    }
    paths = write_report(results, out, provenance)
    t = f"{args.threshold:.2f}"
    rows = {f"Raw ({t})": {p: kept_tem[p]["Raw"] for p in keep}, f"Refined ({t})": {p: kept_tem[p]["Refined"] for p in keep}}
    if kept_seg:
        rows["Segmentation"] = kept_seg
    if kept_kim:
        rows["Kim et al."] = kept_kim
    paths["qualitative.png"] = plot_qualitative(images, rows, out / "qualitative.png")
    print((out / "table.md").read_text())
    for p in paths.values():
        print(f"wrote {p}")
    return 0
