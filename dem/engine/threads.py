"""Which Numba threading layer the engine uses, and whether its parallel kernel pays.

The step kernel launches two parallel regions per step, so the cost of one launch decides
whether threads pay. Under ``omp`` and a recent oneTBB a launch is cheap; under
``workqueue`` (Numba's fallback, which wakes its threads through condition variables) it
is not, and under some older oneTBB releases (Numba's TBB pool creates a task arena per
launch) it grows with every launch. A step of a small packing is short enough that a slow
layer can never make the parallel kernel pay. The figures: docs/engine.md, "Threading
layers", and docs/performance.md.

So, once per process:

* at import of ``dem.engine``, if the user has chosen neither a layer
  (``NUMBA_THREADING_LAYER`` / ``numba.config.THREADING_LAYER``) nor a priority
  (``NUMBA_THREADING_LAYER_PRIORITY``) and no parallel region has run yet, the priority
  becomes omp → tbb → workqueue (Numba's own default puts tbb first);
* before the first parallel step, ``launch_cost`` times launches of a trivial parallel
  kernel. If one costs more than ``MAX_LAUNCH_COST`` or the cost grows between the first
  and the last batch, the layer is slow: the engine runs its serial kernel (bit-identical
  results) and says so once in a ``RuntimeWarning``.
"""
from __future__ import annotations

import os
import time
import warnings

import numba
import numpy as np
from numba import njit, prange

# a launch this expensive costs more than the second thread saves on a 1000-particle step
# (~100 µs serial, two launches per step)
MAX_LAUNCH_COST = 10e-6
PROBE_BATCHES = 8
PROBE_LAUNCHES = 64
PREFERRED_PRIORITY = ["omp", "tbb", "workqueue"]

_health: dict | None = None
_priority_set_by_us = False


def user_chose_layer() -> bool:
    return ("NUMBA_THREADING_LAYER" in os.environ
            or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ
            or numba.config.THREADING_LAYER != "default")


def prefer_fast_layers() -> None:
    """Put omp before tbb in Numba's layer priority, unless the user chose, or a parallel
    region has already started a layer (it cannot be changed then)."""
    global _priority_set_by_us
    from numba.np.ufunc import parallel
    if user_chose_layer() or parallel._is_initialized:
        return
    numba.config.THREADING_LAYER_PRIORITY = list(PREFERRED_PRIORITY)
    _priority_set_by_us = True


@njit(parallel=True, cache=True)
def _touch(a):
    for c in prange(a.shape[0]):
        a[c] += 1.0


def renamed(f, name, **globals_):
    """A copy of the Python function ``f`` named ``name``, with ``globals_`` rebinding
    names for this copy only: one source compiled several ways (serial and parallel).
    Numba's on-disk cache is keyed by the function's qualified name, not by its
    compilation flags, so each compilation needs a function object of its own name."""
    import types
    g = types.FunctionType(f.__code__, {**f.__globals__, **globals_}, name, f.__defaults__,
                           f.__closure__)
    g.__qualname__ = name
    return g


def current_layer() -> str | None:
    """The layer Numba started, or None if no parallel region has run in this process."""
    try:
        return numba.threading_layer()
    except ValueError:
        return None


def launch_cost(batches: int = PROBE_BATCHES, launches: int = PROBE_LAUNCHES) -> list:
    """Mean seconds per launch of a trivial parallel region, per batch of ``launches``."""
    a = np.zeros(max(2, numba.get_num_threads()))
    _touch(a)  # compile or load, and start the layer
    out = []
    for _ in range(batches):
        t = time.perf_counter()
        for _ in range(launches):
            _touch(a)
        out.append((time.perf_counter() - t) / launches)
    return out


def judge(costs: list, max_cost: float = MAX_LAUNCH_COST) -> tuple[bool, str]:
    """(fast, reason) from per-batch launch costs (s). The minimum of two batches is
    compared, so that one batch slowed by another process does not decide."""
    first, last = min(costs[:2]), min(costs[-2:])
    best = min(costs)
    if best > max_cost:
        return False, f"a parallel launch costs {best * 1e6:.0f} µs (> {max_cost * 1e6:.0f} µs)"
    if last > 2.0 * first and last > 0.5 * max_cost:
        return False, (f"the cost of a parallel launch grows as it is used "
                       f"({first * 1e6:.1f} → {last * 1e6:.1f} µs)")
    return True, "ok"


def health() -> dict:
    """Probe the threading layer once per process: layer, launch cost, fast or not."""
    global _health
    if _health is None:
        costs = launch_cost()
        fast, reason = judge(costs)
        _health = {"layer": current_layer(), "launch_cost_s": float(np.median(costs)),
                   "fast": fast, "reason": reason,
                   "priority_set_by_grainlaw": _priority_set_by_us}
        if not fast:
            layer = _health["layer"]
            advice = ("other processes may be busy on its cores" if layer == "omp" else
                      "set NUMBA_THREADING_LAYER=omp, or install oneTBB >= 2023 (PyPI tbb), "
                      "for parallel runs")
            warnings.warn(f"grainlaw.dem: Numba's '{layer}' threading layer is slow here "
                          f"({reason}); the DEM runs its serial kernel, whose results are "
                          f"identical ({advice}).", RuntimeWarning, stacklevel=4)
    return _health
