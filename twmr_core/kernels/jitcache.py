"""Numba's on-disk cache, keyed by every twmr_core source the jitted code depends on.

Numba stamps the cache entry of a jitted function with its own source file only, yet the machine
code of a kernel holds what it calls and inlines from other modules (``blocks._fast_batch``
holds the loops of :mod:`.fast`, :mod:`.libm` and :mod:`.limits`, ``reference._run`` the control
laws of :mod:`twmr_core.controllers`) and the module constants it reads (:mod:`twmr_core.params`).
After an edit of one of those, a process would load the old kernel from a filled cache.

Importing this module puts :class:`DependencyStampLocator` first among Numba's cache locators:
for a function defined in twmr_core, it keeps the cache directory of Numba's own locator
(next to the sources, ``NUMBA_CACHE_DIR``, or the user-wide fallback of a read-only install)
and replaces the source stamp by :func:`sources_digest`, the SHA-256 of every twmr_core module
that defines jitted code and every twmr_core module those import. An entry written under other
sources fails Numba's own index check and is compiled again and overwritten, in whichever
process gets there first; two processes starting at once, or a process still running on the old
sources, can at worst write an entry the next process recompiles, never one it loads stale.

Every twmr_core module with jitted code imports :func:`njit` from here (not from Numba), so that
the locator is in place before its first function is decorated (Numba reads the stamp then).
``NUMBA_CACHE_LOCATOR_CLASSES`` replaces Numba's locator list, and this one with it.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

from numba import njit
from numba.core import caching

__all__ = ["DependencyStampLocator", "jitted_sources", "njit", "sources_digest"]

PACKAGE = Path(__file__).resolve().parent.parent  # twmr_core/
# Numba's list of cache locators, tried in turn (named _CacheImpl in older Numba releases)
_IMPL = getattr(caching, "CacheImpl", None) or caching._CacheImpl
_MARK = "jitcache import njit"  # how a module with jitted code takes its decorator
# "from .x import a, b" or "from . import (a,\n b)" (groups 1-3), "import twmr_core.x" (group 4)
_IMPORT = re.compile(r"^[ \t]*(?:from[ \t]+(\.*)([\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)"
                     r"|import[ \t]+([\w., \t]+))", re.M)


def _module_file(name: str) -> Path | None:
    """The source file of the twmr_core module ``name`` (dotted, relative to the package)."""
    base = PACKAGE.joinpath(*name.split(".")) if name else PACKAGE
    for cand in (base.with_suffix(".py"), base / "__init__.py"):
        if cand.is_file():
            return cand
    return None


def _imports(path: Path) -> set[Path]:
    """The twmr_core source files that ``path`` imports, at any level (function-level imports
    included; a line in a string that reads as an import counts too: a superset only recompiles
    more often). A regular expression, not ``ast``: this runs in every process that imports a
    kernel, and parsing would cost tens of milliseconds."""
    package = path.relative_to(PACKAGE).parts[:-1]
    found = set()
    for m in _IMPORT.finditer(path.read_text(encoding="utf-8")):
        dots, module, names, absolute = m.groups()
        if absolute is not None:  # import twmr_core.x[, ...]
            candidates = [a.split()[0].partition(".")[2] for a in m.group(4).split(",")
                          if a.split() and a.split()[0].split(".")[0] == PACKAGE.name]
        else:
            if dots:
                keep = len(package) - len(dots) + 1
                base = ".".join([*package[:max(keep, 0)], *([module] if module else [])])
            elif module.split(".")[0] == PACKAGE.name:
                base = module.partition(".")[2]
            else:
                continue
            listed = re.sub(r"#[^\n]*", "", names).strip("() \t\n").split(",")
            candidates = [base] + [f"{base}.{a.split()[0]}".lstrip(".") for a in listed
                                   if a.split()]
        found.update(f for f in map(_module_file, candidates) if f is not None)
    return found


def jitted_sources() -> list[Path]:
    """The twmr_core sources that jitted code depends on: the modules that take ``njit`` from
    here and, transitively, every twmr_core module they import; sorted."""
    todo = [p for p in PACKAGE.rglob("*.py") if _MARK in p.read_text(encoding="utf-8")]
    seen = set(todo)
    while todo:
        for dep in _imports(todo.pop()):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return sorted(seen)


_DIGEST: list[str] = []


def sources_digest() -> str:
    """SHA-256 (hex) over the paths (relative to the package) and contents of
    :func:`jitted_sources`, computed once per process."""
    if not _DIGEST:
        h = hashlib.sha256()
        for path in jitted_sources():
            h.update(path.relative_to(PACKAGE).as_posix().encode() + b"\0")
            h.update(path.read_bytes() + b"\0")
        _DIGEST.append(h.hexdigest())
    return _DIGEST[0]


class DependencyStampLocator(caching._CacheLocator):
    """Numba's locator for a twmr_core function, with :func:`sources_digest` as its stamp."""

    def __init__(self, inner):
        self._inner = inner

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(PACKAGE)
        except (OSError, ValueError):
            return None
        for other in _IMPL._locator_classes:
            if other is not cls:
                inner = other.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner)
        return None

    def ensure_cache_path(self):
        self._inner.ensure_cache_path()

    def get_cache_path(self):
        return self._inner.get_cache_path()

    def get_source_stamp(self):
        return ("twmr_core sources", sources_digest())

    def get_disambiguator(self):
        return self._inner.get_disambiguator()


if DependencyStampLocator not in _IMPL._locator_classes:
    _IMPL._locator_classes.insert(0, DependencyStampLocator)
