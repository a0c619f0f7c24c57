"""Contact-map CVAE (warpgrasp.cvae): shapes, a tiny overfit, sampling + sharpening, checkpoints, resume, CLI."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from warpgrasp.cvae import (ContactCVAE, ContactCVAEConfig, ContactMapData, CVAEError, KLSchedule,  # noqa: E402
                            TrainOptions, load_model, sample_contact_maps, train)
from warpgrasp.cvae.model import read_checkpoint  # noqa: E402

N = 256
SMALL = dict(point_layers=[32, 32], global_layers=[64, 128], posterior_layers=[32, 64, 128],
             decoder_layers=[128, 64, 32], latent_dim=64)
FAST = TrainOptions(recon="mse", recon_weight=1.0, kl=KLSchedule(kind="constant", beta_max=1e-4))


def _objects(m=3, n=N, seed=0):
    """m synthetic objects: ellipsoids of different sizes (points on the surface, outward normals)."""
    rng = np.random.default_rng(seed)
    pts, nrm = [], []
    for j in range(m):
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        axes = np.array([0.03, 0.04, 0.06]) * (1.0 + 0.3 * j)
        p = d * axes
        g = p / axes ** 2  # gradient of the implicit function: the outward normal
        pts.append(p + 0.01 * j)
        nrm.append(g / np.linalg.norm(g, axis=1, keepdims=True))
    return np.array(pts, np.float32), np.array(nrm, np.float32)


def _maps(pts):
    """Two smooth maps per object: a soft cap around +x and around -y (a function of position)."""
    maps, idx = [], []
    for j, p in enumerate(pts):
        c = p - p.mean(axis=0)
        r = np.linalg.norm(c, axis=1).max()
        for axis, sign in ((0, 1.0), (1, -1.0)):
            maps.append(1.0 / (1.0 + np.exp(-12.0 * (sign * c[:, axis] / r - 0.4))))
            idx.append(j)
    return np.array(maps, np.float32), np.array(idx)


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """One torch thread: these tiny batches run several times faster than with threads that wait on each other."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


@pytest.fixture(scope="module")
def data():
    pts, nrm = _objects()
    maps, idx = _maps(pts)
    return ContactMapData.from_arrays(pts, nrm, maps, idx, ["a", "b", "c"], hands=["h1", "h2"] * 3)


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("cvae") / "model.pt")
    cfg = ContactCVAEConfig(norm_scale=data.norm_scale(), num_points=N, **SMALL)
    hist = train(data, out, epochs=80, batch_size=2, lr=3e-3, seed=0, val_fraction=0.0, progress=False,
                 config=cfg, options=FAST)
    return out, hist


def test_shapes_of_encoder_decoder_and_outputs():
    m = ContactCVAE(ContactCVAEConfig(num_points=N))
    assert 150_000 < m.num_parameters() < 400_000  # default sizes: ~1 MB of float32 weights
    pts, nrm = _objects(2)
    p, n = torch.from_numpy(pts), torch.from_numpy(nrm)
    x = m.preprocess(p, n)
    assert x.shape == (2, N, 6)
    assert torch.allclose(x[..., :3].mean(dim=1), torch.zeros(2, 3), atol=1e-5)  # centred
    f, g = m.encode_object(x)
    assert f.shape == (2, N, 64) and g.shape == (2, 256)
    c = torch.rand(2, N)
    mu, logvar = m.encode_posterior(x, c)
    assert mu.shape == logvar.shape == (2, 64)
    pred, mu2, lv2 = m(p, n, c, generator=torch.Generator().manual_seed(0))
    assert pred.shape == (2, N) and mu2.shape == (2, 64)
    assert float(pred.detach().min()) > 0 and float(pred.detach().max()) < 1
    # three maps on object 1 only: the object is encoded once, the output matches per-map encoding
    oi = torch.tensor([1, 1, 1])
    c3 = torch.rand(3, N)
    a, _, _ = m(p, n, c3, generator=torch.Generator().manual_seed(1), object_index=oi)
    b, _, _ = m(p[oi], n[oi], c3, generator=torch.Generator().manual_seed(1))
    assert torch.allclose(a, b, atol=1e-5)
    s = m.sample(p[0], n[0], 4, generator=torch.Generator().manual_seed(0))
    assert s.shape == (4, N)


def test_kl_schedules():
    g = KLSchedule()
    assert [g.beta(e) for e in (0, 1, 2, 3, 4)] == pytest.approx([0.05, 0.05, 0.075, 0.075, 0.1125])
    assert g.beta(35) == pytest.approx(0.05 * 1.5 ** 17) and g.beta(100) == 50.0
    lin = KLSchedule(kind="linear", beta_max=2.0, warmup_epochs=4)
    assert [lin.beta(e) for e in range(6)] == pytest.approx([0.5, 1.0, 1.5, 2.0, 2.0, 2.0])
    cyc = KLSchedule(kind="cyclic", beta_max=1.0, cycle_epochs=4, ratio=0.5)
    assert [cyc.beta(e) for e in range(8)] == pytest.approx([0, 0.5, 1, 1, 0, 0.5, 1, 1])
    with pytest.raises(CVAEError):
        KLSchedule(kind="sometimes")


def test_tiny_overfit_loss_falls_tenfold(trained):
    _, hist = trained
    assert len(hist) == 80
    first, last = hist[0]["train_mse"], hist[-1]["train_mse"]
    assert last < first / 10, (first, last)
    assert last < 0.01


def test_sampling_shapes_range_and_sharpening(trained, data):
    model = load_model(trained[0])
    obj = (data.points[0], data.normals[0])
    raw = sample_contact_maps(model, obj, k=5, seed=3, sharpen=False)
    sharp = sample_contact_maps(model, obj, k=5, seed=3)
    assert raw.shape == sharp.shape == (5, N) and raw.dtype == np.float32
    assert raw.min() >= 0 and raw.max() <= 1
    assert np.all(sharp[raw >= 0.5] == 1.0) and np.array_equal(sharp[raw < 0.5], raw[raw < 0.5])
    assert not np.any((sharp >= 0.5) & (sharp < 1.0))
    assert np.array_equal(sample_contact_maps(model, obj, k=5, seed=3), sharp)  # same seed, same maps
    assert not np.array_equal(sample_contact_maps(model, obj, k=5, seed=4, sharpen=False), raw)
    # prior samples of a trained model put contact where the training maps did (a cap, not everywhere)
    assert 0.05 < float((raw > 0.5).mean()) < 0.8
    with pytest.raises(CVAEError):
        sample_contact_maps(model, obj, k=0)


def test_sampling_on_an_object_model_is_aligned_with_its_surface_samples(trained):
    import warpgrasp as wg

    obj = wg.load_object("sphere", device="cpu")
    maps = sample_contact_maps(load_model(trained[0]), obj, k=3, seed=0)
    assert maps.shape == (3, obj.surface_count)
    assert maps.min() >= 0 and maps.max() <= 1


def test_checkpoint_roundtrip_gives_identical_outputs(trained, data, tmp_path):
    from warpgrasp.cvae import export_weights

    path, _ = trained
    ckpt = read_checkpoint(path)
    assert ckpt["config"]["norm_scale"] == pytest.approx(data.norm_scale())  # normalisation is stored
    assert ckpt["epoch"] == 80 and len(ckpt["history"]) == 80
    a = load_model(path)
    b = load_model(path)
    obj = (data.points[1], data.normals[1])
    m1 = sample_contact_maps(a, obj, k=4, seed=7, sharpen=False)
    assert np.array_equal(m1, sample_contact_maps(b, obj, k=4, seed=7, sharpen=False))
    slim = str(tmp_path / "slim.pt")
    export_weights(path, slim, note="test")
    assert os.path.getsize(slim) < os.path.getsize(path)
    assert "optimizer" not in read_checkpoint(slim) and read_checkpoint(slim)["note"] == "test"
    assert np.array_equal(m1, sample_contact_maps(load_model(slim), obj, k=4, seed=7, sharpen=False))
    bad = tmp_path / "bad.pt"
    torch.save({"hello": 1}, bad)
    with pytest.raises(CVAEError, match="not a warpgrasp contact CVAE"):
        load_model(str(bad))
    with pytest.raises(CVAEError, match="not found"):
        load_model(str(tmp_path / "missing.pt"))


def test_resume_continues_to_the_same_weights(data, tmp_path):
    cfg = ContactCVAEConfig(norm_scale=data.norm_scale(), num_points=N, **SMALL)
    kw = dict(batch_size=4, lr=1e-3, seed=1, val_fraction=0.34, progress=False, config=cfg, options=FAST)
    full = str(tmp_path / "full.pt")
    part = str(tmp_path / "part.pt")
    h_full = train(data, full, epochs=4, **kw)
    train(data, part, epochs=2, **kw)
    h_part = train(data, part, epochs=4, resume=True, **kw)
    assert [h["epoch"] for h in h_part] == [1, 2, 3, 4]
    assert h_full[-1]["val_loss"] is not None
    assert h_part[-1]["train_loss"] == pytest.approx(h_full[-1]["train_loss"], rel=1e-5)
    sa, sb = read_checkpoint(full)["state_dict"], read_checkpoint(part)["state_dict"]
    assert all(torch.allclose(sa[k], sb[k], atol=1e-6) for k in sa)
    with pytest.raises(CVAEError, match="cannot resume"):
        train(data, part, epochs=5, resume=True, **dict(kw, lr=5e-3))


def test_data_validation():
    pts, nrm = _objects(2)
    maps, idx = _maps(pts)
    with pytest.raises(CVAEError, match=r"\[K, N\]"):
        ContactMapData.from_arrays(pts, nrm, maps[:, :10], idx)
    with pytest.raises(CVAEError, match="object_index"):
        ContactMapData.from_arrays(pts, nrm, maps, idx + 5)
    with pytest.raises(CVAEError, match=r"\[0, 1\]"):
        ContactMapData.from_arrays(pts, nrm, maps * 3, idx)
    d = ContactMapData.from_arrays(pts, nrm, maps, idx)
    tr, va = d.split(0.25, seed=0)
    assert len(tr) + len(va) == len(d) and len(va) == 1
    assert d.summary()["maps_per_object"] == {"object0": 2, "object1": 2}


def _write_dataset(root, pts, nrm, maps, idx, names, hands):
    """A tiny dataset folder in warpgrasp.datasets' layout: manifest.json + shards/*.npz (one per hand, object)."""
    import hashlib

    os.makedirs(os.path.join(root, "shards"), exist_ok=True)
    shards = {}
    task = 0
    for hand in sorted(set(hands)):
        for j, name in enumerate(names):
            rows = [r for r in range(len(maps)) if idx[r] == j and hands[r] == hand]
            if not rows:
                continue
            rel = f"shards/t{task:06d}_{hand}_{name}.npz"
            meta = {"schema_version": 1, "hand": hand, "object": name, "task": task, "seed": 0}
            success = np.ones(len(rows), bool)
            np.savez(os.path.join(root, rel), contact_map=maps[rows], object_points=pts[j], object_normals=nrm[j],
                     pose=np.zeros((len(rows), 10)), success=success, metadata=np.array(json.dumps(meta)))
            with open(os.path.join(root, rel), "rb") as f:
                digest = hashlib.sha256(f.read()).hexdigest()
            shards[f"{hand}/{name}/{task}"] = {"file": rel, "hand": hand, "object": name, "task": task, "seed": 0,
                                               "sha256": digest, "counts": {"kept": len(rows)}}
            task += 1
    manifest = {"format": "warpgrasp-dataset", "schema_version": 1, "complete": True,
                "objects": {n: {"source": n, "sha256": ""} for n in names},
                "hands": {h: {"dof_names": ["j"]} for h in sorted(set(hands))}, "shards": shards}
    with open(os.path.join(root, "manifest.json"), "w") as f:
        json.dump(manifest, f)


def test_dataset_dir_and_cli_train_end_to_end(data, tmp_path, capsys):
    from warpgrasp.cvae import cli

    root = str(tmp_path / "ds")
    _write_dataset(root, data.points, data.normals, data.maps, data.object_index, data.object_names, data.hands)
    d = ContactMapData.from_dataset_dir(root)
    assert len(d) == len(data) and d.num_objects == 3 and d.num_points == N
    assert d.summary()["maps_per_hand"] == {"h1": 3, "h2": 3}
    assert np.allclose(np.sort(d.maps.sum(axis=1)), np.sort(data.maps.sum(axis=1)))
    j = d.object_names.index("b")
    assert np.array_equal(d.points[j], data.points[1])  # geometry from the shards' object_points

    out = str(tmp_path / "cli.pt")
    rc = cli.main(["train-cvae", "--data", root, "--out", out, "--epochs", "2", "--batch", "4", "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["epochs"] == 2 and summary["maps"] == 6 and summary["final"]["val_loss"] is not None
    rc = cli.main(["train-cvae", "--data", root, "--out", out, "--epochs", "3", "--batch", "4", "--resume", "--json"])
    assert rc == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["epochs"] == 3
    assert read_checkpoint(out)["epoch"] == 3
    maps = sample_contact_maps(out, (data.points[0], data.normals[0]), k=2)
    assert maps.shape == (2, N)
    rc = cli.main(["train-cvae", "--data", str(tmp_path / "nothing"), "--out", out])
    assert rc == 2 and "not found" in capsys.readouterr().err

    # through the main `warpgrasp` command when warpgrasp/cli.py registers it
    from warpgrasp import cli as main_cli

    if "warpgrasp.cvae.cli" in getattr(main_cli, "_PLUGINS", []):
        assert main_cli.main(["train-cvae", "--data", root, "--out", str(tmp_path / "m.pt"), "--epochs", "1",
                              "--json"]) == 0


def test_warpgrasp_imports_without_torch_and_cvae_says_what_to_install():
    code = ("import sys; sys.modules['torch'] = None\n"
            "import warpgrasp, warpgrasp.cvae.cli\n"
            "assert 'torch' not in [m for m in sys.modules if sys.modules[m] is not None]\n"
            "try:\n    from warpgrasp.cvae import train\nexcept ImportError as e:\n    print(e)\n"
            "import warpgrasp.cvae as c\n"
            "try:\n    hasattr(c, 'sample_contact_maps')\n"
            "except warpgrasp.WarpGraspError as e:\n    print('WG', e.name)\n"
            "rc = warpgrasp.cvae.cli.main(['train-cvae', '--data', '.', '--out', 'x.pt'])\n"
            "assert rc == 2, rc\n")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, timeout=120,
                         env=dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", "")))
    assert res.returncode == 0, res.stderr
    assert "pip install torch" in res.stdout and "download.pytorch.org/whl/cpu" in res.stdout
    assert "WG torch" in res.stdout and "pip install torch" in res.stderr  # the CLI: one line, exit 2
