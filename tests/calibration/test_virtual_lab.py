"""The virtual-laboratory dataset (issue 25 item 1): paths, seed average, the command at
a reduced size."""
import json

import numpy as np
import pytest

from grainlaw.constitutive import paths as P
from grainlaw.calibration.experiment import Experiment
from grainlaw.calibration.datasets import virtual_lab as VL


def test_new_paths_and_names():
    iso = P.isotropic_cycle(400e3, 100e3)
    assert [s.end.value for s in iso] == [400e3, 100e3]
    tl = P.triaxial_unload_reload(100e3, 0.25, 0.05)
    assert [s.end.quantity for s in tl] == ["e33", "s33", "e33"]
    assert tl[1].end.value == pytest.approx(110e3)
    cve = P.named_path("CVE", 100e3, 0.2)
    assert cve[0].constant_volume and cve[0].end.value == pytest.approx(-0.2)
    for name in VL.PATHS:
        assert VL.lab_path(name, 100e3).dim == 3
    with pytest.raises(ValueError, match="p_end"):
        P.isotropic_cycle(100e3, 200e3)
    with pytest.raises(ValueError, match="loop_at"):
        P.triaxial_unload_reload(100e3, 0.05, 0.1)
    with pytest.raises(ValueError, match="unknown"):
        VL.lab_path("XX", 100e3)


def _fake(seed, scale, n=50):
    ea = np.linspace(0, 0.1, n)
    eta = scale * ea / (0.01 + ea)
    st = np.zeros((n, 3, 3))
    st[:, 0, 0] = st[:, 1, 1] = 1e5
    st[:, 2, 2] = 1e5 * (1 + 3 * eta / (3 - eta))
    sn = np.zeros((n, 3, 3))
    sn[:, 2, 2] = ea
    p = st.trace(axis1=1, axis2=2) / 3
    q = st[:, 2, 2] - st[:, 0, 0]
    return Experiment("TC", dict(stress=st, strain=sn, p=p, q=q, eta=q / p, ev=ea / 3,
                                 eq=ea, e=0.6 - ea / 3, segment=np.zeros(n)),
                      P.triaxial_compression(1e5, 0.1), dict(seed=seed), 3)


def test_average_mean_and_band():
    a, b = _fake(1, 1.0), _fake(2, 1.2)
    m = VL.average([a, b], "TC", n_grid=21)
    assert len(m) == 21 and np.all(m.column("n_seeds") == 2)
    # the grid is the progress of e33 from 0 to 0.1: both seeds on the same abscissa
    assert m.column("ea")[-1] == pytest.approx(0.1)
    eta_a = np.interp(m.column("ea"), a.column("ea"), a.column("eta"))
    eta_b = np.interp(m.column("ea"), b.column("ea"), b.column("eta"))
    assert np.allclose(m.column("eta"), (eta_a + eta_b) / 2, atol=2e-3)
    assert np.allclose(m.column("eta_std"), np.abs(eta_a - eta_b) / np.sqrt(2), atol=2e-3)
    # a seed that stopped at half the path contributes only to the first half
    c = _fake(3, 1.0).select(slice(0, 25))
    m2 = VL.average([a, c], "TC", n_grid=21)
    assert m2.column("n_seeds")[0] == 2 and m2.column("n_seeds")[-1] == 1


@pytest.mark.slow
def test_command_small(tmp_path):
    out = tmp_path / "vl"
    assert VL.main(["--small", "--out", str(out)]) == 0
    man = json.loads((out / "manifest.json").read_text())
    assert man["provenance"]["command"].startswith("python -m grainlaw.calibration")
    assert len(man["runs"]) == len(VL.SMALL["paths"]) * len(VL.SMALL["scenes"]) * 2
    assert all(r["status"] == 0 for r in man["runs"].values())
    from grainlaw.calibration.datasets import load_virtual_lab
    d = load_virtual_lab("dense100", n=VL.SMALL["n"], root=out)
    assert set(d) == set(VL.SMALL["paths"])
    tc = d["TC"]
    assert np.abs(tc.axial_strain).max() == pytest.approx(VL.SMALL["strain"], rel=0.02)
    assert "eta_std" in tc and np.all(np.isfinite(tc.column("eta")))
    # re-running reads every run back (the manifest's run records are unchanged)
    assert VL.main(["--small", "--out", str(out)]) == 0
    man2 = json.loads((out / "manifest.json").read_text())
    assert {k: v["cpu_s"] for k, v in man2["runs"].items()} == \
        {k: v["cpu_s"] for k, v in man["runs"].items()}
    with pytest.raises(FileNotFoundError, match="virtual_lab"):
        load_virtual_lab("loose100", paths=["TC"], n=VL.SMALL["n"], root=out)


@pytest.mark.slow
def test_stiffness_probes_small_resume_and_loader(tmp_path):
    """--probes at a tiny size: one row per level with its starting state, K > 0 for a
    loading probe of a dense sample, the isotropic probe nearly free of deviator change;
    a second call adds only the paths a seed lacks; load_probes filters by path."""
    from grainlaw.calibration.datasets import load_probes
    out = tmp_path / "vl"
    lv = {"ISO": (1.5,), "TC": (0.01,), "CVC": (0.01,), "TE": (0.01,), "CVE": (0.01,)}
    VL.generate_probes(out, n=150, seeds=(1,), scenes=("dense100",), names=("ISO", "TC"),
                       levels=lv, log=lambda m: None)
    rows = load_probes("dense100", root=out)
    assert [r["path"] for r in rows] == ["ISO", "TC"]
    iso, tc = rows
    assert iso["p"] == pytest.approx(150e3, rel=0.02) and abs(iso["eta"]) < 0.05
    assert tc["eta"] > 0.5 and all(r["K"] > 0 and r["seed"] == 1 for r in rows)
    assert abs(iso["dq_dp"]) < 0.2
    assert rows[0]["dev"] == pytest.approx(3 * VL.PROBE_STRAIN, rel=0.05)
    VL.generate_probes(out, n=150, seeds=(1,), scenes=("dense100",), names=("ISO", "TC", "TE"),
                       levels=lv, log=lambda m: None)
    again = load_probes("dense100", root=out)
    assert again[:2] == rows and [r["path"] for r in again[2:]] == ["TE"]
    assert [r["path"] for r in load_probes("dense100", ("TE",), root=out)] == ["TE"]
    doc = json.loads((out / "probes.json").read_text())
    assert len(doc["provenance_history"]) == 1
    with pytest.raises(FileNotFoundError, match="--probes"):
        load_probes("loose100", root=out)
    with pytest.raises(ValueError, match="probe path"):
        VL.probe_path("PSC", 1e5, 0.01)
    for name, bad in (("TC", 0.0), ("TC", -0.01), ("CVE", 1.2), ("ISO", float("nan"))):
        with pytest.raises(ValueError, match=f"level of an? {name}"):
            VL.probe_path(name, 1e5, bad)
    with pytest.raises(ValueError, match="PSC"):
        VL.generate_probes(out, names=("PSC",), scenes=("dense100",), seeds=(1,), n=150)
    with pytest.raises(ValueError, match="paths"):
        load_probes("dense100", ("XX",), root=out)


def test_the_shipped_probes_give_the_documented_law():
    """The packaged probes and stiffness_law: the law of docs/heldout.md (ISO + TC of the
    four scenes) and its dense CVC prediction within 5 % RMS."""
    from grainlaw.calibration import heldout as H
    from grainlaw.calibration.datasets import load_probes
    from grainlaw.constitutive.csl import P_ATM
    cal = [r for sc in VL.SCENES for r in load_probes(sc, ("ISO", "TC"), root=VL.PACKAGED)]
    law = H.stiffness_law(cal)
    assert law["n_probes"] == 120
    assert law["e_g"] == pytest.approx(1.39, abs=0.01) and law["c_k"] == pytest.approx(0.19, abs=0.01)
    cvc = [r for sc in ("dense100", "dense400") for r in load_probes(sc, ("CVC",), root=VL.PACKAGED)]
    err = [law["K_a"] * (r["p"] / P_ATM) ** law["n_e"] * (law["e_g"] - r["e"]) ** 2
           / (1 + r["e"]) / (1 + law["c_k"] * r["eta"] ** 2) / r["K"] - 1 for r in cvc]
    assert float(np.sqrt(np.mean(np.square(err)))) < 0.05


def test_the_shipped_dataset_loads_seed_averaged_with_its_scatter():
    """The production means ship with the package: every scene has its drained TC averaged
    over three seeds, strained to 25 %, with a finite scatter band."""
    import numpy as np
    from grainlaw.calibration.datasets import load_virtual_lab
    from grainlaw.calibration.datasets import virtual_lab as VL
    for scene in VL.SCENES:
        d = load_virtual_lab(scene, root=VL.PACKAGED)
        tc = d["TC"]
        assert np.all(np.asarray(tc.series["n_seeds"]) == 3)
        assert abs(np.asarray(tc.series["ea"])).max() >= 0.25 - 1e-6
        std = np.asarray(tc.series["eta_std"])
        assert np.all(np.isfinite(std)) and std.max() > 0
