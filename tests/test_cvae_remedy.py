"""Posterior collapse remedies and held-out evaluation of the contact-map CVAE (issue 18): free bits, the split by
object, the metrics of warpgrasp.cvae.evaluate, the eval-cvae / cvae-card commands."""

import json
import os

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from test_cvae import _maps, _objects, _write_dataset, one_thread  # noqa: E402,F401 (one_thread: autouse)

from warpgrasp.cvae import (ContactCVAEConfig, ContactMapData, CVAEError, KLSchedule, TrainOptions,  # noqa: E402
                            cvae_loss, evaluate_model, kl_term, read_checkpoint, sample_contact_maps, train)
from warpgrasp.cvae.evaluate import map_diversity, nearest_distances, pairwise_distances  # noqa: E402
from warpgrasp.cvae.model import kl_divergence  # noqa: E402

N = 256
TINY = dict(latent_dim=4, point_layers=[16, 16], global_layers=[16, 32], posterior_layers=[16, 32],
            decoder_layers=[32, 16])


@pytest.fixture(scope="module")
def data4():
    """Four ellipsoids with two maps each (a cap around +x, one around -y): each object's maps are bimodal."""
    pts, nrm = _objects(4)
    maps, idx = _maps(pts)
    poses = np.arange(8 * 10, dtype=np.float32).reshape(8, 10)
    return ContactMapData.from_arrays(pts, nrm, maps, idx, ["a", "b", "c", "d"], hands=["h1", "h2"] * 4,
                                      poses=poses)


def test_free_bits_floor_each_dimension_of_the_batch_mean_kl():
    mu = torch.zeros(4, 3)
    mu[:, 0] = 2.0  # KL_0 = mu^2 / 2 = 2 nats per map
    mu[:, 1] = 0.1  # KL_1 = 0.005 nats: under the floor
    mu.requires_grad_()
    logvar = torch.zeros(4, 3)
    plain = kl_term(mu, logvar, 0.0)
    assert plain.item() == pytest.approx(2.005)
    assert plain.item() == pytest.approx(kl_divergence(mu, logvar).mean().item())  # = the batch-mean KL
    fb = kl_term(mu, logvar, 0.5)
    assert fb.item() == pytest.approx(2.0 + 0.5 + 0.5)  # dims 1 and 2 cost the floor
    (g,) = torch.autograd.grad(fb, mu)
    assert torch.allclose(g[:, 0], torch.full((4,), 0.5))  # d/dmu of mean_b mu^2 / 2 = mu / B
    assert torch.count_nonzero(g[:, 1:]) == 0  # under the floor: no pull toward the prior
    opts = TrainOptions(recon="mse", recon_weight=1.0, kl=KLSchedule(kind="constant", beta_max=2.0), free_bits=0.5)
    pred = torch.full((4, 5), 0.5)
    loss, recon, kl, mse, kl_fb = cvae_loss(pred, torch.zeros(4, 5), mu, logvar, 2.0, opts)
    assert kl.item() == pytest.approx(2.005) and kl_fb.item() == pytest.approx(3.0)
    assert loss.item() == pytest.approx(0.25 + 2.0 * 3.0)
    with pytest.raises(CVAEError):
        TrainOptions(free_bits=-1.0)


def test_split_by_object_keeps_whole_objects_apart(data4):
    train_d, test_d = data4.split_by_object(["c"])
    assert test_d.object_names == ["c"] and train_d.object_names == ["a", "b", "d"]
    assert len(test_d) == 2 and len(train_d) == 6
    np.testing.assert_array_equal(test_d.points[0], data4.points[2])  # the geometry goes with its object
    np.testing.assert_array_equal(test_d.maps, data4.maps[data4.object_index == 2])
    np.testing.assert_array_equal(test_d.poses, data4.poses[data4.object_index == 2])
    assert test_d.hands == ["h1", "h2"]
    assert sorted(train_d.object_index.tolist()) == [0, 0, 1, 1, 2, 2]
    np.testing.assert_array_equal(train_d.maps[train_d.object_index == 2], data4.maps[data4.object_index == 3])
    assert data4.split_by_object([]) == (data4, None)
    with pytest.raises(CVAEError, match="not in the data"):
        data4.split_by_object(["zebra"])
    with pytest.raises(CVAEError, match="nothing left"):
        data4.split_by_object(["a", "b", "c", "d"])
    picked = data4.pick_test_objects(0.25, seed=3)
    assert len(picked) == 1 and picked == data4.pick_test_objects(0.25, seed=3)
    assert len(data4.pick_test_objects(0.5, seed=0)) == 2
    s = data4.summary()
    assert s["maps_per_hand_object"] == {"h1": {"a": 1, "b": 1, "c": 1, "d": 1}, "h2": {"a": 1, "b": 1, "c": 1,
                                                                                         "d": 1}}


def test_training_holds_the_test_objects_out_and_records_the_split(data4, tmp_path):
    out = str(tmp_path / "m.pt")
    opts = TrainOptions(recon="mse", recon_weight=1.0, kl=KLSchedule(kind="constant", beta_max=1e-3))
    hist = train(data4, out, epochs=2, batch_size=4, seed=0, val_fraction=0.2, progress=False,
                 options=opts, test_objects=["b", "d"], config=None)
    ck = read_checkpoint(out)
    split = ck["info"]["split"]
    assert split["test_objects"] == ["b", "d"] and split["train_objects"] == ["a", "c"]
    assert split["test_maps"] == 4 and split["train_maps"] + split["val_maps"] == 4 and split["val_maps"] == 1
    assert ck["train_args"]["test_objects"] == ["b", "d"]
    # the normalisation is measured on the training objects only
    assert ck["config"]["norm_scale"] == pytest.approx(data4.select_objects(["a", "c"]).norm_scale())
    assert hist[-1]["train_fit"] is None and hist[-1]["val_active_units"] is not None
    with pytest.raises(CVAEError, match="test_objects"):
        train(data4, out, epochs=3, batch_size=4, seed=0, val_fraction=0.2, progress=False, options=opts,
              test_objects=["a"], resume=True)
    # a test fraction draws the objects with the seed and records them the same way
    out2 = str(tmp_path / "f.pt")
    train(data4, out2, epochs=1, batch_size=4, seed=5, val_fraction=0.0, progress=False, options=opts,
          test_fraction=0.5)
    assert read_checkpoint(out2)["info"]["split"]["test_objects"] == data4.pick_test_objects(0.5, seed=5)


def test_map_metrics_on_known_maps():
    a = np.array([[0.0, 1.0, 0.0, 1.0], [1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    # per point std over the three maps: (1/3, 2/3, 1/3) -> std sqrt(2/9) each for points 0..2, sqrt(2/9) for 3
    assert map_diversity(a) == pytest.approx(np.sqrt(2.0 / 9.0))
    assert map_diversity(a[:1]) == 0.0
    l1, l2 = pairwise_distances(a)
    # pairs: (0,1) differ everywhere: L1 1, L2 1; (0,2) one point: 0.25, 0.5; (1,2) three points: 0.75, sqrt(.75)
    assert l1 == pytest.approx((1.0 + 0.25 + 0.75) / 3)
    assert l2 == pytest.approx((1.0 + 0.5 + np.sqrt(0.75)) / 3)
    s2g, g2s = nearest_distances(a[:1] * 0.5, a)  # [0, .5, 0, .5]: 0.25 from maps 0 and 2, 0.75 from map 1
    assert s2g.tolist() == pytest.approx([0.25])
    assert g2s.tolist() == pytest.approx([0.25, 0.75, 0.25])


def test_free_bits_keep_the_latent_in_use_where_a_strong_kl_collapses_it(data4, tmp_path):
    """beta 1 against a weak reconstruction weight: without free bits q(z) collapses and every prior sample is the
    object's average map; with 1 nat per dimension free, the samples split into the two real caps."""
    cfg = ContactCVAEConfig(norm_scale=data4.norm_scale(), num_points=N, **TINY)
    res = {}
    for fb in (0.0, 1.0):
        out = str(tmp_path / f"fb{fb}.pt")
        opts = TrainOptions(recon="mse", recon_weight=20.0, kl=KLSchedule(kind="constant", beta_max=1.0),
                            free_bits=fb)
        hist = train(data4, out, epochs=150, batch_size=4, lr=3e-3, seed=0, val_fraction=0.0, progress=False,
                     config=cfg, options=opts)
        res[fb] = (hist[-1], evaluate_model(out, data4, k=8, seed=0)["overall"])
    (h0, collapsed), (h1, kept) = res[0.0], res[1.0]
    assert h0["train_kl"] < 0.05 and h1["train_kl"] > 1.0  # nats
    assert collapsed["diversity_std"] < 0.03 < 0.07 < kept["diversity_std"]
    assert collapsed["diversity_std"] < 0.3 * collapsed["gt_diversity_std"]
    # the collapsed model's samples are the average map; the kept ones sit near real maps
    assert collapsed["sample_to_nearest_gt_l1"] > 0.9 * collapsed["mean_map_to_nearest_gt_l1"]
    assert kept["sample_to_nearest_gt_l1"] < 0.6 * kept["mean_map_to_nearest_gt_l1"]
    assert kept["recon_mse"] < 0.2 * collapsed["recon_mse"]


def test_evaluate_report_matches_its_definitions(data4, tmp_path):
    out = str(tmp_path / "m.pt")
    cfg = ContactCVAEConfig(norm_scale=data4.norm_scale(), num_points=N, **TINY)
    opts = TrainOptions(recon="mse", recon_weight=20.0, kl=KLSchedule(kind="constant", beta_max=1.0), free_bits=1.0)
    train(data4, out, epochs=20, batch_size=4, lr=3e-3, seed=0, val_fraction=0.0, progress=False, config=cfg,
          options=opts, test_objects=["d"])
    ev = evaluate_model(out, data4, k=6, seed=2)
    assert list(ev["objects"]) == ["d"] and ev["settings"]["objects_chosen"] == "checkpoint test objects"
    r = ev["objects"]["d"]
    assert r["in_training"] is False and r["num_gt_maps"] == 2
    gt = data4.maps[data4.object_index == 3]
    s = sample_contact_maps(out, (data4.points[3], data4.normals[3]), k=6, seed=2, sharpen=False)
    assert r["diversity_std"] == pytest.approx(float(s.std(axis=0).mean()), rel=1e-6)
    assert r["gt_diversity_std"] == pytest.approx(float(gt.std(axis=0).mean()), rel=1e-6)
    near = np.abs(s[:, None, :] - gt[None]).mean(axis=2)
    assert r["sample_to_nearest_gt_l1"] == pytest.approx(float(near.min(axis=1).mean()), rel=1e-6)
    assert r["gt_to_nearest_sample_l1"] == pytest.approx(float(near.min(axis=0).mean()), rel=1e-6)
    assert r["gt_to_nearest_gt_l1"] == pytest.approx(float(np.abs(gt[0] - gt[1]).mean()), rel=1e-6)
    assert r["contact_fraction"] == pytest.approx(float((s >= 0.5).mean()))
    assert r["gt_contact_fraction"] == pytest.approx(float((gt >= 0.5).mean())) and r["gt_contact_fraction"] > 0.1
    # posterior reconstruction with z = the posterior mean
    from warpgrasp.cvae import load_model

    m = load_model(out)
    with torch.no_grad():
        x = m.preprocess(torch.from_numpy(data4.points[3:4]), torch.from_numpy(data4.normals[3:4]))
        f, g = m.encode_object(x)
        c = torch.from_numpy(gt)
        mu, _ = m.encode_posterior(x.expand(2, -1, -1), c)
        p = m.decode(f, g, mu, torch.zeros(2, dtype=torch.long)).numpy()
    assert r["recon_mse"] == pytest.approx(float(((p - gt) ** 2).mean()), rel=1e-5)
    w = np.exp(3.0 * gt)
    rmse = np.sqrt((w * (p - gt) ** 2).sum(axis=1) / w.sum(axis=1)).mean()
    assert r["recon_attn_rmse"] == pytest.approx(float(rmse), rel=1e-5)
    assert ev["overall"]["diversity_std"] == r["diversity_std"] and ev["overall"]["num_objects"] == 1
    json.dumps(ev)  # JSON-ready
    with pytest.raises(CVAEError, match="k must be"):
        evaluate_model(out, data4, k=1)


def test_cli_train_evaluate_and_card(data4, tmp_path, capsys):
    from warpgrasp.cvae import cli

    root = str(tmp_path / "ds")
    _write_dataset(root, data4.points, data4.normals, data4.maps, data4.object_index, data4.object_names,
                   data4.hands)
    out = str(tmp_path / "cli.pt")
    card = str(tmp_path / "CARD.md")
    ev_json = str(tmp_path / "ev.json")
    rc = cli.main(["train-cvae", "--data", root, "--out", out, "--epochs", "2", "--batch", "4", "--test-objects",
                   "c", "--kl-schedule", "cyclic", "--beta-max", "2", "--cycle-epochs", "4", "--free-bits", "0.25",
                   "--evaluate", "--eval-k", "4", "--eval-out", ev_json, "--card", card, "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["split"]["test_objects"] == ["c"] and summary["split"]["test_maps"] == 2
    assert summary["evaluation"]["num_objects"] == 1 and summary["evaluation"]["num_gt_maps"] == 2
    ck = read_checkpoint(out)
    opts = ck["train_args"]["options"]
    assert opts["free_bits"] == 0.25 and opts["kl"]["kind"] == "cyclic" and opts["kl"]["beta_max"] == 2.0
    assert opts["kl"]["cycle_epochs"] == 4
    assert [h["beta"] for h in ck["history"]] == pytest.approx([0.0, 1.0])  # cyclic: 2 * e / (0.5 * 4)
    assert ck["evaluation"]["objects"]["c"]["num_gt_maps"] == 2
    cmd = ck["info"]["command"]
    assert "--test-objects c" in cmd and "--free-bits 0.25" in cmd and "--kl-schedule cyclic --beta-max 2" in cmd
    assert "--cycle-epochs 4 --cycle-ratio 0.5" in cmd and "--fit-weight" not in cmd
    import shlex

    again = str(tmp_path / "again.pt")
    argv = shlex.split(cmd)[1:]
    argv[argv.index("--out") + 1] = again
    assert cli.main(argv + ["--json"]) == 0  # the stored command line reproduces the run's settings
    capsys.readouterr()
    assert read_checkpoint(again)["train_args"] == ck["train_args"]
    with open(ev_json) as f:
        assert json.load(f)["overall"] == ck["evaluation"]["overall"]
    text = open(card).read()
    assert "test objects, never trained or validated on: c" in text
    assert "| c | test |" in text and "| a | train |" in text
    assert "| h1 | 4 |" in text  # maps per hand
    assert "free bits 0.25 nats per latent dim" in text and "cyclic (4-epoch cycles" in text
    assert "## Held-out evaluation" in text and "warpgrasp train-cvae" in text

    # eval-cvae: the checkpoint's test objects by default, or the named ones
    rc = cli.main(["eval-cvae", "--model", out, "--data", root, "--k", "4", "--json"])
    assert rc == 0
    ev = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert list(ev["objects"]) == ["c"]
    assert ev["overall"]["diversity_std"] == pytest.approx(ck["evaluation"]["overall"]["diversity_std"])
    rc = cli.main(["eval-cvae", "--model", out, "--data", root, "--objects", "a,b", "--k", "4", "--json"])
    ev = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and sorted(ev["objects"]) == ["a", "b"] and ev["objects"]["a"]["in_training"] is True

    # cvae-card from the checkpoint + the dataset folder (checked against the training data's fingerprint)
    card2 = str(tmp_path / "CARD2.md")
    assert cli.main(["cvae-card", "--model", out, "--data", root, "--out", card2]) == 0
    assert "| c | test |" in open(card2).read()
    other = str(tmp_path / "other")
    _write_dataset(other, data4.points, data4.normals, data4.maps[::-1].copy(), data4.object_index,
                   data4.object_names, data4.hands)
    assert cli.main(["cvae-card", "--model", out, "--data", other, "--out", card2]) == 2
    assert "does not hold the maps" in capsys.readouterr().err


def test_default_options_are_the_measured_remedy():
    from warpgrasp.cvae.train import DEFAULT_FREE_BITS, DEFAULT_KL

    o = TrainOptions()
    assert o.kl == DEFAULT_KL and o.free_bits == DEFAULT_FREE_BITS
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bench", "results",
                        "cvae-remedy-cpu-2026-12-16.json")
    with open(path) as f:
        res = json.load(f)
    assert res["default"]["options"] == o.to_dict()  # the file was summarised with today's defaults
    rows = res["summary"]["by_variant"]
    chosen, paper = rows[res["default"]["variant"]], rows["gendexgrasp"]
    assert len(chosen["runs"]) >= 2 and chosen["options"]["free_bits"] == DEFAULT_FREE_BITS
    # on the held-out objects the default keeps the latent in use where GenDexGrasp's schedule alone does not,
    # reconstructs better, and covers the real maps best of the variants measured
    assert chosen["diversity_std"] > 10 * paper["diversity_std"]
    assert chosen["recon_attn_rmse"] < 0.8 * paper["recon_attn_rmse"]
    assert chosen["gt_to_nearest_sample_l1"] == min(r["gt_to_nearest_sample_l1"] for r in rows.values())


def test_points_option_trains_on_the_first_samples_and_evaluates_on_all(data4, tmp_path, capsys):
    """train-cvae --points N: the model trains on each object's first N (farthest-point) samples, records N, still
    samples maps on every point, --evaluate scores all of them, and cvae-card finds the training data again."""
    from warpgrasp.cvae import cli

    sub = data4.first_points(64)
    assert sub.points.shape == (4, 64, 3) and sub.maps.shape == (8, 64)
    assert np.array_equal(sub.maps, data4.maps[:, :64]) and sub.hands == data4.hands
    with pytest.raises(CVAEError, match="points"):
        data4.first_points(N + 1)
    root = str(tmp_path / "ds")
    _write_dataset(root, data4.points, data4.normals, data4.maps, data4.object_index, data4.object_names,
                   data4.hands)
    out = str(tmp_path / "p.pt")
    rc = cli.main(["train-cvae", "--data", root, "--out", out, "--epochs", "1", "--batch", "4", "--points", "64",
                   "--test-objects", "c", "--evaluate", "--eval-k", "2", "--json"])
    assert rc == 0
    capsys.readouterr()
    ck = read_checkpoint(out)
    from warpgrasp.cvae.packs import load_training_data

    trained_on = load_training_data(root).first_points(64)
    assert ck["config"]["num_points"] == 64 and ck["train_args"]["data_fingerprint"] == trained_on.fingerprint()
    maps = sample_contact_maps(out, (data4.points[2], data4.normals[2]), 2)
    assert maps.shape == (2, N)
    assert ck["evaluation"]["objects"]["c"]["num_gt_maps"] == 2
    assert "--points 64" in ck["info"]["command"]  # the card's reproduce line trains the same way
    assert cli.main(["cvae-card", "--model", out, "--data", root, "--out", str(tmp_path / "C.md")]) == 0
