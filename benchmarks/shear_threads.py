"""The shear stage of the standard triaxial test on one and on two threads, same sample (issue 28.3).

One sample of ``triaxial_standard.py``'s scene (N spheres, frictionless compaction to
100 kPa, then μ = 0.5) is prepared once; its shear stage (drained axial compression to
``--strain`` at 3.07 1/s, lateral stresses servo-held at 100 kPa) is then run from copies of
it, alternately on 1 and on 2 threads, ``--rounds`` times, so that both thread counts are
timed in the same minutes on the same physics. Reports per thread count the shear wall
seconds (best and median), ``speedup`` = shear_s(1) / shear_s(2) (best over best, median
over median), whether the two runs ended bit-identical (final stress tensor and positions:
the engine promises results that do not depend on the thread count) and the machine load.

``--busy`` starts one low-priority (nice 19) busy process per round, pinned to the last
CPU, while both runs step: what a user with a background job on the other core gets (issue
28.4: "never slower than the serial kernel (within 10 %) on the core it gets").

    NUMBA_NUM_THREADS=2 python benchmarks/shear_threads.py --seed 7 --rounds 3 --json
"""
from __future__ import annotations

import argparse
import json
import os
import statistics as st
import subprocess
import sys
import time

import numpy as np


def _busy():
    cpu = max(os.sched_getaffinity(0))
    return subprocess.Popen(["nice", "-n", "19", sys.executable, "-c",
                             f"import os; os.sched_setaffinity(0, {{{cpu}}})\nwhile True: pass"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--strain", type=float, default=0.30)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--busy", action="store_true", help="a nice-19 busy process on the last CPU")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.rounds < 1:
        ap.error(f"--rounds must be >= 1, got {a.rounds}")
    if a.n < 2 or not 0 < a.strain <= 1:
        ap.error(f"--n must be >= 2 and --strain in (0, 1], got {a.n}, {a.strain}")

    from grainlaw.dem.lab.samples import prepare
    from grainlaw.dem.lab.runner import run
    from grainlaw.constitutive.paths import triaxial_compression

    t0 = time.perf_counter()
    sample = prepare(a.n, dim=3, p0=100e3, mu_prep=0.0, mu=0.5, seed=a.seed, threads=2)
    prep_s = time.perf_counter() - t0
    path = triaxial_compression(100e3, strain=a.strain, rate=3.07)
    # one short run per thread count first: compilation or cache load is not timed
    for t in (1, 2):
        warm = sample.copy()
        warm.sim.threads = t
        run(warm, triaxial_compression(100e3, strain=0.001, rate=3.07), rate="path")

    times = {1: [], 2: []}
    cpu = {1: [], 2: []}
    ends = {}
    kernels = {}
    for r in range(a.rounds):
        order = (1, 2) if r % 2 == 0 else (2, 1)
        for t in order:
            s = sample.copy()
            s.sim.threads = t
            hog = _busy() if a.busy else None
            try:
                c0 = time.process_time()
                t1 = time.perf_counter()
                res = run(s, path, rate="path", record_every=0.001)
                times[t].append(time.perf_counter() - t1)
                cpu[t].append(time.process_time() - c0)
            finally:
                if hog is not None:
                    hog.kill()
                    hog.wait()
            ends[t] = (s.sim.stress.copy(), s.sim.positions.copy())
            kernels[t] = res.meta.get("threading", {})
    identical = bool(np.array_equal(ends[1][0], ends[2][0])
                     and np.array_equal(ends[1][1], ends[2][1]))
    out = dict(benchmark="shear_threads", n=a.n, seed=a.seed, strain=a.strain,
               rounds=a.rounds, busy=a.busy, prep_s=round(prep_s, 2),
               shear_s={str(t): dict(best=round(min(v), 2), median=round(st.median(v), 2),
                                     all=[round(x, 2) for x in v]) for t, v in times.items()},
               shear_cpu_s={str(t): round(st.median(v), 2) for t, v in cpu.items()},
               speedup_best=round(min(times[1]) / min(times[2]), 3),
               speedup_median=round(st.median(times[1]) / st.median(times[2]), 3),
               bit_identical=identical, threading={str(t): k for t, k in kernels.items()},
               load=[round(x, 2) for x in os.getloadavg()])
    print(json.dumps(out) if a.json else out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
