"""Is there an elastic range in the K0 direction? (issue 25: why every model misses K0.)

From the virtual laboratory's samples (seed 1, N = 1000), one-dimensional compression
to σ_a = r · p0 and back to σ_a = p0 (zero lateral strain throughout), r = 1.25 … 4: the
DEM's residual axial strain after the cycle over the strain at its top (0 = elastic, 1 =
no recovery) and the η at the top, against the same cycle of the held-out table's best
model (DMXP, its fitted parameters) with Toyoura's yield cone m = 0.01 and with m = 0.2.
Prints one JSON line.

    NUMBA_NUM_THREADS=1 python studies/k0_probe.py --samples DIR --fits predict_dem.json
        [--scenes dense100,loose100] [--ratios 1.25,1.5,2,4]

``--samples``: a virtual-lab ``--out`` directory (``raw/<scene>/n1000_s1/sample.npz``);
``--fits``: the JSON of ``benchmarks/predict_dem.py`` (its DMXP parameters).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from grainlaw.constitutive import paths as P
from grainlaw.calibration import heldout as H
from grainlaw.calibration.experiment import Experiment


def cycle(p0: float, r: float) -> P.Path:
    """K0 loading to σ_a = r p0, K0 unloading to σ_a = p0 (axis 3)."""
    up = P.k0(end=P.EndCondition("s33", r * p0)).segments[0]
    down = P.k0(rate=-1e-3, end=P.EndCondition("s33", p0)).segments[0]
    return P.Path((up, down))


def residual(ea, seg):
    top = float(np.max(ea[seg == 0]))
    return top, float(ea[-1]) / top if top > 0 else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", required=True)
    ap.add_argument("--fits", required=True)
    ap.add_argument("--scenes", default="dense100,loose100")
    ap.add_argument("--ratios", default="1.25,1.5,2,4")
    a = ap.parse_args(argv)
    from grainlaw.dem.lab import Sample, run
    fits = json.loads(Path(a.fits).read_text())["models"]["DMXP"]["parameters"]
    out = {}
    for sc in a.scenes.split(","):
        s = Sample.load(Path(a.samples) / "raw" / sc / "n1000_s1" / "sample.npz")
        p0 = float(fits[sc]["p0"])
        rows = []
        for r in (float(x) for x in a.ratios.split(",")):
            pth = cycle(p0, r)
            res = run(s, pth, record_every=50)
            e = Experiment.from_result(res, name="K0UL", path=pth)
            seg = np.asarray(e.column("segment")).astype(int)
            top, frac = residual(np.asarray(e.axial_strain), seg)
            row = dict(ratio=r, dem_top_strain=top, dem_residual=frac,
                       dem_eta_top=float(e.column("eta")[seg == 0][-1]))
            for m in (0.01, 0.2):
                ser = H.dm_simulator(80, refine=2)(dict(fits[sc], m=m), e)
                sm = np.asarray(ser.get("segment", np.zeros(len(ser["ea"])))).astype(int)
                t, f = residual(np.asarray(ser["ea"]), sm)
                row[f"model_m{m:g}_top_strain"], row[f"model_m{m:g}_residual"] = t, f
                row[f"model_m{m:g}_eta_top"] = float(np.asarray(ser["eta"])[sm == 0][-1])
                row[f"model_m{m:g}_status"] = int(ser.get("status", 0))
            rows.append(row)
        out[sc] = rows
    print(json.dumps(dict(study="k0_probe", scenes=out)))


if __name__ == "__main__":
    main()
