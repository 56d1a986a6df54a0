"""Keep Numba's on-disk cache of the engine in step with the engine's sources.

Numba keys a cached function on its own source file only (modification time and size).
The step kernel inlines jitted helpers and constants from other modules — the packed
layout of ``layout.py``, the contact law of ``contact.py``, the servo — so after an edit
of one of those the kernel loaded from the cache is the old one, silently: a clump
compaction took 98,405 steps with such a stale cache and 101,944 with a fresh one, and a
test passed in the development tree that failed on a clean clone (2026-12-15).

So at import the engine hashes its own sources and, when the digest differs from the one
written beside the cache, removes the cached functions of its modules before any is
loaded (they are compiled again on first use, ~30 s per kernel). An installed release
never trips it (its sources do not change); an edited checkout does, once per edit.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

STAMP = "grainlaw-sources.sha1"


def source_digest(directory) -> str:
    """SHA-1 of the ``*.py`` files of ``directory`` (names and contents, sorted by name)."""
    h = hashlib.sha1()
    for f in sorted(Path(directory).glob("*.py")):
        h.update(f.name.encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def clear_if_stale(source_dir, cache_dir) -> bool:
    """Remove Numba's cache files (``*.nbi``, ``*.nbc``) of the modules in ``source_dir``
    from ``cache_dir`` when the sources differ from the digest stored there; store the
    new digest. Returns whether anything was cleared. A cache directory that cannot be
    written (a read-only install) is left alone: Numba then does not cache there either."""
    source_dir, cache_dir = Path(source_dir), Path(cache_dir)
    digest = source_digest(source_dir)
    stamp = cache_dir / STAMP
    try:
        if stamp.read_text().strip() == digest:
            return False
    except OSError:
        pass
    modules = {f.stem for f in source_dir.glob("*.py")}
    cleared = False
    try:
        if cache_dir.is_dir():
            for f in cache_dir.iterdir():
                if f.suffix in (".nbi", ".nbc") and f.name.split(".", 1)[0] in modules:
                    f.unlink(missing_ok=True)
                    cleared = True
        else:
            cache_dir.mkdir(parents=True, exist_ok=True)
        tmp = stamp.with_name(stamp.name + ".tmp")
        tmp.write_text(digest + "\n")
        tmp.replace(stamp)
    except OSError:
        return cleared
    return cleared


def numba_cache_dir(source_file) -> Path | None:
    """The directory Numba caches the functions of ``source_file`` in (its own locator
    rules: ``NUMBA_CACHE_DIR``, the source's ``__pycache__``, a per-user directory), or
    None when Numba's internals do not tell."""
    try:
        from numba.core import caching
        impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")

        def probe():
            pass
        for cls in impl._locator_classes:
            loc = cls.from_function(probe, str(source_file))
            if loc is not None:
                return Path(loc.get_cache_path())
    except Exception:  # noqa: BLE001 - a Numba without these internals: no guard
        return None
    return None


def guard_engine() -> bool:
    """``clear_if_stale`` for ``dem.engine`` (called first thing when it is imported)."""
    here = Path(__file__).resolve().parent
    where = numba_cache_dir(here / "step.py")
    return False if where is None else clear_if_stale(here, where)
