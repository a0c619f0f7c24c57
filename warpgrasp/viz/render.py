"""Headless pictures of grasps: a small numpy z-buffer triangle rasteriser (flat Lambert shading) and a PNG grid.

No display, no OpenGL: triangles are projected with a pinhole camera, every pixel centre inside a triangle becomes a
fragment (vectorised over triangles grouped by screen size), the nearest fragment per pixel wins. Rendered at 2x
and averaged down (anti-aliasing). PIL writes the PNG and draws the captions.
"""

from __future__ import annotations

import math

import numpy as np

from ..io import atomic_write
from .common import (BACKGROUND_RGB, HAND_RGB, OBJECT_RGB, VizInputError, contact_colors, grasp_link_frames,
                     hand_link_meshes, read_contact_map, select_grasps, vertex_values)

__all__ = ["render_grid", "render_grasp", "rasterize", "look_at"]

_FOV_DEG = 35.0
_SUPERSAMPLE = 2
_FRAGMENT_CHUNK = 4_000_000  # candidate pixels per vectorised batch (memory bound)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """World -> camera rotation rows (right, up, backward) as a 3x3 matrix; the camera looks along -row 2."""
    eye, target, up = (np.asarray(a, np.float64) for a in (eye, target, up))
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-9:  # looking along up: pick another up
        right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(back, right), back])


def rasterize(tris: np.ndarray, colors: np.ndarray, eye, target, width: int, height: int,
              background=BACKGROUND_RGB, fov_deg: float = _FOV_DEG) -> np.ndarray:
    """Render world-space triangles [T, 3, 3] with base colours [T, 3] (0..1) to uint8 RGB [H, W, 3].

    Flat Lambert shading per face with a headlight slightly above-left of the camera, two-sided (normals' signs
    are not trusted), ambient 0.3.
    """
    tris = np.asarray(tris, np.float64).reshape(-1, 3, 3)
    colors = np.asarray(colors, np.float64).reshape(-1, 3)
    img = np.empty((height * width, 3), np.float64)
    img[:] = np.asarray(background, np.float64) / 255.0
    if len(tris) == 0:
        return (img.reshape(height, width, 3) * 255).astype(np.uint8)
    Rc = look_at(eye, target)
    cam = (tris - np.asarray(eye, np.float64)) @ Rc.T  # [T, 3, 3] camera frame, looking down -z
    depth = -cam[..., 2]
    # shading (camera frame)
    n = np.cross(cam[:, 1] - cam[:, 0], cam[:, 2] - cam[:, 0])
    nn = np.linalg.norm(n, axis=1)
    ok = nn > 1e-20
    n = n / np.maximum(nn, 1e-30)[:, None]
    light = np.array([-0.35, 0.45, 1.0])
    light /= np.linalg.norm(light)
    shade = 0.3 + 0.7 * np.abs(n @ light)
    rgb = np.clip(colors * shade[:, None], 0.0, 1.0)
    # projection
    near = 1e-4
    ok &= np.all(depth > near, axis=1)
    f = 0.5 * height / math.tan(math.radians(fov_deg) / 2)
    sx = width / 2 + f * cam[..., 0] / np.maximum(depth, near)
    sy = height / 2 - f * cam[..., 1] / np.maximum(depth, near)
    xmin = np.floor(sx.min(axis=1) - 0.5).astype(np.int64)
    xmax = np.ceil(sx.max(axis=1) - 0.5).astype(np.int64)
    ymin = np.floor(sy.min(axis=1) - 0.5).astype(np.int64)
    ymax = np.ceil(sy.max(axis=1) - 0.5).astype(np.int64)
    ok &= (xmax >= 0) & (ymax >= 0) & (xmin < width) & (ymin < height)
    xmin, ymin = np.maximum(xmin, 0), np.maximum(ymin, 0)
    xmax, ymax = np.minimum(xmax, width - 1), np.minimum(ymax, height - 1)
    area = (sx[:, 1] - sx[:, 0]) * (sy[:, 2] - sy[:, 0]) - (sx[:, 2] - sx[:, 0]) * (sy[:, 1] - sy[:, 0])
    ok &= np.abs(area) > 1e-12
    ext = np.maximum(xmax - xmin, ymax - ymin) + 1
    size_class = np.where(ok, np.ceil(np.log2(np.maximum(ext, 1))).astype(np.int64), -1)

    pix_all, dep_all, tri_all = [], [], []
    for c in np.unique(size_class[size_class >= 0]):
        s = 1 << int(c)
        ids = np.flatnonzero(size_class == c)
        oy, ox = np.divmod(np.arange(s * s), s)
        per = max(1, _FRAGMENT_CHUNK // (s * s))
        for start in range(0, len(ids), per):
            t = ids[start:start + per]
            px = xmin[t, None] + ox[None]
            py = ymin[t, None] + oy[None]
            inb = (px <= xmax[t, None]) & (py <= ymax[t, None])
            cx, cy = px + 0.5, py + 0.5
            x0, x1, x2 = (sx[t, k, None] for k in range(3))
            y0, y1, y2 = (sy[t, k, None] for k in range(3))
            a = area[t, None]
            w0 = ((x1 - cx) * (y2 - cy) - (x2 - cx) * (y1 - cy)) / a
            w1 = ((x2 - cx) * (y0 - cy) - (x0 - cx) * (y2 - cy)) / a
            w2 = 1.0 - w0 - w1
            inside = inb & (w0 >= -1e-9) & (w1 >= -1e-9) & (w2 >= -1e-9)
            zinv = w0 / depth[t, 0, None] + w1 / depth[t, 1, None] + w2 / depth[t, 2, None]
            r, q = np.nonzero(inside)
            pix_all.append(py[r, q] * width + px[r, q])
            dep_all.append(1.0 / zinv[r, q])
            tri_all.append(t[r])
    if pix_all:
        pix = np.concatenate(pix_all)
        dep = np.concatenate(dep_all)
        tri = np.concatenate(tri_all)
        order = np.lexsort((dep, pix))
        pix, tri = pix[order], tri[order]
        first = np.ones(len(pix), bool)
        first[1:] = pix[1:] != pix[:-1]
        img[pix[first]] = rgb[tri[first]]
    return np.round(img.reshape(height, width, 3) * 255).astype(np.uint8)


def _hand_triangles(hand, pose_row, link_meshes):
    R, t = grasp_link_frames(hand, pose_row)
    parts = [(v @ R[link].T + t[link])[f] for link, v, f in link_meshes]
    return np.concatenate(parts) if parts else np.zeros((0, 3, 3))


def _fit_camera(points, center, direction, margin=0.06):
    """(eye, target) looking along -direction so every point lands inside the view with a margin."""
    d = np.asarray(direction, np.float64)
    d /= np.linalg.norm(d)
    rot = look_at(center + d, center)  # rows: right, up, back
    local = (np.asarray(points, np.float64) - center) @ rot.T
    lo, hi = local[:, :2].min(axis=0), local[:, :2].max(axis=0)
    mid = 0.5 * (lo + hi)  # centre the picture on the points' screen extent
    target = center + mid[0] * rot[0] + mid[1] * rot[1]
    local[:, :2] -= mid
    tan = math.tan(math.radians(_FOV_DEG) / 2) * (1.0 - 2 * margin)
    dist = float(np.max(local[:, 2] + np.max(np.abs(local[:, :2]), axis=1) / tan))
    dist = max(dist, 1e-3 + float(np.max(local[:, 2])))
    return target + dist * d, target


def _view_direction(camera, hand_center, obj_center):
    if camera == "fixed":
        return np.array([1.0, -1.25, 0.9])
    # "side": look from 60 degrees around the vertical axis from the hand, 30 degrees up, so both show
    d = np.asarray(hand_center, np.float64) - obj_center
    az = math.atan2(d[1], d[0]) if np.hypot(d[0], d[1]) > 1e-9 else 0.0
    az += math.radians(60.0)
    el = math.radians(30.0)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def render_grasp(hand, obj, pose_row, size: int = 256, camera: str = "fixed", frame_points=None,
                 object_values=None, link_meshes=None) -> np.ndarray:
    """uint8 RGB [size, size, 3] of one grasp: object grey (or coloured by per-vertex contact values [V]),
    hand blue. frame_points: points [M, 3] the view must hold (default: this grasp's hand and the object)."""
    if camera not in ("fixed", "side"):
        raise VizInputError(f"camera must be 'fixed' or 'side', got {camera!r}")
    link_meshes = hand_link_meshes(hand) if link_meshes is None else link_meshes
    htris = _hand_triangles(hand, pose_row, link_meshes)
    v = np.asarray(obj.vertices, np.float64)
    f = np.asarray(obj.faces, np.int64)
    otris = v[f]
    if object_values is None:
        ocol = np.tile(np.asarray(OBJECT_RGB, np.float64) / 255.0, (len(f), 1))
    else:
        ocol = contact_colors(np.asarray(object_values)[f].mean(axis=1))
    hcol = np.tile(np.asarray(HAND_RGB, np.float64) / 255.0, (len(htris), 1))
    center = 0.5 * (np.asarray(obj.bbox_min) + np.asarray(obj.bbox_max))
    if frame_points is None:
        frame_points = np.concatenate([v, htris.reshape(-1, 3)])
    hc = htris.reshape(-1, 3).mean(axis=0) if len(htris) else center + [1, 0, 0]
    eye, target = _fit_camera(frame_points, center, _view_direction(camera, hc, center))
    s = int(size) * _SUPERSAMPLE
    img = rasterize(np.concatenate([otris, htris]), np.concatenate([ocol, hcol]), eye, target, s, s)
    img = img.reshape(size, _SUPERSAMPLE, size, _SUPERSAMPLE, 3).astype(np.float64).mean(axis=(1, 3))
    return np.round(img).astype(np.uint8)


def _font(px):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=px)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def render_grid(hand, obj, grasps, path, top=None, size: int = 256, camera: str = "fixed", contact_map=None,
                columns=None, progress=False) -> dict:
    """Write a PNG grid of the `top` best grasps (valid first, by energy), one `size` px tile each, captioned with
    the grasp's index in the file, its energy and validity (a caption strip above each picture). camera: "fixed" (the same view for every tile) or
    "side" (per tile, from beside the hand). contact_map: optional [N] / [B, N] / [K, N] object contact values.
    Returns {"path", "tiles", "indices", "width", "height"}."""
    from PIL import Image, ImageDraw

    size = int(size)
    if not 32 <= size <= 4096:
        raise VizInputError(f"--size must be between 32 and 4096 px, got {size}")
    if columns is not None and (isinstance(columns, bool) or not isinstance(columns, int) or columns < 1):
        raise VizInputError(f"--columns must be a whole number >= 1, got {columns!r}")
    if not str(path).lower().endswith(".png"):
        raise VizInputError(f"--out {path}: render writes a PNG; give a path ending in .png")
    if len(grasps) == 0:
        raise VizInputError("the grasp file holds no grasps")
    if len(grasps.dof_names) and tuple(grasps.dof_names) != tuple(hand.dof_names):
        raise VizInputError(f"the grasps are for hand '{grasps.hand_name}', not '{hand.name}'")
    sel = select_grasps(grasps, top)
    cmap = read_contact_map(contact_map, obj, len(grasps), sel)
    vvals = None if cmap is None else vertex_values(obj, cmap)
    link_meshes = hand_link_meshes(hand)
    v = np.asarray(obj.vertices, np.float64)
    frame = None
    if camera == "fixed":  # one framing for every tile, so sizes compare
        frame = np.concatenate([v] + [_hand_triangles(hand, grasps.pose[i], link_meshes).reshape(-1, 3) for i in sel])
    k = len(sel)
    cols = int(columns) if columns else int(math.ceil(math.sqrt(k)))
    rows = int(math.ceil(k / cols))
    font_px = max(10, size // 18)
    cap = font_px + 8  # caption strip above each picture
    grid = Image.new("RGB", (cols * size, rows * (size + cap)), BACKGROUND_RGB)
    draw = ImageDraw.Draw(grid)
    font = _font(font_px)
    bar = None
    if progress:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=k, desc="rendering", unit="grasp", file=sys.stderr, leave=False)
    try:
        for slot, i in enumerate(sel):
            tile = render_grasp(hand, obj, grasps.pose[i], size, camera, frame,
                                None if vvals is None else vvals[slot], link_meshes)
            x, y = (slot % cols) * size, (slot // cols) * (size + cap)
            grid.paste(Image.fromarray(tile), (x, y + cap))
            valid = None if grasps.valid is None else bool(grasps.valid[i])
            energy = "-" if grasps.energy is None else f"{float(grasps.energy[i]):.3g}"
            text = f"#{int(i)}  E {energy}  " + ({True: "valid", False: "invalid", None: ""}[valid])
            colour = {True: (20, 120, 40), False: (190, 30, 30), None: (40, 40, 40)}[valid]
            draw.text((x + 4, y + 3), text, fill=colour, font=font)
            draw.rectangle([x, y, x + size - 1, y + cap + size - 1], outline=(225, 225, 230))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()

    def write(tmp):
        grid.save(tmp, format="PNG")

    atomic_write(path, write)
    return {"path": str(path), "tiles": k, "indices": [int(i) for i in sel], "width": grid.width,
            "height": grid.height, "camera": camera}
