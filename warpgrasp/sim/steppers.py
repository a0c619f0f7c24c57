"""Stepping the scene: MuJoCo C over worker threads, and mujoco_warp worlds with CUDA graphs.

`map_threads(fn, n, threads)` runs fn(i) for i < n on MuJoCo C (mj_step releases the GIL), one MjData per thread
(`thread_data(scene)`); `warp_stepper(scene, worlds)` is the scene's mujoco_warp stepper of that many worlds.
"""

from __future__ import annotations

import os
import threading
import warnings

__all__ = ["WarpStepper", "warp_stepper", "map_threads", "thread_data", "thread_count"]

_local = threading.local()


def thread_count(opt, n: int) -> int:
    """Threads for n grasps: SimOptions.threads, 0 = every CPU."""
    return max(1, min(int(opt.threads or (os.cpu_count() or 1)), max(1, n)))


def thread_data(scene):
    """This thread's mujoco.MjData of the scene's model (made once per thread and model)."""
    import mujoco

    cache = getattr(_local, "data", None)
    if cache is None:
        cache = _local.data = {}
    d = cache.get(id(scene.mj_model))
    if d is None or d[0] is not scene.mj_model:
        d = cache[id(scene.mj_model)] = (scene.mj_model, mujoco.MjData(scene.mj_model))
    return d[1]


def map_threads(fn, n: int, threads: int, bar=None) -> None:
    """fn(i) for every i < n, on `threads` threads (in order on one)."""
    if threads <= 1:
        for i in range(n):
            fn(i)
            if bar is not None:
                bar.update(1)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(threads) as ex:
        for _ in ex.map(fn, range(n)):
            if bar is not None:
                bar.update(1)


class WarpStepper:
    """mujoco_warp data of `worlds` worlds for a scene's model; `steps(n)` advances all worlds n steps (on CUDA a
    captured graph of `block` steps plus an optional per-block callback's launches, replayed).

    m / d: mujoco_warp Model / Data; d.qpos [W, nq], d.ctrl [W, nu], d.xfrc_applied [W, nbody] are the inputs a
    caller writes between calls. A captured graph keeps the addresses its launches were recorded with, so every
    array an `after` callback touches must live as long as the stepper: take it from `buffer(name, shape)`, never
    a fresh array per validate / relax call (the graph, replayed by a later call, would write the old one)."""

    def __init__(self, scene, worlds: int):
        import mujoco_warp as mjw
        import warp as wp

        self.scene, self.wp, self.mjw = scene, wp, mjw
        self.worlds = int(worlds)
        self.cuda = wp.get_device(scene.device).is_cuda
        self.m = scene.mjw_model
        mjm = scene.mj_model
        ncon = max(64, 8 * scene.hand_shape_count * min(len(scene.parts), 4))
        with wp.ScopedDevice(scene.device), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.d = mjw.make_data(mjm, nworld=self.worlds, nconmax=ncon, njmax=6 * ncon)
        self.graphs = {}
        self.buffers = {}

    def buffer(self, name: str, shape, dtype=float):
        """A device array of the stepper, made once per name (the same array on every call: graphs hold it)."""
        wp = self.wp
        shape = tuple(int(n) for n in (shape if isinstance(shape, (tuple, list)) else (shape,)))
        old = self.buffers.get(name)
        if old is not None and old[0] == (shape, dtype):
            return old[1]
        if old is not None:  # graphs recorded with the old array would write it: record them again
            self.graphs.clear()
        a = wp.zeros(shape, dtype=dtype, device=self.scene.device)
        self.buffers[name] = ((shape, dtype), a)
        return a

    def _run(self, n: int, after, each: bool = False):
        for _ in range(n):
            self.mjw.step(self.m, self.d)
            if each and after is not None:
                after()
        if not each and after is not None:
            after()

    def steps(self, n: int, after=None, key=None, each: bool = False):
        """n steps, then after() (each=True: after every step). On CUDA the steps and after()'s launches are one
        captured graph, replayed on later calls; key names that graph."""
        wp = self.wp
        with wp.ScopedDevice(self.scene.device):
            if not self.cuda or n <= 0:
                self._run(n, after, each)
                return
            gkey = (n, key, each)
            g = self.graphs.get(gkey)
            if g is None:  # first call: run eagerly (this also loads every module), then capture for the next
                self._run(n, after, each)
                with wp.ScopedCapture() as cap:  # recorded, not executed
                    self._run(n, after, each)
                self.graphs[gkey] = cap.graph
                return
            wp.capture_launch(g)

    def forward(self):
        with self.wp.ScopedDevice(self.scene.device):
            self.mjw.forward(self.m, self.d)

    def reset(self):
        with self.wp.ScopedDevice(self.scene.device):
            self.mjw.reset_data(self.m, self.d)

    def contacts(self):
        """(world [n], geom [n, 2], dist [n]) of the active contacts, on the host."""
        import numpy as np

        n = int(self.d.nacon.numpy()[0])
        n = min(n, self.d.contact.worldid.shape[0])
        if n == 0:
            return np.zeros(0, np.int64), np.zeros((0, 2), np.int64), np.zeros(0)
        return (self.d.contact.worldid.numpy()[:n], self.d.contact.geom.numpy()[:n],
                self.d.contact.dist.numpy()[:n])


STEPPERS_PER_SCENE = 2  # world counts kept per scene: each holds its worlds' contact and constraint buffers (up
# to ~2 GB for a 22-joint hand at 3,072 worlds); a dataset over many objects and batch sizes ran an H100 out of
# memory when every count stayed alive


def warp_stepper(scene, worlds: int) -> WarpStepper:
    """The scene's stepper of `worlds` worlds (made on first use; the scene keeps its STEPPERS_PER_SCENE latest)."""
    worlds = int(worlds)
    s = scene.steppers.pop(worlds, None)
    if s is None:
        while len(scene.steppers) >= STEPPERS_PER_SCENE:
            scene.steppers.pop(next(iter(scene.steppers)))  # the least recently used (dicts keep insertion order)
        s = WarpStepper(scene, worlds)
    scene.steppers[worlds] = s  # (re)inserted last = most recently used
    return s
