"""The held-out benchmark of issue 25 (item 4) and the extension anomaly (item 6)."""
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from grainlaw.constitutive import paths as P
from grainlaw.calibration import heldout as H

ROOT = Path(__file__).resolve().parents[2]


def test_first_yield_closed_form():
    # OCR = 1: TC leaves the nose of the ellipse at once (η = 0 at p = p0)
    assert H.first_yield_ratio(1.0, 1.0, "compression") == pytest.approx(0.0, abs=1e-12)
    # the root solves 9 (p - 1)^2 = M^2 p (OCR - p)
    for M, ocr, d in ((0.8, 5.0, "extension"), (0.64, 5.0, "extension"), (0.8, 5.0, "compression")):
        eta = H.first_yield_ratio(M, ocr, d)
        p = 3 / (3 + eta) if d == "extension" else 3 / (3 - eta)
        assert 9 * (p - 1) ** 2 == pytest.approx(M * M * p * (ocr - p), rel=1e-10)
    # the anomaly: the same OCR gives a far higher first-yield ratio in extension
    ext, comp = H.first_yield_ratio(0.64, 5.0, "extension"), H.first_yield_ratio(0.8, 5.0, "compression")
    assert ext > 1.4 * comp and ext > 2 * 0.64
    with pytest.raises(ValueError, match="OCR"):
        H.first_yield_ratio(1.0, 0.5, "extension")
    with pytest.raises(ValueError, match="direction"):
        H.first_yield_ratio(1.0, 2.0, "sideways")


@pytest.mark.slow
def test_extension_peak_is_the_elastic_range():
    """The fitted MCC's AE peak is where the AE stress path leaves the OCR-sized ellipse
    of M_e (driver against the closed form), and the DEM's q/p invariants are those of
    the driver (same ``paths.measure``): the overshoot is the OCR, not the mapping."""
    from grainlaw.constitutive import run_path
    for ocr in (1.5, 5.0):
        par = dict(kappa=0.01, dlam=0.01, nu=0.2, M=0.81, Me=0.64)
        m = H.build_model("MCC", par)
        sig, sv = m.initial_state(p0=1e5, e0=0.55, OCR=ocr)
        r = run_path(m, P.axial_extension(1e5, 0.3), sig, sv, n_steps=3000)
        assert r.status == 0
        eta_max = float(np.max(r.eta))
        fy = H.first_yield_ratio(0.64, ocr, "extension")
        # dry side (yield at p < p_x/2): softening, the peak is first yield; wet side:
        # hardening up to the critical state at M_e
        assert eta_max == pytest.approx(max(fy, 0.64), rel=0.01)
        assert (fy > 0.64) == (ocr == 5.0)
        i = int(np.argmax(r.eta))
        s = r.stress[i]
        assert P.measure("eta", s, r.strain[i], dim=3) == pytest.approx(r.eta[i], rel=1e-9)


@pytest.mark.slow
def test_predict_dem_small_every_key(tmp_path):
    out = tmp_path / "pd"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "predict_dem.py"), "--json", "--small",
           "--out", str(out), "--max-nfev", "6", "--n-steps", "20"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=3000)
    assert r.returncode == 0, r.stderr[-3000:]
    j = json.loads(r.stdout.strip().splitlines()[-1])
    assert set(j) >= {"models", "best", "worst", "targets"}
    assert set(j["models"]) == {"MCC", "S", "DM", "DMX", "DMXP", "DMXE", "NorSand", "CASM"}
    assert j["best"] in j["models"]
    for name, m in j["models"].items():
        assert isinstance(m["n_params"], int) and m["n_params"] >= 4, name
        assert set(m["parameters"]) == {"dense100", "dense400"}, (name, m["fit"])
        assert m["calibrated_on"][:2] == ["ISO", "TC"]
        for pn, err in m["paths"].items():
            sc, path = pn.split("/")
            assert {"eta_rms", "ev_rms", "status", "strain_reached", "reached"} <= set(err)
            if path == "CVC":
                assert err["ev_rms"] is None and math.isfinite(err["p_rms"])
            elif path == "ISO":
                assert err["eta_rms"] is None
            else:
                assert math.isfinite(err["eta_rms"]) and math.isfinite(err["ev_rms"])
            assert err["calibration"] == (path in m["calibrated_on"])
    assert "TE" in j["models"]["DM"]["calibrated_on"]
    assert j["models"]["DM"]["paths"]["dense100/TE"]["calibration"] is True
    # DMX: the DEM's elastic exponent is measured (a number in [0, 1)), c_nb fitted
    for sc, par in j["models"]["DMX"]["parameters"].items():
        assert 0.0 <= par["n_e"] < 1.0 and 0.2 <= par["c_nb"] <= 2.0, sc
    assert j["models"]["DMX"]["n_params"] == j["models"]["DM"]["n_params"] + 2
    # DMXP: one joint fit per density, the shared parameters equal in both scenes
    dp = j["models"]["DMXP"]["parameters"]
    assert all(dp["dense100"][k] == dp["dense400"][k] for k in ("h0", "n_b", "A0", "n_d", "c_nb", "n_p"))
    assert dp["dense100"]["n_e"] != dp["dense400"]["n_e"]
    # DMXE: the elasticity of the stiffness probes (one law per density: the same n_e,
    # e_g, c_k in both scenes, e_g above every void ratio, c_k >= 0), two more parameters
    de = j["models"]["DMXE"]["parameters"]
    for k in ("n_e", "e_g", "c_k", "h0", "n_p"):
        assert de["dense100"][k] == de["dense400"][k], k
    assert de["dense100"]["e_g"] > 0.6 and de["dense100"]["c_k"] >= 0.0
    assert j["models"]["DMXE"]["n_params"] == j["models"]["DMXP"]["n_params"] + 2
