"""Viewer and renderer: the numpy rasteriser, PNG grids, the self-contained HTML page in headless Chromium, the live
server, and the checks on report / contact-map inputs. CPU only, no planner run (grasps are built by hand)."""

import json
import os
import subprocess
import urllib.request

import numpy as np
import pytest

import warpgrasp as wg
from warpgrasp.rotations import matrix_to_r6
from warpgrasp.viz import VizInputError, build_page, rasterize, render_grasp, render_grid, select_grasps, write_html
from warpgrasp.viz.common import BACKGROUND_RGB, read_contact_map

CHROMIUM = "/usr/bin/chromium"
PAGE_BG = (0xF4, 0xF5, 0xF7)
PANEL_X = 800 - 330  # the panel is 330 px wide on the right; the canvas is left of it


@pytest.fixture(scope="module")
def models():
    hand = wg.load_hand("allegro", device="cpu")
    obj = wg.load_object("can", device="cpu")
    return hand, obj


def _grasps(hand, n=3):
    """n known grasps: open hand, identity wrist, beside the can at growing distances (none touch it)."""
    rows = []
    for i in range(n):
        t = np.array([0.0, 0.09 + 0.02 * i, 0.0])
        rows.append(np.concatenate([t, matrix_to_r6(np.eye(3)[None])[0], hand.open_q]))
    pose = np.array(rows)
    energy = np.array([0.5, 0.2, 0.9])[:n]
    valid = np.array([False, True, True])[:n]
    terms = {"point_plane": energy * 0.5, "force_closure": energy * 0.25}
    return wg.Grasps(hand.name, hand.dof_names, pose, energy, terms, np.zeros(n), np.arange(n) + 2, valid)


def _hand_mask(img):
    img = img.astype(int)
    return (img[..., 2] - img[..., 0] > 50) & (img[..., 2] > 90)


def _grey_mask(img):
    img = img.astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (np.abs(r - g) < 6) & (np.abs(g - b) < 6) & (r > 40) & (r < 235)


def _background_mask(img, bg):
    return np.all(np.abs(img.astype(int) - np.array(bg)) <= 2, axis=-1)


# ---------------------------------------------------------------------------------------------------------------------
# rasteriser and PNG
# ---------------------------------------------------------------------------------------------------------------------
def test_rasterize_square_and_depth_order():
    # a unit square at z = 0 facing a camera on +z, and a smaller red square in front of it
    sq = np.array([[[-1, -1, 0], [1, -1, 0], [1, 1, 0]], [[-1, -1, 0], [1, 1, 0], [-1, 1, 0]]], float)
    front = sq * 0.3 + np.array([0, 0, 0.5])
    tris = np.concatenate([sq, front])
    cols = np.array([[0, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 0]], float)
    img = rasterize(tris, cols, eye=(0, 0, 5), target=(0, 0, 0), width=101, height=101)
    assert img.shape == (101, 101, 3) and img.dtype == np.uint8
    assert tuple(img[0, 0]) == BACKGROUND_RGB and tuple(img[100, 100]) == BACKGROUND_RGB
    centre = img[50, 50].astype(int)
    assert centre[0] > 150 and centre[1] == 0 and centre[2] == 0  # the nearer red square wins
    ring = img[50, 30].astype(int)  # on the blue square, outside the red one
    assert ring[2] > 150 and ring[0] == 0
    blue = np.sum((img[..., 2] > 100) & (img[..., 0] == 0))
    # the blue square spans 2 / (2 * 5 * tan(17.5 deg)) of the view height: ~64 px of 101 -> ~4100 px minus red
    assert 2500 < blue < 4500


def test_render_grasp_shows_hand_and_object(models):
    hand, obj = models
    g = _grasps(hand, 1)
    img = render_grasp(hand, obj, g.pose[0], size=128)
    assert img.shape == (128, 128, 3)
    hand_px, grey_px = _hand_mask(img).sum(), _grey_mask(img).sum()
    bg_px = _background_mask(img, BACKGROUND_RGB).sum()
    assert hand_px > 0.03 * img[..., 0].size, hand_px
    assert grey_px > 0.01 * img[..., 0].size, grey_px
    assert bg_px > 0.3 * img[..., 0].size, bg_px
    for corner in (img[0, 0], img[0, -1], img[-1, 0], img[-1, -1]):
        assert tuple(corner) == BACKGROUND_RGB


def test_render_grid_png(models, tmp_path):
    from PIL import Image

    hand, obj = models
    g = _grasps(hand, 3)
    out = tmp_path / "grid.png"
    info = render_grid(hand, obj, g, out, top=2, size=96)
    assert info["indices"] == [1, 2]  # valid first, then by energy
    img = np.asarray(Image.open(out).convert("RGB"))
    cap = img.shape[0] - 96  # caption strip above each 96 px picture
    assert img.shape[1:] == (192, 3) and 10 <= cap <= 30  # two tiles side by side
    for tile in (img[:, :96], img[:, 96:]):
        body = tile[cap:]
        assert (tile[:cap, :, 1].astype(int) - tile[:cap, :, 0] > 40).any()  # a green 'valid' caption
        assert _hand_mask(body).sum() > 100 and _grey_mask(body).sum() > 30
    with pytest.raises(VizInputError, match="size"):
        render_grid(hand, obj, g, tmp_path / "x.png", size=8)


def test_select_grasps_order(models):
    hand, _ = models
    g = _grasps(hand, 3)
    assert list(select_grasps(g)) == [1, 2, 0]
    assert list(select_grasps(g, top=1)) == [1]
    with pytest.raises(VizInputError, match="top"):
        select_grasps(g, top=0)


def test_contact_map_shapes(models):
    hand, obj = models
    n = obj.surface_count
    sel = np.array([2, 0])
    assert read_contact_map(np.full(n, 0.5), obj, 3, sel).shape == (2, n)
    per_file = np.arange(3)[:, None] * np.ones(n) / 2
    np.testing.assert_allclose(read_contact_map(per_file, obj, 3, sel)[:, 0], [1.0, 0.0])
    with pytest.raises(VizInputError, match="surface samples"):
        read_contact_map(np.zeros(n + 1), obj, 3, sel)
    with pytest.raises(VizInputError, match=r"\[0, 1\]"):
        read_contact_map(np.full(n, 2.0), obj, 3, sel)
    with pytest.raises(VizInputError, match="rows"):
        read_contact_map(np.zeros((5, n)), obj, 3, sel)


def test_report_mismatch_is_user_error(models):
    hand, obj = models
    g = _grasps(hand, 3)
    with pytest.raises(VizInputError, match="report has 1 grasps"):
        build_page(hand, obj, g, report={"grasps": [{"success": True}]})


# ---------------------------------------------------------------------------------------------------------------------
# HTML page
# ---------------------------------------------------------------------------------------------------------------------
def _report(n):
    return {"success_rate": 1 / n, "num_grasps": n, "num_success": 1, "backend": "mujoco_cpu",
            "grasps": [{"success": i == 1, "drift": [0.001 * (i + 1)] * 6, "rotation": [0.01] * 6,
                        "settle_drift": 0.0005, "contact_count": 3, "penetration_mm": 0.0, "settled_q": []}
                       for i in range(n)]}


def test_page_is_self_contained(models, tmp_path):
    hand, obj = models
    g = _grasps(hand, 3)
    path = tmp_path / "view.html"
    info = write_html(hand, obj, g, path, top=2, report=_report(3), contact_map=np.linspace(0, 1, obj.surface_count))
    text = path.read_text()
    assert info["grasps"] == 2 and info["bytes"] == len(text.encode())
    low = text.lower()
    for needle in ("http://", "https://", "<link", "src=", "import "):
        assert needle not in low, needle  # nothing fetched from anywhere
    start = text.index('<script id="wg-data" type="application/json">') + len('<script id="wg-data" type="application/json">')
    data = json.loads(text[start:text.index("</script>", start)])
    assert [x["index"] for x in data["grasps"]] == [1, 2]
    assert data["grasps"][0]["sim"]["success"] is True and data["grasps"][0]["sim"]["max_drift_mm"] == 2.0
    assert data["contact"] is not None and len(data["contact"]["point_rgb"]) == 2
    assert data["report"]["num_success"] == 1


def _chromium(url, shot, tmp_path):
    prof = tmp_path / "profile"
    prof.mkdir(exist_ok=True)
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={prof}", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           f"--screenshot={shot}", "--window-size=800,600", "--virtual-time-budget=5000",
           "--enable-logging=stderr", "--v=0", url]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    return r.returncode, r.stderr


# Chromium logs every console message as INFO:CONSOLE; this prelude marks errors, warnings and uncaught exceptions
_PRELUDE = """<script>
(function(){ const e = console.error.bind(console), w = console.warn.bind(console);
console.error = function(){ e("WG-TEST-CONSOLE-ERROR " + Array.from(arguments).join(" ")); };
console.warn = function(){ w("WG-TEST-CONSOLE-WARN " + Array.from(arguments).join(" ")); };
window.addEventListener("error", ev => e("WG-TEST-CONSOLE-ERROR uncaught " + ev.message));
window.addEventListener("unhandledrejection", ev => e("WG-TEST-CONSOLE-ERROR rejection " + ev.reason)); })();
</script>"""


@pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="needs Debian's chromium (apt-get install -y chromium)")
@pytest.mark.parametrize("mode", ["webgl", "canvas2d"])
def test_page_draws_in_headless_chromium(models, tmp_path, mode):
    from PIL import Image

    hand, obj = models
    g = _grasps(hand, 3)
    html = build_page(hand, obj, g, report=_report(3), contact_map=np.linspace(0, 1, obj.surface_count))
    page = tmp_path / "view.html"
    page.write_text(html.replace("<head>", "<head>" + _PRELUDE, 1))
    shot = tmp_path / "shot.png"
    url = page.as_uri() + ("#gl=0" if mode == "canvas2d" else "")
    rc, log = _chromium(url, shot, tmp_path)
    console = [line for line in log.splitlines() if "CONSOLE" in line]
    assert rc == 0, log[-2000:]
    assert not [c for c in console if "WG-TEST-CONSOLE" in c or "Uncaught" in c], console
    assert any(f"warpgrasp viewer: {mode}, 3 grasps" in c for c in console), console
    img = np.asarray(Image.open(shot).convert("RGB"))
    assert img.shape == (600, 800, 3)
    view = img[:, :PANEL_X - 5]
    drawn = ~_background_mask(view, PAGE_BG)
    drawn[-50:] = False  # the hint text
    drawn[:30] = False  # the status line
    assert drawn.sum() > 0.05 * drawn.size, drawn.sum()
    assert _hand_mask(view).sum() > 2000  # the blue hand
    assert _grey_mask(view).sum() > 200  # the grey object


def test_live_server(models, tmp_path):
    from warpgrasp.viz import serve

    hand, obj = models
    g = _grasps(hand, 3)
    path = tmp_path / "g.npz"
    g.save(path)
    server = serve(hand, obj, str(path), top=2, port=0, background=True)
    try:
        assert server.url.startswith("http://127.0.0.1:")
        page = urllib.request.urlopen(server.url, timeout=10).read().decode()
        assert '"live":true' in page and "wg-data" in page
        stamp = urllib.request.urlopen(server.url + "stamp", timeout=10).read().decode()
        g.subset(np.array([0, 1])).save(path)  # the file changes: new stamp, new page
        os.utime(path, ns=(os.stat(path).st_mtime_ns + 10**9,) * 2)
        stamp2 = urllib.request.urlopen(server.url + "stamp", timeout=10).read().decode()
        assert stamp2 != stamp
        page2 = urllib.request.urlopen(server.url, timeout=10).read().decode()
        assert '"num_in_file":2' in page2
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(server.url + "etc/passwd", timeout=10)
    finally:
        server.stop()
