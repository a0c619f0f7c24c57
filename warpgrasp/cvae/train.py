"""Training of the contact-map CVAE: loss, KL schedule, resumable epochs with atomic checkpoints.

Loss of one batch (B maps, N points, Z latent dims; y = target map, p = reconstruction through the posterior z):

    loss = recon_weight * recon(p, y) + beta(epoch) * KL_fb + fit_weight * E_fit
    KL_j  = mean_b KL(q(z_j | object_b, y_b) || N(0, 1))              (batch-mean KL of latent dim j, nats)
    KL_fb = sum_j max(free_bits, KL_j)                                 (free bits, Kingma et al. 2016; = sum_j KL_j
                                                                        = mean_b KL(q || N(0, I)) when free_bits = 0)

free bits: a dimension whose batch-mean KL is below `free_bits` nats costs the constant free_bits, so the KL term
stops pulling it toward the prior; the posterior can keep that much information per dimension at no cost. Without
it GenDexGrasp's schedule (beta up to 50 against 1000 x recon) drives the KL below 0.01 nats by epoch 30 on ~1k
maps, the decoder learns to ignore z and every prior sample of an object is the same average map
(bench/cvae_remedy.py measures it; DEFAULT_FREE_BITS below).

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

E_fit (optional, fit_weight > 0; needs data with the grasp pose and hand of every map): GenDexGrasp's fitting
energy of the data's own grasp against the reconstruction, computed by Warp through `warpgrasp.torch`:

    E_fit = mean_b E_c(C_warp(hand_b, object_b, pose_b), p_b),  E_c(C, T) = mean_o err(C(o) - T(o))

C_warp is `warpgrasp.torch.ContactMap` (Warp FK + contact-map kernels) and E_c the fitter's `contact_error` kernel
(`warpgrasp.torch.contact_map_error_torch`, err = smoothed |x| for fit_loss "l1", x^2 for "l2"), whose Warp tape
gives the gradient w.r.t. p. It trains the decoder on the objective `warpgrasp.gendex.fit` will minimise with the
same kernel. Scope: where the stored maps were computed from these poses (every warpgrasp dataset),
C_warp equals y to float32 rounding, so E_fit is a smooth-L1 reconstruction term and adds no new information;
it matters for data whose maps and poses disagree (maps made on other samples or with other settings).

Split: `test_objects` (or `test_fraction` of the objects, seeded) are held out BY OBJECT before anything else (they
are never trained or validated on, and norm_scale is measured without them); the validation maps are then drawn at
random from the training objects' maps. The split is stored in the checkpoint (info["split"], train_args) for
`warpgrasp.cvae.evaluate` and the data card.

Each epoch: shuffle the training maps (torch.Generator seeded from (seed, epoch)), Adam steps over batches, then the
validation loss (same loss through the posterior, fixed noise) and a checkpoint written atomically to out_path
(model, optimizer, epoch, history, arguments, data fingerprint). Contact maps stay in host memory and go to the
device one batch at a time (30k maps x 2048 points is 0.25 GB of float32; the device holds the objects and one
batch), so the data size does not bound device memory. `resume=True` reads out_path and continues at the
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
from .model import (ContactCVAE, ContactCVAEConfig, CVAEError, read_checkpoint, save_checkpoint, torch_device)

__all__ = ["KLSchedule", "reconstruction_loss", "kl_per_dimension", "kl_term", "cvae_loss", "FitTerm", "train",
           "TrainOptions", "export_weights", "active_units", "DEFAULT_KL", "DEFAULT_FREE_BITS"]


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


# The training default: GenDexGrasp's own schedule with free bits of 1 nat per latent dimension, chosen by
# bench/cvae_remedy.py (bench/results/cvae-remedy-cpu-2026-12-16.json, two seeds, held-out objects): without free
# bits the schedule collapses q(z) (per-point std of samples 0.004, KL 0.00 nats); 1 nat gives std 0.104, the best
# coverage of the real maps (nearest-sample L1 0.124) and recon attn-RMSE 0.114 against 0.154; 2 and 4 nats add
# ~15% std for 2-4x the KL and cover the real maps worse (samples from prior regions no map uses).
DEFAULT_KL = KLSchedule()
DEFAULT_FREE_BITS = 1.0


@dataclass(frozen=True)
class TrainOptions(Options):
    """Loss settings (module docstring). Stored in the checkpoint; resume refuses different ones.

    free_bits: KL floor per latent dimension (nats) on the batch-mean KL; 0 turns it off. fit_weight: weight of
    the Warp fit term E_fit (0: off); fit_loss: its error, "l1" (GenDexGrasp's smoothed |x|) or "l2"."""

    recon: str = "attn_rmse"
    recon_weight: float = 1000.0
    attn_alpha: float = 3.0
    kl: KLSchedule = DEFAULT_KL
    free_bits: float = DEFAULT_FREE_BITS
    fit_weight: float = 0.0
    fit_loss: str = "l1"
    weight_decay: float = 0.0
    grad_clip: float = 10.0  # max global gradient norm (0: off)

    def __post_init__(self):
        if self.recon not in ("attn_rmse", "mse", "bce"):
            raise CVAEError(f"recon must be attn_rmse, mse or bce, got {self.recon!r}")
        if self.fit_loss not in ("l1", "l2"):
            raise CVAEError(f"fit_loss must be l1 or l2, got {self.fit_loss!r}")
        if isinstance(self.kl, dict):
            object.__setattr__(self, "kl", KLSchedule(**self.kl))
        if self.recon_weight <= 0 or self.attn_alpha < 0 or self.grad_clip < 0 or self.weight_decay < 0:
            raise CVAEError(f"recon_weight must be > 0, attn_alpha, grad_clip, weight_decay >= 0; got {self}")
        if not (self.free_bits >= 0 and self.fit_weight >= 0):
            raise CVAEError(f"free_bits and fit_weight must be >= 0, got {self.free_bits}, {self.fit_weight}")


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


def kl_per_dimension(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """Batch-mean KL(q(z_j) || N(0, 1)) of each latent dimension [Z] (nats) from mu, logvar [B, Z]."""
    return torch.mean(-0.5 * (1.0 + logvar - mu.pow(2) - logvar.exp()), dim=0)


def kl_term(mu: torch.Tensor, logvar: torch.Tensor, free_bits: float = 0.0) -> torch.Tensor:
    """KL_fb = sum_j max(free_bits, KL_j) (module docstring); with free_bits = 0 the batch-mean KL."""
    per = kl_per_dimension(mu, logvar)
    if free_bits > 0:
        per = torch.clamp(per, min=float(free_bits))  # below the floor: constant, no gradient toward the prior
    return per.sum()


def cvae_loss(pred, target, mu, logvar, beta: float, opts: TrainOptions, fit=None):
    """(loss, recon, kl, mse, kl_fb) scalars of one batch: kl is the plain batch-mean KL (what the posterior
    carries), kl_fb the free-bits KL that enters the loss. fit: E_fit of the batch (a scalar tensor) or None."""
    recon = reconstruction_loss(pred, target, opts.recon, opts.attn_alpha)
    kl = kl_per_dimension(mu, logvar).sum()
    kl_fb = kl_term(mu, logvar, opts.free_bits) if opts.free_bits > 0 else kl
    mse = torch.mean((pred.detach() - target) ** 2)
    loss = opts.recon_weight * recon + beta * kl_fb
    if fit is not None:
        loss = loss + opts.fit_weight * fit
    return loss, recon, kl, mse, kl_fb


def active_units(mu: torch.Tensor, threshold: float = 0.01) -> int:
    """Latent dimensions in use (Burda et al. 2016): Var over maps of the posterior mean above `threshold`;
    mu [K, Z] of K maps. 0 is a collapsed posterior."""
    if mu.shape[0] < 2:
        return 0
    return int((mu.var(dim=0) > threshold).sum())


class FitTerm:
    """E_fit of a batch (module docstring): the Warp contact maps of the data's grasps, and the fitter's error
    kernel against the network's maps, both through `warpgrasp.torch`.

    data: ContactMapData with hands and poses. device: the torch device of training; hands are loaded on the
    matching Warp device ("cpu" or "cuda:N"), or taken from `hands` ({name: HandModel}, e.g. another FitTerm's).
    Map rows are indices into `data`."""

    def __init__(self, data: ContactMapData, device, loss: str = "l1", hands: dict | None = None):
        import warp as wp

        import warpgrasp as wg
        from warpgrasp.torch import ContactMap

        if data.hands is None or data.poses is None:
            raise CVAEError("the fit term needs the hand and grasp pose of every map (dataset shards with `pose` "
                            "and a hand); this data has " + ("no hands" if data.hands is None else "no poses"))
        wp.init()
        self.device = torch.device(device)
        self.wp_device = str(wp.device_from_torch(self.device))
        self.loss = loss
        hands = dict(hands or {})
        self.hands = {h: hands[h] if h in hands else wg.load_hand(h, device=self.wp_device)
                      for h in sorted(set(data.hands))}
        self.hand_of = np.asarray(data.hands)
        self.object_index = data.object_index
        for h, hand in self.hands.items():
            rows = np.flatnonzero(self.hand_of == h)
            if data.poses.shape[1] < hand.pose_size or not np.isfinite(data.poses[rows, :hand.pose_size]).all():
                raise CVAEError(f"hand {h!r}: some maps have no recorded grasp pose of {hand.pose_size} values; "
                                f"the fit term needs every map's pose")
        self.poses = torch.from_numpy(data.poses)
        pts = [wp.array(p, dtype=wp.vec3, device=self.wp_device) for p in data.points]
        nrm = [wp.array(n, dtype=wp.vec3, device=self.wp_device) for n in data.normals]
        self._module = {}
        self._make = lambda h, j: ContactMap(self.hands[h], None, pts[j], nrm[j])

    def warp_maps(self, rows: np.ndarray) -> torch.Tensor:
        """C_warp [len(rows), N] on the training device: the contact maps of the data's grasps `rows`."""
        out = [None] * len(rows)
        for (h, j), pos in self._groups(rows).items():
            key = (h, j)
            if key not in self._module:
                self._module[key] = self._make(h, j)
            pose = self.poses[rows[pos], :self.hands[h].pose_size].to(self.device)
            for p, m in zip(pos, self._module[key](pose)):
                out[p] = m
        return torch.stack(out)

    def __call__(self, pred: torch.Tensor, rows) -> torch.Tensor:
        """Mean over the batch of E_c(C_warp(rows), pred) (scalar, differentiable w.r.t. pred [B, N])."""
        from warpgrasp.torch import contact_map_error_torch

        rows = np.asarray(rows, dtype=np.int64)
        return contact_map_error_torch(self.warp_maps(rows), pred, self.loss).mean()

    def _groups(self, rows):
        groups = {}
        for p, r in enumerate(rows.tolist()):
            groups.setdefault((str(self.hand_of[r]), int(self.object_index[r])), []).append(p)
        return {k: np.asarray(v) for k, v in groups.items()}


def _epoch_generator(seed: int, epoch: int, salt: int = 0) -> torch.Generator:
    return torch.Generator(device="cpu").manual_seed((int(seed) * 1_000_003 + int(epoch) * 7919 + salt) % (2 ** 63))


def _as_data(data) -> ContactMapData:
    if isinstance(data, ContactMapData):
        return data
    if isinstance(data, (str, os.PathLike)):
        return ContactMapData.from_dataset_dir(data)
    raise CVAEError(f"data must be a ContactMapData or a dataset folder path, got {type(data).__name__}")


class _Tensors:
    """One split on its way to the device: objects (points, normals [M, N, 3]) on the device, maps [K, N] and
    object_index [K] in host memory (pinned for CUDA), copied one batch at a time."""

    def __init__(self, data: ContactMapData, dev: torch.device):
        self.dev = dev
        self.points = torch.from_numpy(data.points).to(dev)
        self.normals = torch.from_numpy(data.normals).to(dev)
        self.maps = torch.from_numpy(data.maps)
        self.object_index = torch.from_numpy(data.object_index)
        if dev.type == "cuda":
            self.maps = self.maps.pin_memory()

    def batch(self, rows: torch.Tensor):
        """(points [M', N, 3], normals, maps [B, N], object_index [B] into the M' objects of the batch)."""
        uniq, inv = torch.unique(self.object_index[rows], return_inverse=True)  # encode each object once
        u = uniq.to(self.dev)
        return (self.points[u], self.normals[u], self.maps[rows].to(self.dev, non_blocking=True),
                inv.to(self.dev))


# history columns of _run_epoch's means, in order
_COLUMNS = ("loss", "recon", "kl", "mse", "kl_fb", "fit")


def _run_epoch(model, tensors, rows, batch_size, beta, opts, gen, optimizer=None, bar=None, fit=None, mus=None):
    """Means of _COLUMNS over the maps `rows` (CPU LongTensor; training when an optimizer is given). fit: a
    FitTerm over the same rows' data (None: off). mus: a list that receives each batch's posterior means."""
    sums = np.zeros(len(_COLUMNS))
    count = 0
    for s in range(0, len(rows), batch_size):
        b = rows[s:s + batch_size]
        pts, nrm, cm, inv = tensors.batch(b)
        with torch.set_grad_enabled(optimizer is not None):
            pred, mu, logvar = model(pts, nrm, cm, generator=gen, object_index=inv)
            e_fit = fit(pred, b.numpy()) if fit is not None else None
            loss, recon, kl, mse, kl_fb = cvae_loss(pred, cm, mu, logvar, beta, opts, e_fit)
        if not torch.isfinite(loss):
            raise CVAEError(f"loss became {loss.item()} (beta {beta}); lower the learning rate")
        if optimizer is not None:
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if opts.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(model.parameters(), opts.grad_clip)
            optimizer.step()
        if mus is not None:
            mus.append(mu.detach().cpu())
        n = len(b)
        sums += n * np.array([loss.item(), recon.item(), kl.item(), mse.item(), kl_fb.item(),
                              0.0 if e_fit is None else e_fit.item()])
        count += n
        if bar is not None:
            bar.update(n)
            bar.set_postfix(loss=f"{sums[0] / count:.4g}", mse=f"{sums[3] / count:.4f}", refresh=False)
    return sums / max(count, 1)


def train(data, out_path, epochs: int = 36, batch_size: int = 32, lr: float = 1e-3, seed: int = 0,
          val_fraction: float = 0.1, device: str = "cpu", progress: bool = True, resume: bool = False,
          config: ContactCVAEConfig | dict | None = None, options: TrainOptions | None = None,
          extra_info: dict | None = None, test_objects=None, test_fraction: float = 0.0) -> list:
    """Train a ContactCVAE on `data` (ContactMapData or a dataset folder) and write its checkpoint to out_path.

    epochs: total epochs (with resume: the run continues until this many are done). batch_size: maps per Adam
    step. lr: Adam learning rate. seed: initial weights, object and map splits, shuffles, noise. test_objects:
    object names held out of training and validation (module docstring: the split is by object); test_fraction:
    instead, hold out this share of the objects, drawn with `seed` (ContactMapData.pick_test_objects).
    val_fraction: share of the training objects' maps held out for the validation loss (0: none). device: torch
    device ("cpu", "cuda", "cuda:N"). progress: tqdm bars and one line per epoch on stderr. config: network sizes
    (`ContactCVAEConfig`; norm_scale is measured on the training objects when left at None). options: loss
    settings (`TrainOptions`). extra_info: stored in the checkpoint's "info".

    Returns the history: one dict per epoch with epoch, beta, train_loss, train_recon, train_kl (plain KL,
    nats), train_kl_fb (the free-bits KL of the loss), train_mse, train_fit, the same val_* (None without
    validation), val_active_units (latent dims in use on the validation maps), seconds, samples_per_second.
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

    if test_objects is None and test_fraction:
        test_objects = data.pick_test_objects(test_fraction, seed)
    test_objects = [str(n) for n in (test_objects or [])]
    train_data, test_data = data.split_by_object(test_objects)
    train_set, val_set = train_data.split(val_fraction, seed)
    fingerprint = data.fingerprint()
    run_args = {"batch_size": batch_size, "lr": float(lr), "seed": int(seed), "val_fraction": float(val_fraction),
                "options": options.to_dict(), "data_fingerprint": fingerprint, "test_objects": test_objects}
    split = {"by": "object", "test_objects": test_objects, "test_fraction": float(test_fraction or 0.0),
             "seed": int(seed), "train_objects": list(train_data.object_names),
             "test_maps": 0 if test_data is None else len(test_data), "train_maps": len(train_set),
             "val_maps": 0 if val_set is None else len(val_set),
             "test_maps_per_object": {} if test_data is None else test_data.summary()["maps_per_object"]}

    torch.manual_seed(int(seed))
    start_epoch, history = 0, []
    ckpt = None
    if resume and os.path.isfile(out_path):
        ckpt = read_checkpoint(out_path)
        old = ckpt.get("train_args", {})
        diff = sorted(k for k in run_args if old.get(k, [] if k == "test_objects" else None) != run_args[k])
        if diff:
            raise CVAEError(f"{out_path}: cannot resume, the run differs in {', '.join(diff)} (the data or the "
                            f"settings changed); train to another --out or drop --resume")
        config = ContactCVAEConfig.from_dict(ckpt["config"])
        start_epoch = int(ckpt.get("epoch", 0))
        history = list(ckpt.get("history", []))
    if config is None:
        config = ContactCVAEConfig(norm_scale=train_data.norm_scale(), num_points=data.num_points)
    elif isinstance(config, dict):
        config = ContactCVAEConfig.from_dict(config)
    model = ContactCVAE(config).to(dev)
    optimizer = torch.optim.Adam(model.parameters(), lr=float(lr), weight_decay=options.weight_decay)
    if ckpt is not None:
        model.load_state_dict(ckpt["state_dict"])
        if "optimizer" in ckpt:
            optimizer.load_state_dict(ckpt["optimizer"])

    tensors_train = _Tensors(train_set, dev)
    tensors_val = None if val_set is None else _Tensors(val_set, dev)
    fit_train = fit_val = None
    if options.fit_weight > 0:
        fit_train = FitTerm(train_set, dev, options.fit_loss)
        fit_val = None if val_set is None else FitTerm(val_set, dev, options.fit_loss, hands=fit_train.hands)
    info = {"data": data.summary(), "train_maps": len(train_set), "val_maps": 0 if val_set is None else len(val_set),
            "split": split, "torch": str(torch.__version__), "device": str(dev)}
    info.update(extra_info or {})

    tqdm = None
    if progress:
        from tqdm import tqdm
    for epoch in range(start_epoch, epochs):
        t0 = time.perf_counter()
        beta = options.kl.beta(epoch)
        gen = _epoch_generator(seed, epoch)
        rows = torch.randperm(len(train_set), generator=gen)
        model.train()
        bar = tqdm(total=len(train_set), desc=f"epoch {epoch + 1}/{epochs}", unit="map", leave=False,
                   dynamic_ncols=True) if tqdm else None
        tr = _run_epoch(model, tensors_train, rows, batch_size, beta, options, gen, optimizer, bar, fit_train)
        if bar is not None:
            bar.close()
        seconds = time.perf_counter() - t0
        va, mus = None, []
        if tensors_val is not None:
            model.eval()
            va = _run_epoch(model, tensors_val, torch.arange(len(val_set)), batch_size, beta, options,
                            _epoch_generator(seed, 0, salt=1), fit=fit_val, mus=mus)
        row = {"epoch": epoch + 1, "beta": beta}
        for split_name, vals in (("train", tr), ("val", va)):
            for c, name in enumerate(_COLUMNS):
                off = name == "fit" and options.fit_weight == 0
                row[f"{split_name}_{name}"] = None if (vals is None or off) else float(vals[c])
        row["val_active_units"] = active_units(torch.cat(mus)) if mus else None
        row.update(seconds=round(seconds, 3), samples_per_second=round(len(train_set) / max(seconds, 1e-9), 2))
        history.append(row)
        save_checkpoint(out_path, model, epoch=epoch + 1, epochs=epochs, history=history, train_args=run_args,
                        optimizer=optimizer.state_dict(), info=info)
        if tqdm:
            val = "" if va is None else (f"  val loss {va[0]:.4g} (mse {va[3]:.4f}, active units "
                                         f"{row['val_active_units']}/{config.latent_dim})")
            fit = "" if fit_train is None else f", fit {tr[5]:.4g}"
            tqdm.write(f"epoch {epoch + 1}/{epochs}  beta {beta:.3g}  train loss {tr[0]:.4g} (recon {tr[1]:.4g}, "
                       f"kl {tr[2]:.3g}, mse {tr[3]:.4f}{fit}){val}  {row['samples_per_second']:.1f} maps/s")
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

