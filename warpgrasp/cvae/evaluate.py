"""Held-out evaluation of a contact-map CVAE: how much its prior samples vary, how well it reconstructs, and
whether its samples look like real maps, per object and overall.

    from warpgrasp.cvae import evaluate_model, ContactMapData
    report = evaluate_model("cvae.pt", ContactMapData.from_dataset_dir("data/"), k=8, seed=0)  # = warpgrasp eval-cvae
    report["overall"]["diversity_std"], report["objects"]["014_lemon"]["sample_to_nearest_gt_l1"]

Objects: by default the checkpoint's held-out test objects (`info["split"]["test_objects"]`, written by `train`
with test_objects / test_fraction), else every object of the data. Per object, with s_1..s_k the k prior samples
(z ~ N(0, I) from torch.Generator().manual_seed(seed), raw probabilities, not sharpened unless named so) and
g_1..g_m the object's ground-truth maps, every map [N] over the object's N surface samples:

    diversity_std             mean_i std_a s_a(i)              (population std over the k samples, per point)
    diversity_std_sharpened   the same after GenDexGrasp's sharpening (>= 0.5 -> 1), what the fitter receives
    pairwise_l1 / pairwise_l2 mean over sample pairs a < b of mean_i |s_a - s_b| / sqrt(mean_i (s_a - s_b)^2)
    gt_diversity_std, gt_pairwise_l1, gt_pairwise_l2     the same over the ground-truth maps (the data's spread)
    recon_attn_rmse           posterior reconstruction of each g with z = posterior mean: GenDexGrasp's attention-
                              weighted RMSE sqrt(sum_i w_i (p_i - g_i)^2 / sum_i w_i), w_i = exp(alpha g_i), mean
    recon_mse                 mean_i (p_i - g_i)^2 of the same reconstructions
    kl, active_units          mean KL(q(z | object, g) || N(0, I)) (nats) and latent dims whose posterior mean
                              varies over the object's maps (variance > 0.01, Burda et al. 2016)
    sample_to_nearest_gt_l1   mean over samples of min_j mean_i |s_a - g_j|: does each sample resemble a real map
    gt_to_nearest_sample_l1   mean over ground truths of min_a mean_i |s_a - g_j|: do the samples cover the data
    gt_to_nearest_gt_l1       leave-one-out min_{j' != j} mean_i |g_j - g_j'|: how close real maps are to each other
    mean_map_to_nearest_gt_l1 min_j mean_i |mean(g) - g_j|: the score of a collapsed model that always returns the
                              average map (a sample_to_nearest_gt_l1 near it means the samples are that average)
    contact_fraction          mean over samples of the share of points with s(i) >= threshold (0.5): the contact
                              area the fitter is asked to touch; gt_contact_fraction the same over the real maps.
                              Averages of smooth maps rarely reach 0.5, so a collapsed model shows ~0 here, which
                              the L1 distances above (small for blurry maps) do not reveal

`overall` holds the unweighted mean over the objects of every metric. Everything is JSON-ready.
"""

from __future__ import annotations

import numpy as np
import torch

from .data import ContactMapData
from .model import ContactCVAE, CVAEError, kl_divergence, load_model, sample_contact_maps, sharpen_maps, torch_device
from .train import active_units

__all__ = ["evaluate_model", "store_evaluation", "map_diversity", "pairwise_distances", "nearest_distances", "METRICS"]

METRICS = ("diversity_std", "diversity_std_sharpened", "pairwise_l1", "pairwise_l2", "gt_diversity_std",
           "gt_pairwise_l1", "gt_pairwise_l2", "recon_attn_rmse", "recon_mse", "kl", "active_units",
           "sample_to_nearest_gt_l1", "gt_to_nearest_sample_l1", "gt_to_nearest_gt_l1", "mean_map_to_nearest_gt_l1",
           "contact_fraction", "gt_contact_fraction")


def map_diversity(maps) -> float:
    """Mean over points of the population std over maps [k, N] (0 for fewer than two maps)."""
    maps = np.asarray(maps, dtype=np.float64)
    return float(maps.std(axis=0).mean()) if len(maps) >= 2 else 0.0


def _cdist(a: torch.Tensor, b: torch.Tensor, p: float, chunk: int = 256) -> torch.Tensor:
    """[len(a), len(b)] per-point-normalised distances: mean_i |a - b| (p = 1) or sqrt(mean_i (a - b)^2) (p = 2),
    in chunks of rows so that m x m over 2048 points stays small."""
    N = a.shape[1]
    norm = N if p == 1 else N ** 0.5
    out = [torch.cdist(a[s:s + chunk].double(), b.double(), p=p) / norm for s in range(0, len(a), chunk)]
    return torch.cat(out) if out else torch.zeros((0, len(b)), dtype=torch.float64)


def pairwise_distances(maps) -> tuple:
    """(mean pairwise L1, mean pairwise L2) over the pairs a < b of maps [k, N] (module docstring); (0, 0) for
    fewer than two maps."""
    m = torch.as_tensor(np.asarray(maps, dtype=np.float64))
    if len(m) < 2:
        return 0.0, 0.0
    iu = torch.triu_indices(len(m), len(m), offset=1)
    return tuple(float(_cdist(m, m, p)[iu[0], iu[1]].mean()) for p in (1, 2))


def nearest_distances(samples, truths) -> tuple:
    """(for each sample: min over truths of mean_i |s - g| [k], for each truth: min over samples [m])."""
    d = _cdist(torch.as_tensor(np.asarray(samples, np.float64)), torch.as_tensor(np.asarray(truths, np.float64)), 1)
    return d.min(dim=1).values.numpy(), d.min(dim=0).values.numpy()


@torch.no_grad()
def _posterior(model: ContactCVAE, points, normals, maps, batch_size: int, alpha: float):
    """Reconstructions of maps [m, N] of one object with z = posterior mean: (attn_rmse [m], mse [m], kl [m],
    mu [m, Z])."""
    dev = next(model.parameters()).device
    p = torch.from_numpy(points).to(dev)[None]
    n = torch.from_numpy(normals).to(dev)[None]
    x = model.preprocess(p, n)
    f, g = model.encode_object(x)
    out = [[], [], [], []]
    for s in range(0, len(maps), batch_size):
        c = torch.from_numpy(maps[s:s + batch_size]).to(dev)
        idx = torch.zeros(len(c), dtype=torch.long, device=dev)
        mu, logvar = model.encode_posterior(x[idx], c)
        pred = model.decode(f, g, mu, idx)
        w = torch.exp(alpha * c)
        out[0].append(torch.sqrt(torch.sum(w * (pred - c) ** 2, dim=1) / torch.sum(w, dim=1) + 1e-12).cpu())
        out[1].append(torch.mean((pred - c) ** 2, dim=1).cpu())
        out[2].append(kl_divergence(mu, logvar).cpu())
        out[3].append(mu.cpu())
    return [torch.cat(o) for o in out]


def _default_objects(model, data: ContactMapData) -> tuple:
    split = (getattr(model, "checkpoint_info", {}) or {}).get("info", {}).get("split") or {}
    test = [o for o in split.get("test_objects", []) if o in data.object_names]
    if split.get("test_objects") and not test:
        raise CVAEError(f"the model's test objects {split['test_objects']} are not in this data "
                        f"({data.object_names}); pass objects=")
    return (test, "checkpoint test objects") if test else (list(data.object_names), "every object of the data")


def evaluate_model(model, data, objects=None, k: int = 8, seed: int = 0, batch_size: int = 32,
             device: str | None = None, threshold: float = 0.5) -> dict:
    """Diversity, reconstruction and realism of `model`'s maps on `objects` of `data` (module docstring).

    model: a ContactCVAE or a checkpoint path (loaded on `device`, default CPU). data: ContactMapData or a
    dataset folder (read with keep="success"). objects: names (default: the checkpoint's test objects, else all).
    k: prior samples per object (>= 2). seed: their latents. Returns {"objects": {name: metrics}, "overall":
    metrics averaged over objects, "settings": ...}."""
    if isinstance(model, (str, bytes)) or hasattr(model, "__fspath__"):
        model = load_model(model, device=device or "cpu")
    elif device is not None:
        model = model.to(torch_device(device))
    if not isinstance(model, ContactCVAE):
        raise CVAEError(f"model must be a ContactCVAE or a checkpoint path, got {type(model).__name__}")
    if not isinstance(data, ContactMapData):
        data = ContactMapData.from_dataset_dir(data)
    k = int(k)
    if k < 2:
        raise CVAEError(f"k must be >= 2 (diversity needs two samples), got {k}")
    info = getattr(model, "checkpoint_info", {}) or {}
    if objects is None:
        objects, chosen = _default_objects(model, data)
    else:
        objects, chosen = [str(o) for o in objects], "given"
    sub = data.select_objects(objects)
    alpha = float(info.get("train_args", {}).get("options", {}).get("attn_alpha", 3.0))
    split = info.get("info", {}).get("split")
    trained_on = set(split["train_objects"] if split else info.get("info", {}).get("data", {}).get("objects", []))
    was_training = model.training
    model.eval()
    per = {}
    for j, name in enumerate(sub.object_names):
        gt = sub.maps[sub.object_index == j]
        pts, nrm = sub.points[j], sub.normals[j]
        samples = sample_contact_maps(model, (pts, nrm), k=k, seed=seed, sharpen=False)
        sharp = sharpen_maps(samples, threshold)
        row = {"num_gt_maps": int(len(gt)), "in_training": name in trained_on,
               "diversity_std": map_diversity(samples), "diversity_std_sharpened": map_diversity(sharp),
               "contact_fraction": float((samples >= threshold).mean()),
               "gt_contact_fraction": float((gt >= threshold).mean()) if len(gt) else None}
        row["pairwise_l1"], row["pairwise_l2"] = pairwise_distances(samples)
        row["gt_diversity_std"] = map_diversity(gt)
        row["gt_pairwise_l1"], row["gt_pairwise_l2"] = pairwise_distances(gt)
        if len(gt):
            rmse, mse, kl, mu = _posterior(model, pts, nrm, gt, batch_size, alpha)
            row.update(recon_attn_rmse=float(rmse.mean()), recon_mse=float(mse.mean()), kl=float(kl.mean()),
                       active_units=active_units(mu))
            s_near, g_near = nearest_distances(samples, gt)
            row.update(sample_to_nearest_gt_l1=float(s_near.mean()), gt_to_nearest_sample_l1=float(g_near.mean()))
            mean_near, _ = nearest_distances(gt.mean(axis=0, keepdims=True), gt)
            row["mean_map_to_nearest_gt_l1"] = float(mean_near[0])
            if len(gt) >= 2:
                d = _cdist(torch.from_numpy(gt), torch.from_numpy(gt), 1)
                d.fill_diagonal_(float("inf"))
                row["gt_to_nearest_gt_l1"] = float(d.min(dim=1).values.mean())
        per[name] = row
    model.train(was_training)
    overall = {"num_objects": len(per), "num_gt_maps": int(sum(r["num_gt_maps"] for r in per.values()))}
    for m in METRICS:
        vals = [r[m] for r in per.values() if r.get(m) is not None]
        overall[m] = float(np.mean(vals)) if vals else None
    settings = {"k": k, "seed": int(seed), "threshold": float(threshold), "objects": list(sub.object_names),
                "objects_chosen": chosen, "attn_alpha": alpha, "data": data.source,
                "epoch": info.get("epoch"), "train_options": info.get("train_args", {}).get("options")}
    return {"objects": per, "overall": overall, "settings": settings}


def store_evaluation(path, report: dict) -> None:
    """Add `report` (from evaluate_model) to the checkpoint at `path` under "evaluation" (atomic rewrite); the
    data card shows it."""
    from warpgrasp.io import atomic_write

    from .model import read_checkpoint

    ckpt = read_checkpoint(path)
    ckpt["evaluation"] = report
    atomic_write(str(path), lambda tmp: torch.save(ckpt, tmp))
