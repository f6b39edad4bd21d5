"""numba's NRT allocation statistics, for the zero-allocation tests: the counters are process-wide and count only
while ``counting()`` has them on (numba keeps them off by default)."""

from __future__ import annotations

import contextlib

from numba.core.runtime import _nrt_python, rtsys


@contextlib.contextmanager
def counting():
    """NRT's allocation statistics on for the block."""
    _nrt_python.memsys_enable_stats()
    try:
        yield
    finally:
        _nrt_python.memsys_disable_stats()


def stats():
    """NRT's counters now: a named tuple (alloc, free, mi_alloc, mi_free)."""
    return rtsys.get_allocation_stats()


def allocs() -> int:
    """Allocations so far: NRT_Allocate calls plus MemInfo allocations."""
    s = rtsys.get_allocation_stats()
    return s.alloc + s.mi_alloc
