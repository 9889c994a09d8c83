"""Inference time of SSM + TEM per 480x256 frame on this CPU, before and after each optimisation.

Each step adds one optimisation to the previous one and runs in its own process (heap
settings are process-wide), with the ``MALLOC_*`` variables removed from its environment so
that only the step's own settings apply. Steps:

  0 baseline     eager DeployModel, reference forward, NCHW float copy of the image, no_grad
  1 +malloc      glibc heap keeps freed memory (trav_nav.model.runtime.tune_malloc)
  2 +foldbn      batch norms folded into their convs (trav_nav.model.runtime.fold_batch_norms)
  3 +chlast      channels-last input: a zero-copy view of the (H, W, 3) uint8 image
  4 +infer       torch.inference_mode, preallocated resize buffer
  5 +fastTEM     TravNet.forward_deploy: TEM taps projected before upsampling
  6 +1x1dil      grouped 1x1 convs dilated (same result; oneDNN kernel also with 1 thread)
  7 bundle       ModelBundle.predict of a bundle file, eager runtime
  8 aoti         the same, runtime "aoti": the network compiled with AOTInductor for this machine
                 (compiled once per run into a temporary cache, shared by the rounds; what the
                 perception node runs with runtime auto after `trav_nav bundle-compile`)

Every step's outputs for the same image are compared with step 0's (max abs difference of
class probabilities and traversability). Rounds alternate the steps so that a change in
machine load hits them alike; the best round's median, the overall minimum and median, and
the process CPU time per frame (all threads; spinning OpenMP threads count) are printed.
The bundle (both runtimes) is also timed with the other ``--threads`` counts.

    python bench/bench_inference.py                       # s = 2.0 and 1.0, random weights
    python bench/bench_inference.py --bundle models/x.tnb # weights (and s) of a bundle
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Dict, List

import numpy as np

STEPS = ["baseline", "+malloc", "+foldbn", "+chlast", "+infer", "+fastTEM", "+1x1dil", "bundle", "aoti"]
W, H = 480, 256


def _image(seed: int = 0) -> np.ndarray:
    import cv2

    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (H // 8, W // 8, 3), dtype=np.uint8)
    return cv2.resize(small, (W, H), interpolation=cv2.INTER_CUBIC)  # smooth, image-like content


def child(args: argparse.Namespace) -> None:
    warnings.simplefilter("ignore", DeprecationWarning)
    step = STEPS.index(args.step)
    import torch

    from trav_nav.model import bundle as bundle_mod
    from trav_nav.model.network import DeployModel
    from trav_nav.model.runtime import fold_batch_norms, route_grouped_pointwise_to_onednn, tune_malloc

    threads = args.threads[0] if isinstance(args.threads, list) else args.threads
    torch.set_num_threads(threads)
    if step >= 1:
        tune_malloc()
    rgb = _image()
    if step >= 7:
        b = bundle_mod.load_bundle(args.bundle_file, threads=threads, runtime="aoti" if step == 8 else "eager",
                                   compiled_cache=args.cache)

        def run() -> tuple:
            p = b.predict(rgb)
            return p.class_probs, p.traversability
    else:
        net, meta = bundle_mod.load_network(args.bundle_file)
        if step >= 6:
            route_grouped_pointwise_to_onednn(net)
        if step >= 2:
            fold_batch_norms(net)
        model = DeployModel(net, meta.c, meta.mean, meta.std, fast=step >= 5).eval()
        buf = np.empty((H, W, 3), np.uint8)
        grad_ctx = torch.inference_mode if step >= 4 else torch.no_grad

        def run() -> tuple:
            img = buf if step >= 4 else np.empty((H, W, 3), np.uint8)
            img[...] = rgb  # stands in for the resize of a camera image
            if step >= 3:
                x = torch.from_numpy(img)[None].permute(0, 3, 1, 2)
            else:
                x = torch.from_numpy(img).permute(2, 0, 1)[None].contiguous().float()
            with grad_ctx():
                probs, trav = model(x)
            return probs[0].numpy(), trav[0, 0].numpy()

    for _ in range(args.warmup):
        run()
    times, cpu = [], []
    for _ in range(args.frames):
        t0, c0 = time.perf_counter(), time.process_time()
        out = run()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    np.savez(args.out, probs=out[0], trav=out[1])
    print(json.dumps({"times": times, "cpu": cpu}))


def _run_child(step: str, threads: int, args: argparse.Namespace, bundle_file: str, out: str) -> Dict[str, List[float]]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    src = str(Path(__file__).resolve().parents[1] / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, __file__, "--child", "--step", step, "--bundle-file", bundle_file, "--out", out,
           "--cache", os.path.join(os.path.dirname(out), "aoti"),
           "--frames", str(args.frames), "--warmup", str(args.warmup), "--threads", str(threads)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"step {step} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def bench_scale(args: argparse.Namespace, bundle_file: str, label: str, tmp: str) -> None:
    steps = STEPS if args.steps is None else args.steps
    runs = [(s, args.threads[0]) for s in steps] + [(s, t) for t in args.threads[1:] for s in ("bundle", "aoti") if s in steps]
    rounds: Dict[tuple, List[Dict[str, List[float]]]] = {r: [] for r in runs}
    load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    for _ in range(args.rounds):
        for s, t in runs:
            rounds[(s, t)].append(_run_child(s, t, args, bundle_file, os.path.join(tmp, f"{s}-{t}.npz")))
    ref = np.load(os.path.join(tmp, f"{steps[0]}-{args.threads[0]}.npz"))
    print(f"\n{label}: ms per {W}x{H} frame, {args.frames} frames x {args.rounds} rounds "
          f"(load average before: {load}, after: {' '.join(f'{v:.2f}' for v in os.getloadavg())})")
    print(f"{'step':<10} {'threads':>7} {'best-round median':>18} {'min':>7} {'all median':>11} {'cpu ms':>7} "
          f"{'x ' + steps[0]:>11}   max|diff| vs {steps[0]} (probs, trav)")
    first = min(np.median(r["times"]) for r in rounds[runs[0]]) * 1000
    for s, t in runs:
        rs = rounds[(s, t)]
        med = min(np.median(r["times"]) for r in rs) * 1000
        mn = min(min(r["times"]) for r in rs) * 1000
        allmed = np.median(np.concatenate([r["times"] for r in rs])) * 1000
        cpu = min(np.median(r["cpu"]) for r in rs) * 1000
        o = np.load(os.path.join(tmp, f"{s}-{t}.npz"))
        dp = float(np.abs(o["probs"] - ref["probs"]).max())
        dt = float(np.abs(o["trav"] - ref["trav"]).max())
        print(f"{s:<10} {t:7d} {med:18.1f} {mn:7.1f} {allmed:11.1f} {cpu:7.1f} {med / first:11.2f}   {dp:.2e}, {dt:.2e}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", type=float, nargs="+", default=[2.0, 1.0], help="ESPNetv2 scales (random weights)")
    parser.add_argument("--bundle", help="bench this bundle's network instead of random weights")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, nargs="+", default=[2, 1],
                        help="torch threads: all steps run with the first; the bundle also with the others")
    parser.add_argument("--steps", nargs="+", choices=STEPS, help="only these steps (default: all)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--step", help=argparse.SUPPRESS)
    parser.add_argument("--bundle-file", help=argparse.SUPPRESS)
    parser.add_argument("--cache", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        if args.bundle:
            bench_scale(args, args.bundle, f"bundle {args.bundle}", tmp)
            return 0
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
        warnings.simplefilter("ignore", DeprecationWarning)
        from trav_nav.model.bundle import init_bundle

        for s in args.scale:
            path = os.path.join(tmp, f"s{s}.tnb")
            init_bundle(path, scale=s, seed=0)
            bench_scale(args, path, f"s = {s} (freshly initialised weights)", tmp)
    print(f"machine: {os.cpu_count()} cores; load average = runnable processes (other work shares the cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
