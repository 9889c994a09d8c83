"""Distributed training run for real: ``torchrun --standalone --nproc_per_node=2`` (gloo, CPU) on tiny
synthetic data, against one process.

This file is both the test and the worker: pytest launches ``python -m torch.distributed.run ...
this_file.py PHASE ROOT`` twice (``run``, then ``resume`` in fresh processes) and checks what the
two ranks wrote into ROOT.

What is compared, and to which tolerance:

* TEM (:func:`~trav_nav.training.tem.train_tem`, the package's own function): 2 processes with
  batch 2 against one process with batch 4 on the same frames, crops (with ``IGNORE`` pixels, 5
  training frames so that the last step has 1 frame: rank 1's batch is empty). The TEM is one conv
  without batch statistics and its gradients are averaged weighted by counted pixels, so both runs
  take the same steps; only the order of float32 sums differs. Tolerance ``TOL`` = 1e-5 (max abs
  difference of the TEM's parameters after 3 epochs, held-out losses, c).
* Gradient averaging of DDP (:func:`~trav_nav.training.distributed.wrap_model`,
  :func:`~trav_nav.training.distributed.make_sampler`, :func:`~trav_nav.training.distributed.reduce_mean`)
  on a small module without batch norm: rank r gets perm[r::2] of the sampler's permutation, one
  process with batch 2b over the same permutation sees the same samples per step, and DDP averages
  the gradients of per-sample mean losses, so the parameters after 6 Adam steps agree to ``TOL``
  (float32 rounding only).
* SSM (:func:`~trav_nav.training.ssm.train_ssm`): TravNet has batch norm, whose statistics are per
  process batch, and each rank draws its own crops, so 2 processes cannot equal one; checked instead:
  both ranks finish with the same history, the training loss falls, parameters and buffers are
  identical on both ranks at every epoch end (exactly, 0.0), and rank 0 alone writes.
* Rank 0 alone writes: an audit hook in each worker records every file opened for writing,
  created, renamed or removed under ROOT/out; rank 1's list must be empty, and the output folders
  hold exactly the expected files (no temporary or partial file).
* Resume: runs interrupted after epoch 1 (an exception out of the epoch-end barrier on both ranks,
  after rank 0's checkpoint) are resumed by new processes and end where the uninterrupted runs
  end (``TOL``; every epoch seeds its own sampler, crops and learning rate).

Skipped only if torch.distributed or gloo is unavailable. Two torchrun launches of a few seconds each.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.distributed as dist

NPROC = 2
TOL = 1e-5
SCALE, TEM_KERNEL = 0.5, 3
TEM_BATCH = 2  # per process; one process uses NPROC * TEM_BATCH
CUT_AFTER = 1  # the interrupted runs stop after this many epochs
OUT = "out"  # ROOT/out: everything the training functions write (audited)


# ----------------------------------------------------------------------------- shared by the test and the workers
def _tem_config(batch_size: int):
    from trav_nav.training.tem import TemConfig

    return TemConfig(epochs=3, batch_size=batch_size, lr=5e-3, lr_factor=4.0, lr_up_epochs=1.0, lr_down_epochs=2.0, patience=0,
                     heldout_fraction=0.3, heldout_block=2, crop_width=16, crop_height=12, unlabeled="all", seed=5,
                     loss="bce", negatives="none")  # the paper's TEM: the masks here carry no known negatives


def _fit_config():
    from trav_nav.training.common import FitConfig

    return FitConfig(epochs=3, batch_size=2, lr=3e-3, weight_decay=0.0, crop_width=32, crop_height=32, hflip=True, patience=0,
                     max_steps_per_epoch=0, class_weight_max=0.0, seed=3)


def _write_inputs(root: Path) -> None:
    """Tiny synthetic data: TEM features / targets (with IGNORE pixels), SSM images / labels, a TravNet init."""
    from trav_nav.model.network import TEM_IN_CHANNELS, TravNet
    from trav_nav.training.tem import IGNORE

    rng = np.random.default_rng(0)
    features = rng.normal(size=(7, TEM_IN_CHANNELS, 16, 24)).astype(np.float32)  # 5 train + 2 held-out frames
    targets = (features[:, 0] + 0.5 * features[:, 1] > 0.3).astype(np.uint8)
    targets[features[:, 2] > 1.2] = IGNORE
    blocks = rng.integers(0, 4, (9, 6, 8))  # class per 8x8 block; 3 = "other" (ignored by the SSM)
    labels = np.kron(blocks, np.ones((8, 8), dtype=np.int64)).astype(np.uint8)  # (9, 48, 64)
    colours = np.array([[40, 160, 40], [150, 150, 160], [120, 90, 60], [200, 220, 255]], dtype=np.int64)
    images = np.clip(colours[labels] + rng.integers(-30, 31, labels.shape + (3,)), 0, 255).astype(np.uint8)
    np.savez(root / "data.npz", features=features, targets=targets, images=images, labels=labels)
    torch.manual_seed(0)
    torch.save(TravNet(num_classes=3, scale=SCALE, tem_kernel=TEM_KERNEL).state_dict(), str(root / "tem_init.pt"))


def _load_inputs(root: Path):
    d = np.load(root / "data.npz")
    return {k: d[k] for k in d.files}


def _tem_net(root: Path):
    from trav_nav.model.network import TravNet

    net = TravNet(num_classes=3, scale=SCALE, tem_kernel=TEM_KERNEL)
    net.load_state_dict(torch.load(str(root / "tem_init.pt"), weights_only=True))
    return net


def _flat(tensors) -> list:
    return torch.cat([t.detach().double().reshape(-1) for t in tensors]).tolist()


# ----------------------------------------------------------------------------- worker (under torchrun)
class _Interrupted(Exception):
    pass


def _audit_writes(root: Path, record: list) -> None:
    """Record (event, path) of every write-like file operation under ``root`` in this process."""
    prefix = os.path.abspath(str(root)) + os.sep
    write_flags = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND

    def path_of(p):
        if isinstance(p, int) or p is None:
            return None
        p = os.path.abspath(os.fsdecode(os.fspath(p)))
        return p if p.startswith(prefix) else None

    def hook(event, args):
        if event == "open":
            p, mode, flags = path_of(args[0]), args[1], args[2]
            if p and ((mode is not None and any(c in mode for c in "wax+")) or (mode is None and flags & write_flags)):
                record.append((event, p))
        elif event in ("os.rename", "os.remove", "os.mkdir", "os.rmdir", "os.truncate", "os.symlink", "os.link", "shutil.rmtree",
                       "shutil.move", "shutil.copyfile"):
            for a in args[:2]:
                p = path_of(a) if isinstance(a, (str, bytes, os.PathLike)) else None
                if p:
                    record.append((event, p))

    sys.addaudithook(hook)


def _toy_ddp(ctx) -> dict:
    """A BN-free module through wrap_model / make_sampler / reduce_mean against one process with batch NPROC * b."""
    import copy

    import torch.nn.functional as F
    from torch import nn

    from trav_nav.training.common import _Indices
    from trav_nav.training.distributed import make_sampler, reduce_mean, wrap_model

    n, b, seed = 12, 2, 3
    torch.manual_seed(1)
    x, y = torch.randn(n, 5), torch.randn(n, 1)
    model = nn.Sequential(nn.Linear(5, 8), nn.Tanh(), nn.Linear(8, 1))
    ref = copy.deepcopy(model)
    init = [p.detach().clone() for p in model.parameters()]
    ddp = wrap_model(model, ctx)
    opt, ref_opt = torch.optim.Adam(model.parameters(), lr=1e-2), torch.optim.Adam(ref.parameters(), lr=1e-2)
    sampler = make_sampler(_Indices(n), ctx, shuffle=True, seed=seed)
    sampler_ok, loss_diff = True, 0.0
    for epoch in range(2):
        sampler.set_epoch(epoch)
        mine = list(sampler)
        perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed + epoch)).tolist()  # DistributedSampler's order
        sampler_ok &= mine == perm[ctx.rank::ctx.world_size]
        total, count, ref_losses = 0.0, 0, []
        for s in range(len(mine) // b):
            i = mine[s * b:(s + 1) * b]
            loss = F.mse_loss(ddp(x[i]), y[i])  # per-sample mean
            opt.zero_grad()
            loss.backward()
            opt.step()
            total, count = total + float(loss) * len(i), count + len(i)
            j = perm[s * b * ctx.world_size:(s + 1) * b * ctx.world_size]
            ref_loss = F.mse_loss(ref(x[j]), y[j])
            ref_opt.zero_grad()
            ref_loss.backward()
            ref_opt.step()
            ref_losses.append(float(ref_loss))
        loss_diff = max(loss_diff, abs(reduce_mean(total / count, count, ctx) - float(np.mean(ref_losses))))
    return {"sampler_ok": bool(sampler_ok), "loss_diff": loss_diff,
            "param_diff": max(float((p - q).abs().max()) for p, q in zip(model.parameters(), ref.parameters())),
            "param_change": max(float((p - q).abs().max()) for p, q in zip(model.parameters(), init))}


def _worker(phase: str, root: Path) -> None:
    from trav_nav.training import common, tem
    from trav_nav.training.common import SegmentationArrays
    from trav_nav.training.distributed import init_distributed
    from trav_nav.training.ssm import train_ssm

    torch.set_num_threads(1)
    ctx = init_distributed("cpu")
    assert ctx.world_size == NPROC, ctx
    data = _load_inputs(root)
    writes: list = []
    _audit_writes(root / OUT, writes)
    result: dict = {"rank": ctx.rank, "world_size": ctx.world_size}

    # epoch-end barriers: check that the ranks hold the same SSM, and interrupt a run when asked to
    watched, interrupt = {}, {"after": 0, "calls": 0}
    real_wrap, real_common_barrier, real_tem_barrier = common.wrap_model, common.barrier, tem.barrier

    def wrap(net, c):
        watched["net"], watched["diffs"] = net, []
        return real_wrap(net, c)

    def maybe_interrupt():
        interrupt["calls"] += 1
        if interrupt["after"] and interrupt["calls"] >= interrupt["after"]:
            raise _Interrupted()

    def common_barrier(c):
        state = [t.detach().double().clone() for t in watched["net"].state_dict().values()]
        diff = 0.0
        for t in state:
            other = t.clone()
            dist.broadcast(other, 0)
            diff = max(diff, float((t - other).abs().max()) if t.numel() else 0.0)
        watched["diffs"].append(diff)
        real_common_barrier(c)
        maybe_interrupt()

    def tem_barrier(c):
        real_tem_barrier(c)
        maybe_interrupt()

    common.wrap_model, common.barrier, tem.barrier = wrap, common_barrier, tem_barrier

    def run_tem(name: str, resume: bool = False) -> dict:
        net = _tem_net(root)
        s = tem.train_tem(net, data["features"], data["targets"], _tem_config(TEM_BATCH), root / OUT / name, ctx, resume)
        return {"history": s["history"], "c": s["c"], "best_epoch": s["best_epoch"], "epochs_run": s["epochs_run"],
                "tem": _flat(net.tem.parameters())}

    def run_ssm(name: str, resume: bool = False) -> dict:
        images, labels = data["images"], data["labels"]
        train, val = SegmentationArrays(images[:6], labels[:6]), SegmentationArrays(images[6:], labels[6:])
        s = train_ssm(train, val, _fit_config(), root / OUT / name, ctx, SCALE, TEM_KERNEL, resume=resume)
        return {"history": s["history"], "best_epoch": s["best_epoch"], "epochs_run": s["epochs_run"],
                "epoch_end_rank_diffs": watched["diffs"]}

    def interrupted(fn, name: str) -> dict:
        interrupt.update(after=CUT_AFTER, calls=0)
        try:
            fn(name)
        except _Interrupted:
            return {"interrupted_after_epochs": interrupt["calls"]}
        finally:
            interrupt.update(after=0, calls=0)
        raise AssertionError(f"{name} was not interrupted")

    t0 = time.time()
    if phase == "run":
        result["toy"] = _toy_ddp(ctx)
        result["tem_full"] = run_tem("tem_full")
        result["tem_cut"] = interrupted(run_tem, "tem_cut")
        result["ssm_full"] = run_ssm("ssm_full")
        result["ssm_cut"] = interrupted(run_ssm, "ssm_cut")
        result["files_after_cut"] = sorted(str(p.relative_to(root / OUT)) for p in (root / OUT).rglob("*") if p.is_file())
    elif phase == "resume":
        result["tem_resumed"] = run_tem("tem_cut", resume=True)
        result["ssm_resumed"] = run_ssm("ssm_cut", resume=True)
    else:
        raise ValueError(phase)
    result["seconds"] = time.time() - t0
    result["writes"] = sorted(set(writes))
    (root / f"result.{phase}.{ctx.rank}.json").write_text(json.dumps(result))


# ----------------------------------------------------------------------------- the test (one process)
def _torchrun(root: Path, phase: str) -> float:
    import trav_nav

    src = str(Path(trav_nav.__file__).resolve().parents[1])
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join([src, os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={NPROC}", str(Path(__file__).resolve()),
           phase, str(root)]
    t0 = time.time()
    try:
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=240)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"torchrun {phase} hung (a rank waits in a collective the other never joins):\n"
                    f"{(exc.output or b'').decode(errors='replace')[-3000:]}")
    if proc.returncode != 0:
        pytest.fail(f"torchrun {phase} failed ({proc.returncode}):\n{proc.stdout.decode(errors='replace')[-6000:]}")
    return time.time() - t0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    if not dist.is_available() or not dist.is_gloo_available():
        pytest.skip(f"torch {torch.__version__}: torch.distributed or its gloo backend is not available")
    from trav_nav.training.distributed import DistContext
    from trav_nav.training.tem import train_tem

    root = tmp_path_factory.mktemp("dist")
    _write_inputs(root)
    seconds = {phase: _torchrun(root, phase) for phase in ("run", "resume")}
    res = {(phase, r): json.loads((root / f"result.{phase}.{r}.json").read_text()) for phase in ("run", "resume") for r in range(NPROC)}
    # the same TEM training in this one process, batch NPROC * TEM_BATCH
    data = _load_inputs(root)
    net = _tem_net(root)
    s = train_tem(net, data["features"], data["targets"], _tem_config(NPROC * TEM_BATCH), root / "single" / "tem",
                  DistContext(0, 1, torch.device("cpu")))
    single = {"history": s["history"], "c": s["c"], "tem": _flat(net.tem.parameters()), "init": _flat(_tem_net(root).tem.parameters())}
    toy = max(res["run", r]["toy"]["param_diff"] for r in range(NPROC))
    tem = max(_maxdiff(res["run", r]["tem_full"]["tem"], single["tem"]) for r in range(NPROC))
    resumed = max(_maxdiff(res["resume", r]["tem_resumed"]["tem"], res["run", r]["tem_full"]["tem"]) for r in range(NPROC))
    print(f"torchrun wall time: run {seconds['run']:.1f} s, resume {seconds['resume']:.1f} s; max abs parameter difference: "
          f"toy DDP vs 1 process {toy:.2e}, TEM 2 vs 1 process {tem:.2e}, TEM resumed vs uninterrupted {resumed:.2e}")
    return {"root": root, "res": res, "single": single, "seconds": seconds}


def _maxdiff(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))))


def test_ddp_gradient_averaging_matches_one_process(runs):
    for r in range(NPROC):
        toy = runs["res"]["run", r]["toy"]
        assert toy["sampler_ok"], "DistributedSampler did not give rank r the permutation's r::2 samples"
        assert toy["param_change"] > 1e-2  # the comparison is not trivially 0
        assert toy["param_diff"] < TOL, toy
        assert toy["loss_diff"] < TOL, toy


def test_tem_two_processes_match_one_process(runs):
    single = runs["single"]
    ranks = [runs["res"]["run", r]["tem_full"] for r in range(NPROC)]
    assert _maxdiff(single["tem"], single["init"]) > 1e-2  # the TEM moved
    assert _maxdiff(ranks[0]["tem"], ranks[1]["tem"]) == 0.0  # identical on both ranks
    for dist_run in ranks:
        assert _maxdiff(dist_run["tem"], single["tem"]) < TOL
        assert _maxdiff(dist_run["history"]["val_loss"], single["history"]["val_loss"]) < TOL
        assert _maxdiff(dist_run["history"]["lr"], single["history"]["lr"]) == 0.0
        assert abs(dist_run["c"] - single["c"]) < TOL


def test_ssm_trains_under_torchrun(runs):
    ranks = [runs["res"]["run", r]["ssm_full"] for r in range(NPROC)]
    assert ranks[0]["history"] == ranks[1]["history"]  # losses are reduced over the ranks
    train_loss = ranks[0]["history"]["train_loss"]
    assert len(train_loss) == 3 and train_loss[-1] < train_loss[0]
    for r in ranks:
        assert r["epoch_end_rank_diffs"] == [0.0, 0.0, 0.0]  # parameters and batch-norm buffers, every epoch
    from trav_nav.training.sources import load_model_file

    net = load_model_file(runs["root"] / OUT / "ssm_full" / "model.pt", torch.device("cpu"))
    assert net.num_classes == 3


def test_rank0_alone_writes(runs):
    root = runs["root"]
    for phase in ("run", "resume"):
        assert runs["res"][phase, 1]["writes"] == [], f"rank 1 wrote in {phase}"
        assert runs["res"][phase, 0]["writes"], "the audit hook saw nothing"
    files = sorted(str(p.relative_to(root / OUT)) for p in (root / OUT).rglob("*") if p.is_file())
    expected = [f"{run}/{f}" for run in ("tem_full", "tem_cut") for f in ("best.pt", "last.pt")]  # train_tem: checkpoints only
    expected += [f"{run}/{f}" for run in ("ssm_full", "ssm_cut") for f in ("checkpoints/best.pt", "checkpoints/last.pt", "model.pt")]
    assert files == sorted(expected)
    # after the interruption: the checkpoints of epoch 1, no model.pt yet
    assert runs["res"]["run", 0]["files_after_cut"] == sorted(
        [f for f in files if not f.startswith("ssm_cut/model")])


def test_interrupted_run_resumes_to_the_uninterrupted_result(runs):
    from trav_nav.training.checkpoint import load_checkpoint

    res, root = runs["res"], runs["root"]
    for r in range(NPROC):
        for kind in ("tem", "ssm"):
            assert res["run", r][f"{kind}_cut"]["interrupted_after_epochs"] == CUT_AFTER
            resumed, full = res["resume", r][f"{kind}_resumed"], res["run", r][f"{kind}_full"]
            assert resumed["epochs_run"] == 3 - CUT_AFTER and resumed["best_epoch"] == full["best_epoch"]
            for key, values in full["history"].items():
                assert _maxdiff(resumed["history"][key], values) < TOL, (kind, key)
        assert _maxdiff(res["resume", r]["tem_resumed"]["tem"], res["run", r]["tem_full"]["tem"]) < TOL
        assert res["resume", r]["ssm_resumed"]["epoch_end_rank_diffs"] == [0.0] * (3 - CUT_AFTER)
    for name in ("checkpoints/last.pt", "model.pt"):
        a = load_checkpoint(root / OUT / "ssm_cut" / name)["model"]
        b = load_checkpoint(root / OUT / "ssm_full" / name)["model"]
        diff = max(_maxdiff(a[k].double().numpy(), b[k].double().numpy()) if a[k].numel() else 0.0 for k in b)
        print(f"SSM resumed vs uninterrupted, {name}: max abs difference {diff:.2e}")
        assert diff < TOL, name


if __name__ == "__main__":
    _worker(sys.argv[1], Path(sys.argv[2]))
