"""The DiPGrasp energy and its pose gradient written the way the torch grasp codebases (DexGraspNet, DiPGrasp's
own code) write it: a benchmark baseline and a cross-check of the Warp kernels, not part of the package.

    ref = TorchReference(hand, obj, options)            # hand / obj: warpgrasp models (any Warp device)
    total, terms = ref.energy(pose)                     # pose torch [B, 9 + dof]; total [B], terms {name: [B]}
    total, terms, grad = ref.energy_and_grad(pose)      # grad d(sum total)/d pose [B, D] by autograd

How each piece is done (the torch way, one batched op per joint / per shape kind, autograd for the gradient):
  * FK: R/t chains over the HandModel joint tree (mimic scale / offset, Rodrigues, prismatic, `post` frames),
    the wrist from r6 by Gram-Schmidt.
  * surface / collision samples: gathered link frames applied to link-frame samples.
  * matching (no grad, as the Warp planner's off-tape queries): BRUTE FORCE nearest neighbour over the object's
    N FPS surface samples (torch.cdist, chunked over the batch), the sign from the nearest sample's normal.
    Unmatched beyond match_max_distance; non-grasping-side samples (surface_inner == 0) unmatched.
  * E_p, E_n, E_fc (contacts: the nearest fraction by |d| via topk, then FPS of K), hand -> object barrier on
    collision samples (bbox cull + collision_query_distance as the planner), object -> hand barrier on the first
    barrier_object_points object samples against analytic box / sphere / capsule / cylinder SDFs, joint-limit
    barrier, finger self-collision (collision samples vs shapes of the links pair_mask allows).
  * the barrier: kernels/barriers.py's IPC log barrier with its C2 quadratic extension below 0.1 d_hat.

`compare_with_warp` runs both on the same point-cloud object (ObjectModel.from_points of the object's samples)
and reports, per term, (a) Warp's kernels fed torch's correspondences (must agree to float32 round-off) and (b)
each with its own matching (agree where the definitions do; see its docstring).
"""

from __future__ import annotations

import math

import numpy as np

TERMS = ("point_plane", "normal", "force_closure", "collision_hand", "collision_object", "joint_limit",
         "self_collision")
BARRIER_KNEE = 0.1  # as kernels.barriers
FORCE_CLOSURE_EPS = 1.0e-10  # as kernels.energies
SHAPE_BOX, SHAPE_SPHERE, SHAPE_CAPSULE, SHAPE_CYLINDER, SHAPE_MESH = range(5)


def _torch():
    import torch

    return torch


# ----------------------------------------------------------------------------------------------- building blocks


def barrier(d, d_hat):
    """kernels.barriers.barrier elementwise (torch): -(d - d_hat)^2 log(d / d_hat) on (d0, d_hat), its C2
    quadratic continuation below d0 = 0.1 d_hat, 0 above d_hat. d_hat: float or a tensor broadcastable to d."""
    torch = _torch()
    d_hat = torch.as_tensor(d_hat, dtype=d.dtype, device=d.device)
    d0 = BARRIER_KNEE * d_hat
    lk = math.log(BARRIER_KNEE)
    r0 = d0 - d_hat
    b0 = -r0 * r0 * lk
    b1 = -2.0 * r0 * lk - r0 * r0 / d0
    b2 = -2.0 * lk - 4.0 * r0 / d0 + r0 * r0 / (d0 * d0)
    dl = torch.clamp(d, min=d0)  # the log branch only sees d > d0: no NaN from log(<= 0) in the unused branch
    log_part = -(dl - d_hat) ** 2 * torch.log(dl / d_hat)
    e = d - d0
    quad = b0 + b1 * e + 0.5 * b2 * e * e
    return torch.where(d >= d_hat, torch.zeros_like(d), torch.where(d > d0, log_part, quad))


def r6_to_matrix(r6):
    """[..., 6] -> [..., 3, 3] by Gram-Schmidt (columns b1 b2 b3), as kernels.kinematics.rotation_from_r6."""
    torch = _torch()
    a1, a2 = r6[..., 0:3], r6[..., 3:6]
    b1 = a1 / torch.linalg.norm(a1, dim=-1, keepdim=True)
    a2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = a2 / torch.linalg.norm(a2, dim=-1, keepdim=True)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def axis_angle(axis, angle):
    """Rodrigues: axis [3] (unit, constant), angle [B] -> [B, 3, 3]."""
    torch = _torch()
    x, y, z = axis[0], axis[1], axis[2]
    c, s = torch.cos(angle), torch.sin(angle)
    t = 1.0 - c
    rows = [t * x * x + c, t * x * y - s * z, t * x * z + s * y,
            t * x * y + s * z, t * y * y + c, t * y * z - s * x,
            t * x * z - s * y, t * y * z + s * x, t * z * z + c]
    return torch.stack(rows, dim=-1).reshape(angle.shape + (3, 3))


def box_sdf(p, h):
    torch = _torch()
    q = p.abs() - h
    return torch.linalg.norm(q.clamp(min=0.0), dim=-1) + q.max(dim=-1).values.clamp(max=0.0)


def sphere_sdf(p, r):
    return _torch().linalg.norm(p, dim=-1) - r


def capsule_sdf(p, r, h):
    torch = _torch()
    z = torch.maximum(torch.minimum(p[..., 2], h), -h)
    return torch.linalg.norm(torch.stack([p[..., 0], p[..., 1], p[..., 2] - z], -1), dim=-1) - r


def cylinder_sdf(p, r, h):
    torch = _torch()
    dx = torch.linalg.norm(p[..., :2], dim=-1) - r
    dz = p[..., 2].abs() - h
    outside = torch.linalg.norm(torch.stack([dx.clamp(min=0.0), dz.clamp(min=0.0)], -1), dim=-1)
    return torch.maximum(dx, dz).clamp(max=0.0) + outside


# ------------------------------------------------------------------------------------------------ the reference


class TorchReference:
    """DiPGrasp energy of one hand on one object in torch (see the module docstring).

    hand, obj: warpgrasp HandModel / ObjectModel (their arrays are copied to `device`); options: PlanOptions
    (weights, thresholds, contact selection; defaults when None); device: torch device ('cpu', 'cuda:0');
    dtype: torch.float32 (benchmarks) or torch.float64; self_collision: include the self-collision term
    (weight_self_collision > 0 as well); match_chunk: elements of one cdist block (B_chunk * P * N), which bounds
    the matching's temporary memory.
    """

    def __init__(self, hand, obj, options=None, device="cpu", dtype=None, self_collision=True,
                 match_chunk: int = 1 << 26):
        torch = _torch()
        from warpgrasp.options import PlanOptions

        self.torch = torch
        self.hand, self.obj = hand, obj
        self.opt = opt = options or PlanOptions()
        self.device = torch.device(device)
        self.dtype = dt = dtype or torch.float32
        self.match_chunk = int(match_chunk)

        def T(a, dtype=dt):
            return torch.as_tensor(np.asarray(a), dtype=dtype, device=self.device)

        # kinematic tree (plain Python lists for the per-joint loop, tensors for the per-joint constants)
        self.j_parent = hand.joint_parent.numpy().tolist()
        self.j_type = hand.joint_type.numpy().tolist()
        self.j_dof = hand.joint_dof.numpy().tolist()
        self.j_scale = hand.joint_scale.numpy().astype(np.float64).tolist()
        self.j_offset = hand.joint_offset.numpy().astype(np.float64).tolist()
        self.j_axis = T(hand.joint_axis.numpy())
        self.j_Ro, self.j_to = T(hand.joint_origin_rot.numpy()), T(hand.joint_origin_pos.numpy())
        self.j_Rp, self.j_tp = T(hand.joint_post_rot.numpy()), T(hand.joint_post_pos.numpy())
        self.j_post_identity = [bool(np.allclose(r, np.eye(3)) and np.allclose(t, 0.0)) for r, t in
                                zip(hand.joint_post_rot.numpy(), hand.joint_post_pos.numpy())]
        # samples
        link, local, nloc = hand.numpy_samples("surface")
        self.s_link, self.s_local, self.s_nlocal = T(link, torch.long), T(local), T(nloc)
        self.s_inner = T(hand.surface_inner.numpy()) > 0
        link, local, nloc = hand.numpy_samples("collision")
        self.c_link, self.c_local = T(link, torch.long), T(local)
        self.c_link_np = link
        # shapes
        kinds = hand.shape_type.numpy()
        if np.any(kinds == SHAPE_MESH):
            raise NotImplementedError(f"{hand.name}: mesh collision shapes have no analytic SDF in the torch reference")
        self.sh_kind = kinds
        self.sh_link = T(hand.shape_link.numpy(), torch.long)
        self.sh_link_np = hand.shape_link.numpy()
        self.sh_R, self.sh_t, self.sh_size = T(hand.shape_rot.numpy()), T(hand.shape_pos.numpy()), T(hand.shape_size.numpy())
        self.kind_index = {k: T(np.flatnonzero(kinds == k), torch.long) for k in (0, 1, 2, 3) if np.any(kinds == k)}
        # self-collision pairs: per shape, the collision samples of links allowed to hit it
        mask = hand.self_collision_mask
        self.self_pairs = []
        for s in range(len(kinds)):
            q = np.flatnonzero(mask[link, self.sh_link_np[s]] != 0)
            if len(q):
                self.self_pairs.append((s, T(q, torch.long)))
        self.use_self = bool(self_collision and opt.weight_self_collision > 0 and self.self_pairs)
        # joints
        lo, hi = hand.dof_lower, hand.dof_upper
        ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        self.jl_index = T(np.flatnonzero(ok), torch.long)
        self.jl_lo, self.jl_hi = T(lo[ok]), T(hi[ok])
        # object: its FPS surface samples (the brute-force "BVH"), bbox, centre of mass
        pts, nrm = obj.numpy_surface()
        self.o_pts, self.o_nrm = T(pts), T(nrm)
        self.o_barrier = self.o_pts[: min(len(pts), opt.barrier_object_points)]
        self.com = T(obj.center_of_mass)
        self.box_lo, self.box_hi = T(obj.bbox_min), T(obj.bbox_max)
        self.d_hat = float(hand.spec.object_threshold)
        self.d_hat_self = float(hand.spec.self_threshold)
        self.max_dist = float(opt.match_max_distance)
        self.collision_max_dist = float(max(opt.collision_query_distance, 2.0 * self.d_hat))
        self.weights = {"point_plane": opt.weight_point_plane, "normal": opt.weight_normal,
                        "force_closure": opt.weight_force_closure, "collision_hand": opt.weight_collision,
                        "collision_object": opt.weight_collision, "joint_limit": opt.weight_joint_limit,
                        "self_collision": opt.weight_self_collision if self.use_self else 0.0}

    # -- kinematics ------------------------------------------------------------------------------------------
    def forward_kinematics(self, pose):
        """Link frames (R [B, L, 3, 3], t [B, L, 3]) of pose [B, D]."""
        torch = self.torch
        R = [r6_to_matrix(pose[:, 3:9])]
        t = [pose[:, 0:3]]
        for j, p in enumerate(self.j_parent):
            Rp, tp = R[p], t[p]
            Ro, to = self.j_Ro[j], self.j_to[j]
            kind = self.j_type[j]
            if kind == 0:
                Rj, tj = Rp @ Ro, tp + Rp @ to
            else:
                q = self.j_scale[j] * pose[:, 9 + self.j_dof[j]] + self.j_offset[j]
                if kind == 1:
                    Rj = Rp @ (Ro @ axis_angle(self.j_axis[j], q))
                    tj = tp + Rp @ to
                else:
                    Rj = Rp @ Ro
                    tj = tp + (Rp @ (to + (q[:, None] * self.j_axis[j]) @ Ro.T)[..., None])[..., 0]
            if not self.j_post_identity[j]:
                tj = tj + (Rj @ self.j_tp[j][:, None])[..., 0]
                Rj = Rj @ self.j_Rp[j]
            R.append(Rj)
            t.append(tj)
        return torch.stack(R, 1), torch.stack(t, 1)

    @staticmethod
    def transform(R, t, link, local):
        """World points [B, P, 3] of link-frame samples (link [P], local [P, 3])."""
        return _torch().einsum("bpij,pj->bpi", R[:, link], local) + t[:, link]

    # -- matching (no grad) ----------------------------------------------------------------------------------
    def nearest(self, x):
        """Brute-force nearest object sample of x [B, P, 3]: (index [B, P], closest [B, P, 3], normal, signed
        distance [B, P]; sign from the sample's normal)."""
        torch = self.torch
        B, P = x.shape[:2]
        N = self.o_pts.shape[0]
        step = max(1, self.match_chunk // max(P * N, 1))
        idx = torch.cat([torch.cdist(x[a:a + step], self.o_pts[None]).argmin(-1) for a in range(0, B, step)])
        y, n = self.o_pts[idx], self.o_nrm[idx]
        v = x - y
        dist = torch.linalg.norm(v, dim=-1)
        sign = torch.where((v * n).sum(-1) < 0, -1.0, 1.0).to(x.dtype)
        return idx, y, n, dist * sign

    def match(self, surf, col):
        """Correspondences of one step (constants of the energies): dict of closest / normal / dist for the
        surface samples, the K force-closure contacts, and closest / normal for the collision samples."""
        torch = self.torch
        with torch.no_grad():
            surf, col = surf.detach(), col.detach()
            _, y, n, d = self.nearest(surf)
            keep = (d.abs() <= self.max_dist)
            n = torch.where(keep[..., None], n, torch.zeros_like(n))
            y = torch.where(keep[..., None], y, surf)
            d = torch.where(keep, d, torch.full_like(d, self.max_dist))
            inner = self.s_inner[None].expand_as(keep)
            n = torch.where(inner[..., None], n, torch.zeros_like(n))
            d = torch.where(inner, d, torch.full_like(d, 1e10))
            contacts = self.select_contacts(surf, d)
            _, c, cn, cd = self.nearest(col)
            inside_box = ((col >= self.box_lo - self.d_hat) & (col <= self.box_hi + self.d_hat)).all(-1)
            ck = inside_box & (cd.abs() <= self.collision_max_dist)
            cn = torch.where(ck[..., None], cn, torch.zeros_like(cn))
            c = torch.where(ck[..., None], c, col)
        return {"closest": y, "normal": n, "dist": d, "contacts": contacts, "col_closest": c, "col_normal": cn}

    def select_contacts(self, x, d):
        """[B, K] indices into P: FPS (from the least |d|) among the max(K, ceil(fraction P)) least |d|."""
        torch = self.torch
        B, P = d.shape
        K = int(self.opt.fc_contacts)
        m = min(max(int(math.ceil(np.float32(self.opt.fc_nearest_fraction) * np.float32(P))), K), P)
        a = d.abs()
        cand = torch.topk(a, m, dim=1, largest=False, sorted=True).indices  # [B, m], cand[:, 0] = argmin
        cp = torch.gather(x, 1, cand[..., None].expand(B, m, 3))
        chosen = [torch.zeros(B, dtype=torch.long, device=d.device)]
        mind = torch.full((B, m), float("inf"), dtype=x.dtype, device=x.device)
        rows = torch.arange(B, device=d.device)
        for _ in range(1, K):
            last = cp[rows, chosen[-1]]
            mind = torch.minimum(mind, ((cp - last[:, None]) ** 2).sum(-1))
            chosen.append(mind.argmax(1))
        return torch.gather(cand, 1, torch.stack(chosen, 1))

    # -- energies --------------------------------------------------------------------------------------------
    def shape_frames(self, R, t):
        """World rotation [B, S, 3, 3] and origin [B, S, 3] of every shape."""
        Rl = R[:, self.sh_link]
        return Rl @ self.sh_R, t[:, self.sh_link] + (Rl @ self.sh_t[..., None])[..., 0]

    def _sdf(self, kind, p, size):
        """SDF of points p [..., 3] in shape frames with size [..., 3] broadcastable."""
        if kind == SHAPE_BOX:
            return box_sdf(p, size)
        if kind == SHAPE_SPHERE:
            return sphere_sdf(p, size[..., 0])
        if kind == SHAPE_CAPSULE:
            return capsule_sdf(p, size[..., 0], size[..., 1])
        return cylinder_sdf(p, size[..., 0], size[..., 1])

    def terms(self, pose, R, t, surf, surf_n, col, m):
        """Unweighted terms {name: [B]} from link frames, world samples and correspondences m (see match)."""
        torch = self.torch
        out = {}
        y, n = m["closest"], m["normal"]
        r = ((surf - y) * n).sum(-1)
        out["point_plane"] = (r * r).sum(1)
        matched = (n * n).sum(-1) > 0
        c = (surf_n * n).sum(-1) + 1.0
        out["normal"] = torch.where(matched, c * c, torch.zeros_like(c)).sum(1)
        k = m["contacts"]
        B, K = k.shape
        xk = torch.gather(surf, 1, k[..., None].expand(B, K, 3))
        nk = torch.gather(n, 1, k[..., None].expand(B, K, 3))
        w = torch.cat([nk.sum(1), torch.cross(xk - self.com, nk, dim=-1).sum(1)], -1)
        out["force_closure"] = torch.sqrt((w * w).sum(-1) + FORCE_CLOSURE_EPS)
        cn = m["col_normal"]
        dcol = ((col - m["col_closest"]) * cn).sum(-1)
        cm = (cn * cn).sum(-1) > 0
        out["collision_hand"] = torch.where(cm, barrier(dcol, self.d_hat), torch.zeros_like(dcol)).sum(1)
        SR, St = self.shape_frames(R, t)
        # object -> hand: object samples in every shape's frame, one batched SDF per shape kind
        e = torch.zeros(pose.shape[0], dtype=pose.dtype, device=pose.device)
        o = self.o_barrier
        for kind, idx in self.kind_index.items():
            p = torch.einsum("bsji,bnsj->bnsi", SR[:, idx], o[None, :, None, :] - St[:, None, idx])
            e = e + barrier(self._sdf(kind, p, self.sh_size[idx]), self.d_hat).sum((1, 2))
        out["collision_object"] = e
        q = pose[:, 9:][:, self.jl_index]
        mg = self.opt.joint_margin_fraction * (self.jl_hi - self.jl_lo)
        out["joint_limit"] = (barrier(q - self.jl_lo, mg) + barrier(self.jl_hi - q, mg)).sum(1)
        es = torch.zeros_like(e)
        if self.use_self:
            for s, qi in self.self_pairs:
                p = torch.einsum("bji,bmj->bmi", SR[:, s], col[:, qi] - St[:, s, None])
                es = es + barrier(self._sdf(int(self.sh_kind[s]), p, self.sh_size[s]), self.d_hat_self).sum(1)
        out["self_collision"] = es
        return out

    def energy(self, pose, correspondences=None, return_state=False):
        """(total [B], terms {name: [B]}) at pose [B, D] (torch, on self.device). correspondences: a `match`
        dict to reuse (None: match at this pose, as every call of the benchmark does)."""
        R, t = self.forward_kinematics(pose)
        surf = self.transform(R, t, self.s_link, self.s_local)
        surf_n = _torch().einsum("bpij,pj->bpi", R[:, self.s_link], self.s_nlocal)
        col = self.transform(R, t, self.c_link, self.c_local)
        m = correspondences if correspondences is not None else self.match(surf, col)
        terms = self.terms(pose, R, t, surf, surf_n, col, m)
        total = sum(self.weights[k] * v for k, v in terms.items())
        if return_state:
            return total, terms, {"R": R, "t": t, "surf": surf, "surf_n": surf_n, "col": col, "match": m}
        return total, terms

    def energy_and_grad(self, pose, correspondences=None):
        """(total [B], terms, d(sum total)/d pose [B, D]) by autograd; pose is not modified."""
        p = pose.detach().clone().requires_grad_(True)
        total, terms = self.energy(p, correspondences)
        (g,) = self.torch.autograd.grad(total.sum(), p)
        return total.detach(), {k: v.detach() for k, v in terms.items()}, g

    def saved_bytes(self, pose) -> int:
        """Bytes of tensors autograd keeps for backward in one energy call (device-independent activation
        memory; the CPU stand-in for torch.cuda.max_memory_allocated)."""
        torch = self.torch
        seen, total = set(), [0]

        def pack(x):
            key = (x.data_ptr(), x.untyped_storage().nbytes()) if x.device.type != "meta" else id(x)
            if key not in seen:
                seen.add(key)
                total[0] += x.untyped_storage().nbytes()
            return x

        p = pose.detach().clone().requires_grad_(True)
        with torch.autograd.graph.saved_tensors_hooks(pack, lambda x: x):
            e, _ = self.energy(p)
        del e
        return total[0]


# ----------------------------------------------------------------------------------------------- agreement


def warp_batch(hand, obj, pose_np, options=None):
    """A search-engine state (warpgrasp.search.Search) of pose_np [B, D] on obj with the planner's terms."""
    from warpgrasp.options import PlanOptions
    from warpgrasp.search import Search

    return Search(hand, obj, np.asarray(pose_np, dtype=np.float64), options or PlanOptions())


def warp_terms_and_grad(batch, correspondences=None):
    """Unweighted Warp terms {name: [B]} and d(total)/d pose [B, D] of a Search. correspondences: a torch
    `match` dict to load into the batch's correspondence buffers instead of Warp's own BVH matching."""
    import warp as wp

    from warpgrasp.search import PLAN_TERMS as WTERMS, TERMS

    with wp.ScopedDevice(batch.device):
        tape = wp.Tape()
        with tape:
            batch.kinematics()
        if correspondences is None:
            batch.correspond(rematch=True)
        else:
            m = {k: v.detach().cpu().numpy() for k, v in correspondences.items()}
            batch.match_y.assign(m["closest"].astype(np.float32))
            batch.match_n.assign(m["normal"].astype(np.float32))
            batch.match_d.assign(np.minimum(m["dist"], 1e10).astype(np.float32))
            batch.contacts.assign(m["contacts"].astype(np.int32))
            batch.col_c.assign(m["col_closest"].astype(np.float32))
            batch.col_cn.assign(m["col_normal"].astype(np.float32))
        terms = {}
        for name in WTERMS:
            arr = wp.zeros(batch.B, dtype=float, device=batch.device)
            TERMS[name].launch(batch, arr, 1.0)
            terms[name] = arr.numpy().astype(np.float64)
        batch.energy.zero_()
        with tape:
            batch.add_energies(batch.energy)
        tape.backward(grads={batch.energy: batch.ones})
        grad = batch.pose.grad.numpy().astype(np.float64)
        tape.zero()
    return terms, grad


# tolerances of compare_with_warp, per term: (rtol, atol) on [B] values
SAME_MATCH_TOL = {"point_plane": (1e-4, 1e-9), "normal": (1e-4, 1e-7), "force_closure": (1e-4, 1e-7),
                  "collision_hand": (1e-3, 1e-9), "collision_object": (1e-3, 1e-9), "joint_limit": (1e-4, 1e-9),
                  "self_collision": (1e-3, 1e-9)}
OWN_MATCH_EXACT = ("collision_object", "joint_limit", "self_collision")  # no matching in them: same definition
GRAD_RTOL = 1e-3  # of the gradient, relative to the largest gradient entry of each grasp


def compare_with_warp(hand, obj, pose_np, options=None, dtype=None):
    """Torch reference vs Warp on the SAME point cloud: obj's surface samples become
    ObjectModel.from_points(points, normals), so Warp's BVH holds surfels at exactly the samples torch searches
    by brute force, and both use its samples (same order) for the object -> hand barrier and its centre of mass.

    Returns {"same_matching": {term: max rel err}, "grad": max rel err, "own_matching": {term: (warp mean,
    torch mean)}, "torch": terms, "warp": terms, "warp_same": terms}.

      same_matching: Warp's energy kernels on torch's correspondences (closest points, normals, contacts):
        every term has the same definition, so values agree to float32 round-off (SAME_MATCH_TOL) and so does
        the pose gradient (tape vs autograd, GRAD_RTOL).
      own_matching: each side matches by itself. collision_object, joint_limit and self_collision involve no
        matching and agree to round-off. point_plane, normal, force_closure and collision_hand differ BY
        CONSTRUCTION: Warp's closest point is on a surfel disc (radius = median sample spacing) and its normal
        the direction from that point to the query, torch's is the nearest sample centre and its stored normal
        (and the contacts follow the distances). Where the query projects inside its sample's disc the
        point-to-plane residual is identical; elsewhere they differ by up to about a surfel radius.
    """
    torch = _torch()
    from warpgrasp.types import ObjectModel

    pts, nrm = obj.numpy_surface()
    cloud = obj if obj.is_cloud else ObjectModel.from_points(pts.astype(np.float64), nrm.astype(np.float64),
                                                             name=obj.name + "_cloud", device=obj.device)
    ref = TorchReference(hand, cloud, options, device=_torch_device(hand.device), dtype=dtype or torch.float64)
    pose_t = torch.as_tensor(np.asarray(pose_np), dtype=ref.dtype, device=ref.device)
    total, t_terms, state = ref.energy(pose_t, return_state=True)
    m = state["match"]
    _, _, t_grad = ref.energy_and_grad(pose_t, correspondences=m)
    t_terms = {k: v.detach().cpu().numpy().astype(np.float64) for k, v in t_terms.items()}
    t_grad = t_grad.cpu().numpy().astype(np.float64)
    w_same, w_grad = warp_terms_and_grad(warp_batch(hand, cloud, pose_np, options), m)
    w_own, _ = warp_terms_and_grad(warp_batch(hand, cloud, pose_np, options))
    if not ref.use_self:
        w_same["self_collision"] = np.zeros_like(w_same["self_collision"])
    same = {k: float(np.max(np.abs(w_same[k] - t_terms[k]) / (np.abs(t_terms[k]) + SAME_MATCH_TOL[k][1] / SAME_MATCH_TOL[k][0])))
            for k in TERMS}
    scale = np.maximum(np.abs(t_grad).max(axis=1, keepdims=True), 1e-12)
    grad_err = float(np.max(np.abs(w_grad - t_grad) / scale))
    own = {k: (float(w_own[k].mean()), float(t_terms[k].mean())) for k in TERMS}
    return {"same_matching": same, "grad": grad_err, "own_matching": own, "torch": t_terms, "warp": w_own,
            "warp_same": w_same, "cloud": cloud}


def _torch_device(warp_device: str) -> str:
    return "cpu" if str(warp_device).startswith("cpu") else str(warp_device)
