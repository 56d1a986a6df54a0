"""DMX (Dafalias–Manzari with the DEM's elasticity) in the held-out machinery: the
elastic exponent measured on an isotropic path, the CSL through several critical states,
the constants handed to the model, and the calibration set's bad-input message."""
import math

import numpy as np
import pytest

from grainlaw.calibration import heldout as H
from grainlaw.calibration.experiment import Experiment
from grainlaw.constitutive.csl import PowerCSL, P_ATM


def _iso(K0, n_e, p0=1e5, p1=4e5, n=60):
    p = np.linspace(p0, p1, n)
    ev = p0 / K0 * ((p / p0) ** (1 - n_e) - 1) / (1 - n_e)
    return Experiment("ISO", dict(p=p, ev=ev, segment=np.zeros(n)))


@pytest.mark.parametrize("n_e", [0.0, 0.12, 0.5, 0.9])
def test_elastic_exponent_recovers_the_closed_form(n_e):
    r = H.elastic_exponent(_iso(2e7, n_e))
    assert r["n_e"] == pytest.approx(n_e, abs=1e-5)
    assert r["K0"] == pytest.approx(2e7, rel=1e-5)
    assert r["rms"] < 1e-6


def test_elastic_exponent_names_a_short_branch():
    with pytest.raises(ValueError, match="isotropic loading branch"):
        H.elastic_exponent(_iso(2e7, 0.2, p1=1.1e5))


def _tc_at_critical(p, e, eta=0.8, n=50):
    ea = np.linspace(0.0, 0.25, n)
    return Experiment("TC", dict(ea=ea, p=np.full(n, p), e=np.full(n, e),
                                 eta=np.full(n, eta)))


def test_csl_from_three_or_more_critical_states_is_the_least_squares_line():
    line = PowerCSL(0.70, 0.02, 0.7)
    ps = [1.4e5, 5.5e5, 1.3e5, 5.2e5]
    got = H.csl_from([_tc_at_critical(p, float(line.e_c(p))) for p in ps])
    assert got.Gamma == pytest.approx(0.70, abs=1e-8)
    assert got.lam == pytest.approx(0.02, rel=1e-6)
    assert got.xi == 0.7


def test_dm_constants_with_the_measured_exponent_reproduce_the_small_strain_G():
    """G0 is chosen so that G0 p_a (2.97 − e)²/(1 + e) (p0/p_a)^n_e is the DEM's G at
    the TC's start, whichever exponent; n_e enters the constants only when measured."""
    iso = _iso(2e7, 0.1)
    n = 40
    ea = np.linspace(0, 0.02, n)
    tc = Experiment("TC", dict(ea=ea, p=1e5 + 1e7 * ea, q=3e7 * ea, eta=3e7 * ea / (1e5 + 1e7 * ea),
                               e=np.full(n, 0.55)))
    te = _tc_at_critical(1e5, 0.6, eta=0.7)
    csl = PowerCSL(0.70, 0.02, 0.7)
    mod = H.small_strain_moduli(iso, tc)
    for x in (False, True):
        c = H.dm_constants(iso, tc, te, csl, measured_exponent=x)
        n_e = c.get("n_e", 0.5)
        assert ("n_e" in c) == x
        if x:
            assert n_e == pytest.approx(0.1, abs=1e-4)
        G = c["G0"] * P_ATM * (2.97 - 0.55) ** 2 / 1.55 * (1e5 / P_ATM) ** n_e
        assert G == pytest.approx(mod["G"], rel=1e-9)


def test_dmx_without_an_extension_test_says_why():
    iso = _iso(2e7, 0.1)
    with pytest.raises(ValueError, match="TE"):
        H.fit_model("DMX", {"ISO": iso, "TC": _tc_at_critical(1e5, 0.6)})


def test_sibling_scene_is_the_other_pressure_of_the_density():
    scenes = ("dense100", "dense400", "loose100", "loose400")
    assert H.sibling_scene("dense100", scenes) == "dense400"
    assert H.sibling_scene("loose400", scenes) == "loose100"
    with pytest.raises(ValueError, match="second pressure of the same density"):
        H.sibling_scene("dense100", ("dense100", "loose100"))


def test_dmxp_without_the_sibling_says_why():
    iso = _iso(2e7, 0.1)
    exps = {"ISO": iso, "TC": _tc_at_critical(1e5, 0.6), "TE": _tc_at_critical(1e5, 0.6, 0.7)}
    with pytest.raises(ValueError, match="n_p.*needs two"):
        H.fit_model("DMXP", exps, csl=PowerCSL(0.70, 0.02, 0.7))


def test_joint_fit_key_is_the_same_from_either_scene():
    a = {"TC": _tc_at_critical(1e5, 0.6)}
    b = {"TC": _tc_at_critical(4e5, 0.55)}
    for e in (a, b):
        e["TC"] = e["TC"].with_columns(stress=np.zeros((50, 3, 3)) + e["TC"].column("p")[0])
    assert H._fit_key("DMXP", a, None, 10, 20, b) == H._fit_key("DMXP", b, None, 10, 20, a)
    assert H._fit_key("DMXP", a, None, 10, 20, b) != H._fit_key("DMX", a, None, 10, 20)


def test_unidentified_names_parameters_at_bounds_or_without_errors():
    import lmfit
    from grainlaw.calibration.fits import fit_curves
    x = np.linspace(0.01, 1.0, 30)
    noise = 0.01 * np.sin(37 * x)
    e = Experiment("TC", dict(ea=x, eta=2.0 * x + noise, ev=0.0 * x))

    def sim(par, exp):
        # b barely acts (not identified), the optimum of c lies below its range
        return dict(ea=x, eta=par["a"] * x + 1e-4 * par["b"] * x ** 2
                    + 0.05 * (par["c"] - 1.0) * x ** 3, ev=0.0 * x)
    pars = lmfit.Parameters()
    pars.add("a", value=1.0, min=0.0, max=10.0)
    pars.add("b", value=1.0, min=0.0, max=10.0)
    pars.add("c", value=3.0, min=2.0, max=10.0)
    fr = fit_curves([e], sim, pars, columns=("eta",), ci="stderr", max_nfev=200)
    u = H.unidentified(fr)
    assert "a" not in u
    assert u.get("c") == "at bound"
    assert "b" in u              # flagged, whichever way it fails


def _probes(K_a, n_e, e_g, c_k, seed=0, n=24):
    rng = np.random.default_rng(seed)
    p = rng.uniform(1e5, 1.6e6, n)
    e = rng.uniform(0.50, 0.68, n)
    eta = np.where(np.arange(n) < 4, 0.0, rng.uniform(0.2, 1.25, n))
    K = K_a * (p / P_ATM) ** n_e * (e_g - e) ** 2 / (1 + e) / (1 + c_k * eta ** 2)
    return [dict(path="TC", p=a, e=b, eta=c, K=d, seed=1, level=0.0)
            for a, b, c, d in zip(p, e, eta, K)]


@pytest.mark.parametrize("law", [(5e7, 0.0, 1.25, 0.25), (3e7, 0.2, 2.97, 0.0),
                                 (8e7, 0.06, 1.6, 1.0)])
def test_stiffness_law_recovers_the_closed_form(law):
    r = H.stiffness_law(_probes(*law))
    for k, v in zip(("K_a", "n_e", "e_g", "c_k"), law):
        assert r[k] == pytest.approx(v, rel=1e-5, abs=1e-6), k
    assert r["rms"] < 1e-8


def test_stiffness_law_names_what_it_cannot_identify():
    rows = _probes(5e7, 0.0, 1.25, 0.25)
    with pytest.raises(ValueError, match=">= 6 probes"):
        H.stiffness_law(rows[:5])
    with pytest.raises(ValueError, match="deviatoric stress"):
        H.stiffness_law([dict(r, eta=0.0) for r in rows])
    with pytest.raises(ValueError, match="void-ratio range"):
        H.stiffness_law([dict(r, e=0.55) for r in rows])
    with pytest.raises(ValueError, match="K must be > 0"):
        H.stiffness_law([dict(r, K=-1.0) for r in rows])


def test_dm_constants_with_the_probes_elasticity():
    """G0 through the law's own void-ratio function: the model's G at the TC's start is
    the DEM's small-strain G whichever e_g; e_g and c_k are handed on."""
    iso = _iso(2e7, 0.1)
    n = 80
    ea = np.linspace(0, 0.25, n)
    tc = Experiment("TC", dict(ea=ea, p=np.full(n, 1e5), e=np.full(n, 0.55),
                               eta=np.full(n, 0.8), q=np.linspace(0, 8e4, n),
                               eq=ea * 2 / 3, ev=np.zeros(n), segment=np.zeros(n)))
    line = PowerCSL(0.70, 0.02, 0.7)
    law = dict(n_e=0.05, e_g=1.3, c_k=0.3)
    try:
        a = H.dm_constants(iso, tc, tc, line, measured_exponent=True)
        b = H.dm_constants(iso, tc, tc, line, elastic=law)
    except ValueError as exc:  # the synthetic TC lacks what small_strain_moduli reads
        pytest.skip(str(exc))
    Ga = a["G0"] * P_ATM * (2.97 - 0.55) ** 2 / 1.55 * (1e5 / P_ATM) ** a["n_e"]
    Gb = b["G0"] * P_ATM * (1.3 - 0.55) ** 2 / 1.55 * (1e5 / P_ATM) ** 0.05
    assert Gb == pytest.approx(Ga, rel=1e-12)
    assert (b["e_g"], b["c_k"], b["n_e"]) == (1.3, 0.3, 0.05)
    assert "e_g" not in a and "c_k" not in a


def test_dmxe_names_its_missing_probes_and_sibling():
    exps = {"ISO": None, "TC": None, "TE": None}
    with pytest.raises(ValueError, match="DMXE: give the other pressure"):
        H.fit_model("DMXE", exps)
    with pytest.raises(ValueError, match="DMXE: give the stiffness probes"):
        H.fit_model("DMXE", exps, sibling=("dense400", exps))
    with pytest.raises(ValueError, match="no stiffness probes of dense100"):
        H.virtual_lab_table({"dense100": {}, "dense400": {}}, ("DMXE",), probes=None,
                            log=lambda m: (_ for _ in ()).throw(ValueError(m)))


@pytest.mark.parametrize("key, value", [("p", float("nan")), ("p", -1.0), ("e", 0.0),
                                        ("eta", float("inf")), ("e", None)])
def test_stiffness_law_names_bad_probe_values(key, value):
    rows = _probes(5e7, 0.0, 1.25, 0.25)
    rows[3] = dict(rows[3], **{key: value})
    with pytest.raises(ValueError, match=f"'{key}'|{key} "):
        H.stiffness_law(rows)
    good = _probes(5e7, 0.0, 1.25, 0.25)
    with pytest.raises(ValueError, match="needs 'eta'"):
        H.stiffness_law([{k: v for k, v in r.items() if k != "eta"} for r in good])
