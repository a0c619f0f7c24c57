"""ContactCVAE: a conditional VAE over object contact maps (GenDexGrasp, Li et al. ICRA 2023), in PyTorch.

Shapes (B maps, N points per object, C channels; all float32):

    points  [B, N, 3]  object surface samples (object frame, m): the 2048 FPS samples of `ObjectModel`
    normals [B, N, 3]  unit outward normals at those samples
    cmap    [B, N]     contact value in [0, 1] at each sample (1 = touched)

Architecture (sizes are the defaults; every size is a `ContactCVAEConfig` field and goes into checkpoints):

* preprocessing: each cloud is centred on its own centroid and divided by one fixed length `norm_scale` (m) that
  is measured on the training set (mean distance of the farthest sample from the centroid) and stored in the
  config. One scale for every object keeps absolute size (a hand is the same size for a mug and a box).
* object encoder (PointNet): per-point MLP over [xyz, normal] 6 -> 64 -> 64 gives the per-point feature f_i; a
  second per-point MLP 64 -> 128 -> 256 and a max-pool over points gives the global object feature g.
* posterior encoder q(z | object, cmap) (PointNet, training only): per-point MLP over [xyz, normal, c] 7 -> 64 ->
  128 -> 256, max-pool, two linear heads 256 -> latent (mu, logvar). latent = 64.
* decoder p(cmap | object, z): per-point MLP over [f_i, g, z] (64 + 256 + 64 = 384) -> 256 -> 64 -> 64 -> 1,
  sigmoid: the contact probability of every sample. Its first layer is split as W_f f_i + W_gz [g; z] (the same
  function), so the [g; z] part is computed once per map and the f_i part once per object, not per (map, point).

Every hidden layer is Linear -> LayerNorm -> ReLU over the channels of one point. GenDexGrasp's PointNets use
BatchNorm; LayerNorm is used here so that a sample's output does not depend on the rest of its batch and train
and eval modes compute the same function (exact checkpoint round trips, k samples decoded together or apart).
Default sizes: 242,625 parameters (object encoder 47k, posterior 76k with its heads, decoder 120k), a
0.99 MB checkpoint without optimizer state.

Sampling: z ~ N(0, I) (seeded), decode, then GenDexGrasp's sharpening: values >= 0.5 become 1.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

import numpy as np
import torch
import torch.nn as nn

from warpgrasp.errors import WarpGraspError
from warpgrasp.option_base import whole_number

__all__ = ["ContactCVAEConfig", "ContactCVAE", "PointMLP", "kl_divergence", "normalise_points",
           "sharpen_maps", "CVAEError", "save_checkpoint", "read_checkpoint", "load_model",
           "sample_contact_maps", "torch_device"]


@dataclass
class ContactCVAEConfig:
    """Every size of the network plus the input normalisation. Stored in checkpoints as a plain dict."""

    latent_dim: int = 64
    point_layers: list = field(default_factory=lambda: [64, 64])  # object encoder, per point (f_i)
    global_layers: list = field(default_factory=lambda: [128, 256])  # object encoder, before the max-pool (g)
    posterior_layers: list = field(default_factory=lambda: [64, 128, 256])  # q(z | object, cmap), before max
    decoder_layers: list = field(default_factory=lambda: [256, 64, 64])  # hidden sizes; a final -> 1 is added
    norm_scale: float = 0.1  # m: clouds are (p - centroid) / norm_scale; set from the training data
    num_points: int = 2048  # N the model was trained on (any N works at inference; recorded for reference)

    def __post_init__(self):
        if not (1 <= int(self.latent_dim) <= 4096):
            raise ValueError(f"latent_dim must be in 1..4096, got {self.latent_dim}")
        for name in ("point_layers", "global_layers", "posterior_layers", "decoder_layers"):
            sizes = [int(s) for s in getattr(self, name)]
            if not sizes or min(sizes) < 1:
                raise ValueError(f"{name} must be a non-empty list of positive sizes, got {getattr(self, name)}")
            setattr(self, name, sizes)
        if not (math.isfinite(float(self.norm_scale)) and float(self.norm_scale) > 0):
            raise ValueError(f"norm_scale must be a positive length in metres, got {self.norm_scale}")
        self.norm_scale = float(self.norm_scale)
        self.latent_dim = int(self.latent_dim)
        self.num_points = int(self.num_points)

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict) -> "ContactCVAEConfig":
        known = {f.name for f in fields(ContactCVAEConfig)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown ContactCVAE config keys {sorted(unknown)}; known: {sorted(known)}")
        return ContactCVAEConfig(**d)


class PointMLP(nn.Module):
    """Shared per-point MLP on [..., C_in]: (Linear -> LayerNorm -> ReLU) per hidden size; the last layer is plain
    Linear when `last_plain` (logits), else it has the norm and ReLU too."""

    def __init__(self, in_dim: int, sizes: list, last_plain: bool = False):
        super().__init__()
        layers = []
        d = in_dim
        for i, s in enumerate(sizes):
            lin = nn.Linear(d, s)
            nn.init.kaiming_normal_(lin.weight, nonlinearity="relu")
            nn.init.zeros_(lin.bias)
            layers.append(lin)
            if not (last_plain and i == len(sizes) - 1):
                layers += [nn.LayerNorm(s), nn.ReLU()]
            d = s
        self.net = nn.Sequential(*layers)
        self.out_dim = d

    def forward(self, x):
        return self.net(x)


def normalise_points(points: torch.Tensor, scale: float) -> torch.Tensor:
    """[B, N, 3] -> each cloud centred on its centroid, divided by `scale` (m)."""
    return (points - points.mean(dim=1, keepdim=True)) / scale


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, exp(logvar)) || N(0, I)) per map [B]: -0.5 * sum(1 + logvar - mu^2 - exp(logvar))."""
    return -0.5 * torch.sum(1.0 + logvar - mu.pow(2) - logvar.exp(), dim=-1)


def sharpen_maps(maps, threshold: float = 0.5):
    """GenDexGrasp's sharpening: values >= threshold become 1, the rest are kept (numpy or torch)."""
    if isinstance(maps, torch.Tensor):
        return torch.where(maps >= threshold, torch.ones_like(maps), maps)
    maps = np.asarray(maps)
    return np.where(maps >= threshold, np.ones_like(maps), maps)


class ContactCVAE(nn.Module):
    """Conditional VAE p(cmap | object). See the module docstring for the architecture."""

    def __init__(self, config: ContactCVAEConfig | dict | None = None):
        super().__init__()
        if config is None:
            config = ContactCVAEConfig()
        elif isinstance(config, dict):
            config = ContactCVAEConfig.from_dict(config)
        self.config = config
        c = config
        self.point_mlp = PointMLP(6, c.point_layers)
        self.global_mlp = PointMLP(self.point_mlp.out_dim, c.global_layers)
        self.posterior_mlp = PointMLP(7, c.posterior_layers)
        self.mu_head = nn.Linear(self.posterior_mlp.out_dim, c.latent_dim)
        self.logvar_head = nn.Linear(self.posterior_mlp.out_dim, c.latent_dim)
        nn.init.zeros_(self.logvar_head.weight)  # start at unit variance: stable first steps
        nn.init.zeros_(self.logvar_head.bias)
        # Decoder layer 1 on [f_i, g, z] is W [f_i; g; z] = W_f f_i + W_gz [g; z]: the second part once per map
        # (not per point) and the first once per object, the same function as the concatenated MLP.
        h0 = c.decoder_layers[0]
        self.decoder_in_point = nn.Linear(self.point_mlp.out_dim, h0)
        self.decoder_in_global = nn.Linear(self.global_mlp.out_dim + c.latent_dim, h0, bias=False)
        for lin in (self.decoder_in_point, self.decoder_in_global):
            nn.init.kaiming_normal_(lin.weight, nonlinearity="relu")
            lin.weight.data *= math.sqrt(lin.in_features / (self.point_mlp.out_dim + self.global_mlp.out_dim
                                                            + c.latent_dim))
        nn.init.zeros_(self.decoder_in_point.bias)
        self.decoder_in_norm = nn.LayerNorm(h0)
        self.decoder = PointMLP(h0, list(c.decoder_layers[1:]) + [1], last_plain=True)

    @property
    def latent_dim(self) -> int:
        return self.config.latent_dim

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    # -- pieces -------------------------------------------------------------------------------------------------
    def preprocess(self, points: torch.Tensor, normals: torch.Tensor) -> torch.Tensor:
        """[B, N, 3] x 2 -> [B, N, 6]: normalised xyz (see `normalise_points`) and normals."""
        if points.ndim != 3 or points.shape[-1] != 3 or normals.shape != points.shape:
            raise ValueError(f"points and normals must both be [B, N, 3], got {tuple(points.shape)} and "
                             f"{tuple(normals.shape)}")
        return torch.cat([normalise_points(points, self.config.norm_scale), normals], dim=-1)

    def encode_object(self, x: torch.Tensor):
        """[B, N, 6] preprocessed object -> (per-point feature [B, N, Fp], global feature [B, Fg])."""
        f = self.point_mlp(x)
        g = self.global_mlp(f).max(dim=1).values
        return f, g

    def encode_posterior(self, x: torch.Tensor, cmap: torch.Tensor):
        """[B, N, 6] preprocessed object, [B, N] contact map -> (mu [B, Z], logvar [B, Z])."""
        h = self.posterior_mlp(torch.cat([x, cmap.unsqueeze(-1)], dim=-1)).max(dim=1).values
        return self.mu_head(h), self.logvar_head(h).clamp(-20.0, 10.0)

    def decode(self, f: torch.Tensor, g: torch.Tensor, z: torch.Tensor, object_index=None) -> torch.Tensor:
        """Contact probability [B, N] from per-point object features f [M, N, Fp], global features g [M, Fg] and
        latents z [B, Z]; map b is on object object_index[b] (None: object b, or object 0 when M == 1)."""
        B = z.shape[0]
        if object_index is None:
            object_index = torch.zeros(B, dtype=torch.long, device=z.device) if f.shape[0] == 1 else \
                torch.arange(B, device=z.device)
        u = self.decoder_in_point(f)  # [M, N, H0], once per object
        v = self.decoder_in_global(torch.cat([g[object_index], z], dim=-1))  # [B, H0], once per map
        h = torch.relu(self.decoder_in_norm(u[object_index] + v.unsqueeze(1)))
        return torch.sigmoid(self.decoder(h).squeeze(-1))

    # -- whole model --------------------------------------------------------------------------------------------
    def forward(self, points, normals, cmap, generator: torch.Generator | None = None, object_index=None):
        """Training pass: (reconstruction [B, N], mu [B, Z], logvar [B, Z]).

        points / normals [B, N, 3] (one object per map), or [M, N, 3] with object_index [B] naming each map's
        object (objects shared by several maps of a batch are encoded once). cmap [B, N]. z = mu + eps * std with
        eps drawn from `generator` (None: torch's global generator)."""
        x = self.preprocess(points, normals)
        f, g = self.encode_object(x)
        if object_index is None:
            if x.shape[0] != cmap.shape[0]:
                raise ValueError(f"{x.shape[0]} objects for {cmap.shape[0]} maps: pass object_index")
            object_index = torch.arange(cmap.shape[0], device=cmap.device)
        mu, logvar = self.encode_posterior(x[object_index], cmap)
        if generator is None:
            eps = torch.randn_like(mu)
        else:
            eps = torch.randn(mu.shape, generator=generator, device=generator.device, dtype=mu.dtype).to(mu.device)
        z = mu + eps * torch.exp(0.5 * logvar)
        return self.decode(f, g, z, object_index), mu, logvar

    @torch.no_grad()
    def sample(self, points, normals, k: int, generator: torch.Generator | None = None, z=None):
        """k maps of one object ([N, 3] points and normals) from the prior: [k, N] in [0, 1] (not sharpened)."""
        if points.ndim == 2:
            points, normals = points.unsqueeze(0), normals.unsqueeze(0)
        x = self.preprocess(points, normals)
        f, g = self.encode_object(x)
        if z is None:
            dev = generator.device if generator is not None else f.device
            z = torch.randn((k, self.latent_dim), generator=generator, device=dev, dtype=f.dtype).to(f.device)
        return self.decode(f, g, z, torch.zeros(z.shape[0], dtype=torch.long, device=f.device))


# -- checkpoints and inference ----------------------------------------------------------------------------------

CHECKPOINT_FORMAT = "warpgrasp.contact_cvae"
CHECKPOINT_VERSION = 1


class CVAEError(WarpGraspError):
    """Bad checkpoint, data or argument for the contact-map CVAE (the CLI prints it on one line, exit 2)."""


def save_checkpoint(path, model: ContactCVAE, **extra) -> None:
    """Write {format, config, state_dict, **extra} to `path` atomically (temp file, then os.replace).

    `extra` holds plain values (ints, floats, strings, lists, dicts, tensors) so that `torch.load(...,
    weights_only=True)` reads it: epoch, history, optimizer state, training arguments, data summary."""
    from warpgrasp.io import atomic_write

    ckpt = {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, "config": model.config.to_dict(),
            "num_parameters": model.num_parameters(),
            "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}}
    ckpt.update(extra)
    atomic_write(path, lambda tmp: torch.save(ckpt, tmp))


def read_checkpoint(path) -> dict:
    """The checkpoint dict written by `save_checkpoint` (checked), on the CPU."""
    import os

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise CVAEError(f"contact CVAE checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise CVAEError(f"{path}: not a readable torch checkpoint ({type(e).__name__}: {e})") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CVAEError(f"{path}: not a warpgrasp contact CVAE checkpoint (format "
                        f"{ckpt.get('format') if isinstance(ckpt, dict) else type(ckpt).__name__!r}, "
                        f"expected {CHECKPOINT_FORMAT!r}); write one with `warpgrasp train-cvae`")
    if int(ckpt.get("format_version", 0)) > CHECKPOINT_VERSION:
        raise CVAEError(f"{path}: checkpoint format version {ckpt['format_version']} is newer than this "
                        f"warpgrasp reads ({CHECKPOINT_VERSION}); upgrade warpgrasp")
    return ckpt


def load_model(path, device: str = "cpu") -> ContactCVAE:
    """A trained ContactCVAE from a checkpoint, in eval mode on `device` ("cpu", "cuda", "cuda:0").

    `model.checkpoint_info` keeps the checkpoint's metadata (epoch, history, training arguments, data summary)."""
    ckpt = read_checkpoint(path)
    try:
        model = ContactCVAE(ckpt["config"])
        model.load_state_dict(ckpt["state_dict"])
    except (KeyError, RuntimeError, ValueError, TypeError) as e:
        raise CVAEError(f"{path}: checkpoint does not match the ContactCVAE network ({e})") from e
    model.checkpoint_info = {k: v for k, v in ckpt.items() if k not in ("state_dict", "optimizer")}
    return model.to(torch_device(device)).eval()


def torch_device(device) -> torch.device:
    """The torch.device for a device name ("cpu", "cuda", "cuda:N"; None: CPU); CVAEError when unusable."""
    if device is None:
        return torch.device("cpu")
    try:
        dev = torch.device(str(device))
    except RuntimeError as e:
        raise CVAEError(f"unknown torch device {device!r}: use 'cpu' or 'cuda[:N]'") from e
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise CVAEError(f"device {device!r} asked for but torch sees no CUDA GPU (torch {torch.__version__}); "
                        f"use --device cpu")
    return dev


def _object_arrays(obj):
    """(points [N, 3], normals [N, 3]) float32 from an ObjectModel or a (points, normals) pair."""
    if hasattr(obj, "numpy_surface"):
        pts, nrm = obj.numpy_surface()
    elif isinstance(obj, (tuple, list)) and len(obj) == 2:
        pts, nrm = obj
    else:
        raise CVAEError(f"object must be a warpgrasp ObjectModel or a (points [N, 3], normals [N, 3]) pair, got "
                        f"{type(obj).__name__}")
    pts = np.asarray(pts, dtype=np.float32)
    nrm = np.asarray(nrm, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3 or nrm.shape != pts.shape or len(pts) == 0:
        raise CVAEError(f"object points and normals must both be [N, 3] with N > 0, got {pts.shape} and "
                        f"{nrm.shape}")
    if not (np.isfinite(pts).all() and np.isfinite(nrm).all()):
        raise CVAEError("object points or normals contain NaN / infinite values")
    return pts, nrm


def sample_contact_maps(model, obj, k: int, seed: int = 0, sharpen: bool = True, threshold: float = 0.5,
                        chunk: int = 16) -> np.ndarray:
    """k contact maps of `obj` drawn from the CVAE prior: float32 [k, N] in [0, 1].

    model: a ContactCVAE (or a checkpoint path). obj: an ObjectModel (its N = 2048 FPS surface samples; row i of
    the result belongs to `obj.surface_points[i]`) or a (points [N, 3], normals [N, 3]) pair in metres. seed: the
    latents z ~ N(0, I) come from torch.Generator().manual_seed(seed) (same seed, same maps). sharpen: apply
    GenDexGrasp's sharpening (values >= threshold set to 1); False returns the raw probabilities."""
    if isinstance(model, (str, bytes)) or hasattr(model, "__fspath__"):
        model = load_model(model)
    if not isinstance(model, ContactCVAE):
        raise CVAEError(f"model must be a ContactCVAE or a checkpoint path, got {type(model).__name__}")
    k = whole_number(k, "k (number of maps)", minimum=1, error=CVAEError)
    seed = whole_number(seed, "seed", error=CVAEError)
    chunk = whole_number(chunk, "chunk (maps per batch)", minimum=1, error=CVAEError)
    pts, nrm = _object_arrays(obj)
    dev = next(model.parameters()).device
    was_training = model.training
    model.eval()
    gen = torch.Generator(device="cpu").manual_seed(int(seed))
    z = torch.randn((k, model.latent_dim), generator=gen, dtype=torch.float32)
    p = torch.from_numpy(pts).to(dev)
    n = torch.from_numpy(nrm).to(dev)
    out = []
    with torch.no_grad():
        for s in range(0, k, max(1, int(chunk))):
            zs = z[s:s + chunk].to(dev)
            out.append(model.sample(p, n, len(zs), z=zs).cpu())
    model.train(was_training)
    maps = torch.cat(out, dim=0).numpy().astype(np.float32)
    return sharpen_maps(maps, threshold) if sharpen else maps
