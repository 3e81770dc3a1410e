"""Numba, imported only where code is compiled: the ``jitable`` marker and cache stamps.

The model core (``model``, ``profile``, the moment kernels, ...) is plain Python written so
that numba can compile it unchanged. Importing the core must not import numba (an FMU host
would pay about 0.7 s for it), so the kernels are marked with :func:`jitable`, which only
records them; :func:`require_numba` imports numba and registers every recorded kernel with
``numba.extending.register_jitable`` before the caller compiles anything that calls them.
Every module that compiles code gets numba from :func:`require_numba`, never by ``import numba``.
Without numba installed, :func:`require_numba` raises ``ImportError``; the kernels still run
uncompiled.

Numba keys a disk cache on the source of the file defining the cached function only, but
the project's kernels also compile code from other files (``model.py`` through
``jitable``, ``moments/ode.py``, ...); an edit there would silently run stale machine
code. Each module with cached kernels therefore calls :func:`stamp_caches` before their
first use, with every module compiled into them: the cache's source stamp becomes a hash of
all those files, and an edit of any of them recompiles. This sets a private attribute of
numba's cache (``_cache._cache_file._source_stamp``, numba 0.59-0.68); when it is missing,
numba's own per-file stamp stays in force.
"""

from __future__ import annotations

import hashlib
import importlib
import threading
from pathlib import Path
from types import ModuleType
from typing import Callable, Iterable, TypeVar

__all__ = ["jitable", "require_numba", "source_stamp", "stamp_caches"]

F = TypeVar("F", bound=Callable)

_LOCK = threading.Lock()
_PENDING: list[Callable] = []  # marked, not yet registered with numba
_REGISTERED: set[int] = set()
_STAMPED: set[int] = set()


def jitable(fn: F) -> F:
    """Mark ``fn`` (plain Python on numpy arrays) as callable from compiled code.

    Returns ``fn`` itself: uncompiled callers run it as it is. If numba is already loaded
    through :func:`require_numba`, ``fn`` is registered at once; otherwise on the next call of
    :func:`require_numba`.
    """
    with _LOCK:
        _PENDING.append(fn)
        loaded = _numba_module is not None
    if loaded:
        require_numba()
    return fn


_numba_module: ModuleType | None = None


def require_numba() -> ModuleType:
    """The ``numba`` module, with every :func:`jitable` kernel registered for it.

    Raises ``ImportError`` when numba is not installed.
    """
    global _numba_module
    with _LOCK:
        if _numba_module is None:
            _numba_module = importlib.import_module("numba")
        from numba.extending import register_jitable

        while _PENDING:
            fn = _PENDING.pop()
            if id(fn) not in _REGISTERED:
                register_jitable(fn)
                _REGISTERED.add(id(fn))
        return _numba_module


def source_stamp(modules: Iterable[ModuleType]) -> bytes:
    """SHA-256 of the source files of ``modules``, in order."""
    h = hashlib.sha256()
    for mod in modules:
        h.update(Path(mod.__file__).read_bytes())
    return h.digest()


def stamp_caches(dispatchers: Iterable, modules: Iterable[ModuleType]) -> None:
    """Key the disk caches of ``dispatchers`` on the sources of ``modules`` (once per
    process and dispatcher); list the module defining the dispatchers among ``modules``."""
    dispatchers = tuple(dispatchers)
    with _LOCK:
        todo = [fn for fn in dispatchers if id(fn) not in _STAMPED]
        if not todo:
            return
        stamp = source_stamp(modules)
        for fn in todo:
            cache_file = getattr(getattr(fn, "_cache", None), "_cache_file", None)
            if cache_file is not None and hasattr(cache_file, "_source_stamp"):
                cache_file._source_stamp = stamp
            _STAMPED.add(id(fn))
