"""PyTorch interop: Warp contact maps and DiPGrasp energies as differentiable torch ops (torch imported lazily).

    from warpgrasp.torch import ContactMap, HandEnergy
    cmap = ContactMap(hand, obj)(pose)          # [B, N], differentiable w.r.t. pose [B, 9 + dof]
    energy = HandEnergy(hand, obj)(pose)        # [B] DiPGrasp total energy (planner weights, PlanOptions)
    e_c = contact_map_error_torch(cmap, target) # [B] GenDexGrasp's fitting term E_c, differentiable w.r.t. both maps

Tensors are wrapped zero-copy (wp.from_torch / wp.to_torch); the Warp kernels run in float32 on the hand's
device (a CPU tensor needs a CPU hand, a CUDA tensor a hand on that CUDA device), inputs of another dtype are
cast to float32 and gradients cast back. Backward replays the Warp tape recorded in forward. `import warpgrasp`
never imports torch; this module imports it when one of its functions or classes is first used.
"""

from __future__ import annotations

import warp as wp

from .contact_maps import GAMMA, SHARPNESS, contact_map_from_points, object_points
from .errors import OptionsError

__all__ = ["contact_map_torch", "hand_energy_torch", "contact_map_error_torch", "ContactMap", "HandEnergy",
           "ContactMapFunction", "HandEnergyFunction", "ContactMapErrorFunction"]

_LAZY = ("ContactMap", "HandEnergy", "ContactMapFunction", "HandEnergyFunction", "ContactMapErrorFunction")


def _wp_device(hand, t):
    dev = str(wp.device_from_torch(t.device))
    if dev != hand.device:
        raise OptionsError(f"tensor is on torch device '{t.device}' (Warp '{dev}') but hand '{hand.name}' is on "
                           f"'{hand.device}'; load the hand and object with device='{dev}'")
    return dev


def _stream(dev):
    """Run Warp work on torch's current stream for CUDA tensors (ordering with torch ops), nothing on CPU."""
    if wp.get_device(dev).is_cuda:
        return wp.ScopedStream(wp.stream_from_torch(dev))
    import contextlib

    return contextlib.nullcontext()


def _float_tensor(name: str, t):
    """t must be a floating-point torch tensor (an integer map or pose would come back truncated)."""
    import torch

    if not isinstance(t, torch.Tensor):
        raise OptionsError(f"{name} must be a torch tensor, got {type(t).__name__} (the numpy API: warpgrasp."
                           "contact_maps / warpgrasp.plan)")
    if not t.dtype.is_floating_point:
        raise OptionsError(f"{name} has dtype {t.dtype}; it must be a floating-point tensor (e.g. pose.float())")


def _pose_in(hand, pose):
    import torch

    _float_tensor("pose", pose)
    if pose.ndim != 2 or pose.shape[1] != hand.pose_size:
        raise OptionsError(f"pose has shape {tuple(pose.shape)}; hand '{hand.name}' needs [B, {hand.pose_size}]")
    dev = _wp_device(hand, pose)
    p32 = pose.detach().to(torch.float32).contiguous()
    a1, a2 = p32[:, 3:6], p32[:, 6:9]
    n1, cross = torch.linalg.norm(a1, dim=1), torch.linalg.norm(torch.linalg.cross(a1, a2), dim=1)
    degenerate = (n1 < 1e-9) | (cross < 1e-9 * torch.clamp(n1 * torch.linalg.norm(a2, dim=1), min=1e-30))
    bad = ~torch.isfinite(p32).all(dim=1) | degenerate  # kinematics.check_pose's rule
    if len(p32) and bool(bad.any()):  # one host sync; NaN or a zero rotation would come back as NaN maps
        row = int(torch.nonzero(bad)[0, 0])
        raise OptionsError(f"pose row {row} has NaN / infinite values or a degenerate rotation (columns 3..8 zero "
                           "or parallel)")
    g32 = torch.zeros_like(p32)
    return dev, p32, g32, wp.from_torch(p32, dtype=wp.float32, grad=g32, requires_grad=True)


def _fresh(g, torch):
    """Copy an upstream gradient into a fresh contiguous float32 tensor (torch may pass stride-0 expanded
    gradients, e.g. from .sum(), which Warp refuses)."""
    out = torch.empty(g.shape, dtype=torch.float32, device=g.device)
    out.copy_(g)
    return out


class _ContactMapRunner:
    def __init__(self, hand, obj, points=None, normals=None):
        self.hand = hand
        self.points, self.normals = object_points(obj, points, normals)

    def forward(self, pose):
        """(map [B, N] torch float32, tape, warp arrays kept for backward)."""
        import torch

        from .kinematics import forward_kinematics, transform_samples

        dev, p32, g32, pose_wp = _pose_in(self.hand, pose)
        B, N = p32.shape[0], self.points.shape[0]
        out_t = torch.empty((B, N), dtype=torch.float32, device=pose.device)
        out_wp = wp.from_torch(out_t, dtype=wp.float32, requires_grad=True)
        tape = wp.Tape()
        with _stream(dev), wp.ScopedDevice(dev):
            with tape:
                link_rot, link_pos = forward_kinematics(self.hand, pose_wp)
                surf, _ = transform_samples(self.hand, link_rot, link_pos, "surface")
                contact_map_from_points(surf, self.points, self.normals, out=out_wp, gamma=GAMMA,
                                        sharpness=SHARPNESS)
        return out_t, (tape, pose_wp, g32, out_wp, (link_rot, link_pos, surf))


class _EnergyRunner:
    def __init__(self, hand, obj, options=None):
        from .object_model import search_object
        from .options import PlanOptions

        self.hand, self.obj = hand, search_object(obj)
        self.opt = options or PlanOptions()
        if not isinstance(self.opt, PlanOptions):
            raise OptionsError(f"options must be a PlanOptions, got {type(self.opt).__name__}")

    def forward(self, pose):
        """DiPGrasp total energy [B] through the search engine (warpgrasp.search, the planner's terms): nearest
        points re-matched at this pose (constants of the gradient, as in the planner's steps)."""
        import torch

        from .search import PLAN_TERMS, Search

        dev, p32, g32, pose_wp = _pose_in(self.hand, pose)
        B = p32.shape[0]
        if B == 0:
            raise OptionsError("pose has no rows: the energy needs at least one grasp")
        with _stream(dev), wp.ScopedDevice(dev):
            search = Search(self.hand, self.obj, pose_wp, self.opt, PLAN_TERMS)
            out_t = torch.zeros(B, dtype=torch.float32, device=pose.device)
            out_wp = wp.from_torch(out_t, dtype=wp.float32, requires_grad=True)
            tape = wp.Tape()
            search.record_energy(tape, out_wp)
        return out_t, (tape, pose_wp, g32, out_wp, search)


def _backward(saved, grad_out, dtype):
    import torch

    tape, pose_wp, g32, out_wp, _keep = saved
    g = _fresh(grad_out, torch)
    with _stream(str(pose_wp.device)):
        tape.backward(grads={out_wp: wp.from_torch(g, dtype=wp.float32)})
    grad = g32.clone().to(dtype)
    tape.zero()
    return grad


def _build():
    import torch

    class RunnerFunction(torch.autograd.Function):
        """apply(pose [B, D], runner): the runner's Warp forward, and its tape for backward."""

        @staticmethod
        def forward(ctx, pose, runner):
            out, saved = runner.forward(pose)
            ctx.saved = saved
            ctx.in_dtype = pose.dtype
            return out.to(pose.dtype) if pose.dtype != torch.float32 else out

        @staticmethod
        def backward(ctx, grad_out):
            grad = _backward(ctx.saved, grad_out, ctx.in_dtype)
            return grad, None

    class ContactMapFunction(RunnerFunction):
        """apply(pose [B, D], runner) -> contact maps [B, N]; runner from ContactMap (holds hand and points)."""

    class HandEnergyFunction(RunnerFunction):
        """apply(pose [B, D], runner) -> DiPGrasp total energy [B]."""

    class ContactMapErrorFunction(torch.autograd.Function):
        """apply(contact_map [B, N], target_map [B, N], loss code, weight) -> E_c [B] from
        kernels.contact_map.contact_error_kernel; backward replays its Warp tape into both maps."""

        @staticmethod
        def forward(ctx, contact_map, target_map, loss, weight):
            _float_tensor("contact_map", contact_map)
            _float_tensor("target_map", target_map)
            if contact_map.ndim != 2 or target_map.shape != contact_map.shape:
                raise OptionsError(f"contact_map and target_map must both be [B, N], got {tuple(contact_map.shape)} "
                                   f"and {tuple(target_map.shape)}")
            if contact_map.device != target_map.device:
                raise OptionsError(f"contact_map is on {contact_map.device} but target_map on {target_map.device}")
            from .kernels.contact_map import contact_error

            wp.init()  # no hand was loaded on this path: Warp may not be initialised yet
            dev = str(wp.device_from_torch(contact_map.device))
            c = contact_map.detach().to(torch.float32).contiguous()
            t = target_map.detach().to(torch.float32).contiguous()
            gc, gt = torch.zeros_like(c), torch.zeros_like(t)
            c_wp = wp.from_torch(c, dtype=wp.float32, grad=gc, requires_grad=True)
            t_wp = wp.from_torch(t, dtype=wp.float32, grad=gt, requires_grad=True)
            out = torch.zeros(c.shape[0], dtype=torch.float32, device=c.device)
            out_wp = wp.from_torch(out, dtype=wp.float32, requires_grad=True)
            tape = wp.Tape()
            with _stream(dev), wp.ScopedDevice(dev):
                with tape:
                    contact_error(c_wp, t_wp, 1, loss, weight, out_wp)
            ctx.saved = (tape, out_wp, gc, gt, c_wp, t_wp)
            ctx.dtypes = (contact_map.dtype, target_map.dtype)
            return out.to(contact_map.dtype) if contact_map.dtype != torch.float32 else out

        @staticmethod
        def backward(ctx, grad_out):
            tape, out_wp, gc, gt, c_wp, _t = ctx.saved
            g = _fresh(grad_out, torch)
            with _stream(str(c_wp.device)):
                tape.backward(grads={out_wp: wp.from_torch(g, dtype=wp.float32)})
            dc, dt = gc.clone().to(ctx.dtypes[0]), gt.clone().to(ctx.dtypes[1])
            tape.zero()
            return dc, dt, None, None

    class ContactMap(torch.nn.Module):
        """nn.Module: forward(pose [B, 9 + dof]) -> GenDexGrasp contact maps [B, N] on the object's surface
        samples (or the given points [N, 3] / normals [N, 3]), differentiable w.r.t. pose. obj may be None when
        points and normals are wp.arrays on the hand's device."""

        def __init__(self, hand, obj, points=None, normals=None):
            super().__init__()
            self.runner = _ContactMapRunner(hand, obj, points, normals)

        def forward(self, pose):
            return ContactMapFunction.apply(pose, self.runner)

    class HandEnergy(torch.nn.Module):
        """nn.Module: forward(pose [B, 9 + dof]) -> DiPGrasp total energy [B] (the planner's terms and weights,
        `options` a PlanOptions), differentiable w.r.t. pose."""

        def __init__(self, hand, obj, options=None):
            super().__init__()
            self.runner = _EnergyRunner(hand, obj, options)

        def forward(self, pose):
            return HandEnergyFunction.apply(pose, self.runner)

    globals().update(ContactMapFunction=ContactMapFunction, HandEnergyFunction=HandEnergyFunction,
                     ContactMapErrorFunction=ContactMapErrorFunction, ContactMap=ContactMap, HandEnergy=HandEnergy)


def __getattr__(name):
    if name in _LAZY:
        if name not in globals():
            _build()
        return globals()[name]
    raise AttributeError(f"module 'warpgrasp.torch' has no attribute {name!r}")


def contact_map_torch(hand, obj, pose, points=None, normals=None):
    """Functional form of ContactMap: contact maps [B, N] of a torch pose tensor [B, 9 + dof]."""
    return __getattr__("ContactMap")(hand, obj, points, normals)(pose)


def hand_energy_torch(hand, obj, pose, options=None):
    """Functional form of HandEnergy: DiPGrasp total energy [B] of a torch pose tensor [B, 9 + dof]."""
    return __getattr__("HandEnergy")(hand, obj, options)(pose)


def contact_map_error_torch(contact_map, target_map, loss: str = "l1", weight: float = 1.0):
    """GenDexGrasp's contact-map energy E_c [B] = weight * mean_o err(contact_map[b, o] - target_map[b, o]) of two
    torch maps [B, N] on one device, computed by the fitter's own Warp kernel (kernels.contact_map.
    contact_error_kernel, the `contact_error` term of warpgrasp.search / gendex.fit) and differentiable w.r.t.
    both maps. loss: "l1" (smoothed |x|: sqrt(x^2 + 1e-8) - 1e-4, GenDexGrasp's code) or "l2" (x^2)."""
    from .kernels.contact_map import LOSS_L1, LOSS_L2

    if loss not in ("l1", "l2"):
        raise OptionsError(f"loss must be 'l1' or 'l2', got {loss!r}")
    code = int(LOSS_L1 if loss == "l1" else LOSS_L2)
    return __getattr__("ContactMapErrorFunction").apply(contact_map, target_map, code, float(weight))
