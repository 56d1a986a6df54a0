"""The same inputs give the same numbers whatever Numba has cached (issue 29, item 3).

A child process runs one small fit (the held-out S-model calibration of the demo, on a
curve of the constitutive driver) and one short DEM run, first with an empty
``NUMBA_CACHE_DIR`` (every kernel compiled in that process), then again with the cache it
filled (every kernel loaded); the numbers must agree bit for bit. Before the fix
(docs/reliability-cache.md, "Cache-independent results") the fit's parameters differed.
Also: the covariance flag of the fit results and the demo's summary line about it.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import lmfit
import numpy as np
import pytest

from grainlaw.calibration import fits as F
from grainlaw.calibration.demo import covariance_not_estimated, _summary
from grainlaw.calibration.experiment import Experiment

ROOT = Path(__file__).resolve().parents[2]


def child(out: str) -> None:
    """Run in a fresh process: the fit and the DEM run, numbers written to ``out`` (npz)."""
    from grainlaw.constitutive import paths as P, run_path
    from grainlaw.calibration import heldout as H
    from grainlaw.calibration.demo import SCENE_000
    from grainlaw.dem.lab import prepare, run
    res = {}
    # the fit: the demo's S model (k, n, M fixed) calibrated on a driver curve of itself
    fixed = dict(k=1.414, n=0.558, M=0.913)
    truth = dict(fixed, kappa=4e-5, dlam=1e-5, nu=0.16, OCR=1.3)
    path = P.constant_p_2d(50e3, 2e-3)
    model = H.build_model("S", {k: v * H.C2D if k in ("k", "M") else v
                                for k, v in truth.items()})
    sig, sv = model.initial_state(p0=50e3, e0=0.19, OCR=truth["OCR"])
    exp = Experiment.from_driver(run_path(model, path, sig, sv, n_steps=40), path, name="CP")
    fr = H.calibrate("S", [exp], start=dict(kappa=1e-4, dlam=3e-5, nu=0.2, OCR=1.1),
                     max_nfev=12, **fixed)
    res["fit_params"] = np.array([fr.params[k] for k in sorted(fr.params)])
    res["fit_stderr"] = np.array([fr.stderr[k] for k in sorted(fr.stderr)])
    res["fit_chisqr"] = np.array(fr.chisqr)
    res["fit_cov"] = np.array(fr.covariance_estimated)
    # what such fits consume: the S model's updates of 2,000 fixed states and increments
    # (before the fix these differed in ~900 stress components and the Newton counts)
    from grainlaw.constitutive import update_batch
    rng = np.random.default_rng(1)
    p = 10 ** rng.uniform(3, 5.5, 2000)
    sig = np.zeros((2000, 6))
    sig[:, :3] = p[:, None] * (1 + 0.3 * rng.uniform(-1, 1, (2000, 3)))
    sig[:, 3:] = 0.1 * p[:, None] * rng.uniform(-1, 1, (2000, 3))
    svb = np.tile(sv, (2000, 1))
    svb[:, 0] = 2 * p
    de = 1e-4 * rng.normal(size=(2000, 6))
    for integ in ("implicit", "explicit"):
        r = update_batch(sig, svb, de, model, integ, "soil", check=False)
        ok = r.status == 0
        res[f"{integ}_stress"], res[f"{integ}_statev"] = r.stress[ok], r.statev[ok]
        res[f"{integ}_ddsdde"], res[f"{integ}_status"] = r.ddsdde[ok], r.status
    # the state-parameter models and the sand model with its extensions (a cold Nor-Sand
    # fit once differed from a warm one in the fourth digit of chi_i)
    import dataclasses
    from grainlaw.constitutive.norsand import NorSand
    from grainlaw.constitutive.casm import SCASM
    from grainlaw.constitutive.sand import TOYOURA
    for name, m in (("norsand", NorSand()), ("casm", SCASM()),
                    ("sand", dataclasses.replace(TOYOURA, n_e=0.2, c_nb=0.7, n_p=0.2))):
        s0, v0 = m.initial_state(p0=100e3, e0=0.7)
        n = 500
        sg = np.tile(s0, (n, 1)) * (1 + 0.05 * rng.uniform(-1, 1, (n, 6)))
        sg[:, 3:] = 5e3 * rng.uniform(-1, 1, (n, 3))
        r = update_batch(sg, np.tile(v0, (n, 1)), 1e-4 * rng.normal(size=(n, 6)), m,
                         convention="soil", check=False)
        ok = r.status == 0
        res[f"{name}_stress"], res[f"{name}_statev"] = r.stress[ok], r.statev[ok]
        res[f"{name}_status"] = r.status
    # the DEM: a small seed 000 sample and a short constant-p run
    s = prepare(n=50, seed=3, **SCENE_000)
    res["dem_sample_pdat"] = np.array(s.sim.state.pdat, copy=True)
    res["dem_sample_h"] = np.array(s.sim.state.h, copy=True)
    r = run(s, P.constant_p_2d(50e3, 2e-4), record_every=20)
    for k in ("p", "q", "e", "ev"):
        if k in r.series:
            res[f"dem_{k}"] = np.asarray(r.series[k])
    np.savez(out, **res)


def _run_child(tmp: Path, cache: Path, name: str) -> dict:
    out = tmp / f"{name}.npz"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"import test_cache_independence as t; t.child({str(out)!r})")
    p = subprocess.run([sys.executable, "-c", code], env=env, cwd=str(tmp),
                       capture_output=True, text=True, timeout=3600)
    assert p.returncode == 0, p.stderr[-3000:]
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.slow
@pytest.mark.heavy
def test_cold_and_warm_cache_give_identical_numbers(tmp_path):
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    cold = _run_child(tmp_path, cache, "cold")
    assert any(cache.rglob("*.nbi")), "the cold run filled no cache"
    warm = _run_child(tmp_path, cache, "warm")
    assert sorted(cold) == sorted(warm)
    assert {"fit_params", "implicit_stress", "explicit_stress", "dem_p", "norsand_stress",
            "casm_stress", "sand_stress"} <= set(cold)
    for k in cold:
        assert np.array_equal(cold[k], warm[k], equal_nan=True), (k, cold[k], warm[k])


def test_fit_result_says_when_the_covariance_could_not_be_estimated():
    x = np.linspace(0.0, 1.0, 20)
    exp = Experiment("line", {"ea": x, "eta": 2.0 * x + 1.0})
    pars = lmfit.Parameters()
    pars.add("a", value=1.0)
    pars.add("b", value=0.5)   # not used by the model: the Jacobian is singular in b

    def sim(p, e):
        return {"ea": x, "eta": p["a"] * x + 1.0}
    r = F.fit_curves([exp], sim, pars, columns=("eta",), x="ea")
    assert r.covariance_estimated is False
    assert r.to_dict()["covariance_estimated"] is False
    assert not r.success and "covariance could not be estimated" in r.message
    good = F.fit_power_law(x[1:], 3.0 * x[1:] ** 0.7)
    assert good.covariance_estimated is True


def test_demo_summary_names_the_fits_without_covariance():
    base = dict(n_disks=50, e0=0.2, strain=0.03, dem_wall_s=1.0, wall_s=2.0, M_end_CP=0.9,
                M_end_CP_covariance_estimated=True,
                s_method={"eq6_ISO_CP": dict(k=1.0, n=0.7, k_ci=[0.9, 1.1], n_ci=[0.6, 0.8],
                                             compression=dict(name="S: ISO (compression)",
                                                              covariance_estimated=True),
                                             shear=dict(name="S: CP (shear)",
                                                        covariance_estimated=True))},
                energy_method={},
                prediction={"MCC": {"calibration": dict(covariance_estimated=True),
                                    "CS3": dict(eta_rms=0.1, ev_rms=0.01, reached=1.0),
                                    "K0": dict(eta_rms=0.1, ev_rms=0.01, reached=1.0)}})
    assert covariance_not_estimated(base) == []
    assert "Every fit estimated its covariance." in _summary(base)
    base["prediction"]["MCC"]["calibration"]["covariance_estimated"] = False
    base["s_method"]["eq6_ISO_CP"]["shear"]["covariance_estimated"] = False
    bad = covariance_not_estimated(base)
    assert bad == ["s method eq6_ISO_CP: S: CP (shear)", "held-out calibration of the MCC model"]
    text = _summary(base)
    assert "covariance could not be estimated for: s method eq6_ISO_CP: S: CP (shear), " \
           "held-out calibration of the MCC model" in text
