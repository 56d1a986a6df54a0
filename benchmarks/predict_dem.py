"""Held-out prediction of the DEM virtual laboratory (issue 25 item 4).

    NUMBA_NUM_THREADS=1 python benchmarks/predict_dem.py --json [--small] [--root DIR]
        [--scenes dense100,loose100,...] [--models MCC,S,DM,DMX] [--max-nfev 200]

Reads the seed-averaged DEM experiments of ``grainlaw.calibration.datasets`` (made by
``python -m grainlaw.calibration.datasets.virtual_lab``; ``--small`` makes and reads the
reduced-size set the slow test runs), calibrates every model on its calibration set
(``calibration.heldout.CALIBRATION_SETS``) per scene and predicts every other path of the
scene. Prints one JSON line with ``--json``:

    {"models": {NAME: {"n_params": int, "parameters": {scene: {...}},
                       "calibrated_on": [...],
                       "paths": {"scene/PATH": {"eta_rms", "ev_rms", "p_rms" (undrained),
                                                "status", "strain_reached", "reached",
                                                "calibration"}}}},
     "best": NAME, "worst": {NAME: {"score", "path", "by"}}, "targets": {...}, ...}

eta_rms = RMS of (η_model − η_DEM)/max|η_DEM|, ev_rms absolute, p_rms = RMS of
(p′_model − p′_DEM)/p0 on the undrained paths; "best" = the model whose worst held-out
error over its target (``worst``) is smallest. Writes ``predict_dem.json`` and one
chart per scene (``predict_<scene>.png``) under ``benchmarks/out/predict_dem/``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "out" / "predict_dem"


def _plot(data, series, models, f):
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    names = [p for p in data if p != "ISO"]
    fig = Figure(figsize=(3.2 * len(names), 6))
    FigureCanvasAgg(fig)
    col = dict(MCC="tab:red", S="tab:blue", DM="tab:green", DMX="tab:olive", DMXP="tab:cyan", DMXE="tab:pink", NorSand="tab:purple",
               CASM="tab:orange")
    for i, pn in enumerate(names):
        e = data[pn]
        x = np.abs(e.axial_strain) * 100
        for row, (c, lab) in enumerate((("eta", "η"), ("p" if pn.startswith("CV") else "ev",
                                                        "p (kPa)" if pn.startswith("CV")
                                                        else "ε_v (%)"))):
            ax = fig.add_subplot(2, len(names), i + 1 + row * len(names))
            sc = 1e-3 if c == "p" else (100 if c == "ev" else 1)
            y = e.column(c) * sc
            sd = e.column(c + "_std") * sc if c + "_std" in e else 0 * y
            ax.fill_between(x, y - sd, y + sd, color="0.8")
            ax.plot(x, y, "k-", lw=1.2, label="DEM mean ± sd")
            for m in models:
                s = series.get((m, pn))
                if s is not None:
                    ax.plot(np.abs(s["ea"]) * 100, np.asarray(s[c]) * sc, "-",
                            color=col.get(m, None), lw=1, label=m)
            ax.set(xlabel="|ε_a| (%)", ylabel=lab, title=pn if row == 0 else "")
            ax.grid(alpha=0.3)
            if i == 0 and row == 0:
                ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(f, dpi=80)


def chart(j: dict, f):
    """Worst held-out error (over its target) against fitted+measured parameters and
    against the CPU cost of one plastic update, one point per model and density."""
    from matplotlib.figure import Figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from grainlaw.calibration.heldout import worst_heldout
    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    axs = [fig.add_subplot(1, 2, i + 1) for i in range(2)]
    mk = dict(dense="o", loose="s")
    colors = dict(MCC="tab:red", S="tab:blue", DM="tab:green", DMX="tab:olive", DMXP="tab:cyan", DMXE="tab:pink", NorSand="tab:purple",
                  CASM="tab:orange")
    for m, t in j["models"].items():
        for dens in ("dense", "loose"):
            for errors, fill in ((("eta_rms", "ev_rms", "p_rms"), True),
                                 (("eta_rms", "ev_rms"), False)):
                w = worst_heldout(t, dens, errors)
                if w["path"] is None:
                    continue
                y = min(w["score"], 1e3)
                for ax, x in zip(axs, (t["n_params"], (t.get("cost_s") or np.nan) * 1e6)):
                    ax.plot(x, y, mk[dens], ms=8, color=colors.get(m),
                            mfc=colors.get(m) if fill else "none",
                            label=f"{m} ({dens}{'' if fill else ', drained'})")
                    ax.annotate(f"{w['path'].split('/')[1]} {w['by'].split('_')[0]}", (x, y),
                                fontsize=5, xytext=(4, 2), textcoords="offset points")
    for ax, xl in zip(axs, ("parameters (measured on the DEM + fitted)",
                            "CPU µs per plastic update (one core, tangent included)")):
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set(yscale="log", xlabel=xl, ylabel="worst held-out error / target",
               title="filled: all held-out paths; open: drained only")
        ax.grid(alpha=0.3, which="both")
    if any(t.get("cost_s") for t in j["models"].values()):
        axs[1].set_xscale("log")
    axs[0].legend(fontsize=5, ncol=2)
    fig.tight_layout()
    fig.savefig(f, dpi=90)


def markdown(j: dict) -> str:
    """The held-out table as markdown: one row per scene/path, per model
    eta_rms / ev_rms (drained) or eta_rms / p_rms (undrained); (c) marks a calibration
    path, a stopped run shows its status and the strain reached."""
    models = list(j["models"])
    keys = sorted({k for t in j["models"].values() for k in t["paths"]})
    out = ["| scene/path | " + " | ".join(models) + " |", "|---" * (len(models) + 1) + "|"]
    f = (lambda v: "–" if v is None else f"{v:.3f}")
    for k in keys:
        row = [k]
        for m in models:
            e = j["models"][m]["paths"].get(k)
            if e is None:
                row.append("")
                continue
            b = e.get("p_rms") if "p_rms" in e else e.get("ev_rms")
            c = f"{f(e.get('eta_rms'))} / {f(b)}"
            if e.get("calibration"):
                c += " (c)"
            if e.get("status"):
                c += f" stopped (status {e['status']}) at {100 * e['strain_reached']:.1f} %"
            row.append(c)
        out.append("| " + " | ".join(row) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--small", action="store_true",
                    help="make (if needed) and use the reduced-size dataset")
    ap.add_argument("--root", default=None, help="the dataset's --out directory")
    ap.add_argument("--n", type=int, default=None)
    ap.add_argument("--scenes", default=None)
    ap.add_argument("--models", default="MCC,S,DM,DMX,DMXP,DMXE,NorSand,CASM")
    ap.add_argument("--max-nfev", type=int, default=200)
    ap.add_argument("--n-steps", type=int, default=None,
                    help="driver increments per segment (default heldout.N_STEPS)")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--markdown", action="store_true", help="also print the table as markdown "
                    "(stderr)")
    ap.add_argument("--chart", default=None,
                    help="also draw the model-choice chart to this file (docs/img/model_choice.png)")
    ap.add_argument("--no-cache", action="store_true",
                    help="refit even where fits.json holds a fit of the same data")
    a = ap.parse_args(argv)
    from grainlaw.calibration.datasets import load_virtual_lab, load_probes
    from grainlaw.calibration.datasets import virtual_lab as VL
    from grainlaw.calibration.heldout import virtual_lab_table, worst_heldout, TARGETS, N_STEPS
    log = lambda m: print(m, file=sys.stderr, flush=True)
    if a.small:
        root = Path(a.root or Path(a.out) / "virtual_lab_small")
        VL.generate(root, log=log, **VL.SMALL)
        n, scenes = VL.SMALL["n"], VL.SMALL["scenes"]
        if "DMXE" in a.models.split(","):
            # the law's calibration paths only: DMXE reads no other probe
            VL.generate_probes(root, n=n, seeds=VL.SMALL["seeds"], scenes=scenes,
                               names=("ISO", "TC"), levels=VL.SMALL_PROBE_LEVELS, log=log)
    else:
        root = Path(a.root) if a.root else VL.default_root()
        n, scenes = a.n or VL.N_PRODUCTION, tuple(VL.SCENES)
    if a.scenes:
        scenes = tuple(a.scenes.split(","))
    every = VL.SMALL["scenes"] if a.small else tuple(VL.SCENES)
    tcs = [d["TC"] for d in (load_virtual_lab(sc, n=n, root=root) for sc in every) if "TC" in d]
    data = {sc: load_virtual_lab(sc, n=n, root=root) for sc in scenes}
    data = {sc: d for sc, d in data.items() if d}
    if not data:
        raise SystemExit(f"no dataset under {root}: run python -m "
                         f"grainlaw.calibration.datasets.virtual_lab --out {root}")
    models = tuple(a.models.split(","))
    probes = ({sc: load_probes(sc, root=root) for sc in every} if "DMXE" in models
              else None)
    t0 = time.process_time()
    o = Path(a.out)
    o.mkdir(parents=True, exist_ok=True)
    cache = None if a.no_cache else o / ("fits_small.json" if a.small else "fits.json")
    table, series = virtual_lab_table(data, models, max_nfev=a.max_nfev,
                                      n_steps=a.n_steps or N_STEPS,
                                      log=log, cache=cache, csl_tcs=tcs, probes=probes)
    worst = {m: worst_heldout(t) for m, t in table.items() if t["parameters"]}
    best = min(worst, key=lambda m: worst[m]["score"]) if worst else None
    out = dict(models=table, best=best, worst=worst, targets=TARGETS,
               dataset=dict(root=str(root), n=n, scenes=list(data),
                            paths={sc: list(d) for sc, d in data.items()}),
               cpu_s=time.process_time() - t0)
    (o / ("predict_dem_small.json" if a.small else "predict_dem.json")).write_text(
        json.dumps(out, indent=1, default=float))
    for sc in data:
        _plot(data[sc], {(m, p): s for (m, s_, p), s in series.items() if s_ == sc}, models,
              o / f"predict_{sc}{'_small' if a.small else ''}.png")
    if a.markdown:
        print(markdown(json.loads(json.dumps(out, default=float))), file=sys.stderr)
    if a.chart:
        chart(json.loads(json.dumps(out, default=float)), a.chart)
    print(json.dumps(out, default=float) if a.json else json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
