"""Data cards of trained contact-map CVAEs: a markdown page built from a checkpoint and its dataset folder.

    from warpgrasp.cvae.card import write_card
    write_card("cvae.pt", "data/", "DATA_CARD.md")          # or: warpgrasp cvae-card --model cvae.pt --data data/

Everything but the dataset's provenance comes from the checkpoint that `train` wrote (counts per hand and object,
the train / test split by object, network, loss, schedule, history, the held-out evaluation when stored under
"evaluation"); the dataset folder adds each object's source and sha256, the generation settings and the config
hash, and is checked against the checkpoint's data fingerprint. `data_dir` is read like `train-cvae --data`: a
folder, a pack (.npz, warpgrasp.cvae.packs) or several comma-separated (provenance from every folder's manifest).
"""

from __future__ import annotations

import datetime
import json
import os

from .model import CVAEError, read_checkpoint

__all__ = ["card_facts", "render_card", "write_card", "schedule_text"]


def _fmt(x, spec=".4g"):
    return "-" if x is None else format(x, spec)


def schedule_text(kl: dict) -> str:
    """One line describing a KLSchedule dict (its kind's parameters only)."""
    kind = kl.get("kind")
    if kind == "gendexgrasp":
        return (f"gendexgrasp (beta0 {kl['beta0']:g}, x{kl['growth']:g} every {kl['every']} epochs, cap "
                f"{kl['beta_max']:g})")
    if kind == "linear":
        return f"linear (0 -> {kl['beta_max']:g} over {kl['warmup_epochs']} epochs)"
    if kind == "cyclic":
        return (f"cyclic ({kl['cycle_epochs']}-epoch cycles, 0 -> {kl['beta_max']:g} over the first "
                f"{kl['ratio']:g} of each, Fu et al. 2019)")
    return f"{kind} (beta {kl.get('beta_max', 0):g})"


def card_facts(model_path, data_dir=None, check_data: bool = True) -> dict:
    """The facts a card shows, from the checkpoint (and the dataset folder's manifest.json when given). With
    check_data the folder's maps (read with the checkpoint's keep rule) must have the checkpoint's fingerprint."""
    ck = read_checkpoint(model_path)
    info = ck.get("info", {})
    args = ck.get("train_args", {})
    summary = info.get("data", {})
    manifests = []
    if data_dir is not None:  # a dataset folder, a pack (.npz) or several comma-separated, as train-cvae --data
        for item in [t for t in str(os.fspath(data_dir)).split(",") if t]:
            mpath = os.path.join(item, "manifest.json")
            if os.path.isfile(mpath):
                with open(mpath) as f:
                    manifests.append(json.load(f))
        if check_data and args.get("data_fingerprint"):
            from .packs import load_training_data

            data = load_training_data(os.fspath(data_dir), keep=info.get("keep", "success"))
            points = int(ck.get("config", {}).get("num_points", data.num_points))
            if points < data.num_points:  # trained with train-cvae --points on the first samples
                data = data.first_points(points)
            got = data.fingerprint()
            if got != args["data_fingerprint"]:
                raise CVAEError(f"{data_dir} does not hold the maps {model_path} was trained on (data fingerprint "
                                f"{got[:16]} against {args['data_fingerprint'][:16]}); pass the training data")
    manifest = manifests[0] if len(manifests) == 1 else {}  # generation facts only when there is one source
    objects = {}
    for m in manifests:
        objs = m.get("objects", {})
        if isinstance(objs, list):
            objs = {str(o.get("name")): o for o in objs if isinstance(o, dict)}
        for name, o in (objs.items() if isinstance(objs, dict) else []):
            objects.setdefault(name, o)
    split = info.get("split") or {"by": "none", "test_objects": [], "train_objects": summary.get("objects", [])}
    rows = []
    for name in summary.get("objects", []):
        o = objects.get(name, {})
        rows.append({"name": name, "maps": summary.get("maps_per_object", {}).get(name, 0),
                     "split": "test" if name in split.get("test_objects", []) else "train",
                     "source": os.path.basename(str(o.get("source", ""))) or "-",
                     "sha256": o.get("file_sha256") or o.get("mesh_sha256") or o.get("sha256") or "-"})
    gen = manifest.get("generation", {})
    history = ck.get("history", [])
    return {
        "model": os.fspath(model_path), "data_dir": None if data_dir is None else os.fspath(data_dir),
        "summary": summary, "objects": rows, "split": split, "keep": info.get("keep", "success"),
        "train_maps": info.get("train_maps"), "val_maps": info.get("val_maps"),
        "dataset_config_sha256": manifest.get("config_sha256"), "data_fingerprint": args.get("data_fingerprint"),
        "data_seed": manifest.get("seeds", {}).get("base_seed", gen.get("base_seed")),
        "per_object": gen.get("per_object"), "generation_keep": gen.get("keep"),
        "generation_counts": manifest.get("counts"), "generation_seconds": manifest.get("seconds"),
        "config": ck.get("config", {}), "num_parameters": ck.get("num_parameters"), "options": args.get("options", {}),
        "batch_size": args.get("batch_size"), "lr": args.get("lr"), "seed": args.get("seed"),
        "val_fraction": args.get("val_fraction"), "epochs": len(history), "history": history,
        "final": history[-1] if history else {}, "device": info.get("device"), "torch": info.get("torch"),
        "command": info.get("command"), "evaluation": ck.get("evaluation"),
        "mean_maps_per_second": round(sum(h["samples_per_second"] for h in history) / len(history), 2)
        if history else None,
        "date": datetime.date.today().isoformat(),
    }


def _evaluation_lines(ev: dict) -> list:
    o = ev["overall"]
    s = ev.get("settings", {})
    cols = ["diversity_std", "gt_diversity_std", "pairwise_l1", "recon_attn_rmse", "recon_mse",
            "sample_to_nearest_gt_l1", "gt_to_nearest_gt_l1", "mean_map_to_nearest_gt_l1", "contact_fraction",
            "gt_contact_fraction", "active_units"]
    lines = [f"k = {s.get('k')} prior samples per object (seed {s.get('seed')}) on {s.get('objects_chosen')}: "
             f"{', '.join(s.get('objects', []))}. Metrics: `warpgrasp/cvae/evaluate.py`.", "",
             "| object | maps | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for name, r in ev["objects"].items():
        lines.append(f"| {name} | {r['num_gt_maps']} | " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
    lines.append(f"| **overall** | {o['num_gt_maps']} | " + " | ".join(_fmt(o.get(c)) for c in cols) + " |")
    return lines


def render_card(f: dict, title: str = "Contact-map CVAE: data card", intro=None, reproduce=None,
                notes=None) -> str:
    """Markdown of the facts from `card_facts` (plus any of weights_bytes, weights_sha256, generation_note).
    intro / notes: lists of lines; reproduce: list of shell lines (default: the training command stored in the
    checkpoint)."""
    s, fin, cfg, opt = f["summary"], f["final"], f["config"], f["options"]
    kl = opt.get("kl", {})
    split = f["split"]
    hands = sorted(s.get("maps_per_hand", {}))
    per_ho = s.get("maps_per_hand_object", {})
    test = split.get("test_objects", [])
    lines = [f"# {title}", ""]
    lines += list(intro or [f"`{os.path.basename(f['model'])}`: the GenDexGrasp contact-map CVAE "
                            "(`warpgrasp.cvae`). Load it with `warpgrasp.cvae.load_model(path)`."])
    lines += ["", "## Data", ""]
    if f.get("data_dir"):
        sha = f.get("dataset_config_sha256")
        lines.append(f"- dataset: `{f['data_dir']}`" + (f" (config sha256 `{sha}`)" if sha else "")
                     + f", data fingerprint `{str(f.get('data_fingerprint'))[:16]}`")
    if f.get("per_object") is not None:
        lines.append(f"- generation: {f['per_object']} grasps planned per (hand, object), kept: "
                     f"{f.get('generation_keep')}, base seed {f.get('data_seed')}")
    test_maps = split.get("test_maps", 0) or 0
    lines += [f"- trained on the maps of grasps kept as `{f['keep']}`: {s.get('num_maps')} contact maps "
              f"({f.get('train_maps')} train, {f.get('val_maps')} validation, {test_maps} test), "
              f"{s.get('num_points')} surface samples per object",
              f"- split by object (seed {split.get('seed')}"
              + (f", test fraction {split['test_fraction']:g}" if split.get("test_fraction") else "")
              + f"): test objects, never trained or validated on: {', '.join(test) if test else 'none'}; "
              f"validation maps drawn at random from the training objects (fraction "
              f"{_fmt(f.get('val_fraction'), 'g')})",
              ""]
    if hands:
        lines += ["| hand | maps |", "|---|---|", *[f"| {h} | {s['maps_per_hand'][h]} |" for h in hands], ""]
    lines += ["| object | split | source | sha256 | " + " | ".join(hands) + (" | " if hands else "") + "maps |",
              "|---|---|---|---|" + "---|" * (len(hands) + 1)]
    for o in f["objects"]:
        cells = [str(per_ho.get(h, {}).get(o["name"], 0)) for h in hands]
        lines.append(f"| {o['name']} | {o['split']} | {o['source']} | `{str(o['sha256'])[:16]}` | "
                     + " | ".join(cells) + (" | " if hands else "") + f"{o['maps']} |")
    fb = opt.get("free_bits", 0.0) or 0.0
    fit = opt.get("fit_weight", 0.0) or 0.0
    lines += ["", "## Training", "",
              f"- network: latent {cfg.get('latent_dim')}, object PointNet {cfg.get('point_layers')} + "
              f"{cfg.get('global_layers')}, posterior {cfg.get('posterior_layers')}, decoder "
              f"{cfg.get('decoder_layers')} -> 1; {f.get('num_parameters') or 0:,} parameters; norm_scale "
              f"{cfg.get('norm_scale', 0):.4f} m",
              f"- loss: {opt.get('recon_weight', 0):g} x {opt.get('recon')} (alpha {opt.get('attn_alpha', 0):g}) + "
              f"beta x KL" + (f" with free bits {fb:g} nats per latent dim (batch-mean KL)" if fb else "")
              + (f" + {fit:g} x Warp fit term ({opt.get('fit_loss')})" if fit else "")
              + f"; beta schedule {schedule_text(kl)}" if kl else "",
              f"- Adam lr {_fmt(f.get('lr'), 'g')}, batch {f.get('batch_size')}, {f['epochs']} epochs, seed "
              f"{f.get('seed')}",
              f"- device {f.get('device')}, torch {f.get('torch')}, {f.get('mean_maps_per_second')} maps/s, card "
              f"written {f['date']}", "",
              "## Final losses (last epoch)", "",
              "| split | loss | recon | KL (nats) | MSE | active latent dims |", "|---|---|---|---|---|---|",
              f"| train | {_fmt(fin.get('train_loss'))} | {_fmt(fin.get('train_recon'))} | "
              f"{_fmt(fin.get('train_kl'))} | {_fmt(fin.get('train_mse'))} | - |",
              f"| validation | {_fmt(fin.get('val_loss'))} | {_fmt(fin.get('val_recon'))} | "
              f"{_fmt(fin.get('val_kl'))} | {_fmt(fin.get('val_mse'))} | {_fmt(fin.get('val_active_units'), '')} |",
              ""]
    if f.get("evaluation"):
        lines += ["## Held-out evaluation", "", *_evaluation_lines(f["evaluation"]), ""]
    lines += ["## Loss curve", "",
              "| epoch | beta | train loss | train recon | train KL | val loss | val MSE | val active | s |",
              "|---|---|---|---|---|---|---|---|---|",
              *[f"| {h['epoch']} | {h['beta']:.3g} | {_fmt(h.get('train_loss'))} | {_fmt(h.get('train_recon'))} | "
                f"{_fmt(h.get('train_kl'))} | {_fmt(h.get('val_loss'))} | {_fmt(h.get('val_mse'))} | "
                f"{_fmt(h.get('val_active_units'), '')} | {h['seconds']:.0f} |" for h in f["history"]], ""]
    rep = reproduce if reproduce is not None else ([f["command"]] if f.get("command") else [])
    if rep:
        lines += ["## Reproduce", "", "```bash", *rep, "```", ""]
    if f.get("generation_note"):
        lines += [f["generation_note"], ""]
    if f.get("weights_bytes"):
        lines += [f"Weights: {f['weights_bytes']:,} bytes, sha256 `{f.get('weights_sha256')}`.", ""]
    if notes:
        lines += ["## Notes", "", *notes, ""]
    return "\n".join(lines)


def write_card(model_path, data_dir, out, check_data: bool = True, **render) -> str:
    """card_facts + render_card, written to `out` (atomically); returns the markdown."""
    from warpgrasp.io import atomic_write

    text = render_card(card_facts(model_path, data_dir, check_data), **render)

    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)

    atomic_write(os.fspath(out), write)
    return text
