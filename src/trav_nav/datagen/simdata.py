"""Training data from the simulator, standing in for the real data of the paper:

- ``sources/<domain>/``: labelled source datasets (CamVid, Cityscapes, Freiburg Forest
  stand-ins) written in each dataset's published label format by
  :func:`trav_nav.data.sources.write_source_sample`, so that training reads them with the same
  readers as the real datasets;
- ``greenhouse_A/``: unlabeled target images from random plausible camera poses in Greenhouse A,
  in one look or several (``simulate.target_looks``)
  (a recording folder; its ground truth is stored apart and used only to evaluate);
- ``greenhouse_B/``: the recorded traversal of Greenhouse B (:mod:`trav_nav.datagen.record`), from which the
  traversability masks are built;
- ``traversal_<date>/``: the same traversal on the house's other dates (``simulate.extra_traversals``),
  further drives for the masks and the TEM.

A run on a robot's own drive (``build-model --bag``) needs only the source stand-ins of the
domains that ``sources.roots`` leaves unset (:func:`step_source_stand_ins`).
"""

import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Dict, List, Optional, Sequence, Tuple

import numpy as np
from tqdm import tqdm

from ..base.geometry import invert
from ..base.io_utils import write_json_atomic
from ..data.recording import RecordedFrame, RecordingWriter
from ..data.sources import write_source_sample

if TYPE_CHECKING:
    from ..training.config import TrainingConfig

log = logging.getLogger(__name__)


def split_frames(n: int, parts: int) -> List[int]:
    """``n`` frames split into ``parts`` blocks as equal as they can be (the first ones one longer)."""
    if parts < 1:
        raise ValueError(f"need at least one part, got {parts}")
    return [n // parts + (1 if j < n % parts else 0) for j in range(parts)]


def source_scene_seeds(seed: int, scenes: int) -> List[Tuple[int, bool]]:
    """(scene seed, varied look) of each scene of a source domain: the domain's own scene first,
    then ``scenes - 1`` scenes with another layout and another light and ground
    (:class:`trav_nav.sim.sources.SourceDomainConfig` ``look``)."""
    return [(seed + 100 * j, j > 0) for j in range(scenes)]


def export_source_domain(domain: str, root: Path, n: int, seed: int, width: int, height: int, split: str = "train",
                         scenes: int = 1) -> int:
    """Render ``n`` labelled frames of a source domain into ``root`` in the dataset's format,
    spread over ``scenes`` scenes (:func:`source_scene_seeds`)."""
    from ..sim.sources import SourceDomainConfig
    from ..sim.world import build_source_scene
    from .sampling import sample_frames

    i = 0
    with tqdm(total=n, desc=f"source {domain}", mininterval=2.0) as bar:
        for (scene_seed, look), count in zip(source_scene_seeds(seed, scenes), split_frames(n, scenes)):
            scene = build_source_scene(SourceDomainConfig(domain=domain, look=look), seed=scene_seed)
            rng = np.random.default_rng([scene_seed, 17])
            for f in sample_frames(scene, count, rng, width, height):
                write_source_sample(domain, root, split, f"{i:06d}", f.rgb, f.part)
                i += 1
                bar.update(1)
    return n


def target_look_seeds(looks: int) -> List[Optional[int]]:
    """Look seeds of the target views: the house's default look, then looks 1 .. ``looks`` - 1
    (:class:`trav_nav.sim.greenhouse.GreenhouseConfig`). The evaluations' held-out looks are
    1002, 1003 and 1004 (``make reproduce``, ``make map-threshold``), beyond any training look."""
    if looks < 1:
        raise ValueError(f"need at least one look, got {looks}")
    return [None] + list(range(1, looks))


def record_random_views(variant: str, out: Path, n: int, seed: int, width: int, height: int, looks: int = 1) -> int:
    """Unlabeled target images: ``n`` random views of the greenhouse as a recording folder,
    spread in blocks over ``looks`` looks of the same house (:func:`target_look_seeds`; 1: the
    default look only, as the paper's single greenhouse).

    Poses are the sampled camera poses (not a trajectory); ground truth goes into gt_class/,
    gt_trav/ for evaluation only.
    """
    from ..sim.render import SensorRig
    from ..sim.world import GreenhouseConfig, build_greenhouse
    from .sampling import sample_frames

    look_seeds = target_look_seeds(looks)
    rig = SensorRig(width=width, height=height)
    T_camera_base = invert(rig.T_base_camera)
    rng = np.random.default_rng([seed, 23, ord(variant)])
    house = dict(seed=seed, variant=variant, **({} if looks == 1 else dict(looks=list(look_seeds))))
    i = 0
    with RecordingWriter(out, rig.camera, rig.T_base_camera, source=f"simulator: random views of greenhouse {variant}"
                         + ("" if looks == 1 else f" in {looks} looks"), greenhouse=house) as writer, \
            tqdm(total=n, desc=f"greenhouse {variant}", mininterval=2.0) as bar:
        for look, count in zip(look_seeds, split_frames(n, looks)):
            scene = build_greenhouse(GreenhouseConfig(seed=seed, variant=variant, look_seed=look))
            for f in sample_frames(scene, count, rng, width, height):
                writer.add(RecordedFrame(float(i), f.rgb, f.depth, f.T_world_camera, f.T_world_camera @ T_camera_base),
                           gt_class=f.cls, gt_trav=f.trav)
                i += 1
                bar.update(1)
    return n


def record_straight_drive(variant: str, out: Path, seed: int, width: int, height: int, step: float = 0.1,
                          paths: int = 0, start: float = -0.8, stop: float = 0.3) -> int:
    """A kinematic drive along the centre line of each path of the greenhouse (a simple traversal).

    Frames every ``step`` metres from ``start`` before the path's start to ``stop`` past its end;
    ``paths`` = 0: all paths. Used by tests; the pipeline uses ``trav_nav record``.
    """
    from ..base.geometry import planar_transform
    from ..sim.render import Renderer, SensorRig
    from ..sim.world import GreenhouseConfig, build_greenhouse

    scene = build_greenhouse(GreenhouseConfig(seed=seed, variant=variant))
    rig = SensorRig(width=width, height=height)
    rng = np.random.default_rng([seed, 29])
    n = 0
    with Renderer(scene, width, height, rig.camera) as renderer, RecordingWriter(
            out, rig.camera, rig.T_base_camera, source=f"simulator: straight drive through greenhouse {variant}",
            greenhouse=dict(seed=seed, variant=variant)) as writer:
        for path in scene.paths[: paths or len(scene.paths)]:
            for s in np.arange(start, path.length + stop, step):
                p = path.point(float(s))
                T_map_base = planar_transform(float(p[0]), float(p[1]), path.heading)
                f = renderer.render(T_map_base @ rig.T_base_camera, rng, stamp=0.1 * n)
                writer.add(RecordedFrame(0.1 * n, f.rgb, f.depth, f.T_world_camera, T_map_base), gt_class=f.cls, gt_trav=f.trav)
                n += 1
    return n


def record_traversal(variant: str, out: Path, seed: int, width: int, height: int, rate: float, max_time: float) -> int:
    """The robot's traversal of the greenhouse (:func:`trav_nav.datagen.record.record`, as
    ``trav_nav record --greenhouse <variant> --rate <rate>``), stopped after ``max_time`` seconds
    of simulated time (0: the whole traversal); returns the number of frames."""
    from ..sim.render import SensorRig
    from ..sim.simulator import SimulatorConfig
    from .record import TraversalConfig, record

    sim = SimulatorConfig(seed=seed, greenhouse=variant, rig=SensorRig(width=width, height=height))
    return record(sim, TraversalConfig(camera_rate=rate, max_time=max_time), str(out))


def _done(path: Path, key: Dict) -> bool:
    marker = path / ".simulated.json"
    return marker.is_file() and json.loads(marker.read_text()) == key


def _mark(path: Path, key: Dict) -> None:
    write_json_atomic(path / ".simulated.json", key)


def simulate_sources(cfg: "TrainingConfig", data_dir: Path, domains: Sequence[str]) -> Dict:
    """The source-domain stand-ins of ``domains`` into ``data_dir/sources/<domain>`` (kept when
    complete with the same settings); returns ``{"source_<domain>": images}``."""
    sc = cfg.simulate
    w, h = cfg.input_width, cfg.input_height
    summary: Dict = {}
    for domain in domains:
        k = cfg.sources.domains.index(domain)  # the seed follows the domain's place in sources.domains
        root = data_dir / "sources" / domain
        key = {"domain": domain, "n": sc.source_frames, "seed": sc.source_seed + k, "size": [w, h],
               **({} if sc.source_scenes == 1 else {"scenes": sc.source_scenes})}
        if not _done(root, key):
            export_source_domain(domain, root, key["n"], key["seed"], w, h, scenes=sc.source_scenes)
            _mark(root, key)
        summary[f"source_{domain}"] = key["n"]
    return summary


def simulate_training_data(cfg: "TrainingConfig", data_dir: Path) -> Dict:
    """All simulator data of the pipeline into ``data_dir`` (see the module docstring).

    A part whose folder was completed with the same settings (marker ``.simulated.json``) is
    kept, so that a rerun after an interruption does not render everything again.
    """
    sc = cfg.simulate
    summary = simulate_sources(cfg, data_dir, cfg.sources.domains)
    cw, ch = sc.camera_width, sc.camera_height
    seed = sc.greenhouse_seed
    key = {"n": sc.target_frames, "seed": seed, "size": [cw, ch], **({} if sc.target_looks == 1 else {"looks": sc.target_looks})}
    if not _done(data_dir / "greenhouse_A", key):
        record_random_views("A", data_dir / "greenhouse_A", key["n"], seed, cw, ch, looks=sc.target_looks)
        _mark(data_dir / "greenhouse_A", key)
    summary["greenhouse_A"] = key["n"]
    rate, max_time = sc.traversal_rate, sc.traversal_max_time
    key = {"seed": seed, "size": [cw, ch], "rate": rate, "max_time": max_time}
    for variant, name in [("B", "greenhouse_B")] + [(v, f"traversal_{v}") for v in sc.extra_traversals]:
        if not _done(data_dir / name, key):
            record_traversal(variant, data_dir / name, seed, cw, ch, rate, max_time)
            _mark(data_dir / name, key)
        summary[name] = json.loads((data_dir / name / "meta.json").read_text())["num_frames"]
    return summary


def step_source_stand_ins(cfg: "TrainingConfig") -> Dict:
    """The pipeline step ``source-stand-ins`` of a drive's bag (``build-model --bag``): the
    simulator's stand-ins for the source domains that ``sources.roots`` leaves unset, so that a
    run needs nothing but the bag; the step's summary names every domain's data, ``stand-in`` or
    its folder (a training warning says when a drive's bundle learnt from stand-ins). Distributed:
    rank 0 exports, the others wait."""
    from ..training.distributed import barrier
    from ..training.pipeline import print_warnings, start_step, update_report, work_dir

    ctx = start_step(cfg, "source-stand-ins")
    missing = [d for d in cfg.sources.domains if not cfg.sources.roots.get(d)]
    summary: Dict = {d: ("stand-in" if d in missing else cfg.sources.roots[d]) for d in cfg.sources.domains}
    if ctx.is_main:
        if missing:
            print(f"source-stand-ins: sources.roots has no folder for {', '.join(missing)}: their source models learn from the "
                  "simulator's stand-ins (point sources.roots.<domain> at the real dataset for a real greenhouse)", flush=True)
        simulate_sources(cfg, work_dir(cfg) / "data", missing)
        print_warnings(update_report(cfg, "source_data", summary), "source_data")
    barrier(ctx)
    return summary


def step_simulate(cfg: "TrainingConfig") -> Dict:
    """The pipeline step ``simulate-data``: :func:`simulate_training_data` into ``<work_dir>/data``
    (distributed: rank 0 simulates, the others wait)."""
    from ..training.distributed import barrier
    from ..training.pipeline import start_step, update_report, work_dir

    ctx = start_step(cfg, "simulate")
    summary: Dict = {}
    if ctx.is_main:
        summary = simulate_training_data(cfg, work_dir(cfg) / "data")
        update_report(cfg, "simulate", summary)
    barrier(ctx)
    return summary
