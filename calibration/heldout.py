"""Calibrate a full constitutive model on some DEM paths, predict the paths it never saw.

Models (``constitutive``): hypoelasticity K = v p/κ with constant ν, volumetric hardening
dp_x/p_x = v/(λ − κ) dε_v^p, associated flow, and either

* the S surface of seed 000 eq. (6), q/p = k (p_x/p − 1)^n, with k, n **fixed** at the
  values of the S method (the microstructure decides the shape), with associated flow,
  or — when M is given too — with the Cam-clay plastic potential of critical ratio M
  (``flow="camclay"``), so that the critical state sits at the DEM's η_cs whatever k
  and n are (the associated S surface has it at η = k (n/(1 − n))^n), or
* modified Cam-clay ([000] eq. 10) with M fixed at the DEM's critical stress ratio;

the remaining parameters κ, λ − κ (as ``dlam``; both fitted as log10, they span decades
between a sand and a stiff DEM packing), ν and OCR (p_x0 over the surface through the
initial state) are fitted to the calibration curves (:func:`calibration.fits.fit_curves`,
shared by all of them): p against ε_v on the isotropic path, η and ε_v against the axial
strain on the others.

Errors of a prediction (issue 9 item 5): ``eta_rms`` = RMS over the DEM rows of
(η_model − η_DEM) / max η_DEM, ``ev_rms`` = RMS of ε_v,model − ε_v,DEM (absolute),
the model interpolated at the DEM's axial strains.

2D: the constitutive model is 3D; a 2D DEM path is run in plane strain (ε_33 = 0) and
compared in seed 001's 2D invariants. The surface parameters measured in 2D invariants
(k, M of η_2D = (σ1 − σ2)/p_2D) are handed to the model multiplied by √3/2: with
σ_33 = (σ1 + σ2)/2 (what plastic plane-strain flow tends to) q_3D = (√3/2) q_2D and
p_3D = p_2D. The model starts from the DEM's initial stress (its small anisotropy
included; σ_33 = (σ11 + σ22)/2 in 2D). What remains of the 2D/3D mismatch is part of what
the 2D prediction errors measure.
"""
from __future__ import annotations

import math

import numpy as np
import lmfit

from grainlaw.constitutive import CriticalStateModel, HypoElastic, SSurface, MCC, Hardening

from .experiment import Experiment, driver_simulator
from .fits import fit_curves, FitResult

__all__ = ["build_model", "calibrate", "predict", "prediction_errors", "CAL_COLUMNS"]

#: which columns of each calibration path are fitted, against which abscissa: the isotropic
#: path tells p(ε_v) (its η is the sample's small initial anisotropy)
CAL_COLUMNS = {"ISO": ("p",)}
CAL_X = {"ISO": "ev"}


def build_model(kind: str, par: dict) -> CriticalStateModel:
    """kind "S" (par k, n; with M: Cam-clay potential of that M) or "MCC" (par M);
    par kappa, dlam (= λ − κ), nu; optional Me, the extension ratio of the Lode
    dependence (constitutive: M(θ) from M_c, M_e)."""
    el = HypoElastic(kappa=par["kappa"], nu=par["nu"])
    flow = "associated"
    if kind == "S":
        sf = SSurface(k=par["k"], n=par["n"], M_c=par.get("M"), M_e=par.get("Me"))
        flow = "camclay" if par.get("M") is not None else "associated"
    elif kind == "MCC":
        sf = MCC(par["M"], par.get("Me"))
    else:
        raise ValueError(f"model kind must be 'S' or 'MCC', got {kind!r}")
    return CriticalStateModel(el, sf, Hardening(lam=par["kappa"] + par["dlam"]), flow=flow)


#: 2D → 3D factor for k and M (module docstring)
C2D = math.sqrt(3.0) / 2.0


def _initial(model, par, exp):
    s = np.asarray(exp.column("stress"))[0]
    s33 = 0.5 * (s[0, 0] + s[1, 1]) if exp.dim == 2 else s[2, 2]
    e12 = s[0, 1]
    sig = np.array([s[0, 0], s[1, 1], s33, e12, 0.0 if exp.dim == 2 else s[0, 2],
                    0.0 if exp.dim == 2 else s[1, 2]])
    return model.initial_state(p0=None, e0=float(exp.column("e")[0]),
                               OCR=float(par.get("OCR", 1.0)), stress=sig)


#: driver increments per segment of the held-out table's fits and predictions: the table
#: changes by <= 0.004 in eta_rms (MCC, S, DM, DMX, DMXP) from 240 to 960 and by up to 0.05
#: from 60 to 240 (the unload-reload loops; docs/heldout.md, "Increments")
N_STEPS = 240


def _sim(kind, n_steps=40, dim=2, refine=0):
    c = C2D if dim == 2 else 1.0

    def build(p):
        p = dict(p)
        for a in ("k", "M", "Me"):
            if a in p:
                p[a] = c * p[a]
        return build_model(kind, p)
    return driver_simulator(build, n_steps=n_steps, initial=_initial, refine=refine)


def _start(experiments):
    """κ and λ − κ starts from the isotropic path if there is one: half each of
    v Δε_v / Δln p (the total compressibility)."""
    for e in experiments:
        if e.name == "ISO" and "ev" in e and "p" in e:
            p, ev = e.column("p"), e.column("ev")
            v = 1 + float(e.column("e")[0]) if "e" in e else 1.6
            tot = v * (ev[-1] - ev[0]) / math.log(p[-1] / p[0])
            if tot > 0:
                return dict(kappa=tot / 2, dlam=tot / 2)
    return {}


def calibrate(kind: str, experiments, *, k=None, n=None, M=None, Me=None, start=None,
              shear_columns=("eta", "ev"), max_nfev: int = 300) -> FitResult:
    """Fit κ, λ − κ, ν, OCR of model ``kind`` to ``experiments`` (calibration paths),
    with the surface fixed (k, n for "S"; M for "MCC"). ``shear_columns``: what the
    non-isotropic paths are fitted on (("eta",) leaves the volumetric response free)."""
    st = dict(kappa=0.002, dlam=0.004, nu=0.2, OCR=2.0)
    st.update(_start(experiments))
    st.update(start or {})
    pars = lmfit.Parameters()
    pars.add("lkappa", value=math.log10(st["kappa"]), min=-7, max=-1)
    pars.add("ldlam", value=math.log10(st["dlam"]), min=-8, max=0)
    pars.add("kappa", expr="10**lkappa")
    pars.add("dlam", expr="10**ldlam")
    pars.add("nu", value=st["nu"], min=0.0, max=0.45)
    pars.add("OCR", value=st["OCR"], min=1.0, max=50.0)
    if kind == "S":
        pars.add("k", value=k, vary=False)
        pars.add("n", value=n, vary=False)
    if M is not None:
        pars.add("M", value=M, vary=False)
    if Me is not None:
        pars.add("Me", value=Me, vary=False)
    cols = {e.name: CAL_COLUMNS.get(e.name, tuple(shear_columns)) for e in experiments}
    xs = {e.name: CAL_X.get(e.name, "ea") for e in experiments}
    return fit_curves(experiments, _sim(kind, dim=experiments[0].dim), pars, columns=cols,
                      x=xs, ci="stderr",
                      name=f"{kind} model", max_nfev=max_nfev)


def predict(kind: str, params: dict, exp: Experiment) -> dict:
    """The model's series along ``exp.path`` from ``exp``'s initial stress and e (a run
    that stops is retried with finer increments; the calibration does not retry — a
    failing parameter set just gets its penalty)."""
    return _sim(kind, dim=exp.dim, refine=2)(params, exp)


def prediction_errors(exp: Experiment, series: dict) -> dict:
    """eta_rms (relative to the DEM's peak η) and ev_rms (absolute) over the DEM rows that
    the model reached, plus the fraction reached."""
    xe = np.asarray(exp.axial_strain, float)
    xs = np.asarray(series["ea"], float)
    order = np.argsort(xs)
    reach = (xe <= xs.max() + 1e-12) & (xe >= xs.min() - 1e-12)
    eta = np.interp(xe, xs[order], np.asarray(series["eta"], float)[order])
    ev = np.interp(xe, xs[order], np.asarray(series["ev"], float)[order])
    de = (eta - exp.column("eta"))[reach] / np.max(exp.column("eta"))
    dv = (ev - exp.column("ev"))[reach]
    return dict(eta_rms=float(np.sqrt(np.mean(de ** 2))), ev_rms=float(np.sqrt(np.mean(dv ** 2))),
                reached=float(np.mean(reach)), status=int(series.get("status", 0)))


def heldout_table(calibration, held_out, models: dict, also=(),
                  shear_columns=("eta", "ev"), max_nfev: int = 300) -> tuple[dict, dict]:
    """Calibrate each model of ``models`` (kind -> fixed surface parameters, e.g.
    {"S": dict(k=, n=, M=), "MCC": dict(M=)}) on the ``calibration`` experiments and
    predict every ``held_out`` experiment (and the ``also`` ones, series only).
    Returns (table, series): table[kind] = {"calibration": {...}, path: errors},
    series[(kind, path)] = the model's series."""
    table, series = {}, {}
    for kind, fixed in models.items():
        fr = calibrate(kind, list(calibration), shear_columns=shear_columns,
                       max_nfev=max_nfev, **fixed)
        pars = dict(fr.params)
        table[kind] = dict(calibration=dict(params=pars, stderr=fr.stderr,
                                            ci={a: list(b) for a, b in fr.ci.items()},
                                            success=fr.success, message=fr.message,
                                            covariance_estimated=fr.covariance_estimated,
                                            fixed=fixed))
        for e in held_out:
            s = predict(kind, pars, e)
            series[(kind, e.name)] = s
            table[kind][e.name] = prediction_errors(e, s)
            if s.get("status", 0):
                table[kind][e.name]["message"] = s.get("message", "")
        for e in also:
            series[(kind, e.name)] = predict(kind, pars, e)
    return table, series


# --------------------------------------------------------------------------------------
# issue 25: every model on its minimal calibration set, the held-out table on the
# virtual laboratory (``calibration.datasets``)
# --------------------------------------------------------------------------------------

#: a critical state is the mean over the last CS_WINDOW of the axial strain reached
CS_WINDOW = 0.2
#: paths whose volume is held constant: compared on p' (p_rms), not on ε_v
UNDRAINED = ("CVC", "CVE")


def critical_state(exp: Experiment, window: float = CS_WINDOW) -> dict:
    """η, p (Pa) and e averaged over the last ``window`` (fraction) of the axial strain
    reached — the critical-state window of docs/element_tests.md."""
    ea = np.abs(np.asarray(exp.axial_strain, float))
    tail = ea >= (1.0 - window) * ea.max()
    return {k: float(np.mean(exp.column(k)[tail])) for k in ("eta", "p", "e")}


def small_strain_moduli(iso: Experiment, tc: Experiment) -> dict:
    """The DEM's stiffness at the start of the calibration paths: K = Δp/Δε_v over the
    first tenth of the isotropic loading (Pa), E = Δq/Δε_a to the first TC record past
    1e-4 axial strain (Pa), then G = 3KE/(9K − E) and ν = (3K − 2G)/(2(3K + G))
    (isotropic linear elasticity). p0 and e0: the TC start."""
    seg0 = np.asarray(iso.column("segment")) == 0
    p, ev = iso.column("p")[seg0], iso.column("ev")[seg0]
    j = max(1, int(np.searchsorted(p, p[0] + 0.1 * (p[-1] - p[0]))))
    K = float((p[j] - p[0]) / (ev[j] - ev[0]))
    ea, q = np.abs(tc.axial_strain), tc.column("q")
    i = max(1, int(np.argmax(ea > 1e-4)))
    E = float((q[i] - q[0]) / (ea[i] - ea[0]))
    G = 3 * K * E / (9 * K - E) if 9 * K > E else E / 3
    nu = (3 * K - 2 * G) / (2 * (3 * K + G))
    return dict(K=K, E=E, G=float(G), nu=float(nu), p0=float(tc.column("p")[0]),
                e0=float(tc.column("e")[0]))


def first_segment(exp: Experiment) -> Experiment:
    """The rows and the path of ``exp``'s first segment (the loading branch of ISO)."""
    from grainlaw.constitutive import paths as P
    m = np.asarray(exp.column("segment")) == 0
    e = exp.select(m, exp.name)
    return Experiment(exp.name, e.series, P.Path((exp.path[0],)), e.provenance, exp.dim)


def path_errors(exp: Experiment, series: dict, p0: float) -> dict:
    """Errors of a model ``series`` against a DEM experiment, segment by segment (each
    segment is monotonic in its axial strain; the isotropic one in p): ``eta_rms`` (RMS of
    (η_model − η_DEM)/max|η_DEM|; None on the isotropic path, whose η is noise),
    ``ev_rms`` (absolute; None on the undrained paths, where it is 0 by construction),
    ``p_rms`` (RMS of (p′_model − p′_DEM)/p0, undrained paths only), ``status`` (the
    driver's, 0 when it followed the whole path), ``strain_reached`` (|ε_a| of the model
    at its last row) and ``reached`` (fraction of the DEM rows inside the model's range)."""
    seg_d = np.asarray(exp.column("segment")).astype(int)
    seg_m = np.asarray(series.get("segment", np.zeros(len(series["ea"]))), int)
    iso = exp.name.startswith("ISO")
    de, dv, dp, reach = [], [], [], []
    for s in np.unique(seg_d):
        rd, rm = seg_d == s, seg_m == s
        if rm.sum() < 2:
            reach.append(np.zeros(rd.sum(), bool))
            continue
        xk = "p" if iso else "ea"
        xd = np.asarray(exp.column(xk) if xk == "p" else exp.axial_strain, float)[rd]
        xm = np.asarray(series[xk], float)[rm]
        o = np.argsort(xm)
        ok = (xd >= xm.min() - 1e-12) & (xd <= xm.max() + 1e-12)
        reach.append(ok)

        def at(c):
            return np.interp(xd[ok], xm[o], np.asarray(series[c], float)[rm][o])
        de.append(at("eta") - exp.column("eta")[rd][ok])
        dv.append(at("ev") - exp.column("ev")[rd][ok])
        dp.append((at("p") - exp.column("p")[rd][ok]) / p0)
    cat = (lambda a: np.concatenate(a) if a else np.array([np.nan]))
    rms = (lambda a: float(np.sqrt(np.mean(cat(a) ** 2))))
    out = dict(eta_rms=None if iso else rms(de) / float(np.max(np.abs(exp.column("eta")))),
               ev_rms=None if exp.name in UNDRAINED else rms(dv),
               status=int(series.get("status", 0)),
               strain_reached=float(np.max(np.abs(series["ea"]))),
               reached=float(np.mean(np.concatenate(reach))))
    if exp.name in UNDRAINED:
        out["p_rms"] = rms(dp)
    if out["status"]:
        out["message"] = str(series.get("message", ""))
    return out


def _initial_sand(model, par, exp):
    s = np.asarray(exp.column("stress"))[0]
    sig = np.array([s[0, 0], s[1, 1], s[2, 2], s[0, 1], s[0, 2], s[1, 2]])
    return model.initial_state(p0=None, e0=float(exp.column("e")[0]), stress=sig)


#: Dafalias–Manzari constants neither measured on the DEM nor fitted: the paper's
#: Toyoura values (yield cone m, c_h; fabric terms, which act only after dilatancy
#: reversals)
DM_FIXED = dict(m=0.01, c_h=0.968, z_max=4.0, c_z=600.0)
#: fitted, with (start, min, max)
DM_FREE = dict(h0=(7.0, 0.05, 200.0), n_b=(1.1, 0.0, 8.0), A0=(0.7, 0.05, 5.0),
               n_d=(3.5, 0.0, 12.0))


#: DMX, Dafalias–Manzari with the DEM's elasticity: n_e measured (ISO), and c_nb, the
#: Lode dependence of the peak, fitted with the TE curve
DMX_FREE = dict(DM_FREE, c_nb=(1.0, 0.2, 2.0))
#: DMXP: DMX with a pressure-dependent dilatancy, A_d ∝ (p/p_a)^-n_p, fitted at once to the
#: TC and TE of the two pressures of one density (n_p needs two pressures)
DMXP_FREE = dict(DMX_FREE, n_p=(0.2, -0.5, 1.0))


def sibling_scene(scene: str, scenes) -> str:
    """The other pressure of the same density: ``dense100`` ↔ ``dense400`` (the scene
    names of the virtual laboratory, density then p0 in kPa); ValueError when absent."""
    dens = scene.rstrip("0123456789")
    sib = [s for s in scenes if s != scene and s.rstrip("0123456789") == dens]
    if not sib:
        raise ValueError(f"DMXP: the pressure dependence of the dilatancy needs a second "
                         f"pressure of the same density: no other '{dens}…' scene than "
                         f"{scene!r} in {sorted(scenes)}")
    return sib[0]


def calibrate_dmxp(cal: dict, fixed: dict, max_nfev: int = 200, n_steps: int = N_STEPS,
                   free: dict = None, name: str = "DMXP") -> FitResult:
    """Fit the shared parameters ``DMXP_FREE`` of DMXP to η and ε_v of the TC and TE of
    several scenes at once (``cal``: scene → [Experiment], ``fixed``: scene → the
    constants of :func:`dm_constants` measured on that scene, which the simulator merges
    in per experiment)."""
    exps = []
    for sc, es in cal.items():
        for e in es:
            exps.append(Experiment(f"{sc}/{e.name}", e.series, e.path,
                                   dict(e.provenance, scene=sc), e.dim))
    base = dm_simulator(n_steps)

    def simulate(par, exp):
        return base(dict(fixed[exp.provenance["scene"]], **par), exp)
    pars = lmfit.Parameters()
    for k, (v, lo, hi) in (free or DMXP_FREE).items():
        pars.add(k, value=v, min=lo, max=hi)
    return fit_curves(exps, simulate, pars, columns=("eta", "ev"), x="ea", ci="stderr",
                      name=name, max_nfev=max_nfev)


def _dm_build(par):
    from grainlaw.constitutive.sand import DafaliasManzari
    keys = ("G0", "nu", "M", "c", "lam_c", "e_c0", "xi", "m", "h0", "c_h", "n_b", "A0", "n_d",
            "z_max", "c_z")
    ext = {k: float(par[k]) for k in ("n_e", "c_nb", "n_p", "e_g", "c_k") if k in par}
    return DafaliasManzari(**{k: float(par[k]) for k in keys}, **ext,
                           p_min=0.005 * par.get("p0", 1e5))


def elastic_exponent(iso: Experiment) -> dict:
    """K0 (Pa) and n_e of K = K0 (p/p0)^n_e fitted to the loading branch of an isotropic
    path: ε_v − ε_v0 = p0/K0 ((p/p0)^(1 − n_e) − 1)/(1 − n_e), least squares in ε_v (no
    differentiation of the data). n_e = 1/2 for the hypoelasticity of Dafalias & Manzari,
    1 for Cam-clay's K = v p/κ, 1/3 for Hertzian contacts, ≈ 0 for linear springs."""
    from scipy.optimize import least_squares
    seg = np.asarray(iso.column("segment")) == 0
    p, ev = np.asarray(iso.column("p"), float)[seg], np.asarray(iso.column("ev"), float)[seg]
    if len(p) < 4 or not p[-1] > 1.2 * p[0]:
        raise ValueError("elastic_exponent: the isotropic loading branch must have >= 4 rows "
                         f"and reach >= 1.2 p0 (got {len(p)} rows, p_end/p0 = "
                         f"{p[-1] / p[0]:.3g})")
    p0, dv = p[0], ev - ev[0]

    def res(x):
        K0, n = x
        return (p0 / K0 * ((p / p0) ** (1.0 - n) - 1.0) / (1.0 - n) - dv) / max(np.ptp(dv), 1e-12)
    K_guess = (p[-1] - p0) / max(dv[-1], 1e-12)
    r = least_squares(res, [K_guess, 0.3], bounds=([1e-3 * K_guess, 0.0], [1e3 * K_guess, 0.95]))
    return dict(K0=float(r.x[0]), n_e=float(r.x[1]), p0=float(p0),
                rms=float(np.sqrt(np.mean(r.fun ** 2))))


def stiffness_K(law: dict, p, e, eta):
    """The bulk modulus (Pa) of :func:`stiffness_law`'s law ``law`` (K_a in Pa, n_e, e_g,
    c_k) at mean stress p (Pa), void ratio e and stress ratio η (arrays or numbers):
    K_a (p/p_a)^n_e (e_g − e)²/(1 + e) / (1 + c_k η²)."""
    from grainlaw.constitutive.csl import P_ATM
    return (law["K_a"] * (np.asarray(p) / P_ATM) ** law["n_e"] * (law["e_g"] - np.asarray(e)) ** 2
            / (1 + np.asarray(e)) / (1 + law["c_k"] * np.asarray(eta) ** 2))


def stiffness_law(rows) -> dict:
    """The elastic bulk modulus of the DEM's stiffness probes (rows of
    ``datasets.load_probes``: p in Pa, e, eta, K in Pa) fitted, least squares in log K,
    by K = K_a (p/p_a)^n_e (e_g − e)²/(1 + e) / (1 + c_k η²): Hardin's void-ratio function
    with its constant e_g free (2.97 in Dafalias & Manzari 2004 eq. 16), and the softening
    under a deviatoric stress (c_k ≥ 0) that the probes along a TC show at constant e
    (docs/heldout.md). Returns K_a (Pa), n_e, e_g, c_k and rms (of log K). ValueError
    when the rows cannot identify the four: fewer than 6, no probe at η > 0.3, or a void
    ratio range under 0.02."""
    from scipy.optimize import least_squares
    if len(rows) < 6:
        raise ValueError(f"stiffness_law: needs >= 6 probes, got {len(rows)}")
    cols = {}
    for k in ("p", "e", "eta", "K"):
        try:
            cols[k] = np.array([r[k] for r in rows], float)
        except (KeyError, TypeError):
            raise ValueError(f"stiffness_law: every probe needs '{k}' (rows of "
                             "datasets.load_probes)") from None
        if not np.all(np.isfinite(cols[k])):
            raise ValueError(f"stiffness_law: '{k}' must be finite in every probe")
    p, e, eta, K = cols["p"], cols["e"], cols["eta"], cols["K"]
    if not (np.all(p > 0) and np.all(e > 0)):
        raise ValueError("stiffness_law: p (Pa) and e must be > 0 in every probe")
    if not np.all(K > 0):
        raise ValueError("stiffness_law: every probe's K must be > 0 (a probe that unloads?)")
    if not np.max(np.abs(eta)) > 0.3:
        raise ValueError("stiffness_law: c_k needs probes under a deviatoric stress (|eta| > "
                         f"0.3), the largest here is {np.max(np.abs(eta)):.3g}")
    if not np.ptp(e) >= 0.02:
        raise ValueError("stiffness_law: e_g needs probes over a void-ratio range >= 0.02, "
                         f"got {np.ptp(e):.3g} (add a dilating TC or a second density)")
    emax = float(e.max())

    def res(x):
        return np.log(stiffness_K(dict(zip(("K_a", "n_e", "e_g", "c_k"),
                                           (np.exp(x[0]), *x[1:]))), p, e, eta) / K)
    x0 = [np.log(np.median(K)) + 1.0, 0.1, emax + 0.5, 0.2]
    r = least_squares(res, x0, bounds=([-np.inf, 0.0, emax + 0.01, 0.0],
                                       [np.inf, 0.95, 10.0, 10.0]),
                      xtol=1e-14, ftol=1e-14, gtol=1e-14)
    lKa, n, eg, ck = r.x
    return dict(K_a=float(np.exp(lKa)), n_e=float(n), e_g=float(eg), c_k=float(ck),
                rms=float(np.sqrt(np.mean(r.fun ** 2))), n_probes=len(rows))


def dm_simulator(n_steps: int = N_STEPS, refine: int = 0):
    """simulate(params, exp) of the Dafalias–Manzari model from the DEM's initial stress
    and void ratio."""
    return driver_simulator(_dm_build, n_steps=n_steps, initial=_initial_sand, refine=refine)


def dm_constants(iso: Experiment, tc: Experiment, te: Experiment = None, csl=None,
                 measured_exponent: bool = False, elastic: dict = None) -> dict:
    """The Dafalias–Manzari constants the DEM measures directly: M from TC's critical
    state, c = M_e/M_c from TE's (the Lode parameter: without a TE it cannot be identified
    and ValueError says so), the CSL (``csl``: a ``constitutive.csl.PowerCSL``, e.g. fitted
    to the critical states of several calibration TCs), G0 from the small-strain shear
    modulus of ``small_strain_moduli`` through G = G0 p_a (2.97 − e)²/(1 + e) √(p/p_a)
    (Dafalias & Manzari 2004 eq. 16) and ν from the same K and G. ``measured_exponent``:
    the exponent n_e of that law is the DEM's (:func:`elastic_exponent` on ISO) instead of
    the paper's 1/2. ``elastic``: n_e, e_g and c_k of :func:`stiffness_law` (the DEM's
    stiffness probes) instead, G0 through G = G0 p_a (e_g − e)²/(1 + e) (p/p_a)^n_e at the
    start of the TC (η ≈ 0 there)."""
    from grainlaw.constitutive.csl import P_ATM
    if te is None:
        raise ValueError("Dafalias-Manzari: the Lode parameter c = M_e/M_c cannot be "
                         "identified without an extension test (give a TE experiment)")
    if csl is None:
        raise ValueError("Dafalias-Manzari: give the CSL (csl=PowerCSL(...)) from the "
                         "calibration tests' critical states")
    Mc = critical_state(tc)["eta"]
    Me = critical_state(te)["eta"]
    mod = small_strain_moduli(iso, tc)
    e0, p0 = mod["e0"], mod["p0"]
    if elastic is not None:
        n_e, e_g, c_k = elastic["n_e"], elastic["e_g"], elastic["c_k"]
        measured_exponent = True
    else:
        n_e = elastic_exponent(iso)["n_e"] if measured_exponent else 0.5
        e_g, c_k = 2.97, 0.0
    G0 = mod["G"] / (P_ATM * (e_g - e0) ** 2 / (1 + e0) * (p0 / P_ATM) ** n_e)
    out = dict(M=Mc, c=min(Me / Mc, 1.0), G0=G0, nu=min(max(mod["nu"], 0.0), 0.45),
               lam_c=csl.lam, e_c0=csl.Gamma, xi=csl.xi, p0=p0, **DM_FIXED)
    if measured_exponent:
        # no calibration path reverses the dilatancy, so nothing identifies the
        # fabric-dilatancy term: off (Toyoura's z_max = 4 makes a dense DEM sample
        # contract so much on unloading that the drained TCUR cannot unload, status 5)
        out.update(n_e=n_e, z_max=0.0)
    if elastic is not None:
        out.update(e_g=e_g, c_k=c_k)
    return out


def calibrate_dm(cal, fixed: dict, max_nfev: int = 200, n_steps: int = N_STEPS,
                 free: dict = None) -> FitResult:
    """Fit h0, n_b, A0, n_d of Dafalias–Manzari (``free``: name → (start, min, max),
    default ``DM_FREE``) to η and ε_v of the calibration curves ``cal`` (the isotropic and
    TE paths enter through ``fixed``, see :func:`dm_constants`)."""
    pars = lmfit.Parameters()
    for k, v in fixed.items():
        pars.add(k, value=v, vary=False)
    for k, (v, lo, hi) in (free or DM_FREE).items():
        pars.add(k, value=v, min=lo, max=hi)
    return fit_curves(list(cal), dm_simulator(n_steps), pars, columns=("eta", "ev"), x="ea",
                      ci="stderr", name="Dafalias-Manzari", max_nfev=max_nfev)


#: the calibration set of each model (issue 25 item 3): the smallest that identifies it
CALIBRATION_SETS = {"MCC": ("ISO", "TC"), "S": ("ISO", "TC"), "DM": ("ISO", "TC", "TE"),
                    "DMX": ("ISO", "TC", "TE"), "DMXP": ("ISO", "TC", "TE"),
                    "DMXE": ("ISO", "TC", "TE")}
#: what each calibration path identifies, for the report
IDENTIFIES = {
    "MCC": "ISO loading: kappa, lambda (p-e_v); TC: M (critical state), nu, OCR (eta, e_v); "
           "M_e from M through one friction angle (no TE: the Lode ratio is not fitted)",
    "S": "as MCC; k, n of the S surface fixed at the S method of the seed 004 scene "
         "(contact networks, docs/calibration.md), not fitted",
    "DM": "ISO: K (nu with G); TC: M, G0 (small-strain), h0, n_b, A0, n_d (eta, e_v); "
          "TE: c = M_e/M_c (the Lode parameter needs an extension test); "
          "CSL: the TC critical states of all four scenes",
    "DMX": "as DM, and ISO: n_e (G, K ∝ p^n_e, the DEM's pressure dependence, measured); "
           "TE curve (eta, e_v) with TC: c_nb (the Lode dependence of the peak, fitted); "
           "z_max = 0 (no calibration path reverses the dilatancy)",
    "DMXP": "as DMX, and n_p (A_d ∝ (p/p_a)^-n_p): h0, n_b, A0, n_d, c_nb, n_p shared by "
            "the two pressures of one density, fitted to ISO + TC + TE of both (the "
            "other pressure's paths are calibration paths too)",
    "DMXE": "as DMXP, with the DEM's elasticity from stiffness probes along the ISO and "
            "TC of every scene (one law for the material, like the CSL: n_e, e_g, c_k of "
            "stiffness_law, K ∝ p^n_e (e_g - e)²/(1 + e)/(1 + c_k eta²)) in place of ISO's "
            "n_e and Hardin's e_g = 2.97",
}
#: S-surface shape measured by the S method on this scene (docs/calibration.md, seed 004
#: scene, N = 1000, dense, 100 kPa: k = 1.68 [1.50, 1.95], n = 0.46 [0.40, 0.54])
S_SHAPE = dict(k=1.68, n=0.46)


def csl_from(tcs) -> "object":
    """Li–Wang CSL (ξ = 0.7) through the critical states of several TC experiments
    (ValueError when fewer than two distinct mean stresses: λ_c is then not identified)."""
    from grainlaw.constitutive.csl import PowerCSL
    cs = [critical_state(t) for t in tcs]
    p = np.array([c["p"] for c in cs])
    if len(cs) < 2 or np.ptp(p) < 0.05 * p.mean():
        raise ValueError("CSL: lambda_c needs critical states at two or more mean stresses "
                         f"(got p = {np.round(p / 1e3, 1).tolist()} kPa)")
    e = np.array([c["e"] for c in cs])
    if len(cs) == 2:  # two states, two unknowns: the line through them
        x = (p / PowerCSL.__dataclass_fields__["p_a"].default) ** 0.7
        lam = (e[0] - e[1]) / (x[1] - x[0])
        if not lam > 0:
            raise ValueError(f"CSL: the two critical states give lambda_c = {lam:.4g} <= 0 "
                             f"(e_c must fall with p; got e = {np.round(e, 4).tolist()})")
        return PowerCSL(float(e[0] + lam * x[0]), float(lam), 0.7)
    from .fits import fit_csl
    fr = fit_csl(p, e, "power", xi=0.7, name="TC critical states")
    return PowerCSL(float(fr.params["Gamma"]), float(fr.params["lam"]), 0.7)


def fit_model(name: str, exps: dict, *, csl=None, max_nfev: int = 200, n_steps: int = N_STEPS,
              known=None, sibling=None, probes=None):
    """Calibrate model ``name`` (one of ``CALIBRATION_SETS``) on its calibration paths
    taken from ``exps`` (path name → Experiment of one scene). Returns (params, info) with
    the simulate seam in info["simulate"]. ``known``: {"params": ...} of an earlier fit
    of the same data (a cache): only the seam is rebuilt. ``sibling``: (scene name, its
    experiments) of the same density at the other pressure, for DMXP and DMXE (ValueError
    without). ``probes``: for DMXE, the stiffness-probe rows (``datasets.load_probes``) of
    the ISO and TC paths, from which :func:`stiffness_law` takes the elasticity."""
    from .relations import phi_from_M, M_from_phi
    need = CALIBRATION_SETS[name]
    miss = [p for p in need if p not in exps]
    if miss:
        raise ValueError(f"{name}: calibration set {need} incomplete, missing {miss}"
                         + (" (the Lode parameter c needs the TE test)" if "TE" in miss else ""))
    if name in ("DMXP", "DMXE") and sibling is None:
        raise ValueError(f"{name}: give the other pressure of the same density (sibling=): "
                         "n_p, the pressure dependence of the dilatancy, needs two")
    if name == "DMXE" and not probes:
        raise ValueError("DMXE: give the stiffness probes (probes=, rows of "
                         "datasets.load_probes) of ISO and TC: its elasticity is measured "
                         "by them")
    iso, tc = first_segment(exps["ISO"]), exps["TC"]
    if name in ("MCC", "S"):
        M = critical_state(tc)["eta"]
        Me = M_from_phi(phi_from_M(M, "compression"), "extension")
        fixed = dict(M=M, Me=Me, **(S_SHAPE if name == "S" else {}))
        fr = None if known else calibrate(name, [iso, tc], max_nfev=max_nfev, **fixed)
        par = dict(known["params"]) if known else dict(fr.params)
        sim = _sim(name, n_steps=n_steps, dim=3, refine=2)
        n_params = 5 + (2 if name == "S" else 0)
        builder = lambda p, _n=name: build_model(_n, p)
    elif name in ("DMXP", "DMXE"):
        sname, sexps = sibling
        miss = [p for p in need if p not in sexps]
        if miss:
            raise ValueError(f"{name}: the sibling scene {sname!r} lacks {miss}")
        law = stiffness_law(probes) if name == "DMXE" else None
        here = dm_constants(iso, tc, exps.get("TE"), csl, measured_exponent=True, elastic=law)
        there = dm_constants(first_segment(sexps["ISO"]), sexps["TC"], sexps["TE"], csl,
                             measured_exponent=True, elastic=law)
        fixed = here
        free = DMXP_FREE
        if law is not None:
            # b0 = G0 h0 ...: G0 carries Hardin's function, so h0 starts where the same
            # hardening was with e_g = 2.97
            e0 = float(tc.column("e")[0])
            v, lo, hi = DMXP_FREE["h0"]
            free = dict(DMXP_FREE, h0=(v * ((law["e_g"] - e0) / (2.97 - e0)) ** 2, lo, hi))
        fr = None if known else calibrate_dmxp(
            {"here": [tc, exps["TE"]], "there": [sexps["TC"], sexps["TE"]]},
            {"here": here, "there": there}, max_nfev=max_nfev, n_steps=n_steps, free=free,
            name=name)
        # one joint fit per density: the cache entry of the sibling's (same key) holds the
        # shared parameters; the constants are this scene's own
        src = known["params"] if known else fr.params
        par = dict(here, **{k: float(src[k]) for k in DMXP_FREE})
        sim = dm_simulator(n_steps, refine=2)
        n_params = 18 + (2 if law is not None else 0)
        builder = _dm_build
    elif name in ("DM", "DMX"):
        x = name == "DMX"
        fixed = dm_constants(iso, tc, exps.get("TE"), csl, measured_exponent=x)
        cal = [tc, exps["TE"]] if x else [tc]
        fr = None if known else calibrate_dm(cal, fixed, max_nfev=max_nfev, n_steps=n_steps,
                                             free=DMX_FREE if x else DM_FREE)
        par = dict(known["params"]) if known else dict(fr.params)
        sim = dm_simulator(n_steps, refine=2)
        n_params = 17 if x else 15
        builder = _dm_build
    elif name in STATE_MODELS:
        fixed = state_constants(name, iso, tc, csl)
        # Nor-Sand has no plastic compaction on the isotropic axis: its ISO tells nu only
        cal = [tc] if name == "NorSand" else [iso, tc]
        fr = None if known else calibrate_state(name, cal, fixed, max_nfev=max_nfev,
                                                n_steps=n_steps)
        par = dict(known["params"]) if known else dict(fr.params)
        build, initial, free, _ = STATE_MODELS[name]
        sim = state_simulator(name, n_steps, refine=2)
        builder = build
        n_params = len(fixed) + len(free) - 1  # p_ref is the CSL's unit, not a parameter
    else:
        raise ValueError(f"model must be one of {', '.join(CALIBRATION_SETS)}, got {name!r}")
    par = {k: float(v) for k, v in par.items() if k not in ("lkappa", "ldlam")}
    return par, dict(simulate=sim, fit=fr, n_params=n_params, build=builder, calibrated_on=list(need),
                     fixed={k: float(v) for k, v in fixed.items()}, identifies=IDENTIFIES[name])


def unidentified(fr: FitResult, rel: float = 1.0) -> dict:
    """The fitted parameters a calibration did not identify, each with the reason: "at
    bound" (the optimum sits on the search range's edge, within 0.1 % of it), "no stderr"
    (the covariance is singular there) or "stderr > value" (relative error above ``rel``)."""
    raw = getattr(fr, "raw", None)
    out = {}
    if raw is None or not hasattr(raw, "params"):
        return out
    for k, p in raw.params.items():
        if not p.vary:
            continue
        lo, hi = p.min, p.max
        span = (hi - lo) if np.isfinite(lo) and np.isfinite(hi) else abs(p.value) or 1.0
        se = fr.stderr.get(k)
        if (np.isfinite(lo) and p.value - lo <= 1e-3 * span) or \
                (np.isfinite(hi) and hi - p.value <= 1e-3 * span):
            out[k] = "at bound"
        elif se is None or not np.isfinite(se):
            out[k] = "no stderr"
        elif abs(se) > rel * abs(p.value):
            out[k] = "stderr > value"
    return out


def _fit_key(m, exps, csl, max_nfev, n_steps, sibling=None, probes=None):
    import hashlib
    scheme = "|richardson" if m in STATE_MODELS else ""     # a fit of another integration
    h = hashlib.sha1(f"{m}|{max_nfev}|{n_steps}|{csl}{scheme}".encode())
    if probes:
        h.update(repr(sorted((r["path"], r["seed"], r["level"], round(r["K"], 3))
                             for r in probes)).encode())
    parts = []
    for e in (exps,) + ((sibling,) if sibling is not None else ()):
        g = hashlib.sha1()
        for p in CALIBRATION_SETS[m]:
            if p in e:
                g.update(np.ascontiguousarray(e[p].column("stress")).tobytes())
        parts.append(g.hexdigest())
    for d in sorted(parts):  # a joint fit has one key whichever scene asks
        h.update(d.encode())
    return h.hexdigest()[:16]


def virtual_lab_table(data: dict, models=("MCC", "S", "DM"), *, max_nfev: int = 200,
                      n_steps: int = N_STEPS, log=None, cache=None, csl_tcs=None,
                      probes=None):
    """The held-out table of issue 25 item 4 over the scenes of ``data`` (scene →
    {path: seed-averaged Experiment}). Each model is calibrated per scene on its
    calibration set and predicts every other path of the scene; the calibration paths are
    scored too (``calibration: true``). The CSL of the state models comes from the TC
    critical states of ``csl_tcs`` (default: every scene's TC in ``data``). ``probes``:
    scene → stiffness-probe rows (``datasets.load_probes``), for DMXE (one elasticity
    law from the ISO and TC probes of every scene given, as the CSL from every TC).
    Returns (table, series): table[model] =
    {n_params, parameters: {scene: {...}}, calibrated_on, paths: {"scene/PATH": errors}},
    series[(model, scene, path)] = the model's series."""
    log = log or (lambda m: None)
    tcs = list(csl_tcs) if csl_tcs is not None else [d["TC"] for d in data.values()
                                                     if "TC" in d]
    try:
        csl = csl_from(tcs)
    except ValueError as exc:
        csl, csl_err = None, str(exc)
    else:
        csl_err = None
    table, series = {}, {}
    import json as _json
    from pathlib import Path as _Path
    store = _json.loads(_Path(cache).read_text()) if cache and _Path(cache).exists() else {}
    for m in models:
        t = dict(n_params=None, parameters={}, calibrated_on=list(CALIBRATION_SETS[m]),
                 identifies=IDENTIFIES[m], paths={}, fit={})
        for sc, exps in data.items():
            import time as _t
            c0 = _t.process_time()
            key = _fit_key(m, exps, csl, max_nfev, n_steps)
            sib = None
            try:
                prb = None
                if m in ("DMXP", "DMXE"):
                    sn = sibling_scene(sc, data)
                    sib = (sn, data[sn])
                    if m == "DMXE":
                        if not probes or sc not in probes or sn not in probes:
                            raise ValueError(f"DMXE: no stiffness probes of {sc} and {sn} "
                                             "(probes=)")
                        # one elasticity for the material, like the CSL: the probes of
                        # every scene's calibration paths, in scene order
                        prb = [r for s_ in sorted(probes) for r in probes[s_]
                               if r["path"] in ("ISO", "TC")]
                    key = _fit_key(m, exps, csl, max_nfev, n_steps, data[sn], prb)
                par, info = fit_model(m, exps, csl=csl, max_nfev=max_nfev, n_steps=n_steps,
                                      known=store.get(key), sibling=sib, probes=prb)
            except ValueError as exc:
                t["fit"][sc] = dict(error=str(exc) + (f"; {csl_err}" if csl_err else ""))
                log(f"{m} {sc}: not calibrated: {exc}")
                continue
            t["n_params"] = info["n_params"]
            t["parameters"][sc] = par
            if key in store:
                t["fit"][sc] = dict(store[key]["fit"], fixed=info["fixed"])
            else:
                fr = info["fit"]
                t["fit"][sc] = dict(success=bool(fr.success), message=fr.message,
                                    cpu_s=_t.process_time() - c0, fixed=info["fixed"],
                                    stderr={k: float(v) for k, v in fr.stderr.items()
                                            if v is not None and np.isfinite(v)},
                                    unidentified=unidentified(fr))
                if t["fit"][sc]["unidentified"]:
                    log(f"{m} {sc}: not identified by {'+'.join(info['calibrated_on'])}: "
                        + ", ".join(f"{k} ({v})" for k, v in
                                    t["fit"][sc]["unidentified"].items()))
                store[key] = dict(params=par, fit=t["fit"][sc])
                if cache:
                    _Path(cache).write_text(_json.dumps(store, indent=1, default=float))
            p0 = float(exps["TC"].column("p")[0]) if "TC" in exps else 1e5
            for pn, e in exps.items():
                s = info["simulate"](par, e)
                series[(m, sc, pn)] = s
                err = path_errors(e, s, p0)
                err["calibration"] = pn in CALIBRATION_SETS[m]
                t["paths"][f"{sc}/{pn}"] = err
            if "TC" in exps and (m, sc, "TC") in series and "cost_s" not in t:
                try:
                    t["cost_s"] = cost_per_update(info["build"](par), series[(m, sc, "TC")])
                except Exception as exc:  # a timing is a report, not a result to fail on
                    t["cost_error"] = repr(exc)
            log(f"{m} {sc}: fitted in {t['fit'][sc]['cpu_s']:.0f} s cpu")
        table[m] = t
    return table, series


#: targets of issue 25 item 4
TARGETS = dict(eta_rms=0.05, ev_rms=0.005, p_rms=0.10)


def worst_heldout(entry: dict, prefix: str = "", errors=tuple(TARGETS)) -> dict:
    """Worst held-out error of a model's table entry over the paths whose key starts with
    ``prefix`` (e.g. "dense"), each error over its target (1 = on target):
    {"score": max ratio, "path": where, "by": which error}; a path the model did not
    follow to the end counts as missed (inf). ``errors``: which of ``TARGETS`` count
    (("eta_rms", "ev_rms") with the undrained paths left out: the drained worst)."""
    worst = dict(score=0.0, path=None, by=None)
    for pn, err in entry["paths"].items():
        if err.get("calibration") or not pn.startswith(prefix):
            continue
        if "p_rms" in err and "p_rms" not in errors:
            continue
        for k, tgt in TARGETS.items():
            if k not in errors:
                continue
            v = err.get(k)
            if v is None:
                continue
            r = float(v) / tgt if np.isfinite(v) else float("inf")
            if err.get("status", 0) and err.get("reached", 1) < 0.999:
                r = max(r, float("inf"))
            if r > worst["score"]:
                worst = dict(score=r, path=pn, by=k)
    return worst


# ----------------------------------------------------------- state-parameter models
def _initial_state_model(OCR_key=None):
    def initial(model, par, exp):
        s = np.asarray(exp.column("stress"))[0]
        sig = np.array([s[0, 0], s[1, 1], s[2, 2], s[0, 1], s[0, 2], s[1, 2]])
        kw = {"OCR": float(par[OCR_key])} if OCR_key else {}
        return model.initial_state(p0=None, e0=float(exp.column("e")[0]), stress=sig, **kw)
    return initial


def _ns_build(par):
    from grainlaw.constitutive.norsand import NorSand
    return NorSand(M_tc=par["M"], chi_i=par["chi_i"], H0=par["H0"], Hy=par["Hy"],
                   I_r=par["I_r"], nu=par["nu"], Gamma=par["Gamma"], lam=par["lam"],
                   xi=par["xi"], p_ref=par["p_ref"], lode=True)


def _casm_build(par):
    from grainlaw.constitutive.casm import SCASM
    return SCASM(k=par["k"], n=par["n"], M_c=par["M"], M_e=par["Me"], psi_ref=par["psi_ref"],
                 kappa=par["kappa"], nu=par["nu"], Gamma=par["Gamma"], lam=par["lam"],
                 xi=par["xi"], p_ref=par["p_ref"])


#: name -> (builder, initial, DEM-measured keys, free parameters (start, min, max), OCR key)
STATE_MODELS = {
    "NorSand": (_ns_build, _initial_state_model("OCR"),
                dict(chi_i=(3.0, 0.1, 15.0), H0=(100.0, 5.0, 3000.0), OCR=(1.2, 1.0, 20.0)),
                "OCR"),
    "CASM": (_casm_build, _initial_state_model(None),
             dict(psi_ref=(0.1, 0.005, 0.9), lkappa=(-2.5, -5.0, -1.0), nu=(0.15, 0.0, 0.45)),
             None),
}
CALIBRATION_SETS.update(NorSand=("ISO", "TC"), CASM=("ISO", "TC"))
IDENTIFIES.update(
    NorSand="ISO: nu (with G); TC: M_tc, I_r = G/p0 (small strain), chi_i, H0, OCR (eta, e_v); "
            "CSL: the TC critical states of all four scenes; Lode dependence of Jefferies & "
            "Shuttle (no parameter, no TE); Hy = 0",
    CASM="ISO: kappa (p-e_v); TC: M_c, psi_ref, nu (eta, e_v); k, n as the S model; "
         "M_e from M_c through one friction angle; CSL as Nor-Sand")


def state_constants(name, iso, tc, csl) -> dict:
    """The constants of Nor-Sand / S/CASM measured on the DEM (see ``IDENTIFIES``)."""
    from .relations import phi_from_M, M_from_phi
    if csl is None:
        raise ValueError(f"{name}: the CSL (Gamma, lam) is not identified: give TC "
                         "critical states at two or more mean stresses")
    M = critical_state(tc)["eta"]
    mod = small_strain_moduli(iso, tc)
    out = dict(M=M, Gamma=csl.Gamma, lam=csl.lam, xi=csl.xi, p_ref=csl.p_a)
    if name == "NorSand":
        out.update(I_r=mod["G"] / mod["p0"], nu=min(max(mod["nu"], 0.0), 0.45), Hy=0.0)
    else:
        out.update(S_SHAPE, Me=M_from_phi(phi_from_M(M, "compression"), "extension"))
    return out


def state_simulator(name: str, n_steps: int = N_STEPS, refine: int = 0):
    """simulate(params, exp) of a state-parameter model (``STATE_MODELS``) from the DEM's
    initial state. Their returns are first order in the increment: the driver's runs are
    Richardson-extrapolated (``constitutive.run_path``), which brings their error to the
    other models' at the same increments (the fits' cache key says so, ``_fit_key``)."""
    build, initial, _, _ = STATE_MODELS[name]
    return driver_simulator(build, n_steps=n_steps, initial=initial, refine=refine,
                            extrapolate=True)


def calibrate_state(name, cal, fixed, max_nfev=200, n_steps=N_STEPS) -> FitResult:
    build, initial, free, _ = STATE_MODELS[name]
    pars = lmfit.Parameters()
    for k, v in fixed.items():
        pars.add(k, value=v, vary=False)
    for k, (v, lo, hi) in free.items():
        pars.add(k, value=v, min=lo, max=hi)
    if "lkappa" in free:
        pars.add("kappa", expr="10**lkappa")
    cols = {e.name: CAL_COLUMNS.get(e.name, ("eta", "ev")) for e in cal}
    xs = {e.name: CAL_X.get(e.name, "ea") for e in cal}
    return fit_curves(list(cal), state_simulator(name, n_steps), pars, columns=cols, x=xs,
                      ci="stderr", name=name, max_nfev=max_nfev)


def cost_per_update(model, series: dict, row=None, n: int = 20000, repeat: int = 3) -> float:
    """CPU seconds per plastic material-point update (tangent included) of ``model`` at a
    state of a driver ``series`` (default: the row at 5 % of its axial-strain range), on
    ``n`` copies through ``constitutive.update_batch`` with one thread: the minimum over
    ``repeat`` timings (``time.process_time``; the machine is shared)."""
    import time as _t
    import numba
    from grainlaw.constitutive.model import update_batch
    ea = np.abs(np.asarray(series["ea"]))
    i = int(np.argmax(ea >= 0.05 * ea.max())) if row is None else int(row)
    s = np.asarray(series["stress"])[i]
    sig = np.array([s[0, 0], s[1, 1], s[2, 2], s[0, 1], s[0, 2], s[1, 2]])
    S = np.tile(sig, (n, 1))
    V = np.tile(np.asarray(series["statev"])[i], (n, 1))
    d = np.tile(np.array([-0.5e-4, -0.5e-4, 1e-4, 0, 0, 0]), (n, 1))
    th = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        update_batch(S[:10], V[:10], d[:10], model, convention="soil", check=False)
        best = np.inf
        for _ in range(repeat):
            t = _t.process_time()
            update_batch(S, V, d, model, convention="soil", check=False)
            best = min(best, _t.process_time() - t)
    finally:
        numba.set_num_threads(th)
    return best / n


def first_yield_ratio(M: float, OCR: float, direction: str) -> float:
    """Stress ratio η = q/p at which a drained triaxial path at constant radial stress,
    from an isotropic state p0 inside a modified Cam-clay ellipse
    q² = M² p (p_x − p) with p_x = OCR · p0, first reaches the surface (the elastic
    range does not depend on the elastic constants on these paths: q = 3 |p − p0|).
    ``direction`` "compression" (p rises: TC) or "extension" (p falls: TE/AE). Where
    the path meets the surface on its dry side (p < p_x/2) the model softens from there
    and this is its peak η; on the wet side it hardens to M: the peak is max(this, M).
    From 9 (p − p0)² = M² p (p_x − p): (9 + M²) p² − (18 + M² OCR) p0 p + 9 p0² = 0."""
    if not (M > 0 and OCR >= 1):
        raise ValueError(f"M must be > 0 and OCR >= 1, got M = {M!r}, OCR = {OCR!r}")
    a, b, c = 9 + M * M, -(18 + M * M * OCR), 9.0
    r = math.sqrt(b * b - 4 * a * c)
    if direction == "compression":
        p = (-b + r) / (2 * a)
    elif direction == "extension":
        p = (-b - r) / (2 * a)
    else:
        raise ValueError(f"direction must be 'compression' or 'extension', got {direction!r}")
    return 3 * abs(p - 1.0) / p
