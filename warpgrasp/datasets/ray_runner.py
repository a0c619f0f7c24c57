"""Run dataset tasks on Ray (one machine or a cluster of any size).

Each task is a `ray.remote` call of the task function the caller passes (`generate` passes its `run_task`, the
function the serial path runs), with a resource request:
num_gpus=1 when the cluster has GPUs (the worker then plans and simulates on "cuda:0", the GPU Ray assigned to it)
and --device is not cpu, else num_cpus=1. Failed tasks are retried (max_retries, application errors included);
a task that still fails is recorded in the manifest's `failed` map and the others go on.

Workers write their shards straight into the output directory, so on several machines it must be a shared
filesystem (NFS, Lustre, a mounted bucket) at the same path; the driver alone writes the manifest, as results come
back. warpgrasp (same version) must be importable on every node; from a source checkout the driver adds the
checkout to the workers' PYTHONPATH. At most a few tasks per worker slot are in flight at a time, so datasets of
any number of tasks keep the driver's memory flat.
"""

from __future__ import annotations

import os
import site
import sys

from .format import DatasetError

__all__ = ["require_ray", "run_ray"]


def require_ray():
    try:
        import ray  # noqa: F401
    except ImportError as e:
        raise DatasetError("--ray needs Ray, which is not installed: pip install 'ray>=2.9' (an optional extra; "
                           "without --ray the same tasks run serially)") from e
    return ray


def _runtime_env() -> dict | None:
    """PYTHONPATH for workers when warpgrasp runs from a source checkout (not installed in site-packages)."""
    import warpgrasp

    parent = os.path.dirname(os.path.dirname(os.path.abspath(warpgrasp.__file__)))
    installed = {os.path.abspath(p) for p in site.getsitepackages() + [site.getusersitepackages()]}
    if parent in installed:
        return None
    paths = [parent] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return {"env_vars": {"PYTHONPATH": os.pathsep.join(dict.fromkeys(paths))}}


def run_ray(task_fn, tasks, settings, root, on_done, on_fail, address=None, max_retries=3, device=None,
            max_in_flight: int | None = None) -> None:
    """Run task_fn(task, settings, root, device) -> result dict for every task as Ray tasks.

    task_fn must be importable by name on the workers (a module-level function, as `generate.run_task`); its result
    has result["entry"]["file"], the shard it wrote under root. on_done(task, result) / on_fail(task, message) are
    called on the driver as tasks finish.
    """
    if not callable(task_fn):
        raise DatasetError(f"run_ray needs the task function first, got {type(task_fn).__name__}")
    ray = require_ray()
    started = False
    env = _runtime_env()
    if not ray.is_initialized():
        kw = {"include_dashboard": False, "log_to_driver": False}
        if env:
            kw["runtime_env"] = env
        ray.init(address=address, **kw)
        started = True
        env = None  # the job's runtime env already carries it
    try:
        res = ray.cluster_resources()
        gpus = float(res.get("GPU", 0))
        use_gpu = gpus > 0 and not (device or "").startswith("cpu")
        if use_gpu:
            opts = {"num_gpus": 1, "num_cpus": 1}
            worker_device, slots = "cuda:0", int(gpus)
        else:
            opts = {"num_cpus": 1, "num_gpus": 0}
            worker_device, slots = "cpu", max(1, int(res.get("CPU", 1)))
        s = dict(settings)
        if not use_gpu:
            s["sim_threads"] = 1  # one CPU per task: MuJoCo on one thread
        remote = ray.remote(task_fn).options(max_retries=int(max_retries), retry_exceptions=True, **opts,
                                             **({"runtime_env": env} if env else {}))
        window = int(max_in_flight or max(4, 2 * slots))
        queue = list(tasks)
        in_flight: dict = {}
        try:
            while queue or in_flight:
                while queue and len(in_flight) < window:
                    t = queue.pop(0)
                    in_flight[remote.remote(t, s, root, worker_device)] = t
                ready, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in ready:
                    t = in_flight.pop(ref)
                    try:
                        result = ray.get(ref)
                    except KeyboardInterrupt:
                        raise
                    except Exception as e:  # noqa: BLE001 (after the retries)
                        on_fail(t, _first_line(e))
                        continue
                    path = os.path.join(root, result["entry"]["file"])
                    if not os.path.isfile(path):
                        on_fail(t, f"the worker wrote {result['entry']['file']} where the driver cannot see it: "
                                   f"--out must be a shared filesystem at the same path on every node")
                        continue
                    on_done(t, result)
        except KeyboardInterrupt:
            for ref in in_flight:
                try:
                    ray.cancel(ref)
                except Exception:  # noqa: BLE001
                    pass
            raise
    finally:
        if started:
            ray.shutdown()


def _first_line(e) -> str:
    text = str(e).strip().splitlines()
    # RayTaskError text: header line, traceback, then the cause last
    last = [ln for ln in text if ln.strip()][-1] if text else type(e).__name__
    return f"{type(e).__name__}: {last}"[:500]


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use `warpgrasp dataset --ray`")
