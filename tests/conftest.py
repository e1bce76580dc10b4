"""Shared fixtures. Every test runs under a guard that fails it if it leaves a child process,
a shared-memory segment or an open HAL backend behind."""

from __future__ import annotations

import multiprocessing
import os
import tempfile
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / "rtctl-numba-cache"))

import pytest  # noqa: E402

from hal.base import Hal, State  # noqa: E402

_OPEN_HALS: list[Hal] = []
_orig_open = Hal.open


def _tracking_open(self: Hal, clock) -> None:  # type: ignore[no-untyped-def]
    _orig_open(self, clock)
    _OPEN_HALS.append(self)


Hal.open = _tracking_open  # type: ignore[method-assign]


def _shm_segments() -> set[str]:
    try:
        return {p.name for p in Path("/dev/shm").iterdir()}
    except OSError:
        return set()


@pytest.fixture(autouse=True)
def no_leaks():
    """Fail a test that leaves a HAL open, a child process running or a new /dev/shm segment."""
    shm_before = _shm_segments()
    _OPEN_HALS.clear()
    yield
    leaked_hals = [h.name for h in _OPEN_HALS if h.state in (State.OPEN, State.ENABLED)]
    for h in _OPEN_HALS:
        h.close()
    children = multiprocessing.active_children()
    for c in children:
        c.kill()
        c.join(5)
    # rings are named rtctl_<creator pid>_<n>: only this process's segments count
    mine = f"rtctl_{os.getpid()}_"
    new_shm = {s for s in _shm_segments() - shm_before if s.startswith(mine)}
    assert not leaked_hals, f"test left HAL backends open: {leaked_hals}"
    assert not children, f"test left child processes running: {children}"
    assert not new_shm, f"test left shared-memory segments: {sorted(new_shm)}"
