"""Hand and grasp geometry as trimesh scenes / GLB files, for people to look at."""

from __future__ import annotations

import numpy as np

from .io import atomic_write
from .hand_geometry import link_fk_numpy, shape_mesh
from .rotations import r6_to_matrix

__all__ = ["hand_mesh", "hand_scene_open_closed", "save_scene"]


def hand_mesh(hand, pose_row: np.ndarray, color=(90, 140, 220, 255)):
    """One trimesh of the hand's collision geometry at a grasp vector [9 + dof] (object frame)."""
    import trimesh

    desc = hand.description
    R, t = link_fk_numpy(desc, hand.dof_names, pose_row[9:], r6_to_matrix(pose_row[3:9]), pose_row[:3])
    parts = []
    for s in desc.shapes:
        v, f = shape_mesh(s)
        m = trimesh.Trimesh(v @ R[s.link].T + t[s.link], f, process=False)
        m.visual.face_colors = color
        parts.append(m)
    return trimesh.util.concatenate(parts)


def hand_scene_open_closed(hand):
    """A scene with the hand at its open pose (left, blue) and closed pose (right, orange)."""
    import trimesh

    ident = np.array([0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=np.float64)
    open_mesh = hand_mesh(hand, np.concatenate([ident, hand.open_q]))
    closed_mesh = hand_mesh(hand, np.concatenate([ident, hand.closed_q]), color=(230, 140, 60, 255))
    shift = 1.2 * float(np.max(open_mesh.extents))
    closed_mesh.apply_translation([shift, 0, 0])
    scene = trimesh.Scene()
    scene.add_geometry(open_mesh, node_name=f"{hand.name}_open")
    scene.add_geometry(closed_mesh, node_name=f"{hand.name}_closed")
    return scene


def save_scene(scene, path: str) -> None:
    """Write a scene (.glb, .gltf, .obj, .ply, .stl by extension) atomically."""
    ext = path.rsplit(".", 1)[-1].lower()

    def write(tmp):
        data = scene.export(file_type=ext)
        with open(tmp, "wb") as f:
            f.write(data if isinstance(data, bytes) else data.encode())

    atomic_write(path, write)
