"""GenDexGrasp's contact-map CVAE in PyTorch: train it on warpgrasp datasets, sample contact maps of new objects.

    from warpgrasp.cvae import ContactMapData, train, load_model, sample_contact_maps

    data = ContactMapData.from_dataset_dir("data/")          # or ContactMapData.from_arrays(points, normals, maps, idx)
    history = train(data, "model.pt", epochs=36)             # resumable: train(..., resume=True)
    model = load_model("model.pt")
    maps = sample_contact_maps(model, wg.load_object("can"), k=16, seed=0)   # [16, 2048] in [0, 1], sharpened
    report = evaluate_model("model.pt", data)                # held-out diversity, reconstruction, realism (JSON)

This subpackage is the only part of warpgrasp that needs torch (`pip install torch`; on CPU-only machines
`pip install torch --index-url https://download.pytorch.org/whl/cpu`). model.py: network, checkpoints, sampling;
train.py: loss, KL schedule and free bits, the optional Warp fit term, training loop; data.py: data loading and
splits by object; evaluate.py: held-out metrics; card.py: data cards; cli.py: `warpgrasp train-cvae`, `eval-cvae`,
`cvae-card`.
"""

import os as _os

__all__ = ["ContactMapData", "ContactCVAE", "ContactCVAEConfig", "CVAEError", "KLSchedule", "TrainOptions",
           "train", "load_model", "sample_contact_maps", "sharpen_maps", "save_checkpoint", "read_checkpoint",
           "export_weights", "cvae_loss", "reconstruction_loss", "kl_term", "FitTerm", "evaluate_model",
           "store_evaluation", "write_card", "SHIPPED_WEIGHTS", "TORCH_MISSING_MESSAGE"]

SHIPPED_WEIGHTS = _os.path.join(_os.path.dirname(__file__), "weights", "contact_cvae.pt")
TORCH_MISSING_MESSAGE = (
    "warpgrasp.cvae needs PyTorch, which is not installed: pip install torch (CPU: pip install torch "
    "--index-url https://download.pytorch.org/whl/cpu), or pip install \"warpgrasp[torch]\"")

try:
    import torch as _torch  # noqa: F401
except ImportError:  # pragma: no cover - only without torch
    from warpgrasp.errors import WarpGraspError as _WarpGraspError

    class TorchMissingError(ModuleNotFoundError, _WarpGraspError):
        """torch is not installed: an ImportError (name 'torch') and a WarpGraspError (the CLI prints one line)."""

    # Keep `import warpgrasp.cvae.cli` working (so `warpgrasp --help` lists train-cvae); every other name says
    # what to install.
    def __getattr__(name):
        if name in __all__:
            raise TorchMissingError(TORCH_MISSING_MESSAGE, name="torch")
        raise AttributeError(f"module 'warpgrasp.cvae' has no attribute {name!r}")
else:
    from .data import ContactMapData  # noqa: F401
    from .model import (ContactCVAE, ContactCVAEConfig, CVAEError, load_model, read_checkpoint,  # noqa: F401
                        sample_contact_maps, save_checkpoint, sharpen_maps)
    from .card import write_card  # noqa: F401
    from .evaluate import evaluate_model, store_evaluation  # noqa: F401
    from .train import (FitTerm, KLSchedule, TrainOptions, cvae_loss, export_weights, kl_term,  # noqa: F401
                        reconstruction_loss, train)
