"""The particle-count study of the virtual laboratory (issue 25 item 1): drained TC, dense,
100 kPa, to 25 %, seeds 1–3 at N = 1000, 2000, 4000 (``--n``), each N's seed mean against
the largest N's in the held-out table's own measures (``virtual_lab.convergence_summary``).
Runs (or reads back: resumable) the DEM through ``virtual_lab.generate``; prints one JSON
line.

    NUMBA_NUM_THREADS=1 python studies/virtual_lab_convergence.py --out DIR [--n 1000,2000,4000]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from grainlaw.calibration.datasets import virtual_lab as VL
from grainlaw.calibration.experiment import Experiment
from grainlaw.dem.lab.record import Result


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--n", default="1000,2000,4000")
    ap.add_argument("--scene", default="dense100")
    ap.add_argument("--seeds", default="1,2,3")
    a = ap.parse_args(argv)
    ns = [int(x) for x in a.n.split(",")]
    seeds = tuple(int(x) for x in a.seeds.split(","))
    log = lambda m: print(m, file=sys.stderr, flush=True)
    runs, cost = {}, {}
    for n in ns:
        man = VL.generate(a.out, n=n, seeds=seeds, paths=("TC",), scenes=(a.scene,), log=log,
                          command="studies/virtual_lab_convergence.py " + " ".join(sys.argv[1:]))
        _, p0 = VL.SCENES[a.scene]
        pth = VL.lab_path("TC", p0)
        runs[n] = [Experiment.from_result(Result.load(Path(a.out) / "raw" / a.scene
                                                      / f"n{n}_s{s}" / "TC"), name="TC",
                                          path=pth) for s in seeds]
        cost[n] = sum(man["runs"][f"{a.scene}/n{n}_s{s}/TC"]["wall_s"] for s in seeds)
    summ = VL.convergence_summary(runs, max(ns))
    for n in summ:
        summ[n]["wall_s_3_seeds"] = cost[n]
    print(json.dumps(dict(study="virtual_lab_convergence", scene=a.scene, path="TC",
                          reference=max(ns), by_n=summ)))


if __name__ == "__main__":
    main()
