"""`warpgrasp train-cvae`, `warpgrasp eval-cvae`, `warpgrasp cvae-card`: train the contact-map CVAE on a dataset
folder, evaluate it on held-out objects, write its data card.

Wire them into the main command line with `register(subparsers)` (warpgrasp/cli.py keeps the list of registrars);
`python -m warpgrasp.cvae.cli train-cvae ...` runs them alone. This module imports torch only when a command runs.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys

__all__ = ["register", "cmd_train_cvae", "cmd_eval_cvae", "cmd_cvae_card", "main"]

EXAMPLE = """examples:
  warpgrasp train-cvae --data dataset/ --out contact_cvae.pt --test-objects 014_lemon,005_tomato_soup_can
  warpgrasp train-cvae --data dataset/ --out contact_cvae.pt --test-fraction 0.2 --evaluate --card DATA_CARD.md
  warpgrasp train-cvae --data dataset/ --out contact_cvae.pt --epochs 60 --batch 32 --resume
  warpgrasp train-cvae --data dataset/ --out paper.pt --kl-schedule gendexgrasp --free-bits 0   # GenDexGrasp's
  warpgrasp train-cvae --data dataset/ --out cvae.pt --device cuda:0 --batch 64
"""

CARD_EXAMPLE = """examples:
  warpgrasp cvae-card --model contact_cvae.pt --data dataset/ --out DATA_CARD.md
  warpgrasp cvae-card --model contact_cvae.pt --data maps.npz --out DATA_CARD.md --json
"""

EVAL_EXAMPLE = """examples:
  warpgrasp eval-cvae --model contact_cvae.pt --data dataset/                  # the checkpoint's test objects
  warpgrasp eval-cvae --model contact_cvae.pt --data dataset/ --objects 014_lemon --k 16 --out eval.json
"""

_TRAIN_FLAGS = ("data", "epochs", "batch", "points", "lr", "seed", "val_fraction", "keep", "recon", "test_objects",
                "test_fraction", "device")
_KL_FLAGS = {"gendexgrasp": (("beta0", "beta0"), ("kl-growth", "growth"), ("kl-every", "every")),
             "linear": (("warmup-epochs", "warmup_epochs"),), "cyclic": (("cycle-epochs", "cycle_epochs"),
                                                                         ("cycle-ratio", "ratio")), "constant": ()}


def _csv(text):
    return [t.strip() for t in str(text).split(",") if t.strip()] if text else []


def _options(args):
    """TrainOptions from the flags: the measured default schedule (train.DEFAULT_KL) unless --kl-schedule names one
    (then that kind's own defaults, e.g. GenDexGrasp's cap of 50), with every flag given applied on top."""
    from warpgrasp.cvae import KLSchedule, TrainOptions
    from warpgrasp.cvae.train import DEFAULT_FREE_BITS, DEFAULT_KL

    kl = DEFAULT_KL if args.kl_schedule is None else KLSchedule(kind=args.kl_schedule)
    over = {name: getattr(args, flag) for name, flag in (
        ("beta0", "beta0"), ("growth", "kl_growth"), ("every", "kl_every"), ("beta_max", "beta_max"),
        ("warmup_epochs", "warmup_epochs"), ("cycle_epochs", "cycle_epochs"), ("ratio", "cycle_ratio"))
        if getattr(args, flag) is not None}
    kl = kl.replace(**over) if over else kl
    return TrainOptions(recon=args.recon, kl=kl,
                        free_bits=DEFAULT_FREE_BITS if args.free_bits is None else args.free_bits,
                        fit_weight=args.fit_weight, fit_loss=args.fit_loss)


def _command_line(args, opts) -> str:
    """The train-cvae command that reproduces this run: the flags given, and the KL term spelled out in full (so
    the line does not depend on a later version's defaults)."""
    parts = ["warpgrasp", "train-cvae"]
    for flag in _TRAIN_FLAGS:
        v = getattr(args, flag)
        if v is not None and v is not False:
            parts += [f"--{flag.replace('_', '-')}", str(v)]
    kl = opts.kl
    parts += ["--kl-schedule", kl.kind, "--beta-max", f"{kl.beta_max:g}"]
    for flag, field in _KL_FLAGS[kl.kind]:
        parts += [f"--{flag}", f"{getattr(kl, field):g}"]
    parts += ["--free-bits", f"{opts.free_bits:g}"]
    if opts.fit_weight > 0:
        parts += ["--fit-weight", f"{opts.fit_weight:g}", "--fit-loss", opts.fit_loss]
    parts += ["--out", args.out]
    return shlex.join(parts)


def cmd_train_cvae(args) -> int:
    from warpgrasp.errors import WarpGraspError

    try:
        from warpgrasp.cvae import train
    except ImportError as e:
        raise WarpGraspError(str(e)) from e

    if args.resume and not os.path.isfile(args.out):
        print(f"warpgrasp train-cvae: {args.out} does not exist yet; starting from epoch 0", file=sys.stderr)
    from warpgrasp.cvae.packs import load_training_data

    data = load_training_data(args.data, keep=args.keep)
    full = data  # --evaluate scores on every sample, as sample_contact_maps is used
    if args.points:
        data = data.first_points(args.points)
    opts = _options(args)
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    test_objects = _csv(args.test_objects) if args.test_objects else None
    history = train(data, args.out, epochs=args.epochs, batch_size=args.batch, lr=args.lr, seed=args.seed,
                    val_fraction=args.val_fraction, device=args.device, progress=not args.json and not args.quiet,
                    resume=args.resume, options=opts, test_objects=test_objects,
                    test_fraction=args.test_fraction or 0.0,
                    extra_info={"keep": args.keep, "command": _command_line(args, opts)})
    last = history[-1] if history else {}
    summary = {"out": args.out, "data": args.data, "objects": data.num_objects, "maps": len(data),
               "epochs": len(history), "final": last,
               "samples_per_second": round(sum(h["samples_per_second"] for h in history) / max(len(history), 1), 2)}
    from warpgrasp.cvae import read_checkpoint

    summary["split"] = read_checkpoint(args.out)["info"]["split"]
    if args.evaluate:
        from warpgrasp.cvae.evaluate import evaluate_model, store_evaluation

        ev = evaluate_model(args.out, full, k=args.eval_k, seed=args.seed, device=args.device)
        store_evaluation(args.out, ev)
        summary["evaluation"] = ev["overall"]
        if args.eval_out:
            _write_json(args.eval_out, ev)
    if args.card:
        from warpgrasp.cvae.card import write_card

        write_card(args.out, args.data, args.card, check_data=False)  # the data was just read for training
        summary["card"] = args.card
    if args.json:
        print(json.dumps(summary))
    else:
        val = "" if last.get("val_loss") is None else f", val loss {last['val_loss']:.4g} (mse {last['val_mse']:.4f})"
        print(f"trained {len(history)} epochs on {summary['split']['train_maps']} maps of "
              f"{len(summary['split']['train_objects'])} objects: train loss "
              f"{last.get('train_loss', float('nan')):.4g}{val} -> {args.out}")
        if "evaluation" in summary:
            print(_eval_line(summary["evaluation"], summary["split"]["test_objects"]))
    return 0


def _eval_line(o: dict, objects) -> str:
    return (f"held out {', '.join(objects) if objects else '(no test objects: all objects)'}: diversity "
            f"{o['diversity_std']:.3f} (data {o['gt_diversity_std']:.3f}), recon attn-RMSE "
            f"{o['recon_attn_rmse']:.4f}, MSE {o['recon_mse']:.4f}, sample -> nearest real map L1 "
            f"{o['sample_to_nearest_gt_l1']:.3f} (real -> real {_f(o.get('gt_to_nearest_gt_l1'))}, mean map "
            f"{o['mean_map_to_nearest_gt_l1']:.3f})")


def _f(x):
    return "-" if x is None else f"{x:.3f}"


def _write_json(path, payload) -> None:
    from warpgrasp.io import atomic_write, json_default

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(payload, f, indent=1, default=json_default)

    atomic_write(path, write)


def cmd_eval_cvae(args) -> int:
    from warpgrasp.errors import WarpGraspError

    try:
        from warpgrasp.cvae import read_checkpoint
        from warpgrasp.cvae.evaluate import evaluate_model, store_evaluation
    except ImportError as e:
        raise WarpGraspError(str(e)) from e
    keep = args.keep or read_checkpoint(args.model).get("info", {}).get("keep", "success")
    from warpgrasp.cvae.packs import load_training_data

    data = load_training_data(args.data, keep=keep)
    ev = evaluate_model(args.model, data, objects=_csv(args.objects) or None, k=args.k, seed=args.seed,
                  device=args.device)
    if args.store:
        store_evaluation(args.model, ev)
    if args.out:
        _write_json(args.out, ev)
    if args.json:
        print(json.dumps(ev))
    else:
        for name, r in ev["objects"].items():
            print(f"{name}: {r['num_gt_maps']} maps{' (trained on)' if r['in_training'] else ''}, diversity "
                  f"{r['diversity_std']:.3f} (data {r['gt_diversity_std']:.3f}), recon attn-RMSE "
                  f"{r.get('recon_attn_rmse', float('nan')):.4f}, sample -> nearest real L1 "
                  f"{r.get('sample_to_nearest_gt_l1', float('nan')):.3f}")
        print(_eval_line(ev["overall"], ev["settings"]["objects"]))
    return 0


def cmd_cvae_card(args) -> int:
    from warpgrasp.errors import WarpGraspError

    try:
        from warpgrasp.cvae.card import write_card
    except ImportError as e:
        raise WarpGraspError(str(e)) from e
    text = write_card(args.model, args.data, args.out, check_data=not args.no_check)
    if args.json:
        print(json.dumps({"out": args.out, "model": args.model, "data": args.data, "characters": len(text)}))
    else:
        print(f"wrote {args.out}")
    return 0


def register(subparsers) -> None:
    """Add the `train-cvae`, `eval-cvae` and `cvae-card` subcommands to an argparse subparsers object."""
    t = subparsers.add_parser("train-cvae", help="train the GenDexGrasp contact-map CVAE on a dataset (needs torch)",
                              epilog=EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("--data", required=True, help="dataset folder (manifest.json + shards) with contact maps, a "
                                                 "contact-map pack (.npz, warpgrasp.cvae.packs), or several, "
                                                 "comma-separated (merged)")
    t.add_argument("--out", required=True, help="checkpoint to write (.pt); rewritten atomically after every epoch")
    t.add_argument("--epochs", type=int, default=36, help="total epochs (default 36, GenDexGrasp's)")
    t.add_argument("--batch", type=int, default=32, help="maps per step (default 32)")
    t.add_argument("--points", type=int, default=None,
                   help="train on the first N of each object's farthest-point samples (default: all 2048); about "
                        "2048 / N times cheaper per map, and the model still takes any N at inference")
    t.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    t.add_argument("--seed", type=int, default=0, help="weights, splits, shuffles, noise (default 0)")
    t.add_argument("--val-fraction", type=float, default=0.1,
                   help="maps of the training objects held out for the validation loss (default 0.1)")
    t.add_argument("--test-objects", default=None,
                   help="comma-separated objects held out of training and validation (the split is by object)")
    t.add_argument("--test-fraction", type=float, default=None,
                   help="instead of --test-objects: hold out this share of the objects, drawn with --seed")
    t.add_argument("--device", default="cpu", help="torch device: cpu or cuda[:N] (default cpu)")
    t.add_argument("--resume", action="store_true", help="continue from the last epoch saved in --out")
    t.add_argument("--keep", default="success", choices=["success", "valid", "all"],
                   help="which grasps' maps to train on (default: those whose shake test held)")
    t.add_argument("--recon", default="attn_rmse", choices=["attn_rmse", "mse", "bce"],
                   help="reconstruction loss (default attn_rmse, GenDexGrasp's, weight 1000)")
    k = t.add_argument_group("KL term (default: the measured remedy in warpgrasp.cvae.train.DEFAULT_KL / "
                             "DEFAULT_FREE_BITS)")
    k.add_argument("--kl-schedule", "--kl", dest="kl_schedule", default=None,
                   choices=["gendexgrasp", "linear", "cyclic", "constant"],
                   help="beta schedule; naming one starts from that kind's own defaults (gendexgrasp: 0.05 * "
                        "1.5^(epoch // 2), capped at 50)")
    k.add_argument("--beta-max", type=float, default=None, help="cap / plateau of the KL weight")
    k.add_argument("--beta0", type=float, default=None, help="gendexgrasp: first beta (0.05)")
    k.add_argument("--kl-growth", type=float, default=None, help="gendexgrasp: growth factor (1.5)")
    k.add_argument("--kl-every", type=int, default=None, help="gendexgrasp: epochs per growth step (2)")
    k.add_argument("--warmup-epochs", type=int, default=None, help="linear: epochs to reach beta-max (10)")
    k.add_argument("--cycle-epochs", type=int, default=None, help="cyclic: epochs per cycle (10)")
    k.add_argument("--cycle-ratio", type=float, default=None, help="cyclic: share of a cycle spent rising (0.5)")
    k.add_argument("--free-bits", type=float, default=None,
                   help="KL floor per latent dimension in nats, on the batch-mean KL (Kingma et al. 2016); 0: off")
    f = t.add_argument_group("Warp fit term (needs shards with the grasp pose of every map)")
    f.add_argument("--fit-weight", type=float, default=0.0,
                   help="weight of E_fit, GenDexGrasp's fitting energy of the data grasp against the "
                        "reconstruction, computed by Warp through warpgrasp.torch (default 0: off)")
    f.add_argument("--fit-loss", default="l1", choices=["l1", "l2"], help="E_fit's error (default l1)")
    e = t.add_argument_group("after training")
    e.add_argument("--evaluate", action="store_true",
                   help="evaluate on the test objects (warpgrasp.cvae.evaluate) and store it in the checkpoint")
    e.add_argument("--eval-k", type=int, default=8, help="prior samples per object for --evaluate (default 8)")
    e.add_argument("--eval-out", default=None, help="also write the evaluation as JSON here")
    e.add_argument("--card", default=None, help="write the data card (markdown) here")
    t.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: torch's choice)")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    t.add_argument("--json", action="store_true", help="print a JSON summary (no progress bars)")
    t.set_defaults(func=cmd_train_cvae)

    v = subparsers.add_parser("eval-cvae", help="held-out diversity / reconstruction of a contact-map CVAE",
                              epilog=EVAL_EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    v.add_argument("--model", required=True, help="checkpoint (.pt) from train-cvae")
    v.add_argument("--data", required=True, help="dataset folder or pack (.npz) with the objects' ground-truth "
                                                 "contact maps")
    v.add_argument("--objects", default=None, help="comma-separated objects (default: the checkpoint's test "
                                                   "objects, else every object of the data)")
    v.add_argument("--k", type=int, default=8, help="prior samples per object (default 8)")
    v.add_argument("--seed", type=int, default=0, help="seed of the prior samples (default 0)")
    v.add_argument("--keep", default=None, choices=["success", "valid", "all"],
                   help="ground-truth maps to compare with (default: the checkpoint's training keep rule)")
    v.add_argument("--device", default="cpu", help="torch device (default cpu)")
    v.add_argument("--out", default=None, help="write the JSON report here")
    v.add_argument("--store", action="store_true", help="store the report in the checkpoint (for the data card)")
    v.add_argument("--json", action="store_true", help="print the JSON report")
    v.set_defaults(func=cmd_eval_cvae)

    c = subparsers.add_parser("cvae-card", help="write the data card of a trained contact-map CVAE",
                              epilog=CARD_EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("--model", required=True, help="checkpoint (.pt) from train-cvae")
    c.add_argument("--data", required=True,
                   help="the data it was trained on, as train-cvae --data (a folder, a pack, or several)")
    c.add_argument("--out", required=True, help="markdown file to write, e.g. DATA_CARD.md")
    c.add_argument("--no-check", action="store_true", help="skip checking the data against the checkpoint's "
                                                           "fingerprint (reads every map)")
    c.add_argument("--json", action="store_true", help="print what was written as one JSON line")
    c.set_defaults(func=cmd_cvae_card)


def main(argv=None) -> int:
    from warpgrasp.errors import WarpGraspError

    p = argparse.ArgumentParser(prog="warpgrasp", description="warpgrasp contact-map CVAE")
    sub = p.add_subparsers(dest="command", required=True)
    register(sub)
    args = p.parse_args(argv)
    try:
        return args.func(args)
    except (WarpGraspError, FileNotFoundError) as e:
        print(f"warpgrasp {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"warpgrasp {args.command}: interrupted (resume with --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
