"""INT8 post-training quantization of the bundle's network (OpenVINO + NNCF): speed and agreement.

The road to a 2x faster network that issue 17 names: quantize with a calibration set and check
that the outputs hold. Calibration: 42 simulated frames of house 0 (the committed bundle's
training house), greenhouses A and B, paths 0-2, every 5th simulator step from the path entry.
Evaluation: 42 frames of house 2 (neither trained nor tuned on), A and B, drawn the same way.

For every runtime, against the eager bundle on the evaluation frames: max and mean abs
difference of class probabilities and normalised traversability, the share of pixels whose
argmax label agrees, pixel accuracy against the simulator's classes (plant / artificial /
ground pixels), and the share of the plant pixels above the paper's 0.75. Then the ms per frame,
2 threads, in alternating rounds. Runtimes: eager bundle, ``runtime="aoti"`` (compiled into the
default cache if missing), OpenVINO fp32 and OpenVINO INT8 (``nncf.quantize``, default preset) of
the same ONNX export. Needs ``openvino`` and ``nncf``, which requirements.txt does not install:
without them it says so and exits 0.

    python bench/bench_int8.py
"""

import importlib.util
import logging
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_inference import H, W  # noqa: E402  (the network input size of every inference bench)

from trav_nav.base.classes import OTHER, PLANT  # noqa: E402
from trav_nav.base.constants import DEFAULT_BUNDLE, PAPER_THRESHOLD  # noqa: E402


def frames(seed, greenhouse, per_path=7, steps_between=5):
    """(rgb, classes) at the network size along paths 0-2 of one house (simulator, with noise)."""
    import cv2

    from trav_nav.sim.render import SensorRig
    from trav_nav.sim.simulator import Simulator, SimulatorConfig

    out = []
    for path in range(3):
        sim = Simulator(SimulatorConfig(seed=seed, greenhouse=greenhouse, start_path=path, start_offset=-0.8,
                                        rig=SensorRig(width=640, height=480)))
        for _ in range(per_path):
            f = sim.render_camera()
            out.append((cv2.resize(f.rgb, (W, H), interpolation=cv2.INTER_AREA),
                        cv2.resize(f.cls, (W, H), interpolation=cv2.INTER_NEAREST)))
            for _ in range(steps_between):
                sim.step(0.25, 0.0, 0.2)
        sim.close()
    return out


def main() -> int:
    missing = [m for m in ("openvino", "nncf", "onnx", "onnxscript") if importlib.util.find_spec(m) is None]
    if missing:
        print(f"bench_int8: skipped: {', '.join(missing)} not installed (not in requirements.txt)")
        return 0
    warnings.simplefilter("ignore")
    import nncf
    import openvino as ov
    import torch
    from bench_formats import bundle_runner, onnx_file, openvino_runner  # the same export and runners

    from trav_nav.model.bundle import load_bundle

    torch.set_num_threads(2)
    calib = [f[0] for f in frames(0, "A") + frames(0, "B")]
    held_out = frames(2, "A") + frames(2, "B")
    print(f"calibration: {len(calib)} frames of house 0 (A, B); evaluation: {len(held_out)} frames of house 2 (A, B)")
    with tempfile.TemporaryDirectory() as tmp:
        logging.disable(logging.WARNING)
        fp32 = ov.Core().read_model(onnx_file(str(DEFAULT_BUNDLE), tmp))
        logging.disable(logging.NOTSET)
    t0 = time.perf_counter()
    int8 = nncf.quantize(fp32, nncf.Dataset([c[None] for c in calib]), subset_size=len(calib))
    print(f"nncf.quantize: {time.perf_counter() - t0:.0f} s")
    runners = {
        "eager": bundle_runner(load_bundle(DEFAULT_BUNDLE, threads=2)),
        "aoti": bundle_runner(load_bundle(DEFAULT_BUNDLE, threads=2, runtime="aoti")),
        "ov-fp32": openvino_runner(fp32, 2),
        "ov-int8": openvino_runner(int8, 2),
    }
    reference = [runners["eager"](rgb) for rgb, _ in held_out]
    print(f"\n{'runtime':<8} {'max|dprob|':>10} {'max|dtrav|':>10} {'mean|dtrav|':>11} {'labels agree':>12} "
          f"{'acc vs sim':>10} {'plant > 0.75':>12}")
    for name, run in runners.items():
        dp, dt, mt, agree, plant_free = [], [], [], [], []
        correct = total = 0
        for (rgb, cls), (lab_ref, p_ref, t_ref) in zip(held_out, reference):
            lab, p, t = run(rgb)
            dp.append(float(np.abs(p - p_ref).max()))
            dt.append(float(np.abs(t - t_ref).max()))
            mt.append(float(np.abs(t - t_ref).mean()))
            agree.append(float((lab == lab_ref).mean()))
            known = cls < OTHER  # plant, artificial, ground
            correct += int((lab[known] == cls[known]).sum())
            total += int(known.sum())
            plant = lab == PLANT
            plant_free.append(float((t[plant] > PAPER_THRESHOLD).mean()) if plant.any() else 0.0)
        print(f"{name:<8} {max(dp):10.2e} {max(dt):10.2e} {np.mean(mt):11.2e} {100 * np.mean(agree):11.2f}% "
              f"{100 * correct / total:9.2f}% {100 * np.mean(plant_free):11.2f}%")
    rgb = held_out[3][0]
    for run in runners.values():
        for _ in range(5):
            run(rgb)
    times = {name: [] for name in runners}
    for r in range(6):
        for name in (list(runners) if r % 2 == 0 else list(runners)[::-1]):
            time.sleep(0.5)
            runners[name](rgb)
            for _ in range(5):
                t0 = time.perf_counter()
                runners[name](rgb)
                times[name].append(time.perf_counter() - t0)
    ref = float(np.median(times["eager"]))
    print(f"\nms per {W}x{H} frame, 2 threads, 30 frames each in 6 alternating rounds (load average {os.getloadavg()[0]:.2f})")
    for name, v in times.items():
        print(f"{name:<8} median {1e3 * np.median(v):6.1f}  min {1e3 * min(v):6.1f}  x eager {np.median(v) / ref:.2f}")
    print(f"versions: torch {torch.__version__}, openvino {ov.__version__}, nncf {nncf.__version__}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
