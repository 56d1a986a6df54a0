"""Is the DEM's dilatancy a function of (η, ψ) alone? The hypothesis every state-parameter
model here makes (Dafalias & Manzari 2004 eq. 13 D = A_d (α^d − α):n, α^d = g M exp(n_d ψ);
Nor-Sand's D_min = χ ψ): the same (η, ψ) gives the same D = dε_v^p/dε_q^p on a drained and
an undrained path. Measured on the virtual laboratory's seed means, scene by scene:

* plastic strains: ε_v^p = ε_v − ∫ dp/K(p), K = K0 (p/p0)^n_e from the isotropic loading
  branch (``heldout.elastic_exponent``); ε_q^p = ε_q − (q − q0)/(3G), G from
  ``heldout.small_strain_moduli``;
* ψ = e − e_c(p) on the CSL of the four scenes' TC critical states (``heldout.csl_from``);
* D by central differences of ε_v^p against ε_q^p on each path's strain grid.

Also (``eta_at_psi`` in the JSON): the stress ratio of the undrained and the drained path
at the same ψ, on a grid of ψ.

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


def _cumtrapz(y, x):
    out = np.zeros_like(x)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(x))
    return out


def plastic_dilatancy(exp, moduli):
    """(η, p, ψ-ready e, D) along a shear path, rows past 1 % axial strain (where the
    elastic part is small against the plastic) and before 20 % (the seed means' noise
    dominates the slopes near the critical state). ``moduli(p, e, η)`` → (K, G) in Pa:
    ε_v^e = ∫ dp/K, ε_q^e = ∫ dq/(3G) along the path."""
    p, q = exp.column("p"), exp.column("q")
    ev, eq = exp.column("ev"), exp.column("eq")
    K, G = moduli(p, exp.column("e"), exp.column("eta"))
    evp = ev - _cumtrapz(1.0 / K, p)
    eqp = eq - _cumtrapz(1.0 / (3.0 * G), q)
    ea = np.abs(exp.axial_strain)
    D = np.gradient(evp, eqp)
    keep = (ea > 0.01) & (ea < 0.20) & np.isfinite(D)
    return exp.column("eta")[keep], p[keep], exp.column("e")[keep], D[keep]


def elasticity(scene, d, mode, law=None):
    """(K, G)(p, e, η) of the scene: ``iso`` K = K0 (p/p0)^n_e of the ISO loading branch
    and the small-strain G (constant); ``probes`` the stiffness law of the probes
    (``heldout.stiffness_law``), G scaled with K from the small-strain G at the TC's
    start."""
    iso = H.first_segment(d["ISO"])
    el = H.elastic_exponent(iso)
    G0 = H.small_strain_moduli(iso, d["TC"])["G"]
    if mode == "iso":
        return lambda p, e, eta: (el["K0"] * (p / el["p0"]) ** el["n_e"], np.full_like(p, G0))

    def K(p, e, eta):
        return H.stiffness_K(law, p, e, eta)
    tc = d["TC"]
    ref = K(tc.column("p")[:1], tc.column("e")[:1], tc.column("eta")[:1])[0]
    return lambda p, e, eta: (K(p, e, eta), G0 * K(p, e, eta) / ref)


PAIRS = (("CVC", "TC"), ("CVE", "TE"))
PSI_GRID = (-0.12, -0.10, -0.08, -0.06, -0.04)


def eta_at_psi(d, csl, undrained, drained, grid=PSI_GRID):
    """|η| and p/p0 of the undrained and the drained path at the same ψ (past 1 % axial
    strain, ψ on ``csl``), interpolated on ``grid`` where both paths pass it:
    {ψ: (η_u, η_d, p_u/p0, p_d/p0)}."""
    cur = []
    for name in (undrained, drained):
        e = d[name]
        k = np.abs(e.axial_strain) > 0.01
        psi = (e.column("e") - csl.e_c(e.column("p")))[k]
        o = np.argsort(psi)
        cur.append((psi[o], np.abs(e.column("eta"))[k][o],
                    (e.column("p") / e.column("p")[0])[k][o]))
    out = {}
    for ps in grid:
        if all(c[0][0] <= ps <= c[0][-1] for c in cur):
            (u, du, pu), (dd, ed, pd) = [(c[0], np.interp(ps, c[0], c[1]),
                                          np.interp(ps, c[0], c[2])) for c in cur]
            out[ps] = tuple(round(float(x), 3) for x in (du, ed, pu, pd))
    return out


def compare(scene: str, csl, mode="iso", law=None) -> dict:
    d = load_virtual_lab(scene)
    mod = elasticity(scene, d, mode, law)
    M = H.critical_state(d["TC"])["eta"]
    out = {}
    for pn, dn in PAIRS:
        if pn not in d or dn not in d:
            continue
        dr = plastic_dilatancy(d[dn], mod)
        psi_dr = dr[2] - csl.e_c(dr[1])
        cv = plastic_dilatancy(d[pn], mod)
        psi_cv = cv[2] - csl.e_c(cv[1])
        pairs = []
        for i in range(len(cv[0])):
            # the nearest drained state within Δη = 0.03, Δψ = 0.01 (about the seed
            # scatter of each: the seed means' band)
            dist = np.hypot((dr[0] - cv[0][i]) / 0.03, (psi_dr - psi_cv[i]) / 0.01)
            j = int(np.argmin(dist))
            if dist[j] < 1.0:
                pairs.append((float(cv[0][i]), float(psi_cv[i]), float(cv[3][i]),
                              float(dr[0][j]), float(psi_dr[j]), float(dr[3][j]),
                              float(cv[1][i] / dr[1][j])))
        out[pn] = dict(pairs=pairs, undrained=[a.tolist() for a in (cv[0], psi_cv, cv[3])],
                       drained=[a.tolist() for a in (dr[0], psi_dr, dr[3])])
    out["TC"] = out["CVC"]["drained"] if "CVC" in out else None
    out["eta_at_psi"] = {pn: eta_at_psi(d, csl, pn, dn) for pn, dn in PAIRS
                         if pn in d and dn in d}
    out["M"] = M
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--chart", default=None)
    ap.add_argument("--elasticity", choices=("iso", "probes"), default="iso",
                    help="the elastic strains: iso (K(p) of the ISO loading branch, the "
                    "small-strain G) or probes (heldout.stiffness_law on every scene's ISO "
                    "and TC stiffness probes)")
    a = ap.parse_args(argv)
    scenes = ("dense100", "dense400", "loose100", "loose400")
    data = {s: load_virtual_lab(s) for s in scenes}
    csl = H.csl_from([data[s]["TC"] for s in scenes])
    law = None
    if a.elasticity == "probes":
        from grainlaw.calibration.datasets import load_probes
        law = H.stiffness_law([r for s in scenes for r in load_probes(s, ("ISO", "TC"))])
    res = {s: compare(s, csl, a.elasticity, law) for s in scenes}
    summary = {}
    for s, r in res.items():
        summary[s] = {}
        for pn, dn in PAIRS:
            pr = r.get(pn, {}).get("pairs", [])
            if not pr:
                summary[s][pn] = dict(n_pairs=0)
                continue
            ratio = np.array([u[2] / u[5] for u in pr if abs(u[5]) > 0.05])
            summary[s][pn] = dict(
                n_pairs=len(pr), median_D_ratio=float(np.median(ratio)) if len(ratio) else None,
                D_undrained=float(np.median([u[2] for u in pr])),
                D_drained=float(np.median([u[5] for u in pr])),
                median_p_ratio=float(np.median([u[6] for u in pr])))
        summary[s]["eta_at_psi"] = {pn: {str(k): v for k, v in t.items()}
                                    for pn, t in r["eta_at_psi"].items()}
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
    line = dict(study="dilatancy_drained_undrained", elasticity=a.elasticity,
                law=law, scenes=summary)
    print(json.dumps(line) if a.json else json.dumps(line, indent=1))


if __name__ == "__main__":
    main()
