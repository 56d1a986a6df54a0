"""The DEM virtual laboratory (issue 25 item 1): one command runs, caches and averages it.

    NUMBA_NUM_THREADS=1 python -m grainlaw.calibration.datasets.virtual_lab \\
        --out benchmarks/out/virtual_lab [--small] [--n 1000] [--seeds 1,2,3] \\
        [--paths ISO,TC,...] [--scenes dense100,...] [--convergence]
    NUMBA_NUM_THREADS=1 python -m grainlaw.calibration.datasets.virtual_lab --probes ...

Scene: 3D "peri-triax" spheres (``dem.lab.PERI_TRIAX``: radii 0.7–1.3 mm, kn = 1e5 N/m,
ks = 0.75e5 N/m, μ = 0.5) in a periodic cell, sheared at inertia number I = 1e-3.
Samples (``SCENES``): dense (μ_prep = 0, e0 ≈ 0.54 at 100 kPa) and loose (μ_prep = 0.3,
e0 ≈ 0.69 at 100 kPa, near the CSL e_cs ≈ 0.68 of docs/element_tests.md), each compacted
to p0 = 100 and 400 kPa. Paths (``PATHS``, priority order — the generator runs them in
this order across every scene and seed, so that a run cut short misses the last ones):

=====  =============================================================================
ISO    isotropic loading p0 → 4 p0, unloading → p0 (stress controlled)
TC     drained triaxial compression, σ3 = p0 constant, to ε_a = 25 %
TE     drained triaxial extension, σ_radial = p0 constant, ε_a = −25 %
CVC    undrained (constant-volume) compression to ε_a = 25 %
PSC    plane-strain compression (ε11 = 0, σ22 = p0) to ε_a = 25 %
MSC    constant-p compression (p = p0) to ε_a = 25 %
K0     one-dimensional compression (no lateral strain) until σ_a = 4 p0
CVE    undrained extension to ε_a = −25 %
TCUR   TC with an unload–reload loop: load to 5 %, unload to σ_a = 1.1 σ3, reload to 25 %
=====  =============================================================================

Undrained runs stop early when p′ falls below 2 % of p0 (liquefaction; the stored
``status`` and ``strain_reached`` say so).

Storage (``--out``, default ``benchmarks/out/virtual_lab``): ``raw/<scene>/n<N>_s<seed>/``
(``sample.npz`` + one ``dem.lab.run`` directory per path: resumable, a finished run is read
back, an interrupted one continues from its checkpoint), ``mean/<scene>_n<N>/<PATH>.npz``
(the seed average, see :func:`average`) and ``manifest.json`` (provenance: git revision,
command line, seeds, N, contact law, per-run wall time, status), rewritten after every run.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from grainlaw.constitutive import paths as P
from grainlaw.calibration.demo import _default as _jsonable

__all__ = ["SCENES", "PATHS", "prepare_sample", "probe_path", "stiffness_probes",
           "generate_probes", "PROBE_LEVELS", "lab_path", "average", "generate", "main", "SMALL",
           "DEFAULT_OUT", "PACKAGED", "default_root", "STRAIN", "N_PRODUCTION", "SEEDS"]

#: scene name -> (μ_prep, p0 in Pa)
SCENES = {"dense100": (0.0, 100e3), "dense400": (0.0, 400e3),
          "loose100": (0.3, 100e3), "loose400": (0.3, 400e3)}
PATHS = ("ISO", "TC", "TE", "CVC", "PSC", "MSC", "K0", "CVE", "TCUR")
UNDRAINED = ("CVC", "CVE")
STRAIN = 0.25
N_PRODUCTION = 1000
SEEDS = (1, 2, 3)
#: the compaction's time step of the shipped dataset, as a fraction of the critical step
#: (``prepare``'s prep_safety): it was made when frictionless compactions ran at 0.5
#: (``PREP_SAFETY`` is 0.7 since 2026-12-22); pinned so that the command regenerates the
#: shipped samples bit for bit (frictional ones keep the test's step either way)
PREP_SAFETY = 0.5
#: the reduced size the tests run: 150 spheres, two seeds, 2 % strain, four paths, two
#: scenes (two mean stresses, so that a CSL slope is identified)
SMALL = dict(n=150, seeds=(1, 2), strain=0.02, paths=("ISO", "TC", "TE", "CVC"),
             scenes=("dense100", "dense400"))
DEFAULT_OUT = Path("benchmarks/out/virtual_lab")
#: the seed-averaged means and the manifest (provenance) of the production dataset, shipped
#: with the package so that the held-out table is reproducible without the 68 DEM runs
PACKAGED = Path(__file__).resolve().parent / "data" / "virtual_lab"


def default_root() -> Path:
    """Where the dataset is read from by default: a regenerated ``DEFAULT_OUT`` (under the
    working directory) when it holds means, else the copy shipped with the package."""
    return DEFAULT_OUT if (DEFAULT_OUT / "mean").is_dir() else PACKAGED
#: points per segment of the seed average (on the segment's progress, see ``average``)
N_GRID = 201
STRESS_RECORD_STEPS = 50
STRAIN_RECORD = 0.0005


def lab_path(name: str, p0: float, strain: float = STRAIN) -> P.Path:
    """The path ``name`` of ``PATHS`` from p0 (Pa) with |axial strain| ``strain``."""
    if name == "ISO":
        return P.isotropic_cycle(4 * p0, p0)
    if name == "K0":
        return P.k0(end=P.EndCondition("s33", 4 * p0))
    if name == "TCUR":
        return P.triaxial_unload_reload(p0, strain, loop_at=min(0.05, strain / 2))
    table = {"TC": "TC", "TE": "TE", "CVC": "CVC", "CVE": "CVE", "PSC": "PSC", "MSC": "MSC"}
    if name not in table:
        raise ValueError(f"path {name!r} unknown; allowed: {', '.join(PATHS)}")
    return P.named_path(table[name], p0, strain)


def _git(*args):
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, timeout=20,
                              cwd=Path(__file__).resolve().parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


def _progress_of(exp, seg_index, seg):
    """Progress ∈ [0, 1] of each row of segment ``seg`` along its end quantity, made
    non-decreasing (a servo's noise must not fold the abscissa)."""
    rows = np.flatnonzero(np.asarray(exp.column("segment")).astype(int) == seg_index)
    st, sn = exp.column("stress")[rows], exp.column("strain")[rows]
    q = np.array([P.measure(seg.end.quantity, st[i], sn[i], 0.0, 3) for i in range(len(rows))])
    goal = seg.end.goal(q[0] if seg.end.relative else 0.0) if seg.end.relative \
        else seg.end.value
    s = (q - q[0]) / (goal - q[0]) if goal != q[0] else np.zeros_like(q)
    return rows, np.maximum.accumulate(s)


SCALARS = ("p", "q", "eta", "ev", "eq", "e", "ea")


def average(experiments, name: str, n_grid: int = N_GRID):
    """Seed average of DEM runs of one path: each segment resampled at ``n_grid`` values
    of its progress along the end quantity (0 at its start, 1 at its goal), then the mean
    and the sample standard deviation (``<col>_std``, the scatter band) over the seeds of
    every scalar column and of the stress and strain tensors. A run that stopped early
    (shorter progress) contributes only up to where it got; rows where fewer than all
    seeds contribute are kept and counted in ``n_seeds``."""
    from grainlaw.calibration.experiment import Experiment
    exps = list(experiments)
    path = exps[0].path
    out = {k: [] for k in SCALARS + ("stress", "strain", "segment", "n_seeds")}
    std = {k: [] for k in SCALARS}
    for si, seg in enumerate(path):
        grid = np.linspace(0.0, 1.0, n_grid)
        vals = {k: np.full((len(exps), n_grid) + ((3, 3) if k in ("stress", "strain") else ()),
                           np.nan) for k in SCALARS + ("stress", "strain")}
        for j, e in enumerate(exps):
            rows, s = _progress_of(e, si, seg)
            if len(rows) < 2:
                continue
            ok = grid <= s[-1] + 1e-9
            for k in SCALARS + ("stress", "strain"):
                col = np.asarray(e.column(k) if k != "ea" else e.axial_strain)[rows]
                flat = col.reshape(len(rows), -1)
                res = np.stack([np.interp(grid[ok], s, flat[:, c]) for c in range(flat.shape[1])],
                               axis=1)
                vals[k][j, ok] = res.reshape((ok.sum(),) + col.shape[1:])
        cnt = np.sum(np.isfinite(vals["p"]), axis=0)
        keep = cnt > 0
        if si > 0:  # the segment's first point repeats the previous one's last
            keep[0] = False
        for k in SCALARS + ("stress", "strain"):
            v = vals[k][:, keep]
            out[k].append(np.nanmean(v, axis=0))
            if k in std:  # one seed left: no scatter to state (0, not NaN)
                with np.errstate(invalid="ignore", divide="ignore"):
                    sd = np.sqrt(np.nansum((v - np.nanmean(v, axis=0)) ** 2, axis=0)
                                 / np.maximum(cnt[keep] - 1, 1))
                std[k].append(sd)
        out["segment"].append(np.full(keep.sum(), si))
        out["n_seeds"].append(cnt[keep])
    ser = {k: np.concatenate(v) for k, v in out.items()}
    ser.update({k + "_std": np.concatenate(v) for k, v in std.items()})
    prov = dict(source="DEM virtual lab (seed average)", axis=3,
                seeds=[e.provenance.get("seed") for e in exps],
                runs=[e.provenance for e in exps])
    return Experiment(name, ser, path, prov, 3)


def _write_exp(exp, f: Path):
    f.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(f, **exp.series)
    f.with_suffix(".json").write_text(json.dumps(
        dict(name=exp.name, path=[_seg_dict(s) for s in exp.path], provenance=exp.provenance),
        indent=1, default=_jsonable))


def _seg_dict(seg):
    from dataclasses import asdict
    return asdict(seg)


def read_exp(f: Path):
    """An Experiment written by the generator (``mean/...npz`` + ``.json``)."""
    from grainlaw.calibration.experiment import Experiment, path_from_meta
    f = Path(f)
    meta = json.loads(f.with_suffix(".json").read_text())
    with np.load(f) as z:
        ser = {k: z[k] for k in z.files}
    return Experiment(meta["name"], ser, path_from_meta(meta["path"]), meta["provenance"], 3)


def prepare_sample(scene: str, seed: int, n: int = N_PRODUCTION):
    """The sample of ``scene`` (``SCENES``) for ``seed``: the same one :func:`generate`
    saves (preparation is deterministic for a seed)."""
    from grainlaw.dem.lab import prepare
    if scene not in SCENES:
        raise ValueError(f"scene {scene!r} unknown; allowed: {', '.join(SCENES)}")
    mu_prep, p0 = SCENES[scene]
    return prepare(n=n, dim=3, p0=p0, mu_prep=mu_prep, mu=0.5, seed=seed,
                   prep_safety=PREP_SAFETY if mu_prep == 0 else None)


#: stiffness probes: where along each path (ISO: p/p0; shear paths: |ε_a|) the probe starts
_SHEAR_LEVELS = (0.0025, 0.01, 0.025, 0.05, 0.1, 0.15, 0.2)
PROBE_LEVELS = {"ISO": (1.5, 2.0, 4.0), "TC": _SHEAR_LEVELS, "CVC": _SHEAR_LEVELS,
                "TE": _SHEAR_LEVELS, "CVE": _SHEAR_LEVELS}
#: the levels of ``--small`` (within its 2 % of strain)
SMALL_PROBE_LEVELS = {k: v[:2] for k, v in PROBE_LEVELS.items()}
#: the probe: isotropic compression by this strain per axis (loading: no contact slides)
PROBE_STRAIN = 1e-4


def probe_path(name: str, p0: float, level: float) -> P.Path:
    """``name`` (ISO, TC, CVC, TE or CVE) from p0 up to ``level`` (ISO: p = level · p0,
    stress controlled; the shear paths: |ε_a| = level), then an isotropic compression probe of
    ``PROBE_STRAIN`` per axis, strain controlled, no shear strain."""
    if name not in PROBE_LEVELS:
        raise ValueError(f"probe path {name!r} unknown; allowed: {', '.join(PROBE_LEVELS)}")
    lv = float(level)
    if name == "ISO" and not (math.isfinite(lv) and lv > 0):
        raise ValueError(f"level of an ISO probe (p/p0) must be > 0, got {level!r}")
    if name != "ISO" and not (math.isfinite(lv) and 0 < lv < 1):
        raise ValueError(f"level of a {name} probe (|axial strain|) must be in (0, 1), "
                         f"got {level!r}")
    main = P.isotropic(level * p0) if name == "ISO" else lab_path(name, p0, level)
    r = 1e-3
    probe = P.Segment(3, strain_rate={"11": r, "22": r, "33": r, "12": 0.0, "13": 0.0,
                                      "23": 0.0},
                      end=P.EndCondition("e33", PROBE_STRAIN, relative=True), name="probe")
    return P.Path(tuple(main.segments) + (probe,))


def stiffness_probes(sample, p0: float, names=tuple(PROBE_LEVELS), levels=None) -> list:
    """Bulk stiffness of the DEM along ISO, TC, CVC, TE and CVE: for each level of
    ``PROBE_LEVELS`` (or ``levels``: name → levels) the path to there, then a small
    isotropic compression (:func:`probe_path`); K = Δp/Δε_v over the probe (Pa), with the
    state it started from (p in Pa, q, η, e). A loading probe, because unloading lets the
    contacts at the Coulomb limit slide (their normal force falls, the tangential one does
    not): an unloading probe's Δq/Δε_v is as large as its Δp/Δε_v, a loading probe's
    ≤ 0.2 of it."""
    from grainlaw.dem.lab import run
    from grainlaw.calibration.experiment import Experiment
    rows = []
    for name in names:
        for lv in (levels or PROBE_LEVELS)[name]:
            pth = probe_path(name, p0, lv)
            res = run(sample, pth, record_every=20)
            e = Experiment.from_result(res, name=name, path=pth)
            seg = np.asarray(e.column("segment")).astype(int)
            last = np.where(seg == len(pth) - 2)[0]
            if not len(last) or seg[-1] != len(pth) - 1:
                raise RuntimeError(f"stiffness probe {name} at {lv}: the run stopped before "
                                   "the probe (segments reached "
                                   f"{int(seg.max()) + 1 if len(seg) else 0} of {len(pth)})")
            i0, i1 = int(last[-1]), len(seg) - 1
            p, q, ev = e.column("p"), e.column("q"), e.column("ev")
            dev = float(ev[i1] - ev[i0])
            rows.append(dict(path=name, level=float(lv), p=float(p[i0]), q=float(q[i0]),
                             eta=float(e.column("eta")[i0]), e=float(e.column("e")[i0]),
                             K=float((p[i1] - p[i0]) / dev),
                             dq_dp=float((q[i1] - q[i0]) / (p[i1] - p[i0])), dev=dev))
    return rows


def generate_probes(out=DEFAULT_OUT, *, n: int = N_PRODUCTION, seeds=SEEDS,
                    scenes=tuple(SCENES), names=tuple(PROBE_LEVELS), levels=None,
                    log=print) -> dict:
    """:func:`stiffness_probes` for every scene and seed, written to ``out/probes.json``
    ({"provenance": ..., "rows": {scene: [row + seed]}}) after each (scene, seed); the
    paths a (scene, seed) already has there are skipped."""
    from grainlaw.dem.lab import Sample
    bad = [nm for nm in names if nm not in PROBE_LEVELS]
    if bad:
        raise ValueError(f"probe paths {bad} unknown; allowed: {', '.join(PROBE_LEVELS)}")
    bad = [sc for sc in scenes if sc not in SCENES]
    if bad:
        raise ValueError(f"scenes {bad} unknown; allowed: {', '.join(SCENES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    f = out / "probes.json"
    doc = json.loads(f.read_text()) if f.exists() else {}
    if "provenance" in doc:  # an earlier invocation's, kept: the probes are made in parts
        doc.setdefault("provenance_history", []).append(doc["provenance"])
    doc["provenance"] = dict(git_revision=_git("rev-parse", "HEAD"),
                             git_dirty=bool(_git("status", "--porcelain")), n=n,
                             seeds=list(seeds), probe_strain=PROBE_STRAIN,
                             levels={k: list((levels or PROBE_LEVELS)[k]) for k in names})
    rows = doc.setdefault("rows", {})
    for sc in scenes:
        for seed in seeds:
            have = {r["path"] for r in rows.get(sc, []) if r["seed"] == seed}
            todo = tuple(nm for nm in names if nm not in have)
            if not todo:
                continue
            sf = out / "raw" / sc / f"n{n}_s{seed}" / "sample.npz"
            s = Sample.load(sf) if sf.exists() else prepare_sample(sc, seed, n)
            t = time.process_time()
            new = stiffness_probes(s, SCENES[sc][1], todo, levels)
            rows.setdefault(sc, []).extend(dict(r, seed=seed) for r in new)
            tmp = f.with_suffix(".tmp")
            tmp.write_text(json.dumps(doc, indent=1))
            tmp.replace(f)
            log(f"probes {sc} seed {seed}: {len(new)} probes, cpu "
                f"{time.process_time() - t:.1f} s")
    return doc


def generate(out=DEFAULT_OUT, *, n: int = N_PRODUCTION, seeds=SEEDS, strain: float = STRAIN,
             paths=PATHS, scenes=tuple(SCENES), log=print, command=None) -> dict:
    """Run (or read back) every (path, scene, seed) run, write the seed means and the
    manifest as it goes; returns the manifest. Order: path outermost (``PATHS`` is the
    priority order), then scene, then seed."""
    from grainlaw.dem.lab import run, Sample
    from grainlaw.calibration.experiment import Experiment
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    mf = out / "manifest.json"
    man = json.loads(mf.read_text()) if mf.exists() else {}
    man.setdefault("runs", {})
    man.setdefault("samples", {})
    if "provenance" in man:  # an earlier invocation's, kept: the dataset is made in parts
        man.setdefault("provenance_history", []).append(man["provenance"])
    man["provenance"] = dict(git_revision=_git("rev-parse", "HEAD"),
                             git_dirty=bool(_git("status", "--porcelain")),
                             command=command or " ".join(sys.argv),
                             numba_threads=os.environ.get("NUMBA_NUM_THREADS"))
    man["law"] = dict(kn=1e5, ks=0.75e5, mu=0.5, radius_range=[0.7e-3, 1.3e-3], density=2650.0,
                      inertia=1e-3, scene="dem.lab.PERI_TRIAX")
    man.setdefault("configs", [])
    cfg = dict(n=n, seeds=list(seeds), strain=strain, paths=list(paths), scenes=list(scenes))
    if cfg not in man["configs"]:
        man["configs"].append(cfg)

    def save():
        tmp = mf.with_suffix(".tmp")
        tmp.write_text(json.dumps(man, indent=1, default=_jsonable))
        tmp.replace(mf)

    samples = {}

    def sample(sc, seed):
        key = (sc, seed)
        if key in samples:
            return samples[key]
        mu_prep, p0 = SCENES[sc]
        d = out / "raw" / sc / f"n{n}_s{seed}"
        d.mkdir(parents=True, exist_ok=True)
        f = d / "sample.npz"
        if f.exists():
            s = Sample.load(f)
        else:
            t = time.process_time()
            s = prepare_sample(sc, seed, n)
            s.save(f)
            man["samples"][f"{sc}/n{n}_s{seed}"] = dict(e0=s.e0, Z0=s.meta.get("Z0"),
                                                       cpu_s=time.process_time() - t)
            save()
            log(f"sample {sc} n{n} seed {seed}: e0 = {s.e0:.4f}")
        samples[key] = s
        return s

    for name in paths:
        for sc in scenes:
            _, p0 = SCENES[sc]
            pth = lab_path(name, p0, strain)
            exps = []
            for seed in seeds:
                s = sample(sc, seed)
                d = out / "raw" / sc / f"n{n}_s{seed}" / name
                kw = dict(record_every=STRESS_RECORD_STEPS if name == "ISO" else STRAIN_RECORD)
                if name in UNDRAINED:
                    kw["until"] = P.EndCondition("p", 0.02 * p0)
                t, w = time.process_time(), time.perf_counter()
                res = run(s, pth, out=d, label=f"{sc}/{name}/n{n}/s{seed}", **kw)
                e = Experiment.from_result(res, name=name, path=pth)
                ea = np.abs(e.axial_strain)
                key = f"{sc}/n{n}_s{seed}/{name}"
                rec = man["runs"].get(key) or {}
                if not rec:
                    rec = dict(cpu_s=time.process_time() - t, wall_s=time.perf_counter() - w)
                nseg = int(np.max(e.column("segment"))) + 1 if len(e) else 0
                rec.update(records=len(e), strain_reached=float(ea.max()) if len(e) else 0.0,
                           segments_reached=nseg, status=0 if nseg == len(pth) and
                           (name in ("ISO", "K0", "TCUR") or ea.max() >= 0.999 * strain) else 1,
                           seed=seed, n=n, e0=s.e0)
                man["runs"][key] = rec
                save()
                exps.append(e)
                log(f"{key}: {len(e)} records, |ea| {rec['strain_reached']:.3f}, status "
                    f"{rec['status']}, cpu {rec['cpu_s']:.1f} s")
            m = average(exps, name)
            _write_exp(m, out / "mean" / f"{sc}_n{n}" / f"{name}.npz")
    return man


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    ap.add_argument("--small", action="store_true", help="the reduced size (SMALL) the test runs")
    ap.add_argument("--n", type=int, default=None)
    ap.add_argument("--seeds", default=None)
    ap.add_argument("--strain", type=float, default=None)
    ap.add_argument("--paths", default=None)
    ap.add_argument("--scenes", default=None)
    ap.add_argument("--probes", action="store_true",
                    help="run the stiffness probes (probes.json) instead of the paths")
    a = ap.parse_args(argv)
    base = dict(SMALL) if a.small else dict(n=N_PRODUCTION, seeds=SEEDS, strain=STRAIN,
                                            paths=PATHS, scenes=tuple(SCENES))
    if a.n:
        base["n"] = a.n
    if a.seeds:
        base["seeds"] = tuple(int(x) for x in a.seeds.split(","))
    if a.strain:
        base["strain"] = a.strain
    if a.paths:
        base["paths"] = tuple(a.paths.split(","))
    if a.scenes:
        base["scenes"] = tuple(a.scenes.split(","))
    for p in base["paths"]:
        if p not in PATHS:
            raise SystemExit(f"--paths: {p!r} unknown; allowed: {', '.join(PATHS)}")
    for s in base["scenes"]:
        if s not in SCENES:
            raise SystemExit(f"--scenes: {s!r} unknown; allowed: {', '.join(SCENES)}")
    log = lambda m: print(m, file=sys.stderr, flush=True)
    if a.probes:
        lv = SMALL_PROBE_LEVELS if a.small else None
        doc = generate_probes(a.out, n=base["n"], seeds=base["seeds"], scenes=base["scenes"],
                              levels=lv, log=log)
        print(json.dumps(dict(out=a.out, probes={k: len(v) for k, v in doc["rows"].items()})))
        return 0
    man = generate(a.out, log=log, command="python -m grainlaw.calibration.datasets.virtual_lab "
                   + " ".join(argv if argv is not None else sys.argv[1:]), **base)
    print(json.dumps(dict(out=a.out, runs=len(man["runs"]),
                          failed=[k for k, v in man["runs"].items() if v["status"]])))
    return 0


if __name__ == "__main__":
    sys.exit(main())


def convergence_summary(runs: dict, reference: int) -> dict:
    """The particle-count study: ``runs`` = {N: [Experiment per seed]} of one path (TC);
    per N the seed mean ± sample sd of η_peak, η_cs (mean over the last 20 % of the strain),
    ε_v at the end, and the RMS distance of the N's seed-mean curve from the ``reference``
    N's (η over max η of the reference, ε_v absolute: the held-out table's measures) on a
    common axial-strain grid; plus the seed-to-seed band of the same measures (RMS of the
    sd over the grid)."""
    grid = np.linspace(0.0, min(float(np.abs(e.axial_strain).max()) for v in runs.values()
                                for e in v), 201)

    def curves(exps, c):
        return np.array([np.interp(grid, np.abs(e.axial_strain), e.column(c)) for e in exps])
    ref_eta = curves(runs[reference], "eta").mean(0)
    ref_ev = curves(runs[reference], "ev").mean(0)
    out = {}
    for n, exps in sorted(runs.items()):
        eta, ev = curves(exps, "eta"), curves(exps, "ev")
        tail = grid >= 0.8 * grid[-1]
        stats = dict(eta_peak=eta.max(1), eta_cs=eta[:, tail].mean(1), ev_end=ev[:, -1])
        row = {k: [float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else None]
               for k, v in stats.items()}
        row["seeds"] = len(exps)
        row["eta_rms_vs_ref"] = float(np.sqrt(np.mean((eta.mean(0) - ref_eta) ** 2))
                                      / ref_eta.max())
        row["ev_rms_vs_ref"] = float(np.sqrt(np.mean((ev.mean(0) - ref_ev) ** 2)))
        if len(exps) > 1:
            row["eta_band"] = float(np.sqrt(np.mean(eta.std(0, ddof=1) ** 2)) / ref_eta.max())
            row["ev_band"] = float(np.sqrt(np.mean(ev.std(0, ddof=1) ** 2)))
        out[n] = row
    return out
