"""Numba kernels of the Nor-Sand model (constitutive.norsand): implicit (backward Euler)
return in l = ln p, Delta lambda = Delta eps_q^p, h = ln p_i with a local Newton, its
consistent tangent, subdivision on failure; status codes, never exceptions.

Layouts: props ``N_*`` (``NP`` floats), statev ``V_*`` (``NSV`` floats); see
constitutive.norsand for the equations.
"""
import math

import numpy as np
from numba import njit

from ._driver_kernels import drive
from ._kernels import OK, NO_CONVERGENCE, OUTSIDE_DOMAIN
from ._state_kernels import (_FM, csl, trial_state, lode_x3, inv3, write_stress, tangent,
                             deviator_q, run_batch, run_serial)

N_MTC, N_LODE, N_CHI, N_H0, N_HY, N_IR, N_A, N_GAM, N_LAM, N_XI, N_PREF, N_PMIN, N_TOL, \
    N_MAXIT, N_MAXSUB, N_HMIN = range(16)
NP = 16
V_PI, V_E, V_EVP, V_EQP, V_PSI, V_PSII, V_NIT, V_PLASTIC = range(8)
NSV = 8
NW = 24
X3_EPS = 1e-12


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def m_theta(x3, pr):
    """M(theta) of Jefferies & Shuttle (2002), M = M_tc - M_tc^2/(3 + M_tc)
    cos(3 theta/2 + pi/4) with theta = +30 deg in compression, written in sin 3theta:
    cos(3theta/2 + pi/4) = sqrt((1 - sin 3theta)/2); and dM/d sin3theta (0 within 1e-6 of
    compression, where the section has its Mohr-Coulomb-like corner). The square root
    amplifies the round-off of sin 3theta near compression (1e-16 -> 1e-8 in M): it is
    taken of 1 - sin3theta - 2e-12, clipped at 0, so that a triaxial state in round-off
    has M = M_tc exactly."""
    M = pr[N_MTC]
    if pr[N_LODE] == 0.0:
        return M, 0.0
    c = M * M / (3.0 + M)
    w = math.sqrt(max(0.5 * (1.0 - x3) - X3_EPS, 0.0))
    return M - c * w, (0.25 * c / w if w > 1e-6 else 0.0)


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def yield_ns(p, q, pi, M):
    """f = eta - M_i (1 - ln(p/p_i)) (stress-ratio units; N = 0, M_i = M(theta))."""
    if p <= 0.0:
        return 1.0
    return q / p - M * (1.0 - math.log(p / pi))


@njit(cache=True, fastmath=_FM, error_model="numpy")
def ns_step(sig, sv, de, pr, sig_out, sv_out, D, w, J, Ji):
    """One backward-Euler increment (sig may alias sig_out and sv sv_out)."""
    pin = sv[V_PI]
    en = sv[V_E]
    evp = sv[V_EVP]
    eqp = sv[V_EQP]
    pn = (sig[0] + sig[1] + sig[2]) / 3.0
    if not (pn > 0.0) or not (pin > 0.0) or not (en > 0.0):
        return OUTSIDE_DOMAIN
    Mtc = pr[N_MTC]
    chi = pr[N_CHI]
    a = pr[N_A]
    gam, lam, xi, pref = pr[N_GAM], pr[N_LAM], pr[N_XI], pr[N_PREF]
    tol = pr[N_TOL]
    G = pr[N_IR] * max(pn, pr[N_PMIN])
    s = w[0:6]
    grad = w[6:12]
    _, dev, qtr, e1, ltr, x3 = trial_state(sig, de, G, a, en, s, grad)
    if not (e1 > 0.0):
        return OUTSIDE_DOMAIN
    M, dM = m_theta(x3, pr)
    hn = math.log(pin)
    # beyond the nose of the surface (p > e p_i at eta = 0: isotropic loading) the image
    # pressure is dragged with the stress (no plastic strain; docs/state_models.md)
    drag = ltr > hn + 1.0
    if drag:
        hn = ltr - 1.0
    Ptr = math.exp(ltr)
    ftr = qtr / Ptr - M * (1.0 - ltr + hn)
    if ftr <= tol * M:
        write_stress(Ptr, 1.0, s, sig_out)
        # elastic: d l/d eps_v = a, q = q_tr (drag changes p_i only)
        tangent(D, Ptr, qtr, qtr, s, G, grad, a, 0.0, 0.0, 0.0, 1.0, 0.0)
        sv_out[V_PI] = math.exp(hn)
        sv_out[V_E] = e1
        sv_out[V_EVP] = evp
        sv_out[V_EQP] = eqp
        ec, _ = csl(Ptr, gam, lam, xi, pref)
        sv_out[V_PSI] = e1 - ec
        eci, _ = csl(math.exp(hn), gam, lam, xi, pref)
        sv_out[V_PSII] = e1 - eci
        sv_out[V_NIT] = 0.0
        sv_out[V_PLASTIC] = 0.0
        return OK
    # plastic modulus H = H0 - Hy psi at the start of the increment (J&B 2015), floored
    ecn, _ = csl(pn, gam, lam, xi, pref)
    H = max(pr[N_H0] - pr[N_HY] * (en - ecn), pr[N_HMIN])
    Hp = H * M / Mtc
    l = ltr
    lm = 0.0
    h = hn
    ehn = math.exp(hn)
    G3 = 3.0 * G
    conv = False
    nit = 0
    X = 1.0
    sc = 0.0
    for it in range(int(pr[N_MAXIT])):
        nit = it + 1
        P = math.exp(l)
        q = qtr - G3 * lm
        eta = q / P
        pi = math.exp(h)
        eci, sl = csl(pi, gam, lam, xi, pref)
        sc = -sl
        X = math.exp(l - h - chi * (e1 - eci) / Mtc)
        eh = ehn / pi
        r1 = l - ltr + a * (M - eta) * lm
        r2 = 1.0 - eh - lm * Hp * (X - 1.0)
        r3 = eta - M * (1.0 - l + h)
        J[0, 0] = 1.0 + a * lm * eta
        J[0, 1] = a * (M - eta) + a * lm * G3 / P
        J[0, 2] = 0.0
        J[1, 0] = -lm * Hp * X
        J[1, 1] = -Hp * (X - 1.0)
        J[1, 2] = eh + lm * Hp * X * (1.0 + chi * sc / Mtc)
        J[2, 0] = M - eta
        J[2, 1] = -G3 / P
        J[2, 2] = -M
        if abs(r1) <= tol and abs(r2) <= tol and abs(r3) <= tol * M:
            conv = True
            break
        if not inv3(J, Ji):
            break
        dl = Ji[0, 0] * r1 + Ji[0, 1] * r2 + Ji[0, 2] * r3
        dlm = Ji[1, 0] * r1 + Ji[1, 1] * r2 + Ji[1, 2] * r3
        dh = Ji[2, 0] * r1 + Ji[2, 1] * r2 + Ji[2, 2] * r3
        # damped steps in log space; lambda stays >= 0
        f = 1.0
        m = max(abs(dl), abs(dh))
        if m > 1.0:
            f = 1.0 / m
        l -= f * dl
        h -= f * dh
        lm_new = lm - f * dlm
        lm = lm_new if lm_new >= 0.0 else 0.5 * lm
        if not (math.isfinite(l) and math.isfinite(h) and math.isfinite(lm)):
            break
    P = math.exp(l)
    q = qtr - G3 * lm
    if not conv or q < 0.0 or lm <= 0.0:
        return NO_CONVERGENCE
    if not inv3(J, Ji):
        return NO_CONVERGENCE
    pi = math.exp(h)
    # sensitivities of (l, lambda) to the inputs (l_tr, q_tr, M, e_1, h_n): -J^-1 dR/dy
    # dR/dl_tr = (-1, 0, 0); dR/dq_tr = (-a lm/P, 0, 1/P);
    # dR/dM = (a lm, -lm H/M_tc (X - 1), -(1 - l + h)); dR/de1 = (0, lm Hp X chi/M_tc, 0);
    # dR/dh_n = (0, -exp(h_n - h), 0)
    eh = ehn / pi
    r_q0, r_q2 = -a * lm / P, 1.0 / P
    r_M0, r_M1, r_M2 = a * lm, -lm * H / Mtc * (X - 1.0), -(1.0 - l + h)
    r_e1 = lm * Hp * X * chi / Mtc
    r_h1 = -eh
    l_ltr = Ji[0, 0]
    m_ltr = Ji[1, 0]
    l_q = -(Ji[0, 0] * r_q0 + Ji[0, 2] * r_q2)
    m_q = -(Ji[1, 0] * r_q0 + Ji[1, 2] * r_q2)
    l_M = -(Ji[0, 0] * r_M0 + Ji[0, 1] * r_M1 + Ji[0, 2] * r_M2)
    m_M = -(Ji[1, 0] * r_M0 + Ji[1, 1] * r_M1 + Ji[1, 2] * r_M2)
    l_e = -Ji[0, 1] * r_e1
    m_e = -Ji[1, 1] * r_e1
    l_h = -Ji[0, 1] * r_h1
    m_h = -Ji[1, 1] * r_h1
    dhn = a if drag else 0.0
    de1 = -(1.0 + e1)
    lv = l_ltr * a + l_e * de1 + l_h * dhn
    mv = m_ltr * a + m_e * de1 + m_h * dhn
    tangent(D, P, q, qtr, s, G, grad, lv, l_q, l_M * dM, -G3 * mv, 1.0 - G3 * m_q,
            -G3 * m_M * dM)
    write_stress(P, q / qtr, s, sig_out)
    sv_out[V_PI] = pi
    sv_out[V_E] = e1
    sv_out[V_EVP] = evp + (ltr - l) / a
    sv_out[V_EQP] = eqp + lm
    ec, _ = csl(P, gam, lam, xi, pref)
    sv_out[V_PSI] = e1 - ec
    eci, _ = csl(pi, gam, lam, xi, pref)
    sv_out[V_PSII] = e1 - eci
    sv_out[V_NIT] = nit
    sv_out[V_PLASTIC] = 1.0
    return OK


@njit(cache=True, parallel=True, fastmath=_FM, error_model="numpy")
def ns_batch(sig, sv, de, pr, sig_out, sv_out, D, status):
    """Nor-Sand over N points (see ``_state_kernels.run_batch``)."""
    run_batch(ns_step, sig, sv, de, pr, sig_out, sv_out, D, status, NW, int(pr[N_MAXSUB]),
              V_NIT, V_PLASTIC)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def ns_yield_batch(sig, sv, pr, out):
    w = np.empty(12)
    for k in range(sig.shape[0]):
        s = w[0:6]
        p, q = deviator_q(sig[k], s)
        x3 = lode_x3(s, q, w[6:12])
        M, _ = m_theta(x3, pr)
        out[k] = yield_ns(p, q, sv[k, V_PI], M)


# ====================================================================== driver
# The driver's Newton loop (``_driver_kernels.drive``) on one point: ns_serial, the
# batch on one thread (``_state_kernels.run_serial``).
@njit(cache=True, fastmath=_FM, error_model="numpy")
def ns_serial(sig, sv, de, pr, sig_out, sv_out, D, status):
    run_serial(ns_step, sig, sv, de, pr, sig_out, sv_out, D, status, NW, int(pr[N_MAXSUB]),
               V_NIT, V_PLASTIC)


@njit(cache=True, error_model="numpy")
def drive_ns(args):
    return drive(ns_serial, args)


DRIVES = {ns_batch: drive_ns}   # the kernel batch_kernel() names
