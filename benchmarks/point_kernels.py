"""One point or a few: the serial twins of the batch kernels against the parallel ones.

``update`` of one point and the material-point driver (``run_path``) run on the serial
twins (``_kernels.implicit_serial_*``, ``explicit_serial``, ``_sand_kernels.sand_serial_*``),
any batch of ``_kernels.PARALLEL_MIN_POINTS`` points or more on the parallel kernels. This
script measures the crossover that constant stands for: the wall time of one
``update_batch`` call of N identical points (N = 1, 2, 4, ... 128) with the serial and
with the parallel kernel (both forced through ``PARALLEL_MIN_POINTS``), for modified
Cam-clay (implicit) and the Dafalias-Manzari model (explicit substepping), best of 7
repeats of 200 calls, warm cache.

    python benchmarks/point_kernels.py [--json] [--max-n 128]

Prints one JSON line with ``--json`` (microseconds per call, per model and N, and the
threading layer and thread count it ran with); a table otherwise. The driver's own
speed-up (one point per increment) is a ``run_path`` timing: docs/performance.md.
"""
import argparse
import json
import sys
import time

import numpy as np


def per_call_us(update_batch, model, sig, sv, de, repeats=7, calls=200):
    update_batch(sig, sv, de, model, convention="soil")
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            update_batch(sig, sv, de, model, convention="soil")
        best = min(best, (time.perf_counter() - t0) / calls)
    return round(best * 1e6, 2)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--max-n", type=int, default=128, help="largest N (points per call)")
    a = ap.parse_args(argv)
    if a.max_n < 1:
        raise SystemExit(f"--max-n must be >= 1, got {a.max_n}")
    import numba
    from grainlaw.constitutive import model as M, _kernels as K
    from grainlaw.constitutive.sand import TOYOURA
    mcc = M.CriticalStateModel(M.HypoElastic(kappa=0.05, nu=0.25), M.MCC(1.2),
                               M.Hardening(0.2))
    cases = (("mcc_implicit", mcc, mcc.initial_state(p0=100e3, e0=0.8, q0=50e3), 1e-3),
             ("dm_explicit", TOYOURA, TOYOURA.initial_state(p0=100e3, e0=0.8), 1e-4))
    keep = K.PARALLEL_MIN_POINTS
    ns = [n for n in (1, 2, 4, 8, 16, 32, 64, 128, 256, 512) if n <= a.max_n]
    res = {}
    try:
        for name, model, (s1, v1), de0 in cases:
            rows = {}
            for n in ns:
                sig, sv = np.tile(s1, (n, 1)), np.tile(v1, (n, 1))
                de = np.tile(np.array([-0.5, -0.5, 1.0, 0, 0, 0]) * de0, (n, 1))
                row = {}
                for label, limit in (("serial_us", sys.maxsize), ("parallel_us", 0)):
                    K.PARALLEL_MIN_POINTS = limit
                    row[label] = per_call_us(M.update_batch, model, sig, sv, de)
                row["parallel_over_serial"] = round(row["parallel_us"] / row["serial_us"], 3)
                rows[n] = row
                print(name, n, row, file=sys.stderr, flush=True)
            res[name] = rows
    finally:
        K.PARALLEL_MIN_POINTS = keep
    out = {"benchmark": "point_kernels", "threading_layer": numba.threading_layer(),
           "threads": numba.get_num_threads(), "parallel_min_points": keep, "per_call": res}
    if a.json:
        print(json.dumps(out))
    else:
        for name, rows in res.items():
            for n, r in rows.items():
                print(f"{name:13s} N={n:4d}  serial {r['serial_us']:9.2f} us  parallel "
                      f"{r['parallel_us']:9.2f} us  parallel/serial "
                      f"{r['parallel_over_serial']:.2f}")


if __name__ == "__main__":
    main()
