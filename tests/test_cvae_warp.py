"""The CVAE's optional Warp fit term: one training step whose loss holds a term computed by Warp kernels through
warpgrasp.torch (ContactMap for the data grasp's map, the fitter's contact_error kernel against the network's map),
checked against a float64 numpy / torch reference of the same loss."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import warpgrasp as wg  # noqa: E402
from warpgrasp import energy_reference as ref  # noqa: E402
from warpgrasp.contact_maps import contact_map_reference  # noqa: E402
from warpgrasp.cvae import (ContactCVAE, ContactCVAEConfig, ContactMapData, FitTerm, KLSchedule,  # noqa: E402
                            TrainOptions, cvae_loss)

TINY = dict(latent_dim=4, point_layers=[8, 8], global_layers=[8, 16], posterior_layers=[8, 16],
            decoder_layers=[16, 8])


@pytest.fixture(scope="module")
def grasp_data():
    """Four parallel-jaw grasps around a 128-sample sphere, their Warp contact maps, as ContactMapData."""
    hand = wg.load_hand("parallel_jaw", device="cpu")
    obj = wg.load_object("sphere", device="cpu", num_samples=128)
    rng = np.random.default_rng(0)
    pose = np.zeros((4, hand.pose_size))
    d = rng.normal(size=(4, 3))
    pose[:, :3] = 0.06 * d / np.linalg.norm(d, axis=1, keepdims=True)  # wrists 6 cm from the centre
    pose[:, 3:9] = [1, 0, 0, 0, 1, 0]
    pose[:, 3:9] += 0.3 * rng.normal(size=(4, 6))
    pose[:, 9:] = hand.open_q
    maps = wg.contact_map(hand, obj, pose).astype(np.float32)
    pts, nrm = obj.numpy_surface()
    data = ContactMapData.from_arrays(pts[None], nrm[None], maps, np.zeros(4, int), ["sphere"],
                                      hands=["parallel_jaw"] * 4, poses=pose)
    return hand, data


def _reference_maps(hand, data):
    """float64 numpy contact maps of the data's grasps (numpy FK + brute-force map, no Warp)."""
    R, t = ref.link_frames(hand, data.poses.astype(np.float64))
    h, _ = ref.world_samples(hand, R, t, "surface")
    return contact_map_reference(h, data.points[0], data.normals[0])


def _forward(model, data, seed=0):
    pts, nrm, maps = (torch.from_numpy(a) for a in (data.points, data.normals, data.maps))
    idx = torch.from_numpy(data.object_index)
    pred, mu, logvar = model(pts, nrm, maps, generator=torch.Generator().manual_seed(seed), object_index=idx)
    return pred, mu, logvar, maps


def test_the_maps_are_not_trivial_and_warp_reproduces_them(grasp_data):
    hand, data = grasp_data
    assert 0.05 < data.maps.mean() < 0.6 and data.maps.max() > 0.5  # the jaws are near the sphere
    fit = FitTerm(data, "cpu")
    warp = fit.warp_maps(np.arange(4)).numpy()
    np.testing.assert_allclose(warp, data.maps, atol=1e-6)  # through warpgrasp.torch = the dataset's maps
    np.testing.assert_allclose(warp, _reference_maps(hand, data), atol=2e-5)  # = the float64 formula


def test_one_step_backpropagates_through_the_warp_contact_energy(grasp_data):
    hand, data = grasp_data
    torch.manual_seed(0)
    model = ContactCVAE(ContactCVAEConfig(norm_scale=data.norm_scale(), num_points=data.num_points, **TINY))
    opts = TrainOptions(kl=KLSchedule(kind="constant", beta_max=0.1), free_bits=0.05, fit_weight=1000.0)
    params = [p for p in model.parameters()]
    rows = np.arange(len(data))
    fit = FitTerm(data, "cpu", loss="l1")

    # the Warp term alone, against the same term in float64 torch on the reference maps
    pred, mu, logvar, maps = _forward(model, data)
    e_warp = fit(pred, rows)
    target = torch.from_numpy(_reference_maps(hand, data))
    e_ref = (torch.sqrt((target - pred.double()) ** 2 + 1e-8) - 1e-4).mean()
    assert e_warp.item() == pytest.approx(e_ref.item(), rel=1e-4)
    g_warp = torch.autograd.grad(e_warp, params, allow_unused=True)
    pred, mu, logvar, maps = _forward(model, data)
    e_ref = (torch.sqrt((target - pred.double()) ** 2 + 1e-8) - 1e-4).mean()
    g_ref = torch.autograd.grad(e_ref, params, allow_unused=True)
    decoder = [i for i, (n, _) in enumerate(model.named_parameters()) if n.startswith("decoder")]
    assert all(g_warp[i] is not None and torch.isfinite(g_warp[i]).all() for i in decoder)
    flat_w = torch.cat([g.reshape(-1) for g in g_warp if g is not None]).double()
    flat_r = torch.cat([g.reshape(-1) for g in g_ref if g is not None]).double()
    assert float(flat_w.norm()) > 1e-4
    assert float((flat_w - flat_r).norm()) < 1e-5 * float(flat_r.norm())

    # one Adam step on the full loss (recon + beta KL_fb + fit): the gradients are the reference loss's
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    before = [p.detach().clone() for p in params]
    pred, mu, logvar, maps = _forward(model, data)
    loss, recon, kl, mse, kl_fb = cvae_loss(pred, maps, mu, logvar, opts.kl.beta(0), opts, fit(pred, rows))
    optimizer.zero_grad()
    loss.backward()
    got = torch.cat([p.grad.reshape(-1) for p in params]).double()
    pred, mu, logvar, maps = _forward(model, data)
    e_ref = (torch.sqrt((target - pred.double()) ** 2 + 1e-8) - 1e-4).mean().float()
    loss_ref = cvae_loss(pred, maps, mu, logvar, opts.kl.beta(0), opts, e_ref)[0]
    want = torch.cat([g.reshape(-1) for g in torch.autograd.grad(loss_ref, params, retain_graph=True)]).double()
    assert torch.isfinite(got).all() and float(got.norm()) > 1e-3
    assert float((got - want).norm()) < 1e-5 * float(want.norm())
    # the fit term is a real part of that gradient: without it the gradient differs by the Warp term's share
    no_fit = cvae_loss(pred, maps, mu, logvar, opts.kl.beta(0), opts, None)[0]
    g_nofit = torch.cat([g.reshape(-1) for g in torch.autograd.grad(no_fit, params)]).double()
    assert float((got - g_nofit).norm()) > 0.05 * float(got.norm())
    optimizer.step()
    moved = [float((p.detach() - b).abs().max()) for p, b in zip(params, before)]
    assert max(moved) == pytest.approx(1e-3, rel=0.05)  # Adam's first step moves by lr


def test_the_fit_term_refuses_data_without_poses(grasp_data):
    from warpgrasp.cvae import CVAEError

    _, data = grasp_data
    bare = ContactMapData.from_arrays(data.points, data.normals, data.maps, data.object_index, ["sphere"],
                                      hands=data.hands)
    with pytest.raises(CVAEError, match="no poses"):
        FitTerm(bare, "cpu")
