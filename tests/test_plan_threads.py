"""Chunks in worker threads on CPU (issue 17 item 4): the same seed gives bit-identical grasps with one thread and
with several, for plan, optimize and the energies; the thread-local tape leaves single-threaded code alone."""

import threading
import warnings

import numpy as np
import pytest
import warp as wp

import warpgrasp as wg
from warpgrasp import search
from warpgrasp.errors import OptionsError

SHORT = wg.PlanOptions(outer_steps=3, inner_steps=4)


@pytest.fixture(scope="module")
def models():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return wg.load_hand("barrett", device="cpu"), wg.load_object("can", device="cpu")


@pytest.mark.parametrize("field", [False, True])
def test_threads_on_and_off_give_identical_poses(models, field):
    hand, obj = models
    n = 3 * search.MIN_GRASPS_PER_THREAD + 5  # three uneven chunks
    one = wg.plan(hand, obj, n, seed=3, options=SHORT.replace(threads=1, object_field=field))
    two = wg.plan(hand, obj, n, seed=3, options=SHORT.replace(threads=2, object_field=field))
    three = wg.plan(hand, obj, n, seed=3, options=SHORT.replace(threads=3, object_field=field))
    np.testing.assert_array_equal(one.pose, two.pose)
    np.testing.assert_array_equal(one.pose, three.pose)
    np.testing.assert_array_equal(one.energy, two.energy)
    np.testing.assert_array_equal(one.valid, two.valid)


def test_descend_and_evaluate_split_over_threads(models):
    hand, obj = models
    rng = np.random.default_rng(0)
    seeds = wg.planner.collision_free_seeds(hand, obj, 2 * search.MIN_GRASPS_PER_THREAD + 3, rng, SHORT)
    assert len(search.chunk_ranges(hand, SHORT, search.PLAN_TERMS, len(seeds), 2)) == 2
    a = search.descend(hand, obj, seeds, SHORT, 6, 3, threads=1)
    b = search.descend(hand, obj, seeds, SHORT, 6, 3, threads=2)
    np.testing.assert_array_equal(a, b)
    ea, ta = search.evaluate(hand, obj, a, SHORT, threads=1)
    eb, tb = search.evaluate(hand, obj, a, SHORT, threads=2)
    np.testing.assert_array_equal(ea, eb)
    for name in ta:
        np.testing.assert_array_equal(ta[name], tb[name])
    assert not np.array_equal(a, seeds)  # the search moved the poses


def test_checks_split_over_threads(models):
    """measure() and object_penetration_mm() run their chunks in worker threads on CPU: every field is the same bit
    for bit with one thread and with two, on poses some of which penetrate."""
    from warpgrasp.checks import check_chunks, measure, object_penetration_mm

    hand, obj = models
    rng = np.random.default_rng(4)
    seeds = wg.planner.collision_free_seeds(hand, obj, 2 * search.MIN_GRASPS_PER_THREAD + 7, rng, SHORT)
    pose = seeds.copy()
    pose[::2, :3] *= 0.6  # every other wrist pulled toward the object: into it
    calls = []
    assert len(check_chunks(lambda a, b: calls.append(threading.current_thread().name) or (a, b), hand,
                            SHORT.replace(threads=2), len(pose))) == 2
    assert any(name.startswith("warpgrasp-check") for name in calls)
    one = measure(hand, obj, pose, SHORT.replace(threads=1))
    two = measure(hand, obj, pose, SHORT.replace(threads=2))
    assert np.sum(one["penetration_mm"] > 0) >= 3
    for key in one:
        np.testing.assert_array_equal(one[key], two[key])
    np.testing.assert_array_equal(object_penetration_mm(hand, obj, pose, SHORT.replace(threads=1)),
                                  object_penetration_mm(hand, obj, pose, SHORT.replace(threads=2)))


def test_tape_is_per_thread_after_threads_ran(models):
    """After a threaded run, a tape opened in one thread records nothing of another thread's launches."""
    hand, obj = models
    seeds = wg.planner.collision_free_seeds(hand, obj, 2 * search.MIN_GRASPS_PER_THREAD, np.random.default_rng(1), SHORT)
    search.descend(hand, obj, seeds, SHORT, 2, 1, threads=2)
    x = wp.array([1.0, 2.0], dtype=float, requires_grad=True, device="cpu")
    y = wp.zeros(2, dtype=float, requires_grad=True, device="cpu")
    seen = []

    def other():
        seen.append(wp._src.context.runtime.tape)

    with wp.Tape() as tape:
        t = threading.Thread(target=other)
        t.start()
        t.join()
        wp.launch(search.optim.increment_kernel, dim=1, inputs=[wp.zeros(1, dtype=int, device="cpu")], device="cpu")
    assert seen == [None] and len(tape.launches) == 1
    assert wp._src.context.runtime.tape is None
    del x, y


def test_small_batches_stay_on_one_thread(models):
    hand, _ = models
    assert len(search.chunk_ranges(hand, SHORT, search.PLAN_TERMS, search.MIN_GRASPS_PER_THREAD + 1, 2)) == 1
    assert len(search.chunk_ranges(hand, SHORT, search.PLAN_TERMS, 64, 2)) == 2


def test_worker_threads_and_bad_counts():
    assert search.worker_threads("cpu", SHORT.replace(threads=3)) == 3
    assert search.worker_threads("cpu", SHORT, threads=1) == 1
    assert search.worker_threads("cpu", SHORT) >= 1
    with pytest.raises(OptionsError, match="threads"):
        wg.PlanOptions(threads=-1)
    with pytest.raises(OptionsError, match="threads"):
        wg.PlanOptions(threads=1.5)
