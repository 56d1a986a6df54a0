"""The two extensions of the Dafalias–Manzari model (constitutive.sand): the elastic
exponent n_e (G ∝ (p/p_a)^n_e) and the Lode dependence of the peak, c_nb. Closed forms
and quadratures written out here, independently of the kernels."""
import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from grainlaw.constitutive import run_path, paths
from grainlaw.constitutive.conventions import tensor_to_stress
from grainlaw.constitutive.model import update
from grainlaw.constitutive.sand import DafaliasManzari, TOYOURA

INTEGRATORS = ("explicit", "cutting_plane")


def _K(p, e, m):
    G = m.G0 * m.p_a * (2.97 - e) ** 2 / (1 + e) * (p / m.p_a) ** m.n_e
    return 2 * (1 + m.nu) / (3 * (1 - 2 * m.nu)) * G


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("n_e", [0.0, 0.12, 1 / 3])
def test_isotropic_path_integrates_dp_K_deps_for_any_exponent(n_e, integrator):
    """Isotropic loading and unloading is elastic; p(eps_v) against an accurate
    quadrature of dp = K(p, e) d eps_v with K ∝ p^n_e, e = (1 + e0) exp(-eps_v) - 1."""
    m = dataclasses.replace(TOYOURA, n_e=n_e, integrator=integrator)
    e0 = 0.8
    sig, sv = m.initial_state(p0=100e3, e0=e0)
    for target in (400e3, 150e3):
        r = run_path(m, paths.isotropic(target), sig, sv, n_steps=40)
        assert r.status == 0 and np.all(r.statev[1:, 22] == 0.0)
        ev0 = 0.0 if target == 400e3 else ev_load
        ev = r.ev[-1] + ev0
        ref = solve_ivp(lambda t, p: [_K(p[0], (1 + e0) * np.exp(-t) - 1, m)],
                        (0.0, ev), [100e3], rtol=1e-11, atol=1e-6).y[0, -1]
        # the driver's stress residual is 1e-6 of the stress level; the void ratio at
        # the mean of each increment (40 of them) costs < 1e-4 of p
        assert ref == pytest.approx(target, rel=1e-4)
        sig, sv = tensor_to_stress(r.stress[-1]), r.statev[-1]
        ev_load = ev


def test_exponent_zero_gives_a_pressure_independent_bulk_modulus():
    """n_e = 0: K depends on e only, so the secant bulk modulus from 100 to 400 kPa
    equals the tangent one but for the void-ratio factor (2.97 − e)²/(1 + e), which grows
    by ≈ 2 % over the path's ε_v ≈ 1.2 %; with n_e = 1/2 the secant is ∫ = 1.5 times it."""
    def secant(n_e):
        m = dataclasses.replace(TOYOURA, n_e=n_e)
        sig, sv = m.initial_state(p0=100e3, e0=0.8)
        r = run_path(m, paths.isotropic(400e3), sig, sv, n_steps=40)
        k0 = _K(100e3, 0.8, m)
        return 300e3 / r.ev[-1] / k0
    assert secant(0.0) == pytest.approx(1.0, abs=0.03)
    assert secant(0.5) == pytest.approx(1.5, abs=0.045)


def test_default_exponent_and_c_nb_are_the_papers_model_bit_for_bit():
    """n_e = 1/2 and c_nb = 1 are the published model: a drained TC is the same with the
    two fields given as with the defaults, and a nearby value changes it."""
    base = TOYOURA
    same = dataclasses.replace(TOYOURA, n_e=0.5, c_nb=1.0)
    sig, sv = base.initial_state(p0=100e3, e0=0.8)
    a = run_path(base, paths.triaxial_compression(100e3, strain=0.05), sig, sv, n_steps=40)
    b = run_path(same, paths.triaxial_compression(100e3, strain=0.05), sig, sv, n_steps=40)
    assert np.array_equal(a.stress, b.stress)
    c = run_path(dataclasses.replace(TOYOURA, n_e=0.45),
                 paths.triaxial_compression(100e3, strain=0.05), sig, sv, n_steps=40)
    assert not np.allclose(a.stress, c.stress, rtol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("n_e, strain", [(0.0, 0.8), (0.5, 0.3)])
def test_undrained_critical_state_is_reached_with_any_exponent(n_e, strain):
    """A dense sample at constant volume climbs to the critical state; with K independent
    of p it climbs more slowly (p' − p0 ≈ K ε_v^p, not exponential in ε_v^p): still at
    η = 1.27 at 30 % where n_e = 1/2 has arrived, at M by 80 %."""
    m = dataclasses.replace(TOYOURA, n_e=n_e, integrator="cutting_plane")
    sig, sv = m.initial_state(p0=300e3, e0=0.80)
    r = run_path(m, paths.constant_volume(strain=strain), sig, sv, n_steps=int(500 * strain))
    assert r.status == 0
    assert r.eta[-1] == pytest.approx(m.M, rel=3e-3)
    assert abs(m.psi(r.e[-1], r.p[-1])) < 3e-3


def _peak(m, strain):
    sig, sv = m.initial_state(p0=100e3, e0=0.75)
    path = (paths.triaxial_compression(100e3, strain=strain) if strain > 0
            else paths.axial_extension(100e3, strain=-strain))
    r = run_path(m, path, sig, sv, n_steps=120)
    assert r.status == 0
    return np.abs(r.eta).max(), r


@pytest.mark.slow
def test_c_nb_lowers_the_extension_peak_and_leaves_compression_and_critical_state():
    """c_nb scales n_b by 1 in compression (cos 3θ = 1) and by c_nb in extension: the TC
    curve is unchanged (to round-off), the dense TE peak falls, and the critical state in
    extension is still η = c M at ψ = 0."""
    m1 = dataclasses.replace(TOYOURA, integrator="cutting_plane")
    m2 = dataclasses.replace(m1, c_nb=0.5)
    tc1, r1 = _peak(m1, 0.2)
    tc2, r2 = _peak(m2, 0.2)
    # cos 3θ of a driven TC is 1 to round-off, not exactly
    np.testing.assert_allclose(r2.stress, r1.stress, rtol=1e-8, atol=1e-3)
    te1, s1 = _peak(m1, -0.3)
    te2, s2 = _peak(m2, -0.3)
    assert te2 < te1 - 0.02
    assert te2 > m1.c * m1.M
    # undrained extension from the same state reaches η = c M, ψ = 0 with c_nb = 0.5
    sig, sv = m2.initial_state(p0=300e3, e0=0.80)
    r = run_path(m2, paths.constant_volume(strain=-0.4, rate=-1e-3), sig, sv, n_steps=200)
    assert r.status == 0
    assert abs(r.eta[-1]) == pytest.approx(m2.c * m2.M, rel=2e-3)
    assert abs(m2.psi(r.e[-1], r.p[-1])) < 2e-3


@pytest.mark.parametrize("kw", [dict(n_e=-0.1), dict(n_e=1.0), dict(c_nb=0.0),
                                dict(c_nb=2.5), dict(n_e=float("nan"))])
def test_bad_extension_parameters_are_named(kw):
    with pytest.raises(ValueError, match=list(kw)[0]):
        DafaliasManzari(**kw)


@pytest.mark.parametrize("n_e", [0.0, 0.2])
def test_tangent_against_finite_differences_with_exponent(n_e):
    from test_sand import tangent_errors, _on_cone
    m = dataclasses.replace(TOYOURA, n_e=n_e, c_nb=0.7)
    sig, sv = _on_cone(m=m)
    rng = np.random.default_rng(3)
    dirn = np.array([-0.5, -0.5, 1.0, 0, 0, 0]) + 0.3 * rng.normal(size=6)
    errs = tangent_errors(m, sig, sv, dirn, (1e-6, 1e-7))
    assert errs[1] < 1e-2


def test_n_p_scales_the_dilatancy_by_the_pressure_factor():
    """A_d = A0 (p/p_a)^-n_p: at the state's p, n_p with A0 (p/p_a)^n_p is the same model
    as n_p = 0 with A0 (the same update to round-off); the same n_p with A0 is not, and
    the isotropic (elastic) path does not feel n_p at all."""
    base = dataclasses.replace(TOYOURA, c_nb=1.0)
    sig, sv = base.initial_state(p0=200e3, e0=0.8)
    de = np.array([-0.5e-4, -0.5e-4, 1e-4, 0, 0, 0])
    for _ in range(10):
        sig, sv, _, st = update(sig, sv, de, base, convention="soil")
    p = sig[:3].mean()
    a = 0.3
    same = dataclasses.replace(base, n_p=a, A0=base.A0 * (p / base.p_a) ** a)
    other = dataclasses.replace(base, n_p=a)
    d1 = np.array([-0.5e-6, -0.5e-6, 1e-6, 0, 0, 0])
    r0 = update(sig, sv, d1, base, convention="soil")
    r1 = update(sig, sv, d1, same, convention="soil")
    r2 = update(sig, sv, d1, other, convention="soil")
    assert r0.status == r1.status == r2.status == 0 and r0.statev[22] == 1.0
    np.testing.assert_allclose(r1.stress, r0.stress, rtol=1e-9)
    assert not np.allclose(r2.stress, r0.stress, rtol=1e-9, atol=0)
    s0, v0 = base.initial_state(p0=100e3, e0=0.8)
    i0 = run_path(base, paths.isotropic(300e3), s0, v0, n_steps=10)
    i1 = run_path(other, paths.isotropic(300e3), s0, v0, n_steps=10)
    assert np.array_equal(i0.stress, i1.stress)
