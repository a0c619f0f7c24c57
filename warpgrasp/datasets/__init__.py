"""Grasp datasets at scale: a documented shard + manifest format, safe (atomic, resumable) writes, Ray for many
machines, a lazy reader with checksum verification, and DexGraspNet / parquet exporters.

    import warpgrasp.datasets as wd
    summary = wd.generate("barrett,allegro", "meshes/", per_object=256, out="ds/")   # or use_ray=True
    ds = wd.open("ds/")                          # lazy: reads a shard when its arrays are used, checks sha256
    cols = ds.concat(hand="barrett")             # dict of concatenated arrays (+ object / task / seed columns)
    report = wd.verify("ds/")                    # every checksum, every task's shard
    wd.to_dexgraspnet(ds, hand="barrett")        # {object: [{"qpos": {...}, "scale": ..., ...}]}
    wd.to_parquet(ds, "grasps.parquet")          # needs pyarrow

Format: warpgrasp/datasets/format.py (module docstring) and README "Datasets".
"""

from .export import save_dexgraspnet, table_columns, to_arrow, to_dexgraspnet, to_parquet
from .format import (MANIFEST, SCHEMA_VERSION, Dataset, DatasetError, Shard, VerifyReport, open_dataset,
                     read_manifest, verify)
from .generate import generate, plan_tasks, run_task, task_seed

open = open_dataset  # noqa: A001 (warpgrasp.datasets.open(dir), as documented)

__all__ = ["open", "open_dataset", "verify", "generate", "plan_tasks", "run_task", "task_seed", "read_manifest",
           "Dataset", "Shard", "VerifyReport", "DatasetError", "SCHEMA_VERSION", "MANIFEST",
           "to_dexgraspnet", "save_dexgraspnet", "table_columns", "to_arrow", "to_parquet"]
