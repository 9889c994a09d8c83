"""SSM + TEM per 480x256 frame on this CPU in every deployment format considered for the bundle.

All candidates run in one process, side by side, with the same 2 threads and the same weights
(those of ``--bundle``), each wrapped to do what ``ModelBundle.predict`` does: take the
(H, W, 3) uint8 RGB image, run the network, and build a Prediction (argmax labels, class
probabilities, traversability). Candidates:

  reference     load_bundle(bundle).predict(rgb): the eager runtime (PyTorch; batch norms
                folded, 1x1 grouped convs dilated), what bundle format 2 runs by default
  torchscript   the same module scripted and frozen (torch.jit), what format 1 bundles ran
                until 2026-12-18 (TorchScript is deprecated in torch 2.13)
  aoti          load_bundle(bundle, runtime="aoti").predict(rgb): torch.export of the same
                module, compiled with AOTInductor (trav_nav.model.compiled; g++) into a
                temporary cache, with the runtime's recipe (grouped-conv rewrite, freezing)
  aoti-plain    the same, exported as it is and compiled with inductor's defaults: the
                runtime's package until 2026-12-22
  ort           torch.onnx.export (dynamo exporter) of DeployModel; onnxruntime CPU session,
                2 intra-op threads, intra-op spinning on (its default)
  ort-nospin    the same ONNX file and session, with session.intra_op.allow_spinning = 0
  openvino      openvino.Core.read_model of the same ONNX file, CPU, 2 threads, latency
                hint, f32 inference precision

The exported graphs take the (1, H, W, 3) uint8 image and permute it inside, as the bundle's
module gets a channels-last view. The ONNX export uses the unoptimised module (batch norms
unfolded, 1x1 convs undilated: the dilation is a PyTorch kernel-selection trick; neither changes
the result). A candidate whose package is missing or
whose export / compile fails is skipped with a one-line reason.

Every candidate's outputs for the same image are compared with the reference's (max abs
difference of class probabilities and traversability; required <= 1e-4). The frames are timed
in rounds that alternate the candidates (with a short pause before each block, so that one
runtime's spinning worker threads have gone to sleep before the next one runs), so that a
change in machine load hits them alike; the median and minimum ms per frame over all rounds
are printed, each also as a ratio to the reference's.

    python bench/bench_formats.py --bundle models/trav_nav_default.bundle --frames 30 --rounds 6
"""

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_inference import H, W, _image  # noqa: E402  (the same input size and test image)

TOL = 1e-4
Runner = Callable[[np.ndarray], Tuple[np.ndarray, np.ndarray, np.ndarray]]


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0] if text else ''}"[:200]


def _nhwc_model(bundle_file: str):
    """The bundle's inference module (unoptimised: the exporter folds batch norms itself) taking
    (1, H, W, 3) uint8, for the ONNX export."""
    from trav_nav.model import bundle as bundle_mod
    from trav_nav.model.compiled import NhwcModule

    net, meta = bundle_mod.load_network(bundle_file)
    return NhwcModule(bundle_mod.deploy_module(net, meta, optimize=False)).eval()


def _finish(probs, trav) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What ModelBundle.predict does after the forward: argmax labels on the CPU tensors."""
    import torch

    from trav_nav.model.bundle import argmax_labels

    p = probs[0] if isinstance(probs, torch.Tensor) else torch.from_numpy(probs[0])
    t = trav[0, 0] if isinstance(trav, torch.Tensor) else torch.from_numpy(trav[0, 0])
    return argmax_labels(p).numpy(), p.numpy(), t.numpy()


def build_reference(bundle_file: str, threads: int, tmp: str) -> Runner:
    from trav_nav.model.bundle import load_bundle

    return bundle_runner(load_bundle(bundle_file, threads=threads))


def bundle_runner(bundle) -> Runner:
    def run(rgb: np.ndarray):
        p = bundle.predict(rgb)
        return p.labels, p.class_probs, p.traversability
    return run


def build_torchscript(bundle_file: str, threads: int, tmp: str) -> Runner:
    import torch

    from trav_nav.model.bundle import load_bundle

    b = load_bundle(bundle_file, threads=threads)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        b.module = torch.jit.freeze(torch.jit.script(b.module).eval())
    return bundle_runner(b)


def build_aoti(bundle_file: str, threads: int, tmp: str) -> Runner:
    from trav_nav.model.bundle import load_bundle

    return bundle_runner(load_bundle(bundle_file, threads=threads, runtime="aoti", compiled_cache=os.path.join(tmp, "aoti")))


def build_aoti_plain(bundle_file: str, threads: int, tmp: str) -> Runner:
    """The AOTInductor package as the runtime built it until 2026-12-22: the module exported as it
    is, inductor's defaults (no grouped-conv rewrite, no freezing)."""
    import torch._inductor as inductor

    from trav_nav.model import compiled
    from trav_nav.model.bundle import load_bundle

    b = load_bundle(bundle_file, threads=threads)
    path = compiled.compile_package(b.module, b.meta.input_size, os.path.join(tmp, "plain" + compiled.SUFFIX), optimize=False)
    b.module = compiled.AotiModule(inductor.aoti_load_package(str(path)), path)
    return bundle_runner(b)


def onnx_file(bundle_file: str, tmp: str) -> str:
    """The bundle's unoptimised inference module exported to ONNX (dynamo) in ``tmp`` (once)."""
    path = os.path.join(tmp, "trav_nav.onnx")
    if os.path.exists(path):
        return path
    import onnx  # noqa: F401  (the exporter needs it; fail here with a clear reason)
    import torch

    model = _nhwc_model(bundle_file)
    example = torch.from_numpy(_image()[None].copy())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (example,), path, input_names=["image"], output_names=["probs", "trav"],
                          dynamo=True, external_data=False)
    return path


def _build_ort(bundle_file: str, threads: int, tmp: str, spin: bool) -> Runner:
    import onnxruntime as ort

    path = onnx_file(bundle_file, tmp)
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])

    def run(rgb: np.ndarray):
        probs, trav = sess.run(None, {"image": rgb[None]})
        return _finish(probs, trav)
    return run


def build_ort(bundle_file: str, threads: int, tmp: str) -> Runner:
    return _build_ort(bundle_file, threads, tmp, spin=True)


def build_ort_nospin(bundle_file: str, threads: int, tmp: str) -> Runner:
    return _build_ort(bundle_file, threads, tmp, spin=False)


def openvino_runner(model, threads: int) -> Runner:
    """An ``openvino.Model`` (e.g. read from the ONNX export, or quantized) on the CPU with
    ``threads`` threads, latency hint, f32 inference precision."""
    import openvino as ov

    compiled = ov.Core().compile_model(model, "CPU", {
        "INFERENCE_NUM_THREADS": threads, "PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": "f32"})
    req = compiled.create_infer_request()
    out_p, out_t = compiled.outputs[0], compiled.outputs[1]

    def run(rgb: np.ndarray):
        res = req.infer({0: rgb[None]})
        return _finish(res[out_p], res[out_t])
    return run


def build_openvino(bundle_file: str, threads: int, tmp: str) -> Runner:
    import openvino as ov

    return openvino_runner(ov.Core().read_model(onnx_file(bundle_file, tmp)), threads)


CANDIDATES: Dict[str, Tuple[Optional[str], Callable[[str, int, str], Runner]]] = {
    "reference": (None, build_reference),
    "torchscript": (None, build_torchscript),
    "aoti": (None, build_aoti),
    "aoti-plain": (None, build_aoti_plain),
    "ort": ("onnxruntime", build_ort),
    "ort-nospin": ("onnxruntime", build_ort_nospin),
    "openvino": ("openvino", build_openvino),
}


def _versions() -> str:
    import importlib

    out = []
    for name in ["torch", "onnx", "onnxscript", "onnxruntime", "openvino"]:
        try:
            out.append(f"{name} {importlib.import_module(name).__version__}")
        except Exception:  # noqa: BLE001 - missing or broken package: just say so
            out.append(f"{name} missing")
    return ", ".join(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bundle", default="models/trav_nav_default.bundle")
    parser.add_argument("--frames", type=int, default=30, help="timed frames per candidate (over all rounds)")
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--pause", type=float, default=0.5, help="seconds of idle before each candidate's block")
    parser.add_argument("--candidates", nargs="+", choices=list(CANDIDATES), default=list(CANDIDATES))
    args = parser.parse_args()
    warnings.simplefilter("ignore", DeprecationWarning)
    import importlib.util

    import torch

    torch.set_num_threads(args.threads)
    rgb = _image()
    runners: Dict[str, Runner] = {}
    outputs: Dict[str, Tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    skipped: List[str] = []
    names = ["reference"] + [c for c in args.candidates if c != "reference"]
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            pkg, build = CANDIDATES[name]
            if pkg is not None and importlib.util.find_spec(pkg) is None:
                skipped.append(f"{name}: skipped, package {pkg} is not installed")
                continue
            t0 = time.perf_counter()
            try:
                run = build(args.bundle, args.threads, tmp)
                for _ in range(args.warmup):
                    out = run(rgb)
            except Exception as e:  # noqa: BLE001 - report the candidate as failed, bench the others
                skipped.append(f"{name}: skipped, build failed: {_first_line(e)}")
                continue
            print(f"{name}: built and warmed up in {time.perf_counter() - t0:.1f} s", flush=True)
            runners[name] = run
            outputs[name] = out
        per_round = [args.frames // args.rounds + (1 if r < args.frames % args.rounds else 0) for r in range(args.rounds)]
        times: Dict[str, List[float]] = {n: [] for n in runners}
        load = " ".join(f"{v:.2f}" for v in os.getloadavg())
        for r, n_frames in enumerate(per_round):
            order = list(runners) if r % 2 == 0 else list(runners)[::-1]
            for name in order:
                run = runners[name]
                time.sleep(args.pause)
                run(rgb)  # one untimed frame after the pause
                for _ in range(n_frames):
                    t0 = time.perf_counter()
                    run(rgb)
                    times[name].append(time.perf_counter() - t0)
    if "reference" not in outputs:
        print("\n".join(skipped))
        return 1
    ref = outputs["reference"]
    ref_med = float(np.median(times["reference"])) * 1000
    ref_min = float(min(times["reference"])) * 1000
    print(f"\nms per {W}x{H} frame, {args.threads} threads, {args.frames} frames per candidate in {args.rounds} "
          f"alternating rounds (load average before: {load}, after: {' '.join(f'{v:.2f}' for v in os.getloadavg())})")
    print(f"{'candidate':<11} {'median':>7} {'min':>7} {'median/ref':>10} {'min/ref':>8}   "
          f"max|diff| vs reference (probs, trav)  labels differ")
    for name in runners:
        med = float(np.median(times[name])) * 1000
        mn = float(min(times[name])) * 1000
        o = outputs[name]
        dp = float(np.abs(o[1] - ref[1]).max())
        dt = float(np.abs(o[2] - ref[2]).max())
        ok = "ok" if max(dp, dt) <= TOL else f"FAIL (> {TOL:g})"
        nlab = int((o[0] != ref[0]).sum())
        print(f"{name:<11} {med:7.1f} {mn:7.1f} {med / ref_med:10.2f} {mn / ref_min:8.2f}   "
              f"{dp:.1e}, {dt:.1e} {ok:<4} {nlab:>6} px")
    for line in skipped:
        print(line)
    print(f"versions: {_versions()}; machine: {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
