"""GenDexGrasp for warpgrasp: fit any hand to target contact maps (hand-agnostic grasp transfer).

    from warpgrasp.gendex import fit_contact_map, FitOptions
    grasps = fit_contact_map(hand, obj, target_map, num_starts=32, steps=300)

Contact maps themselves: warpgrasp.contact_maps; torch wrappers: warpgrasp.torch; CLI: `warpgrasp generate`.
"""

from .fit import FIT_TERMS, fit_check_options, fit_contact_map, fit_field, random_starts
from .options import FitOptions

__all__ = ["fit_contact_map", "random_starts", "fit_check_options", "fit_field", "FitOptions", "FIT_TERMS"]
