"""Training of the contact-map CVAE: loss, KL schedule, resumable epochs with atomic checkpoints.

Loss of one batch (B maps, N points; y = target map, p = reconstruction through the posterior z):

    loss = recon_weight * recon(p, y) + beta(epoch) * mean_b KL(q(z | object_b, y_b) || N(0, I))

recon (the `recon` argument):
    "attn_rmse" (default, GenDexGrasp's released VAEAttnCriterion): per map sqrt(sum_i w_i (p_i - y_i)^2 / sum_i
                w_i) with w_i = exp(attn_alpha * y_i), attn_alpha = 3 (contact points weigh e^3 = 20x), mean over
                the batch; recon_weight = 1000 (their --lw_recon).
    "mse":      mean (p - y)^2, the plain MSE of the paper's text.
    "bce":      mean binary cross-entropy, points weighted by w_i as above when attn_alpha > 0.

beta(epoch) (`KLSchedule`, epoch counted from 0, constant within an epoch):
    "gendexgrasp" (default, the released training command: --lw_kld 0.05 --ann_temp 1.5 --ann_per_epochs 2):
                beta = min(beta_max, beta0 * growth ** (epoch // every)) = 0.05 * 1.5 ** (epoch // 2), capped at
                beta_max = 50 (their 36 epochs end at 0.05 * 1.5**17 = 49.3).
    "linear":   beta = beta_max * min(1, (epoch + 1) / warmup_epochs)                       (linear warm-up)
    "cyclic":   beta = beta_max * min(1, (epoch % cycle_epochs) / (ratio * cycle_epochs))  (Fu et al. 2019)
    "constant": beta = beta_max

Each epoch: shuffle the training maps (torch.Generator seeded from (seed, epoch)), Adam steps over batches, then the
validation loss (same loss through the posterior, fixed noise) and a checkpoint written atomically to out_path
(model, optimizer, epoch, history, arguments, data fingerprint). `resume=True` reads out_path and continues at the
next epoch; noise and shuffles depend only on (seed, epoch), so a resumed run equals an uninterrupted one.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import torch

from ..option_base import Options
from .data import ContactMapData
from .model import (ContactCVAE, ContactCVAEConfig, CVAEError, kl_divergence, read_checkpoint, save_checkpoint,
                    torch_device)

__all__ = ["KLSchedule", "reconstruction_loss", "cvae_loss", "train", "TrainOptions", "export_weights"]


@dataclass(frozen=True)
class KLSchedule(Options):
    """beta(epoch) of the KL term; see the module docstring for each kind's formula."""

    kind: str = "gendexgrasp"
    beta0: float = 0.05
    growth: float = 1.5
    every: int = 2
    beta_max: float = 50.0
    warmup_epochs: int = 10
    cycle_epochs: int = 10
    ratio: float = 0.5

    def __post_init__(self):
        if self.kind not in ("gendexgrasp", "linear", "cyclic", "constant"):
            raise CVAEError(f"KL schedule kind must be gendexgrasp, linear, cyclic or constant, got {self.kind!r}")
        if self.beta0 < 0 or self.beta_max < 0 or self.growth <= 0:
            raise CVAEError(f"KL schedule needs beta0, beta_max >= 0 and growth > 0, got {self}")
        if self.every < 1 or self.warmup_epochs < 1 or self.cycle_epochs < 1 or not (0 < self.ratio <= 1):
            raise CVAEError(f"KL schedule needs every, warmup_epochs, cycle_epochs >= 1 and 0 < ratio <= 1, got "
                            f"{self}")

    def beta(self, epoch: int) -> float:
        e = int(epoch)
        if self.kind == "gendexgrasp":
            return float(min(self.beta_max, self.beta0 * self.growth ** (e // self.every)))
        if self.kind == "linear":
            return float(self.beta_max * min(1.0, (e + 1) / self.warmup_epochs))
        if self.kind == "cyclic":
            return float(self.beta_max * min(1.0, (e % self.cycle_epochs) / (self.ratio * self.cycle_epochs)))
        return float(self.beta_max)


@dataclass(frozen=True)
class TrainOptions(Options):
    """Loss settings (module docstring). Stored in the checkpoint; resume refuses different ones."""

    recon: str = "attn_rmse"
    recon_weight: float = 1000.0
    attn_alpha: float = 3.0
    kl: KLSchedule = KLSchedule()
    weight_decay: float = 0.0
    grad_clip: float = 10.0  # max global gradient norm (0: off)

    def __post_init__(self):
        if self.recon not in ("attn_rmse", "mse", "bce"):
            raise CVAEError(f"recon must be attn_rmse, mse or bce, got {self.recon!r}")
        if isinstance(self.kl, dict):
            object.__setattr__(self, "kl", KLSchedule(**self.kl))
        if self.recon_weight <= 0 or self.attn_alpha < 0 or self.grad_clip < 0 or self.weight_decay < 0:
            raise CVAEError(f"recon_weight must be > 0, attn_alpha, grad_clip, weight_decay >= 0; got {self}")


def reconstruction_loss(pred: torch.Tensor, target: torch.Tensor, kind: str = "attn_rmse",
                        attn_alpha: float = 3.0) -> torch.Tensor:
    """Scalar reconstruction loss of [B, N] maps (module docstring)."""
    if kind == "mse":
        return torch.mean((pred - target) ** 2)
    w = torch.exp(attn_alpha * target) if attn_alpha > 0 else torch.ones_like(target)
    if kind == "attn_rmse":
        per = torch.sum(w * (pred - target) ** 2, dim=1) / torch.sum(w, dim=1)
        return torch.sqrt(per + 1e-12).mean()
    if kind == "bce":
        bce = torch.nn.functional.binary_cross_entropy(pred.clamp(1e-6, 1 - 1e-6), target, reduction="none")
        return torch.mean(torch.sum(w * bce, dim=1) / torch.sum(w, dim=1))
    raise CVAEError(f"unknown reconstruction loss {kind!r}")


def cvae_loss(pred, target, mu, logvar, beta: float, opts: TrainOptions):
    """(loss, recon, kl, mse) scalars of one batch."""
    recon = reconstruction_loss(pred, target, opts.recon, opts.attn_alpha)
    kl = kl_divergence(mu, logvar).mean()
    mse = torch.mean((pred.detach() - target) ** 2)
    return opts.recon_weight * recon + beta * kl, recon, kl, mse


def _epoch_generator(seed: int, epoch: int, salt: int = 0) -> torch.Generator:
    return torch.Generator(device="cpu").manual_seed((int(seed) * 1_000_003 + int(epoch) * 7919 + salt) % (2 ** 63))


def _as_data(data) -> ContactMapData:
    if isinstance(data, ContactMapData):
        return data
    if isinstance(data, (str, os.PathLike)):
        return ContactMapData.from_dataset_dir(data)
    raise CVAEError(f"data must be a ContactMapData or a dataset folder path, got {type(data).__name__}")


def _run_epoch(model, data, tensors, rows, batch_size, beta, opts, gen, optimizer=None, bar=None):
    """Mean (loss, recon, kl, mse) over the maps `rows` (training when an optimizer is given)."""
    P, Nrm, C, I = tensors
    sums = np.zeros(4)
    count = 0
    for s in range(0, len(rows), batch_size):
        b = rows[s:s + batch_size]
        uniq, inv = torch.unique(I[b], return_inverse=True)  # encode each object of the batch once
        pts, nrm, cm = P[uniq], Nrm[uniq], C[b]
        if optimizer is not None:
            pred, mu, logvar = model(pts, nrm, cm, generator=gen, object_index=inv)
            loss, recon, kl, mse = cvae_loss(pred, cm, mu, logvar, beta, opts)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if opts.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), opts.grad_clip)
            optimizer.step()
        else:
            with torch.no_grad():
                pred, mu, logvar = model(pts, nrm, cm, generator=gen, object_index=inv)
                loss, recon, kl, mse = cvae_loss(pred, cm, mu, logvar, beta, opts)
        if not torch.isfinite(loss):
            raise CVAEError(f"loss became {loss.item()} (beta {beta}); lower the learning rate")
        n = len(b)
        sums += n * np.array([loss.item(), recon.item(), kl.item(), mse.item()])
        count += n
        if bar is not None:
            bar.update(n)
            bar.set_postfix(loss=f"{sums[0] / count:.4g}", mse=f"{sums[3] / count:.4f}", refresh=False)
    return sums / max(count, 1)


def train(data, out_path, epochs: int = 36, batch_size: int = 32, lr: float = 1e-3, seed: int = 0,
          val_fraction: float = 0.1, device: str = "cpu", progress: bool = True, resume: bool = False,
          config: ContactCVAEConfig | dict | None = None, options: TrainOptions | None = None,
          extra_info: dict | None = None) -> list:
    """Train a ContactCVAE on `data` (ContactMapData or a dataset folder) and write its checkpoint to out_path.

    epochs: total epochs (with resume: the run continues until this many are done). batch_size: maps per Adam
    step. lr: Adam learning rate. seed: initial weights, train / val split, shuffles, noise. val_fraction: share
    of the maps held out for the validation loss (0: none). device: torch device. progress: tqdm bars and one line
    per epoch on stderr. config: network sizes (`ContactCVAEConfig`; norm_scale is measured on the data when left
    at None). options: loss settings (`TrainOptions`). extra_info: stored in the checkpoint as "info".

    Returns the history: one dict per epoch with epoch, beta, train_loss, train_recon, train_kl, train_mse,
    val_loss, val_recon, val_kl, val_mse (None without validation), seconds, samples_per_second.
    """
    data = _as_data(data)
    epochs, batch_size = int(epochs), int(batch_size)
    if epochs < 1 or batch_size < 1 or not (lr > 0):
        raise CVAEError(f"epochs and batch_size must be >= 1 and lr > 0, got {epochs}, {batch_size}, {lr}")
    if len(data) == 0:
        raise CVAEError("no contact maps to train on")
    options = options or TrainOptions()
    dev = torch_device(device)
    out_path = os.fspath(out_path)

    train_set, val_set = data.split(val_fraction, seed)
    fingerprint = data.fingerprint()
    run_args = {"batch_size": batch_size, "lr": float(lr), "seed": int(seed), "val_fraction": float(val_fraction),
                "options": options.to_dict(), "data_fingerprint": fingerprint}

    torch.manual_seed(int(seed))
    start_epoch, history = 0, []
    ckpt = None
    if resume and os.path.isfile(out_path):
        ckpt = read_checkpoint(out_path)
        old = ckpt.get("train_args", {})
        diff = sorted(k for k in run_args if old.get(k) != run_args[k])
        if diff:
            raise CVAEError(f"{out_path}: cannot resume, the run differs in {', '.join(diff)} (the data or the "
                            f"settings changed); train to another --out or drop --resume")
        config = ContactCVAEConfig.from_dict(ckpt["config"])
        start_epoch = int(ckpt.get("epoch", 0))
        history = list(ckpt.get("history", []))
    if config is None:
        config = ContactCVAEConfig(norm_scale=data.norm_scale(), num_points=data.num_points)
    elif isinstance(config, dict):
        config = ContactCVAEConfig.from_dict(config)
    model = ContactCVAE(config).to(dev)
    optimizer = torch.optim.Adam(model.parameters(), lr=float(lr), weight_decay=options.weight_decay)
    if ckpt is not None:
        model.load_state_dict(ckpt["state_dict"])
        if "optimizer" in ckpt:
            optimizer.load_state_dict(ckpt["optimizer"])

    tensors_train = tuple(torch.from_numpy(a).to(dev) for a in (train_set.points, train_set.normals,
                                                               train_set.maps, train_set.object_index))
    tensors_val = None if val_set is None else tuple(
        torch.from_numpy(a).to(dev) for a in (val_set.points, val_set.normals, val_set.maps, val_set.object_index))
    info = {"data": data.summary(), "train_maps": len(train_set), "val_maps": 0 if val_set is None else len(val_set),
            "torch": str(torch.__version__), "device": str(dev)}
    info.update(extra_info or {})

    tqdm = None
    if progress:
        from tqdm import tqdm
    for epoch in range(start_epoch, epochs):
        t0 = time.perf_counter()
        beta = options.kl.beta(epoch)
        gen = _epoch_generator(seed, epoch)
        rows = torch.randperm(len(train_set), generator=gen).to(dev)
        model.train()
        bar = tqdm(total=len(train_set), desc=f"epoch {epoch + 1}/{epochs}", unit="map", leave=False,
                   dynamic_ncols=True) if tqdm else None
        tr = _run_epoch(model, train_set, tensors_train, rows, batch_size, beta, options, gen, optimizer, bar)
        if bar is not None:
            bar.close()
        seconds = time.perf_counter() - t0
        va = None
        if tensors_val is not None:
            model.eval()
            vrows = torch.arange(len(val_set), device=dev)
            va = _run_epoch(model, val_set, tensors_val, vrows, batch_size, beta, options,
                            _epoch_generator(seed, 0, salt=1))
        row = {"epoch": epoch + 1, "beta": beta,
               "train_loss": float(tr[0]), "train_recon": float(tr[1]), "train_kl": float(tr[2]),
               "train_mse": float(tr[3]),
               "val_loss": None if va is None else float(va[0]), "val_recon": None if va is None else float(va[1]),
               "val_kl": None if va is None else float(va[2]), "val_mse": None if va is None else float(va[3]),
               "seconds": round(seconds, 3), "samples_per_second": round(len(train_set) / max(seconds, 1e-9), 2)}
        history.append(row)
        save_checkpoint(out_path, model, epoch=epoch + 1, epochs=epochs, history=history, train_args=run_args,
                        optimizer=optimizer.state_dict(), info=info)
        if tqdm:
            val = "" if va is None else f"  val loss {va[0]:.4g} (mse {va[3]:.4f})"
            tqdm.write(f"epoch {epoch + 1}/{epochs}  beta {beta:.3g}  train loss {tr[0]:.4g} (recon {tr[1]:.4g}, "
                       f"kl {tr[2]:.3g}, mse {tr[3]:.4f}){val}  {row['samples_per_second']:.1f} maps/s")
    return history


def export_weights(checkpoint_path, out_path, **extra) -> None:
    """Copy a training checkpoint without its optimizer state (about a third of the size), adding `extra`
    metadata: the file to ship."""
    ckpt = read_checkpoint(checkpoint_path)
    model = ContactCVAE(ckpt["config"])
    model.load_state_dict(ckpt["state_dict"])
    keep = {k: v for k, v in ckpt.items() if k not in ("state_dict", "optimizer", "format", "format_version",
                                                        "config", "num_parameters")}
    keep.update(extra)
    save_checkpoint(out_path, model, **keep)

