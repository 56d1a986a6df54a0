"""Closed-form oracles: undrained MCC and OCC, drained MCC (Peric 2006 rate equations),
S-model = MCC for k = M, n = 1/2, critical state of the associated S-model."""
import numpy as np
import pytest
from scipy.integrate import quad

from constitutive import paths as P
from constitutive.driver import run_path
from constitutive.model import MCC, OCC, SSurface, update_batch
from conftest import make, LAM, KAP

LAMBDA = (LAM - KAP) / LAM


@pytest.mark.parametrize("n_steps, tol", [(2000, 1e-6), (20, 1e-3)])
def test_undrained_mcc_closed_form(n_steps, tol):
    M = 1.2
    m = make(MCC(M))
    sig, sv = m.initial_state(p0=100e3, e0=0.8)
    r = run_path(m, P.constant_volume(strain=0.3), sig, sv, n_steps=n_steps)
    assert r.status == 0
    assert np.max(np.abs(r.ev)) < 1e-15
    # p0/p = (1 + eta^2/M^2)^Lambda along the whole path (Wood 1990, eq. 7.21)
    p_ref = 100e3 / (1 + r.eta ** 2 / M ** 2) ** LAMBDA
    assert np.max(np.abs(r.p / p_ref - 1)) <= tol
    # failure: p_f = p0 2^-Lambda, q_f = M p_f, approached from above; 30 % axial strain
    # is past 1 - 1e-4 of the approach for these parameters
    pf = 100e3 * 2 ** (-LAMBDA)
    assert abs(r.p[-1] / pf - 1) <= 1e-4 and abs(r.q[-1] / (M * pf) - 1) <= 1e-4


def test_undrained_occ_closed_form():
    M = 1.2
    m = make(OCC(M))
    sig, sv = m.initial_state(p0=100e3, e0=0.8)
    r = run_path(m, P.constant_volume(strain=0.2), sig, sv, n_steps=400)
    assert r.status == 0
    p_ref = 100e3 * np.exp(-LAMBDA * r.eta / M)
    # the implicit integration is exact for this path (exponential elasticity and
    # hardening integrated exactly, state on the surface): only the Newton tolerance
    # and round-off remain
    assert np.max(np.abs(r.p / p_ref - 1)) <= 1e-8


def _eq_peric(q, M, G, v0, p0):
    """eps_q(q) of drained MCC triaxial compression (sigma_3 constant, p = p0 + q/3,
    constant G, lambda/v0 and kappa/v0) -- the rate equations behind Peric (2006):
    d eps_q^p = (lambda-kappa)/v0 * 2 eta/(M^2-eta^2) * d ln p_x, p_x = p (1 + eta^2/M^2)."""
    def integrand(x):
        p = p0 + x / 3
        eta = x / p
        px = p + x * x / (M * M * p)
        dpx = 1 / 3 + 2 * x / (M * M * p) - x * x / (3 * M * M * p * p)
        return (LAM - KAP) / v0 * 2 * eta / (M * M - eta * eta) * dpx / px
    return q / (3 * G) + quad(integrand, 0.0, q, epsabs=0, epsrel=1e-12, limit=200)[0]


def test_drained_mcc_peric():
    M, G, e0 = 1.2, 20e6, 0.8
    m = make(MCC(M), G=G, v_update=False)
    sig, sv = m.initial_state(p0=100e3, e0=e0)
    errs = []
    for n in (400, 800):
        r = run_path(m, P.triaxial_compression(100e3, strain=0.1), sig, sv, n_steps=n)
        assert r.status == 0
        ref = np.array([_eq_peric(q, M, G, 1 + e0, 100e3) for q in r.q[1:]])
        errs.append(np.max(np.abs(r.eq[1:] - ref)) / ref.max())
    # backward Euler is first order: the error must halve when the step halves (this is
    # what makes the comparison a test of the integrator and not of a fitted tolerance)
    assert errs[1] < 4e-3
    assert 1.7 < errs[0] / errs[1] < 2.3


def test_s_model_with_k_M_n_half_equals_mcc():
    rng = np.random.default_rng(3)
    M = 1.2
    mcc = make(MCC(M, 0.9))
    s = make(SSurface(k=M, n=0.5, M_c=M, M_e=0.9))
    N = 2000
    sig0, sv0 = mcc.initial_state(p0=100e3, e0=0.8, q0=60e3)
    sig = np.tile(sig0, (N, 1))
    sig[:, 3:] = rng.normal(size=(N, 3)) * 5e3
    sv = np.tile(sv0, (N, 1))
    sv[:, 0] = 1.02 * sv0[0]
    de = rng.normal(size=(N, 6)) * 3e-3
    de[:, 2] += 3e-3
    a = update_batch(sig, sv, de, mcc, convention="soil")
    b = update_batch(sig, sv, de, s, convention="soil")
    assert a.statev[:, 6].sum() > N / 4        # many plastic points
    # round-off: both Newton solves stop at normalised residuals <= 1e-12 of two
    # different (proportional) yield functions; the returned states agree to ~1e-11
    scale = np.abs(a.stress).max(axis=1, keepdims=True)
    assert np.max(np.abs(a.stress - b.stress) / scale) <= 1e-9
    assert np.max(np.abs(a.statev[:, 0] / b.statev[:, 0] - 1)) <= 1e-9
    Ds = np.abs(a.ddsdde).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(a.ddsdde - b.ddsdde) / Ds) <= 1e-7


def test_s_model_associated_critical_state():
    k, n = 1.31, 0.7
    m = make(SSurface(k=k, n=n), nu=0.3)
    sig, sv = m.initial_state(p0=100e3, e0=0.8)
    r = run_path(m, P.constant_volume(strain=0.6), sig, sv, n_steps=300)
    assert r.status == 0
    eta_cs = k * (n / (1 - n)) ** n
    # 60 % axial strain undrained is deep in the exponential approach (<1e-8 left)
    assert r.eta[-1] == pytest.approx(eta_cs, rel=1e-6)
    assert r.statev[-1, 0] / r.p[-1] == pytest.approx(1 / (1 - n), rel=1e-6)
    # drained at constant p: a slower approach; 200 % (small-strain) axial strain gets
    # within 1e-8 of the critical state
    r = run_path(m, P.constant_p(100e3, strain=2.0), sig, sv, n_steps=300)
    assert r.status == 0
    assert r.eta[-1] == pytest.approx(eta_cs, rel=1e-6)
    assert r.statev[-1, 0] / r.p[-1] == pytest.approx(1 / (1 - n), rel=1e-6)
