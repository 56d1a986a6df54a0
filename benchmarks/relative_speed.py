"""Speed of the working tree relative to an older commit, measured in the same minutes.

    python benchmarks/relative_speed.py --base c902def [--bench dem|constitutive|both]
        [--rounds 5] [--json]

Absolute speed targets were set on whatever machine their author had; on another machine
(or on a shared virtual machine whose speed drifts by ±30 % within seconds, as the 2-core
EPYC of 2026-12-17 did) only a comparison with the code the target was measured on, run
here and now, says whether the target's ratio is met. This script makes a detached git
worktree of ``--base`` (kept under ``benchmarks/.cache/worktrees`` for the next call), then
runs the *base tree's own* benchmark script and the current tree's one in alternating
subprocesses (the order swaps every round, so a drift in host speed hits both equally),
each with its own Numba cache and one thread:

* ``dem``: ``dem_throughput.py --n N --steps 2000 --threads 1 --repeat 3`` (``--n``,
  default 2000), the current tree timing the base tree's cached packing (``--packing``;
  ``same_packing`` says whether it could read it) → keys ``pairs_per_particle`` (a check:
  ratio 1 on the same packing), ``particle_steps_per_s`` and, where both trees report it,
  ``particle_steps_per_cpu_s`` (the figure to read on a loaded machine; the first call in a tree also compacts and caches its packing:
  about a minute for an old tree);
  ``--dem-args "..."`` appends options to both trees' DEM command, and ``--same-script``
  runs the *current* tree's ``dem_throughput.py`` on the base tree's package (its newer
  options then work for the old engine: ``--shear-strain``, ``--reorder``; the script
  checks what the engine has);
* ``constitutive``: ``constitutive_speed.py --n 20000 --repeat 5`` → the ``implicit_*_1t``
  keys (and ``cutting_plane_sand_1t`` where the base has it).

Prints, per key, both trees' best and median over the rounds and their ratios
(current / base; > 1 is faster now). Threading layer: ``NUMBA_THREADING_LAYER`` if set,
else ``omp`` (old trees slow down under Debian's TBB, issue 8); the figures are one-thread
figures, so the layer matters only for the launch of the batch kernels.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

BENCHES = {
    "dem": (["benchmarks/dem_throughput.py", "--n", "2000", "--steps", "2000", "--threads", "1",
             "--repeat", "3", "--json"],
            lambda d: {"particle_steps_per_s": d["particle_steps_per_s"],
                       "pairs_per_particle": d["pairs_per_particle"],
                       **({"particle_steps_per_cpu_s": d["particle_steps_per_cpu_s"]}
                          if "particle_steps_per_cpu_s" in d else {})}),
    "constitutive": (["benchmarks/constitutive_speed.py", "--n", "20000", "--repeat", "5", "--json"],
                     lambda d: {k: v for k, v in d["updates_per_s"].items()
                                if k.endswith("_1t") and (k.startswith("implicit_")
                                                          or k.startswith("cutting_plane_sand"))}),
}


def worktree(base: str, cache: Path) -> Path:
    """A detached worktree of ``base`` (a commit, tag or branch), made once."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--verify", f"{base}^{{commit}}"], cwd=ROOT,
                             check=True, capture_output=True, text=True).stdout.strip()
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        raise ValueError(f"--base must name a commit of this git checkout, got {base!r}") from exc
    path = cache / "worktrees" / sha[:12]
    if not (path / "benchmarks").is_dir():
        path.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "worktree", "add", "--detach", str(path), sha], cwd=ROOT,
                       check=True, capture_output=True)
    return path


def base_packing(tree: Path, n: int) -> Path | None:
    """The compacted packing the base tree's DEM benchmark cached (the newest, if several)."""
    cache = tree / "benchmarks" / ".cache"
    found = sorted([*cache.glob(f"peritriax_d3_n{n}_s1.npz"),
                    *cache.glob(f"peritriax_d3_n{n}_s1_*.npz")],
                   key=lambda f: f.stat().st_mtime)
    return found[-1] if found else None


def measure(tree: Path, bench: str, cache: Path, n: int = 2000,
            packing: Path | None = None, dem_args: tuple = (), script: Path | None = None) -> dict:
    """One subprocess of ``bench`` in ``tree``: the keys of its JSON line (``n``: spheres
    of the DEM scene; ``packing``: a compacted packing to time instead of the tree's own;
    ``dem_args``: more options of the DEM script; ``script``: that script, if not the
    tree's own)."""
    args, pick = BENCHES[bench]
    if bench == "dem":
        args = [str(n) if k > 0 and args[k - 1] == "--n" else v for k, v in enumerate(args)]
        if script is not None:
            # that script's default cache is its own tree's: point it at this tree's packings
            args = [str(script)] + args[1:] + ["--cache", str(tree / "benchmarks" / ".cache")]
        if packing is not None:
            args = args + ["--packing", str(packing)]
        args = args + list(dem_args)
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_NUM_THREADS="1",
               NUMBA_CACHE_DIR=str(cache / "numba" / tree.name))
    env.setdefault("NUMBA_THREADING_LAYER", "omp")
    out = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True,
                         text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{bench} benchmark failed in {tree}:\n{out.stderr[-2000:]}")
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("{")][-1]
    return pick(json.loads(line))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", required=True, help="commit to compare with (e.g. c902def)")
    ap.add_argument("--bench", default="both", choices=("dem", "constitutive", "both"))
    ap.add_argument("--rounds", type=int, default=5, help="alternations per benchmark (>= 1)")
    ap.add_argument("--n", type=int, default=2000,
                    help="spheres of the DEM scene (>= 100; 8000 is the issue's large one)")
    ap.add_argument("--cache", default=str(HERE / ".cache"))
    ap.add_argument("--dem-args", default="", help="more options for both trees' DEM script")
    ap.add_argument("--same-script", action="store_true",
                    help="run the current tree's DEM script on the base tree's package too")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.rounds < 1:
        raise ValueError(f"--rounds must be >= 1, got {a.rounds}")
    if a.n < 100:
        raise ValueError(f"--n must be >= 100 spheres, got {a.n}")
    cache = Path(a.cache).resolve()
    trees = {"base": worktree(a.base, cache), "current": ROOT}
    benches = ["dem", "constitutive"] if a.bench == "both" else [a.bench]
    load0 = os.getloadavg()[0]
    import shlex
    dem_args = tuple(shlex.split(a.dem_args))
    result = {"base": a.base, "rounds": a.rounds, "n": a.n, "dem_args": a.dem_args,
              "same_script": a.same_script,
              "layer": os.environ.get("NUMBA_THREADING_LAYER", "omp"), "figures": {}}
    for bench in benches:
        samples = {"base": [], "current": []}
        packing = None
        for r in range(a.rounds):
            order = ("base", "current") if r % 2 == 0 else ("current", "base")
            for who in order:
                if who == "base" or bench != "dem":
                    samples[who].append(measure(
                        trees[who], bench, cache, a.n, dem_args=dem_args,
                        script=ROOT / BENCHES["dem"][0][0] if a.same_script else None))
                    continue
                if r == 0:
                    # time the base's own packing: two packings of one seed differ in their
                    # pairs per particle, and so in particle-steps/s (by 7 % on 2026-12-17)
                    packing = base_packing(trees["base"], a.n)
                try:
                    samples[who].append(measure(trees[who], bench, cache, a.n, packing,
                                                dem_args))
                except RuntimeError:
                    if packing is None:
                        raise
                    packing = None  # a checkpoint this code cannot read: its own packing
                    samples[who].append(measure(trees[who], bench, cache, a.n,
                                                dem_args=dem_args))
                result["same_packing"] = packing is not None
        keys = sorted(set(samples["base"][0]) & set(samples["current"][0]))
        for k in keys:
            b = [s[k] for s in samples["base"]]
            c = [s[k] for s in samples["current"]]
            rd = (lambda x: round(x)) if max(b) >= 1000 else (lambda x: round(x, 3))
            result["figures"][k] = {
                "base_best": rd(max(b)), "current_best": rd(max(c)),
                "base_median": rd(statistics.median(b)),
                "current_median": rd(statistics.median(c)),
                "ratio_best": round(max(c) / max(b), 3),
                "ratio_median": round(statistics.median(c) / statistics.median(b), 3)}
    result["loadavg"] = [round(load0, 2), round(os.getloadavg()[0], 2)]
    if a.json:
        print(json.dumps(result))
    else:
        for k, v in result["figures"].items():
            print(f"{k:>28s}  base {v['base_best']:>10}  now {v['current_best']:>10}  "
                  f"×{v['ratio_best']:.2f} (medians ×{v['ratio_median']:.2f})")
        print(f"load average {result['loadavg']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
