"""``gli`` on long polylines: summed in fixed blocks on the core's compute threads, with the
GIL released, reproducible, and usable in a process forked after it ran."""

from __future__ import annotations

import itertools
import multiprocessing
import threading

import numpy as np
import pytest


def _walk(rng, segments, start):
    steps = rng.normal(0.0, 0.4, (segments, 3))
    return np.vstack([start, start + np.cumsum(steps, axis=0)]).astype(np.float32)


@pytest.fixture(scope="module")
def long_pair():
    """Two tangled random walks, 1,500 and 1,200 segments (1.8 M segment pairs: far above
    the core's threshold for using threads, ``POLYLINE_PARALLEL_MIN_PAIRS``)."""
    rng = np.random.default_rng(5)
    return _walk(rng, 1500, np.zeros(3)), _walk(rng, 1200, np.array([0.2, 0.0, 0.0]))


def test_long_polylines_are_reproducible_and_additive(tf, long_pair):
    p, q = long_pair
    g = tf.gli(p, q)
    # The same bits every call (the blocks never depend on the threads or their timing).
    assert all(tf.gli(p, q) == g for _ in range(3))
    # GLI is additive over pieces of a polyline; each piece here is small enough to be
    # summed on the calling thread, pair after pair: the threaded sum agrees to rounding
    # (the Rust tests state the bound, N·ε·Σ|term|; differences of 1e-14 to 3e-13 are
    # typical at these sizes).
    cuts = list(range(0, len(p) - 1, 20)) + [len(p) - 1]
    pieces = sum(
        tf.gli(p[a : b + 1], q[c : d + 1])
        for a, b in itertools.pairwise(cuts)
        for c, d in zip(range(0, len(q) - 1, 600), range(600, len(q) + 599, 600))
    )
    assert g == pytest.approx(pieces, abs=1e-10)
    assert abs(g) > 0.1, "the walks should be tangled enough for a non-trivial GLI"


def test_the_gil_is_released_while_long_polylines_are_summed(tf, long_pair):
    p, q = long_pair
    result = []
    worker = threading.Thread(target=lambda: result.append(tf.gli(p, q)))
    spins = 0
    worker.start()
    # Holding the GIL for the whole call (~0.1–0.5 s) would leave this loop a handful of
    # iterations, before the call starts and after it returns.
    while worker.is_alive():
        spins += 1
    worker.join()
    assert result == [tf.gli(p, q)]
    assert spins > 1000, f"only {spins} iterations of the main thread during the call"


def _child(p, q, out):
    import topoformer

    out.put(topoformer.gli(p, q))


def test_a_process_forked_after_a_long_gli_computes_one_too(tf, long_pair):
    """The threads of a pool started before a fork do not exist in the child: a pool the
    child inherited would take the work and never do it (rayon's global pool would). The
    core starts a pool of its own in the child instead."""
    p, q = long_pair
    expected = tf.gli(p, q)  # the parent's pool is running now
    ctx = multiprocessing.get_context("fork")
    out = ctx.Queue()
    child = ctx.Process(target=_child, args=(p, q, out))
    child.start()
    child.join(timeout=120)
    if child.is_alive():
        child.kill()
        child.join()
        pytest.fail(
            "the forked child did not finish tf.gli within 120 s (a dead pool?)"
        )
    assert child.exitcode == 0
    assert out.get(timeout=10) == expected
