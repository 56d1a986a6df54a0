"""The neighbour-list rebuild alone: serial and parallel compilations, 1 and 2 threads.

    python benchmarks/rebuild_speed.py --packing FILE [--repeat 50] [--threads 2] --json

Loads a compacted packing (an engine checkpoint, e.g. the one ``dem_throughput.py`` caches),
and times ``pairs.build_pairs`` + ``pairs.build_adjacency`` (serial compilation) and
``build_pairs_parallel`` + the adjacency of the parallel compilation (where the tree has
one) on 1 and ``--threads`` threads, carrying the packing's own pair list and history as
the old list: what one rebuild of a run costs. Best and median of ``--repeat`` calls, wall
seconds (threads share nothing but the machine: read a two-thread figure with the load,
which is printed). Runs on older trees too (``PYTHONPATH`` the tree): it uses what
``dem.engine.pairs`` has.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--packing", required=True, help="an engine checkpoint (.npz)")
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.repeat < 3:
        raise SystemExit(f"--repeat must be >= 3, got {a.repeat}")
    os.environ.setdefault("NUMBA_NUM_THREADS", str(max(a.threads, 1)))
    import numba
    import numpy as np
    from grainlaw.dem import Simulation
    from grainlaw.dem.engine import pairs

    sim = Simulation.load_checkpoint(a.packing)
    sim.run(1)                        # a list to carry, positions wrapped
    st = sim.state
    n = st.pdat.shape[0]
    cap = st.capacity
    new_ij = np.zeros((cap, 3), np.int32)
    new_hist = np.zeros((st.hs.shape[0], cap))
    new_off = np.zeros(n + 1, np.int64)
    adj_off = np.zeros(n + 1, np.int64)
    adj = np.zeros(cap, np.int32)
    adj_par = pairs.build_adjacency

    def once(build, adjacency):
        t = time.perf_counter()
        cnt = build(st.pdat, st.grp, st.h, sim.dim, sim.skin, st.pij, st.hs, st.pair_off,
                    new_ij, new_hist, new_off)
        adjacency(new_ij, cnt, n, adj_off, adj)
        return time.perf_counter() - t

    out = {"benchmark": "rebuild_speed", "n": n, "pairs": int(st.npairs),
           "tree": os.environ.get("PYTHONPATH", "")[-40:]}
    runs = [("serial_1t", pairs.build_pairs, pairs.build_adjacency, 1),
            ("parallel_1t", pairs.build_pairs_parallel, adj_par, 1),
            (f"parallel_{a.threads}t", pairs.build_pairs_parallel, adj_par, a.threads)]
    out["load"] = [round(os.getloadavg()[0], 2)]
    for name, build, adjacency, nt in runs:
        numba.set_num_threads(min(nt, numba.config.NUMBA_NUM_THREADS))
        once(build, adjacency)       # compile or load
        ts = [once(build, adjacency) for _ in range(a.repeat)]
        out[name] = {"best_ms": round(1e3 * min(ts), 3),
                     "median_ms": round(1e3 * statistics.median(ts), 3)}
    out["speedup_best"] = round(out["serial_1t"]["best_ms"]
                                / out[f"parallel_{a.threads}t"]["best_ms"], 3)
    out["speedup_median"] = round(out["serial_1t"]["median_ms"]
                                  / out[f"parallel_{a.threads}t"]["median_ms"], 3)
    out["load"].append(round(os.getloadavg()[0], 2))
    if a.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>24}: {v}")


if __name__ == "__main__":
    sys.exit(main())
