"""One numba cache entry written (and read) at a time across processes: ``make test`` runs the suite in two pytest
worker processes that share the in-tree numba cache.

numba's cache of a function is an index file (signature -> data file name) and numbered data files. Saving an
entry reads the index, picks the first free number, writes the index, then the data file; two processes saving two
signatures of one function at the same moment can both pick the same number, and the index can end up naming the
other signature's machine code. Each index file gets an advisory lock (``fcntl.flock`` on ``<index>.lock``) held
while an entry is saved or loaded, so the read-pick-write is one step. Compiling is not serialised: two processes
may still compile the same kernel at once, and both write the same entry.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os

from numba.core import caching

_PATCHED = "_idlemon_locked"


@contextlib.contextmanager
def _locked(index_path: str):
    try:
        fd = os.open(index_path + ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:  # a read-only cache location: numba itself does not write there either
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def _with_lock(method):
    @functools.wraps(method)
    def locked(self, *args, **kwargs):
        with _locked(self._index_path):
            return method(self, *args, **kwargs)

    return locked


def install() -> None:
    """Wrap numba's index-file save, load and flush in the lock (once per process)."""
    cls = caching.IndexDataCacheFile
    if getattr(cls, _PATCHED, False):
        return
    for name in ("save", "load", "flush"):
        setattr(cls, name, _with_lock(getattr(cls, name)))
    setattr(cls, _PATCHED, True)
