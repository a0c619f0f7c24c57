"""Applications: synthetic segmented scenes, mask-conditioned planning in them, refinement of coarse grasps.

    cloud = make_scene(["005_tomato_soup_can", "010_potted_meat_can", "061_foam_brick"], seed=0)
    grasps = plan_in_scene(hand, cloud.points, cloud.normals, cloud.labels, target=1, num_grasps=32)
    better = refine(hand, obj, coarse_grasps, steps=13)
"""

from .synthetic import SceneCloud, load_cloud, make_scene, save_cloud
from .plan_scene import plan_in_scene, scene_check, fit_table_plane
from .refine import refine

__all__ = ["SceneCloud", "make_scene", "load_cloud", "save_cloud", "plan_in_scene", "scene_check",
           "fit_table_plane", "refine"]
