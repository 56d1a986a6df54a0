"""The Dafalias & Manzari (2004) sand model (constitutive.sand): elasticity and critical
state against closed forms, tangent against finite differences, drained/undrained
triaxial through the driver, liquefaction status, conventions and bad input."""
import numpy as np
import pytest

from grainlaw.constitutive import _kernels as K
from grainlaw.constitutive import run_path, paths
from grainlaw.constitutive.model import update, update_batch
from grainlaw.constitutive.sand import DafaliasManzari, TOYOURA, NSTATV_SAND, STATEV_NAMES_SAND
from test_integrators import _fd_tangent

M = TOYOURA


def _moduli(p, e, m=M):
    """Dafalias & Manzari (2004) hypoelasticity, written out independently."""
    G = m.G0 * m.p_a * (2.97 - e) ** 2 / (1 + e) * np.sqrt(p / m.p_a)
    return G, 2 * (1 + m.nu) / (3 * (1 - 2 * m.nu)) * G


def _on_cone(p0=200e3, e0=0.80, n=10, m=M):
    """A state of model ``m`` on the cone after a short drained-like compression."""
    sig, sv = m.initial_state(p0=p0, e0=e0)
    de = np.array([-0.5e-4, -0.5e-4, 1e-4, 0, 0, 0])
    for _ in range(n):
        sig, sv, _, st = update(sig, sv, de, m, convention="soil")
        assert st == 0
    return sig, sv


def test_elastic_response_closed_form():
    sig, sv = M.initial_state(p0=150e3, e0=0.85)
    G, Kb = _moduli(150e3, 0.85)
    # a small shear increment stays inside the cone (G gamma/p = 4e-4 < sqrt(2/3) m)
    g = 1e-6
    s, v, D, st = update(sig, sv, np.array([0, 0, 0, g, 0, 0]), M, convention="soil")
    assert st == 0 and v[22] == 0.0                      # elastic
    assert s[3] == pytest.approx(G * g, rel=1e-9)        # p does not change: exact
    assert np.allclose(s[:3], sig[:3], rtol=0, atol=1e-9)
    assert D[3, 3] == pytest.approx(G, rel=1e-12)
    assert D[0, 0] == pytest.approx(Kb + 4 * G / 3, rel=1e-12)
    assert D[0, 1] == pytest.approx(Kb - 2 * G / 3, rel=1e-12)


@pytest.mark.parametrize("integrator", ["explicit", "cutting_plane"])
def test_state_dependent_elasticity_closed_form(integrator):
    """e_g and c_k: G = G0 p_a (e_g - e)^2/(1 + e) (p/p_a)^n_e / (1 + c_k eta^2), K from
    nu, written out independently; checked where the update is elastic (a wide cone, a
    small increment) at an anisotropic stress (eta = 0.5), in both integrators."""
    m = DafaliasManzari(**{**M.__dict__, "m": 0.6, "e_g": 1.3, "c_k": 0.4, "n_e": 0.1,
                           "integrator": integrator})
    p0, q0, e0 = 150e3, 75e3, 0.6
    sig, sv = m.initial_state(p0=p0, e0=e0, q0=q0)
    eta = q0 / p0
    G = m.G0 * m.p_a * (1.3 - e0) ** 2 / (1 + e0) * (p0 / m.p_a) ** 0.1 / (1 + 0.4 * eta ** 2)
    g = 1e-7
    s, v, D, st = update(sig, sv, np.array([0, 0, 0, g, 0, 0]), m, convention="soil")
    assert st == 0 and v[22] == 0.0
    assert s[3] == pytest.approx(G * g, rel=1e-6)
    Kb = 2 * (1 + m.nu) / (3 * (1 - 2 * m.nu)) * G
    assert D[3, 3] == pytest.approx(G, rel=1e-6)
    assert D[0, 0] == pytest.approx(Kb + 4 * G / 3, rel=1e-6)
    # the defaults are the paper's: e_g = 2.97, c_k = 0
    assert (M.e_g, M.c_k) == (2.97, 0.0)
    with pytest.raises(ValueError, match="e_g"):
        m.initial_state(p0=p0, e0=1.4)


def test_tangent_against_finite_differences_state_dependent_elasticity():
    """With c_k > 0 the moduli change with eta; the continuum tangent is still the limit
    of the update's finite-difference Jacobian (first order in the increment)."""
    m = DafaliasManzari(**{**M.__dict__, "e_g": 1.6, "c_k": 0.5})
    sig, sv = _on_cone(m=m)
    rng = np.random.default_rng(3)
    dirn = np.array([-0.5, -0.5, 1.0, 0, 0, 0]) + 0.3 * rng.normal(size=6)
    errs = tangent_errors(m, sig, sv, dirn, (1e-6, 1e-7))
    assert errs[1] < 1e-2
    assert 5 < errs[0] / errs[1] < 20


def test_isotropic_compression_is_elastic_and_integrates_dp_K_deps():
    """Isotropic loading keeps r = alpha = 0 (never plastic in this model); p(eps_v)
    against an accurate quadrature of dp = K(p, e) d eps_v, e = (1+e0)exp(-eps_v) - 1."""
    from scipy.integrate import solve_ivp
    sig, sv = M.initial_state(p0=50e3, e0=0.9)
    r = run_path(M, paths.isotropic(800e3), sig, sv, n_steps=40)
    assert r.status == 0 and np.all(r.statev[1:, 22] == 0.0)
    ev = r.ev[-1]
    ref = solve_ivp(lambda t, p: [_moduli(p[0], (1.9) * np.exp(-t) - 1)[1]], (0, ev),
                    [50e3], rtol=1e-11, atol=1e-6).y[0, -1]
    # driver residual 1e-6 of the stress level, substep error control stol = 1e-4
    assert r.p[-1] == pytest.approx(800e3, rel=1e-5)
    assert ref == pytest.approx(800e3, rel=2e-4)


def tangent_errors(model, sig, sv, dirn, mags):
    """Largest entry of |D_fd − D| / max |D_fd| for increments dirn · mag: the returned
    tangent against the central-difference Jacobian of the update (step mag/100)."""
    errs = []
    for mag in mags:
        d0 = dirn * mag
        D = update(sig, sv, d0, model, convention="soil").ddsdde
        Dfd = _fd_tangent(model, sig, sv, d0, mag * 1e-2)
        errs.append(np.abs(Dfd - D).max() / np.abs(Dfd).max())
    return errs


def test_tangent_against_finite_differences():
    """The continuum tangent is the limit of the update's finite-difference Jacobian as
    the increment shrinks: the difference falls in proportion to the increment (first
    order), to below 1 % at 1e-7 strain."""
    sig, sv = _on_cone()
    rng = np.random.default_rng(2)
    dirn = np.array([-0.5, -0.5, 1.0, 0, 0, 0]) + 0.3 * rng.normal(size=6)
    errs = tangent_errors(M, sig, sv, dirn, (1e-6, 1e-7))
    assert errs[1] < 1e-2
    assert 5 < errs[0] / errs[1] < 20


@pytest.mark.slow
@pytest.mark.parametrize("e0, p0, contracts", [(0.96, 500e3, True), (0.831, 100e3, False)])
def test_drained_triaxial_loose_contracts_dense_dilates_and_reaches_critical_state(
        e0, p0, contracts):
    sig, sv = M.initial_state(p0=p0, e0=e0)
    r = run_path(M, paths.triaxial_compression(p0, strain=0.3), sig, sv, n_steps=150)
    assert r.status == 0
    assert (r.ev[-1] > 0) == contracts
    if not contracts:
        assert r.ev.max() > 0 and r.ev[-1] < r.ev.max() - 0.02  # contract, then dilate
        assert r.eta.max() > M.M + 0.05                         # peak above M
    psi = M.psi(r.e[-1], r.p[-1])
    # at 30 % axial strain the state is within 0.015 of the CSL and eta within 0.03 of M
    # (the dense sample is still dilating slowly)
    assert abs(psi) < 0.015
    assert r.eta[-1] == pytest.approx(M.M, abs=0.03)


@pytest.mark.parametrize("strain, Mtheta", [(0.3, TOYOURA.M), (-0.4, TOYOURA.c * TOYOURA.M)])
def test_undrained_critical_state_in_compression_and_extension(strain, Mtheta):
    """Undrained: eta -> M g(theta) (g = 1 compression, c extension) and psi -> 0."""
    sig, sv = M.initial_state(p0=300e3, e0=0.80)
    r = run_path(M, paths.constant_volume(strain=strain, rate=np.sign(strain) * 1e-3),
                 sig, sv, n_steps=200)
    assert r.status == 0
    assert np.allclose(r.ev, 0.0, atol=1e-12) and np.allclose(r.e, 0.80, atol=1e-12)
    assert r.eta[-1] == pytest.approx(Mtheta, rel=2e-3)
    assert abs(M.psi(r.e[-1], r.p[-1])) < 2e-3


def test_liquefaction_returns_a_status_never_nan():
    # static liquefaction of a very loose sample: p -> p_min under undrained compression
    sig, sv = M.initial_state(p0=100e3, e0=0.96)
    r = run_path(M, paths.constant_volume(strain=0.2), sig, sv, n_steps=200)
    assert r.status == K.LIQUEFIED
    assert np.all(np.isfinite(r.stress)) and np.all(np.isfinite(r.statev))
    # strain-controlled undrained cycles: p falls towards 0 (cyclic mobility); every
    # increment returns ok or LIQUEFIED and finite numbers
    sig, sv = M.initial_state(p0=100e3, e0=0.85)
    amp, nst, pmin = 2e-3, 25, np.inf
    for cyc in range(12):
        for sgn in (1, -1, -1, 1):
            x = sgn * amp / nst
            de = np.array([-x / 2, -x / 2, x, 0, 0, 0])
            for _ in range(nst):
                s, v, D, st = update(sig, sv, de, M, convention="soil", check=False)
                assert st in (K.OK, K.LIQUEFIED)
                assert np.all(np.isfinite(s)) and np.all(np.isfinite(v)) and np.all(np.isfinite(D))
                if st == K.OK:
                    sig, sv = s, v
                pmin = min(pmin, sig[:3].mean())
    assert pmin < 0.01 * 100e3
    # a state at p_min is refused with the status, the input state kept
    low = np.array([50.0, 50.0, 50.0, 0, 0, 0])
    s, v, D, st = update(low, sv, np.array([0, 0, 1e-4, 0, 0, 0]), M, convention="soil",
                         check=False)
    assert st == K.LIQUEFIED and np.array_equal(s, low)


def test_fe_convention_and_batch():
    sig, sv = _on_cone()
    de = np.array([-2e-5, -3e-5, 1e-4, 1e-5, 0, -1e-5])
    soil = update(sig, sv, de, M, convention="soil")
    fe = update(-sig, sv, -de, M)                      # Abaqus: tension positive
    assert np.allclose(fe.stress, -soil.stress, rtol=1e-14)
    assert np.allclose(fe.ddsdde, soil.ddsdde, rtol=1e-14)
    b = update_batch(np.tile(-sig, (3, 1)), np.tile(sv, (3, 1)), np.tile(-de, (3, 1)), M)
    assert np.allclose(b.stress, -soil.stress) and np.all(b.status == 0)
    assert len(STATEV_NAMES_SAND) == NSTATV_SAND == sv.size
    with pytest.raises(ValueError):
        update(sig, sv, np.array([np.nan, 0, 0, 0, 0, 0]), M, convention="soil")


@pytest.mark.parametrize("kw", [dict(G0=-1), dict(nu=0.5), dict(c=1.2), dict(m=2.0),
                                dict(xi=0), dict(h0=0), dict(p_min=-1), dict(c_z=-1),
                                dict(e_g=0.0), dict(e_g=11.0), dict(c_k=-0.1), dict(c_k=11.0)])
def test_bad_parameters_are_named_value_errors(kw):
    with pytest.raises(ValueError, match=list(kw)[0]):
        DafaliasManzari(**kw)


def test_bad_integrator_and_state():
    with pytest.raises(ValueError, match="integrator"):
        update(*M.initial_state(100e3, 0.8), np.zeros(6), M, integrator="implicit")
    with pytest.raises(ValueError, match="e0"):
        M.initial_state(100e3, -0.1)


# ------------------------------------------------------------------ noncoaxiality
def _n_and_dep(m, sig, sv, de):
    """n = (r - alpha)/||r - alpha|| before a small increment and the deviatoric plastic
    strain increment (tensor) it produces."""
    from grainlaw.constitutive.conventions import stress_to_tensor, strain_to_tensor
    from grainlaw.constitutive.sand import T_ALPHA, T_EPS_P
    p = sig[:3].mean()
    r = stress_to_tensor(sig) / p - np.eye(3) - stress_to_tensor(sv[T_ALPHA:T_ALPHA + 6])
    s, v, D, st = update(sig, sv, de, m, convention="soil")
    dep = strain_to_tensor(v[T_EPS_P:T_EPS_P + 6] - sv[T_EPS_P:T_EPS_P + 6])
    dep -= np.trace(dep) / 3 * np.eye(3)
    return r / np.linalg.norm(r), dep / np.linalg.norm(dep)


def _rotated_state(m):
    """A state during simple shear from K0 (principal axes rotating, cone loaded)."""
    sig, sv = m.initial_state(None, e0=0.75, stress=[142e3, 142e3, 200e3, 0, 0, 0], F0=1.0)
    r = run_path(m, paths.simple_shear(200e3, gamma=0.01), sig, sv, n_steps=20)
    assert r.status == 0
    from grainlaw.constitutive.conventions import tensor_to_stress
    return tensor_to_stress(r.stress[-1]), r.statev[-1]


def test_coaxial_with_the_fabric_term_off_and_not_with_it():
    """k_F = 0: the plastic strain increment is coaxial with n (R' = B n - C(n^2 - I/3)
    shares its eigenvectors), so n d eps^p = d eps^p n; with k_F != 0 it is not."""
    # small enough that n hardly turns within the increment (a 1e-10 strain moves r by
    # ~1e-7, 1e-5 of the cone radius)
    de = np.array([0, 0, 1e-10, 0, 2e-10, 0])
    comm = {}
    for kF in (0.0, -0.4):
        m = DafaliasManzari(k_F=kF, c_F=100.0)
        sig, sv = _rotated_state(m)
        n, dep = _n_and_dep(m, sig, sv, de)
        comm[kF] = np.linalg.norm(n @ dep - dep @ n)
    assert comm[0.0] < 1e-4
    assert comm[-0.4] > 1e-2


@pytest.mark.slow
def test_simple_shear_kinematics_and_noncoaxial_angle_against_dem():
    """Simple shear from K0 (sigma_v = 200 kPa, K0 = 0.71): lateral strains stay zero and
    sigma_33 constant; the calibrated fabric term gives alpha - beta within 3 deg of the
    DEM (runs 003, docs/microstructure.md: -10.7, -3.3, -1.5, -1.7 deg in the bands
    gamma = 0-2, 2-5, 5-10, 10-20 %) and |alpha - beta| <= 3 deg beyond 10 %."""
    import importlib.util, pathlib
    path = pathlib.Path(__file__).parents[2] / "studies" / "sand_noncoaxial.py"
    spec = importlib.util.spec_from_file_location("sand_noncoaxial", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    m = DafaliasManzari(k_F=bench.KF, c_F=bench.CF)
    g, a, b, d, r = bench.shear(m, 200, n=200)
    assert r.status == 0
    assert np.allclose(r.strain[:, 0, 0], 0, atol=1e-15)
    assert np.allclose(r.strain[:, 1, 1], 0, atol=1e-15)
    assert np.allclose(r.stress[:, 2, 2], 200e3, rtol=1e-5)
    band = bench.bands(g, d)
    assert np.all(np.abs(np.array(band[:4]) - bench.DEM[200][:4]) <= 3.0)
    assert np.all(np.abs(d[g > 0.1]) <= 3.0)
    assert band[0] < band[1] < band[2] < 0                 # decays with shear strain


def battery_inputs(seed=7, n=10000):
    """n random increments (log-uniform size 1e-6 to 1e-3, random directions incl. shear
    and unloading) from 40 states reached along random strain paths at 30 kPa to 3 MPa,
    loose to dense (explicit scheme): (stress, statev, increments), soil convention."""
    rng = np.random.default_rng(seed)
    S, V = [], []
    for k in range(40):
        p0 = 10 ** rng.uniform(np.log10(30e3), np.log10(3e6))
        sig, sv = M.initial_state(p0=p0, e0=rng.uniform(0.6, 0.98))
        d = rng.normal(size=6) * 1e-4
        for _ in range(rng.integers(1, 30)):
            s, v, _, st = update(sig, sv, d, M, convention="soil", check=False)
            if st != 0:
                break
            sig, sv = s, v
        S.append(sig)
        V.append(sv)
    idx = rng.integers(0, 40, n)
    dirn = rng.normal(size=(n, 6))
    dirn /= np.linalg.norm(dirn, axis=1)[:, None]
    de = dirn * 10 ** rng.uniform(-6, -3, n)[:, None]
    return np.array(S)[idx], np.array(V)[idx], de


def check_battery(model, r):
    """Every point ok or LIQUEFIED (95 % ok), never a NaN, the ok points inside or on the
    cone."""
    assert set(np.unique(r.status)) <= {K.OK, K.LIQUEFIED}
    assert np.mean(r.status == K.OK) > 0.95
    for a in (r.stress, r.statev, r.ddsdde):
        assert np.all(np.isfinite(a))
    ok = r.status == K.OK
    assert np.all(model.yield_value(r.stress[ok], r.statev[ok]) <= 1e-8)
    return ok


@pytest.mark.slow
def test_stability_battery_10000_random_increments():
    """``battery_inputs`` through the explicit scheme: ``check_battery``."""
    sig, sv, de = battery_inputs()
    check_battery(M, update_batch(sig, sv, de, M, convention="soil", check=False))


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["explicit", "cutting_plane"])
def test_stability_battery_state_dependent_elasticity(integrator):
    """The battery with the DEM-like elasticity (e_g = 1.4 above every void ratio there,
    c_k = 0.2, n_e = 0.1): ``check_battery`` in both integrators."""
    m = DafaliasManzari(**{**M.__dict__, "e_g": 1.4, "c_k": 0.2, "n_e": 0.1,
                           "integrator": integrator})
    sig, sv, de = battery_inputs()
    check_battery(m, update_batch(sig, sv, de, m, convention="soil", check=False))


def test_noncoaxiality_angles_closed_form():
    """alpha, beta of seed 003 eqs. 6-8 on constructed data: stress at 30 deg from the
    vertical (tan 60 = 2 s13/(s33 - s11)), plastic strain increments at 45 deg (pure
    d gamma^p_13): alpha - beta = -15 deg."""
    from types import SimpleNamespace
    from grainlaw.constitutive.sand import noncoaxiality, T_EPS_P
    S = np.zeros((3, 3, 3))
    S[:, 0, 0], S[:, 2, 2] = 100e3, 200e3
    S[:, 0, 2] = S[:, 2, 0] = 0.5 * np.tan(np.radians(60)) * 100e3
    sv = np.zeros((3, NSTATV_SAND))
    sv[:, T_EPS_P + 4] = [0.0, 1e-3, 2e-3]
    a, b, d = noncoaxiality(SimpleNamespace(stress=S, statev=sv))
    assert np.allclose(a, 30.0) and np.allclose(b, 45.0) and np.allclose(d, -15.0)


@pytest.mark.slow
def test_stress_controlled_undrained_cycles_mobility_and_flow():
    """Stress-controlled undrained cyclic triaxial (q = +-q_amp at constant volume): a
    dense sample (psi0 = -0.115, CSR = q_amp/2p0 = 0.15) reaches initial liquefaction
    (p < 5 % p0) within ten cycles yet keeps carrying the amplitude (cyclic mobility:
    dilation after each pass through the phase-transformation line); a loose one
    (psi0 = +0.045, CSR = 0.075) cannot hold q and flows before p ever falls that low.
    Every state on the way is finite."""
    from grainlaw.constitutive.sand import undrained_cyclic_triaxial
    sig, sv = M.initial_state(100e3, 0.80)
    assert M.psi(0.80, 100e3) < -0.1
    r = undrained_cyclic_triaxial(M, sig, sv, 30e3, n_cycles=10, steps_per_quarter=12)
    assert r.stopped == "completed"
    assert r.cycles_to_liquefaction is not None and r.cycles_to_liquefaction < 10
    assert np.all(np.isfinite(r.p)) and np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.statev))
    last = r.cycle == r.cycle.max()
    assert r.q[last].max() == pytest.approx(30e3, rel=1e-4)   # the amplitude still held
    assert r.p[last].max() > 0.2 * 100e3                     # and p recovers by dilation
    sig, sv = M.initial_state(100e3, 0.96)
    assert M.psi(0.96, 100e3) > 0.03
    r = undrained_cyclic_triaxial(M, sig, sv, 15e3, n_cycles=10, steps_per_quarter=12)
    assert r.stopped == "flow" and r.cycles_to_liquefaction is None
    assert np.all(np.isfinite(r.p)) and r.p.min() > 0.05 * 100e3
    with pytest.raises(ValueError, match="q_amp"):
        undrained_cyclic_triaxial(M, sig, sv, 0.0)
    with pytest.raises(ValueError, match="ru_limit"):
        undrained_cyclic_triaxial(M, sig, sv, 1e3, ru_limit=1.5)
    with pytest.raises(ValueError, match="n_cycles"):
        undrained_cyclic_triaxial(M, sig, sv, 1e3, n_cycles=float("nan"))
    with pytest.raises(ValueError, match="shape"):
        undrained_cyclic_triaxial(M, sig[:5], sv, 1e3)


def _loaded_on_cone():
    """Toyoura at e = 0.8 loaded drained-like from 100 kPa to eta = 0.6 (on the cone)."""
    sig, sv = M.initial_state(100e3, 0.8)
    step = np.array([-0.5e-4, -0.5e-4, 1e-4, 0, 0, 0])
    while (sig[2] - sig[0]) / sig[:3].mean() < 0.6:
        sig, sv, _, _ = update(sig, sv, step, M, convention="soil")
    return sig, sv


def test_algorithmic_tangent_is_the_derivative_of_the_update_and_newton_is_quadratic():
    """tangent="algorithmic" is d sigma_{n+1}/d Delta eps of the update at a finite
    increment (1e-3): it matches central differences of the update to 1e-5 (the
    continuum tangent differs by order one there), and a stress-controlled Newton
    iteration (all six components, as an FE code at one Gauss point) converges
    quadratically to 1e-12 in <= 6 iterations where the continuum tangent converges
    linearly (still above 1e-6 after 10)."""
    import dataclasses
    MA = dataclasses.replace(M, tangent="algorithmic")
    sig, sv = _loaded_on_cone()
    rng = np.random.default_rng(3)
    de = np.array([-0.5, -0.5, 1, 0, 0, 0]) * 1e-3 + 2e-4 * rng.normal(size=6)
    Dfd = _fd_tangent(M, sig, sv, de, 1e-6 * np.linalg.norm(de))
    r_alg = update(sig, sv, de, MA, convention="soil")
    r_con = update(sig, sv, de, M, convention="soil")
    assert np.array_equal(r_alg.stress, r_con.stress)       # same update, other tangent
    assert np.abs(r_alg.ddsdde - Dfd).max() / np.abs(Dfd).max() < 1e-5
    assert np.abs(r_con.ddsdde - Dfd).max() / np.abs(Dfd).max() > 0.1
    target = r_con.stress
    iters = {}
    for name, m in (("algorithmic", MA), ("continuum", M)):
        x = np.zeros(6)
        res = []
        for it in range(10):
            r = update(sig, sv, x, m, convention="soil")
            res.append(np.abs(r.stress - target).max() / 1e5)
            if res[-1] < 1e-12:
                break
            x = x - np.linalg.solve(r.ddsdde, r.stress - target)
        iters[name] = (it, res)
    it, res = iters["algorithmic"]
    assert res[-1] < 1e-12 and it <= 6
    assert res[-2] < 1e-4 and res[-1] < 10 * res[-2] ** 2 + 1e-13   # quadratic
    assert iters["continuum"][1][-1] > 1e-6
    with pytest.raises(ValueError, match="tangent"):
        DafaliasManzari(tangent="secant")
