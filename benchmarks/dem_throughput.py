"""DEM throughput on the standard "peri-triax" scene (engine issue).

Periodic cube, N spheres with radii uniform in [0.7, 1.3] mm, density 2650 kg/m³,
kn = 1e5 N/m, ks = 0.75e5 N/m, Coulomb μ = 0.5 (0 while compacting), Cundall local damping
0.2, dt = 1.5076e-6 s; frictionless isotropic compaction to 100 kPa, then S steps of axial
compression at 3.07 1/s with both lateral stresses servo-held at 100 kPa — those S steps are
timed. ``--dim 2`` runs disks of unit thickness with kn = 1e8 N/m per metre (so that the
overlaps are as small as in 3D) and dt = 0.25 × the critical step.

    python benchmarks/dem_throughput.py --n 2000 --steps 2000 --threads 1 --json

``--clumps K`` times, in the same run and after the sphere figure, the same scene with
rigid K-member clumps instead of spheres (``dem.engine.clumps``): round(N/K) bodies, each
K members on the axis of a prolate spheroid of aspect 1.6 (seed 003's middle ratio) with
minor semi-axis 0.85 or 1.15 mm (half and half by number), random orientations, the same
law and loading, dt = 0.25 × the clumps' critical step. ``--clumps 1`` gives one-member
clumps, which ``Simulation`` runs as free spheres (``bodies_run_as_spheres``): bidisperse
spheres of radii 0.85 and 1.15 mm. It reports
``member_steps_per_s`` (member spheres × steps per second) and
``sphere_over_member`` = particle_steps_per_s / member_steps_per_s (issue 12's target:
≤ 1.5; ``sphere_over_member_cpu`` the same on CPU time, the figure to read on a loaded
machine).

With ``--threads`` ≥ 2 it also reports ``latency_ns``: the time to hand a cache line
between the first two CPUs, just before and after the best window (``two_threads.py``
explains why a two-thread figure means little without it).

``--reorder auto|on|off`` sets the engine's reordering of its rows along a Morton curve
(``Simulation(reorder=...)``; auto: on from ``REORDER_MIN_PARTICLES`` spheres), also for a
loaded packing (a packing made by an older tree carries no setting); ``reorders`` counts
them. ``--shear-strain X`` first shears the packing to axial strain X at 10× the timed
rate (μ = 0.5, the same servo), so that the timed steps run on an order the shear has
decayed (issue 28: "also after 30 % shear strain"); ``pre_shear_steps`` and
``pre_shear_cpu_s`` report it.

``--orthogonal`` compacts with the normal stresses servoed only (``compact(...,
shear_free=False)``), so that the cell stays the initial rectangular box, which LIGGGHTS'
periodic box can hold (the default compaction shears the cell by up to ~1 %); it is cached
apart, and ``peer_speed.py`` times it in all three codes.

``--shuffle`` times the packing with its rows in a random order (a new ``Simulation``
with ``sort=False`` on the same positions, radii and velocities; no contact history): the
order the reordering is there to repair, for ``--reorder on`` against ``off``.

``window_start`` and ``window_end`` give the scene's state just before the first and after
the last timed window (force-carrying contacts, mean stress p = tr σ / 3 and q = σ11 − σ22,
kPa; taken outside the windows): ``peer_speed.py`` compares them with Yade's and LIGGGHTS'.

Prints one JSON line. Compilation (or loading from the Numba cache) is excluded from the
timed window and reported as ``compile_s``. The compacted packing is cached under
``--cache`` (default benchmarks/.cache, keyed by the digest of ``dem/lab/packing.py`` and
``dem/lab/samples.py``) so repeated runs skip the compaction; ``--packing FILE`` times a given
compacted packing instead (``relative_speed.py`` hands the base tree's one to the current
tree, so that both time the same scene: particle-steps/s of two packings of one seed
differ by their pairs per particle).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path


def packing_path(cache, dim: int, n: int, seed: int, orthogonal: bool = False) -> Path:
    """Where the compacted packing of (dim, n, seed) is cached (``orthogonal``: the one
    compacted with ``--orthogonal``)."""
    # keyed by the sources of generation and compaction too: a packing made by other code
    # is another scene (seed 1 compacted by three versions: 2.975, 3.187, 3.236 pairs per
    # particle; round-off alone sends a compaction elsewhere)
    import hashlib
    import grainlaw.dem.lab.packing as _packing
    import grainlaw.dem.lab.samples as _samples
    tag = hashlib.sha1(Path(_packing.__file__).read_bytes()
                       + Path(_samples.__file__).read_bytes()).hexdigest()[:8]
    rect = "_rect" if orthogonal else ""
    return Path(cache) / f"peritriax_d{dim}_n{n}_s{seed}{rect}_{tag}.npz"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--dim", type=int, default=3, choices=(2, 3))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3, help="timed windows; the best is reported")
    ap.add_argument("--cache", default=str(Path(__file__).with_name(".cache")))
    ap.add_argument("--skin", type=float, default=None,
                    help="Verlet skin as a fraction of the mean radius (default: the engine's)")
    ap.add_argument("--clumps", type=int, default=0,
                    help="also time the scene with K-member clumps (0: spheres only)")
    ap.add_argument("--packing", default=None,
                    help="time this compacted packing (an engine checkpoint .npz, e.g. another "
                         "tree's cached one) instead of the cached or newly compacted one")
    ap.add_argument("--reorder", default="auto", choices=("auto", "on", "off"),
                    help="the engine's Morton reordering of its rows (default: the engine's)")
    ap.add_argument("--shear-strain", type=float, default=0.0,
                    help="shear to this axial strain (at 10x the rate) before the timed steps")
    ap.add_argument("--shuffle", action="store_true",
                    help="time the packing with its rows in a random order (sort=False)")
    ap.add_argument("--orthogonal", action="store_true",
                    help="compact with the normal stresses servoed only (shear_free=False): the "
                         "cell stays the initial rectangular box (the packing peer_speed.py "
                         "gives Yade and LIGGGHTS); cached apart")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not (0.0 <= args.shear_strain < 0.6):
        raise SystemExit(f"--shear-strain must be in [0, 0.6), got {args.shear_strain}")
    os.environ.setdefault("NUMBA_NUM_THREADS", str(max(args.threads, 1)))

    import numba
    from grainlaw.dem import (Simulation, ContactLaw, LinearNormal, CoulombTangential, ServoSettings)
    from grainlaw.dem.lab.packing import random_packing
    from grainlaw.dem.lab.samples import compact
    from grainlaw.dem.engine import layout as L
    from grainlaw.dem.engine.simulation import DEFAULT_SKIN_FRACTION
    from grainlaw.dem.engine import simulation as _simmod
    reorder = {"on": True, "off": False}.get(args.reorder,
                                              args.n >= getattr(_simmod, "REORDER_MIN_PARTICLES",
                                                                10**12))

    numba.set_num_threads(args.threads)
    kn = 1e5 if args.dim == 3 else 1e8
    law = ContactLaw(LinearNormal(kn=kn), CoulombTangential(mu=0.0, ks=0.75 * kn))
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    ck = packing_path(cache, args.dim, args.n, args.seed, args.orthogonal)
    if args.packing is not None:
        ck = Path(args.packing)
        if not ck.is_file():
            raise SystemExit(f"--packing: no such checkpoint {ck}")
    compaction_s = compaction_cpu_s = compaction_steps = None
    t0 = time.perf_counter()
    if ck.exists():
        sim = Simulation.load_checkpoint(ck)
        sim.threads = args.threads
        sim.run(1)  # loads/compiles the kernel outside the timed window
    else:
        parts, cell = random_packing(args.n, (0.7e-3, 1.3e-3), dim=args.dim, seed=args.seed)
        dt = 1.5076e-6 if args.dim == 3 else None
        sim = Simulation(parts, cell, law, local_damping=0.2, dt=dt, threads=args.threads,
                         servo=ServoSettings(gain=0.05, max_rate=2.0))
        if hasattr(sim, "set_reorder"):
            sim.set_reorder(reorder)
        sim.run(1)
        tc = time.perf_counter()
        cpu = time.process_time()
        compaction_steps = compact(sim, 100e3, tol_stress=0.005, tol_unbalanced=0.01,
                                   shear_free=not args.orthogonal)
        compaction_s = time.perf_counter() - tc
        compaction_cpu_s = time.process_time() - cpu
        sim.save_checkpoint(ck)
    compile_s = time.perf_counter() - t0 - (compaction_s or 0.0)
    if args.shuffle:
        import numpy as np
        from grainlaw.dem import Particles
        perm = np.random.default_rng(args.seed).permutation(sim.n)
        p = Particles(sim.dim, sim.positions[perm], sim.radius[perm],
                      sim.particles.density[perm], sim.velocities[perm],
                      sim.angular_velocities[perm])
        kw = {"reorder": reorder} if hasattr(sim, "set_reorder") else {}
        sim = Simulation(p, sim.cell, law, local_damping=0.2, dt=sim.dt, threads=args.threads,
                         sort=False, **kw)
        sim.control_isotropic(100e3)
        sim.run(1)
    if hasattr(sim, "set_reorder"):
        sim.set_reorder(reorder)
    skin = DEFAULT_SKIN_FRACTION if args.skin is None else args.skin
    sim.skin = skin * float(sim.radius.mean())
    sim.state.acc[L.A_REBUILD] = 1.0
    phi = 1.0 - sim.porosity
    sim.set_friction(0.5)
    sim.mark_reference()
    lateral = {"22": 100e3, "33": 100e3} if args.dim == 3 else {"22": 100e3}
    sim.control(strain_rate={"11": 3.07}, stress=lateral,
                servo=ServoSettings(gain=0.05, max_rate=20.0))
    sim.run(1)  # the kernel variant for this thread count, compiled outside the window
    pre_steps = pre_cpu = None
    if args.shear_strain > 0:
        sim.control(strain_rate={"11": 30.7}, stress=lateral,
                    servo=ServoSettings(gain=0.05, max_rate=20.0))
        c = time.process_time()
        s0 = sim.step
        sim.run(10_000_000, until=("strain", "11", args.shear_strain))
        pre_steps, pre_cpu = sim.step - s0, round(time.process_time() - c, 2)
        sim.control(strain_rate={"11": 3.07}, stress=lateral,
                    servo=ServoSettings(gain=0.05, max_rate=20.0))
        sim.run(1)
    state_start = _scene_state(sim)
    best = float("inf")
    reb0 = int(sim.state.acc[L.A_NREB])
    cpu_best = float("inf")
    probe, latency = None, []
    cpus = sorted(os.sched_getaffinity(0))
    if args.threads >= 2 and len(cpus) >= 2:
        # two threads gain with the speed of a cache line between the CPUs (two_threads.py)
        import tempfile
        sys.path.insert(0, str(Path(__file__).parent))
        from two_threads import _latency_probe
        probe_dir = tempfile.TemporaryDirectory()
        probe = _latency_probe(probe_dir.name, cpus)
    for _ in range(args.repeat):
        lat0 = probe() if probe else None
        t = time.perf_counter()
        c = time.process_time()
        sim.run(args.steps, chunk=args.steps)
        wall = time.perf_counter() - t
        cpu_best = min(cpu_best, time.process_time() - c)
        if wall < best:
            best = wall
            latency = None if probe is None else [lat0, probe()]
    state_end = _scene_state(sim)
    coord = sim.coordination()
    nbytes = sum(a.nbytes for a in sim.state.as_dict().values())
    out = {
        "particle_steps_per_s": args.n * args.steps / best,
        "particle_steps_per_cpu_s": args.n * args.steps / cpu_best,
        "coordination": coord["Z"],
        "n": args.n, "steps": args.steps, "threads": args.threads, "dt": sim.dt,
        "dim": args.dim, "compile_s": round(compile_s, 3),
        "wall_s": round(best, 4), "packing_fraction": round(phi, 4),
        "bytes_per_particle": round(nbytes / args.n, 1),
        "pairs_per_particle": round(float(sim.state.acc[L.A_NPAIRS]) / args.n, 3),
        "skin_over_rmean": round(sim.skin / float(sim.radius.mean()), 3),
        "steps_per_rebuild": round(args.repeat * args.steps / max(1, int(sim.state.acc[L.A_NREB]) - reb0), 1),
        "compaction_s": None if compaction_s is None else round(compaction_s, 2),
        "compaction_cpu_s": None if compaction_cpu_s is None else round(compaction_cpu_s, 2),
        "compaction_steps": compaction_steps,
        "q_kpa": round((sim.stress[0, 0] - sim.stress[1, 1]) / 1e3, 2),
        "threading": sim.threading(),
        "reorders": getattr(sim, "reorders", None),
        "reorder": reorder if hasattr(sim, "set_reorder") else None,
        "shear_strain": args.shear_strain, "shuffle": args.shuffle, "pre_shear_steps": pre_steps,
        "pre_shear_cpu_s": pre_cpu, "load": round(os.getloadavg()[0], 2),
        # ns to hand a cache line between the first two CPUs, before and after the best
        # window (threads >= 2 and a C compiler; see two_threads.py)
        "latency_ns": latency or None,
        "window_start": state_start, "window_end": state_end,
    }
    if args.clumps:
        out.update(_clump_scene(args, cache, out["particle_steps_per_s"],
                                out["particle_steps_per_cpu_s"]))
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>22}: {v}")


def _scene_state(sim) -> dict:
    """Force-carrying contacts and the contact stress's p = tr σ / dim and q = σ11 − σ22,
    kPa (compression positive), of the last step."""
    s = sim.stress
    d = sim.dim
    return {"contacts": int(sim.coordination()["contacts"]),
            "p_kpa": round(float(sum(s[i, i] for i in range(d))) / d / 1e3, 4),
            "q_kpa": round(float(s[0, 0] - s[1, 1]) / 1e3, 4)}


def _clump_scene(args, cache, sphere_rate, sphere_cpu_rate):
    from grainlaw.dem import Simulation, ServoSettings
    from grainlaw.dem.engine import layout as L
    from grainlaw.dem.lab.shapes import spheroid_clump
    from grainlaw.dem.lab.clump_packing import random_clumps, clump_simulation, compact_clumps

    k = args.clumps
    if not (1 <= k <= 64):
        raise SystemExit("--clumps K needs 1 <= K <= 64")
    nb = max(1, round(args.n / k))
    ck = cache / f"clumps_k{k}_d{args.dim}_n{args.n}_s{args.seed}.npz"
    compaction_s = None
    if ck.exists():
        sim = Simulation.load_checkpoint(ck)
    else:
        shapes = [spheroid_clump(1.6, k, radius=r, dim=args.dim) for r in (0.85e-3, 1.15e-3)]
        cl, cell = random_clumps(nb, shapes, dim=args.dim, seed=args.seed)
        kn = 1e5 if args.dim == 3 else 1e8
        sim = clump_simulation(cl, cell, kn=kn, ks=0.75 * kn, mu=0.0, local_damping=0.2,
                               threads=args.threads)
        t = time.perf_counter()
        compact_clumps(sim, 100e3, tol_stress=0.005, tol_unbalanced=0.01)
        compaction_s = time.perf_counter() - t
        sim.save_checkpoint(ck)
    sim.threads = args.threads
    sim.set_friction(0.5)
    sim.mark_reference()
    lateral = {"22": 100e3, "33": 100e3} if args.dim == 3 else {"22": 100e3}
    sim.control(strain_rate={"11": 3.07}, stress=lateral,
                servo=ServoSettings(gain=0.05, max_rate=20.0))
    sim.run(1)
    best = float("inf")
    cpu = float("inf")
    for _ in range(args.repeat):
        t = time.perf_counter()
        c = time.process_time()
        sim.run(args.steps, chunk=args.steps)
        best = min(best, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    nm = sim.n
    rate = nm * args.steps / best
    return {"clumps": k, "bodies": sim.n_bodies, "members": nm,
            "bodies_run_as_spheres": int(len(sim.clump_spheres)),
            "member_steps_per_s": rate, "member_steps_per_cpu_s": nm * args.steps / cpu,
            "sphere_over_member": round(sphere_rate / rate, 3),
            "sphere_over_member_cpu": round(sphere_cpu_rate * cpu / (nm * args.steps), 3),
            "clump_wall_s": round(best, 4), "clump_dt": sim.dt,
            "clump_packing_fraction": round(1.0 - sim.porosity, 4),
            "clump_pairs_per_member": round(float(sim.state.acc[L.A_NPAIRS]) / nm, 3),
            "clump_compaction_s": None if compaction_s is None else round(compaction_s, 2)}


if __name__ == "__main__":
    sys.exit(main())
