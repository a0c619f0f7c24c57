"""`warpgrasp train-cvae`: train the contact-map CVAE on a dataset folder.

Wire it into the main command line with `register(subparsers)` (warpgrasp/cli.py keeps the list of registrars);
`python -m warpgrasp.cvae.cli train-cvae ...` runs it alone. This module imports torch only when the command runs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

__all__ = ["register", "cmd_train_cvae", "main"]

EXAMPLE = """examples:
  warpgrasp train-cvae --data dataset/ --out contact_cvae.pt
  warpgrasp train-cvae --data dataset/ --out contact_cvae.pt --epochs 60 --batch 32 --resume
  warpgrasp train-cvae --data dataset/ --out contact_cvae.pt --kl linear --beta-max 1 --json
"""


def cmd_train_cvae(args) -> int:
    from warpgrasp.errors import WarpGraspError

    try:
        from warpgrasp.cvae import ContactMapData, KLSchedule, TrainOptions, train
    except ImportError as e:
        raise WarpGraspError(str(e)) from e

    if args.resume and not os.path.isfile(args.out):
        print(f"warpgrasp train-cvae: {args.out} does not exist yet; starting from epoch 0", file=sys.stderr)
    data = ContactMapData.from_dataset_dir(args.data, keep=args.keep)
    kl_kw = {"kind": args.kl}
    if args.beta_max is not None:
        kl_kw["beta_max"] = args.beta_max
    opts = TrainOptions(recon=args.recon, kl=KLSchedule(**kl_kw))
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    history = train(data, args.out, epochs=args.epochs, batch_size=args.batch, lr=args.lr, seed=args.seed,
                    val_fraction=args.val_fraction, device=args.device, progress=not args.json and not args.quiet,
                    resume=args.resume, options=opts)
    last = history[-1] if history else {}
    summary = {"out": args.out, "data": args.data, "objects": data.num_objects, "maps": len(data),
               "epochs": len(history), "final": last,
               "samples_per_second": round(sum(h["samples_per_second"] for h in history) / max(len(history), 1), 2)}
    if args.json:
        print(json.dumps(summary))
    else:
        val = "" if last.get("val_loss") is None else f", val loss {last['val_loss']:.4g} (mse {last['val_mse']:.4f})"
        print(f"trained {len(history)} epochs on {len(data)} maps of {data.num_objects} objects: train loss "
              f"{last.get('train_loss', float('nan')):.4g}{val} -> {args.out}")
    return 0


def register(subparsers) -> None:
    """Add the `train-cvae` subcommand to an argparse subparsers object."""
    t = subparsers.add_parser("train-cvae", help="train the GenDexGrasp contact-map CVAE on a dataset (needs torch)",
                              epilog=EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("--data", required=True, help="dataset folder (manifest.json + shards) with contact maps")
    t.add_argument("--out", required=True, help="checkpoint to write (.pt); rewritten atomically after every epoch")
    t.add_argument("--epochs", type=int, default=36, help="total epochs (default 36, GenDexGrasp's)")
    t.add_argument("--batch", type=int, default=32, help="maps per step (default 32)")
    t.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default 1e-3)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--val-fraction", type=float, default=0.1, help="maps held out for validation (default 0.1)")
    t.add_argument("--device", default="cpu", help="torch device: cpu or cuda[:N] (default cpu)")
    t.add_argument("--resume", action="store_true", help="continue from the last epoch saved in --out")
    t.add_argument("--keep", default="success", choices=["success", "valid", "all"],
                   help="which grasps' maps to train on (default: those whose shake test held)")
    t.add_argument("--recon", default="attn_rmse", choices=["attn_rmse", "mse", "bce"],
                   help="reconstruction loss (default attn_rmse, GenDexGrasp's)")
    t.add_argument("--kl", default="gendexgrasp", choices=["gendexgrasp", "linear", "cyclic", "constant"],
                   help="KL weight schedule (default gendexgrasp: 0.05 * 1.5^(epoch // 2), capped at 50)")
    t.add_argument("--beta-max", type=float, default=None, help="cap / plateau of the KL weight (default 50)")
    t.add_argument("--threads", type=int, default=0, help="torch CPU threads (default: torch's choice)")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    t.add_argument("--json", action="store_true", help="print a JSON summary (no progress bars)")
    t.set_defaults(func=cmd_train_cvae)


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
