"""Model bundle: round trip, optimised inference equals the reference, corrupt files rejected,
format 1 (TorchScript) bundles still load and upgrade, the compiled (AOTInductor) runtime."""

import hashlib
import io
import json
import logging
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from trav_nav.base.constants import DEFAULT_BUNDLE, traversability_bins
from trav_nav.model.bundle import (
    FORMAT_VERSION,
    READABLE_VERSIONS,
    BundleError,
    BundleMeta,
    argmax_labels,
    init_bundle,
    load_bundle,
    load_network,
    read_meta,
    save_bundle,
    upgrade_bundle,
    weights_sha256,
)
from trav_nav.model.network import DeployModel, TravNet


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """One torch thread: these tiny tensors gain nothing from two, and two OpenMP threads
    stall badly when other processes share the 2 cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)

SIZE = (64, 48)  # (W, H): small for speed
DATA = Path(__file__).resolve().parents[1] / "data"
#: A format 1 bundle (TorchScript model.pt) of the trained_like_net() fixture's network and
#: _meta(), written by the code of 4d85a8b, the last to write format 1.
LEGACY_V1 = DATA / "legacy_v1_tiny.bundle"


def _meta(**kw):
    rng = np.random.default_rng(1)
    cl = rng.uniform(0.1, 1.0, (3, 3))
    tl = rng.uniform(0.1, 1.0, (2, 20))
    base = dict(input_size=SIZE, c=0.6, threshold=0.7, class_likelihood=cl / cl.sum(1, keepdims=True),
                trav_likelihood=tl / tl.sum(1, keepdims=True), provenance={"data": "test", "seeds": {"tem": 3}})
    base.update(kw)
    return BundleMeta(**base)


@pytest.fixture(scope="module")
def saved(tmp_path_factory, trained_like_net):
    path = tmp_path_factory.mktemp("bundle") / "model.tnb"
    net = trained_like_net()
    meta = save_bundle(path, net, _meta())
    return path, net, meta


def _rewrite(src, dst, meta_fn=None, model_fn=None, drop=None, fix_sha=False, member="weights.pt",
             sha_key="weights_sha256"):
    with zipfile.ZipFile(src) as zf:
        doc = json.loads(zf.read("meta.json"))
        model = zf.read(member)
    if meta_fn:
        meta_fn(doc)
    if model_fn:
        model = model_fn(model)
        if fix_sha:
            doc[sha_key] = hashlib.sha256(model).hexdigest()
    with zipfile.ZipFile(dst, "w") as zf:
        if drop != "meta.json":
            zf.writestr("meta.json", json.dumps(doc))
        if drop != member:
            zf.writestr(member, model)
    return dst


def test_round_trip_metadata_and_network(saved, tmp_path):
    path, net, meta = saved
    bundle = load_bundle(path)
    assert bundle.input_size == SIZE and bundle.classes == ["plant", "artificial", "ground"]
    m = bundle.meta
    assert m.c == pytest.approx(0.6) and m.threshold == pytest.approx(0.7) and m.format_version == FORMAT_VERSION
    np.testing.assert_allclose(m.class_likelihood, meta.class_likelihood)
    np.testing.assert_allclose(m.trav_likelihood, meta.trav_likelihood)
    assert m.architecture == {"num_classes": 3, "scale": 0.5, "tem_kernel": 3, "tem_hidden": 0}
    assert m.provenance["data"] == "test" and m.provenance["code_version"].startswith("0.")
    assert m.colours[0] == [0, 0, 255]
    assert read_meta(path).to_json_dict() == m.to_json_dict()
    rebuilt, _ = load_network(path)
    for (k, a), (k2, b) in zip(net.state_dict().items(), rebuilt.state_dict().items()):
        assert k == k2 and torch.equal(a, b)


def test_optimised_predict_equals_eager_reference(saved):
    path, net, _ = saved
    bundle = load_bundle(path, optimize=True)
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (SIZE[1], SIZE[0], 3), dtype=np.uint8)
    pred = bundle.predict(rgb)
    assert pred.labels.shape == (48, 64) and pred.labels.dtype == np.uint8
    assert pred.class_probs.shape == (3, 48, 64) and pred.class_probs.dtype == np.float32
    assert pred.traversability.shape == (48, 64) and pred.traversability.dtype == np.float32
    with torch.no_grad():
        reference = DeployModel(net, 0.6, fast=False).eval()  # eager, unfrozen, full-resolution TEM features
        probs, trav = reference(torch.from_numpy(rgb).permute(2, 0, 1)[None].float())
    np.testing.assert_allclose(pred.class_probs, probs[0].numpy(), atol=1e-4, rtol=0)
    np.testing.assert_allclose(pred.traversability, trav[0, 0].numpy(), atol=1e-4, rtol=0)
    np.testing.assert_array_equal(pred.labels, probs[0].argmax(0).numpy())
    assert 0.0 <= pred.traversability.min() and pred.traversability.max() <= 1.0


def test_predict_resizes_and_batches(saved):
    bundle = load_bundle(saved[0])
    rng = np.random.default_rng(1)
    big = rng.integers(0, 256, (96, 128, 3), dtype=np.uint8)
    small = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    preds = bundle.predict_batch([big, small])
    assert [p.class_probs.shape for p in preds] == [(3, 48, 64)] * 2
    single = bundle.predict(big)
    np.testing.assert_allclose(preds[0].class_probs, single.class_probs, atol=1e-5)
    assert bundle.predict_batch([]) == []
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        bundle.predict(big.astype(np.float32))
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        bundle.predict(big[..., 0])


def test_init_bundle_is_uniform_and_loadable(tmp_path):
    path = tmp_path / "init.tnb"
    init_bundle(path, scale=0.5, seed=0, input_size=SIZE)
    bundle = load_bundle(path)
    assert bundle.meta.c == 1.0
    np.testing.assert_allclose(bundle.meta.class_likelihood, np.full((3, 3), 1 / 3))
    np.testing.assert_allclose(bundle.meta.trav_likelihood, np.full((2, 20), 1 / 20))
    assert bundle.meta.provenance["seeds"] == {"init": 0}


def test_save_rejects_inconsistent_metadata(tmp_path):
    net = TravNet(scale=0.5)
    with pytest.raises(BundleError, match=r"class_likelihood has shape \(2, 2\), expected \(3, 3\)"):
        save_bundle(tmp_path / "x.tnb", net, _meta(class_likelihood=np.eye(2)))
    with pytest.raises(BundleError, match="rows must sum to 1"):
        save_bundle(tmp_path / "x.tnb", net, _meta(trav_likelihood=np.ones((2, 20))))
    with pytest.raises(BundleError, match=r"c must be in \(0, 1\]"):
        save_bundle(tmp_path / "x.tnb", net, _meta(c=1.5))
    assert not (tmp_path / "x.tnb").exists()


def test_missing_truncated_and_random_files(saved, tmp_path):
    path = saved[0]
    with pytest.raises(BundleError, match="does not exist"):
        load_bundle(tmp_path / "nope.tnb")
    data = path.read_bytes()
    (tmp_path / "trunc.tnb").write_bytes(data[: len(data) // 2])
    with pytest.raises(BundleError, match="truncated or corrupt"):
        load_bundle(tmp_path / "trunc.tnb")
    (tmp_path / "rand.tnb").write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(BundleError, match="no zip signature"):
        load_bundle(tmp_path / "rand.tnb")


@pytest.mark.parametrize("variant, message", [
    (dict(drop="weights.pt"), "lacks the member 'weights.pt'"),
    (dict(drop="meta.json"), "lacks the member 'meta.json'"),
    (dict(model_fn=lambda b: b[:-10] + bytes(10)), "checksum mismatch"),
    (dict(meta_fn=lambda d: d.update(weights_sha256="0" * 64)), "checksum mismatch"),
    (dict(model_fn=lambda b: b"not a weights file at all", fix_sha=True), "weights.pt is not a loadable weights file"),
    (dict(model_fn=lambda b: _torch_bytes({"net": [1, 2]}), fix_sha=True), "holds dict, not a state dict of tensors"),
    (dict(model_fn=lambda b: _torch_bytes({"encoder.x": torch.zeros(2)}), fix_sha=True),
     "weights do not match architecture"),
    (dict(meta_fn=lambda d: d.update(format_version=99)), "format version 99; this code reads versions 1 and 2"),
    (dict(meta_fn=lambda d: d.update(architecture={"num_classes": 3, "scale": 1.0, "tem_kernel": 3})),
     "weights do not match architecture"),
    (dict(meta_fn=lambda d: d.update(class_likelihood=[[0.5, 0.5], [0.5, 0.5]])),
     r"class_likelihood has shape \(2, 2\), expected \(3, 3\) for 3 classes"),
    (dict(meta_fn=lambda d: d.update(trav_likelihood=[[0.1] * 10] * 2)), r"trav_likelihood has shape \(2, 10\)"),
    (dict(meta_fn=lambda d: d.update(c=0.0)), r"c must be in \(0, 1\]"),
    (dict(meta_fn=lambda d: d.update(input_size=[0, 256])), "input_size must be two positive integers"),
    (dict(meta_fn=lambda d: d.update(classes=["a", "b"], colours=[[0, 0, 0]] * 2,
                                     class_likelihood=np.eye(2).tolist())), "num_classes=3 but 2 classes"),
    (dict(meta_fn=lambda d: d.pop("threshold")), r"lacks the field\(s\) \['threshold'\]"),
])
def test_corrupt_variants_rejected_with_their_message(saved, tmp_path, variant, message):
    bad = _rewrite(saved[0], tmp_path / "bad.tnb", **variant)
    with pytest.raises(BundleError, match=message):
        load_bundle(bad)


def _torch_bytes(obj):
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def test_weights_are_read_without_unpickling_code(saved, tmp_path):
    # weights_only loading: a pickle that would run code is refused, not executed
    class Evil:
        def __reduce__(self):
            return (Path.touch, (tmp_path / "ran",))

    bad = _rewrite(saved[0], tmp_path / "bad.tnb", model_fn=lambda b: _torch_bytes({"x": Evil()}), fix_sha=True)
    with pytest.raises(BundleError, match="not a loadable weights file"):
        load_bundle(bad)
    assert not (tmp_path / "ran").exists()


def test_invalid_json_rejected(saved, tmp_path):
    bad = tmp_path / "bad.tnb"
    with zipfile.ZipFile(saved[0]) as src, zipfile.ZipFile(bad, "w") as dst:
        dst.writestr("meta.json", "{not json")
        dst.writestr("weights.pt", src.read("weights.pt"))
    with pytest.raises(BundleError, match="not valid JSON"):
        load_bundle(bad)


def test_training_warnings_round_trip(tmp_path, trained_like_net):
    warnings = ["masks: only 0.80 % of the traversal frames' pixels are in the traversability masks (threshold 1.0 %).",
                "train_tem: c = 0.0187 (threshold 0.05)."]
    path = tmp_path / "warned.tnb"
    written = save_bundle(path, trained_like_net(), _meta(training_warnings=warnings))
    assert written.training_warnings == warnings
    meta = read_meta(path)
    assert meta.training_warnings == warnings and isinstance(meta.training_warnings, list)
    assert meta.to_json_dict()["training_warnings"] == warnings
    assert load_bundle(path, optimize=False, warmup=1).meta.training_warnings == warnings


def test_bundle_without_training_warnings_still_loads(saved, tmp_path):
    assert saved[2].training_warnings == [] and read_meta(saved[0]).training_warnings == []
    old = _rewrite(saved[0], tmp_path / "old.tnb", meta_fn=lambda d: d.pop("training_warnings"))
    with zipfile.ZipFile(old) as zf:
        assert "training_warnings" not in json.loads(zf.read("meta.json"))
    assert load_bundle(old, optimize=False, warmup=1).meta.training_warnings == []
    d = read_meta(saved[0]).to_json_dict()
    del d["training_warnings"]
    assert BundleMeta.from_json_dict(d).training_warnings == []


COMMITTED_BUNDLES = ("trav_nav_default.bundle", "trav_nav_bce.bundle")


@pytest.mark.parametrize("name", COMMITTED_BUNDLES)
def test_committed_bundles_read_with_no_training_warnings(name):
    path = DEFAULT_BUNDLE.parent / name
    assert read_meta(path).training_warnings == []


def test_committed_default_bundle_was_trained_with_the_default_config_from_a_clean_tree():
    # models/trav_nav_default.bundle is what `make model` (config/training.yaml) wrote: the pn TEM
    from trav_nav.training.config import load_config

    meta = read_meta(DEFAULT_BUNDLE)
    cfg = load_config()
    trained = meta.provenance["training"]
    assert (trained["tem"]["loss"], trained["tem"]["negatives"]) == (cfg.tem.loss, cfg.tem.negatives) == ("pn", "standing")
    assert trained["calibration"]["negative_share"] == cfg.calibration.negative_share == 0.5
    assert meta.c == 1.0 and "dirty" not in meta.provenance["code_version"]


def test_committed_bce_bundle_is_the_papers_tem():
    # models/trav_nav_bce.bundle, the default until 2026-12-24: PU learning with SCAR's c
    meta = read_meta(DEFAULT_BUNDLE.parent / "trav_nav_bce.bundle")
    trained = meta.provenance["training"]["tem"]
    assert trained.get("loss", "bce") == "bce" and trained.get("negatives", "none") == "none"
    assert 0.0 < meta.c < 1.0


@pytest.mark.parametrize("value", ["a warning", [1, 2], None, {"masks": "x"}])
def test_malformed_training_warnings_rejected(saved, tmp_path, value):
    bad = _rewrite(saved[0], tmp_path / "bad.tnb", meta_fn=lambda d: d.update(training_warnings=value))
    with pytest.raises(BundleError, match="training_warnings must be a list of strings"):
        read_meta(bad)


def test_traversability_bins():
    t = np.array([0.0, 0.049, 0.05, 0.5, 0.999, 1.0, -0.1, 1.2, np.nan])
    assert traversability_bins(t).tolist() == [0, 0, 1, 10, 19, 19, 0, 19, 0]


def test_argmax_labels_matches_torch_argmax_and_takes_the_first_on_ties():
    probs = torch.rand(4, 9, 11)
    probs[:, 0, 0] = torch.tensor([0.2, 0.4, 0.4, 0.0])
    labels = argmax_labels(probs)
    assert labels.dtype == torch.uint8 and labels[0, 0] == 1
    torch.testing.assert_close(labels.long(), torch.argmax(probs, 0))


def test_loading_a_bundle_runs_numpy_blas_on_one_thread(saved):
    # numpy's spinning BLAS workers took the cores from torch between two forwards (the network
    # ran at half speed in the perception pipeline); load_bundle limits them process-wide.
    threadpoolctl = pytest.importorskip("threadpoolctl")
    load_bundle(saved[0], warmup=1)
    blas = [d for d in threadpoolctl.threadpool_info() if d["user_api"] == "blas"]
    assert blas, "numpy loaded no BLAS that threadpoolctl can see"
    assert all(d["num_threads"] == 1 for d in blas)


def test_a_tuned_heap_is_trimmed_every_heap_trim_every_forwards(saved, monkeypatch):
    # with the heap tuned (mallopt) it never shrinks; the compiled runtime's allocations then grow
    # it without end unless it is trimmed now and then
    from trav_nav.model import bundle as bundle_mod
    from trav_nav.model import runtime

    assert runtime.trim_heap() is True  # glibc (the platform's libc)
    calls = []
    monkeypatch.setattr(bundle_mod, "trim_heap", lambda: calls.append(1) or True)
    monkeypatch.setattr(bundle_mod, "HEAP_TRIM_EVERY", 3)
    b = load_bundle(saved[0], warmup=1)
    assert b.heap_trim_every == 3
    image = np.zeros((40, 60, 3), np.uint8)
    for _ in range(7):
        b.predict(image)  # 8 forwards with the warm-up: trims after the 3rd and the 6th
    assert len(calls) == 2
    untuned = load_bundle(saved[0], warmup=1, tune_memory=False)
    assert untuned.heap_trim_every == 0
    for _ in range(4):
        untuned.predict(image)
    assert len(calls) == 2


def test_writes_format_2_with_weights_and_no_torchscript(saved):
    with zipfile.ZipFile(saved[0]) as zf:
        assert sorted(zf.namelist()) == ["meta.json", "weights.pt"]
        doc = json.loads(zf.read("meta.json"))
        weights = zf.read("weights.pt")
    assert FORMAT_VERSION == 2 and doc["format_version"] == 2 and READABLE_VERSIONS == (1, 2)
    assert doc["weights_sha256"] == hashlib.sha256(weights).hexdigest()
    state = torch.load(io.BytesIO(weights), weights_only=True)
    assert set(state) == set(saved[1].state_dict())
    assert load_bundle(saved[0]).weights_sha256 == doc["weights_sha256"] == weights_sha256(saved[0])


def test_format_1_bundle_loads_and_predicts_as_its_network(trained_like_net):
    bundle = load_bundle(LEGACY_V1)
    assert bundle.meta.format_version == 1 and bundle.meta.c == pytest.approx(0.6)
    net = trained_like_net()  # the network the fixture file was written from
    rebuilt, meta = load_network(LEGACY_V1)
    for (k, a), (k2, b) in zip(net.state_dict().items(), rebuilt.state_dict().items()):
        assert k == k2 and torch.equal(a, b)
    rgb = np.random.default_rng(3).integers(0, 256, (SIZE[1], SIZE[0], 3), dtype=np.uint8)
    with torch.no_grad():
        probs, trav = DeployModel(net, 0.6, fast=False).eval()(torch.from_numpy(rgb).permute(2, 0, 1)[None].float())
    pred = bundle.predict(rgb)
    np.testing.assert_allclose(pred.class_probs, probs[0].numpy(), atol=1e-4, rtol=0)
    np.testing.assert_allclose(pred.traversability, trav[0, 0].numpy(), atol=1e-4, rtol=0)


def test_format_1_checks_stay(tmp_path):
    kw = dict(member="model.pt", sha_key="model_sha256")
    bad = _rewrite(LEGACY_V1, tmp_path / "c.tnb", meta_fn=lambda d: d.update(c=0.9), **kw)
    with pytest.raises(BundleError, match="differs from the module"):
        load_bundle(bad)
    bad = _rewrite(LEGACY_V1, tmp_path / "ts.tnb", model_fn=lambda b: b"not torchscript", fix_sha=True, **kw)
    with pytest.raises(BundleError, match=r"not a loadable TorchScript module \(format 1; .* `trav_nav bundle-upgrade` where it loads"):
        load_bundle(bad)
    bad = _rewrite(LEGACY_V1, tmp_path / "drop.tnb", drop="model.pt", **kw)
    with pytest.raises(BundleError, match="lacks the member 'model.pt'"):
        read_meta(bad)


def test_upgrade_rewrites_format_1_with_the_same_weights_and_metadata(tmp_path):
    dst = tmp_path / "up.tnb"
    written = upgrade_bundle(LEGACY_V1, dst)
    old, new = read_meta(LEGACY_V1), read_meta(dst)
    assert new.format_version == 2 and written.format_version == 2
    assert new.provenance["upgraded_from_format"] == 1
    assert new.provenance["code_version"] == old.provenance["code_version"]  # who trained it, not who upgraded
    for name in ("classes", "colours", "input_size", "c", "threshold", "training_warnings"):
        assert getattr(new, name) == getattr(old, name), name
    assert "tem_hidden" not in old.architecture  # written before it existed: read as the paper's TEM, now named
    assert new.architecture == {**old.architecture, "tem_hidden": 0}
    np.testing.assert_array_equal(new.trav_likelihood, old.trav_likelihood)
    a, _ = load_network(LEGACY_V1)
    b, _ = load_network(dst)
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values()))
    again = upgrade_bundle(dst, dst)  # in place, format 2 -> 2: unchanged weights, no upgrade note added
    assert again.provenance["upgraded_from_format"] == 1


@pytest.mark.parametrize("name", COMMITTED_BUNDLES)
def test_committed_bundles_are_format_2(name):
    path = DEFAULT_BUNDLE.parent / name
    assert read_meta(path).format_version == FORMAT_VERSION


def test_unknown_runtime_rejected(saved):
    with pytest.raises(BundleError, match=r"unknown runtime 'onnx'; choose one of \['auto', 'eager', 'aoti'\]"):
        load_bundle(saved[0], runtime="onnx")


def test_aoti_runtime_compiles_once_checks_and_rebuilds_a_corrupt_package(saved, tmp_path, caplog):
    from trav_nav.model import compiled

    if compiled.unsupported_reason():
        pytest.skip(compiled.unsupported_reason())
    path = saved[0]
    cache = tmp_path / "cache"
    doc = json.loads(zipfile.ZipFile(path).read("meta.json"))
    package = compiled.package_path(cache, doc["weights_sha256"], SIZE)
    with pytest.raises(BundleError, match="no compiled package .* `trav_nav bundle-compile --bundle "):
        load_bundle(path, runtime="aoti", compiled_cache=cache, compile_missing=False)
    package.parent.mkdir(parents=True)
    package.write_bytes(b"PK\x03\x04 a truncated package")
    with pytest.raises(BundleError, match="it does not load or run"):
        load_bundle(path, runtime="aoti", compiled_cache=cache, compile_missing=False)
    assert load_bundle(path, runtime="auto", compiled_cache=cache).runtime == "eager"  # never compiles
    assert package.read_bytes() == b"PK\x03\x04 a truncated package"
    with caplog.at_level(logging.WARNING, logger="trav_nav.model.compiled"):
        bundle = load_bundle(path, runtime="aoti", compiled_cache=cache)  # rebuilds the corrupt package
    assert "is unusable" in caplog.text and bundle.runtime == "aoti"
    assert package.stat().st_size > 10_000 and list(cache.iterdir()) == [package]  # no temporary left
    eager = load_bundle(path)
    rng = np.random.default_rng(5)
    images = [rng.integers(0, 256, (SIZE[1], SIZE[0], 3), dtype=np.uint8) for _ in range(2)]
    for got, ref in zip(bundle.predict_batch(images), eager.predict_batch(images)):
        np.testing.assert_allclose(got.class_probs, ref.class_probs, atol=1e-4, rtol=0)
        np.testing.assert_allclose(got.traversability, ref.traversability, atol=1e-4, rtol=0)
        np.testing.assert_array_equal(got.labels, ref.labels)
    mtime = package.stat().st_mtime_ns
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="trav_nav.model.compiled"):
        load_bundle(path, runtime="aoti", compiled_cache=cache, compile_missing=False)  # from the cache
    assert package.stat().st_mtime_ns == mtime and "compiling" not in caplog.text
    auto = load_bundle(path, runtime="auto", compiled_cache=cache)
    assert auto.runtime == "aoti" and load_bundle(path, runtime="auto", compiled_cache=tmp_path / "empty").runtime == "eager"
    with pytest.raises(BundleError, match="CPU only"):
        load_bundle(path, runtime="aoti", compiled_cache=cache, device="meta")
    from trav_nav.cli import main

    assert main(["bundle-compile", "--bundle", str(path), "--cache", str(cache), "--frames", "2", "--threads", "1"]) == 0
    assert package.stat().st_mtime_ns == mtime  # the cached package, checked, not rebuilt


def test_bundle_upgrade_command(tmp_path, capsys):
    from trav_nav.cli import main

    out = tmp_path / "up.tnb"
    assert main(["bundle-upgrade", str(LEGACY_V1), "--out", str(out)]) == 0
    assert read_meta(out).format_version == 2 and "(format 1) ->" in capsys.readouterr().out
    assert main(["bundle-upgrade", str(out)]) == 0 and "already format 2" in capsys.readouterr().out
    assert main(["bundle-upgrade", str(tmp_path / "missing.tnb")]) == 1
    assert "does not exist" in capsys.readouterr().err
