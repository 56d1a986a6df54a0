"""Programme parsing (calibration.lab.load_programme): units, signs, derived columns, and
every bad input of issue 26 refused in one line naming the file, the row and the column,
before anything is fitted. No driver runs here (fast)."""
import numpy as np
import pytest

from grainlaw.calibration import lab


def _write(tmp, csv_text, entry="", name="t.csv", kind="drained_tc", units=None,
           columns=None, extra=""):
    (tmp / name).write_text(csv_text)
    units = units or '{ stress = "kPa", strain = "%" }'
    columns = columns or '{ ea = "eps_a", ev = "eps_v", p = "p", q = "q" }'
    (tmp / "prog.toml").write_text(
        f'[[test]]\nid = "T1"\nfile = "{name}"\nkind = "{kind}"\np0 = 100.0\ne0 = 0.7\n'
        f"units = {units}\ncolumns = {columns}\n{extra}\n{entry}")
    return tmp / "prog.toml"


GOOD = "eps_a,eps_v,p,q\n0,0,100,0\n1,0.2,120,60\n2,0.3,130,90\n3,0.35,135,105\n"


def test_minimal_form_units_and_columns(tmp_path):
    (e,) = lab.load_programme(_write(tmp_path, GOOD))
    assert e.name == "T1" and len(e) == 4
    assert e.column("ea")[1] == pytest.approx(0.01)          # % -> fraction
    assert e.column("q")[2] == pytest.approx(90e3)           # kPa -> Pa
    assert e.column("eta")[2] == pytest.approx(90 / 130)
    assert e.provenance["p0"] == 100e3 and e.provenance["e0"] == 0.7
    # e from ε_v and the stated e0: e = e0 − (1 + e0) ε_v
    assert e.column("e")[3] == pytest.approx(0.7 - 1.7 * 0.0035)
    assert e.path.segments[0].end.value == pytest.approx(0.03)   # path to the data's end


def test_fraction_MPa_and_tension_sign(tmp_path):
    txt = "a,v,p,q\n0,0,-0.1,0\n-0.01,-0.002,-0.12,-0.06\n-0.02,-0.003,-0.13,-0.09\n"
    (e,) = lab.load_programme(_write(
        tmp_path, txt, units='{ stress = "MPa", strain = "fraction" }',
        columns='{ ea = "a", ev = "v", p = "p", q = "q" }', extra='sign = "tension"'))
    assert e.column("ea")[2] == pytest.approx(0.02)
    assert e.column("p")[1] == pytest.approx(120e3)
    assert e.column("q")[2] == pytest.approx(90e3)


def test_principal_stresses_and_pore_pressure(tmp_path):
    # drained from σ1, σ3: p = (σ1 + 2σ3)/3, q = σ1 − σ3
    txt = "ea,ev,s1,s3\n0,0,100,100\n1,0.1,160,100\n2,0.2,190,100\n"
    (e,) = lab.load_programme(_write(tmp_path, txt,
                                     columns='{ ea = "ea", ev = "ev", s1 = "s1", s3 = "s3" }'))
    assert e.column("p")[2] == pytest.approx((190 + 200) / 3 * 1e3)
    assert e.column("q")[2] == pytest.approx(90e3)
    # undrained from q and the excess pore pressure: p′ = p0 + q/3 − u, ε_v = 0
    txt = "ea,q,u\n0,0,0\n1,60,30\n2,90,50\n"
    (e,) = lab.load_programme(_write(tmp_path, txt, kind="undrained_tc",
                                     columns='{ ea = "ea", q = "q", u = "u" }'))
    assert e.column("p")[2] == pytest.approx((100 + 30 - 50) * 1e3)
    assert np.all(e.column("ev") == 0)


def test_extension_runs_down(tmp_path):
    txt = "eps_a,eps_v,p,q\n0,0,100,0\n-1,0.1,80,60\n-2,0.2,70,80\n"
    (e,) = lab.load_programme(_write(tmp_path, txt, kind="drained_te"))
    assert e.path.segments[0].end.value == pytest.approx(-0.02)


BAD = [  # (csv, options, the words the one line must hold)
    ("eps_a,eps_v,p,q\n0,0,100,0\n1,0.2,,60\n2,0.3,130,90\n", {}, ("row 3", "'p'", "missing")),
    ("eps_a,eps_v,p,q\n0,0,100,0\n1,0.2,12x,60\n2,0.3,130,90\n", {}, ("row 3", "'p'", "non-numeric")),
    ("eps_a,eps_v,p,q\n0,0,100,0\n1,0.2,nan,60\n2,0.3,130,90\n", {}, ("row 3", "'p'", "non-finite")),
    ("eps_a,eps_v,p,q\n0,0,100,0\n1,0.2,inf,60\n2,0.3,130,90\n", {}, ("row 3", "'p'", "non-finite")),
    ("eps_a,eps_v,p\n0,0,100\n1,0.2,120\n", {}, ("row 1", "'q'", "has only")),
    ("eps_a,eps_v,p,q\n0,0,100,0\n2,0.2,120,60\n1,0.3,130,90\n", {}, ("row 4", "'eps_a'", "monotonic")),
    ("eps_a,eps_v,p,q\n0,0,100,0\n1,0.2,120,60\n1,0.3,130,90\n", {}, ("row 4", "'eps_a'", "monotonic")),
    (GOOD, dict(units='{ stress = "kpa2", strain = "%" }'), ("units.stress", "'kpa2'", "kPa")),
    (GOOD, dict(units='{ stress = "kPa", strain = "permille" }'), ("units.strain", "'permille'")),
    (GOOD, dict(columns='{ ea = "eps_a", ev = "eps_v", p = "p", qq = "q" }'), ("columns.qq",)),
    (GOOD, dict(kind="triaxial"), ("kind", "'triaxial'", "drained_tc")),
    (GOOD, dict(extra='sign = "up"'), ("sign", "'up'")),
]


@pytest.mark.parametrize("txt,opts,words", BAD)
def test_bad_input_is_one_line_naming_file_row_column(tmp_path, txt, opts, words):
    with pytest.raises(lab.ProgrammeError) as ei:
        lab.load_programme(_write(tmp_path, txt, **opts))
    msg = str(ei.value)
    assert "\n" not in msg
    assert ("t.csv" in msg) or ("prog.toml" in msg)
    for w in words:
        assert w in msg, (w, msg)


def test_missing_file_and_fewer_points_than_free_parameters(tmp_path):
    p = _write(tmp_path, GOOD)
    (tmp_path / "t.csv").unlink()
    with pytest.raises(lab.ProgrammeError, match="t.csv: no such file"):
        lab.load_programme(p)
    (e,) = lab.load_programme(_write(tmp_path, GOOD))
    with pytest.raises(lab.ProgrammeError) as ei:
        lab.check_programme([e], n_free=4)
    m = str(ei.value)
    assert "t.csv" in m and "rows 2-5" in m and "'eps_a'" in m and "4 free parameters" in m
    lab.check_programme([e], n_free=3)            # 4 points, 3 free: allowed
    # fit_programme refuses the same before any driver run
    with pytest.raises(lab.ProgrammeError, match="4 points for 4 free"):
        lab.fit_programme([e], "mcc", n_steps=10, progress=lambda s: None)


def test_registry_one_entry_per_model():
    assert {"mcc", "occ", "s", "sand"} <= set(lab.MODELS)
    for name, spec in lab.MODELS.items():
        assert set(spec.free) <= set(spec.defaults)
        assert all(k in spec.defaults for k in spec.physical)
        spec.build(dict(spec.defaults))            # the defaults build a valid model
    with pytest.raises(ValueError, match="registered already"):
        lab.register(lab.MODELS["mcc"])
    with pytest.raises(ValueError, match="unknown.*allowed: mcc"):
        lab.model_spec("norsand_not_yet")


def test_overrides_checked():
    spec = lab.MODELS["sand"]
    fixv, fr = lab._parse_overrides(spec, {"p_a": 100.0, "G0": 150}, None, 1e3)
    assert fixv["p_a"] == 100e3 and "G0" not in fr
    with pytest.raises(ValueError, match="'G1' unknown"):
        lab._parse_overrides(spec, {"G1": 1}, None, 1e3)
    with pytest.raises(ValueError, match="both fixed"):
        lab._parse_overrides(spec, {"G0": 1}, ["G0"], 1e3)


def test_interval_crossing_a_physical_bound_is_flagged():
    assert lab._crosses(0.3, 0.1, 0.55, (0, 0.5, False, True))      # ν ≥ 0.5
    assert lab._crosses(0.02, -0.01, 0.05, (0, None, True, True))    # κ ≤ 0
    assert lab._crosses(0.3, 0.2, 0.4, (0, 0.5, False, True)) is None


def test_dem_result_written_in_programme_form_reads_back(tmp_path):
    class R:  # what dem.lab.Result offers: .series, .meta, .axial_strain
        series = dict(ev=np.array([0, 1e-3, 2e-3]), p=np.array([1e5, 1.2e5, 1.3e5]),
                      q=np.array([0, 6e4, 9e4]), e=np.array([0.6, 0.5984, 0.5968]))
        meta = dict(label="triaxial AC")
        axial_strain = np.array([0, 0.01, 0.02])
    csvp, toml = lab.write_programme_csv(R(), tmp_path, test_id="DEM1")
    (e,) = lab.load_programme(toml)
    assert e.name == "DEM1" and e.provenance["kind"] == "drained_tc"
    assert e.provenance["p0"] == pytest.approx(1e5) and e.provenance["e0"] == 0.6
    assert e.column("q") == pytest.approx(R.series["q"])
    assert e.column("ea") == pytest.approx(R.axial_strain)
    assert e.column("e") == pytest.approx(R.series["e"])


def test_sand_extensions_are_parameters_and_block_the_opensees_card():
    """n_e and c_nb of the sand model can be fitted or fixed like any parameter; a card for
    OpenSees' ManzariDafalias (which has the paper's 1/2 and 1) is refused when they differ."""
    spec = lab.MODELS["sand"]
    assert spec.defaults["n_e"] == 0.5 and spec.defaults["c_nb"] == 1.0
    card = lab.opensees_card(dict(spec.defaults), 0.8)
    assert card.splitlines()[-1].startswith("nDMaterial ManzariDafalias")
    assert spec.defaults["n_p"] == 0.0
    assert (spec.defaults["e_g"], spec.defaults["c_k"]) == (2.97, 0.0)
    for k, v in (("n_e", 0.1), ("c_nb", 0.7), ("n_p", 0.2), ("e_g", 1.4), ("c_k", 0.2)):
        with pytest.raises(ValueError, match=f"{k} = {v}.*--to json"):
            lab.opensees_card(dict(spec.defaults, **{k: v}), 0.8)
    m = spec.build(dict(spec.defaults, n_e=0.1, c_nb=0.7, e_g=1.4, c_k=0.2))
    assert (m.n_e, m.c_nb, m.e_g, m.c_k) == (0.1, 0.7, 1.4, 0.2)
