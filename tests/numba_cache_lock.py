"""One numba cache entry written (and read) at a time across processes, and one compile of a kernel: ``make test``
runs the suite in three pytest worker processes that share the in-tree numba cache.

numba's cache of a function is an index file (signature -> data file name) and numbered data files. Saving an
entry reads the index, picks the first free number, writes the index, then the data file; two processes saving two
signatures of one function at the same moment can both pick the same number, and the index can end up naming the
other signature's machine code. Each index file gets an advisory lock (``fcntl.flock`` on ``<index>.lock``) held
while an entry is saved or loaded, so the read-pick-write is one step.

Compiling a cached function is serialised too, per function, on ``<index>.compile.lock``: from an empty cache the
workers start with test files that need the same big kernels (the whole monitor step takes a minute of CPU), and
each compiled them itself. With the lock, the second worker waits for the first, then loads the first's entry from
the cache (numba's compile looks in the cache before it compiles). The call graph has no cycles, so nested compiles
(a kernel compiling its callees) take the locks in one order and cannot deadlock; the lock is taken inside numba's
per-process compiler lock, so threads of one process cannot deadlock on it either.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os

from numba.core import caching
from numba.core.compiler_lock import global_compiler_lock
from numba.core.dispatcher import Dispatcher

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


def _compile_locked(compile_):
    @functools.wraps(compile_)
    def locked(self, sig):
        cache_file = getattr(self._cache, "_cache_file", None)  # absent: a dispatcher without cache=True
        if cache_file is None:
            return compile_(self, sig)
        with global_compiler_lock, _locked(cache_file._index_path[: -len(".nbi")] + ".compile"):
            return compile_(self, sig)

    return locked


def install() -> None:
    """Wrap numba's index-file save, load and flush, and its compile of a cached function, in the locks (once per
    process)."""
    cls = caching.IndexDataCacheFile
    if getattr(cls, _PATCHED, False):
        return
    for name in ("save", "load", "flush"):
        setattr(cls, name, _with_lock(getattr(cls, name)))
    setattr(cls, _PATCHED, True)
    Dispatcher.compile = _compile_locked(Dispatcher.compile)
