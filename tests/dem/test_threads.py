"""Threading layers and the choice of kernel (issue 8).

What slowed the parallel kernel down is the cost of launching a parallel region, which
under Debian's oneTBB 2021.8 grows with every launch and under ``workqueue`` is ~100× that
of ``omp``. These tests check the mechanism that keeps it out: the judgement of measured
launch costs, the fallback to the serial kernel with one warning, the layer priority
(never overriding the user's choice), a constant amount of kernel work per run call, and
bit-identical results under every available layer and thread count.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from grainlaw.dem.engine import threads as T
from grainlaw.dem.engine import (Simulation, ContactLaw, LinearNormal, CoulombTangential,
                        PARALLEL_MIN_PARTICLES)
from grainlaw.dem.lab.packing import random_packing

pytestmark = pytest.mark.slow  # fresh processes compiling and running the engine under each threading layer (the fast lane leaves them out)


def test_judge_launch_costs():
    assert T.judge([1.6e-6] * 8)[0]                       # omp / oneTBB 2023
    fast, why = T.judge([170e-6] * 8)                    # workqueue
    assert not fast and "170 µs" in why
    fast, why = T.judge([6.3e-6, 7.0e-6, 9.4e-6, 10.3e-6, 13.7e-6, 13.6e-6, 19.3e-6, 23.6e-6])
    assert not fast and "grows" in why                   # Debian oneTBB 2021.8, measured
    # one batch disturbed by another process does not condemn a good layer
    assert T.judge([1.6e-6, 1.7e-6, 1.6e-6, 40e-6, 1.6e-6, 1.6e-6, 1.7e-6, 1.6e-6])[0]


def _gas(n=PARALLEL_MIN_PARTICLES, **kw):
    parts, cell = random_packing(n, dim=3, seed=3)
    law = ContactLaw(LinearNormal(kn=1e5), CoulombTangential(mu=0.0, ks=0.75e5))
    sim = Simulation(parts, cell, law, local_damping=0.2, dt=1.5076e-6, **kw)
    sim.control(stress={"11": 100e3, "22": 100e3, "33": 100e3})
    return sim


def test_slow_layer_falls_back_to_serial_with_one_warning(monkeypatch):
    monkeypatch.setattr(T, "_health", None)
    monkeypatch.setattr(T, "launch_cost", lambda *a, **k: [170e-6] * 8)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        sim = _gas(threads=2)
        sim.run(5)
        sim.run(5)
        _gas(threads=2).run(5)
    slow = [x for x in w if "threading layer is slow" in str(x.message)]
    assert len(slow) == 1
    assert sim.threading()["kernel"] == "serial"
    assert sim.threading()["layer_fast"] is False


def test_fast_layer_runs_parallel(monkeypatch):
    monkeypatch.setattr(T, "_health", {"layer": "omp", "launch_cost_s": 1.6e-6, "fast": True,
                                       "reason": "ok", "priority_set_by_grainlaw": True})
    sim = _gas(threads=2)
    sim.run(5)
    assert sim.threading()["kernel"] == ("parallel" if __import__("numba").config.NUMBA_NUM_THREADS
                                          >= 2 else "serial")
    small = _gas(n=50, threads=2)
    small.run(5)
    assert small.threading()["kernel"] == "serial"   # too small to share between threads


def test_twenty_run_calls_of_a_compacting_gas_do_the_same_work():
    # the slowdown showed as a time per call that grew; what could make it grow on our
    # side is more kernel calls (pair-array growth, chunking) or more steps per call
    sim = _gas()
    calls, steps = [], []
    for _ in range(20):
        c0, s0 = sim.kernel_calls, sim.step
        sim.run(150, chunk=200)
        calls.append(sim.kernel_calls - c0)
        steps.append(sim.step - s0)
    assert steps == [150] * 20
    # a call needs one kernel call, plus one per growth of the pair arrays
    assert sum(c - 1 for c in calls) <= 3


_CHILD = r"""
import hashlib, json, sys
import numpy as np
from grainlaw.dem.engine import Simulation, ContactLaw, LinearNormal, CoulombTangential
from grainlaw.dem.lab.packing import random_packing
out = {}
for threads, kernel, key in ((1, "serial", "serial"), (2, "parallel", "parallel"),
                             (1, "parallel", "parallel_one_thread")):
    parts, cell = random_packing(300, dim=3, seed=5)
    law = ContactLaw(LinearNormal(kn=1e5), CoulombTangential(mu=0.3, ks=0.75e5))
    sim = Simulation(parts, cell, law, local_damping=0.2, dt=1.5076e-6, threads=threads,
                     kernel=kernel)
    sim.control(stress={"11": 100e3, "22": 100e3, "33": 100e3})
    sim.run(1500)
    h = hashlib.sha256()
    for a in (sim.state.pdat, sim.state.hs, sim.state.h, sim.state.acc):
        h.update(np.ascontiguousarray(a).tobytes())
    out[key] = h.hexdigest()
    out["layer"] = sim.threading()["layer"]
print(json.dumps(out))
"""


def _tbb_installed():
    # PyPI's tbb puts libtbb into <prefix>/lib, which a venv's loader does not search
    return (os.path.exists(os.path.join(sys.prefix, "lib", "libtbb.so.12"))
            or subprocess.run([sys.executable, "-c", "import numba.np.ufunc.tbbpool"],
                              capture_output=True).returncode == 0)


@pytest.mark.parametrize("layer", ["omp", "tbb", "workqueue"])
def test_bit_identical_under_every_layer_and_thread_count(layer):
    env = dict(os.environ, NUMBA_THREADING_LAYER=layer, NUMBA_NUM_THREADS="2")
    if layer == "tbb":
        if not _tbb_installed():
            pytest.skip("no oneTBB here (the test extra installs it from PyPI)")
        env["LD_LIBRARY_PATH"] = os.pathsep.join(
            [os.path.join(sys.prefix, "lib")] + [p for p in [env.get("LD_LIBRARY_PATH")] if p])
    # a fresh process loads the kernels from the on-disk cache: that path is tested too
    r = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["layer"] == layer
    assert d["serial"] == d["parallel"] == d["parallel_one_thread"]
    ref = getattr(test_bit_identical_under_every_layer_and_thread_count, "ref", None)
    if ref is None:
        test_bit_identical_under_every_layer_and_thread_count.ref = d["serial"]
    else:
        assert d["serial"] == ref


_PRIO = r"""
import numba, dem.engine
print(" ".join(numba.config.THREADING_LAYER_PRIORITY))
"""


def test_layer_priority_prefers_omp_but_never_overrides_the_user():
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    r = subprocess.run([sys.executable, "-c", _PRIO], env=env, capture_output=True, text=True)
    assert r.stdout.split() == T.PREFERRED_PRIORITY
    env["NUMBA_THREADING_LAYER_PRIORITY"] = "tbb workqueue omp"
    r = subprocess.run([sys.executable, "-c", _PRIO], env=env, capture_output=True, text=True)
    assert r.stdout.split() == ["tbb", "workqueue", "omp"]


def test_kernel_choice_is_checked():
    parts, cell = random_packing(20, dim=3, seed=1)
    with pytest.raises(ValueError, match="kernel must be"):
        Simulation(parts, cell, kernel="gpu")


def test_auto_mode_runs_the_faster_compilation_and_retimes_the_other(monkeypatch):
    # both compilations give identical results, so the engine may switch between them;
    # here the parallel one is made to look 1 s per step: the serial one runs, and the
    # parallel one is re-timed on a short call after every RETIME_STEPS serial steps
    from grainlaw.dem.engine import simulation as S
    monkeypatch.setattr(T, "_health", {"layer": "omp", "launch_cost_s": 1.6e-6, "fast": True,
                                       "reason": "ok", "priority_set_by_grainlaw": True})
    sim = _gas(threads=2)
    sim._cost = {"parallel": 1.0}
    sim.run(S.MIN_TIMED_STEPS)
    assert sim.threading()["kernel"] == "serial"
    calls = []
    s0 = sim.step
    while sim.step - s0 < S.RETIME_STEPS + 3 * S.RETIME_SAMPLE:
        before = sim.step
        sim.run(S.RETIME_SAMPLE)
        calls.append((sim.threading()["kernel"], sim.step - before))
    kinds = [k for k, _ in calls]
    assert kinds.count("parallel") == 1                     # one re-timing call ...
    assert kinds[-1] == "serial"                             # ... and back (1 s per step)
    assert sum(n for k, n in calls if k == "serial") >= S.RETIME_STEPS - S.MIN_TIMED_STEPS
    assert set(sim.threading()["wall_s_per_step"]) == {"serial", "parallel"}



def test_threads_from_numba_come_back_after_a_retiming_within_one_run_call(monkeypatch):
    # threads=None reads Numba's count; the one-thread steps of the auto mode set that
    # count to one, and until 2026-12-22 the choice then read the one back: after the
    # first re-timing call, the rest of a long run (a compaction: ~12,000 steps) stayed
    # on one thread however much faster two were
    import numba
    from grainlaw.dem.engine import simulation as S
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs two Numba threads")
    monkeypatch.setattr(T, "_health", {"layer": "omp", "launch_cost_s": 1.6e-6, "fast": True,
                                       "reason": "ok", "priority_set_by_grainlaw": True})
    numba.set_num_threads(2)
    sim = _gas()                                  # threads=None: Numba's, 2
    sim._cost = {"parallel": 1e-9, "serial": 1.0}  # two threads look far faster ...
    sim._since_retime = S.RETIME_STEPS             # ... and a re-timing of one is due
    kinds = []
    kernel = sim._kernel

    def spy(kind, nthreads, lp):
        kinds.append((kind, nthreads, numba.get_num_threads()))
        return kernel(kind, nthreads, lp)

    monkeypatch.setattr(sim, "_kernel", spy)
    sim.run(S.RETIME_SAMPLE + 300, chunk=100)     # one run call, several kernel calls
    assert kinds[0][:2] == ("serial", 1)           # the re-timing call
    assert [k[:2] for k in kinds[1:]] == [("parallel", 2)] * (len(kinds) - 1)
    assert len(kinds) >= 3
    assert sim._compiled == "parallel"             # one compilation served both
    assert numba.get_num_threads() == 2            # given back to the caller

_ONE_KERNEL = r"""
import json
from grainlaw.dem.engine import threads as T, step, pairs, contact
from grainlaw.dem.engine import Simulation, ContactLaw, LinearNormal, CoulombTangential
from grainlaw.dem.lab.packing import random_packing
T._health = {"layer": "omp", "launch_cost_s": 1.6e-6, "fast": True, "reason": "ok",
             "priority_set_by_grainlaw": True}
parts, cell = random_packing(1200, dim=3, seed=3)
sim = Simulation(parts, cell, ContactLaw(LinearNormal(kn=1e5), CoulombTangential(mu=0.0,
                 ks=0.75e5)), local_damping=0.2, dt=1.5076e-6)   # threads: Numba's, 2
sim.control(stress={"11": 100e3, "22": 100e3, "33": 100e3})
used = []
sim.run(60)                      # frictionless, two threads
used.append((sim.threading()["threads"], sim.threading()["compilation"]))
sim.set_friction(0.5)
sim._cost = {"parallel": 1.0}    # two threads made to look slow: the one-thread steps run
sim.run(60)
used.append((sim.threading()["threads"], sim.threading()["compilation"]))
sim._cost = {"parallel": 0.5, "serial": 1.0}   # and now the one-thread steps look slow
sim.run(60)
used.append((sim.threading()["threads"], sim.threading()["compilation"]))
print(json.dumps({"kernels": [list(k) for k in step._kernels], "used": used,
                  "serial_build": len(pairs.build_pairs.overloads),
                  "rolling_loop": sum(len(f.overloads) for f in contact._rolling_loops.values())}))
"""


@pytest.mark.slow
def test_a_run_compiles_only_the_kernel_it_uses():
    """A fresh process that steps 1200 spheres without friction on two threads, then with
    friction on one thread (auto mode, the parallel steps made to look slow), then on two
    again (the one-thread steps made to look slow), asks for one
    step kernel: the parallel compilation for a linear undamped law without rolling
    resistance or clump loops, which serves both laws and both thread counts; neither the
    serial pair build nor the rolling loop is compiled. Fails if a thread count, the
    friction or the clump switch asks for a compilation of its own (each one is 10–30 s of
    compiling on a fresh install), or if a law without rolling resistance compiles its loop."""
    r = subprocess.run([sys.executable, "-c", _ONE_KERNEL], capture_output=True, text=True,
                       env=dict(os.environ, NUMBA_NUM_THREADS="2"), timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["kernels"] == [[True, 0, False, False, False]]
    # back to two threads after the one-thread steps: Numba's thread count is given back
    assert d["used"] == [[2, "parallel"], [1, "parallel"], [2, "parallel"]]
    assert d["serial_build"] == 0
    assert d["rolling_loop"] == 0
