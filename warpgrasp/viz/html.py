"""A self-contained HTML grasp viewer: one file, no network, no third-party JavaScript.

The page embeds the geometry (base64 float32 / uint32 arrays inside a JSON script tag): the object mesh, the hand's
link meshes in their link frames, and per grasp the link frames (object frame), so K grasps cost K x L x 12 floats
rather than K hand meshes. A small WebGL 1 renderer (flat Lambert shading, two-sided headlight) draws it; where
WebGL is unavailable the page falls back to canvas 2D with painter's-algorithm z-sorting. `#gl=0` in the URL forces
the fallback, `#g=3` opens the 4th shown grasp.
"""

from __future__ import annotations

import base64
import html as _html
import json
import math

import numpy as np

from ..io import atomic_write
from .common import (HAND_RGB, OBJECT_RGB, VizInputError, contact_colors, grasp_link_frames, hand_link_meshes,
                     read_contact_map, read_report, select_grasps, vertex_values)

__all__ = ["build_page", "write_html", "page_data"]


def _b64(a, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _num(x, digits=6):
    if x is None:
        return None
    x = float(x)
    return round(x, digits) if math.isfinite(x) else None


def page_data(hand, obj, grasps, top=None, report=None, contact_map=None, live=False, stamp="") -> dict:
    """The JSON the page embeds (see module docstring)."""
    if len(grasps) == 0:
        raise VizInputError("the grasp file holds no grasps")
    if len(grasps.dof_names) and tuple(grasps.dof_names) != tuple(hand.dof_names):
        raise VizInputError(f"the grasps are for hand '{grasps.hand_name}', not '{hand.name}'")
    sel = select_grasps(grasps, top)
    summary, per = read_report(report, len(grasps))
    cmap = read_contact_map(contact_map, obj, len(grasps), sel)

    v = np.asarray(obj.vertices, np.float64)
    f = np.asarray(obj.faces, np.int64)
    center = 0.5 * (np.asarray(obj.bbox_min, np.float64) + np.asarray(obj.bbox_max, np.float64))
    meshes = hand_link_meshes(hand)
    links = [{"link": int(link), "name": hand.link_names[link], "pos": _b64(lv, "<f4"), "idx": _b64(lf, "<u4")}
             for link, lv, lf in meshes]
    shown = []
    radius = float(np.max(np.linalg.norm(v - center, axis=1)))
    for rank, i in enumerate(sel):
        R, t = grasp_link_frames(hand, grasps.pose[i])
        frames = np.concatenate([R.reshape(-1, 9), t], axis=1)
        for link, lv, _ in meshes:
            radius = max(radius, float(np.max(np.linalg.norm(lv @ R[link].T + t[link] - center, axis=1))))
        g = {"index": int(i), "rank": rank,
             "energy": None if grasps.energy is None else _num(grasps.energy[i]),
             "valid": None if grasps.valid is None else bool(grasps.valid[i]),
             "penetration_mm": None if grasps.penetration_mm is None else _num(grasps.penetration_mm[i], 4),
             "contact_count": None if grasps.contact_count is None else int(grasps.contact_count[i]),
             "terms": {k: _num(np.asarray(val)[i]) for k, val in grasps.terms.items()},
             "q": [_num(x, 5) for x in grasps.pose[i, 9:]],
             "frames": _b64(frames, "<f4"),
             "sim": None if per is None else per[i]}
        shown.append(g)
    data = {"title": f"{hand.name} on {obj.name}", "hand": {"name": hand.name, "dof_names": list(hand.dof_names),
                                                          "links": links, "color": [c / 255 for c in HAND_RGB]},
            "object": {"name": obj.name, "pos": _b64(v, "<f4"), "idx": _b64(f, "<u4"),
                       "color": [c / 255 for c in OBJECT_RGB], "center": [float(c) for c in center],
                       "radius": radius + 0.02 * obj.extent, "num_samples": int(obj.surface_count)},
            "grasps": shown, "num_in_file": len(grasps), "report": summary, "contact": None,
            "live": bool(live), "stamp": str(stamp)}
    if cmap is not None:
        pts, nrm = obj.numpy_surface()
        pts = np.asarray(pts, np.float64) + 0.004 * obj.extent * np.asarray(nrm, np.float64)  # above the surface
        vv = vertex_values(obj, cmap)
        keep = [np.flatnonzero(row > 0.02) for row in cmap]  # points only where there is contact
        data["contact"] = {"points": [_b64(pts[k], "<f4") for k in keep],
                           "normals": [_b64(np.asarray(nrm)[k], "<f4") for k in keep],
                           "point_rgb": [_b64(contact_colors(row[k]), "<f4") for row, k in zip(cmap, keep)],
                           "vertex_rgb": [_b64(contact_colors(row), "<f4") for row in vv],
                           "max": [_num(row.max(), 4) for row in cmap]}
    return data


def build_page(hand, obj, grasps, top=None, report=None, contact_map=None, live=False, stamp="") -> str:
    """The viewer page as one HTML string."""
    data = page_data(hand, obj, grasps, top, report, contact_map, live, stamp)
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return (_PAGE.replace("__TITLE__", _html.escape(f"warpgrasp: {data['title']}"))
            .replace("__DATA__", blob).replace("__SCRIPT__", _SCRIPT))


def write_html(hand, obj, grasps, path, top=None, report=None, contact_map=None) -> dict:
    """Write the self-contained viewer page for the `top` best grasps (valid first, by energy) to `path`.

    report: a ValidationReport, its to_dict(), or the JSON path `warpgrasp validate` wrote (per-grasp success and
    drift go in the panel). contact_map: per-object-sample values in [0, 1] aligned with obj.surface_points, an
    array or .npy path of shape [N], [B, N] (per grasp of the file) or [K, N] (per shown grasp).
    Returns {"path", "grasps", "indices", "bytes"}.
    """
    text = build_page(hand, obj, grasps, top, report, contact_map)
    raw = text.encode("utf-8")

    def write(tmp):
        with open(tmp, "wb") as fh:
            fh.write(raw)

    atomic_write(path, write)
    sel = select_grasps(grasps, top)
    return {"path": str(path), "grasps": len(sel), "indices": [int(i) for i in sel], "bytes": len(raw)}


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>__TITLE__</title>
<style>
html,body{margin:0;height:100%;overflow:hidden;background:#f4f5f7;color:#1d2330;
  font:13px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif}
#view{position:absolute;left:0;top:0;bottom:0;right:330px}
#c{display:block;width:100%;height:100%;cursor:grab;touch-action:none}
#c:active{cursor:grabbing}
#hint{position:absolute;left:10px;bottom:8px;color:#6b7280;font-size:12px;pointer-events:none}
#status{position:absolute;left:10px;top:8px;color:#6b7280;font-size:12px}
#panel{position:absolute;right:0;top:0;bottom:0;width:330px;box-sizing:border-box;overflow:auto;padding:12px 14px;
  background:#fff;border-left:1px solid #dde1e7}
h1{font-size:15px;margin:0 0 8px}
h2{font-size:12px;text-transform:uppercase;letter-spacing:.05em;color:#6b7280;margin:14px 0 4px}
.nav{display:flex;gap:6px;align-items:center;margin-bottom:8px}
.nav span{flex:1;text-align:center;font-variant-numeric:tabular-nums}
button{font:inherit;padding:3px 9px;border:1px solid #c9ced6;border-radius:5px;background:#f7f8fa;cursor:pointer}
button:hover{background:#eceff3}
button.on{background:#dbe7fb;border-color:#8fb0e8}
table{border-collapse:collapse;width:100%;font-variant-numeric:tabular-nums}
td{padding:1px 4px;border-bottom:1px solid #f0f1f4}
td:last-child{text-align:right}
.ok{color:#15803d;font-weight:600}.bad{color:#b91c1c;font-weight:600}.dim{color:#6b7280}
#list tr{cursor:pointer}#list tr.cur{background:#e8f0fd}
#list td{text-align:right}#list td:first-child{text-align:left}
details summary{cursor:pointer;color:#374151}
.legend{height:10px;border-radius:3px;background:linear-gradient(90deg,#b0b0b0,#f59628,#d7191c);margin:3px 0}
</style></head>
<body>
<div id="view"><canvas id="c"></canvas><div id="status"></div>
<div id="hint">drag: orbit &middot; right-drag / shift-drag: pan &middot; wheel: zoom &middot; &larr; &rarr;: grasp &middot;
a: all &middot; <span id="chint">c: contacts &middot; </span>r: reset view</div></div>
<div id="panel">
<h1 id="title"></h1>
<div class="nav"><button id="prev" title="previous (left arrow)">&#9664;</button><span id="pos"></span>
<button id="next" title="next (right arrow)">&#9654;</button><button id="all" title="overlay all (a)">all</button>
<button id="cmap" title="contact map (c)">contacts</button></div>
<div id="info"></div>
<h2>Shown grasps</h2>
<table id="list"></table>
</div>
<script id="wg-data" type="application/json">__DATA__</script>
<script>__SCRIPT__</script>
</body></html>
"""

_SCRIPT = r"""
"use strict";
(function () {
const D = JSON.parse(document.getElementById("wg-data").textContent);
const canvas = document.getElementById("c");
const BG = [0xf4 / 255, 0xf5 / 255, 0xf7 / 255];
const LIGHT = norm3([-0.35, 0.45, 1.0]);
const OTHER_RGB = [0.70, 0.76, 0.86];

function b64(s, T) {
  const bin = atob(s), u8 = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) u8[i] = bin.charCodeAt(i);
  return new T(u8.buffer);
}
function norm3(v) { const l = Math.hypot(v[0], v[1], v[2]) || 1; return [v[0] / l, v[1] / l, v[2] / l]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function fmt(x, d) { return (x === null || x === undefined) ? "&ndash;" : Number(x).toFixed(d === undefined ? 4 : d); }
function esc(s) { return String(s).replace(/[&<>"]/g, c => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c])); }

// ---- meshes: indexed -> flat (one normal per face), kept on the CPU for the 2D fallback too ----
function flatMesh(pos, idx) {
  const F = idx.length / 3, P = new Float32Array(F * 9), N = new Float32Array(F * 9);
  for (let f = 0; f < F; f++) {
    const a = idx[3 * f], b = idx[3 * f + 1], c = idx[3 * f + 2];
    const A = [pos[3 * a], pos[3 * a + 1], pos[3 * a + 2]], B = [pos[3 * b], pos[3 * b + 1], pos[3 * b + 2]],
          C = [pos[3 * c], pos[3 * c + 1], pos[3 * c + 2]];
    const n = norm3(cross(sub(B, A), sub(C, A)));
    for (let k = 0; k < 3; k++) {
      const v = k === 0 ? A : (k === 1 ? B : C);
      P.set(v, 9 * f + 3 * k); N.set(n, 9 * f + 3 * k);
    }
  }
  return {P: P, N: N, idx: idx, count: F * 3};
}
function solidColors(n, rgb) { const C = new Float32Array(n * 3); for (let i = 0; i < n; i++) C.set(rgb, 3 * i); return C; }
function meshColors(m, rgb) {  // cached solid colours of a mesh
  m.cc = m.cc || {};
  const k = rgb.join(",");
  if (!m.cc[k]) m.cc[k] = solidColors(m.count, rgb);
  return m.cc[k];
}
function vertexColors(idx, vrgb) {  // per-vertex colours -> flat-mesh colours
  const C = new Float32Array(idx.length * 3);
  for (let i = 0; i < idx.length; i++) { const v = idx[i]; C[3 * i] = vrgb[3 * v]; C[3 * i + 1] = vrgb[3 * v + 1]; C[3 * i + 2] = vrgb[3 * v + 2]; }
  return C;
}

const objPos = b64(D.object.pos, Float32Array), objIdx = b64(D.object.idx, Uint32Array);
const objMesh = flatMesh(objPos, objIdx);
const objGrey = solidColors(objMesh.count, D.object.color);
const links = D.hand.links.map(l => Object.assign(flatMesh(b64(l.pos, Float32Array), b64(l.idx, Uint32Array)), {link: l.link}));
const grasps = D.grasps.map(g => Object.assign({}, g, {F: b64(g.frames, Float32Array)}));
const contact = D.contact ? {
  points: D.contact.points.map(s => b64(s, Float32Array)), normals: D.contact.normals.map(s => b64(s, Float32Array)),
  prgb: D.contact.point_rgb.map(s => b64(s, Float32Array)),
  vrgb: D.contact.vertex_rgb.map(s => vertexColors(objIdx, b64(s, Float32Array)))
} : null;

// ---- state ----
const params = new URLSearchParams(location.hash.slice(1));
const S = {cur: Math.min(Math.max(parseInt(params.get("g") || "0", 10) || 0, 0), grasps.length - 1),
  all: false, showContact: !!contact, az: 0, el: 0, dist: 1, target: [0, 0, 0], dirty: true, draws: 0};
function resetView() {
  S.az = -0.9; S.el = 0.45; S.target = D.object.center.slice();
  const aspect = Math.max(canvas.clientWidth, 1) / Math.max(canvas.clientHeight, 1);
  const half = Math.min(20 * Math.PI / 180, Math.atan(Math.tan(20 * Math.PI / 180) * aspect));
  S.dist = D.object.radius / Math.sin(half) * 1.02; S.dirty = true;
}
resetView();

// ---- matrices (column-major, WebGL convention) ----
function eye() {
  const ce = Math.cos(S.el);
  return [S.target[0] + S.dist * ce * Math.cos(S.az), S.target[1] + S.dist * ce * Math.sin(S.az), S.target[2] + S.dist * Math.sin(S.el)];
}
function camBasis() {  // rows: right, up, back
  const e = eye(), back = norm3(sub(e, S.target));
  let right = cross([0, 0, 1], back);
  if (Math.hypot(right[0], right[1], right[2]) < 1e-9) right = [1, 0, 0];
  right = norm3(right);
  return {e: e, r: right, u: cross(back, right), b: back};
}
function viewMatrix(cb) {
  const r = cb.r, u = cb.u, b = cb.b, e = cb.e;
  return new Float32Array([r[0], u[0], b[0], 0, r[1], u[1], b[1], 0, r[2], u[2], b[2], 0,
    -dot(r, e), -dot(u, e), -dot(b, e), 1]);
}
function projMatrix(aspect) {
  const f = 1 / Math.tan(20 * Math.PI / 180), n = S.dist * 0.01, fa = S.dist * 20;
  return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (fa + n) / (n - fa), -1, 0, 0, 2 * fa * n / (n - fa), 0]);
}
function linkMatrix(F, link) {  // frames: R row-major (9) then t (3) per link
  const o = 12 * link;
  return new Float32Array([F[o], F[o + 3], F[o + 6], 0, F[o + 1], F[o + 4], F[o + 7], 0, F[o + 2], F[o + 5], F[o + 8], 0,
    F[o + 9], F[o + 10], F[o + 11], 1]);
}
const IDENT = new Float32Array([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);

// what to draw: [{mesh, model, colors}] plus optional points
function drawList() {
  const items = [];
  const ocol = (contact && S.showContact) ? contact.vrgb[S.cur] : objGrey;
  items.push({m: objMesh, M: IDENT, C: ocol, key: "obj" + ((contact && S.showContact) ? S.cur : "")});
  const order = [];
  if (S.all) for (let i = 0; i < grasps.length; i++) if (i !== S.cur) order.push(i);
  order.push(S.cur);
  for (const gi of order) {
    const rgb = gi === S.cur ? D.hand.color : OTHER_RGB;
    for (const l of links) items.push({m: l, M: linkMatrix(grasps[gi].F, l.link), C: null, rgb: rgb});
  }
  return items;
}

// ---- WebGL renderer ----
function makeGL() {
  if (params.get("gl") === "0") return null;
  let gl = null;
  try { gl = canvas.getContext("webgl", {antialias: true, preserveDrawingBuffer: true}) || canvas.getContext("experimental-webgl"); }
  catch (e) { gl = null; }
  if (!gl) return null;
  const vs = "attribute vec3 aP; attribute vec3 aN; attribute vec3 aC; uniform mat4 uM; uniform mat4 uV; uniform mat4 uP;" +
    "uniform mat3 uNM; uniform float uPS; varying vec3 vN; varying vec3 vC;" +
    "void main(){ vN = uNM * aN; vC = aC; gl_Position = uP * uV * uM * vec4(aP, 1.0); gl_PointSize = uPS; }";
  const fs = "precision mediump float; varying vec3 vN; varying vec3 vC; uniform float uLit; uniform vec3 uL;" +
    "void main(){ float s = 1.0; if (uLit > 0.5) { s = 0.3 + 0.7 * abs(dot(normalize(vN), uL)); }" +
    " gl_FragColor = vec4(vC * s, 1.0); }";
  function sh(type, src) {
    const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error("shader: " + gl.getShaderInfoLog(s));
    return s;
  }
  let prog;
  try {
    prog = gl.createProgram();
    gl.attachShader(prog, sh(gl.VERTEX_SHADER, vs)); gl.attachShader(prog, sh(gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error("link: " + gl.getProgramInfoLog(prog));
  } catch (e) { console.warn("warpgrasp viewer: WebGL setup failed (" + e.message + "), using canvas 2D"); return null; }
  gl.useProgram(prog);
  const A = {P: gl.getAttribLocation(prog, "aP"), N: gl.getAttribLocation(prog, "aN"), C: gl.getAttribLocation(prog, "aC")};
  const U = {};
  for (const n of ["uM", "uV", "uP", "uNM", "uPS", "uLit", "uL"]) U[n] = gl.getUniformLocation(prog, n);
  const buffers = new Map();
  function buf(key, data) {
    let b = buffers.get(key);
    if (!b) { b = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, b); gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW); buffers.set(key, b); }
    return b;
  }
  function attr(loc, b) { gl.bindBuffer(gl.ARRAY_BUFFER, b); gl.enableVertexAttribArray(loc); gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0); }
  gl.enable(gl.DEPTH_TEST);
  return {
    name: "webgl",
    draw: function () {
      const w = canvas.width, h = canvas.height;
      gl.viewport(0, 0, w, h);
      gl.clearColor(BG[0], BG[1], BG[2], 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      const cb = camBasis(), V = viewMatrix(cb);
      gl.uniformMatrix4fv(U.uV, false, V); gl.uniformMatrix4fv(U.uP, false, projMatrix(w / Math.max(h, 1)));
      gl.uniform3fv(U.uL, new Float32Array(LIGHT)); gl.uniform1f(U.uLit, 1); gl.uniform1f(U.uPS, 1);
      for (const it of drawList()) {
        const M = it.M;
        const NM = new Float32Array(9);  // normal matrix = view3 * model3 (rigid)
        for (let c = 0; c < 3; c++) for (let r = 0; r < 3; r++) {
          let s = 0; for (let k = 0; k < 3; k++) s += V[4 * k + r] * M[4 * c + k];
          NM[3 * c + r] = s;
        }
        gl.uniformMatrix4fv(U.uM, false, M); gl.uniformMatrix3fv(U.uNM, false, NM);
        attr(A.P, buf(it.m, it.m.P)); attr(A.N, buf(it.m.N, it.m.N));
        const C = it.C || meshColors(it.m, it.rgb);
        attr(A.C, buf(C, C));
        gl.drawArrays(gl.TRIANGLES, 0, it.m.count);
      }
      if (contact && S.showContact) {
        gl.uniform1f(U.uLit, 0); gl.uniform1f(U.uPS, Math.max(2, Math.round(2 * (window.devicePixelRatio || 1))));
        gl.uniformMatrix4fv(U.uM, false, IDENT);
        const Pp = contact.points[S.cur], Nn = contact.normals[S.cur], Cc = contact.prgb[S.cur];
        if (Pp.length) {
          attr(A.P, buf(Pp, Pp)); attr(A.N, buf(Nn, Nn)); attr(A.C, buf(Cc, Cc));
          gl.drawArrays(gl.POINTS, 0, Pp.length / 3);
        }
      }
    }
  };
}

// ---- canvas 2D fallback: transform on the CPU, sort faces far to near, fill ----
function make2D() {
  const ctx = canvas.getContext("2d");
  return {
    name: "canvas2d",
    draw: function () {
      const w = canvas.width, h = canvas.height, cb = camBasis();
      ctx.fillStyle = "rgb(" + BG.map(c => Math.round(255 * c)).join(",") + ")"; ctx.fillRect(0, 0, w, h);
      const f = 0.5 * h / Math.tan(20 * Math.PI / 180);
      const tris = [];
      for (const it of drawList()) {
        const M = it.M, P = it.m.P;
        const n = it.m.count;
        const X = new Float32Array(n * 3);
        for (let i = 0; i < n; i++) {
          const x = P[3 * i], y = P[3 * i + 1], z = P[3 * i + 2];
          const wx = M[0] * x + M[4] * y + M[8] * z + M[12] - cb.e[0];
          const wy = M[1] * x + M[5] * y + M[9] * z + M[13] - cb.e[1];
          const wz = M[2] * x + M[6] * y + M[10] * z + M[14] - cb.e[2];
          X[3 * i] = cb.r[0] * wx + cb.r[1] * wy + cb.r[2] * wz;
          X[3 * i + 1] = cb.u[0] * wx + cb.u[1] * wy + cb.u[2] * wz;
          X[3 * i + 2] = -(cb.b[0] * wx + cb.b[1] * wy + cb.b[2] * wz);  // depth, > 0 in front
        }
        for (let t = 0; t < n / 3; t++) {
          const o = 9 * t;
          if (X[o + 2] < 1e-6 || X[o + 5] < 1e-6 || X[o + 8] < 1e-6) continue;
          const a = [X[o], X[o + 1], X[o + 2]], b = [X[o + 3], X[o + 4], X[o + 5]], c = [X[o + 6], X[o + 7], X[o + 8]];
          const nn = norm3(cross(sub(b, a), sub(c, a)));
          const s = 0.3 + 0.7 * Math.abs(nn[0] * LIGHT[0] + nn[1] * LIGHT[1] - nn[2] * LIGHT[2]);
          const rgb = it.C ? [it.C[o], it.C[o + 1], it.C[o + 2]] : it.rgb;
          tris.push({z: a[2] + b[2] + c[2], p: [a, b, c], col: "rgb(" + rgb.map(v => Math.round(255 * Math.min(1, v * s))).join(",") + ")"});
        }
      }
      tris.sort((p, q) => q.z - p.z);
      for (const t of tris) {
        ctx.beginPath();
        for (let k = 0; k < 3; k++) {
          const v = t.p[k], sx = w / 2 + f * v[0] / v[2], sy = h / 2 - f * v[1] / v[2];
          if (k === 0) ctx.moveTo(sx, sy); else ctx.lineTo(sx, sy);
        }
        ctx.closePath(); ctx.fillStyle = t.col; ctx.strokeStyle = t.col; ctx.lineWidth = 0.6; ctx.fill(); ctx.stroke();
      }
      if (contact && S.showContact) {  // points facing the camera, on top
        const Pp = contact.points[S.cur], Nn = contact.normals[S.cur], C = contact.prgb[S.cur], r = Math.max(1.5, (window.devicePixelRatio || 1) * 1.2);
        for (let i = 0; i < Pp.length / 3; i++) {
          const p = [Pp[3 * i], Pp[3 * i + 1], Pp[3 * i + 2]], d = sub(p, cb.e);
          if (dot(d, [Nn[3 * i], Nn[3 * i + 1], Nn[3 * i + 2]]) > 0) continue;
          const x = dot(cb.r, d), y = dot(cb.u, d), z = -dot(cb.b, d);
          if (z < 1e-6) continue;
          ctx.fillStyle = "rgb(" + [C[3 * i], C[3 * i + 1], C[3 * i + 2]].map(v => Math.round(255 * v)).join(",") + ")";
          ctx.fillRect(w / 2 + f * x / z - r, h / 2 - f * y / z - r, 2 * r, 2 * r);
        }
      }
    }
  };
}

const R = makeGL() || make2D();
window.__warpgrasp = {renderer: R.name, state: S, data: D};
console.info("warpgrasp viewer: " + R.name + ", " + grasps.length + " grasps");
document.getElementById("status").textContent = R.name === "webgl" ? "" : "canvas 2D (no WebGL)";

function resize() {
  const dpr = window.devicePixelRatio || 1, w = Math.max(1, Math.round(canvas.clientWidth * dpr)), h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) {
    canvas.width = w; canvas.height = h; S.dirty = true;
    if (!S.moved) resetView();  // keep the whole scene framed until the user moves the camera
  }
}
function frame() {
  resize();
  if (S.dirty) { S.dirty = false; R.draw(); S.draws++; }
  requestAnimationFrame(frame);
}

// ---- panel ----
function panel() {
  const g = grasps[S.cur];
  document.getElementById("title").textContent = D.title;
  document.getElementById("pos").textContent = (S.cur + 1) + " / " + grasps.length + "  (#" + g.index + ")";
  document.getElementById("all").classList.toggle("on", S.all);
  const cm = document.getElementById("cmap");
  cm.style.display = contact ? "" : "none"; cm.classList.toggle("on", S.showContact);
  document.getElementById("chint").style.display = contact ? "" : "none";
  let h = "";
  if (D.report) {
    const r = D.report;
    h += "<h2>Simulation (all " + (r.num_grasps === undefined ? "" : r.num_grasps) + " grasps)</h2><table>" +
      "<tr><td>hold</td><td>" + (r.num_success === undefined ? "&ndash;" : r.num_success + " / " + r.num_grasps) +
      (r.success_rate === undefined || r.success_rate === null ? "" : " (" + (100 * r.success_rate).toFixed(1) + "%)") + "</td></tr>" +
      (r.backend ? "<tr><td>backend</td><td>" + esc(r.backend) + "</td></tr>" : "") + "</table>";
  }
  h += "<h2>Grasp #" + g.index + " (rank " + (g.rank + 1) + " of " + D.num_in_file + " in the file)</h2><table>";
  h += "<tr><td>planner check</td><td>" + (g.valid === null ? "&ndash;" : (g.valid ? '<span class="ok">valid</span>' : '<span class="bad">invalid</span>')) + "</td></tr>";
  h += "<tr><td>energy</td><td>" + fmt(g.energy) + "</td></tr>";
  h += "<tr><td>penetration</td><td>" + fmt(g.penetration_mm, 2) + " mm</td></tr>";
  h += "<tr><td>contacts</td><td>" + (g.contact_count === null ? "&ndash;" : g.contact_count) + "</td></tr>";
  if (g.sim) {
    h += "<tr><td>simulation</td><td>" + (g.sim.success ? '<span class="ok">holds</span>' : '<span class="bad">slips</span>') + "</td></tr>";
    h += "<tr><td>max drift</td><td>" + fmt(g.sim.max_drift_mm, 2) + " mm</td></tr>";
    h += "<tr><td>max rotation</td><td>" + fmt(g.sim.max_rotation_deg, 2) + "&deg;</td></tr>";
    h += "<tr><td>settle drift</td><td>" + fmt(g.sim.settle_drift_mm, 2) + " mm</td></tr>";
  }
  if (contact) h += "<tr><td>contact map max</td><td>" + fmt(D.contact.max[S.cur], 3) + "</td></tr>";
  h += "</table>";
  if (contact) h += '<div class="legend"></div><div class="dim" style="display:flex;justify-content:space-between"><span>0</span><span>contact</span><span>1</span></div>';
  const names = Object.keys(g.terms);
  if (names.length) {
    h += "<h2>Energy terms</h2><table>";
    for (const n of names) h += "<tr><td>" + esc(n) + "</td><td>" + fmt(g.terms[n]) + "</td></tr>";
    h += "</table>";
  }
  h += "<details><summary>joints (" + g.q.length + ")</summary><table>";
  for (let i = 0; i < g.q.length; i++) h += "<tr><td>" + esc(D.hand.dof_names[i]) + "</td><td>" + fmt(g.q[i], 3) + "</td></tr>";
  h += "</table></details>";
  document.getElementById("info").innerHTML = h;
  let l = "<tr class='dim'><td>#</td><td>energy</td><td>check</td>" + (D.report ? "<td>sim</td>" : "") + "</tr>";
  grasps.forEach((q, i) => {
    l += "<tr data-i='" + i + "'" + (i === S.cur ? " class='cur'" : "") + "><td>" + q.index + "</td><td>" + fmt(q.energy, 3) + "</td><td>" +
      (q.valid === null ? "&ndash;" : (q.valid ? "<span class='ok'>&#10003;</span>" : "<span class='bad'>&#10007;</span>")) + "</td>" +
      (D.report ? "<td>" + (q.sim ? (q.sim.success ? "<span class='ok'>holds</span>" : "<span class='bad'>slips</span>") : "&ndash;") + "</td>" : "") + "</tr>";
  });
  document.getElementById("list").innerHTML = l;
}
function go(i) {
  S.cur = (i + grasps.length) % grasps.length; S.dirty = true; panel();
  history.replaceState(null, "", "#" + (params.get("gl") === "0" ? "gl=0&" : "") + "g=" + S.cur);
}
document.getElementById("prev").onclick = () => go(S.cur - 1);
document.getElementById("next").onclick = () => go(S.cur + 1);
document.getElementById("all").onclick = () => { S.all = !S.all; S.dirty = true; panel(); };
document.getElementById("cmap").onclick = () => { S.showContact = !S.showContact; S.dirty = true; panel(); };
document.getElementById("list").onclick = (e) => { const tr = e.target.closest("tr[data-i]"); if (tr) go(parseInt(tr.dataset.i, 10)); };
window.addEventListener("keydown", (e) => {
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  const k = e.key;
  if (k === "ArrowRight" || k === "n" || k === "j" || k === " ") go(S.cur + 1);
  else if (k === "ArrowLeft" || k === "p" || k === "k") go(S.cur - 1);
  else if (k === "Home") go(0);
  else if (k === "End") go(grasps.length - 1);
  else if (k === "a") { S.all = !S.all; S.dirty = true; panel(); }
  else if (k === "c" && contact) { S.showContact = !S.showContact; S.dirty = true; panel(); }
  else if (k === "r") { S.moved = false; resetView(); }
  else return;
  e.preventDefault();
});

// ---- mouse: orbit, pan, zoom ----
let drag = null;
canvas.addEventListener("contextmenu", (e) => e.preventDefault());
canvas.addEventListener("pointerdown", (e) => {
  drag = {x: e.clientX, y: e.clientY, pan: e.button === 2 || e.button === 1 || e.shiftKey}; S.moved = true;
  canvas.setPointerCapture(e.pointerId);
});
canvas.addEventListener("pointermove", (e) => {
  if (!drag) return;
  const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
  drag.x = e.clientX; drag.y = e.clientY;
  if (drag.pan) {
    const cb = camBasis(), s = S.dist * 2 * Math.tan(20 * Math.PI / 180) / Math.max(canvas.clientHeight, 1);
    for (let k = 0; k < 3; k++) S.target[k] += (-dx * cb.r[k] + dy * cb.u[k]) * s;
  } else {
    S.az -= dx * 0.008;
    S.el = Math.max(-1.55, Math.min(1.55, S.el + dy * 0.008));
  }
  S.dirty = true;
});
canvas.addEventListener("pointerup", () => { drag = null; });
canvas.addEventListener("pointercancel", () => { drag = null; });
canvas.addEventListener("wheel", (e) => {
  e.preventDefault(); S.moved = true;
  S.dist *= Math.exp(Math.max(-100, Math.min(100, e.deltaY)) * 0.0015); S.dirty = true;
}, {passive: false});

// ---- live mode (warpgrasp show --serve): reload when the files change ----
if (D.live && location.protocol.indexOf("http") === 0) {
  const st = document.getElementById("status");
  setInterval(() => {
    fetch("stamp", {cache: "no-store"}).then(r => r.text()).then(t => {
      if (t && t !== D.stamp) location.reload();
      st.textContent = "live";
    }).catch(() => { st.textContent = "live: server stopped"; });
  }, 1500);
}

panel();
requestAnimationFrame(frame);
})();
"""
