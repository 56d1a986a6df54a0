"""Yade's run of the peri-triax scene of ``benchmarks/dem_throughput.py`` (``peer_speed.py``).

    yade -j1 -n -x benchmarks/peers/yade_peritriax.py SCENE.json [--steps S] [--warmup W]
        [--verlet V] [--law frict|viscel] [--glob-update G] [--servo 1|0]

SCENE.json is the packing ``peer_speed.py`` exports from grainlaw's compacted checkpoint
(cell, centres, radii, velocities, spins) with the scene's parameters. The run:

* periodic cell = grainlaw's cell (its columns are the cell vectors, as Yade's ``hSize``);
  spheres of density ``density`` (``utils.sphere``: m = 4/3 π r³ ρ, I = 2/5 m r², as
  grainlaw), with grainlaw's velocities and spins;
* contact law ``--law frict`` (default): Yade's usual ``FrictMat`` +
  ``Ip2_FrictMat_FrictMat_FrictPhys`` + ``Law2_ScGeom_FrictPhys_CundallStrack`` (normal
  spring kn × overlap, incremental shear spring ks, Coulomb cap tan φ = μ). That Ip2 makes
  kn = 2 Ea ra Eb rb / (Ea ra + Eb rb) and ks = 2 Ea ra νa Eb rb νb / (Ea ra νa + Eb rb νb)
  (pkg/dem/FrictPhys.cpp), so each sphere gets a material of its own with E = kn / r and
  ν = ks / kn: every pair then has the scene's kn and ks exactly, as in grainlaw.
  ``--law viscel``: ``ViscElMat`` with explicit kn, ks and zero dashpots
  (``Law2_ScGeom_ViscElPhys_Basic``; its Ip2 puts the two materials' values in series, so
  each gets 2 kn and 2 ks); its shear spring is loaded from the relative velocity, and in
  this periodic cell the packing came out softer in shear (q 9.1–10.9 kPa after 100 steps
  against 16.5–21.2 kPa with ``frict``, grainlaw 20.7), so it is not the default;
* Cundall local damping 0.2 (``NewtonIntegrator(damping=...)``, the same non-viscous
  damping as grainlaw's, applied by Yade to the fluctuating velocity);
* ``PeriTriaxController``: x strain-controlled at the true strain rate −``strain_rate``
  (the goal is a strain far beyond the run, so the rate stays at its cap
  ``maxStrainRate[0]``), y and z stress-controlled at −``lateral_stress`` (Yade's stresses
  are tension-positive), cap 20 1/s as grainlaw's servo; ``globUpdate`` = ``--glob-update``
  (how often it recomputes the stress from the interactions; Yade's default is 5; between
  updates it predicts the stress from the stiffness, and with 5 it lags: q after 100 steps
  16.5 kPa against 21.2 with 1 and grainlaw's 20.7); ``--servo 0``: y and z held at their
  length instead;
* ``O.dt`` = the scene's dt; ``InsertionSortCollider`` with ``verletDist`` = ``--verlet``
  (m if > 0, × the smallest radius if < 0, Yade's convention; Yade's default is −0.5).

After ``--warmup`` steps (grainlaw also runs 2 before its window: one that loads the kernel,
one that switches the control on) it records the force-carrying contacts and the Love–Weber
stress (``utils.getStress``), times ``O.run(S, True)`` (wall: ``time.perf_counter``, CPU:
``time.process_time`` over all of Yade's threads), records them again and prints one JSON
line.
"""
import argparse
import json
import math
import os
import sys
import time

from yade import (O, utils, Matrix3, Vector3, ViscElMat, FrictMat, ForceResetter,
                  InsertionSortCollider, Bo1_Sphere_Aabb, InteractionLoop,
                  Ig2_Sphere_Sphere_ScGeom, Ip2_ViscElMat_ViscElMat_ViscElPhys,
                  Law2_ScGeom_ViscElPhys_Basic, Ip2_FrictMat_FrictMat_FrictPhys,
                  Law2_ScGeom_FrictPhys_CundallStrack, PeriTriaxController,
                  NewtonIntegrator)
import yade


def scene_state():
    """Force-carrying contacts, p = −tr σ / 3 and q = −(σxx − σyy), kPa (compression +)."""
    c = 0
    for i in O.interactions:
        if i.isReal and i.phys.normalForce.squaredNorm() > 0:
            c += 1
    s = utils.getStress()
    return {"contacts": c, "p_kpa": round(-(s[0, 0] + s[1, 1] + s[2, 2]) / 3e3, 4),
            "q_kpa": round(-(s[0, 0] - s[1, 1]) / 1e3, 4)}


def main(argv):
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--verlet", type=float, default=-0.5)
    ap.add_argument("--law", default="frict", choices=("frict", "viscel"))
    ap.add_argument("--servo", type=int, default=1, help="0: y and z held at their length")
    ap.add_argument("--glob-update", type=int, default=5,
                    help="PeriTriaxController.globUpdate (Yade's default 5)")
    args = ap.parse_args(argv)
    with open(args.scene) as f:
        sc = json.load(f)
    kn, ks, mu = sc["kn"], sc["ks"], sc["mu"]
    O.periodic = True
    # grainlaw's cell has the cell vectors as columns, as Yade's hSize
    O.cell.hSize = Matrix3(*[v for row in sc["cell"] for v in row])
    if args.law == "viscel":
        mat = O.materials.append(ViscElMat(kn=2 * kn, ks=2 * ks, cn=0.0, cs=0.0,
                                           frictionAngle=math.atan(mu),
                                           density=sc["density"]))
        ip2, law2 = Ip2_ViscElMat_ViscElMat_ViscElPhys(), Law2_ScGeom_ViscElPhys_Basic()
    else:
        # Ip2_FrictMat_FrictMat_FrictPhys: kn = 2 Ea ra Eb rb / (Ea ra + Eb rb) and
        # ks = 2 Ea ra νa Eb rb νb / (Ea ra νa + Eb rb νb); one material per sphere with
        # E = kn / r and ν = ks / kn makes every pair's kn and ks the scene's constants
        mats = [O.materials.append(FrictMat(young=kn / r, poisson=ks / kn,
                                            frictionAngle=math.atan(mu),
                                            density=sc["density"])) for r in sc["r"]]
        ip2, law2 = Ip2_FrictMat_FrictMat_FrictPhys(), Law2_ScGeom_FrictPhys_CundallStrack()
    if args.law == "viscel":
        mats = [mat] * len(sc["r"])
    bodies = [utils.sphere(Vector3(*x), r, material=m)
              for x, r, m in zip(sc["x"], sc["r"], mats)]
    for b, v, w in zip(bodies, sc["v"], sc["w"]):
        b.state.vel = Vector3(*v)
        b.state.angVel = Vector3(*w)
    O.bodies.append(bodies)
    p0, rate = sc["lateral_stress"], sc["strain_rate"]
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb()], verletDist=args.verlet),
        InteractionLoop([Ig2_Sphere_Sphere_ScGeom()], [ip2], [law2]),
        PeriTriaxController(goal=Vector3(-0.5, -p0, -p0) if args.servo else Vector3(-0.5, 0, 0),
                            stressMask=0b110 if args.servo else 0, globUpdate=args.glob_update,
                            maxStrainRate=Vector3(rate, 20.0, 20.0), label="triax"),
        NewtonIntegrator(damping=sc["local_damping"]),
    ]
    O.dt = sc["dt"]
    O.run(args.warmup, True)
    start = scene_state()
    t = time.perf_counter()
    c = time.process_time()
    O.run(args.steps, True)
    wall = time.perf_counter() - t
    cpu = time.process_time() - c
    end = scene_state()
    n = len(bodies)
    ver = getattr(getattr(yade, "config", None), "version", None) or globals().get("version")
    print(json.dumps({
        "code": "yade", "version": ver, "law": args.law, "n": n, "steps": args.steps,
        "dt": O.dt, "verlet_dist": args.verlet,
        "particle_steps_per_s": n * args.steps / wall,
        "particle_steps_per_cpu_s": n * args.steps / cpu if cpu > 0 else None,
        "wall_s": round(wall, 4), "cpu_s": round(cpu, 4),
        "threads": O.numThreads if hasattr(O, "numThreads") else None,
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
        "strain_rate_xx": O.cell.velGrad[0, 0],
        "window_start": start, "window_end": end}), flush=True)


main(sys.argv[1:])
