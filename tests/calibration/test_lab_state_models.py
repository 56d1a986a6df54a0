"""The state-parameter models in the calibration tool (issue 26): Nor-Sand and S/CASM
registered as ``norsand`` and ``casm`` -- their parameter names, the CSL from the end
states, a reduced fit of the shipped example programme, the export refusal naming the
models that have an OpenSees card; round trips from known parameters (slow) and the
three commands end to end (slow)."""
import json
from pathlib import Path

import numpy as np
import pytest

from grainlaw.calibration import lab
from grainlaw.cli import main
from test_lab_roundtrip import _inside

EXAMPLE = Path(lab.__file__).resolve().parents[1] / "examples" / "lab_programme" / "programme.toml"

TRUE = {
    "norsand": dict(lab.MODELS["norsand"].defaults, M_tc=1.25, chi_i=3.5, H0=150.0,
                    I_r=250.0, Gamma=0.90, lam=0.018),
    "casm": dict(lab.MODELS["casm"].defaults, M_c=1.25, psi_ref=0.12, kappa=0.006,
                 nu=0.25, Gamma=0.90, lam=0.02),
}
# dense to critical: psi0 = -0.12 / -0.06 / +0.01 (Nor-Sand), -0.09 / -0.03 / +0.02 (CASM)
TESTS = {
    "norsand": [dict(id="D1", kind="drained_tc", p0=100, e0=0.70, strain=0.25),
                dict(id="D2", kind="drained_tc", p0=200, e0=0.75, strain=0.25),
                dict(id="D3", kind="drained_tc", p0=400, e0=0.80, strain=0.25)],
    "casm": [dict(id="D1", kind="drained_tc", p0=100, e0=0.72, strain=0.25),
             dict(id="D2", kind="drained_tc", p0=200, e0=0.76, strain=0.25),
             dict(id="D3", kind="drained_tc", p0=400, e0=0.80, strain=0.25)],
}


def test_registered_with_the_python_api_names():
    from grainlaw.constitutive import NorSand, SCASM
    ns, cs = lab.MODELS["norsand"], lab.MODELS["casm"]
    assert set(ns.defaults) == set(NorSand.BOUNDS)
    assert set(cs.defaults) == set(SCASM.BOUNDS)
    assert isinstance(ns.build(dict(ns.defaults)), NorSand)
    m = cs.build(dict(cs.defaults))
    assert isinstance(m, SCASM) and m.M_e == m.M_c          # M_e = 0: equal to M_c
    assert cs.build(dict(cs.defaults, M_e=1.0)).M_e == 1.0
    for spec in (ns, cs):
        assert set(spec.free) <= set(spec.defaults) and spec.csl == "linear"
        assert {spec.csl_names[k] for k in ("Gamma", "lam", "xi", "p_ref")} == \
            {"Gamma", "lam", "xi", "p_ref"}
    # --fix stresses in the programme's unit, names checked against the model's
    fixv, fr = lab._parse_overrides(ns, {"p_ref": 1.0, "chi_i": 3.0}, None, 1e3)
    assert fixv == {"p_ref": 1e3, "chi_i": 3.0} and "chi_i" not in fr
    with pytest.raises(ValueError, match="'M' unknown for model 'norsand'.*M_tc"):
        lab._parse_overrides(ns, {"M": 1.2}, None, 1e3)
    with pytest.raises(ValueError, match="'M_tc' unknown for model 'casm'.*M_c"):
        lab._parse_overrides(cs, None, ["M_tc"], 1e3)


def test_csl_from_end_states_in_the_models_form():
    """The end-state CSL is the model's own: Γ at its p_ref (linear at ξ = 0) and Li &
    Wang's power law at ξ > 0, so the fitted line is the one the model uses."""
    from grainlaw.constitutive.csl import LinearCSL, PowerCSL
    p = np.array([100e3, 200e3, 400e3])
    spec = lab.MODELS["norsand"]
    for xi, line in ((0.0, LinearCSL(0.9, 0.02, "e", 1e3)), (0.7, PowerCSL(0.93, 0.02, 0.7, 1e3))):
        exps = [lab.Experiment(f"D{i}", dict(ea=np.linspace(0, 0.2, 20), ev=np.zeros(20),
                                             p=np.full(20, pp), q=np.full(20, 1.25 * pp),
                                             e=np.full(20, float(line.e_c(pp))),
                                             eta=np.full(20, 1.25)),
                               None, dict(kind="drained_tc", p0=pp, e0=0.8))
                for i, pp in enumerate(p)]
        es = lab.fit_end_states(spec, exps, xi=xi, p_ref=1e3)
        assert es["M"]["M"] == pytest.approx(1.25, rel=1e-9)
        c = es["csl"]
        assert c["Gamma"] == pytest.approx(line.Gamma, abs=1e-6)
        assert c["lam"] == pytest.approx(line.lam, rel=1e-5)


@pytest.mark.parametrize("model,free", [("norsand", ("M_tc", "Gamma", "lam", "H0")),
                                        ("casm", ("M_c", "Gamma", "lam", "psi_ref"))])
def test_reduced_fit_of_the_example_programme(model, free):
    """The shipped example (sand data made by the Dafalias-Manzari model) at reduced
    size: the drained tests, four free parameters, 60 increments. M and the CSL start
    from the end states (D3 did not end critical, so they are refined); the state models
    fit it (converged, intervals inside the physical bounds, around the values) and
    predict the undrained test."""
    exps = lab.load_programme(EXAMPLE)
    fit = lab.fit_programme(exps, model, tests=["D1", "D2", "D3"], free=free, n_steps=60,
                            progress=lambda s: None)
    assert fit.converged, fit.message
    assert set(fit.ci95) == set(free) and not fit.flags
    for k in free:
        lo, hi = fit.ci95[k]
        assert lo < fit.parameters[k] < hi
    used = fit.end_states["used"]
    assert set(used["values"]) == set(free) - {"H0", "psi_ref"}
    assert not used["fixed_in_fit"]
    assert 1.15 < fit.parameters[lab.MODELS[model].csl_names["M"]] < 1.3   # data: M = 1.25
    s = lab.predict(fit.parameters, exps[3], model, 100)
    summ = lab.prediction_summary(exps[3], s)
    assert summ["status"] == 0 and np.isfinite(summ["eta_rms"]) and summ["p_min"] > 0


def test_export_refuses_with_the_supported_models(tmp_path, capsys):
    for model in ("norsand", "casm"):
        spec = lab.MODELS[model]
        f = tmp_path / f"{model}.json"
        f.write_text(json.dumps(dict(model=model, parameters=spec.defaults)))
        assert main(["export", str(f), "--to", "opensees"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "OpenSees has no" in err
        assert "supported for: sand" in err and "--to json" in err
        assert main(["export", str(f), "--to", "json"]) == 0
        assert json.loads(capsys.readouterr().out)["parameters"] == spec.defaults


@pytest.mark.slow
@pytest.mark.parametrize("model", ["norsand", "casm"])
def test_state_model_recovered_inside_intervals(tmp_path, model):
    """Three drained TCs from dense to critical made by the driver from known parameters
    plus noise (1 % on q, 2e-4 on ε_v, 60 rows): the default free set recovered inside
    its 95 % intervals, CSL and M started from the end states, increments chosen. The
    data are made at the model's ``n_max`` increments with the fit's Richardson-
    extrapolated driver runs (``ModelSpec.extrapolate``), so that they are converged:
    the returns are first order, and plain Nor-Sand curves made at 800 (6 % of their
    scale off the converged ones) put M_tc and Γ outside the intervals of a converged
    fit. The fit's own check must then converge at fewer increments than the data's."""
    true = TRUE[model]
    toml = lab.synthetic_programme(tmp_path, model, true, TESTS[model], n_points=60, seed=1,
                                   n_steps=lab.MODELS[model].n_max)
    fit = lab.fit_programme(lab.load_programme(toml), model, progress=lambda s: None)
    _inside(fit, true, lab.MODELS[model].free)
    assert "csl" in fit.end_states and fit.increments["converged"]
    assert fit.increments["n_steps"] < lab.MODELS[model].n_max
    assert not fit.flags


@pytest.mark.slow
def test_norsand_commands_end_to_end(tmp_path, capsys):
    """``grainlaw fit --model norsand`` on the example's drained tests at reduced size
    (--increments 100, extrapolated; the convergence check takes 800 on these 150-row
    curves), --fix/--free over the API names; ``predict`` on all four tests; ``export
    --to json``."""
    out = tmp_path / "fit"
    rc = main(["fit", str(EXAMPLE), "--model", "norsand", "--out", str(out), "--tests",
               "D1,D2,D3", "--free", "M_tc,chi_i,H0,I_r,Gamma,lam", "--fix", "nu=0.2",
               "--increments", "100", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((out / "parameters.json").read_text())
    assert doc["model"] == "norsand" and doc["fit"]["converged"] is True
    assert doc["parameters"]["nu"] == 0.2 and "nu" in doc["fixed"]
    assert set(doc["ci95"]) <= {"M_tc", "chi_i", "H0", "I_r", "Gamma", "lam"}
    assert "csl" in doc["end_states"]
    assert {p.name for p in out.glob("*.png")} == {"D1.png", "D2.png", "D3.png", "U1.png"}
    pred = tmp_path / "pred"
    assert main(["predict", str(out / "parameters.json"), str(EXAMPLE), "--out", str(pred)]) == 0
    pj = json.loads((pred / "predictions.json").read_text())["tests"]
    assert set(pj) == {"D1", "D2", "D3", "U1"} and "u_rms" in pj["U1"]
    assert doc["increments"]["n_steps"] == 100
    assert pj["D1"]["eta_rms"] < 0.1                   # of the peak η: a sand fitted
    assert main(["export", str(out / "parameters.json"), "--to", "json"]) == 0


def test_increments_option_checked(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fit", str(EXAMPLE), "--model", "norsand", "--out", str(tmp_path),
              "--increments", "0"])
    assert exc.value.code == 2 and "--increments" in capsys.readouterr().err
