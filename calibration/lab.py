"""The engineer's calibration tool: a laboratory test programme (TOML + CSV files) in,
fitted parameters with 95 % intervals, predictions and an FE material card out.

The programme (read with the standard library's ``tomllib``; docs/lab_tests.md)::

    [[test]]
    id = "D1"
    file = "d1.csv"            # relative to the programme file
    kind = "drained_tc"        # one of KINDS
    p0 = 100.0                 # mean effective stress at the start of shearing
    e0 = 0.70                  # void ratio at the start of shearing
    units = { stress = "kPa", strain = "%" }
    columns = { ea = "eps_a", ev = "eps_v", p = "p", q = "q" }
    # optional: sign = "compression" (default) | "tension"; ocr = 1.0 (Cam-clay family)

Quantities a column may hold (``QUANTITIES``): ``ea`` axial strain, ``ev`` volumetric
strain, ``p`` mean effective stress, ``q`` deviator σ1 − σ3 (its magnitude), ``s1``/``s3``
major/minor principal effective stress (axial/radial in compression, radial/axial in
extension), ``u`` excess pore pressure (undrained tests), ``e`` void ratio, ``gamma``
shear strain and ``tau`` shear stress (simple shear). Missing ones are derived where the
kind allows: p = (σ1 + 2σ3)/3 (compression) or (2σ1 + σ3)/3 (extension), q = σ1 − σ3;
undrained p′ = p0 ± q/3 − u (+ in compression, − in extension: the total-stress path at
constant cell pressure minus the excess pore pressure); ε_v = 0 undrained,
(e0 − e)/(1 + e0) from e, ε_a = ε_v in the oedometer; e = e0 − (1 + e0) ε_v.
Compression positive in the returned experiments, SI units (Pa, strain as a fraction).

Models are entries of ``MODELS`` (:class:`ModelSpec`: name -> builder, defaults, free
parameters, fitting and physical bounds, CSL kind, exporters); a new model is one
:func:`register` call. Fitting goes through ``calibration.fits`` (``fit_M``, ``fit_csl``,
``fit_curves``) and the driver seam ``calibration.experiment.driver_simulator``.
"""
from __future__ import annotations

import csv
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from grainlaw.constitutive import paths as P

from .experiment import Experiment, driver_simulator
from .fits import PROB, FitResult, fit_M, fit_csl, fit_curves

import tomllib

__all__ = ["KINDS", "QUANTITIES", "STRESS_UNITS", "STRAIN_UNITS", "ProgrammeError",
           "ModelSpec", "MODELS", "register", "model_spec", "load_programme",
           "check_programme", "choose_increments", "fit_programme", "LabFit", "predict",
           "predict_programme", "export_card", "write_parameters", "read_parameters",
           "write_programme_csv", "opensees_triaxial", "plot_test", "write_series_csv", "synthetic_programme"]

KINDS = ("isotropic", "oedometer", "drained_tc", "undrained_tc", "drained_te",
         "undrained_te", "constant_p", "simple_shear")
QUANTITIES = ("ea", "ev", "p", "q", "s1", "s3", "u", "e", "gamma", "tau")
STRESS_UNITS = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "psi": 6894.757293168, "psf": 47.88025898}
STRAIN_UNITS = {"%": 0.01, "fraction": 1.0}
_SIGNS = ("compression", "tension")
_STRESS_Q = ("p", "q", "s1", "s3", "u", "tau")
_STRAIN_Q = ("ea", "ev", "gamma")

#: what each kind is fitted on: (abscissa, columns) and which column must be monotonic
FIT_COLUMNS = {
    "isotropic": ("p", ("ev",)),
    "oedometer": ("ea", ("p", "eta")),
    "drained_tc": ("ea", ("eta", "ev")),
    "drained_te": ("ea", ("eta", "ev")),
    "constant_p": ("ea", ("eta", "ev")),
    "undrained_tc": ("ea", ("eta", "p")),
    "undrained_te": ("ea", ("eta", "p")),
    "simple_shear": ("gamma", ("tau", "ev")),
}


#: relative finite-difference step of the curve fit's Jacobian: a run of n increments
#: carries ~n × the driver's Newton tolerance (1e-10) of round-off, 4e-8 at 400, which the
#: least-squares default step (1.5e-8) cannot see past (the fit then stalls, docs/lab_tests.md)
DIFF_STEP = 1e-4


class ProgrammeError(ValueError):
    """Bad input in a programme or its CSV files: one line naming the file, the row and
    the column (the CLI turns it into exit status 2)."""


def _where(file, row=None, column=None):
    s = str(file)
    if row is not None:
        s += f", row {row}"
    if column is not None:
        s += f", column {column!r}"
    return s


# ============================================================================ parsing
def _read_csv(path: Path, needed: dict) -> tuple[dict, np.ndarray]:
    """The columns ``needed`` (quantity -> header) of a CSV as float arrays, and the file's
    line number of every data row. Blank lines are skipped; anything else that is not a
    finite number is refused naming file, line and header."""
    if not path.is_file():
        raise ProgrammeError(f"{path}: no such file (named by the programme's 'file')")
    with open(path, newline="", encoding="utf-8-sig") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ProgrammeError(f"{_where(path, 1)}: empty file (needs a header row)")
    header = [h.strip() for h in rows[0]]
    idx = {}
    for q, h in needed.items():
        if h not in header:
            raise ProgrammeError(f"{_where(path, 1, h)}: the programme names column {h!r} "
                                 f"for {q!r} but the file has only "
                                 f"{', '.join(repr(x) for x in header)}")
        idx[q] = header.index(h)
    out = {q: [] for q in needed}
    lines = []
    for ln, r in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in r):
            continue
        for q, j in idx.items():
            h = needed[q]
            if j >= len(r) or not r[j].strip():
                raise ProgrammeError(f"{_where(path, ln, h)}: missing value")
            txt = r[j].strip()
            try:
                v = float(txt)
            except ValueError:
                raise ProgrammeError(f"{_where(path, ln, h)}: non-numeric value {txt!r}") \
                    from None
            if not math.isfinite(v):
                raise ProgrammeError(f"{_where(path, ln, h)}: non-finite value {txt!r} "
                                     "(allowed: finite numbers)")
            out[q].append(v)
        lines.append(ln)
    if not lines:
        raise ProgrammeError(f"{_where(path, 2)}: no data rows under the header")
    return {q: np.array(v) for q, v in out.items()}, np.array(lines)


def _unit(prog, tid, units, key, table):
    name = units.get(key)
    if name is None:
        return None
    if name not in table:
        raise ProgrammeError(f"{prog}, test {tid!r}, units.{key}: unknown unit {name!r} "
                             f"(allowed: {', '.join(table)})")
    return table[name]


def _path_for(kind: str, p0: float, x_end: float) -> P.Path:
    """The ``constitutive.paths`` path of a test of ``kind`` from p0 (Pa) to the data's
    last abscissa (axial strain, shear strain or, isotropic, the mean stress)."""
    s = abs(x_end)
    if kind == "isotropic":
        return P.isotropic(x_end)
    if kind == "oedometer":
        return P.k0(s)
    if kind == "drained_tc":
        return P.triaxial_compression(p0, s)
    if kind == "drained_te":
        return P.axial_extension(p0, s)
    if kind == "undrained_tc":
        return P.constant_volume(s)
    if kind == "undrained_te":
        return P.constant_volume(-s, rate=-1e-3)
    if kind == "constant_p":
        return P.constant_p(p0, s)
    if kind == "simple_shear":
        return P.simple_shear(p0, s)
    raise AssertionError(kind)


def _experiment(prog: Path, t: dict, defaults: dict, n_test: int) -> Experiment:
    tid = t.get("id")
    if not isinstance(tid, str) or not tid:
        raise ProgrammeError(f"{prog}, test #{n_test}: 'id' must be a non-empty string")
    kind = t.get("kind")
    if kind not in KINDS:
        raise ProgrammeError(f"{prog}, test {tid!r}, kind: {kind!r} unknown (allowed: "
                             f"{', '.join(KINDS)})")
    if "file" not in t:
        raise ProgrammeError(f"{prog}, test {tid!r}: no 'file' (the CSV of the test)")
    units = {**defaults.get("units", {}), **t.get("units", {})}
    fs = _unit(prog, tid, units, "stress", STRESS_UNITS)
    fe = _unit(prog, tid, units, "strain", STRAIN_UNITS)
    for k in units:
        if k not in ("stress", "strain"):
            raise ProgrammeError(f"{prog}, test {tid!r}, units.{k}: unknown key (allowed: "
                                 "stress, strain)")
    sign = t.get("sign", defaults.get("sign", "compression"))
    if sign not in _SIGNS:
        raise ProgrammeError(f"{prog}, test {tid!r}, sign: {sign!r} unknown (allowed: "
                             f"{', '.join(_SIGNS)})")
    cols = dict(t.get("columns") or {})
    if not cols:
        raise ProgrammeError(f"{prog}, test {tid!r}: no 'columns' (quantity = \"header\")")
    for q in cols:
        if q not in QUANTITIES:
            raise ProgrammeError(f"{prog}, test {tid!r}, columns.{q}: unknown quantity "
                                 f"(allowed: {', '.join(QUANTITIES)})")
    if fs is None and (any(q in _STRESS_Q for q in cols) or "p0" in t):
        raise ProgrammeError(f"{prog}, test {tid!r}, units.stress: not given (allowed: "
                             f"{', '.join(STRESS_UNITS)})")
    if fe is None and any(q in _STRAIN_Q for q in cols):
        raise ProgrammeError(f"{prog}, test {tid!r}, units.strain: not given (allowed: "
                             f"{', '.join(STRAIN_UNITS)})")
    for key in ("p0", "e0"):
        v = t.get(key)
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ProgrammeError(f"{prog}, test {tid!r}, {key}: {v!r} must be a number > 0 "
                                 f"({'mean effective stress at the start of shearing' if key == 'p0' else 'void ratio at the start of shearing'})")
    ocr = t.get("ocr", 1.0)
    if not isinstance(ocr, (int, float)) or not ocr >= 1:
        raise ProgrammeError(f"{prog}, test {tid!r}, ocr: {ocr!r} must be a number >= 1")
    csvp = (prog.parent / t["file"]).resolve()
    raw, lines = _read_csv(csvp, cols)
    sg = -1.0 if sign == "tension" else 1.0
    d = {}
    for q, v in raw.items():
        if q in _STRESS_Q:
            v = v * fs * (1.0 if q == "u" else sg)
        elif q in _STRAIN_Q:
            v = v * fe * sg
        d[q] = v
    p0, e0 = float(t["p0"]) * fs, float(t["e0"])
    ext = kind.endswith("_te")
    undrained = kind.startswith("undrained")

    def need(q, why):
        h = cols.get(q, q)
        raise ProgrammeError(f"{_where(csvp, 1, h)}: kind {kind} needs {q!r} ({why}); add "
                             f"it to the programme's columns")
    if "q" not in d and "s1" in d and "s3" in d:
        d["q"] = np.abs(d["s1"] - d["s3"])
    if "p" not in d and "s1" in d and "s3" in d:
        d["p"] = (2 * d["s1"] + d["s3"]) / 3 if ext else (d["s1"] + 2 * d["s3"]) / 3
    if undrained and "p" not in d and "u" in d and "q" in d:
        d["p"] = p0 + (-1 if ext else 1) * d["q"] / 3 - d["u"]
    if undrained and "u" not in d and "p" in d and "q" in d:
        d["u"] = p0 + (-1 if ext else 1) * d["q"] / 3 - d["p"]
    if undrained:
        if "ev" in d and np.max(np.abs(d["ev"])) > 1e-3:
            raise ProgrammeError(f"{_where(csvp, None, cols['ev'])}: an undrained test with "
                                 f"|ε_v| up to {np.max(np.abs(d['ev'])):.3g} (> 0.1 %)")
        d.setdefault("ev", np.zeros(len(lines)))
    if "ev" not in d and "e" in d:
        d["ev"] = (e0 - d["e"]) / (1 + e0)
    if kind == "oedometer":
        if "ea" not in d and "ev" in d:
            d["ea"] = d["ev"].copy()
        if "ev" not in d and "ea" in d:
            d["ev"] = d["ea"].copy()
    if "e" not in d and "ev" in d:
        d["e"] = e0 - (1 + e0) * d["ev"]
    x, fcols = FIT_COLUMNS[kind]
    for q in (x,) + fcols:
        if q == "eta":
            for r in ("p", "q"):
                if r not in d:
                    need(r, "its stress ratio q/p is fitted")
        elif q not in d:
            need(q, "it is fitted" if q != x else "it is the test's abscissa")
    if "p" in d:
        bad = np.flatnonzero(d["p"] <= 0)
        if bad.size:
            h = cols.get("p", cols.get("s3", cols.get("u", "p")))
            raise ProgrammeError(f"{_where(csvp, int(lines[bad[0]]), h)}: mean effective "
                                 f"stress {d['p'][bad[0]]:.4g} Pa <= 0 (check units and sign)")
        d["eta"] = d["q"] / d["p"] if "q" in d else np.zeros(len(lines))
    xs = d[x]
    dx = np.diff(xs)
    if len(xs) >= 2 and not (np.all(dx > 0) or np.all(dx < 0)):
        i = int(np.argmax(dx <= 0) if dx[0] > 0 else np.argmax(dx >= 0)) + 1
        h = cols.get(x, x)
        raise ProgrammeError(f"{_where(csvp, int(lines[i]), h)}: {x} is not strictly "
                             f"monotonic (it turns or repeats here; kind {kind} needs a "
                             "monotonic abscissa)")
    want_dir = {"drained_te": -1, "undrained_te": -1}.get(kind, 1)
    if len(xs) >= 2 and np.sign(xs[-1] - xs[0]) != want_dir:
        h = cols.get(x, x)
        raise ProgrammeError(f"{_where(csvp, int(lines[-1]), h)}: {x} runs "
                             f"{'down' if want_dir > 0 else 'up'}; kind {kind} needs it "
                             f"{'increasing' if want_dir > 0 else 'decreasing'} "
                             "(compression positive: check the programme's sign)")
    x_end = float(xs[-1])
    ser = {k: v for k, v in d.items() if k not in ("s1", "s3")}
    prov = dict(source="lab", programme=str(prog), file=str(csvp), kind=kind, p0=p0, e0=e0,
                ocr=float(ocr), axis=3, lines=lines, headers=cols, x=x, fit=fcols,
                units=dict(stress=units.get("stress"), strain=units.get("strain")),
                sign=sign)
    return Experiment(tid, ser, _path_for(kind, p0, x_end), prov, 3)


def load_programme(path) -> list[Experiment]:
    """Read a test programme (TOML, module docstring) and its CSVs into Experiments
    (SI units, compression positive; ``provenance`` holds kind, p0 (Pa), e0, ocr, file
    and the file's line number of each row). Any bad input raises :class:`ProgrammeError`
    naming the file, the row and the column, before anything is fitted."""
    prog = Path(path)
    if not prog.is_file():
        raise ProgrammeError(f"{prog}: no such programme file")
    try:
        doc = tomllib.loads(prog.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ProgrammeError(f"{prog}: not valid TOML ({exc})") from None
    tests = doc.get("test")
    if not isinstance(tests, list) or not tests:
        raise ProgrammeError(f"{prog}: no [[test]] entries")
    defaults = {k: doc[k] for k in ("units", "sign") if k in doc}
    exps, seen = [], set()
    for i, t in enumerate(tests, start=1):
        e = _experiment(prog, t, defaults, i)
        if e.name in seen:
            raise ProgrammeError(f"{prog}, test {e.name!r}: id given twice")
        seen.add(e.name)
        exps.append(e)
    return exps


def check_programme(experiments: Sequence[Experiment], n_free: int) -> None:
    """Refuse a test with no more points than free parameters (ProgrammeError naming the
    file and the rows)."""
    for e in experiments:
        if len(e) <= n_free:
            pv = e.provenance
            ln = pv.get("lines", [])
            rows = f"rows {ln[0]}-{ln[-1]}" if len(ln) else None
            col = pv.get("headers", {}).get(pv.get("x"), pv.get("x"))
            raise ProgrammeError(f"{pv.get('file', e.name)}, {rows}, column {col!r}: "
                                 f"{len(e)} points for {n_free} free parameters (test "
                                 f"{e.name!r} needs more points than free parameters)")


# ============================================================================ models
@dataclass(frozen=True)
class ModelSpec:
    """One model of the calibration tool.

    build(params) -> a model for ``constitutive.run_path`` (params: dict of floats, SI);
    defaults: every parameter's default (SI, stresses in Pa); free: the parameters fitted
    unless --fix/--free say otherwise; bounds: name -> (min, max) of the fit; physical:
    name -> (lo, hi, lo_open, hi_open) -- a 95 % interval reaching beyond is flagged, not
    printed; stress: parameters that are stresses (``--fix`` values in the programme's
    unit); csl: None, "linear" (Cam-clay family: λ and M from end states; with "xi"
    among ``csl_names``, the state-parameter models, the power law where ξ > 0) or
    "power" (Li & Wang 1998: e_c0, λ_c at fixed ξ and M); csl_names: which parameters
    play M, the CSL's Gamma, lam, xi and its reference pressure p_ref;
    initial(model, params, exp) ->
    (stress, statev); exporters: target -> function(params, **options) -> text;
    refusals: target -> why there is none; above: name -> other where the model needs
    name > other (λ > κ): fitted as other + d_name, d_name > 0, so the fit never steps
    into parameter sets the model refuses (a wall of penalties stalls the minimiser);
    n_max: the most driver increments per test the convergence check tries
    (:func:`choose_increments`; the refit at the fitted values may double it);
    extrapolate: run the driver with Richardson extrapolation (``constitutive.run_path``)
    -- for a model whose return is first order in the increment, so that its curves
    converge at the others' increments (an extrapolated run costs three plain ones)."""
    name: str
    description: str
    build: Callable
    defaults: dict
    free: tuple
    bounds: dict
    physical: dict
    stress: tuple = ()
    csl: Optional[str] = None
    csl_names: dict = field(default_factory=dict)
    initial: Optional[Callable] = None
    exporters: dict = field(default_factory=dict)
    refusals: dict = field(default_factory=dict)
    above: dict = field(default_factory=dict)
    n_max: int = 800
    extrapolate: bool = False


MODELS: dict = {}


def register(spec: ModelSpec) -> ModelSpec:
    """Add a model to the tool (``grainlaw fit --model NAME``)."""
    if spec.name in MODELS:
        raise ValueError(f"model {spec.name!r} is registered already")
    bad = [k for k in spec.free if k not in spec.defaults]
    if bad:
        raise ValueError(f"model {spec.name!r}: free parameters {bad} have no default")
    MODELS[spec.name] = spec
    return spec


def model_spec(name: str) -> ModelSpec:
    if name not in MODELS:
        raise ValueError(f"--model {name!r} unknown (allowed: {', '.join(MODELS)})")
    return MODELS[name]


def _camclay_build(surface):
    def build(p):
        from grainlaw.constitutive import CriticalStateModel, HypoElastic, Hardening, MCC, OCC, SSurface
        el = HypoElastic(kappa=p["kappa"], nu=p["nu"])
        if surface == "mcc":
            sf, flow = MCC(p["M"]), "associated"
        elif surface == "occ":
            sf, flow = OCC(p["M"]), "associated"
        else:
            sf, flow = SSurface(k=p["k"], n=p["n"], M_c=p["M"]), "camclay"
        return CriticalStateModel(el, sf, Hardening(lam=p["lam"]), flow=flow)
    return build


def _camclay_initial(model, params, exp):
    pv = exp.provenance
    return model.initial_state(p0=pv["p0"], e0=pv["e0"], OCR=pv.get("ocr", 1.0))


def _sand_build(p):
    from grainlaw.constitutive.sand import DafaliasManzari
    return DafaliasManzari(**{k: float(v) for k, v in p.items()})


def _sand_initial(model, params, exp):
    pv = exp.provenance
    return model.initial_state(p0=pv["p0"], e0=pv["e0"])


_CC_PHYS = dict(M=(0, None, True, True), kappa=(0, None, True, True),
                lam=(0, None, True, True), nu=(0, 0.5, False, True),
                k=(0, None, True, True), n=(0, 1, True, True))
_CC_BOUNDS = dict(M=(0.2, 2.5), kappa=(1e-4, 0.2), lam=(1e-3, 0.8), nu=(0.0, 0.49),
                  k=(0.05, 5.0), n=(0.05, 0.95))
_CC_DEFAULTS = dict(M=1.2, kappa=0.02, lam=0.1, nu=0.3)
_CC_REFUSE = ("OpenSees has no material with grainlaw's {name} (hypoelastic K = v p/κ, "
              "constant ν, the {surf} surface and isotropic hardening): the nearest, "
              "BoundingCamClay (Borja & Amies 1994), is a bounding-surface model whose "
              "hardening and elasticity differ, so no card is shown to reproduce the fit; "
              "use --to json")


def _sand_defaults():
    from grainlaw.constitutive.sand import DafaliasManzari
    d = DafaliasManzari()
    return {k: float(getattr(d, k)) for k in ("G0", "nu", "M", "c", "lam_c", "e_c0", "xi",
                                               "m", "h0", "c_h", "n_b", "A0", "n_d",
                                               "z_max", "c_z", "p_a", "n_e", "c_nb", "n_p",
                                               "e_g", "c_k")}


def opensees_card(params: dict, e_init: float, units: str = "kPa", tag: int = 1,
                  density: Optional[float] = None) -> str:
    """The OpenSees ``nDMaterial ManzariDafalias`` line of a grainlaw DafaliasManzari
    parameter set (OpenSees documentation, nDMaterial ManzariDafalias: $tag $G0 $nu
    $e_init $Mc $c $lambda_c $e0 $ksi $P_atm $m $h0 $ch $nb $A0 $nd $z_max $cz $Den).

    Both follow Dafalias & Manzari (2004): G = G0 p_a (2.97 − e)²/(1 + e) (p/p_a)^½ (G0
    dimensionless), the Li & Wang (1998) CSL e_c = e0 − λ_c (p/p_a)^ξ, so the mapping is
    one to one: Mc = M, e0 = e_c0, ksi = ξ, P_atm = p_a in the card's unit; the others
    keep their names. ``units``: "kPa" (kN, m, s: P_atm = 101.325, Den in Mg/m³) or "Pa"
    (N, m, s: Den in kg/m³). ``density``: mass density; default that of a quartz sand at
    e_init, G_s ρ_w/(1 + e_init) with G_s = 2.65 (quasi-static tests do not feel it)."""
    f = {"kPa": 1e3, "Pa": 1.0}.get(units)
    if f is None:
        raise ValueError(f"units must be 'kPa' or 'Pa', got {units!r}")
    for k, paper in (("n_e", 0.5), ("c_nb", 1.0), ("n_p", 0.0), ("e_g", 2.97), ("c_k", 0.0)):
        if float(params.get(k, paper)) != paper:
            raise ValueError(f"{k} = {params[k]!r}: OpenSees' ManzariDafalias has the paper's "
                             f"{k} = {paper:g} only (no card reproduces this fit); fix "
                             f"{k}={paper:g} to export, or use --to json")
    if not (math.isfinite(e_init) and e_init > 0):
        raise ValueError(f"e_init = {e_init!r} must be > 0")
    rho = density if density is not None else 2.65 / (1 + e_init) * (1.0 if f == 1e3 else 1e3)
    p = params
    vals = [p["G0"], p["nu"], e_init, p["M"], p["c"], p["lam_c"], p["e_c0"], p["xi"],
            p["p_a"] / f, p["m"], p["h0"], p["c_h"], p["n_b"], p["A0"], p["n_d"],
            p["z_max"], p["c_z"], rho]
    unit_line = ("# units: kN, m, s (stresses kPa, P_atm = %g kPa; Den in Mg/m^3)" % (p["p_a"] / f)
                 if f == 1e3 else "# units: N, m, s (stresses Pa; Den in kg/m^3)")
    return "\n".join([
        "# grainlaw DafaliasManzari -> OpenSees ManzariDafalias (Dafalias & Manzari 2004)",
        unit_line,
        "# $tag $G0 $nu $e_init $Mc $c $lambda_c $e0 $ksi $P_atm $m $h0 $ch $nb $A0 $nd "
        "$z_max $cz $Den",
        "nDMaterial ManzariDafalias %d " % tag + " ".join(f"{v:.8g}" for v in vals)])


def _sand_opensees(params, e_init, units="kPa", tag=1, density=None):
    return opensees_card(params, e_init, units, tag, density)


for _name, _surf, _desc in (("mcc", "mcc", "modified Cam-clay"),
                            ("occ", "occ", "original Cam-clay"),
                            ("s", "s", "seed 000 S surface with the Cam-clay potential")):
    _free = ("M", "lam", "kappa", "nu") + (("k", "n") if _surf == "s" else ())
    _defs = dict(_CC_DEFAULTS, **(dict(k=1.2, n=0.5) if _surf == "s" else {}))
    register(ModelSpec(
        _name, _desc, _camclay_build(_surf), _defs, _free,
        {k: v for k, v in _CC_BOUNDS.items() if k in _defs},
        {k: v for k, v in _CC_PHYS.items() if k in _defs},
        csl="linear", csl_names=dict(lam="lam", M="M"), initial=_camclay_initial,
        above=dict(lam="kappa"),
        refusals={"opensees": _CC_REFUSE.format(name=_desc, surf=_surf.upper())}))

register(ModelSpec(
    "sand", "Dafalias & Manzari (2004) bounding-surface sand model", _sand_build,
    _sand_defaults(), ("G0", "h0", "n_b", "A0", "n_d", "M", "e_c0", "lam_c"),
    dict(G0=(10.0, 2000.0), nu=(0.0, 0.49), M=(0.5, 2.0), c=(0.5, 1.0), lam_c=(1e-4, 0.3),
         e_c0=(0.3, 2.0), xi=(0.1, 1.0), m=(1e-3, 0.1), h0=(0.1, 50.0), c_h=(0.0, 1.0),
         n_b=(0.0, 5.0), A0=(0.01, 5.0), n_d=(0.0, 15.0), z_max=(0.0, 50.0),
         c_z=(0.0, 5000.0), n_e=(0.0, 0.95), c_nb=(0.2, 2.0), n_p=(-0.5, 1.0),
         e_g=(1.0, 5.0), c_k=(0.0, 2.0)),
    dict(G0=(0, None, True, True), nu=(0, 0.5, False, True), M=(0, None, True, True),
         c=(0, 1, True, False), lam_c=(0, None, True, True), e_c0=(0, None, True, True),
         xi=(0, 1, True, False), m=(0, None, True, True), h0=(0, None, True, True),
         c_h=(0, None, False, True), n_b=(0, None, False, True), A0=(0, None, False, True),
         n_d=(0, None, False, True), z_max=(0, None, False, True),
         c_z=(0, None, False, True), n_e=(0, 1, False, True), c_nb=(0, 2, True, False),
         n_p=(-1, 1, False, False), e_g=(0, 10, True, False), c_k=(0, 10, False, False)),
    stress=("p_a",), csl="power",
    csl_names=dict(Gamma="e_c0", lam="lam_c", xi="xi", M="M", p_ref="p_a"),
    initial=_sand_initial, exporters={"opensees": _sand_opensees}))


def _state_build(cls_name):
    def build(p):
        from grainlaw import constitutive as C
        cls = getattr(C, cls_name)
        # the model's own fields (a fit's dict also carries d_lam of lam = kappa + d_lam)
        kw = {k: float(v) for k, v in p.items() if k in cls.BOUNDS}
        if cls_name == "SCASM" and kw.get("M_e", 0.0) == 0.0:
            kw["M_e"] = None                 # 0: M_e = M_c (the model's None)
        return cls(**kw)
    return build


def _state_initial(model, params, exp):
    pv = exp.provenance
    if hasattr(model, "p_i_max"):            # Nor-Sand: OCR = p_i over the surface's
        return model.initial_state(p0=pv["p0"], e0=pv["e0"], OCR=pv.get("ocr", 1.0))
    return model.initial_state(p0=pv["p0"], e0=pv["e0"])


def _state_defaults(cls_name):
    from grainlaw import constitutive as C
    d = {k: float(v) for k, v in getattr(C, cls_name)().parameters().items()}
    if cls_name == "SCASM":
        d["M_e"] = 0.0
    return d


_STATE_REFUSE = ("OpenSees has no {name} material (its nDMaterial library holds "
                 "ManzariDafalias, PM4Sand, ... but neither Nor-Sand nor S/CASM), so no "
                 "card is shown to reproduce the fit; use --to json")
#: fit bounds and physical bounds shared by the two state-parameter models (CSL, ν)
_STATE_BOUNDS = dict(nu=(0.0, 0.49), Gamma=(0.3, 3.0), lam=(1e-4, 0.5), xi=(0.0, 1.0))
_STATE_PHYS = dict(nu=(0, 0.5, False, True), Gamma=(0, None, True, True),
                   lam=(0, None, True, True), xi=(0, 1, False, False))
_STATE_CSL = dict(Gamma="Gamma", lam="lam", xi="xi", p_ref="p_ref")
#: the state models' returns are first order in the increment (H and G taken at its
#: start): their driver runs are Richardson-extrapolated (``ModelSpec.extrapolate``),
#: second order, and converge at the increments of the others (the measured d(n, 2n):
#: docs/lab_tests.md, "How a fit runs")
_STATE_N_MAX = dict(norsand=1600, casm=1600)

register(ModelSpec(
    "norsand", "Nor-Sand (Jefferies 1993), state parameter psi = e - e_c(p)",
    _state_build("NorSand"), _state_defaults("NorSand"),
    ("M_tc", "chi_i", "H0", "I_r", "Gamma", "lam"),
    dict(_STATE_BOUNDS, M_tc=(0.5, 2.0), chi_i=(0.5, 15.0), H0=(5.0, 5000.0),
         Hy=(0.0, 1e4), I_r=(20.0, 5000.0)),
    dict(_STATE_PHYS, M_tc=(0, None, True, True), chi_i=(0, None, True, True),
         H0=(0, None, True, True), Hy=(0, None, False, True), I_r=(0, None, True, True)),
    stress=("p_ref",), csl="linear", csl_names=dict(_STATE_CSL, M="M_tc"),
    initial=_state_initial, refusals={"opensees": _STATE_REFUSE.format(name="Nor-Sand")},
    n_max=_STATE_N_MAX["norsand"], extrapolate=True))

register(ModelSpec(
    "casm", "S/CASM: seed 000 S surface with CASM's state-parameter spacing (Yu 1998)",
    _state_build("SCASM"), _state_defaults("SCASM"),
    ("M_c", "psi_ref", "kappa", "nu", "Gamma", "lam"),
    dict(_STATE_BOUNDS, k=(0.05, 5.0), n=(0.05, 0.95), M_c=(0.5, 2.0), M_e=(0.0, 2.0),
         psi_ref=(1e-3, 0.9), kappa=(1e-4, 0.2)),
    dict(_STATE_PHYS, k=(0, None, True, True), n=(0, 1, True, True),
         M_c=(0, None, True, True), M_e=(0, None, False, True),
         psi_ref=(0, 1, True, True), kappa=(0, None, True, True)),
    stress=("p_ref",), csl="linear", csl_names=dict(_STATE_CSL, M="M_c"),
    initial=_state_initial, above=dict(lam="kappa"),
    refusals={"opensees": _STATE_REFUSE.format(name="S/CASM")}, n_max=_STATE_N_MAX["casm"],
    extrapolate=True))


# ============================================================================ simulate
def _post(series: dict, exp: Experiment) -> dict:
    """Add the lab columns a kind is compared on: u (undrained) and γ, τ (simple shear)."""
    kind = exp.provenance.get("kind")
    out = dict(series)
    if kind in ("undrained_tc", "undrained_te"):
        sgn = -1.0 if kind.endswith("_te") else 1.0
        out["u"] = exp.provenance["p0"] + sgn * out["q"] / 3 - out["p"]
    if kind == "simple_shear":
        S, E = np.asarray(out["stress"]), np.asarray(out["strain"])
        out["gamma"] = 2 * E[:, 0, 2]
        out["tau"] = S[:, 0, 2]
    return out


def lab_simulator(spec: ModelSpec, n_steps: int, refine: int = 0, counter=None):
    """``simulate(params, experiment)`` for a programme's experiments: the driver seam
    started from the programme's stated p0, e0 (and OCR), ``n_steps`` equal increments
    per test, the kind's lab columns added."""
    base = driver_simulator(spec.build, n_steps=n_steps, initial=spec.initial, refine=refine,
                            extrapolate=spec.extrapolate)

    def simulate(params, exp):
        if counter is not None:
            counter()
        return _post(base(params, exp), exp)
    return simulate


def _scales(exp):
    x, cols = FIT_COLUMNS[exp.provenance["kind"]]
    s = {}
    for c in cols:
        v = np.asarray(exp.column(c), float)
        s[c] = max(np.max(np.abs(v)), 1e-12) if c == "eta" else \
            max(np.ptp(v), 1e-3 if c == "ev" else 1e-12)
    return x, s


def _on_data(exp, sim, c):
    x, _ = _scales(exp)
    xs = np.asarray(sim[x], float)
    o = np.argsort(xs)
    return np.interp(np.asarray(exp.column(x), float), xs[o], np.asarray(sim[c], float)[o])


def data_resolution(exp: Experiment) -> float:
    """The data's own resolution, as the fit weighs it: the noise of each fitted column
    estimated from its second differences, σ ≈ rms(Δ²y)/√6 (exact for white noise on a
    curve smooth over three rows), over the column's fit scale; the smallest over the
    columns, floored at 1e-3 (0.1 % of the curve's scale: what a clean file resolves)."""
    _, s = _scales(exp)
    r = []
    for c, sc in s.items():
        y = np.asarray(exp.column(c), float)
        if len(y) >= 5:
            r.append(float(np.sqrt(np.mean(np.diff(y, 2) ** 2) / 6)) / sc)
    return max(min(r) if r else 0.0, 1e-3)


def choose_increments(spec: ModelSpec, params: dict, experiments, n0: int = 50,
                      n_max: Optional[int] = None) -> dict:
    """The driver's increments per test by a convergence check: n doubles from ``n0``;
    d(n) is the largest scaled difference (the residuals' scales) between the model's
    curves at n and 2n at the data's abscissae, and the discretisation error of the n run
    is estimated as e(n) = d(n) ρ/(ρ − 1), the sum of the geometric series of the later
    differences, with ρ = d(n/2)/d(n) the observed ratio (ρ = 2, first order, at the
    first level, 4 for an extrapolated model's second order; measured: ≈ 2 for the
    Cam-clay family's backward Euler, ≈ 3 for the sand model's substepping). The first n with e(n) below the data's resolution
    (:func:`data_resolution`) is taken, or the last before ``n_max`` (default the model's
    ``ModelSpec.n_max``). Returns {"n_steps",
    "error" (e(n)), "difference" (d(n)), "resolution", "converged", "per_test"}."""
    res = min(data_resolution(e) for e in experiments)
    n_max = spec.n_max if n_max is None else n_max
    n, d_prev = n0, None
    while True:
        per = {}
        for e in experiments:
            _, s = _scales(e)
            a = lab_simulator(spec, n)(params, e)
            b = lab_simulator(spec, 2 * n)(params, e)
            if a.get("status", 0) or b.get("status", 0):
                per[e.name] = math.inf
                continue
            per[e.name] = max(float(np.max(np.abs(_on_data(e, a, c) - _on_data(e, b, c)))) / sc
                              for c, sc in s.items())
        d = max(per.values())
        rho0 = 4.0 if spec.extrapolate else 2.0       # the order of the scheme
        rho = rho0 if d_prev is None or not math.isfinite(d_prev) else d_prev / d if d > 0 \
            else math.inf
        err = d * rho / (rho - 1) if rho > 1 else math.inf
        if err <= res or 2 * n > n_max:
            return dict(n_steps=n, error=err, difference=d, ratio=rho, resolution=res,
                        converged=err <= res, per_test=per)
        n, d_prev = 2 * n, d


# ============================================================================ fitting
def critical_closeness(exp: Experiment) -> dict:
    """How close to critical a test ended, over its last 10 % of rows (at least 5): the
    rate of η and, drained, the dilatancy dε_v/dε_q (ε_q ≈ ε_a − ε_v/3 in triaxial
    tests) by least-squares slopes, and, undrained, the rate of p/p0 against ε_a. At a
    critical state all vanish; ``critical`` is True when |dη/dε_q| < 0.5 and
    |dε_v/dε_q| < 0.05 (|d(p/p0)/dε_a| < 0.5 undrained)."""
    kind = exp.provenance["kind"]
    n = len(exp)
    k = max(5, n // 10)
    sl = slice(n - k, n)
    ea = np.asarray(exp.column("ea") if "ea" in exp else exp.column("gamma"), float)[sl]
    ev = np.asarray(exp.column("ev"), float)[sl]
    eq = ea - ev / 3
    eta = np.asarray(exp.column("eta"), float)[sl]
    slope = lambda y, x: float(np.polyfit(x, y, 1)[0]) if np.ptp(x) > 0 else math.nan
    out = dict(eta_end=float(np.mean(eta)), deta_deq=slope(eta, eq))
    if kind.startswith("undrained"):
        out["dpn_dea"] = slope(np.asarray(exp.column("p"), float)[sl] / exp.provenance["p0"], ea)
        ok = abs(out["dpn_dea"]) < 0.5
    else:
        out["dilatancy"] = slope(ev, eq)
        ok = abs(out["dilatancy"]) < 0.05
    out["critical"] = bool(ok and abs(out["deta_deq"]) < 0.5)
    return out


def _csl_kind(spec: ModelSpec, xi: float) -> Optional[str]:
    """The CSL form of ``spec`` at exponent ``xi``: the state-parameter models' flat CSL
    fields are linear in ln p at ξ = 0 and Li & Wang's power law at ξ > 0."""
    if spec.csl == "linear" and "xi" in spec.csl_names and xi > 0:
        return "power"
    return spec.csl


def fit_end_states(spec: ModelSpec, experiments, xi: float,
                   p_ref: Optional[float] = None) -> dict:
    """M (``fits.fit_M``) and the CSL (``fits.fit_csl``: linear Γ − λ ln(p/p_ref) for the
    Cam-clay family and the state-parameter models at ξ = 0, Li & Wang's power law
    Γ − λ (p/p_ref)^ξ at fixed ξ for the sand model and the state models at ξ > 0;
    ``p_ref`` (Pa) the model's reference pressure, default that of ``fits.fit_csl``) from
    the end states (mean of the last 5 rows) of the shear tests; with each test's
    closeness to critical (:func:`critical_closeness`). Fewer than 2 (M) or 3 (CSL) shear
    tests: nothing is fitted and the entry says why."""
    shear = [e for e in experiments if e.provenance["kind"] not in ("isotropic", "oedometer")]
    close = {e.name: critical_closeness(e) for e in shear}
    ends = {e.name: {c: float(np.mean(np.asarray(e.column(c), float)[-5:]))
                     for c in ("p", "q", "e")} for e in shear}
    comp = [e for e in shear if not e.provenance["kind"].endswith("_te")]
    out = dict(closeness=close, ends=ends)
    if len(comp) >= 2:
        p = np.array([ends[e.name]["p"] for e in comp])
        q = np.array([ends[e.name]["q"] for e in comp])
        out["M"] = fit_M(p, q, name="end states")
    else:
        out["M_skipped"] = f"{len(comp)} compression test(s); M needs >= 2"
    if spec.csl and len(shear) >= 3:
        p = np.array([ends[e.name]["p"] for e in shear])
        e_ = np.array([ends[e.name]["e"] for e in shear])
        kind = _csl_kind(spec, xi)
        ref = {} if p_ref is None else {"p_a" if kind == "power" else "p_ref": p_ref}
        out["csl"] = fit_csl(p, e_, kind=kind, xi=xi if kind == "power" else None,
                             name="end states", **ref)
    elif spec.csl:
        out["csl_skipped"] = f"{len(shear)} shear test(s); the CSL needs >= 3"
    return out


@dataclass
class LabFit:
    """What :func:`fit_programme` returns: the model name, the lmfit ``FitResult`` of the
    curve fit (``result``), the full parameter set (SI), its 95 % intervals (None where
    an interval crosses a physical bound, said in ``flags``), what was fixed, the tests
    calibrated on, the end-state fits, the increments' convergence check, the
    experiments and wall time."""
    model: str
    result: Optional[FitResult]
    parameters: dict
    ci95: dict
    flags: dict
    fixed: list
    calibrated_on: list
    end_states: dict
    increments: dict
    experiments: list
    wall_s: float
    converged: bool
    message: str

    def to_json(self) -> dict:
        r = self.result
        return dict(model=self.model, parameters=self.parameters, ci95=self.ci95,
                    flags=self.flags, fixed=self.fixed, calibrated_on=self.calibrated_on,
                    units=dict(stress="Pa", strain="fraction"),
                    tests={e.name: dict(kind=e.provenance["kind"], p0=e.provenance["p0"],
                                        e0=e.provenance["e0"], ocr=e.provenance.get("ocr", 1.0))
                           for e in self.experiments},
                    end_states=_end_json(self.end_states), increments=self.increments,
                    fit=dict(chisqr=None if r is None else r.chisqr,
                             redchi=None if r is None else r.redchi,
                             nfev=None if r is None else int(getattr(r.raw, "nfev", 0)),
                             n_data=None if r is None else r.n_data,
                             converged=bool(self.converged), message=self.message,
                             ci_method=None if r is None else r.ci_method,
                             wall_s=round(self.wall_s, 2)))


def _end_json(es):
    out = dict(closeness=es.get("closeness", {}), ends=es.get("ends", {}))
    for k in ("M", "csl"):
        if k in es:
            f = es[k]
            out[k] = dict(params=f.params, ci95={a: list(b) for a, b in f.ci.items()},
                          success=f.success)
    for k in ("M_skipped", "csl_skipped", "used"):
        if k in es:
            out[k] = es[k]
    return out


def _crosses(v, lo, hi, phys):
    a, b, ao, bo = phys
    if a is not None and (lo < a if not ao else lo <= a):
        return f"its lower end reaches {'≤' if ao else '<'} {a:g}"
    if b is not None and (hi > b if not bo else hi >= b):
        return f"its upper end reaches {'≥' if bo else '>'} {b:g}"
    return None


def _parse_overrides(spec, fix, free, stress_unit):
    fixv = dict(fix or {})
    for k in list(fixv) + list(free or ()):
        if k not in spec.defaults:
            raise ValueError(f"parameter {k!r} unknown for model {spec.name!r} (allowed: "
                             f"{', '.join(spec.defaults)})")
    for k in fixv:
        if k in spec.stress:
            fixv[k] = float(fixv[k]) * stress_unit
    if free is not None:
        fr = tuple(free)
    else:
        fr = tuple(k for k in spec.free if k not in fixv)
    clash = [k for k in fr if k in fixv]
    if clash:
        raise ValueError(f"parameters {clash} are both fixed (--fix) and free (--free)")
    return fixv, fr


def fit_programme(experiments, model: str = "mcc", *, fix: Optional[dict] = None,
                  free: Optional[Sequence[str]] = None, tests: Optional[Sequence[str]] = None,
                  stress_unit: float = 1e3, n_steps: Optional[int] = None,
                  max_nfev: int = 300, progress: Optional[Callable] = None,
                  end_states: bool = True) -> LabFit:
    """Fit ``model`` (a name of ``MODELS``) to the programme's ``experiments``.

    ``fix``: name -> value over the model's defaults (stresses in ``stress_unit`` Pa);
    ``free``: the parameters to fit (default: the model's free set less the fixed);
    ``tests``: the ids to calibrate on (default all). Steps:

    1. M and the CSL from the tests' end states (:func:`fit_end_states`), where the model
       has them and they are free: their values start stage 2; when every shear test
       ended critical (:func:`critical_closeness`) they are fixed there, else refined;
    2. the driver's increments by :func:`choose_increments` at the start values;
    3. the rest with lmfit (``fits.fit_curves``, residuals of each kind's
       ``FIT_COLUMNS``), 95 % intervals value ± t·stderr; the increments are checked
       again at the fitted values and the fit repeated once with twice as many where the
       check fails; intervals crossing a physical bound are flagged (None).

    ``progress(text)``: called with a line every batch of model runs (default: stderr)."""
    t0 = time.perf_counter()
    spec = model_spec(model)
    exps = list(experiments)
    if tests:
        names = [e.name for e in exps]
        bad = [t for t in tests if t not in names]
        if bad:
            raise ValueError(f"--tests: {', '.join(bad)} not in the programme (has: "
                             f"{', '.join(names)})")
        exps = [e for e in exps if e.name in tests]
    if not exps:
        raise ValueError("no tests to calibrate on")
    fixv, fr = _parse_overrides(spec, fix, free, stress_unit)
    check_programme(exps, len(fr))
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    params = dict(spec.defaults)
    params.update(fixv)
    # 1. end states
    es = {}
    cslmap = spec.csl_names
    stage1 = [k for k in (cslmap.get("M"), cslmap.get("lam"), cslmap.get("Gamma"))
              if k and k in fr]
    if end_states and stage1:
        es = fit_end_states(spec, exps, xi=params.get(cslmap.get("xi"), 0.7),
                            p_ref=params.get(cslmap.get("p_ref")))
        used = {}
        if "M" in es and cslmap.get("M") in fr and es["M"].success:
            used[cslmap["M"]] = es["M"]["M"]
        if "csl" in es and es["csl"].success:
            c = es["csl"]
            if cslmap.get("lam") in fr:
                used[cslmap["lam"]] = c["lam"]
            if cslmap.get("Gamma") in fr:
                used[cslmap["Gamma"]] = c["Gamma"]
        # a start outside the fit's bounds is clipped into them
        for k, v in used.items():
            lo, hi = spec.bounds.get(k, (-np.inf, np.inf))
            params[k] = float(np.clip(v, lo, hi))
        allcrit = bool(es["closeness"]) and all(c["critical"] for c in es["closeness"].values())
        if allcrit and used:
            fr = tuple(k for k in fr if k not in used)
        es["used"] = dict(values=used, fixed_in_fit=bool(allcrit and used))
        say(f"end states: {', '.join(f'{k} = {v:.4g}' for k, v in used.items()) or 'none used'}; "
            + "; ".join(f"{n}: {'critical' if c['critical'] else 'not critical'} "
                        f"(dη/dε_q = {c['deta_deq']:.3g}"
                        + (f", dε_v/dε_q = {c['dilatancy']:.3g}" if 'dilatancy' in c else
                           f", d(p/p0)/dε_a = {c['dpn_dea']:.3g}") + ")"
                        for n, c in es["closeness"].items())
            + (" -> fixed in the curve fit" if es["used"]["fixed_in_fit"] else
               " -> refined in the curve fit"))
    # 2. increments
    if n_steps is None:
        inc = choose_increments(spec, params, exps)
        say(f"increments: {inc['n_steps']} per test (discretisation error "
            f"{inc['error']:.2g} against the data's resolution {inc['resolution']:.2g}"
            f"{'' if inc['converged'] else ', NOT below it: n_max reached'})")
    else:
        inc = dict(n_steps=int(n_steps), error=None, resolution=None, converged=None,
                   per_test={}, chosen="given")
    # 3. curve fit
    count = {"runs": 0, "t": time.perf_counter()}
    batch = max(1, 10 * len(exps))

    def tick():
        count["runs"] += 1
        if count["runs"] % batch == 0:
            say(f"fit: {count['runs']} model runs ({count['runs'] // len(exps)} parameter "
                f"sets), {time.perf_counter() - t0:.0f} s")

    def run_fit(n):
        import lmfit
        pars = lmfit.Parameters()
        later = []
        for k, v in params.items():
            lo, hi = spec.bounds.get(k, (-np.inf, np.inf))
            o = spec.above.get(k)
            if k in fr and o in fr:     # k = o + d_k, d_k > 0
                d = max(float(v) - float(params[o]), 1e-3 * abs(float(params[o])) + 1e-12)
                pars.add(f"d_{k}", value=d, min=1e-9, max=hi - lo)
                later.append((k, f"{o} + d_{k}"))
            elif k in fr:
                if o is not None:
                    lo = max(lo, float(params[o]) * (1 + 1e-6))
                pars.add(k, value=float(np.clip(v, lo, hi)), min=lo, max=hi)
            else:
                pars.add(k, value=float(v), vary=False)
        for k, ex in later:
            pars.add(k, expr=ex)
        if not fr:
            return None
        cols = {e.name: FIT_COLUMNS[e.provenance["kind"]][1] for e in exps}
        xs = {e.name: FIT_COLUMNS[e.provenance["kind"]][0] for e in exps}
        return fit_curves(exps, lab_simulator(spec, n, counter=tick), pars, columns=cols,
                          x=xs, ci="stderr", name=spec.name, max_nfev=max_nfev,
                          diff_step=DIFF_STEP)

    r = run_fit(inc["n_steps"])
    if r is not None:
        params.update({k: r.params[k] for k in fr})
        if inc.get("chosen") != "given":
            chk = choose_increments(spec, params, exps, n0=inc["n_steps"],
                                    n_max=inc["n_steps"])
            # one level only: the ratio of the start values' check carries over
            rho = inc.get("ratio", 2.0)
            chk["error"] = chk["difference"] * rho / (rho - 1) if rho > 1 else math.inf
            inc["error_at_fit"] = chk["error"]
            if chk["error"] > inc["resolution"] and inc["n_steps"] <= spec.n_max:
                say(f"increments: {inc['n_steps']} not converged at the fitted values "
                    f"(error {chk['error']:.2g}); refitting with {2 * inc['n_steps']}")
                inc["n_steps"] *= 2
                r = run_fit(inc["n_steps"])
                params.update({k: r.params[k] for k in fr})
    ci, flags = {}, {}
    if r is not None:
        for k in fr:
            lo, hi = r.ci.get(k, (math.nan, math.nan))
            if k not in r.ci and k in r.raw.params and r.raw.params[k].stderr is not None:
                # a derived parameter (k = o + d_k): its stderr propagated by lmfit from
                # the covariance, the same t as the free ones
                from scipy import stats
                half = stats.t.ppf(0.5 + PROB / 2, max(r.n_data - r.n_free, 1))
                se = float(r.raw.params[k].stderr)
                lo, hi = params[k] - half * se, params[k] + half * se
            why = None
            if not (math.isfinite(lo) and math.isfinite(hi)):
                why = "no interval: the covariance could not be estimated"
            elif k in spec.physical:
                why = _crosses(params[k], lo, hi, spec.physical[k])
                if why:
                    why = (f"95 % interval crosses a physical bound ({why}): {k} is not "
                           "determined by these tests; fix it (--fix) or add tests")
            if why:
                ci[k] = None
                flags[k] = why
            else:
                ci[k] = [lo, hi]
    params = {k: v for k, v in params.items() if not k.startswith("d_")}
    converged = bool(r.success) if r is not None else True
    msg = r.message if r is not None else "nothing free: parameters as given"
    return LabFit(spec.name, r, {k: float(v) for k, v in params.items()}, ci, flags,
                  sorted(k for k in params if k not in fr), [e.name for e in exps], es, inc,
                  exps, time.perf_counter() - t0, converged, msg)


# ============================================================================ predict
def predict(params: dict, experiment: Experiment, model: str, n_steps: int = 200) -> dict:
    """The model's series for one experiment of a programme (from its stated initial
    state; a run that stops is retried with 4× and 16× the increments)."""
    return lab_simulator(model_spec(model), n_steps, refine=2)(params, experiment)


def prediction_summary(exp: Experiment, series: dict) -> dict:
    """p_min, q_max, q_end, p_end (kPa) of a predicted series and, against the data,
    eta_rms (relative to the data's peak η), ev_rms (absolute) or u_rms (kPa) over the
    data rows the model reached (``heldout.prediction_errors`` for ε_a abscissae)."""
    from .heldout import prediction_errors
    kind = exp.provenance["kind"]
    out = dict(p_min=float(np.min(series["p"])) / 1e3, q_max=float(np.max(series["q"])) / 1e3,
               q_end=float(series["q"][-1]) / 1e3, p_end=float(series["p"][-1]) / 1e3,
               status=int(series.get("status", 0)))
    x = FIT_COLUMNS[kind][0]
    if x == "ea" and "eta" in exp and np.max(np.abs(exp.column("eta"))) > 0:
        er = prediction_errors(exp, series)
        out["eta_rms"] = er["eta_rms"]
        out["reached"] = er["reached"]
        if kind.startswith("undrained"):
            if "u" in exp:
                du = _on_data(exp, series, "u") - exp.column("u")
                out["u_rms"] = float(np.sqrt(np.mean(du ** 2))) / 1e3
        else:
            out["ev_rms"] = er["ev_rms"]
    else:
        for c in FIT_COLUMNS[kind][1]:
            d = _on_data(exp, series, c) - np.asarray(exp.column(c), float)
            out[f"{c}_rms"] = float(np.sqrt(np.mean(d ** 2))) / (1e3 if c in ("p", "tau") else 1)
    return out


def predict_programme(params_doc: dict, experiments, n_steps: Optional[int] = None) -> dict:
    """Predict every experiment with a ``parameters.json`` document; returns {id:
    (series, summary)}. ``n_steps`` default: the increments the fit chose."""
    model = params_doc["model"]
    n = n_steps or int((params_doc.get("increments") or {}).get("n_steps") or 200)
    out = {}
    for e in experiments:
        s = predict(params_doc["parameters"], e, model, n)
        out[e.name] = (s, prediction_summary(e, s))
    return out


# ============================================================================ files
def write_parameters(fit: LabFit, path) -> Path:
    """``parameters.json`` of a fit (strict JSON: a non-finite number is written null)."""
    path = Path(path)
    path.write_text(json.dumps(_plain(fit.to_json()), indent=2) + "\n")
    return path


def _plain(o):
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, (list, tuple, np.ndarray)):
        return [_plain(v) for v in o]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    return o


def read_parameters(path) -> dict:
    """A ``parameters.json`` written by :func:`write_parameters` (ValueError naming what
    is missing)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such parameters file")
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    for k in ("model", "parameters"):
        if k not in doc:
            raise ValueError(f"{path}: no {k!r} (not a grainlaw fit's parameters.json)")
    model_spec(doc["model"])
    return doc


def export_card(doc: dict, to: str, **options) -> str:
    """The material card of a parameters document: ``to="json"`` the plain parameter set
    (always), ``to="opensees"`` the model's OpenSees card or a ValueError saying why
    there is none."""
    spec = model_spec(doc["model"])
    if to == "json":
        return json.dumps(dict(model=doc["model"], parameters=doc["parameters"],
                               units=doc.get("units", dict(stress="Pa"))), indent=2)
    if to in spec.exporters:
        if to == "opensees" and options.get("e_init") is None:
            tests = doc.get("tests") or {}
            cal = doc.get("calibrated_on") or list(tests)
            if not cal or cal[0] not in tests:
                raise ValueError("--e-init: give the element's initial void ratio (the "
                                 "parameters file names no test)")
            options["e_init"] = float(tests[cal[0]]["e0"])
        return spec.exporters[to](doc["parameters"], **options)
    if to in spec.refusals:
        have = [n for n, m in MODELS.items() if to in m.exporters]
        raise ValueError(f"{spec.refusals[to]} (--to {to} is supported for: "
                         f"{', '.join(have) or 'no model'})")
    raise ValueError(f"--to {to!r}: no exporter for model {doc['model']!r} (allowed: json"
                     + "".join(f", {k}" for k in spec.exporters) + ")")


def write_programme_csv(result, out_dir, test_id: str = "DEM", kind: Optional[str] = None) -> tuple:
    """Write a DEM ``Result`` (or an Experiment) in the programme's form: ``lab.csv``
    (eps_a %, eps_v %, p kPa, q kPa, e) and ``lab.toml`` (one [[test]] entry whose p0 and
    e0 are the first row's), so ``grainlaw fit lab.toml`` reads the DEM as another lab.
    ``kind``: the programme kind (default from the run's path name: triaxial compression
    -> drained_tc, constant volume -> undrained_tc, ...)."""
    out = Path(out_dir)
    ser = result.series
    ea = np.asarray(result.axial_strain if hasattr(result, "axial_strain") else ser["ea"], float)
    cols = dict(ea=ea, ev=np.asarray(ser["ev"], float), p=np.asarray(ser["p"], float),
                q=np.asarray(ser["q"], float), e=np.asarray(ser["e"], float))
    if kind is None:
        label = str((getattr(result, "meta", {}) or {}).get("label", "")).lower()
        kind = ("undrained_tc" if "cv" in label.split() or "constant volume" in label else
                "drained_te" if " ae" in f" {label}" else
                "constant_p" if "msc" in label.split() else
                "oedometer" if "k0" in label.split() else "drained_tc")
    if kind not in KINDS:
        raise ValueError(f"kind {kind!r} unknown (allowed: {', '.join(KINDS)})")
    csvp = out / "lab.csv"
    with open(csvp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["eps_a", "eps_v", "p", "q", "e"])
        for i in range(len(ea)):
            w.writerow([f"{100 * cols['ea'][i]:.6g}", f"{100 * cols['ev'][i]:.6g}",
                        f"{cols['p'][i] / 1e3:.6g}", f"{cols['q'][i] / 1e3:.6g}",
                        f"{cols['e'][i]:.6g}"])
    toml = out / "lab.toml"
    toml.write_text(
        "# written by grainlaw (DEM results in the lab programme's form)\n[[test]]\n"
        f'id = "{test_id}"\nfile = "lab.csv"\nkind = "{kind}"\n'
        f"p0 = {cols['p'][0] / 1e3:.6g}\ne0 = {cols['e'][0]:.6g}\n"
        'units = { stress = "kPa", strain = "%" }\n'
        'columns = { ea = "eps_a", ev = "eps_v", p = "p", q = "q", e = "e" }\n')
    return csvp, toml


# ============================================================================ OpenSees
def import_opensees():
    """``openseespy.opensees``; where its Linux wheel's bundled liblapack cannot find the
    libblas.so.3 beside it (no system BLAS: "Failed to import openseespy on Linux"), the
    wheel's own libraries are loaded first, globally, and the import retried. ImportError
    when openseespy is not installed."""
    try:
        import openseespy.opensees as ops
        return ops
    except RuntimeError:
        import ctypes
        import importlib.util
        sp = importlib.util.find_spec("openseespylinux")
        if sp is None or not sp.submodule_search_locations:
            raise
        lib = Path(list(sp.submodule_search_locations)[0]) / "lib"
        for name in ("libquadmath.so.0", "libgfortran.so.4", "libgomp.so.1", "libblas.so.3",
                     "liblapack.so.3"):
            if (lib / name).exists():
                ctypes.CDLL(str(lib / name), mode=ctypes.RTLD_GLOBAL)
        for m in [m for m in sys.modules if m.startswith("openseespy")]:
            del sys.modules[m]
        import openseespy.opensees as ops
        return ops


def opensees_triaxial(params: dict, p0: float, e0: float, drained: bool = True,
                      strain: float = 0.1, n_steps: int = 200, units: str = "kPa",
                      tail: Sequence[float] = (), tol: float = 1e-6) -> dict:
    """OpenSees' one-element triaxial compression with the exported card: one
    ``SSPbrick`` (unit cube, nodes on the three symmetry planes fixed normal to them),
    isotropic consolidation to ``p0`` (Pa) in the material's elastic stage, then stage 1
    (elastoplastic) and axial compression by imposed top displacement in ``n_steps``
    equal steps to ``strain``: drained with the lateral faces under constant nodal forces
    σ3 = p0, undrained (constant volume) with the lateral faces moving by −ε_a/2 each.
    The card's e_init is chosen so that the void ratio after consolidation is ``e0``
    (e = e_init − (1 + e_init) ε_v of the consolidation). Needs openseespy. Returns the
    series ea, ev, p, q (Pa, compression positive) and e_init."""
    ops = import_opensees()
    f = {"kPa": 1e3, "Pa": 1.0}[units]
    P0 = p0 / f

    def build(e_init):
        ops.wipe()
        ops.model("basic", "-ndm", 3, "-ndf", 3)
        xyz = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
               (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
        for i, c in enumerate(xyz, start=1):
            ops.node(i, *map(float, c))
        for i, (x, y, z) in enumerate(xyz, start=1):
            ops.fix(i, int(x == 0), int(y == 0), int(z == 0))
        card = opensees_card(params, e_init, units).splitlines()[-1].split()
        vals = [float(v) for v in card[3:]]
        ops.nDMaterial("ManzariDafalias", 1, *vals, *tail)
        ops.element("SSPbrick", 1, 1, 2, 3, 4, 5, 6, 7, 8, 1, 0.0, 0.0, 0.0)
        return xyz

    def consolidate(xyz):
        ops.timeSeries("Linear", 1)
        ops.pattern("Plain", 1, 1)
        # σ = P0 on each face of the unit cube: a quarter on each of the 4 face nodes
        for i, (x, y, z) in enumerate(xyz, start=1):
            ops.load(i, -P0 / 4 if x == 1 else 0.0, -P0 / 4 if y == 1 else 0.0,
                     -P0 / 4 if z == 1 else 0.0)
        ops.constraints("Transformation")
        ops.numberer("Plain")
        ops.system("FullGeneral")
        ops.test("NormDispIncr", 1e-10, 50)
        ops.algorithm("Newton")
        ops.integrator("LoadControl", 0.1)
        ops.analysis("Static")
        if ops.analyze(10) != 0:
            raise RuntimeError("OpenSees: isotropic consolidation failed")
        ops.loadConst("-time", 0.0)
        return -(ops.nodeDisp(7, 1) + ops.nodeDisp(7, 2) + ops.nodeDisp(7, 3))

    xyz = build(e0)
    ev_c = consolidate(xyz)
    e_init = (e0 + ev_c) / (1 - ev_c)        # e0 = e_init − (1 + e_init) ev_c
    xyz = build(e_init)
    ev_c = consolidate(xyz)
    ops.updateMaterialStage("-material", 1, "-stage", 1)
    # imposed displacements are absolute: each DOF's path runs from its consolidated
    # value d0 (a Path series per DOF direction), not from 0
    d0 = [ops.nodeDisp(7, k) for k in (1, 2, 3)]
    moves = {3: -strain} if drained else {3: -strain, 1: strain / 2, 2: strain / 2}
    for dof, du in moves.items():
        # the path runs on past t = 1: round-off in the last step's time must not fall
        # off its end (a Path series is 0 there)
        ops.timeSeries("Path", 10 + dof, "-time", 0.0, 1.0, 2.0, "-values", d0[dof - 1],
                       d0[dof - 1] + du, d0[dof - 1] + 2 * du)
        ops.pattern("Plain", 10 + dof, 10 + dof)
        for i, c in enumerate(xyz, start=1):
            if c[dof - 1] == 1:
                ops.sp(i, dof, 1.0)
    ops.integrator("LoadControl", 1.0 / n_steps)
    # displacements of a unit cube: tol 1e-6 is 1e-3 of a step's 1e-3 increment
    ops.test("NormDispIncr", tol, 100)
    ops.algorithm("Newton")
    rows = [(0.0, 0.0, P0, 0.0)]
    for k in range(n_steps):
        if ops.analyze(1) != 0:
            break
        d = [ops.nodeDisp(7, j) - d0[j - 1] for j in (1, 2, 3)]
        s = ops.eleResponse(1, "stresses")
        sg = -np.asarray(s[:6], float)      # OpenSees: tension positive
        p = sg[:3].mean()
        q = sg[2] - 0.5 * (sg[0] + sg[1])
        rows.append((-d[2], -(d[0] + d[1] + d[2]), p, q))
    a = np.array(rows)
    ops.wipe()
    return dict(ea=a[:, 0], ev=a[:, 1], p=a[:, 2] * f, q=a[:, 3] * f, e_init=e_init,
                ev_consolidation=ev_c, steps=len(rows) - 1)


# ============================================================================ plots
def write_series_csv(series: dict, path) -> Path:
    """A predicted series as CSV: eps_a, eps_v (%), p, q, u (kPa), eta, e; gamma (%) and
    tau (kPa) where the series has them."""
    path = Path(path)
    cols = [("eps_a_pct", "ea", 100), ("eps_v_pct", "ev", 100), ("p_kPa", "p", 1e-3),
            ("q_kPa", "q", 1e-3), ("eta", "eta", 1), ("e", "e", 1), ("u_kPa", "u", 1e-3),
            ("gamma_pct", "gamma", 100), ("tau_kPa", "tau", 1e-3)]
    cols = [c for c in cols if c[1] in series]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([c[0] for c in cols])
        for i in range(len(series[cols[0][1]])):
            w.writerow([f"{float(series[k][i]) * f:.8g}" for _, k, f in cols])
    return path


def plot_test(exp: Experiment, series: dict, path, title: str = "") -> Path:
    """Data against model for one test: q–ε_a, ε_v–ε_a (drained) or u–ε_a (undrained),
    q–p′ (ε_v–p for an isotropic test, τ–γ for simple shear); kPa and %."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    kind = exp.provenance["kind"]
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    d, m = exp.series, series
    dk = dict(ls="none", marker="o", ms=2.5, color="0.3", label="data")
    mk = dict(color="C3", label="model")
    if kind == "isotropic":
        pairs = [("p", 1e-3, "ev", 100, "p′ (kPa)", "ε_v (%)")] * 1 + \
                [("p", 1e-3, "e", 1, "p′ (kPa)", "e")] + [("ev", 100, "p", 1e-3, "ε_v (%)", "p′ (kPa)")]
    elif kind == "simple_shear":
        pairs = [("gamma", 100, "tau", 1e-3, "γ (%)", "τ (kPa)"),
                 ("gamma", 100, "ev", 100, "γ (%)", "ε_v (%)"),
                 ("p", 1e-3, "q", 1e-3, "p′ (kPa)", "q (kPa)")]
    else:
        third = ("ea", 100, "u", 1e-3, "ε_a (%)", "u (kPa)") if kind.startswith("undrained") \
            else ("ea", 100, "ev", 100, "ε_a (%)", "ε_v (%)")
        pairs = [("ea", 100, "q", 1e-3, "ε_a (%)", "q (kPa)"), third,
                 ("p", 1e-3, "q", 1e-3, "p′ (kPa)", "q (kPa)")]
    for a, (xk, xf, yk, yf, xl, yl) in zip(ax, pairs):
        if xk in d and yk in d:
            a.plot(np.asarray(d[xk]) * xf, np.asarray(d[yk]) * yf, **dk)
        if xk in m and yk in m:
            a.plot(np.asarray(m[xk]) * xf, np.asarray(m[yk]) * yf, **mk)
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
    ax[0].legend()
    fig.suptitle(title or exp.name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# ============================================================================ synthetic
def synthetic_programme(out_dir, model: str, params: dict, tests: Sequence[dict], *,
                        n_points: int = 150, noise: float = 0.01, ev_noise: float = 2e-4,
                        seed: int = 0, n_steps: int = 400, name: str = "programme.toml") -> Path:
    """Write a programme made by the library's own driver: each of ``tests`` (dicts with
    id, kind, p0 (kPa), e0, strain (fraction; isotropic: p_end kPa), optional ocr) is run
    with ``model`` and ``params`` (SI) in ``n_steps`` increments, sampled at ``n_points``
    rows (the first at ε_a = 0), and written in kPa and % with Gaussian noise: relative
    ``noise`` on q (and on p′ undrained), absolute ``ev_noise`` on ε_v. Returns the TOML
    path. Used by examples/, the round-trip tests and benchmarks/lab_fit.py."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    g = np.random.default_rng(seed)
    spec = model_spec(model)
    lines = ["# made by grainlaw.calibration.lab.synthetic_programme: model "
             f"{model!r}, known parameters + noise (relative {noise:g} on q, {ev_noise:g} on "
             "eps_v)", ""]
    for t in tests:
        kind, p0 = t["kind"], float(t["p0"]) * 1e3
        x_end = float(t["strain"]) * (1e3 if kind == "isotropic" else 1.0)
        if kind.endswith("_te"):
            x_end = -x_end
        prov = dict(kind=kind, p0=p0, e0=float(t["e0"]), ocr=float(t.get("ocr", 1.0)), axis=3)
        probe = Experiment(t["id"], {"p": [p0]}, _path_for(kind, p0, x_end), prov)
        s = lab_simulator(spec, n_steps)(params, probe)
        if s.get("status", 0):
            raise RuntimeError(f"synthetic test {t['id']}: the driver stopped "
                               f"({s.get('message')})")
        xk = FIT_COLUMNS[kind][0]
        xs = np.asarray(s[xk], float)
        xi = np.linspace(xs[0], xs[-1], n_points)
        o = np.argsort(xs)
        col = {k: np.interp(xi, xs[o], np.asarray(s[k], float)[o])
               for k in ("ea", "ev", "p", "q", "e", "u", "gamma", "tau") if k in s}
        col[xk] = xi
        n = n_points
        if "q" in col and kind != "isotropic":
            col["q"] = col["q"] * (1 + g.normal(0, noise, n))
        if kind.startswith("undrained"):
            col["p"] = col["p"] * (1 + g.normal(0, noise, n))
            col["u"] = p0 + (-1 if kind.endswith("_te") else 1) * col["q"] / 3 - col["p"]
        elif xk != "ev":
            col["ev"] = col["ev"] + g.normal(0, ev_noise, n) * (np.arange(n) > 0)
        if kind == "isotropic":
            col["ev"] = col["ev"] + g.normal(0, ev_noise, n) * (np.arange(n) > 0)
        for k in ("q", "ev", "u"):
            if k in col:
                col[k][0] = 0.0 if k != "q" or kind != "isotropic" else col[k][0]
        heads = dict(ea="eps_a", ev="eps_v", p="p", q="q", u="u", gamma="gamma", tau="tau")
        keep = [k for k in ("ea", "ev", "p", "q", "u", "gamma", "tau") if k in col
                and not (kind.startswith("undrained") and k in ("ev", "p"))
                and not (kind != "simple_shear" and k in ("gamma", "tau"))]
        f = out / f"{t['id'].lower()}.csv"
        with open(f, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([heads[k] for k in keep])
            for i in range(n):
                w.writerow([f"{col[k][i] * (100 if k in _STRAIN_Q else 1e-3):.6g}"
                            for k in keep])
        lines += ["[[test]]", f'id = "{t["id"]}"', f'file = "{f.name}"', f'kind = "{kind}"',
                  f"p0 = {p0 / 1e3:g}", f"e0 = {float(t['e0']):g}"]
        if "ocr" in t:
            lines.append(f"ocr = {float(t['ocr']):g}")
        lines += ['units = { stress = "kPa", strain = "%" }',
                  "columns = { " + ", ".join(f'{k} = "{heads[k]}"' for k in keep) + " }", ""]
    toml = out / name
    toml.write_text("\n".join(lines))
    return toml
