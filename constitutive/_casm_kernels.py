"""Numba kernels of the S/CASM model (constitutive.casm): implicit (backward Euler) return
in l = ln p and Delta lambda = Delta eps_q^p with a local Newton (the surface size is a
function of the end state, so no hardening unknown), a closed-form return to the vertex
of the surface, the consistent tangent, subdivision on failure; status codes, never
exceptions.

Layouts: props ``C_*`` (``NP`` floats), statev ``V_*`` (``NSV`` floats); equations in
constitutive.casm.
"""
import math

import numpy as np
from numba import njit

from ._driver_kernels import drive
from ._kernels import OK, NO_CONVERGENCE, OUTSIDE_DOMAIN, lode
from ._state_kernels import (_FM, csl, trial_state, lode_x3, write_stress, tangent, deviator_q,
                             run_batch, run_serial)

C_M, C_ALPHA, C_K, C_N, C_LNR, C_PSIREF, C_KAP, C_GAM, C_LAM, C_XI, C_PREF, C_CG, C_PMIN, \
    C_TOL, C_MAXIT, C_MAXSUB = range(16)
NP = 16
V_PX, V_E, V_EVP, V_EQP, V_PSI, V_NIT, V_PLASTIC = range(7)
NSV = 7
NW = 20
# tension cutoff eta <= ETA_T (sigma_3 = 0 in triaxial compression at eta = 3; Lode
# independent, so conservative in extension), below Rowe's pole for M < 3
ETA_T = 2.97


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def rowe(eta, M):
    """Rowe's stress-dilatancy in triaxial form (Rowe 1962; the flow rule of Yu 1998,
    there with the CASM plastic potential): D = d eps_v^p/d eps_q^p = 9 (M - eta)/(9 + 3 M - 2 eta M);
    returns (D, dD/deta, dD/dM)."""
    dd = 9.0 + 3.0 * M - 2.0 * eta * M
    D = 9.0 * (M - eta) / dd
    return (D, (-9.0 * dd + 18.0 * M * (M - eta)) / (dd * dd),
            (9.0 * dd - 9.0 * (M - eta) * (3.0 - 2.0 * eta)) / (dd * dd))


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def ypow(eta, kt, n):
    """Y = (eta/k_theta)^(1/n) and dY/deta (0 for eta <= 0)."""
    if eta <= 0.0:
        return 0.0, 0.0
    Y = math.exp(math.log(eta / kt) / n)
    return Y, Y / (n * eta)


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def px_of(P, e, pr):
    """Surface size p_x = r p exp(-psi/psi_ref) of the state (p, e): the state-parameter
    spacing (CASM's, Yu 1998, with psi_ref = lambda - kappa there)."""
    ec, _ = csl(P, pr[C_GAM], pr[C_LAM], pr[C_XI], pr[C_PREF])
    return P * math.exp(pr[C_LNR] - (e - ec) / pr[C_PSIREF])


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def write_sv(sv_out, P, e1, evp, eqp, psi, nit, plastic, pr):
    sv_out[V_PX] = px_of(P, e1, pr)
    sv_out[V_E] = e1
    sv_out[V_EVP] = evp
    sv_out[V_EQP] = eqp
    sv_out[V_PSI] = psi
    sv_out[V_NIT] = nit
    sv_out[V_PLASTIC] = plastic


@njit(cache=True, fastmath=_FM, error_model="numpy")
def cone_return(s, grad, qtr, ltr, a, G, e1, Mt, dg, evp, eqp, pr, sig_out, sv_out, D,
                w):
    """Return to the tension cutoff eta = ETA_T with Rowe's dilatancy D_t = D(ETA_T) < 0:
    phi(lm) = q_tr - 3 G lm - ETA_T p_tr exp(-a D_t lm) = 0, monotone in lm on
    [0, q_tr/(3G)] (safeguarded Newton). OUTSIDE_DOMAIN if the end state is outside the
    S surface (a corner, not handled)."""
    G3 = 3.0 * G
    Dt, _, DM = rowe(ETA_T, Mt)
    Ptr = math.exp(ltr)
    lo, hi = 0.0, qtr / G3
    lm = 0.0
    conv = False
    P = Ptr
    dphi = -G3
    nit = 0
    for it in range(int(pr[C_MAXIT]) * 2):
        nit = it + 1
        P = Ptr * math.exp(-a * Dt * lm)
        phi = qtr - G3 * lm - ETA_T * P
        dphi = -G3 + a * Dt * ETA_T * P
        if abs(phi) <= pr[C_TOL] * ETA_T * P:
            conv = True
            break
        if phi > 0.0:
            lo = lm
        else:
            hi = lm
        lm_new = lm - phi / dphi
        lm = lm_new if lo < lm_new < hi else 0.5 * (lo + hi)
    if not conv or not (dphi < 0.0):
        return NO_CONVERGENCE
    q = qtr - G3 * lm
    l = math.log(P)
    ec, _ = csl(P, pr[C_GAM], pr[C_LAM], pr[C_XI], pr[C_PREF])
    gl = Mt / pr[C_M]
    Y, _ = ypow(q / P, pr[C_K] * gl, pr[C_N])
    if math.log(1.0 + Y) - pr[C_LNR] + (e1 - ec) / pr[C_PSIREF] > pr[C_TOL]:
        w[18] = l                 # a start for the S-surface return (casm_step)
        w[19] = lm
        return OUTSIDE_DOMAIN
    m_ltr = ETA_T * P / dphi
    m_q = -1.0 / dphi
    m_M = -(a * lm * ETA_T * P * DM) / dphi
    l_ltr = 1.0 - a * Dt * m_ltr
    l_q = -a * Dt * m_q
    l_M = -a * Dt * m_M - a * lm * DM
    dMx = pr[C_M] * dg
    tangent(D, P, q, qtr, s, G, grad, a * l_ltr, l_q, l_M * dMx, -G3 * a * m_ltr,
            1.0 - G3 * m_q, -G3 * m_M * dMx)
    write_stress(P, q / qtr, s, sig_out)
    write_sv(sv_out, P, e1, evp + (ltr - l) / a, eqp + lm, e1 - ec,
             nit, 1.0, pr)
    return OK


@njit(cache=True, fastmath=_FM, error_model="numpy")
def casm_step(sig, sv, de, pr, sig_out, sv_out, D, w, J, Ji):
    """One backward-Euler increment (sig may alias sig_out and sv sv_out; J, Ji unused:
    the common step signature of ``_state_kernels.update_point``)."""
    en = sv[V_E]
    evp = sv[V_EVP]
    eqp = sv[V_EQP]
    pn = (sig[0] + sig[1] + sig[2]) / 3.0
    if not (pn > 0.0) or not (en > 0.0):
        return OUTSIDE_DOMAIN
    gam, lam, xi, pref = pr[C_GAM], pr[C_LAM], pr[C_XI], pr[C_PREF]
    n = pr[C_N]
    lnr = pr[C_LNR]
    psr = pr[C_PSIREF]
    tol = pr[C_TOL]
    a = (1.0 + en) / pr[C_KAP]
    G = pr[C_CG] * a * max(pn, pr[C_PMIN])
    G3 = 3.0 * G
    s = w[0:6]
    grad = w[6:12]
    _, dev, qtr, e1, ltr, x3 = trial_state(sig, de, G, a, en, s, grad)
    if not (e1 > 0.0):
        return OUTSIDE_DOMAIN
    g, dg = lode(x3, pr[C_ALPHA])
    Mt = pr[C_M] * g
    kt = pr[C_K] * g
    Ptr = math.exp(ltr)
    ec, sl = csl(Ptr, gam, lam, xi, pref)
    Y, _ = ypow(qtr / Ptr, kt, n)
    ftr = math.log(1.0 + Y) - lnr + (e1 - ec) / psr
    if ftr <= tol and qtr <= ETA_T * Ptr:
        write_stress(Ptr, 1.0, s, sig_out)
        tangent(D, Ptr, qtr, qtr, s, G, grad, a, 0.0, 0.0, 0.0, 1.0, 0.0)
        write_sv(sv_out, Ptr, e1, evp, eqp, e1 - ec,
                 0.0, 0.0, pr)
        return OK
    # vertex (q = 0): the normal compression line psi = psi_ref ln r, in closed form
    y = (gam + psr * lnr - e1) / lam
    if y > 0.0:
        lv = math.log(pref) + (y if xi == 0.0 else math.log(y) / xi)
        mu = (ltr - lv) / a
        D0 = 9.0 * Mt / (9.0 + 3.0 * Mt)
        if mu > 0.0 and qtr * D0 <= G3 * mu:
            P = math.exp(lv)
            ec, sl = csl(P, gam, lam, xi, pref)
            # l depends on e_1 only: dl/d eps_v = -(1 + e_1) dl/de_1 = (1 + e_1)/(-sl)
            tangent(D, P, 0.0, qtr, s, G, grad, (1.0 + e1) / (-sl), 0.0, 0.0, 0.0, 0.0,
                    0.0)
            write_stress(P, 0.0, s, sig_out)
            write_sv(sv_out, P, e1, evp + mu, eqp + qtr / G3, e1 - ec,
                     1.0, 1.0, pr)
            return OK
    if ftr <= tol:
        st = cone_return(s, grad, qtr, ltr, a, G, e1, Mt, dg, evp, eqp, pr, sig_out,
                         sv_out, D, w)
        if st != OUTSIDE_DOMAIN:
            return st
    # eta must stay below Rowe's pole (9 + 3M)/(2M) (and below 3: a tensile principal
    # stress in compression)
    etamax = 0.99 * min(3.0, (9.0 + 3.0 * Mt) / (2.0 * Mt))
    # the Newton starts from the trial state, then (where that fails on the cutoff and the
    # cutoff return ends outside the S surface) from the cutoff return's state
    for start in range(2):
        if start == 0:
            l = ltr
            lm = 0.0
        else:
            st = cone_return(s, grad, qtr, ltr, a, G, e1, Mt, dg, evp, eqp, pr, sig_out,
                             sv_out, D, w)
            if st != OUTSIDE_DOMAIN:
                return st
            l = w[18]
            lm = w[19]
        conv = False
        capped = False
        nit = 0
        j00 = j01 = j10 = j11 = 0.0
        Dv = Deta = DM = Y = Yeta = sc = 0.0
        for it in range(int(pr[C_MAXIT])):
            nit = it + 1
            P = math.exp(l)
            q = qtr - G3 * lm
            eta = q / P
            if eta > etamax:
                eta = etamax
                capped = True
            Dv, Deta, DM = rowe(eta, Mt)
            Y, Yeta = ypow(eta, kt, n)
            ec, sl = csl(P, gam, lam, xi, pref)
            sc = -sl
            r1 = l - ltr + a * Dv * lm
            r2 = math.log(1.0 + Y) - lnr + (e1 - ec) / psr
            j00 = 1.0 - a * lm * Deta * eta
            j01 = a * Dv - a * lm * Deta * G3 / P
            j10 = -Yeta * eta / (1.0 + Y) + sc / psr
            j11 = -Yeta * G3 / (P * (1.0 + Y))
            if abs(r1) <= tol and abs(r2) <= tol:
                conv = True
                break
            det = j00 * j11 - j01 * j10
            if not (abs(det) > 1e-300):
                break
            dl = (j11 * r1 - j01 * r2) / det
            dlm = (j00 * r2 - j10 * r1) / det
            f = 1.0 / abs(dl) if abs(dl) > 1.0 else 1.0
            l -= f * dl
            lm_new = lm - f * dlm
            lm = lm_new if lm_new >= 0.0 else 0.5 * lm
            if lm * G3 > qtr:
                lm = qtr / G3
            if not (math.isfinite(l) and math.isfinite(lm)):
                break
        P = math.exp(l)
        q = qtr - G3 * lm
        if not conv or q < 0.0 or lm <= 0.0 or q / P >= etamax:
            # a return that needed eta beyond the cutoff goes to the cutoff cone
            if start == 0 and (capped or q / P >= etamax):
                continue
            return OUTSIDE_DOMAIN if capped else NO_CONVERGENCE
        break
    det = j00 * j11 - j01 * j10
    if not (abs(det) > 1e-300):
        return NO_CONVERGENCE
    i00, i01, i10, i11 = j11 / det, -j01 / det, -j10 / det, j00 / det
    # sensitivities of (l, lambda) to the inputs: -J^-1 dR/dy, with dR/dl_tr = (-1, 0),
    # dR/de_1 = (0, 1/psi_ref), dR/dq_tr = (a lm D_eta/P, Y_eta/((1+Y) P)),
    # dR/dx3 = (a lm D_M M_c dg, -Y dg/(n g (1+Y)))
    rq0, rq1 = a * lm * Deta / P, Yeta / ((1.0 + Y) * P)
    rx0, rx1 = a * lm * DM * pr[C_M] * dg, -Y * dg / (n * g * (1.0 + Y))
    re1 = 1.0 / psr
    lv = i00 * a - i01 * re1 * (-(1.0 + e1))
    mv = i10 * a - i11 * re1 * (-(1.0 + e1))
    lq = -(i00 * rq0 + i01 * rq1)
    mq = -(i10 * rq0 + i11 * rq1)
    lx = -(i00 * rx0 + i01 * rx1)
    mx = -(i10 * rx0 + i11 * rx1)
    tangent(D, P, q, qtr, s, G, grad, lv, lq, lx, -G3 * mv, 1.0 - G3 * mq, -G3 * mx)
    write_stress(P, q / qtr, s, sig_out)
    ec, _ = csl(P, gam, lam, xi, pref)
    write_sv(sv_out, P, e1, evp + (ltr - l) / a, eqp + lm, e1 - ec,
             nit, 1.0, pr)
    return OK


@njit(cache=True, parallel=True, fastmath=_FM, error_model="numpy")
def casm_batch(sig, sv, de, pr, sig_out, sv_out, D, status):
    """S/CASM over N points (see ``_state_kernels.run_batch``)."""
    run_batch(casm_step, sig, sv, de, pr, sig_out, sv_out, D, status, NW,
              int(pr[C_MAXSUB]), V_NIT, V_PLASTIC)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def casm_yield_batch(sig, sv, pr, out):
    """Seed-000 surface in the normalised form of the S model (constitutive._kernels
    fnorm): (p (q/(k p))^(1/n) + p - p_x)/p_x, with p_x = r p exp(-psi/psi_ref) of the
    state's (p, e) -- the surface of the state, not the statev p_x (a record); with the
    tension cutoff: the larger of the two (0 on either surface)."""
    w = np.empty(12)
    for k in range(sig.shape[0]):
        s = w[0:6]
        p, q = deviator_q(sig[k], s)
        if not (p > 0.0):
            out[k] = 1.0
            continue
        x3 = lode_x3(s, q, w[6:12])
        g, _ = lode(x3, pr[C_ALPHA])
        Y, _ = ypow(q / p, pr[C_K] * g, pr[C_N])
        px = px_of(p, sv[k, V_E], pr)
        out[k] = max((p * (1.0 + Y) - px) / px, q / (ETA_T * p) - 1.0)


# ====================================================================== driver
# The driver's Newton loop (``_driver_kernels.drive``) on one point: casm_serial, the
# batch on one thread (``_state_kernels.run_serial``).
@njit(cache=True, fastmath=_FM, error_model="numpy")
def casm_serial(sig, sv, de, pr, sig_out, sv_out, D, status):
    run_serial(casm_step, sig, sv, de, pr, sig_out, sv_out, D, status, NW, int(pr[C_MAXSUB]),
               V_NIT, V_PLASTIC)


@njit(cache=True, error_model="numpy")
def drive_casm(args):
    return drive(casm_serial, args)


DRIVES = {casm_batch: drive_casm}   # the kernel batch_kernel() names
