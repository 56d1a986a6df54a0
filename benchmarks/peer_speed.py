"""Per-core speed of grainlaw against Yade and LIGGGHTS on one scene (issue 28.4: "≥ 20×
Yade and ≥ 3× LIGGGHTS at N = 2000").

    python benchmarks/peer_speed.py --json [--n 2000] [--steps 2000] [--rounds 3]
        [--codes grainlaw,yade,liggghts[,yade-glob5,liggghts-fixed]]

The scene is the peri-triax one of ``dem_throughput.py`` (periodic cell, radii uniform in
[0.7, 1.3] mm, ρ = 2650 kg/m³, kn = 1e5 N/m, ks = 0.75e5 N/m, μ = 0.5, dt = 1.5076e-6 s,
axial compression at 3.07 1/s with the lateral stresses held at 100 kPa), started in every
code from one packing: grainlaw's own compaction with ``dem_throughput.py --orthogonal``
(normal stresses servoed only, so that the cell stays a rectangular box, which LIGGGHTS'
periodic box needs; cached under ``--cache``). This script exports that checkpoint (cell,
centres, radii, velocities, spins, parameters) to ``scene.json`` for Yade and a data file for
LIGGGHTS, then runs the codes ``--rounds`` times, in an order that rotates from round to
round, each in a process of its own on one thread (NUMBA_NUM_THREADS = OMP_NUM_THREADS = 1):

* ``grainlaw``: ``dem_throughput.py --packing <it> --repeat 1 --threads 1`` (its timed
  window of ``--steps`` steps, after 2 steps that load the kernel and switch the control on);
* ``yade``: ``yade -j1 -n -x benchmarks/peers/yade_peritriax.py scene.json`` (FrictMat with
  one material per sphere so that every pair gets the scene's kn and ks, Cundall–Strack law,
  Cundall local damping 0.2, ``PeriTriaxController`` with its stress recomputed every step,
  ``globUpdate`` = 1, as grainlaw's servo; the script's docstring gives the details);
  ``yade-glob5``: the same with Yade's default ``globUpdate`` = 5 (cheaper; its servo then
  predicts the stress between updates and lags: q 20 % lower after 100 steps);
* ``liggghts``: ``liggghts -in benchmarks/peers/liggghts_peritriax.in -var ...``
  (``pair_style gran model hooke/stiffness tangential history`` without dashpots, no local
  damping, ``fix deform ... remap v`` with the affine velocity field, grainlaw's servo law
  on y and z written in LIGGGHTS' input language; see the input file);
  ``liggghts-fixed``: y and z held at their length instead (no per-step virial nor variable
  evaluation: cheaper, but the lateral stresses then rise).

Each code's window is only its stepping: grainlaw's and Yade's timed around the run call
inside the process, LIGGGHTS' is its own "Loop time" of the second ``run`` (setup
excluded) less that run's "Outpt" time (the thermo output of the window's last step, which
the others take outside their windows). The figure is particle-steps/s = N × steps / wall s. Each code also reports the
force-carrying contacts, the mean stress p = tr σ / 3 and q = σ11 − σ22 (contact or virial
stress, kPa) at the start and the end of its window, so that a reader can check that they
ran the same scene (``scene_check``: relative differences from grainlaw's; q as a
difference, kPa). A peer whose binary is not found is reported as "not installed" and
skipped. ``ratios`` gives grainlaw / peer for the best and the median runs and per round
(the runs of the same minutes), and ``best_cpu`` / ``median_cpu`` the same on the CPU time
of the windows (``time.process_time`` in grainlaw and Yade; for LIGGGHTS the process's
utime + stime read from /proc just before and after its timed run, by
``peers/liggghts_cpu_mark.sh``, so with that run's setup in it; 10 ms ticks), the figures
to read when the machine is loaded. Prints one JSON line with ``--json``.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PEERS = HERE / "peers"
TARGETS = {"yade": 20.0, "liggghts": 3.0}   # issue 28.4: grainlaw / peer, per core
CODES = ("grainlaw", "yade", "liggghts", "yade-glob5", "liggghts-fixed")


def _base(code: str) -> str:
    return code.split("-")[0]


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def _git_rev() -> str | None:
    try:
        rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain",
                                "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (rev + ("+dirty" if dirty else "")) or None
    except (OSError, subprocess.SubprocessError):
        return None


def _env():
    env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in
                                                       env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _run(cmd, cwd, pin, timeout):
    """Run cmd; (CompletedProcess, process wall s, process CPU s of the child)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    pre = (lambda: os.sched_setaffinity(0, {pin})) if pin is not None else None
    t = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True,
                       timeout=timeout, preexec_fn=pre)
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return p, wall, cpu


def _last_json(text: str) -> dict:
    for line in reversed(text.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            return json.loads(line)
    raise ValueError("no JSON line in the output")


def _failed(p, what):
    tail = (p.stdout[-1500:] + "\n" + p.stderr[-1500:]).strip()
    return {"status": "failed", "what": what, "rc": p.returncode, "output_tail": tail}


# ------------------------------------------------------------------ the packing and its export
def ensure_packing(args) -> tuple[Path, dict | None]:
    sys.path.insert(0, str(HERE))
    from dem_throughput import packing_path
    ck = packing_path(args.cache, 3, args.n, args.seed, orthogonal=True)
    made = None
    if not ck.exists():
        p, wall, cpu = _run([sys.executable, str(HERE / "dem_throughput.py"), "--n", str(args.n),
                             "--seed", str(args.seed), "--orthogonal", "--steps", "10",
                             "--repeat", "1", "--threads", "1", "--cache", str(args.cache),
                             "--json"], ROOT, args.pin, 3600)
        if p.returncode != 0 or not ck.exists():
            raise SystemExit("compaction failed:\n" + p.stdout[-2000:] + p.stderr[-2000:])
        out = _last_json(p.stdout)
        made = {"compaction_steps": out.get("compaction_steps"),
                "compaction_cpu_s": out.get("compaction_cpu_s")}
    return ck, made


def export_scene(ck: Path, work: Path, args) -> dict:
    """scene.json (for Yade) and scene.data (LIGGGHTS) from grainlaw's checkpoint."""
    import numpy as np
    from grainlaw.dem import Simulation
    from grainlaw.dem.engine import layout as L

    sim = Simulation.load_checkpoint(ck)
    h = sim.cell                       # columns are the cell vectors
    off = h - np.diag(np.diag(h))
    if np.abs(off).max() > 1e-12 * np.abs(np.diag(h)).min():
        raise SystemExit(f"{ck}: the cell is not a rectangular box (LIGGGHTS needs one)")
    lengths = np.diag(h).copy()
    x = sim.positions
    x = x - np.floor(x / lengths) * lengths     # into [0, L)
    rho = np.unique(sim.particles.density)
    if len(rho) != 1:
        raise SystemExit("the peers' scripts assume one density")
    law = sim.law.to_dict()
    scene = {
        "source": ck.name, "n": int(sim.n), "cell": h.tolist(),
        "x": x.tolist(), "r": sim.radius.tolist(), "v": sim.velocities.tolist(),
        "w": sim.angular_velocities.tolist(), "density": float(rho[0]),
        "kn": float(law["normal"]["kn"]), "ks": float(law["tangential"]["ks"]),
        "mu": 0.5, "local_damping": float(sim.local_damping), "dt": float(sim.dt),
        "strain_rate": 3.07, "lateral_stress": 100e3,
        # grainlaw's contact stiffness (1/V) Σ kn n_a² l_a² of the packing, Pa: the K of its
        # servo law, which LIGGGHTS' input applies with this K held constant
        "stiffness": [float(v) for v in sim.state.acc[L.A_STIFF:L.A_STIFF + 3]],
    }
    (work / "scene.json").write_text(json.dumps(scene))
    lines = ["LIGGGHTS data file: grainlaw packing " + ck.name, "",
             f"{sim.n} atoms", "1 atom types", ""]
    f = lambda v: repr(float(v))   # noqa: E731  (full precision, no numpy repr)
    for ax, ln in zip("xyz", lengths):
        lines.append(f"0.0 {f(ln)} {ax}lo {ax}hi")
    lines += ["", "Atoms", ""]
    for i, (p, r) in enumerate(zip(x, sim.radius), 1):
        lines.append(f"{i} 1 {f(2 * r)} {f(rho[0])} {f(p[0])} {f(p[1])} {f(p[2])}")
    lines += ["", "Velocities", ""]
    for i, (v, w) in enumerate(zip(sim.velocities, sim.angular_velocities), 1):
        lines.append(" ".join([str(i)] + [f(c) for c in (*v, *w)]))
    (work / "scene.data").write_text("\n".join(lines) + "\n")
    return {"r_mean": float(sim.radius.mean()), "stiffness": scene["stiffness"],
            "packing_fraction": round(1.0 - sim.porosity, 4), "cell_lengths": lengths.tolist()}


# ------------------------------------------------------------------ one run of each code
def run_grainlaw(ck, args, work):
    cmd = [sys.executable, str(HERE / "dem_throughput.py"), "--n", str(args.n), "--steps",
           str(args.steps), "--repeat", "1", "--threads", "1", "--packing", str(ck), "--json"]
    p, wall, cpu = _run(cmd, ROOT, args.pin, 1800)
    if p.returncode != 0:
        return _failed(p, "dem_throughput.py")
    o = _last_json(p.stdout)
    return {"particle_steps_per_s": o["particle_steps_per_s"], "wall_s": o["wall_s"],
            "window_cpu_s": round(args.n * args.steps / o["particle_steps_per_cpu_s"], 4),
            "process_wall_s": round(wall, 2), "process_cpu_s": round(cpu, 2),
            "window_start": o["window_start"], "window_end": o["window_end"],
            "pairs_per_particle": o.get("pairs_per_particle"),
            "steps_per_rebuild": o.get("steps_per_rebuild"), "compile_s": o.get("compile_s"),
            "numba": (o.get("threading") or {}).get("numba")}


def run_yade(binary, args, work, glob_update):
    cmd = [binary, "-j1", "-n", "-x", str(PEERS / "yade_peritriax.py"), str(work / "scene.json"),
           "--steps", str(args.steps), "--warmup", "2", "--verlet", repr(args.yade_verlet),
           "--law", args.yade_law, "--glob-update", str(glob_update)]
    p, wall, cpu = _run(cmd, work, args.pin, 3600)
    if p.returncode != 0:
        return _failed(p, "yade")
    try:
        o = _last_json(p.stdout)
    except ValueError:
        return _failed(p, "yade: no JSON line")
    return {"particle_steps_per_s": o["particle_steps_per_s"], "wall_s": o["wall_s"],
            "window_cpu_s": o["cpu_s"], "process_wall_s": round(wall, 2),
            "process_cpu_s": round(cpu, 2), "window_start": o["window_start"],
            "window_end": o["window_end"], "version": o.get("version"), "law": o.get("law"),
            "verlet_dist": o.get("verlet_dist"), "glob_update": glob_update,
            "strain_rate_xx": o.get("strain_rate_xx")}


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs.*?for (\d+) steps with (\d+) atoms")
_VER = re.compile(r"LIGGGHTS \(Version ([^)]*)\)")
_SHARE = re.compile(r"^(\w+)\s+time \(%\) = ([0-9.eE+-]+) \(([0-9.eE+-]+)\)")


def _liggghts_vars(args, info, servo):
    k = info["stiffness"]
    skin = args.liggghts_skin * info["r_mean"]
    lx = info["cell_lengths"][0]
    v = 0.5 * 3.07 * lx        # the affine field -3.07 (x - lx/2) at x = 0 and at x = lx
    return {"data": "scene.data", "steps": args.steps, "warmup": 2,
            "thermo_every": args.steps + 1000, "skin": repr(skin), "kn": "100000.0",
            "kt": "75000.0", "mu": "0.5", "dt": "1.5076e-06", "rate": "3.07",
            "remap": "v", "affine_vel": 1, "vxlo": repr(v), "vxhi": repr(-v), "lx0": repr(lx),
            "servo": int(servo), "p0": "100000.0", "gain": "0.05", "ky": repr(k[1]),
            "kz": repr(k[2]), "maxrate": "20.0",
            "cpu_mark": str(PEERS / "liggghts_cpu_mark.sh")}


def run_liggghts(binary, args, work, info, servo):
    # line-buffered, so that an ERROR line is not lost when LIGGGHTS aborts through MPI
    cmd = (["stdbuf", "-oL"] if shutil.which("stdbuf") else []) + [
        binary, "-in", str(PEERS / "liggghts_peritriax.in"), "-log", "none", "-echo", "none"]
    for k, v in _liggghts_vars(args, info, servo).items():
        cmd += ["-var", k, str(v)]
    for f in ("cpu_start.txt", "cpu_end.txt"):
        (work / f).unlink(missing_ok=True)
    p, wall, cpu = _run(cmd, work, args.pin, 3600)
    if p.returncode != 0 or "ERROR" in p.stdout:
        return _failed(p, "liggghts")
    try:
        (u0, s0, tck), (u1, s1, _) = [map(int, (work / f).read_text().split())
                                      for f in ("cpu_start.txt", "cpu_end.txt")]
        window_cpu = ((u1 + s1) - (u0 + s0)) / tck
    except (OSError, ValueError):
        window_cpu = None
    loops = _LOOP.findall(p.stdout)
    if len(loops) < 2:
        return _failed(p, "liggghts: no second 'Loop time' line")
    loop_s, procs, steps, atoms = loops[-1]
    # thermo blocks: a header "Step Atoms v_contacts ..." then rows; the last block is the window
    blocks, cur = [], None
    for line in p.stdout.splitlines():
        tok = line.split()
        if tok[:2] == ["Step", "Atoms"]:
            cur = []
            blocks.append(cur)
        elif cur is not None and len(tok) == 8 and tok[0].isdigit():
            cur.append([float(t) for t in tok])
        elif cur is not None and tok[:2] == ["Loop", "time"]:
            cur = None
    rows = blocks[-1] if blocks else []

    def state(row):
        return {"contacts": int(round(row[2])), "p_kpa": round(row[3], 4),
                "q_kpa": round(row[4], 4)}
    shares, secs = {}, {}
    tail = p.stdout[p.stdout.rfind("Loop time of"):]
    for line in tail.splitlines():
        m = _SHARE.match(line.strip())
        if m:
            secs[m.group(1).lower()] = float(m.group(2))
            shares[m.group(1).lower()] = float(m.group(3))
    builds = re.findall(r"Neighbor list builds = (\d+)", tail)
    ver = _VER.search(p.stdout)
    loop_s, steps, atoms = float(loop_s), int(steps), int(atoms)
    # the thermo output of the window's last step (contacts and virial for the scene check)
    # falls inside LIGGGHTS' loop timer: its "Outpt" time is taken out of the window
    wall = loop_s - secs.get("outpt", 0.0)
    return {"particle_steps_per_s": atoms * steps / wall, "wall_s": round(wall, 4),
            "loop_s": round(loop_s, 4),
            "window_cpu_s": window_cpu, "process_wall_s": round(wall, 2),
            "process_cpu_s": round(cpu, 2), "procs": int(procs),
            "window_start": state(rows[0]) if rows else None,
            "window_end": state(rows[-1]) if rows else None,
            "version": ver.group(1) if ver else None, "time_shares_pct": shares or None,
            "neighbor_builds": int(builds[0]) if builds else None,
            "servo": bool(servo), "skin_over_rmean": args.liggghts_skin}


# ------------------------------------------------------------------ summary
def _summary(runs, work_units):
    ok = [r for r in runs if "particle_steps_per_s" in r]
    if not ok:
        return {"status": "failed", "runs": runs}
    rates = [r["particle_steps_per_s"] for r in ok]
    cpu_rates = [work_units / r["window_cpu_s"] for r in ok if r.get("window_cpu_s")]
    out = {"status": "ok", "best": max(rates), "median": statistics.median(rates),
           "rates": [round(v) for v in rates],
           # particle-steps per CPU second of the window: the figure to read on a loaded machine
           "best_cpu": max(cpu_rates) if cpu_rates else None,
           "median_cpu": statistics.median(cpu_rates) if cpu_rates else None,
           "wall_s": [r["wall_s"] for r in ok],
           "window_cpu_s": [r.get("window_cpu_s") for r in ok],
           "process_cpu_s": [r["process_cpu_s"] for r in ok],
           "process_wall_s": [r["process_wall_s"] for r in ok],
           "load_after_run": [r["load_after"] for r in ok],
           "window_start": ok[0]["window_start"], "window_end": ok[0]["window_end"]}
    if len(ok) < len(runs):
        out["failed_runs"] = [r for r in runs if "particle_steps_per_s" not in r]
    for k in ("version", "law", "verlet_dist", "glob_update", "servo", "skin_over_rmean",
              "pairs_per_particle", "numba",
              "steps_per_rebuild", "neighbor_builds", "time_shares_pct", "procs"):
        if k in ok[0]:
            out[k] = ok[0][k]
    return out


def _rel(a, b):
    return None if a is None or b in (None, 0) else round(a / b - 1.0, 4)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--codes", default="grainlaw,yade,liggghts",
                    help="of " + ", ".join(CODES) + " (the variants: see the module doc)")
    ap.add_argument("--cache", default=str(HERE / ".cache"))
    ap.add_argument("--yade", default=None, help="Yade binary (default: yade, yadedaily)")
    ap.add_argument("--liggghts", default=None, help="LIGGGHTS binary (default: liggghts)")
    ap.add_argument("--yade-law", default="frict", choices=("frict", "viscel"))
    ap.add_argument("--yade-verlet", type=float, default=-0.1,
                    help="InsertionSortCollider.verletDist (m; < 0: × the smallest radius; "
                         "-0.1 was the fastest of -0.5 (Yade's default), -0.3, -0.2, -0.1 "
                         "and -0.05 here)")
    ap.add_argument("--liggghts-skin", type=float, default=0.04,
                    help="LIGGGHTS neighbour skin as a fraction of the mean radius")
    ap.add_argument("--pin", type=int, default=None, help="run every code on this CPU")
    ap.add_argument("--keep", default=None, help="write the exported scene here and keep it")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    codes = [c.strip() for c in args.codes.split(",") if c.strip()]
    bad = set(codes) - set(CODES)
    if bad:
        raise SystemExit(f"--codes: unknown {sorted(bad)}")
    binaries = {
        "yade": args.yade or next((b for b in ("yade", "yadedaily") if shutil.which(b)), None),
        "liggghts": args.liggghts or (shutil.which("liggghts") and "liggghts"),
    }
    for k in ("yade", "liggghts"):
        if binaries[k] is not None and shutil.which(binaries[k]) is None:
            binaries[k] = None

    load0 = os.getloadavg()
    t0 = time.time()
    ck, made = ensure_packing(args)
    tmp = None
    if args.keep:
        work = Path(args.keep)
        work.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="peer_speed_")
        work = Path(tmp.name)
    info = export_scene(ck, work, args)

    runs = {c: [] for c in codes}
    status = {}
    for c in codes:
        if c != "grainlaw" and binaries[_base(c)] is None:
            status[c] = {"status": "not installed"}
    active = [c for c in codes if c not in status]
    for rnd in range(args.rounds):
        order = active[rnd % len(active):] + active[:rnd % len(active)] if active else []
        for c in order:
            if c == "grainlaw":
                r = run_grainlaw(ck, args, work)
            elif c in ("yade", "yade-glob5"):
                r = run_yade(binaries["yade"], args, work, 1 if c == "yade" else 5)
            else:
                r = run_liggghts(binaries["liggghts"], args, work, info, c == "liggghts")
            r["round"] = rnd
            r["load_after"] = round(os.getloadavg()[0], 2)
            runs[c].append(r)
    import grainlaw
    result = {"n": args.n, "steps": args.steps, "rounds": args.rounds, "dt": 1.5076e-6,
              "packing": ck.name, "packing_made": made, "packing_fraction": info["packing_fraction"],
              "cell_lengths_m": [round(v, 7) for v in info["cell_lengths"]],
              "codes": {}, "ratios": {}, "scene_check": {}}
    for c in codes:
        if c in status:
            result["codes"][c] = status[c]
        else:
            result["codes"][c] = _summary(runs[c], args.n * args.steps)
    result["codes"].get("grainlaw", {})["version"] = f"{grainlaw.__version__} ({_git_rev()})"
    g = result["codes"].get("grainlaw", {})
    for c in [c for c in codes if c != "grainlaw"]:
        s = result["codes"].get(c)
        if not s or s.get("status") != "ok" or g.get("status") != "ok":
            continue
        # per round: grainlaw's run over the peer's of the same round (the same minutes)
        paired = [a["particle_steps_per_s"] / b["particle_steps_per_s"]
                  for a in runs["grainlaw"] for b in runs[c]
                  if a["round"] == b["round"] and "particle_steps_per_s" in a
                  and "particle_steps_per_s" in b]
        best, med = g["best"] / s["best"], g["median"] / s["median"]
        cpu = {}
        if g.get("best_cpu") and s.get("best_cpu"):
            cpu = {"best_cpu": round(g["best_cpu"] / s["best_cpu"], 2),
                   "median_cpu": round(g["median_cpu"] / s["median_cpu"], 2)}
        result["ratios"][f"grainlaw/{c}"] = {
            "best": round(best, 2), "median": round(med, 2), **cpu,
            "per_round": [round(v, 2) for v in paired], "target": TARGETS[_base(c)],
            "met_best": best >= TARGETS[_base(c)], "met_median": med >= TARGETS[_base(c)]}
        chk = {}
        for when in ("window_start", "window_end"):
            a, b = g.get(when) or {}, s.get(when) or {}
            chk[when] = {"contacts": _rel(b.get("contacts"), a.get("contacts")),
                         "p": _rel(b.get("p_kpa"), a.get("p_kpa")),
                         "q_minus_grainlaw_kpa": (None if b.get("q_kpa") is None
                                                  or a.get("q_kpa") is None
                                                  else round(b["q_kpa"] - a["q_kpa"], 3))}
        result["scene_check"][c] = chk
    result.update({"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(t0)),
                   "cpu": _cpu_model(), "cpus": os.cpu_count(), "pin": args.pin,
                   "load_before": [round(v, 2) for v in load0],
                   "load_after": [round(v, 2) for v in os.getloadavg()],
                   "elapsed_s": round(time.time() - t0, 1)})
    if tmp is not None:
        tmp.cleanup()
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=1))


if __name__ == "__main__":
    sys.exit(main())
