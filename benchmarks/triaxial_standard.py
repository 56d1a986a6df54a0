"""Standard drained triaxial test on the "peri-triax" scene (issue 3, Benchmark).

N = 2000 spheres, radii uniform 0.7–1.3 mm, ρ = 2650 kg/m³, kn = 1e5 N/m, ks = 0.75e5 N/m,
Cundall damping 0.2, dt = 1.5076e-6 s; frictionless isotropic compaction to 100 kPa, then
μ = 0.5 and axial compression (axis 3) to 30 % axial strain at 3.07 1/s (inertia number
1e-3 for d = 2 mm) with both lateral stresses servo-held at 100 kPa.

    python benchmarks/triaxial_standard.py --json [--seeds 0-4] [--n 2000] [--out DIR]
    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/triaxial_standard.py --compile-only --json
    python benchmarks/triaxial_standard.py --chart docs/img/dem_cold_start.png \
        --points docs/img/dem_cold_start_points.json

With one seed (``--seed K``, default 0) it prints one JSON line: wall_s (preparation +
shearing, s, JIT excluded), compile_s (JIT compile or cache load, wall s; with an empty
``NUMBA_CACHE_DIR`` the cold start a new user waits for), compile_cpu_s (the same in CPU
s of this process, the figure to read on a loaded machine), prep_s, shear_s, steps
(shearing steps), e0, eta0 (q/p of the prepared sample, all six stress components),
peak_stress_ratio (max q/p), strain_at_peak, cs_stress_ratio (mean q/p over the last sixth
of the axial strain, 25–30 % at 30 %: ``Result.critical_state``, the one critical-state
window), e_cs (mean void ratio there), ev_end (volumetric strain, compression positive),
Z_cs, servo_error_max (lateral stress error / 100 kPa after 1 % strain), compaction_steps,
threading (kernel, threads, Numba layer, launch cost). With ``--seeds A-B`` (or a comma
list) it prints one JSON line with ``per_seed`` (those figures for each seed) and ``spread`` (min, max, mean
of wall_s, prep_s, shear_s, compaction_steps, e0, peak_stress_ratio, cs_stress_ratio).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numba
import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seeds", default=None, help="several seeds: 0-4 or 0,3,7")
    ap.add_argument("--threads", type=int, default=None, help="DEM threads (default Numba's)")
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--strain", type=float, default=0.30)
    ap.add_argument("--rate", type=float, default=3.07, help="axial strain rate, 1/s")
    ap.add_argument("--out", default=None, help="directory for the result files")
    ap.add_argument("--compile-only", action="store_true",
                    help="stop after the compilation: print compile_s, compile_cpu_s, kernels")
    ap.add_argument("--chart", help="write the compile-vs-speed chart to this PNG (no run)")
    ap.add_argument("--points", help="JSON list of chart points (with --chart)")
    a = ap.parse_args(argv)
    if a.chart:
        if not a.points:
            ap.error("--chart needs --points (a JSON list of measured choices)")
        with open(a.points) as f:
            chart(json.load(f), a.chart)
        return 0

    t0 = time.perf_counter()
    c0 = time.process_time()
    from grainlaw.dem import Simulation, ContactLaw, LinearNormal, CoulombTangential
    from grainlaw.dem.engine import PARALLEL_MIN_PARTICLES
    from grainlaw.dem.lab.packing import random_packing
    # JIT compile (or load from cache) on a tiny packing so the timings below are the physics
    p, c = random_packing(30, seed=1)
    s = Simulation(p, c, ContactLaw(LinearNormal(kn=1e5), CoulombTangential(mu=0.5, ks=0.75e5)),
                   local_damping=0.2)
    s.control(stress={"11": 1e3, "22": 1e3, "33": 1e3})
    # the compilation the run will use (one kernel serves both laws): with threads to share
    # and a fast threading layer the engine runs its parallel compilation for 2000 spheres,
    # on one thread too when it times the alternative; else the serial one
    from grainlaw.dem.engine import threads as _threads
    nthreads = a.threads or numba.get_num_threads()
    s.threads = a.threads
    s.kernel_choice = ("parallel" if nthreads > 1 and a.n >= PARALLEL_MIN_PARTICLES
                       and _threads.health()["fast"] else "serial")
    for mu in (0.5, 0.0):      # the shearing's law and the frictionless compaction's
        s.set_friction(mu)
        s.run(10)
    from grainlaw.dem.lab.samples import prepare
    from grainlaw.dem.lab.runner import run
    from grainlaw.constitutive.paths import triaxial_compression
    compile_s = time.perf_counter() - t0
    compile_cpu_s = time.process_time() - c0
    if a.compile_only:
        from grainlaw.dem.engine import step as _step
        out = dict(compile_s=round(compile_s, 2), compile_cpu_s=round(compile_cpu_s, 2),
                   kernels=[k.py_func.__name__ for k in _step._kernels.values()],
                   threads=nthreads, numba_cache_dir=numba.config.CACHE_DIR or None)
        print(json.dumps(out) if a.json else out)
        return 0

    seeds = [a.seed] if a.seeds is None else parse_seeds(a.seeds)
    rows = [_one(a, seed, prepare, run, triaxial_compression, compile_s, compile_cpu_s)
            for seed in seeds]
    if len(rows) == 1:
        out = rows[0]
    else:
        keys = ("wall_s", "prep_s", "shear_s", "compaction_steps", "e0", "peak_stress_ratio",
                "cs_stress_ratio")
        out = dict(n=a.n, seeds=seeds, compile_s=round(compile_s, 2),
                   compile_cpu_s=round(compile_cpu_s, 2), per_seed=rows,
                   spread={k: dict(min=min(r[k] for r in rows), max=max(r[k] for r in rows),
                                   mean=round(float(np.mean([r[k] for r in rows])), 4))
                           for k in keys})
    if a.json:
        print(json.dumps(out))
    else:
        for kk, v in out.items():
            print(f"{kk:>20s}  {v}")
    return 0


def chart(points, path):
    """Cold compile (x, CPU s) against the speed of the steps a choice changes (y, relative
    to the reference tree), one marker per measured choice: a point carries ``label``,
    ``compile_cpu_s``, ``speed``, ``kept`` (whether the tree took it) and optionally
    ``offset`` (of its label, points)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.2, 4.4))
    for p in points:
        # markers only: each point is one tree, not a curve of a tuning knob
        ax.plot(p["compile_cpu_s"], p["speed"], "o" if p["kept"] else "x",
                color="C0" if p["kept"] else "C3", ms=8)
        ax.annotate(p["label"], (p["compile_cpu_s"], p["speed"]), fontsize=7,
                    xytext=p.get("offset", (5, 4)), textcoords="offset points")
    ax.axvline(20.0, color="0.5", ls="--")
    ax.text(20.3, ax.get_ylim()[0], "target 20 s", color="0.4", fontsize=8, va="bottom")
    ax.set_xlabel("cold compile before the first standard triaxial test, CPU s "
                  "(2 threads, empty Numba cache)")
    ax.set_ylabel("speed of the steps it changes / reference (CPU)")
    ax.set_xlim(0, max(p["compile_cpu_s"] for p in points) * 1.25)
    ax.set_ylim(0.4, 1.2)
    ax.grid(alpha=0.3)
    ax.set_title("DEM cold start: o kept, x measured and not kept", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def parse_seeds(text):
    """Seeds from "0-4", "0,3,7" or a mix ("0-2,5"); also used by prep_time_step.py."""
    out = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = part.split("-")
            out += list(range(int(lo), int(hi) + 1))
        else:
            out.append(int(part))
    return out


def _one(a, seed, prepare, run, triaxial_compression, compile_s, compile_cpu_s):
    t1 = time.perf_counter()
    sample = prepare(a.n, dim=3, p0=100e3, mu_prep=0.0, mu=0.5, seed=seed, threads=a.threads)
    prep_s = time.perf_counter() - t1
    t2 = time.perf_counter()
    res = run(sample, triaxial_compression(100e3, strain=a.strain, rate=a.rate), rate="path",
              record_every=0.001, out=None if a.out is None else f"{a.out}/seed{seed}")
    shear_s = time.perf_counter() - t2
    ea = res.axial_strain
    # the critical state over the last sixth of the test (25-30 % at 30 %): Result's window
    cs = res.critical_state(window=a.strain / 6)
    after = ea > 0.01
    out = dict(wall_s=round(prep_s + shear_s, 2), compile_s=round(compile_s, 2),
               compile_cpu_s=round(compile_cpu_s, 2),
               prep_s=round(prep_s, 2), shear_s=round(shear_s, 2), steps=int(res.meta["steps"]),
               n=a.n, seed=seed, e0=round(sample.e0, 4), Z0=round(sample.meta["Z0"], 3),
               eta0=round(sample.meta["eta0"], 4),
               peak_stress_ratio=round(cs["eta_peak"], 4),
               strain_at_peak=round(cs["strain_at_peak"], 4),
               cs_stress_ratio=round(cs["eta_cs"], 4), e_cs=round(cs["e_cs"], 4),
               ev_end=round(cs["ev_end"], 4), Z_cs=round(cs["Z_cs"], 3),
               servo_error_max=round(float(np.nanmax(res.servo_error[after])), 5),
               servo_error_mean=round(float(np.nanmean(res.servo_error[after])), 5),
               compaction_steps=int(sample.meta["compaction_steps"]),
               threading=res.meta.get("threading", sample.sim.threading()))
    return out


if __name__ == "__main__":
    sys.exit(main())
