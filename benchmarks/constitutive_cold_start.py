"""Cold start of the constitutive kernels: each model's first ``update`` in a fresh
subprocess with an empty Numba cache (``NUMBA_CACHE_DIR`` set to a new temporary folder),
as a new user or an FE code importing grainlaw meets it.

For each model (``mcc``, ``occ``, ``s``: Cam-clay family and S surface, implicit and
explicit; ``dm``: Dafalias-Manzari, explicit substepping) the child process reports the
CPU seconds of the import and ``initial_state`` (which compiles the yield function),
the CPU and wall seconds of the first ``update`` (compile + call) and of a
second call, and the names of the Numba dispatchers of ``_kernels`` and
``_sand_kernels`` that hold a compiled signature afterwards (``nopython_signatures``):
one model's update must not compile another model's kernels.

    python benchmarks/constitutive_cold_start.py [--json] [--models mcc,s,dm]
        [--integrator implicit] [--warm]

``--warm`` runs every child twice on the same cache folder and reports the second (the
cached load). Prints one JSON line with ``--json``; a table otherwise.

    python benchmarks/constitutive_cold_start.py --chart OUT.png --points POINTS.json

draws the compile-time against steady-state-speed chart of docs/performance.md from a
JSON list of points ``{"label", "model", "compile_s", "updates_per_s"}`` (one per
compilation choice measured; compile_s = first-update CPU seconds of this benchmark,
updates_per_s of benchmarks/constitutive_speed.py).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))

CHILD = r"""
import json, sys, time
t0 = time.process_time(); w0 = time.perf_counter()
import numpy as np
from grainlaw.constitutive import model as M
which, integ = sys.argv[1], sys.argv[2]
if which == "dm":
    from grainlaw.constitutive.sand import TOYOURA as m
    sig, sv = m.initial_state(p0=100e3, e0=0.8)
    de = np.array([-0.5e-4, -0.5e-4, 1e-4, 0, 0, 0])
    integ = None if integ == "default" else integ
else:
    surf = {"mcc": M.MCC(1.2), "occ": M.OCC(1.2), "s": M.SSurface(k=1.31, n=0.7)}[which]
    m = M.CriticalStateModel(M.HypoElastic(kappa=0.05, nu=0.25), surf, M.Hardening(0.2))
    sig, sv = m.initial_state(p0=100e3, e0=0.8, q0=50e3)
    de = np.array([-0.5e-3, -0.5e-3, 1e-3, 0, 0, 0])
    integ = None if integ == "default" else integ
t1 = time.process_time(); w1 = time.perf_counter()
r = M.update(sig, sv, de, m, integrator=integ, convention="soil")
t2 = time.process_time(); w2 = time.perf_counter()
M.update(sig, sv, de, m, integrator=integ, convention="soil")
t3 = time.process_time()
from numba.core.registry import CPUDispatcher
compiled = []
for modname in ("grainlaw.constitutive._kernels", "grainlaw.constitutive._sand_kernels"):
    mod = sys.modules.get(modname)
    if mod is None:
        continue
    for k, v in vars(mod).items():
        if isinstance(v, CPUDispatcher) and v.nopython_signatures:
            compiled.append(modname.rsplit(".", 1)[1] + "." + k)
print(json.dumps({"import_and_state_cpu_s": t1 - t0, "first_update_cpu_s": t2 - t1,
                  "first_update_wall_s": w2 - w1, "second_update_cpu_s": t3 - t2,
                  "status": int(r.status), "compiled": sorted(compiled)}))
"""


def run_child(which, integrator, cache_dir, tree=ROOT):
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, "-c", CHILD, which, integrator], env=env,
                         cwd=tree, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def chart(points, path):
    """Compile seconds (x) against updates/s (y), one marker per choice, per model."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for model in sorted({p["model"] for p in points}):
        pts = [p for p in points if p["model"] == model]
        # markers only: the points were measured on different days, and a line would read
        # as a trade-off curve between them
        ax.plot([p["compile_s"] for p in pts], [p["updates_per_s"] for p in pts], "o",
                label=model)
        for p in pts:
            ax.annotate(p["label"], (p["compile_s"], p["updates_per_s"]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
    ax.set_xlabel("first update in a fresh process, empty cache (CPU s)")
    ax.set_ylabel("steady state, one thread (updates/s)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--models", default="mcc,s,dm")
    ap.add_argument("--integrator", default="default",
                    help="implicit | explicit (Cam-clay family), explicit | "
                         "cutting_plane (dm), default: each model's default")
    ap.add_argument("--warm", action="store_true")
    ap.add_argument("--tree", default=ROOT, help="the checkout to measure")
    ap.add_argument("--chart", help="write the compile-vs-speed chart to this PNG")
    ap.add_argument("--points", help="JSON list of chart points (with --chart)")
    a = ap.parse_args(argv)
    if a.chart:
        with open(a.points) as f:
            chart(json.load(f), a.chart)
        return
    res = {}
    for which in a.models.split(","):
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as d:
            r = run_child(which, a.integrator, d, a.tree)
            if a.warm:
                r = run_child(which, a.integrator, d, a.tree)
        res[which] = r
        print(which, json.dumps(r), file=sys.stderr, flush=True)
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = None
    out = {"benchmark": "constitutive_cold_start", "integrator": a.integrator,
           "warm": a.warm, "load": load, "models": res}
    if a.json:
        print(json.dumps(out))
    else:
        for k, r in res.items():
            print(f"{k:4s} import + initial_state {r['import_and_state_cpu_s']:6.2f} s  "
                  f"first update {r['first_update_cpu_s']:7.2f} s CPU "
                  f"({r['first_update_wall_s']:.2f} s wall)  then {1e3 * r['second_update_cpu_s']:.2f} ms  compiled: "
                  f"{', '.join(r['compiled'])}")


if __name__ == "__main__":
    main()
