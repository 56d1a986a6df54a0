"""Is the DEM's dilatancy a function of (η, ψ) alone? The hypothesis every state-parameter
model here makes (Dafalias & Manzari 2004 eq. 13 D = A_d (α^d − α):n, α^d = g M exp(n_d ψ);
Nor-Sand's D_min = χ ψ): the same (η, ψ) gives the same D = dε_v^p/dε_q^p on a drained and
an undrained path. Measured on the virtual laboratory's seed means, scene by scene:

* plastic strains: ε_v^p = ε_v − ∫ dp/K(p), K = K0 (p/p0)^n_e from the isotropic loading
  branch (``heldout.elastic_exponent``); ε_q^p = ε_q − (q − q0)/(3G), G from
  ``heldout.small_strain_moduli``;
* ψ = e − e_c(p) on the CSL of the four scenes' TC critical states (``heldout.csl_from``);
* D by central differences of ε_v^p against ε_q^p on each path's strain grid.

Pairs each undrained point with the drained TC point of the same scene nearest in (η, ψ)
(within Δη = 0.03 and Δψ = 0.01) and compares the two D's: if D(η, ψ) held, their ratio would be 1 within the
seed-scatter. Writes the chart ``docs/img/dilatancy_drained_undrained.png`` and one JSON line.

    python studies/dilatancy_drained_undrained.py [--json] [--chart FILE]
"""
from __future__ import annotations

import argparse
import json

import numpy as np

from grainlaw.calibration import heldout as H
from grainlaw.calibration.datasets import load_virtual_lab


def plastic_dilatancy(exp, K0, n_e, p0, G):
    """(η, p, ψ-ready e, D) along a shear path, rows past 1 % axial strain (where the
    elastic part is small against the plastic) and before 20 % (the seed means' noise
    dominates the slopes near the critical state)."""
    p, q = exp.column("p"), exp.column("q")
    ev, eq = exp.column("ev"), exp.column("eq")
    # ∫_{p0}^{p} dp / (K0 (p/p0)^n_e)
    evel = p0 / K0 * ((p / p0) ** (1 - n_e) - 1) / (1 - n_e)
    evp = ev - evel
    eqp = eq - (q - q[0]) / (3 * G)
    ea = np.abs(exp.axial_strain)
    D = np.gradient(evp, eqp)
    keep = (ea > 0.01) & (ea < 0.20) & np.isfinite(D)
    return exp.column("eta")[keep], p[keep], exp.column("e")[keep], D[keep]


def compare(scene: str, csl) -> dict:
    d = load_virtual_lab(scene)
    iso = H.first_segment(d["ISO"])
    el = H.elastic_exponent(iso)
    mod = H.small_strain_moduli(iso, d["TC"])
    M = H.critical_state(d["TC"])["eta"]
    out = {}
    tc = plastic_dilatancy(d["TC"], el["K0"], el["n_e"], el["p0"], mod["G"])
    psi_tc = tc[2] - csl.e_c(tc[1])
    for pn in ("CVC",):
        if pn not in d:
            continue
        cv = plastic_dilatancy(d[pn], el["K0"], el["n_e"], el["p0"], mod["G"])
        psi_cv = cv[2] - csl.e_c(cv[1])
        pairs = []
        for i in range(len(cv[0])):
            # the nearest drained state within Δη = 0.03, Δψ = 0.01 (about the seed
            # scatter of each: the seed means' band)
            dist = np.hypot((tc[0] - cv[0][i]) / 0.03, (psi_tc - psi_cv[i]) / 0.01)
            j = int(np.argmin(dist))
            if dist[j] < 1.0:
                pairs.append((float(cv[0][i]), float(psi_cv[i]), float(cv[3][i]),
                              float(tc[0][j]), float(psi_tc[j]), float(tc[3][j]),
                              float(cv[1][i] / tc[1][j])))
        out[pn] = dict(pairs=pairs, undrained=[a.tolist() for a in (cv[0], psi_cv, cv[3])])
    out["TC"] = [a.tolist() for a in (tc[0], psi_tc, tc[3])]
    out["M"], out["n_e"] = M, el["n_e"]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--chart", default=None)
    a = ap.parse_args(argv)
    scenes = ("dense100", "dense400", "loose100", "loose400")
    data = {s: load_virtual_lab(s) for s in scenes}
    csl = H.csl_from([data[s]["TC"] for s in scenes])
    res = {s: compare(s, csl) for s in scenes}
    summary = {}
    for s, r in res.items():
        pr = r.get("CVC", {}).get("pairs", [])
        if pr:
            ratio = np.array([u[2] / t[5] for u, t in zip(pr, pr) if abs(t[5]) > 0.05])
            summary[s] = dict(n_pairs=len(pr), median_D_ratio=float(np.median(ratio))
                              if len(ratio) else None,
                              D_undrained=float(np.median([u[2] for u in pr])),
                              D_drained=float(np.median([u[5] for u in pr])),
                              median_p_ratio=float(np.median([u[6] for u in pr])))
        else:
            summary[s] = dict(n_pairs=0)
    if a.chart:
        from matplotlib.figure import Figure
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        fig = Figure(figsize=(4 * len(scenes), 3.6))
        FigureCanvasAgg(fig)
        for k, s in enumerate(scenes):
            ax = fig.add_subplot(1, len(scenes), k + 1)
            r = res[s]
            sc = ax.scatter(r["TC"][0], r["TC"][2], c=r["TC"][1], marker="o", s=10,
                            cmap="viridis", vmin=-0.15, vmax=0.02, label="drained TC")
            if "CVC" in r:
                u = r["CVC"]["undrained"]
                ax.scatter(u[0], u[2], c=u[1], marker="^", s=14, cmap="viridis",
                           vmin=-0.15, vmax=0.02, edgecolors="k", linewidths=0.3,
                           label="undrained CVC")
            ax.axhline(0, color="k", lw=0.6)
            ax.set(xlabel=r"$\eta$", ylabel=r"$D = d\varepsilon_v^p/d\varepsilon_q^p$", title=s,
                   ylim=(-1.0, 0.5))
            ax.grid(alpha=0.3)
            if k == 0:
                ax.legend(fontsize=7)
        fig.subplots_adjust(left=0.05, right=0.9, wspace=0.3, bottom=0.15)
        fig.colorbar(sc, cax=fig.add_axes([0.92, 0.15, 0.01, 0.7]), label=r"$\psi$")
        fig.savefig(a.chart, dpi=90)
    line = dict(study="dilatancy_drained_undrained", scenes=summary)
    print(json.dumps(line) if a.json else json.dumps(line, indent=1))


if __name__ == "__main__":
    main()
