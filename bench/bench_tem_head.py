"""The cost of the TEM's head (``tem.hidden``: 0 = the paper's one conv, N = a 1x1 conv to N
channels and a ReLU before it): one training step and one held-out pass on cached features at
the training's sizes, and the deployed network's forward at 480x256 (eager fast path; with
--aoti also the compiled runtime, compiling once per head into --cache, about a minute each).
Timings interleave the heads, so that a machine's drift hits each alike.

    PYTHONPATH=src .venv/bin/python bench/bench_tem_head.py [--hidden 0 16 32] [--threads 2] [--aoti]
"""
import argparse
import tempfile
import time
from pathlib import Path
from typing import Callable, Dict, List

import numpy as np
import torch

from trav_nav.model.network import TravNet
from trav_nav.training.tem import pu_bce


def _median_ms(fns: Dict[str, Callable[[], None]], repeats: int) -> Dict[str, float]:
    times: Dict[str, List[float]] = {k: [] for k in fns}
    for fn in fns.values():
        fn()  # warm-up
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: 1000 * float(np.median(v)) for k, v in times.items()}


def _training_calls(hidden: int, kernel: int, crops: torch.Tensor, frames: torch.Tensor, y: torch.Tensor):
    torch.manual_seed(0)
    net = TravNet(scale=0.5, tem_kernel=kernel, tem_hidden=hidden)
    opt = torch.optim.Adam(net.tem_parameters(), lr=1e-4)

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        pu_bce(net.forward_tem(crops.float()), y).backward()
        opt.step()

    def heldout() -> None:
        with torch.no_grad():
            net.forward_tem(frames.float())

    return step, heldout


def _deploy_call(hidden: int, kernel: int, image: torch.Tensor):
    torch.manual_seed(0)
    net = TravNet(scale=2.0, tem_kernel=kernel, tem_hidden=hidden).eval()

    def forward() -> None:
        with torch.no_grad():
            net.forward_deploy(image)

    return forward


def _aoti_call(hidden: int, kernel: int, cache: Path, rgb: np.ndarray):
    from trav_nav.model.bundle import BundleMeta, load_bundle, save_bundle

    torch.manual_seed(0)
    net = TravNet(scale=2.0, tem_kernel=kernel, tem_hidden=hidden).eval()
    path = cache / f"bench_tem_hidden{hidden}_k{kernel}.bundle"
    save_bundle(path, net, BundleMeta(input_size=(rgb.shape[1], rgb.shape[0]), c=1.0, provenance={"data": "bench: untrained"}))
    bundle = load_bundle(path, threads=torch.get_num_threads(), runtime="aoti", compiled_cache=cache)
    return lambda: bundle.predict(rgb)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hidden", type=int, nargs="+", default=[0, 16, 32])
    ap.add_argument("--kernel", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--aoti", action="store_true", help="also time the compiled runtime (compiles each head once)")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "trav_nav_bench_tem_head")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    crops = torch.from_numpy(rng.standard_normal((8, 32, 128, 240)).astype(np.float16))  # tem.batch_size, crop size
    frames = torch.from_numpy(rng.standard_normal((8, 32, 256, 480)).astype(np.float16))
    y = torch.from_numpy(rng.integers(0, 2, (8, 1, 128, 240)).astype(np.float32))
    image = torch.randn(1, 3, 256, 480)
    rgb = rng.integers(0, 256, (256, 480, 3), dtype=np.uint8)
    calls: Dict[str, Callable[[], None]] = {}
    for h in args.hidden:
        calls[f"{h}|train step (8 crops 240x128)"], calls[f"{h}|held-out pass (8 frames 480x256)"] = \
            _training_calls(h, args.kernel, crops, frames, y)
        calls[f"{h}|network forward, eager (1 frame 480x256)"] = _deploy_call(h, args.kernel, image)
        if args.aoti:
            args.cache.mkdir(parents=True, exist_ok=True)
            calls[f"{h}|predict, aoti (1 frame 480x256)"] = _aoti_call(h, args.kernel, args.cache, rgb)
    ms = _median_ms(calls, args.repeats)
    print(f"threads {args.threads}, TEM kernel {args.kernel}, median of {args.repeats} interleaved runs [ms]")
    for h in args.hidden:
        print(f"tem.hidden {h:3d}: " + ", ".join(f"{k.split('|', 1)[1]} {v:.0f}" for k, v in ms.items() if k.startswith(f"{h}|")))


if __name__ == "__main__":
    main()
