"""Warp code only (@wp.func / @wp.kernel): kinematics, geometry queries, energies, barriers, contact maps, the scene
camera's ray cast (raycast.py).

No file I/O, no torch, no CLI. Kernels take inputs first, then `# outputs`; output parameters end in `_out`.
"""
