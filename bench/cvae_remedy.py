"""Posterior collapse of the contact-map CVAE: GenDexGrasp's KL schedule against free bits / annealing, measured
on objects held out of training (issue 18).

    python bench/cvae_remedy.py generate                     # (a) planner-only contact-map data, ~10 min on 2 cores
    python bench/cvae_remedy.py train --batch 8 --points 512 # (b) train every VARIANT, evaluate, write the JSON
    python bench/cvae_remedy.py train --batch 8 --points 512 --seed 1 --variants gendexgrasp,gendexgrasp_fb1,...
    python bench/cvae_remedy.py summarize                    # (c) means over seeds, the default's row

(a) A cheap data source: no shake test. For every (hand, object) of HANDS x OBJECTS, `warpgrasp.plan` plans
PER_PAIR grasps and the contact maps of those that pass a plausibility filter (planner-valid, or at least
MIN_CONTACTS links within 1 mm of the object and at most MAX_PENETRATION_MM penetration) are written, with their
poses, into build/cvae_bench_data (manifest.json + one .npz per pair, a layout `ContactMapData.from_dataset_dir`
reads). The planner's strict validity (wrench test) keeps only ~15% of CPU-planned grasps, too few maps in the
time available; the looser filter still keeps grasps that touch the object with several links, which is what a
contact map describes. The shake test is what made the shipped data cost 24 min.

(b) Each VARIANT trains the same network (tools/train_shipped_cvae.py's "small" sizes, 32-d latent) for EPOCHS
epochs on the maps of the training objects (TEST_OBJECTS held out by object), then
`warpgrasp.cvae.evaluate_model` scores it on the held-out objects: diversity (mean per-point std over K prior
samples), pairwise distances, posterior reconstruction, nearest-real-map distances, contact share. The committed
runs use --batch 8 (3.3k Adam steps; batch 32 gives only 864, too few for any variant to learn to use z) and
--points 512 (the first 512 of the 2048 FPS samples: a 4x cheaper proxy that the shared 2-core CPU could afford for
19 runs); two runs at batch 32 on all 2048 points are kept for comparison. Keys: <variant>@b<batch>[n<points>]
[s<seed>]; the JSON is merged across calls and rewritten after every variant (reruns resume the checkpoints in
build/cvae_bench and only re-evaluate).

(c) Means over seeds per variant at b8n512, and the variant whose options are warpgrasp.cvae.train's defaults
(`default`). Results: bench/results/cvae-remedy-cpu-2026-12-16.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

from common import machine, object_path, save

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "build", "cvae_bench_data")
WORK = os.path.join(ROOT, "build", "cvae_bench")
HANDS = ["barrett", "allegro", "robotiq3f", "ezgripper"]
OBJECTS = ["box", "cube", "can", "sphere", "bottle", "013_apple", "017_orange", "055_baseball",
           "010_potted_meat_can", "061_foam_brick", "005_tomato_soup_can", "014_lemon"]
TEST_OBJECTS = ["005_tomato_soup_can", "014_lemon", "061_foam_brick"]  # each has a look-alike in training
PER_PAIR = 32
MIN_CONTACTS = 2
MAX_PENETRATION_MM = 3.0


def generate(out: str, hands=HANDS, objects=OBJECTS, per_pair=PER_PAIR, seed=0, threads=2) -> dict:
    """(a) Plan, filter, write contact maps + poses. Resumes: pairs whose shard exists are skipped."""
    import warp as wp

    wp.config.quiet = True
    import warpgrasp as wg
    from warpgrasp.io import atomic_write
    from warpgrasp.options import PlanOptions

    os.makedirs(os.path.join(out, "shards"), exist_ok=True)
    opt = PlanOptions(threads=threads)
    manifest = {"objects": [], "shards": [], "generation": {
        "hands": hands, "objects": objects, "per_pair": per_pair, "base_seed": seed, "planner": "warpgrasp.plan",
        "filter": f"valid or (contact_count >= {MIN_CONTACTS} and penetration_mm <= {MAX_PENETRATION_MM})",
        "shake_test": False, "plan_options": opt.to_dict()}, "counts": {}}
    task = 0
    t_all = time.perf_counter()
    for j, name in enumerate(objects):
        src = object_path(name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obj = wg.load_object(src, device="cpu")
        pts, nrm = obj.numpy_surface()
        manifest["objects"].append({"name": name, "source": os.path.basename(src)})
        for hand_name in hands:
            rel = f"shards/t{task:04d}_{hand_name}_{name}.npz"
            path = os.path.join(out, rel)
            task_seed = seed * 100_003 + task
            if not os.path.isfile(path):
                hand = wg.load_hand(hand_name, device="cpu")
                t0 = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    g = wg.plan(hand, obj, per_pair, seed=task_seed, options=opt)
                valid = np.asarray(g.valid, bool)
                cc = np.asarray(g.contact_count)
                pen = np.asarray(g.penetration_mm)
                keep = valid | ((cc >= MIN_CONTACTS) & (pen <= MAX_PENETRATION_MM))
                pose = np.asarray(g.pose, np.float64)[keep]
                cm = wg.contact_map(hand, obj, pose) if len(pose) else np.zeros((0, len(pts)))
                meta = {"hand": hand_name, "object": name, "task": task, "seed": task_seed,
                        "planned": int(len(valid)), "valid": int(valid.sum()), "kept": int(keep.sum()),
                        "seconds": round(time.perf_counter() - t0, 2)}

                def write(tmp, cm=cm, pose=pose, valid=valid, keep=keep, cc=cc, pen=pen, meta=meta):
                    with open(tmp, "wb") as f:
                        np.savez(f, contact_map=np.asarray(cm, np.float32), pose=pose, valid=valid[keep],
                                 contact_count=cc[keep], penetration_mm=pen[keep],
                                 object_points=pts.astype(np.float32), object_normals=nrm.astype(np.float32),
                                 metadata=np.array(json.dumps(meta)))

                atomic_write(path, write)
                print(json.dumps(meta), flush=True)
            with np.load(path) as z:
                meta = json.loads(str(z["metadata"]))
            manifest["shards"].append({"file": rel, "hand": hand_name, "object": name, "task": task})
            for k in ("planned", "valid", "kept"):
                manifest["counts"][k] = manifest["counts"].get(k, 0) + meta[k]
            task += 1
    manifest["generation"]["seconds_this_run"] = round(time.perf_counter() - t_all, 1)
    with open(os.path.join(out, "manifest.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    return manifest


# network: tools/train_shipped_cvae.py's "small" sizes (the shipped model's), trained the same way
SMALL = {"latent_dim": 32, "point_layers": [32, 32], "global_layers": [64, 128],
         "posterior_layers": [32, 64, 128], "decoder_layers": [128, 64, 32]}
EPOCHS, BATCH, LR, SEED, VAL_FRACTION, K = 36, 32, 1e-3, 0, 0.1, 8
# name -> (KLSchedule fields, free_bits, fit_weight)
VARIANTS = {
    "gendexgrasp": ({"kind": "gendexgrasp"}, 0.0, 0.0),                          # the paper's schedule, cap 50
    "gendexgrasp_cap1": ({"kind": "gendexgrasp", "beta_max": 1.0}, 0.0, 0.0),    # the shipped model's
    "gendexgrasp_fb0.25": ({"kind": "gendexgrasp"}, 0.25, 0.0),
    "gendexgrasp_fb0.5": ({"kind": "gendexgrasp"}, 0.5, 0.0),
    "gendexgrasp_fb1": ({"kind": "gendexgrasp"}, 1.0, 0.0),
    "gendexgrasp_fb2": ({"kind": "gendexgrasp"}, 2.0, 0.0),
    "gendexgrasp_fb4": ({"kind": "gendexgrasp"}, 4.0, 0.0),
    "gendexgrasp_fb2_fit": ({"kind": "gendexgrasp"}, 2.0, 1000.0),  # + the Warp fit term (E_c, smoothed L1)
    "cyclic1_fb0.5": ({"kind": "cyclic", "beta_max": 1.0, "cycle_epochs": 9, "ratio": 0.5}, 0.5, 0.0),
    "cyclic1_fb0.25": ({"kind": "cyclic", "beta_max": 1.0, "cycle_epochs": 9, "ratio": 0.5}, 0.25, 0.0),
    "linear1_fb0.25": ({"kind": "linear", "beta_max": 1.0, "warmup_epochs": 10}, 0.25, 0.0),
}


CONCLUSION = (
    "Without free bits GenDexGrasp's schedule collapses the posterior (KL < 0.01 nats, no active unit, every prior "
    "sample of an object is its average map); capping beta at 1 (the previously shipped settings) only slows it. "
    "Free bits restore the latent: per-point std of held-out samples grows with the floor (0.25 -> 4 nats per "
    "dimension: 0.05 -> 0.12, data 0.156) and reconstruction improves (attn-RMSE 0.154 -> 0.106). The default is "
    "GenDexGrasp's schedule with 1 nat per dimension: 28x the collapsed diversity, the best coverage of the real "
    "maps (gt_to_nearest_sample_l1), 2.3x the diversity of a linear warm-up to 1 with 0.25 nats; 2 and 4 nats add "
    "~15% diversity for 2-4x the KL and cover the real maps worse. The Warp fit term (weight 1000) left diversity and "
    "reconstruction within one seed's spread. Caveats: 3.3k Adam steps on ~750 maps, 512 of 2048 points, one "
    "network size (32-d latent); samples stay blurrier than real maps (contact share 0.007 against 0.119).")


def summarize(path: str, tag: str = "b8n512") -> dict:
    """Per-variant means over seeds of the runs keyed <variant>@<tag>[s<seed>], and the variant whose options are
    warpgrasp.cvae.train's defaults; written into the result file under "summary" and "default"."""
    from warpgrasp.cvae import TrainOptions
    from warpgrasp.io import atomic_write

    with open(path) as f:
        payload = json.load(f)
    groups = {}
    for key, v in payload["variants"].items():
        if key.split("@")[1].split("s")[0] == tag:
            groups.setdefault(v["variant"], []).append(key)
    metrics = ("diversity_std", "diversity_std_sharpened", "pairwise_l1", "recon_attn_rmse", "recon_mse",
               "sample_to_nearest_gt_l1", "gt_to_nearest_sample_l1", "contact_fraction", "gt_diversity_std",
               "gt_to_nearest_gt_l1", "mean_map_to_nearest_gt_l1", "gt_contact_fraction")
    summary = {}
    for name, keys in groups.items():
        runs = [payload["variants"][k] for k in keys]
        row = {m: float(np.mean([r["heldout"][m] for r in runs])) for m in metrics}
        row["train_kl"] = float(np.mean([r["final"]["train_kl"] for r in runs]))
        row.update(runs=keys, seeds=[r.get("seed", SEED) for r in runs], options=runs[0]["options"])
        summary[name] = row
    defaults = TrainOptions().to_dict()
    chosen = [n for n, r in summary.items() if r["options"] == defaults]
    payload["summary"] = {"tag": tag, "by_variant": summary}
    payload["default"] = {"variant": chosen[0] if chosen else None, "options": defaults,
                          "runs": summary[chosen[0]]["runs"] if chosen else []}
    payload["conclusion"] = CONCLUSION

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(payload, f, indent=1)

    atomic_write(path, write)
    return payload["default"]


def ck_info(path) -> dict:
    from warpgrasp.cvae import read_checkpoint

    return read_checkpoint(path)["info"]


def train_variants(data_dir: str, names, epochs=EPOCHS, threads=2, out_name="cvae-remedy", batch=BATCH,
                   points=None, seed=SEED) -> str:
    """(b) Train and evaluate each variant at `batch` maps per step; results go into the JSON under
    "<variant>@b<batch>", merged with the runs already there, rewritten after every variant (reruns resume the
    checkpoints). points: train and evaluate on the first `points` of each object's 2048 FPS samples (an FPS
    subset, since FPS picks in order) to cut the per-map cost; the key then ends in "n<points>"."""
    import torch

    from warpgrasp.cvae import ContactCVAEConfig, ContactMapData, KLSchedule, TrainOptions, train
    from warpgrasp.cvae.evaluate import evaluate_model

    torch.set_num_threads(threads)
    data = ContactMapData.from_dataset_dir(data_dir, keep="all")  # the filter ran at generation
    if points:
        data = ContactMapData.from_arrays(data.points[:, :points], data.normals[:, :points], data.maps[:, :points],
                                          data.object_index, data.object_names, data.hands, data.poses)
    tag = f"b{batch}" + (f"n{points}" if points else "") + (f"s{seed}" if seed != SEED else "")
    train_objects = [o for o in data.object_names if o not in TEST_OBJECTS]
    cfg = ContactCVAEConfig(norm_scale=data.select_objects(train_objects).norm_scale(), num_points=data.num_points,
                            **SMALL)
    with open(os.path.join(data_dir, "manifest.json")) as f:
        manifest = json.load(f)
    payload = {"what": "held-out diversity and reconstruction of the contact-map CVAE under KL remedies (issue 18)",
               "machine": machine("cpu"), "data": {"dir": os.path.relpath(data_dir, ROOT), **data.summary(),
                                                   "generation": manifest.get("generation"),
                                                   "counts": manifest.get("counts")},
               "settings": {"network": SMALL, "epochs": epochs, "lr": LR, "seed": SEED,
                            "val_fraction": VAL_FRACTION, "test_objects": TEST_OBJECTS, "k": K,
                            "recon": "1000 x attn_rmse (alpha 3)", "torch_threads": threads},
               "variants": {}}
    old = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", f"{out_name}-cpu-2026-12-16.json")
    if os.path.isfile(old):
        with open(old) as f:
            prev = json.load(f)
        payload["variants"] = prev.get("variants", {})
        payload.update({k: prev[k] for k in ("default", "conclusion") if k in prev})
    os.makedirs(WORK, exist_ok=True)
    path = None
    for name in names:
        kl, fb, fit = VARIANTS[name]
        opts = TrainOptions(kl=KLSchedule(**kl), free_bits=fb, fit_weight=fit)
        ckpt = os.path.join(WORK, f"{name}_{tag}.pt")
        hist = train(data, ckpt, epochs=epochs, batch_size=batch, lr=LR, seed=seed, val_fraction=VAL_FRACTION,
                     progress=False, resume=True, config=cfg, options=opts, test_objects=TEST_OBJECTS)
        ev = evaluate_model(ckpt, data, k=K, seed=SEED)  # the same prior draws for every run
        last = hist[-1]
        payload["variants"][f"{name}@{tag}"] = {
            "variant": name, "batch": batch, "points": data.num_points, "seed": seed,
            "steps": len(hist) * -(-ck_info(ckpt)["train_maps"] // batch),
            "options": opts.to_dict(), "train_seconds": round(sum(h["seconds"] for h in hist), 1),
            "final": {k: last[k] for k in ("train_loss", "train_recon", "train_kl", "train_kl_fb", "val_loss",
                                           "val_recon", "val_kl", "val_mse", "val_active_units")},
            "kl_curve": [round(h["train_kl"], 3) for h in hist], "beta_curve": [h["beta"] for h in hist],
            "heldout": ev["overall"], "heldout_objects": ev["objects"]}
        o = ev["overall"]
        print(f"{name}@{tag}: diversity {o['diversity_std']:.4f} (sharp {o['diversity_std_sharpened']:.4f}, data "
              f"{o['gt_diversity_std']:.4f}) recon attn {o['recon_attn_rmse']:.4f} mse {o['recon_mse']:.4f} "
              f"sample->gt {o['sample_to_nearest_gt_l1']:.4f} (mean map {o['mean_map_to_nearest_gt_l1']:.4f}, gt->gt "
              f"{o['gt_to_nearest_gt_l1']:.4f}) contact {o['contact_fraction']:.3f} "
              f"(data {o['gt_contact_fraction']:.3f}) "
              f"kl {last['train_kl']:.2f}  {sum(h['seconds'] for h in hist):.0f} s training", flush=True)
        path = save(out_name, "cpu", payload)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("step", choices=["generate", "train", "summarize"])
    p.add_argument("--data", default=DATA)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated VARIANTS to train")
    p.add_argument("--epochs", type=int, default=EPOCHS)
    p.add_argument("--batch", type=int, default=BATCH)
    p.add_argument("--points", type=int, default=None, help="use the first N of each object's FPS samples")
    p.add_argument("--seed", type=int, default=SEED, help="training seed (weights, validation split, shuffles)")
    a = p.parse_args(argv)
    if a.step == "generate":
        m = generate(a.data, threads=a.threads)
        print(json.dumps(m["counts"]))
    elif a.step == "train":
        print(train_variants(a.data, a.variants.split(","), a.epochs, a.threads, batch=a.batch, points=a.points,
                             seed=a.seed))
    else:
        path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "cvae-remedy-cpu-2026-12-16.json")
        print(json.dumps(summarize(path)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
