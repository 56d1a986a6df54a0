"""Is the DEM's elasticity the model's? (issue 25: what limits the undrained predictions.)

Reads the virtual laboratory's stiffness probes (``python -m
grainlaw.calibration.datasets.virtual_lab --probes``: small isotropic compressions from
states along ISO, TC and CVC, seeds 1–3) and, per density (both pressures together),
fits ``heldout.stiffness_law`` — K = K_a (p/p_a)^n_e (e_g − e)²/(1 + e) / (1 + c_k η²) —
to the ISO and TC probes only, then predicts the CVC, TE and CVE probes, which the fit
never saw (CVC: constant void ratio, p′ up to 16 p0, the stress ratio alone changes the
stiffness there; TE and CVE: the other Lode angle). Probes from a liquefied state
(p′ < 0.2 p0, or K ≤ 0: a loose sample collapsing under the probe) are left out. Also fits the same law with Hardin's e_g = 2.97 and c_k = 0 (the published
Dafalias–Manzari elasticity, n_e free) for comparison, and ``lode_on_iso_tc_te``: the law
fitted with the TE probes too, with and without η/g on the extension paths (is the
softening Lode-dependent?). One JSON line; ``--chart FILE``
draws K_law against K_DEM.

    python studies/stiffness_probes.py [--root DIR] [--json] [--chart docs/img/stiffness_probes.png]
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from grainlaw.calibration import heldout as H
from grainlaw.calibration.datasets import load_probes
from grainlaw.calibration.datasets.virtual_lab import SCENES
from grainlaw.constitutive.csl import P_ATM


def law_K(law, r):
    return H.stiffness_K(law, r["p"], r["e"], r["eta"])


def _elastic(r):
    return r["K"] > 0 and r["p"] > 0.2 * SCENES[r["scene"]][1]


def hardin_only(rows):
    """K = K_a (p/p_a)^n (2.97 − e)²/(1 + e): the published void-ratio function, no c_k."""
    p = np.array([r["p"] for r in rows])
    e = np.array([r["e"] for r in rows])
    K = np.array([r["K"] for r in rows])
    y = np.log(K) - 2 * np.log(2.97 - e) + np.log1p(e)
    A = np.column_stack([np.ones_like(p), np.log(p / P_ATM)])
    (lk, n), *_ = np.linalg.lstsq(A, y, rcond=None)
    return dict(K_a=float(np.exp(lk)), n_e=float(n), e_g=2.97, c_k=0.0)


EXTENSION = ("TE", "CVE")


def lode_law(cal):
    """The law with η/g on the extension paths (g fitted, one more parameter), least
    squares in log K on ``cal`` (which must hold extension probes): is the DEM's
    softening per η² Lode-dependent? Returns the five parameters and rms."""
    from scipy.optimize import least_squares
    p, e, eta, K = (np.array([r[k] for r in cal], float) for k in ("p", "e", "eta", "K"))
    ext = np.array([r["path"] in EXTENSION for r in cal])

    def res(x):
        law = dict(zip(("K_a", "n_e", "e_g", "c_k"), (np.exp(x[0]), *x[1:4])))
        return np.log(H.stiffness_K(law, p, e, np.where(ext, eta / x[4], eta)) / K)
    r = least_squares(res, [np.log(4e7), 0.03, e.max() + 0.5, 0.2, 0.9],
                      bounds=([-np.inf, 0, e.max() + 0.01, 0, 0.3], [np.inf, 0.95, 10, 10, 1.5]))
    lKa, n, eg, ck, g = r.x
    return dict(K_a=float(np.exp(lKa)), n_e=float(n), e_g=float(eg), c_k=float(ck),
                g=float(g), rms=float(np.sqrt(np.mean(r.fun ** 2))))


def lode_K(law, r):
    eta = r["eta"] / law["g"] if r["path"] in EXTENSION else r["eta"]
    return H.stiffness_K(law, r["p"], r["e"], eta)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=None)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--chart", default=None)
    a = ap.parse_args(argv)
    dens = {"dense": ("dense100", "dense400"), "loose": ("loose100", "loose400"),
            "all": tuple(SCENES)}
    out, pts = {}, {}
    for d, scenes in dens.items():
        rows = [dict(r, scene=sc) for sc in scenes for r in load_probes(sc, root=a.root)]
        cal = [r for r in rows if r["path"] in ("ISO", "TC")]
        # a probe from a liquefying state (p′ < 0.2 p0, or K <= 0: the loose sample
        # collapses under the probe) has no elastic meaning
        held = [r for r in rows if r["path"] not in ("ISO", "TC") and _elastic(r)]
        law = H.stiffness_law(cal)
        pub = hardin_only(cal)
        res = {}
        for name, lw in (("law", law), ("published", pub)):
            parts = [("calibration", cal)] + [(f"{pn}_heldout", [r for r in held
                                                                  if r["path"] == pn])
                                              for pn in ("CVC", "TE", "CVE")]
            for part, rr in parts:
                if not rr:
                    continue
                err = np.array([law_K(lw, r) / r["K"] - 1 for r in rr])
                res[f"{name}_{part}"] = dict(rms=float(np.sqrt(np.mean(err ** 2))),
                                             mean=float(np.mean(err)),
                                             worst=float(err[np.argmax(np.abs(err))]))
        # the Lode question, answered with the TE probes as calibration too
        cal3 = [r for r in rows if r["path"] in ("ISO", "TC", "TE") and _elastic(r)]
        ll = lode_law(cal3)
        lode = dict(law={k: round(v, 5) for k, v in ll.items()})
        for name, fn in (("eta_only", lambda r: law_K(H.stiffness_law(cal3), r)),
                         ("lode", lambda r: lode_K(ll, r))):
            for pn in ("TE", "CVE", "CVC"):
                err = np.array([fn(r) / r["K"] - 1 for r in rows
                                if r["path"] == pn and _elastic(r)])
                lode[f"{name}_{pn}"] = dict(rms=round(float(np.sqrt(np.mean(err ** 2))), 4),
                                            mean=round(float(np.mean(err)), 4))
        out[d] = dict(lode_on_iso_tc_te=lode, law={k: round(v, 5) if isinstance(v, float) else v
                           for k, v in law.items()},
                      published={k: round(v, 5) for k, v in pub.items()},
                      K_range_MPa=[round(min(r["K"] for r in rows if _elastic(r)) / 1e6, 2),
                                   round(max(r["K"] for r in rows) / 1e6, 2)],
                      max_dq_dp=round(max(abs(r["dq_dp"]) for r in rows if _elastic(r)), 3),
                      left_out=sum(not _elastic(r) for r in rows), **res)
        pts[d] = (rows, law, pub)
    if a.chart:
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        fig = Figure(figsize=(13, 4.2))
        FigureCanvasAgg(fig)
        for k, (d, (rows, law, pub)) in enumerate(pts.items()):
            ax = fig.add_subplot(1, len(pts), k + 1)
            for path, mk in (("ISO", "s"), ("TC", "o"), ("CVC", "^"), ("TE", "v"),
                             ("CVE", "D")):
                rr = [r for r in rows if r["path"] == path and _elastic(r)]
                if not rr:
                    continue
                x = [r["K"] / 1e6 for r in rr]
                ax.scatter(x, [law_K(law, r) / 1e6 for r in rr], marker=mk, s=22,
                           label=f"{path}" + ("" if path in ("ISO", "TC") else " (held out)"))
                ax.scatter(x, [law_K(pub, r) / 1e6 for r in rr], marker=mk, s=14,
                           facecolors="none", edgecolors="gray",
                           label=f"{path}: e_g = 2.97, c_k = 0" if k == 0 else None)
            lo = min(r["K"] for r in rows if _elastic(r)) / 1e6 * 0.8
            hi = max(r["K"] for r in rows) / 1e6 * 1.2
            ax.plot([lo, hi], [lo, hi], "k-", lw=0.7)
            ax.set(xlabel="K of the DEM probe (MPa)", ylabel="K of the law (MPa)",
                   title=f"{d}: e_g = {law['e_g']:.2f}, c_k = {law['c_k']:.2f}, "
                         f"n_e = {law['n_e']:.2f}", xlim=(lo, hi), ylim=(lo, hi))
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(a.chart, dpi=90)
    line = dict(study="stiffness_probes", densities=out)
    print(json.dumps(line) if a.json else json.dumps(line, indent=1))


if __name__ == "__main__":
    main()
