"""``grainlaw fit | predict | export``: the engineer's calibration tool on the command line,
a thin layer over :mod:`grainlaw.calibration.lab` (docs/lab_tests.md).

    grainlaw fit PROGRAMME.toml --model sand --out DIR [--fix G0=125,nu=0.05] [--free h0,A0]
                 [--tests D1,D2] [--increments N]
    grainlaw predict DIR/parameters.json PROGRAMME.toml --out DIR2
    grainlaw export DIR/parameters.json --to opensees|json [--units kPa|Pa] [--e-init E]

Bad input in the programme or its CSVs is one line naming the file, the row and the column,
exit status 2, before any fit starts. A fit that does not converge says so on the terminal
and in parameters.json (``"converged": false``), exit status 1.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from grainlaw.cli.dem import UsageError

__all__ = ["add_fit_commands"]


def _say(msg):
    print(msg, file=sys.stderr, flush=True)


def _programme(path):
    from grainlaw.calibration import lab
    try:
        return lab.load_programme(path)
    except lab.ProgrammeError as exc:
        raise UsageError(str(exc)) from None


def _kv(text, opt):
    out = {}
    for item in filter(None, (s.strip() for s in (text or "").split(","))):
        k, sep, v = item.partition("=")
        if not sep:
            raise UsageError(f"{opt}: {item!r} is not NAME=VALUE")
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise UsageError(f"{opt}: {k.strip()} = {v!r} is not a number") from None
    return out


def _positive_int(text):
    import argparse
    try:
        v = int(text)
    except ValueError:
        v = 0
    if not 1 <= v <= 100000:
        raise argparse.ArgumentTypeError(f"{text!r} must be an integer in [1, 100000]")
    return v


def _names(text):
    return [s.strip() for s in text.split(",") if s.strip()] if text else None


def _stress_unit(exps):
    from grainlaw.calibration.lab import STRESS_UNITS
    u = {e.provenance["units"]["stress"] for e in exps} - {None}
    if len(u) > 1:
        raise UsageError(f"the programme's tests use several stress units ({', '.join(sorted(u))}); "
                         "--fix stresses need one: give them in one unit per programme")
    name = u.pop() if u else "kPa"
    return STRESS_UNITS[name], name


def _do_fit(args):
    from grainlaw.calibration import lab
    from grainlaw.calibration.lab import plot_test
    exps = _programme(args.programme)
    spec = None
    try:
        spec = lab.model_spec(args.model)
        fix = _kv(args.fix, "--fix")
        unit, uname = _stress_unit(exps)
        fixv, fr = lab._parse_overrides(spec, fix, _names(args.free), unit)
        names = [e.name for e in exps]
        bad = [t for t in _names(args.tests) or () if t not in names]
        if bad:
            raise UsageError(f"--tests: {', '.join(bad)} not in the programme (has: "
                             f"{', '.join(names)})")
        lab.check_programme([e for e in exps if not args.tests or e.name in _names(args.tests)],
                            len(fr))
    except lab.ProgrammeError as exc:
        raise UsageError(str(exc)) from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fit = lab.fit_programme(exps, args.model, fix=fix, free=_names(args.free),
                            tests=_names(args.tests), stress_unit=unit,
                            n_steps=args.increments, max_nfev=args.max_nfev,
                            progress=None if not args.quiet else (lambda s: None))
    lab.write_parameters(fit, out / "parameters.json")
    pngs = []
    n = fit.increments["n_steps"]
    for e in exps:
        s = lab.predict(fit.parameters, e, args.model, n)
        pngs.append(plot_test(e, s, out / f"{e.name}.png",
                              title=f"{e.name} ({e.provenance['kind']}) — {args.model}"
                                    + ("" if e.name in fit.calibrated_on else ", predicted")))
    (out / "report.md").write_text(lab_report(fit, pngs, uname))
    status = "converged" if fit.converged else f"NOT CONVERGED ({fit.message})"
    _say(f"wrote {out}/parameters.json, report.md, {len(pngs)} PNGs; fit {status} in "
         f"{fit.wall_s:.1f} s")
    for k, why in fit.flags.items():
        _say(f"grainlaw: warning: {k}: {why}")
    print(json.dumps(dict(out=str(out), converged=fit.converged,
                          parameters={k: fit.parameters[k] for k in fit.ci95},
                          flags=sorted(fit.flags), wall_s=round(fit.wall_s, 2))))
    return 0 if fit.converged else 1


def lab_report(fit, pngs, uname="kPa") -> str:
    """``report.md`` of a fit: parameters with intervals and flags, the end-state fits and
    each test's closeness to critical, the increments' convergence check, the plots."""
    r = fit.result
    L = [f"# grainlaw fit: model `{fit.model}`", "",
         f"Calibrated on: {', '.join(fit.calibrated_on)}. Fit "
         + ("**converged**" if fit.converged else f"**NOT CONVERGED**: {fit.message}")
         + (f" (chi-square {r.chisqr:.4g}, {r.n_data} residuals, {r.n_free} free, "
            f"{fit.wall_s:.1f} s)." if r is not None else "."), "",
         "| parameter | value | 95 % interval | |", "|---|---|---|---|"]
    for k, v in fit.parameters.items():
        if k in fit.ci95:
            ci = fit.ci95[k]
            txt = f"[{ci[0]:.4g}, {ci[1]:.4g}]" if ci else "—"
            L.append(f"| {k} | {v:.5g} | {txt} | {fit.flags.get(k, 'fitted')} |")
        else:
            L.append(f"| {k} | {v:.5g} | | fixed |")
    es = fit.end_states
    if es.get("closeness"):
        L += ["", "## End states (critical state)", "",
              "| test | η end | dη/dε_q | dε_v/dε_q or d(p/p0)/dε_a | critical |",
              "|---|---|---|---|---|"]
        for n, c in es["closeness"].items():
            d = c.get("dilatancy", c.get("dpn_dea"))
            L.append(f"| {n} | {c['eta_end']:.4g} | {c['deta_deq']:.3g} | {d:.3g} | "
                     f"{'yes' if c['critical'] else 'no'} |")
        u = es.get("used", {})
        if u:
            L.append("")
            L.append("From the end states: " + ", ".join(f"{k} = {v:.4g}" for k, v in
                                                        u["values"].items())
                     + ("; fixed in the curve fit (every test ended critical)." if
                        u["fixed_in_fit"] else "; refined in the curve fit (not every test "
                        "ended critical)."))
    L += ["", f"Stresses in parameters.json are in Pa (the programme's were in {uname})."]
    inc = fit.increments
    L += ["", "## Driver increments", ""]
    if inc.get("error") is not None:
        L.append(f"{inc['n_steps']} increments per test: discretisation error "
                 f"{inc['error']:.2g} (at the start values; "
                 + (f"{inc['error_at_fit']:.2g} at the fitted values; " if
                    inc.get("error_at_fit") is not None else "")
                 + f"scaled as the residuals) against the data's resolution "
                 f"{inc['resolution']:.2g}.")
    else:
        L.append(f"{inc['n_steps']} increments per test (given).")
    L += ["", "## Tests", ""] + [f"![{Path(p).stem}]({Path(p).name})" for p in pngs]
    return "\n".join(L) + "\n"


def _do_predict(args):
    from grainlaw.calibration import lab
    from grainlaw.calibration.lab import plot_test, write_series_csv
    try:
        doc = lab.read_parameters(args.parameters)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    exps = _programme(args.programme)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = lab.predict_programme(doc, exps)
    summary = {}
    for e in exps:
        s, summ = res[e.name]
        write_series_csv(s, out / f"{e.name}.csv")
        plot_test(e, s, out / f"{e.name}.png", title=f"{e.name} — predicted, {doc['model']}")
        summary[e.name] = summ
        if summ["status"]:
            _say(f"grainlaw: warning: {e.name}: the model stopped early ({s.get('message')})")
    (out / "predictions.json").write_text(json.dumps(dict(model=doc["model"], units=dict(
        stress="kPa"), tests=summary), indent=2) + "\n")
    _say(f"wrote {out}/predictions.json and a CSV and PNG per test ({len(exps)})")
    print(json.dumps(summary))
    return 0


def _do_export(args):
    from grainlaw.calibration import lab
    try:
        doc = lab.read_parameters(args.parameters)
        opts = {}
        if args.to == "opensees":
            opts = dict(units=args.units, e_init=args.e_init, density=args.density)
        print(lab.export_card(doc, args.to, **opts))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return 0


def add_fit_commands(subparsers):
    """Register ``fit``, ``predict`` and ``export`` on the top-level subparsers."""
    import argparse
    from grainlaw.calibration.lab import MODELS
    f = subparsers.add_parser("fit", help="fit a model to a lab test programme (TOML + CSV)",
                              description="Fit a constitutive model to the tests of a "
                              "programme: M and the CSL from the end states, then the rest "
                              "with lmfit; writes DIR/parameters.json, report.md and a PNG "
                              "per test.")
    f.add_argument("programme", metavar="PROGRAMME.toml")
    f.add_argument("--model", required=True, choices=sorted(MODELS),
                   help="; ".join(f"{k}: {v.description}" for k, v in MODELS.items()))
    f.add_argument("--out", required=True, metavar="DIR")
    f.add_argument("--fix", default=None, metavar="NAME=VALUE,...",
                   help="fix parameters (Python API names; stresses in the programme's unit)")
    f.add_argument("--free", default=None, metavar="NAME,...",
                   help="the parameters to fit (default: the model's free set)")
    f.add_argument("--tests", default=None, metavar="ID,...",
                   help="calibrate on these tests only (the others are predicted)")
    f.add_argument("--max-nfev", type=int, default=300, help="most fit evaluations")
    f.add_argument("--increments", type=_positive_int, default=None, metavar="N",
                   help="driver increments per test (default: chosen by a convergence "
                   "check against the data's resolution, reported)")
    f.add_argument("--quiet", action="store_true", help="no progress lines")
    f.add_argument("--debug", action="store_true", default=argparse.SUPPRESS)
    f.set_defaults(func=_do_fit)
    p = subparsers.add_parser("predict", help="run a fitted model on every test of a programme")
    p.add_argument("parameters", metavar="PARAMETERS.json")
    p.add_argument("programme", metavar="PROGRAMME.toml")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS)
    p.set_defaults(func=_do_predict)
    x = subparsers.add_parser("export", help="a fitted parameter set as a material card")
    x.add_argument("parameters", metavar="PARAMETERS.json")
    x.add_argument("--to", required=True, choices=("opensees", "json"))
    x.add_argument("--units", default="kPa", choices=("kPa", "Pa"),
                   help="OpenSees unit system: kPa = kN-m-s (default), Pa = N-m-s")
    x.add_argument("--e-init", type=float, default=None,
                   help="OpenSees e_init (default: e0 of the first calibration test)")
    x.add_argument("--density", type=float, default=None,
                   help="OpenSees Den (default: 2.65/(1 + e_init) Mg/m^3)")
    x.add_argument("--debug", action="store_true", default=argparse.SUPPRESS)
    x.set_defaults(func=_do_export)
