"""Material-point driver: mixed control, quadratic Newton convergence, unbounded strain."""
import numpy as np
import pytest

from grainlaw.constitutive import _kernels as K
from grainlaw.constitutive import paths as P
from grainlaw.constitutive.driver import run_path
from grainlaw.constitutive.model import MCC, SSurface
from conftest import make


def _drained_stress_controlled(model, n_steps=40):
    sig, sv = model.initial_state(p0=100e3, e0=0.8)
    seg = P.Segment(3, strain_rate={"12": 0, "13": 0, "23": 0},
                    stress={"11": 100e3, "22": 100e3, "33": 200e3},
                    end=P.EndCondition("s33", 200e3))
    return run_path(model, P.Path((seg,)), sig, sv, n_steps=n_steps)


@pytest.mark.slow
def test_quadratic_convergence_with_consistent_tangent():
    # stress-controlled drained triaxial: every normal strain is an unknown
    m = make(MCC(1.2))
    r_imp = _drained_stress_controlled(m)
    assert r_imp.status == 0
    it = r_imp.iterations[1:]
    # consistent tangent -> quadratic convergence: from the previous increment's tangent
    # as predictor, <= 4 iterations reach 1e-10 relative (linear convergence would need
    # ~10-20 at the observed contraction rates)
    assert it.max() <= 4, it
    # the explicit integrator returns the continuum tangent: same path, more iterations
    r_exp = run_path(m, P.Path((P.Segment(3, strain_rate={"12": 0, "13": 0, "23": 0},
                                          stress={"11": 100e3, "22": 100e3, "33": 200e3},
                                          end=P.EndCondition("s33", 200e3)),)),
                     *m.initial_state(p0=100e3, e0=0.8), integrator="explicit", n_steps=40)
    assert r_exp.status == 0
    assert r_exp.iterations[1:].sum() > it.sum()
    # both integrate the same model: the end states agree to the integration error
    assert r_exp.strain[-1, 2, 2] == pytest.approx(r_imp.strain[-1, 2, 2], rel=2e-2)


def _beyond_critical():
    """MCC at p0 = 100 kPa driven by stress to sigma_33 = 400 kPa at sigma_3 = 100 kPa:
    q = 300 kPa means eta = 1.5 > M, a state the model cannot reach."""
    m = make(MCC(1.2))
    sig, sv = m.initial_state(p0=100e3, e0=0.8)
    seg = P.Segment(3, strain_rate={"12": 0, "13": 0, "23": 0},
                    stress={"11": 100e3, "22": 100e3, "33": 400e3},
                    end=P.EndCondition("s33", 400e3))
    return m, P.Path((seg,)), sig, sv


def test_stress_control_to_critical_state_reports_unbounded_strain():
    m, path, sig, sv = _beyond_critical()
    r = run_path(m, path, sig, sv, n_steps=100)
    assert r.status == K.UNBOUNDED_STRAIN
    assert "unbounded strain" in r.message
    assert np.all(np.isfinite(r.stress)) and np.all(np.isfinite(r.strain))
    assert r.eta[-1] < 1.2 and r.eta[-1] > 1.1     # stopped just below M


@pytest.mark.slow
def test_mixed_control_paths_keep_their_constraints():
    m = make(SSurface(k=1.31, n=0.7, M_c=1.092, M_e=0.837))
    sig, sv = m.initial_state(p0=100e3, e0=0.8)
    # load - unload - reload chain with constant p shearing in between
    # (isotropic loading of the n = 0.7 surface: zero tangent shear stiffness at the tip,
    # the driver must cope with the singular Jacobian by symmetry)
    path = P.isotropic(200e3) + P.isotropic(150e3) + P.constant_p(150e3, strain=0.05)
    r = run_path(m, path, sig, sv, n_steps=40)
    assert r.status == 0
    last = r.segment == 2
    assert np.allclose(r.p[last], 150e3, rtol=1e-9)
    S = r.stress[last]
    assert np.allclose(S[:, 0, 0], S[:, 1, 1], rtol=1e-9)
    # unloading from 200 to 150 kPa is elastic: p_x unchanged
    seg1 = r.segment == 1
    assert np.all(r.statev[seg1, K.S_PX] == r.statev[seg1, K.S_PX][0])
    # constant volume and simple shear
    r = run_path(m, P.constant_volume(strain=0.05), sig, sv, n_steps=20)
    assert np.max(np.abs(r.ev)) < 1e-12
    r = run_path(m, P.simple_shear(100e3, gamma=0.05), sig, sv, n_steps=20)
    assert r.status == 0
    assert np.allclose(r.stress[1:, 2, 2], 100e3, rtol=1e-9)
    assert np.allclose(r.strain[:, 0, 0], 0) and np.allclose(r.strain[:, 1, 1], 0)
    assert r.strain[-1, 0, 2] * 2 == pytest.approx(0.05)


def test_2d_paths_run_in_plane_strain():
    m = make(MCC(1.2))
    sig, sv = m.initial_state(p0=50e3, e0=0.8)
    for path in (P.biaxial_drained(50e3, strain=0.02), P.constant_p_2d(50e3, strain=0.02),
                 P.k0_2d(strain=0.01), P.constant_volume_2d(strain=0.02)):
        r = run_path(m, path, sig, sv, n_steps=20)
        assert r.status == 0, path[0].name
        assert np.allclose(r.strain[:, 2, 2], 0.0)
    r = run_path(m, P.constant_p_2d(50e3, strain=0.02), sig, sv, n_steps=20)
    assert np.allclose(r.p, 50e3, rtol=1e-9)    # 2D p = (s11 + s22)/2


def test_driver_end_condition_on_stress_is_hit():
    m = make(MCC(1.2))
    sig, sv = m.initial_state(p0=100e3, e0=0.8)
    seg = P.Segment(3, strain_rate={"33": 1e-3, "12": 0, "13": 0, "23": 0},
                    stress={"11": 100e3, "22": 100e3}, end=P.EndCondition("q", 80e3))
    r = run_path(m, P.Path((seg,)), sig, sv, dstrain=2e-3)
    assert r.status == 0
    assert r.q[-1] == pytest.approx(80e3, rel=1e-8)
    assert np.all(r.q[:-1] < 80e3)


def _numba_and_python(monkeypatch, model, path, sig, sv, **kw):
    from grainlaw.constitutive import driver
    out = {}
    for numba_loop in (True, False):
        monkeypatch.setattr(driver, "NUMBA_LOOP", numba_loop)
        out[numba_loop] = run_path(model, path, sig, sv, **kw)
    return out[True], out[False]


def _same_run(a, b, rtol=1e-9):
    """The same rows within what 40-100 increments of the driver's tolerance (1e-10 of the
    stress level) allow, and the same Newton work: the two loops solve the same iteration
    with different 6 x 6 solvers (Gauss-Jordan and LAPACK), whose round-off may move a
    residual across the tolerance (on the sand model's cutting plane one increment takes 5
    iterations instead of 7, and the counts of the later ones shift by one increment)."""
    assert (a.status, a.message) == (b.status, b.message)
    assert a.stress.shape == b.stress.shape
    assert abs(int(a.iterations.sum()) - int(b.iterations.sum())) <= 0.05 * b.iterations.sum()
    scale = np.max(np.abs(b.stress))
    assert np.max(np.abs(a.stress - b.stress)) <= rtol * scale
    assert np.max(np.abs(a.strain - b.strain)) <= rtol * max(np.max(np.abs(b.strain)), 1e-3)


def _state_models():
    from grainlaw.constitutive import NorSand, SCASM
    from grainlaw.constitutive.sand import TOYOURA
    import dataclasses
    return {"MCC": (make(MCC(1.2)), None, 0.8),
            "S07-explicit": (make(SSurface(k=1.31, n=0.7, M_c=1.092, M_e=0.837)), "explicit", 0.8),
            "sand": (TOYOURA, None, 0.8),
            "sand-cutting-plane": (dataclasses.replace(TOYOURA, integrator="cutting_plane"),
                                   None, 0.8),
            "norsand": (NorSand(), None, 0.74),
            "scasm": (SCASM(), None, 0.8)}


@pytest.mark.parametrize("name", ["MCC", "S07-explicit", "sand", "sand-cutting-plane",
                                  "norsand", "scasm"])
def test_numba_loop_runs_the_python_iteration(monkeypatch, name):
    """The Numba loop over a segment's increments (``_driver_kernels.drive``) is the
    Python driver's Newton iteration: the same iterations per increment and the same
    rows to round-off, drained, undrained, stress-driven and mixed with a cut last step."""
    model, integ, e0 = _state_models()[name]
    sig, sv = model.initial_state(p0=100e3, e0=e0)
    for path in (P.triaxial_compression(100e3, strain=0.05), P.constant_volume(0.05),
                 P.isotropic(150e3) + P.constant_p(150e3, strain=0.03)):
        a, b = _numba_and_python(monkeypatch, model, path, sig, sv, integrator=integ,
                                 n_steps=40)
        assert a.status == 0, (name, a.message)
        _same_run(a, b)


def test_numba_loop_stops_as_the_python_driver(monkeypatch):
    """A path the model cannot follow stops at the same increment with the same status
    and message in both loops (stress control beyond the critical state), and the
    isotropic tip of the n = 0.7 S surface (a singular control Jacobian, minimum-norm
    steps, handed back to the Python driver) runs the same rows."""
    m, path, sig, sv = _beyond_critical()
    a, b = _numba_and_python(monkeypatch, m, path, sig, sv, n_steps=100)
    assert a.status == K.UNBOUNDED_STRAIN and len(a.p) < 101
    _same_run(a, b)
    m = make(SSurface(k=1.31, n=0.7, M_c=1.092, M_e=0.837))
    sig, sv = m.initial_state(p0=100e3, e0=0.8)
    path = P.isotropic(200e3) + P.isotropic(150e3) + P.constant_p(150e3, strain=0.05)
    from grainlaw.constitutive import driver
    handed, inc = [], driver._Runner.increment
    monkeypatch.setattr(driver._Runner, "increment",
                        lambda self, *a: handed.append(1) or inc(self, *a))
    a, b = _numba_and_python(monkeypatch, m, path, sig, sv, n_steps=40)
    assert a.status == 0
    assert 0 < len(handed) - (len(b.p) - 1) < len(b.p) - 1    # some, not all, handed back
    _same_run(a, b)


def _curve_error(r, ref, x, cols=("eta", "ev")):
    """Largest difference of ``r`` from ``ref`` at the axial strains ``x``, each column
    over the reference's scale (max |eta|, range of eps_v): the fit's own measure."""
    def on(res, c):
        return np.interp(x, res.strain[:, 2, 2], getattr(res, c))
    scale = dict(eta=np.max(np.abs(ref.eta)), ev=max(np.ptp(ref.ev), 1e-3))
    return max(np.max(np.abs(on(r, c) - on(ref, c))) / scale[c] for c in cols)


def test_richardson_extrapolation_is_second_order_on_nor_sand():
    """Nor-Sand's return is first order (H, G at the increment's start): on a dense
    drained TC to 20 % the plain runs' error halves with the increment, the extrapolated
    runs' falls fourfold (ratios 3-5 over 100 -> 200 -> 400), and at 200 increments the
    extrapolated run is ten times closer to the converged curve than the plain one.
    Reference: extrapolated at 6400 (error ~1e-6 of the scale by these ratios)."""
    from grainlaw.constitutive import NorSand
    m = NorSand(M_tc=1.25, chi_i=3.5, H0=150.0, I_r=250.0)
    sig, sv = m.initial_state(p0=100e3, e0=0.70)
    path = P.triaxial_compression(100e3, strain=0.2)
    x = np.linspace(0, 0.2, 41)
    ref = run_path(m, path, sig, sv, n_steps=6400, extrapolate=True)
    assert ref.status == 0
    plain = {n: _curve_error(run_path(m, path, sig, sv, n_steps=n), ref, x)
             for n in (100, 200, 400)}
    extra = {n: _curve_error(run_path(m, path, sig, sv, n_steps=n, extrapolate=True), ref, x)
             for n in (100, 200, 400)}
    for a, b in ((100, 200), (200, 400)):
        assert 1.6 < plain[a] / plain[b] < 2.5
        assert 3.0 < extra[a] / extra[b] < 5.5
    assert extra[200] < plain[200] / 10


def test_richardson_rows_pair_on_cut_and_stress_driven_segments():
    """Extrapolation pairs the rows of a stress-driven segment (n and 2n ramps), of a
    strain-driven one of unknown end (steps of dstrain, the last cut onto sigma_33 =
    400 kPa) and keeps the ramp's and the end condition's targets exact."""
    from grainlaw.constitutive import NorSand
    m = NorSand()
    sig, sv = m.initial_state(p0=100e3, e0=0.74)
    path = P.isotropic(150e3) + P.k0(end=P.EndCondition("s33", 400e3))
    a = run_path(m, path, sig, sv, n_steps=40, dstrain=2e-4)
    r = run_path(m, path, sig, sv, n_steps=40, dstrain=2e-4, extrapolate=True)
    assert r.status == 0 and r.stress.shape == a.stress.shape
    assert np.array_equal(r.segment, a.segment)
    assert r.stress[-1, 2, 2] == pytest.approx(400e3, rel=1e-8)
    lat = r.strain[40:, 0, 0]                                     # K0: no lateral strain
    assert np.all(np.abs(lat - lat[0]) < 1e-12)
    assert r.p[40] == pytest.approx(150e3, rel=1e-9)              # end of the ramp


def test_richardson_returns_a_run_that_stops_as_it_ran():
    """A path the model cannot follow is not extrapolated: the stopped run comes back
    with its status, message and rows."""
    m, path, sig, sv = _beyond_critical()
    a = run_path(m, path, sig, sv, n_steps=100)
    r = run_path(m, path, sig, sv, n_steps=100, extrapolate=True)
    assert r.status == a.status == K.UNBOUNDED_STRAIN
    assert r.message == a.message and np.array_equal(r.stress, a.stress)


def test_richardson_refuses_runs_that_do_not_pair():
    """``driver.richardson`` on its own: a stopped run, runs of other increments than n and
    2n, or a dimension other than 2 or 3 is a named ValueError, not a curve."""
    from grainlaw.constitutive.driver import richardson
    m, path, sig, sv = _beyond_critical()
    stopped = run_path(m, path, sig, sv, n_steps=100)
    ok = run_path(m, P.triaxial_compression(100e3, strain=0.02), sig, sv, n_steps=20)
    with pytest.raises(ValueError, match="coarse run stopped"):
        richardson(stopped, ok)
    with pytest.raises(ValueError, match="do not pair"):
        richardson(ok, run_path(m, P.triaxial_compression(100e3, strain=0.02), sig, sv,
                                n_steps=10))
    with pytest.raises(ValueError, match="dim must be 2 or 3"):
        richardson(ok, ok, dim=1)
