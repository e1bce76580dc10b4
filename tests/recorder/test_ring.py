"""The shared-memory SPSC ring: publish order, wrap, drops, blocking, lifetime."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from rtctl.recorder.ring import Ring

from .helpers import leak_guard, shm_names

_guard = pytest.fixture(autouse=True)(leak_guard)


def rec(width: int, value: float) -> np.ndarray:
    return np.full(width, value, dtype=np.float64)


def test_push_peek_release_in_order():
    with Ring.create(8, 3) as ring:
        for i in range(5):
            assert ring.push(rec(3, i), block=False)
        assert ring.pending() == 5
        blk = ring.peek_block(3)
        assert blk.shape == (3, 3)
        np.testing.assert_array_equal(blk[:, 0], [0, 1, 2])
        ring.release(3)
        assert ring.pending() == 2
        np.testing.assert_array_equal(ring.peek_block(10)[:, 1], [3, 4])


def test_peek_returns_a_copy():
    with Ring.create(4, 2) as ring:
        ring.push(rec(2, 1.0), block=False)
        blk = ring.peek_block(1)
        blk[:] = 99.0
        assert ring.peek_block(1)[0, 0] == 1.0


def test_wrap_around_keeps_order():
    with Ring.create(8, 2) as ring:
        for i in range(6):
            ring.push(rec(2, i), block=False)
        ring.release(6)
        for i in range(6, 14):  # slots 6, 7, 0..5
            assert ring.push(rec(2, i), block=False)
        blk = ring.peek_block(100)
        np.testing.assert_array_equal(blk[:, 0], np.arange(6, 14))
        ring.release(8)
        assert ring.pending() == 0
        assert ring.peek_block(4).shape == (0, 2)


def test_full_ring_counts_drops_without_blocking():
    with Ring.create(4, 2) as ring:
        results = [ring.push(rec(2, i), block=False) for i in range(10)]
        assert results == [True] * 4 + [False] * 6
        assert ring.dropped == 6
        np.testing.assert_array_equal(ring.peek_block(10)[:, 0], [0, 1, 2, 3])  # oldest kept
        ring.release(2)
        assert ring.push(rec(2, 10), block=False)
        assert ring.dropped == 6


def test_blocking_push_waits_for_a_free_slot():
    with Ring.create(2, 1) as ring:
        ring.push(rec(1, 0), block=True)
        ring.push(rec(1, 1), block=True)
        done: list[bool] = []
        th = threading.Thread(target=lambda: done.append(ring.push(rec(1, 2), block=True)))
        th.start()
        time.sleep(0.05)
        assert not done  # still waiting: the ring is full
        ring.release(1)
        th.join(5)
        assert done == [True]
        assert ring.dropped == 0
        np.testing.assert_array_equal(ring.peek_block(5)[:, 0], [1, 2])


def test_attach_reads_geometry_and_shares_data():
    with Ring.create(16, 5) as owner:
        owner.push(rec(5, 3.5), block=False)
        owner.close_producer()
        with Ring.attach(owner.name) as other:
            assert (other.capacity, other.width) == (16, 5)
            assert other.pending() == 1 and other.closed
            assert other.producer_pid == owner.producer_pid
            other.release(1)
        assert owner.pending() == 0
        assert owner.name in shm_names()  # a non-owner close does not unlink


def test_close_is_idempotent_and_owner_unlinks():
    ring = Ring.create(4, 2)
    name = ring.name
    ring.close()
    ring.close()
    assert name not in shm_names()
    with pytest.raises(FileNotFoundError):
        Ring.attach(name)


def test_attach_rejects_a_segment_that_is_not_a_ring():
    from multiprocessing import shared_memory

    shm = shared_memory.SharedMemory(create=True, size=4096)
    try:
        with pytest.raises(ValueError, match="not an rtctl ring"):
            Ring.attach(shm.name)
    finally:
        shm.close()
        shm.unlink()
