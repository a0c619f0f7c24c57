"""A dfc-style grasp sampler: Metropolis-adjusted Langevin (MALA) over the DiPGrasp energies, in Warp.

    g = mala_sample(hand, obj, num_grasps=64, seed=0)          # Grasps, valid first by energy (as plan())

Differentiable Force Closure (dfc, Liu et al. RA-L 2021) and DexGraspNet (Wang et al. ICRA 2023) draw grasps from
p(x) ~ exp(-E(x) / T) with Langevin proposals and a Metropolis-Hastings test, T annealed toward 0, instead of
descending E. Here E is the planner's energy (warpgrasp.planner: point-to-plane distance, normal alignment,
force closure, hand <-> object collision barriers, joint-limit barrier, finger self-collision barrier) with the
same weights (PlanOptions), evaluated and differentiated by the planner's Warp kernels; the nearest object points
and force-closure contacts are re-matched at every evaluation so that E is a function of the pose alone.

One step, for all B chains at once (U = E / T_k, a diagonal preconditioner P frozen within the step):

    v  <- rho v + (1 - rho) grad E(x)^2                      (RMSProp statistics, as DexGraspNet's annealer)
    P   = 2 eta T_k / (sqrt(v) + eps)                         (eta per column group: translation m, r6, joint rad)
    x'  = x - 1/2 P grad U(x) + P^(1/2) xi,   xi ~ N(0, I)   (= x - eta grad E / (sqrt(v) + eps) + noise)
    accept with probability min(1, exp(U(x) - U(x') + log q(x | x') - log q(x' | x))),
    log q(b | a) = -1/2 |P^(-1/2) (b - a + 1/2 P grad U(a))|^2

i.e. preconditioned MALA (pSGLD's preconditioner, Li et al. AAAI 2016) with an exact Metropolis test for the frozen
P: plain MALA (P = sigma^2 I) on these energies needs steps below T / |grad E| (the barriers' gradients reach
1e3-1e4) and rejects everything else, which is why dfc ran tens of thousands of steps. After a step the r6
columns are re-orthonormalised and the joints clipped to their limits (projections: the chain is MALA on the
constrained set only approximately, as in dfc / DexGraspNet). T_k = temperature * temperature_decay **
(k // annealing_period) and eta_k = eta * step_decay ** (k // annealing_period) (DexGraspNet's schedules). Seeds
are the planner's collision-free seeds, so the two samplers differ only in how they move.

Compared with `warpgrasp.plan` (Adam descent, 200 steps, re-matching every 10): one energy + gradient per step
(the proposal's, reused when accepted), host round trips per step for the acceptance test; at a low final
temperature the accepted moves end as a noisy descent, which is how dfc samples diverse grasps.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, fields

import numpy as np

from ..checks import assemble_grasps
from ..devices import check_same_device
from ..errors import OptionsError
from ..object_model import search_object
from ..option_base import Options
from ..options import PlanOptions
from ..planner import collision_free_seeds, plan_metadata
from ..search import PLAN_TERMS, Search

__all__ = ["MalaOptions", "mala_sample"]


@dataclass(frozen=True)
class MalaOptions(Options):
    steps: int = 200  # MALA steps per chain
    temperature: float = 0.05  # T_0, in units of the planner's energy
    temperature_decay: float = 0.8  # T_k = T_0 * decay ** (k // annealing_period)
    annealing_period: int = 20
    eta_translation: float = 0.002  # m: drift step of the wrist translation (RMS-normalised gradient)
    eta_rotation: float = 0.01  # r6 units
    eta_joint: float = 0.03  # rad (prismatic joints: scaled by their range / 1.5, as in the planner)
    step_decay: float = 0.95  # eta_k = eta * step_decay ** (k // annealing_period)
    rms_decay: float = 0.9  # rho of the RMSProp statistics
    rms_eps: float = 1e-6

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise OptionsError(f"MalaOptions.{f.name} must be a positive number, got {v!r}")
        for name in ("temperature_decay", "step_decay"):
            if getattr(self, name) > 1:
                raise OptionsError(f"MalaOptions.{name} must be in (0, 1], got {getattr(self, name)}")
        if self.rms_decay >= 1:
            raise OptionsError(f"MalaOptions.rms_decay must be in (0, 1), got {self.rms_decay}")



def _orthonormalise(pose: np.ndarray) -> np.ndarray:
    from ..rotations import matrix_to_r6, r6_to_matrix

    out = pose.copy()
    out[:, 3:9] = matrix_to_r6(r6_to_matrix(pose[:, 3:9]))
    return out


def mala_sample(hand, obj, num_grasps: int, seed: int = 0, options: MalaOptions | None = None,
                plan_options=None, return_stats: bool = False):
    """Sample `num_grasps` grasps by annealed MALA (module docstring). Returns Grasps (valid first, by energy, the
    planner's final check and metadata) or (Grasps, stats) with per-step acceptance rates and temperatures."""
    mopt = options or MalaOptions()
    popt = plan_options or PlanOptions()
    if not isinstance(mopt, MalaOptions):
        raise OptionsError(f"options must be a MalaOptions, got {type(mopt).__name__}")
    num_grasps = int(num_grasps)
    if num_grasps < 0:
        raise OptionsError(f"num_grasps must be >= 0, got {num_grasps}")
    check_same_device(hand, obj)
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    x = collision_free_seeds(hand, obj, num_grasps, rng, popt) if num_grasps else \
        np.zeros((0, hand.pose_size))
    B, D = x.shape
    stats = {"acceptance": [], "temperature": []}
    if B:
        energy = Search(hand, search_object(obj), x, popt, PLAN_TERMS).energy_and_gradient
        rng_j = np.where(np.isfinite(hand.dof_upper - hand.dof_lower), hand.dof_upper - hand.dof_lower, 2 * np.pi)
        eta0 = np.concatenate([np.full(3, mopt.eta_translation), np.full(6, mopt.eta_rotation),
                               np.minimum(mopt.eta_joint, mopt.eta_joint * rng_j / 1.5)])
        lo = np.where(np.isfinite(hand.dof_lower), hand.dof_lower, -np.inf)
        hi = np.where(np.isfinite(hand.dof_upper), hand.dof_upper, np.inf)
        e, g = energy(x)
        g = np.nan_to_num(g, nan=0.0, posinf=0.0, neginf=0.0)
        v = g ** 2
        for k in range(int(mopt.steps)):
            T = mopt.temperature * mopt.temperature_decay ** (k // mopt.annealing_period)
            eta = eta0 * mopt.step_decay ** (k // mopt.annealing_period)
            v = mopt.rms_decay * v + (1.0 - mopt.rms_decay) * g ** 2
            P = 2.0 * eta * T / (np.sqrt(v) + mopt.rms_eps)  # [B, D]
            sq = np.sqrt(P)
            y = x - 0.5 * P * g / T + sq * rng.standard_normal((B, D))
            y = _orthonormalise(y)
            y[:, 9:] = np.clip(y[:, 9:], lo, hi)
            ey, gy = energy(y)
            gy = np.nan_to_num(gy, nan=0.0, posinf=0.0, neginf=0.0)
            log_q_fwd = -0.5 * np.sum(((y - x + 0.5 * P * g / T) / sq) ** 2, axis=1)
            log_q_bwd = -0.5 * np.sum(((x - y + 0.5 * P * gy / T) / sq) ** 2, axis=1)
            with np.errstate(over="ignore", invalid="ignore"):
                log_a = (e - ey) / T + log_q_bwd - log_q_fwd
            accept = np.isfinite(ey) & (np.log(rng.uniform(size=B) + 1e-300) < np.nan_to_num(log_a, nan=-np.inf))
            x = np.where(accept[:, None], y, x)
            e = np.where(accept, ey, e)
            g = np.where(accept[:, None], gy, g)
            stats["acceptance"].append(float(accept.mean()))
            stats["temperature"].append(float(T))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        grasps = assemble_grasps(hand, obj, x, popt)
    grasps.metadata.update(plan_metadata(hand, obj, popt, seed, num_grasps, B, time.perf_counter() - t0))
    grasps.metadata.update({"method": "mala", "mala_options": mopt.to_dict(),
                            "mean_acceptance": float(np.mean(stats["acceptance"])) if stats["acceptance"] else None})
    grasps = grasps.sorted()
    return (grasps, stats) if return_stats else grasps
