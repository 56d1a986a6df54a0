"""Numba kernels: critical-state elastoplasticity, soil sign convention (compression
positive), Voigt order 11,22,33,12,13,23, engineering shear strains.

Plain functions on arrays; they never raise, they return a status code (see STATUS).
Layouts of ``props`` and ``statev`` are the P_* and S_* constants below (documented in
docs/constitutive.md and constitutive.model).
"""
import math

import numpy as np
from numba import njit, prange
from ._driver_kernels import drive

# No fast-math: with value-changing flags (reassoc, contract, arcp, afn) a callee's own
# compilation and its copy linked into a batch kernel round differently, and which copy
# runs depends on what the process loaded first, i.e. on the Numba cache
# (docs/reliability-cache.md, "Cache-independent results").
_FM = set()

# ---------------------------------------------------------------- layouts
P_MODEL, P_MC, P_ME, P_K, P_N, P_LAM, P_KAP, P_NU, P_EMODE, P_G, P_PMIN, P_FLOW, \
    P_VMODE, P_TOL, P_MAXIT, P_MAXSUB, P_STOL, P_FTOL, P_MAXSTEPS = range(19)
NPROPS = 19
MODEL_OCC, MODEL_MCC, MODEL_S = 0, 1, 2
FLOW_ASSOC, FLOW_MCC = 0, 1

S_PX, S_E, S_EVP, S_EQP, S_V0, S_NIT, S_PLASTIC = range(7)
NSTATV = 7

OK = 0
NO_CONVERGENCE = 1
BAD_INPUT = 2
MAX_SUBSTEPS = 3
OUTSIDE_DOMAIN = 4
UNBOUNDED_STRAIN = 5
LIQUEFIED = 6       # the sand model (constitutive.sand): p fell to p_min
VOID_RATIO = 7      # the sand model: the increment would end at e <= 0
NON_FINITE = 8      # the result left the floating-point range (never reported as OK)
STATUS = {OK: "ok", NO_CONVERGENCE: "no convergence",
          BAD_INPUT: "bad input (non-finite value, or a state variable outside its domain)",
          MAX_SUBSTEPS: "too many substeps", OUTSIDE_DOMAIN: "state outside the model domain",
          UNBOUNDED_STRAIN: "unbounded strain (stress control beyond the limit state)",
          LIQUEFIED: "mean stress reached p_min (liquefaction)",
          VOID_RATIO: "the increment would end at a void ratio e <= 0",
          NON_FINITE: "non-finite result (the increment left the floating-point range)"}
# statev[S_PLASTIC] of an increment that ended at the tension cut-off (stress-free)
PLASTIC_CUTOFF = 2.0

SQ23 = math.sqrt(2.0 / 3.0)
SQ32 = math.sqrt(1.5)
SQ6 = math.sqrt(6.0)
C3 = 1.5 * math.sqrt(3.0)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def pel(pn, de, a, pmin):
    """Elastic mean stress after elastic volumetric strain ``de`` from ``pn``:
    dp = K de with K = a max(p, pmin) (a = v/kappa), integrated exactly.
    Returns (p, dK/dde = tangent bulk modulus)."""
    if pn >= pmin:
        p = pn * math.exp(a * de)
        if p >= pmin:
            return p, a * p
        d1 = math.log(pmin / pn) / a
        return pmin + a * pmin * (de - d1), a * pmin
    p = pn + a * pmin * de
    if p <= pmin:
        return p, a * pmin
    d1 = (pmin - pn) / (a * pmin)
    p = pmin * math.exp(a * (de - d1))
    return p, a * p


@njit(cache=True, fastmath=_FM, error_model="numpy")
def lode(x3, alpha):
    """g(sin3theta) = M(theta)/M_c (Sheng et al. 2000) and dg/dsin3theta."""
    if alpha == 1.0:
        return 1.0, 0.0
    a2 = alpha * alpha
    a4 = a2 * a2
    den = 1.0 + a4 - (1.0 - a4) * x3
    g = math.sqrt(math.sqrt(2.0 * a4 / den))
    return g, 0.25 * g * (1.0 - a4) / den


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def voigt_square(s0, s1, s2, s3, s4, s5):
    """The symmetric tensor s·s of a symmetric tensor s, both as Voigt components
    (11, 22, 33, 12, 13, 23; tensor shear components)."""
    return (s0 * s0 + s3 * s3 + s4 * s4, s3 * s3 + s1 * s1 + s5 * s5,
            s4 * s4 + s5 * s5 + s2 * s2, s0 * s3 + s3 * s1 + s4 * s5,
            s0 * s4 + s3 * s5 + s4 * s2, s3 * s4 + s1 * s5 + s5 * s2)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def sin3theta_grad(s0, s1, s2, s3, s4, s5):
    """sin(3 theta) of a deviator (Voigt) and its gradient w.r.t. stress (tensor
    components), as a 7-tuple (x, g0..g5); x clipped to [-1, 1] (gradient 0 there)."""
    J2 = 0.5 * (s0 * s0 + s1 * s1 + s2 * s2) + s3 * s3 + s4 * s4 + s5 * s5
    if J2 <= 0.0:
        return 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    J3 = (s0 * (s1 * s2 - s5 * s5) - s3 * (s3 * s2 - s5 * s4) + s4 * (s3 * s5 - s1 * s4))
    t0, t1, t2, t3, t4, t5 = voigt_square(s0, s1, s2, s3, s4, s5)
    J215 = J2 * math.sqrt(J2)
    x = C3 * J3 / J215
    if x >= 1.0:
        return 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if x <= -1.0:
        return -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    c1 = C3 / J215
    c2 = 1.5 * x / J2
    tr = 2.0 / 3.0 * J2
    return (x, c1 * (t0 - tr) - c2 * s0, c1 * (t1 - tr) - c2 * s1, c1 * (t2 - tr) - c2 * s2,
            c1 * t3 - c2 * s3, c1 * t4 - c2 * s4, c1 * t5 - c2 * s5)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def sin3theta_and_grad(s0, s1, s2, s3, s4, s5, grad):
    """As :func:`sin3theta_grad`, writing the gradient into ``grad``."""
    r = sin3theta_grad(s0, s1, s2, s3, s4, s5)
    for i in range(6):
        grad[i] = r[i + 1]
    return r[0]


@njit(cache=True, fastmath=_FM, error_model="numpy")
def fnorm(model, p, q, px, g, props):
    """Normalised yield function (dimensionless, 0 on the surface, < 0 inside):
    OCC (q + M p ln(p/px))/px, MCC (q^2 + M^2 p (p - px))/px^2,
    S (p (q/(k p))^(1/n) + p - px)/px. M = M_c g, k = k g."""
    if model == MODEL_MCC:
        M = props[P_MC] * g
        return (q * q + M * M * p * (p - px)) / (px * px)
    if p <= 0.0:
        return 1.0
    if model == MODEL_OCC:
        M = props[P_MC] * g
        return (q + M * p * math.log(p / px)) / px
    r = q / (props[P_K] * g * p)
    return (p * r ** (1.0 / props[P_N]) + p - px) / px


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _spow(n, w):
    """The one power of w >= 0 the S residuals need: w^beta (n > 1/2, beta = n/(1-n)),
    w (n = 1/2), w^(1/n - 1) (n < 1/2, beta = 1)."""
    if n == 0.5:
        return w
    if w <= 0.0:
        return 0.0
    if n > 0.5:
        return math.exp(n / (1.0 - n) * math.log(w))
    return math.exp((1.0 / n - 1.0) * math.log(w))


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _exp_small(z):
    """exp(z) for |z| < EXP_SMALL by its series to z^5 (truncation < z^6/720 < 6e-18
    relative)."""
    return 1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z * (1.0 / 120.0)))))


EXP_SMALL = 4e-3


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _pow1p_small(z, e):
    """(1 + z)^e for |z| < 1e-3 by the binomial series to z^4 (truncation ~1e-17 for
    the exponents of _spow, |e| < 10)."""
    c1 = e
    c2 = c1 * (e - 1.0) * 0.5
    c3 = c2 * (e - 2.0) * (1.0 / 3.0)
    c4 = c3 * (e - 3.0) * 0.25
    return 1.0 + z * (c1 + z * (c2 + z * (c3 + z * c4)))


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _pw_of(model, n, w, p, px):
    """The one transcendental function of the iterate the residuals need (``pw`` of
    :func:`_eval_at`): S w^beta (see _spow), OCC ln(p/p_x), MCC none."""
    if model == MODEL_S:
        return _spow(n, w) if w >= 0.0 else 0.0
    if model == MODEL_OCC:
        return math.log(p / px) if p > 0.0 else 0.0
    return 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _eval(model, flow, x, w, dev, qtr, g, pn, pxn, a, b, pmin, G, props):
    """Residuals of the reduced return mapping in (x = d eps_v^p, w) and everything the
    Jacobian and the tangent need. w = q (OCC, MCC) or rho with q = k g p rho^beta (S).
    Returns a tuple; valid = False when the iterate leaves the domain."""
    p, Kt = pel(pn, dev - x, a, pmin)
    px = pxn * math.exp(b * x)
    pw = _pw_of(model, props[P_N], w, p, px)
    return _eval_at(model, flow, x, w, p, Kt, px, pw, qtr, g, pxn, b, G, props)


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _eval_at(model, flow, x, w, p, Kt, px, pw, qtr, g, pxn, b, G, props):
    """:func:`_eval` with p(x), K_t(x), p_x(x) and ``pw`` = :func:`_pw_of` given (the
    Newton loop updates ln(p/p_x) and the S power without exp/log on small steps)."""
    Mc = props[P_MC]
    M = Mc * g
    valid = p > 0.0 and w >= 0.0
    if not valid:
        return (False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                p, 0.0, px, Kt, 0.0, 0.0, 0.0)
    if model == MODEL_S:
        k = props[P_K]
        n = props[P_N]
        m = 1.0 / n
        ke = k * g
        # powers of w: r = w^beta, rm = w^(beta m), t = w^(beta (m-1)), wb1 = w^(beta-1),
        # wbm1 = w^(beta m - 1), wt1 = w^(beta (m-1) - 1). For n > 1/2, beta = n/(1-n)
        # and beta (m - 1) = 1 exactly, so one power (pw = w^beta) is enough; n = 1/2
        # needs none; n < 1/2 (beta = 1) needs pw = w^(m-1).
        if n > 0.5:
            beta = n / (1.0 - n)
            r = pw
            wb1 = r / w if w > 0.0 else 0.0
            rm = r * w
            t = w
            wbm1 = r
            wt1 = 1.0
        elif n == 0.5:
            beta = 1.0
            r = w
            wb1 = 1.0
            rm = w * w
            t = w
            wbm1 = w
            wt1 = 1.0
        else:
            beta = 1.0
            r = w
            wb1 = 1.0
            t = pw
            wt1 = t / w if w > 0.0 else 0.0
            rm = t * w
            wbm1 = t
        q = ke * p * r
        Qw = ke * p * beta * wb1
        Qp = ke * r
        Qg = k * p * r
        # R1 = F/p
        ip = 1.0 / p
        R1 = rm + 1.0 - px * ip
        F_p = px * ip * ip
        F_w = beta * m * wbm1
        F_px = -ip
        F_g = 0.0
        if flow == FLOW_ASSOC:
            Pp = 1.0 - (m - 1.0) * rm
            ike = 1.0 / ke
            Pq = m * t * ike
            Pp_p = 0.0
            Pp_w = -(m - 1.0) * F_w
            Pp_px = 0.0
            Pp_g = 0.0
            Pq_p = 0.0
            Pq_w = m * beta * (m - 1.0) * wt1 * ike
            Pq_px = 0.0
            Pq_g = -m * t * k * ike * ike     # -Pq/g, dPq/dg with ke = k g
        else:
            eta = ke * r
            de_w = ke * beta * wb1
            Pp = M * M - eta * eta
            Pq = 2.0 * eta
            Pp_p = 0.0
            Pp_w = -2.0 * eta * de_w
            Pp_px = 0.0
            Pp_g = 2.0 * M * Mc - 2.0 * eta * k * r
            Pq_p = 0.0
            Pq_w = 2.0 * de_w
            Pq_px = 0.0
            Pq_g = 2.0 * k * r
    else:
        q = w
        Qw = 1.0
        Qp = 0.0
        Qg = 0.0
        if model == MODEL_MCC:
            s2 = pxn * pxn
            R1 = (q * q + M * M * p * (p - px)) / s2
            F_p = M * M * (2.0 * p - px) / s2
            F_w = 2.0 * q / s2
            F_px = -M * M * p / s2
            F_g = 2.0 * M * Mc * p * (p - px) / s2
            if flow == FLOW_ASSOC:
                Pp = M * M * (2.0 * p - px) / pxn
                Pq = 2.0 * q / pxn
                Pp_p = 2.0 * M * M / pxn
                Pp_w = 0.0
                Pp_px = -M * M / pxn
                Pp_g = 2.0 * M * Mc * (2.0 * p - px) / pxn
                Pq_p = 0.0
                Pq_w = 2.0 / pxn
                Pq_px = 0.0
                Pq_g = 0.0
        else:  # OCC
            L = pw
            R1 = (q + M * p * L) / pxn
            F_p = M * (L + 1.0) / pxn
            F_w = 1.0 / pxn
            F_px = -M * p / px / pxn
            F_g = Mc * p * L / pxn
            if flow == FLOW_ASSOC:
                Pp = M * (L + 1.0)
                Pq = 1.0
                Pp_p = M / p
                Pp_w = 0.0
                Pp_px = -M / px
                Pp_g = Mc * (L + 1.0)
                Pq_p = 0.0
                Pq_w = 0.0
                Pq_px = 0.0
                Pq_g = 0.0
        if flow == FLOW_MCC:
            eta = q / p
            Pp = M * M - eta * eta
            Pq = 2.0 * eta
            Pp_p = 2.0 * eta * eta / p
            Pp_w = -2.0 * eta / p
            Pp_px = 0.0
            Pp_g = 2.0 * M * Mc
            Pq_p = -2.0 * eta / p
            Pq_w = 2.0 / p
            Pq_px = 0.0
            Pq_g = 0.0
    iG3 = 1.0 / (3.0 * G)
    y = (qtr - q) * iG3
    R2 = y * Pp - x * Pq
    PpG = Pp * iG3
    dR2_p = -Qp * PpG + y * Pp_p - x * Pq_p
    dR2_w = -Qw * PpG + y * Pp_w - x * Pq_w
    dR2_px = y * Pp_px - x * Pq_px
    dR2_g = -Qg * PpG + y * Pp_g - x * Pq_g
    dpx = b * px
    J11 = -F_p * Kt + F_px * dpx
    J12 = F_w
    J21 = -Pq - dR2_p * Kt + dR2_px * dpx
    J22 = dR2_w
    # sensitivities: d/d(dev), d/d(qtr), d/dg
    Se1 = F_p * Kt
    Se2 = dR2_p * Kt
    Sq2 = PpG
    Sg1 = F_g
    Sg2 = dR2_g
    return (True, R1, R2, J11, J12, J21, J22, Se1, Se2, Sq2, Sg1, Sg2, y,
            p, q, px, Kt, Qw, Qp, Qg)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _elastic_moduli(pn, v, props):
    kap = props[P_KAP]
    a = v / kap
    K = a * max(pn, props[P_PMIN])
    if props[P_EMODE] == 1.0:
        G = props[P_G]
    else:
        nu = props[P_NU]
        G = 1.5 * K * (1.0 - 2.0 * nu) / (1.0 + nu)
    return a, G


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _write_dev_tangent(D, G, fac):
    """D += fac * 2G I_dev (engineering strain -> stress)."""
    for i in range(3):
        for j in range(3):
            D[i, j] += fac * 2.0 * G * ((1.0 if i == j else 0.0) - 1.0 / 3.0)
    for i in range(3, 6):
        D[i, i] += fac * G


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _iso_tangent(D, kvol, G, fac):
    """D = kvol 1⊗1 + fac 2G I_dev (engineering strain -> stress), all other entries 0."""
    # every entry written once (the trip counts are constants: fully unrolled)
    g2 = fac * 2.0 * G
    dia = kvol + g2 * (2.0 / 3.0)
    off = kvol - g2 * (1.0 / 3.0)
    sh = fac * G
    for i in range(6):
        for j in range(6):
            if i < 3 and j < 3:
                D[i, j] = dia if i == j else off
            else:
                D[i, j] = sh if i == j else 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _trial_sec(sn, dx, G, alpha):
    """Trial deviator st = sn + G dx (dx = (2 de_dev, gamma)) for a given G, with
    snorm, q_tr, d snorm/dG, the Lode data and dg/dG."""
    st = (sn[0] + G * dx[0], sn[1] + G * dx[1], sn[2] + G * dx[2],
          sn[3] + G * dx[3], sn[4] + G * dx[4], sn[5] + G * dx[5])
    snorm = math.sqrt(st[0] * st[0] + st[1] * st[1] + st[2] * st[2]
                      + 2.0 * (st[3] * st[3] + st[4] * st[4] + st[5] * st[5]))
    hG = 0.0
    if snorm > 0.0:
        hG = (st[0] * dx[0] + st[1] * dx[1] + st[2] * dx[2]
              + 2.0 * (st[3] * dx[3] + st[4] * dx[4] + st[5] * dx[5])) / snorm
    if alpha != 1.0 and snorm > 0.0:
        gx = sin3theta_grad(st[0], st[1], st[2], st[3], st[4], st[5])
        g, dg = lode(gx[0], alpha)
        gG = dg * (gx[1] * dx[0] + gx[2] * dx[1] + gx[3] * dx[2]
                   + 2.0 * (gx[4] * dx[3] + gx[5] * dx[4] + gx[6] * dx[5]))
    else:
        gx = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        g, dg, gG = 1.0, 0.0, 0.0
    return st, snorm, SQ32 * snorm, hG, gx, g, dg, gG


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _eval_sec(model, flow, x, w, dev, pn, pxn, a, b, pmin, cnu, sn, dx, alpha, props):
    """:func:`_eval` with the secant shear modulus G = cnu (p - pn)/(dev - x) of the
    elastic volumetric strain (constant nu, ``secant_G``): q_tr and the Lode angle of the
    trial deviator depend on x through G; their derivatives enter J and S_e."""
    p, Kt, Kb, dKb = ksec(pn, dev - x, a, pmin)
    G = cnu * Kb
    Gp = cnu * dKb
    px = pxn * math.exp(b * x)
    st, snorm, qtr, hG, gx, g, dg, gG = _trial_sec(sn, dx, G, alpha)
    pw = _pw_of(model, props[P_N], w, p, px)
    r = _eval_at(model, flow, x, w, p, Kt, px, pw, qtr, g, pxn, b, G, props)
    if not r[0]:
        return r
    # dR/dG at fixed x, w: via y = (q_tr - q)/(3G) (-3 y Sq2, Sq2 = Pp/(3G)), q_tr, g
    SG1 = r[10] * gG
    SG2 = -3.0 * r[12] * r[9] + r[9] * SQ32 * hG + r[11] * gG
    return (True, r[1], r[2], r[3] - SG1 * Gp, r[4], r[5] - SG2 * Gp, r[6],
            r[7] + SG1 * Gp, r[8] + SG2 * Gp, r[9], r[10], r[11], r[12],
            r[13], r[14], r[15], r[16], r[17], r[18], r[19])


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _stress_free(sv, e_new, a, props, sig_out, sv_out, D, want_tangent):
    """The tension cut-off (p <= 0, the apex of every surface of the family), for a start
    at or below it and an increment that does not compress: a cohesionless skeleton
    carries no stress there, so the point ends stress-free with its
    hardening state kept (p_x, plastic strains; the void ratio follows the total strain)
    and, so that an FE stiffness matrix stays regular, the elastic tangent at p_min
    (K = v p_min/kappa, G = c K with constant nu, else the constant G)."""
    for i in range(6):
        sig_out[i] = 0.0
    sv_out[S_PX] = sv[S_PX]
    sv_out[S_E] = e_new
    sv_out[S_EVP] = sv[S_EVP]
    sv_out[S_EQP] = sv[S_EQP]
    sv_out[S_V0] = sv[S_V0]
    sv_out[S_NIT] = 0.0
    sv_out[S_PLASTIC] = PLASTIC_CUTOFF
    if want_tangent:
        K = a * props[P_PMIN]
        G = props[P_G] if props[P_EMODE] == 1.0 else _g_over_k(props) * K
        _iso_tangent(D, K, G, 1.0)
    return OK


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _in_domain(sv, props):
    """p_x > 0 and the specific volume of the update (1 + e, or v0 when v is frozen) > 0."""
    v = 1.0 + sv[S_E] if props[P_VMODE] == 0.0 else sv[S_V0]
    return sv[S_PX] > 0.0 and v > 0.0 and 1.0 + sv[S_E] > 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _finite_out(sig, sv, D):
    """:func:`_finite_point` of an update's outputs: stress, NSTATV state variables and
    the 6 x 6 tangent, in one branch-free sum."""
    s = 0.0
    for i in range(6):
        s += sig[i] * 0.0
        for j in range(6):
            s += D[i, j] * 0.0
    for i in range(NSTATV):
        s += sv[i] * 0.0
    return s == 0.0


# The per-point kernels below run without Numba's reference counting (_nrt=False): with
# it, every array argument and row view costs an atomic incref/decref pair per call,
# which was a third of an elastic update. They therefore allocate nothing.
@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def implicit_step(sig, sv, de, fde, props, sig_out, sv_out, D, want_tangent, sec):
    """One closest-point (backward Euler) return-mapping step for the strain increment
    ``fde * de``. Returns a status code. The inputs are read before any output is
    written, so ``sig_out``/``sv_out`` may be ``sig``/``sv`` (the subdivision in
    :func:`implicit_update` steps in place).
    ``sec``: None (G frozen at its start value) or c = 3(1-2nu)/(2(1+nu)) for the secant
    shear modulus (secant_G); None compiles a specialisation without the secant code
    (Numba prunes the ``sec is not None`` branches)."""
    model = int(props[P_MODEL])
    flow = int(props[P_FLOW])
    pmin = props[P_PMIN]
    pxn = sv[S_PX]
    en = sv[S_E]
    evpn = sv[S_EVP]
    eqpn = sv[S_EQP]
    v0 = sv[S_V0]
    v = 1.0 + en if props[P_VMODE] == 0.0 else v0
    de0 = de[0] * fde
    de1 = de[1] * fde
    de2 = de[2] * fde
    de3 = de[3] * fde
    de4 = de[4] * fde
    de5 = de[5] * fde
    pn = (sig[0] + sig[1] + sig[2]) / 3.0
    # a start at or below the tension cut-off (p <= 0) is the stress-free state
    if pn > 0.0:
        sn = (sig[0] - pn, sig[1] - pn, sig[2] - pn, sig[3], sig[4], sig[5])
    else:
        pn = 0.0
        sn = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    a, G = _elastic_moduli(pn, v, props)
    b = v / (props[P_LAM] - props[P_KAP])
    dev = de0 + de1 + de2
    d3 = dev / 3.0
    # secant_G (constant nu): G = cnu (p - pn)/d eps_v^e over the increment; else G
    # frozen at its start value
    cnu = 0.0
    Gp = 0.0
    dxs = (2.0 * (de0 - d3), 2.0 * (de1 - d3), 2.0 * (de2 - d3), de3, de4, de5)
    if sec is not None:
        cnu = sec
        _, _, Kb0, dKb0 = ksec(pn, dev, a, pmin)
        G = cnu * Kb0
        Gp = cnu * dKb0
    # trial deviator
    st0 = sn[0] + 2.0 * G * (de0 - d3)
    st1 = sn[1] + 2.0 * G * (de1 - d3)
    st2 = sn[2] + 2.0 * G * (de2 - d3)
    st3 = sn[3] + G * de3
    st4 = sn[4] + G * de4
    st5 = sn[5] + G * de5
    snorm = math.sqrt(st0 * st0 + st1 * st1 + st2 * st2
                      + 2.0 * (st3 * st3 + st4 * st4 + st5 * st5))
    qtr = SQ32 * snorm
    ptr, Ktr = pel(pn, dev, a, pmin)
    alpha = props[P_ME] / props[P_MC]
    iso = qtr <= 1e-13 * max(abs(ptr), pxn)
    if alpha != 1.0 and not iso:
        gx = sin3theta_grad(st0, st1, st2, st3, st4, st5)
        g, dg = lode(gx[0], alpha)
    else:
        gx = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        g, dg = 1.0, 0.0
    w0 = 0.0
    pw0 = 0.0
    if model == MODEL_S:
        # S trial yield value and the start iterate rho0 = (q/(k p))^(1/beta) with one
        # power: (q/(k p))^(1/n) = rho0^(beta+1) for n > 1/2 (beta = n/(1-n))
        if ptr > 0.0:
            nS = props[P_N]
            rt = qtr / (props[P_K] * g * ptr)
            if nS > 0.5:
                w0 = math.exp((1.0 - nS) / nS * math.log(rt)) if rt > 0.0 else 0.0
                pw0 = rt                      # w0^beta
                rmt = rt * w0
            else:
                w0 = rt
                pw0 = _spow(nS, rt)
                rmt = rt * pw0
            ftr = (ptr * rmt + ptr - pxn) / pxn
        else:
            ftr = 1.0
    elif model == MODEL_OCC:
        # ln(p_tr/p_x) once: the Newton iterates update it linearly (see the loop)
        if ptr > 0.0:
            pw0 = math.log(ptr / pxn)
            ftr = (qtr + props[P_MC] * g * ptr * pw0) / pxn
        else:
            ftr = 1.0
    else:
        ftr = fnorm(model, ptr, qtr, pxn, g, props)
    e_new = (1.0 + en) * (_exp_small(-dev) if abs(dev) < EXP_SMALL else math.exp(-dev)) - 1.0
    if not (ptr > 0.0 or pn > 0.0):
        # from the stress-free state, an increment that does not compress stays there
        # (from a state with p > 0 the return itself decides; it reports a status when
        # it cannot)
        return _stress_free(sv, e_new, a, props, sig_out, sv_out, D, want_tangent)
    sv_out[S_PX] = pxn
    sv_out[S_E] = e_new
    sv_out[S_EVP] = evpn
    sv_out[S_EQP] = eqpn
    sv_out[S_V0] = v0
    if ftr <= 1e-12:
        # elastic
        sig_out[0] = ptr + st0
        sig_out[1] = ptr + st1
        sig_out[2] = ptr + st2
        sig_out[3] = st3
        sig_out[4] = st4
        sig_out[5] = st5
        sv_out[S_NIT] = 0.0
        sv_out[S_PLASTIC] = 0.0
        if want_tangent:
            _iso_tangent(D, Ktr, G, 1.0)
            if sec is not None:
                for i in range(6):
                    for j in range(3):
                        D[i, j] += dxs[i] * Gp
        return OK
    # ---------------------------------------------------------------- plastic
    tol = props[P_TOL]
    maxit = int(props[P_MAXIT])
    kS = props[P_K] * g
    n = props[P_N]
    beta = n / (1.0 - n) if n > 0.5 else 1.0
    # OCC associated: vertex return on the isotropic axis
    vertex = False
    if model == MODEL_OCC and flow == FLOW_ASSOC and ptr > pxn:
        # solve ln(p/px) = 0 for x, q = 0. Only a trial pressure beyond the apex can
        # return to it: ln(p(dev - x)/p_x(x)) falls with x, so with p_tr <= p_x its root
        # is x <= 0, which is never a vertex return (saves this Newton on every other
        # plastic OCC increment)
        xv = 0.0
        okv = False
        for it in range(60):
            pv, Kv = pel(pn, dev - xv, a, pmin)
            if pv <= 0.0:
                xv = 0.5 * (xv + dev) if it < 59 else xv
                continue
            rv = math.log(pv / pxn) - b * xv
            jv = -Kv / pv - b
            dx = -rv / jv
            xv += dx
            if abs(rv) < 1e-15 or abs(dx) < 1e-16:
                okv = True
                break
        Gv, qv, gv = G, qtr, g
        if sec is not None and okv:
            _, _, Kbv, _ = ksec(pn, dev - xv, a, pmin)
            Gv = cnu * Kbv
            _, _, qv, _, _, gv, _, _ = _trial_sec(sn, dxs, Gv, alpha)
        if okv and xv > 0.0 and qv / (3.0 * Gv) * props[P_MC] * gv <= xv:
            vertex = True
            pv, Kv = pel(pn, dev - xv, a, pmin)
            p = pv
            q = 0.0
            px = pxn * math.exp(b * xv)
            x = xv
            y = qv / (3.0 * Gv)
            nit = 1
            if want_tangent:
                # d ln p = (Kv/p)(d dev - dx) = b dx
                c = Kv / pv
                Xe = c / (c + b)
                Pe = Kv * (1.0 - Xe)
                for i in range(6):
                    for j in range(6):
                        D[i, j] = 0.0
                for i in range(3):
                    for j in range(3):
                        D[i, j] = Pe
    if not vertex:
        # start: trial state (x = 0); if the trial pressure is not positive, start with
        # all volumetric strain plastic (p = pn)
        x = 0.0
        if ptr <= 0.0:
            x = dev
        if model == MODEL_S:
            if x == 0.0:
                w = w0
            else:
                # x = dev: p = pn
                w = qtr / (kS * pn)
                if beta != 1.0:
                    w = w ** (1.0 / beta)
        else:
            w = qtr
        if sec is not None:
            r = _eval_sec(model, flow, x, w, dev, pn, pxn, a, b, pmin, cnu, sn, dxs, alpha,
                          props)
        elif x == 0.0:
            # the trial state: p, K_t, p_x and the S power are known
            r = _eval_at(model, flow, x, w, ptr, Ktr, pxn, pw0, qtr, g, pxn, b, G, props)
        else:
            r = _eval(model, flow, x, w, dev, qtr, g, pn, pxn, a, b, pmin, G, props)
        # the S power at the current iterate, kept so that small Newton steps can update
        # p, p_x and the power by series instead of exp/log (the last iterations)
        spe = 0.0
        if model == MODEL_S and n != 0.5:
            spe = n / (1.0 - n) if n > 0.5 else 1.0 / n - 1.0
        pw = pw0 if x == 0.0 else _pw_of(model, n, w, r[13], r[15])
        # OCC: on the exponential branch of pel, p = p_tr e^(-a x) and p_x = p_xn e^(b x),
        # so ln(p/p_x) = ln(p_tr/p_xn) - (a + b) x: no log per iterate
        occexp = model == MODEL_OCC and pn >= pmin and ptr >= pmin
        conv = False
        nit = 0
        for it in range(maxit):
            nit = it + 1
            R1 = r[1]
            R2 = r[2]
            res = max(abs(R1), abs(R2))
            if res <= tol:
                conv = True
                break
            det = r[3] * r[6] - r[4] * r[5]
            if iso and (det == 0.0 or abs(r[4]) + abs(r[6]) == 0.0):
                # isotropic increment on a surface whose shear Jacobian vanishes at the
                # tip (S with n > 1/2, first iterate x = 0): q stays 0, Newton on x only
                if r[3] == 0.0:
                    break
                dx = -R1 / r[3]
                dw = 0.0
            else:
                if det == 0.0 or not math.isfinite(det):
                    break
                dx = -(r[6] * R1 - r[4] * R2) / det
                dw = -(-r[5] * R1 + r[3] * R2) / det
            merit0 = R1 * R1 + R2 * R2
            step = 1.0
            accepted = False
            for ls in range(30):
                # projected step: q (or rho) stays non-negative
                wn = max(w + step * dw, 0.0)
                xs = step * dx
                pwn = 0.0
                if sec is not None:
                    rn = _eval_sec(model, flow, x + xs, wn, dev, pn, pxn, a, b, pmin,
                                   cnu, sn, dxs, alpha, props)
                else:
                    # p = p(x) exp(-a xs) and p_x = p_x(x) exp(b xs) on the exponential
                    # branch of pel; series for small steps, exp/log otherwise
                    pnew = -1.0
                    ws = wn - w
                    if (abs(a * xs) < EXP_SMALL and abs(b * xs) < EXP_SMALL
                            and r[13] >= pmin
                            and (spe == 0.0 or (w > 0.0 and abs(ws) < 1e-3 * w))):
                        pnew = r[13] * _exp_small(-a * xs)
                    if pnew >= pmin:
                        Ktq = a * pnew
                        pxq = r[15] * _exp_small(b * xs)
                        if spe != 0.0:
                            pwn = pw * _pow1p_small(ws / w, spe)
                        elif model == MODEL_OCC:
                            pwn = pw - (a + b) * xs
                    else:
                        pnew, Ktq = pel(pn, dev - x - xs, a, pmin)
                        pxq = pxn * math.exp(b * (x + xs))
                        if occexp and pnew >= pmin:
                            pwn = pw0 - (a + b) * (x + xs)
                        else:
                            pwn = _pw_of(model, n, wn, pnew, pxq)
                    rn = _eval_at(model, flow, x + xs, wn, pnew, Ktq, pxq, pwn, qtr, g, pxn,
                                  b, G, props)
                if rn[0]:
                    m1 = rn[1] * rn[1] + rn[2] * rn[2]
                    if m1 <= (1.0 - 1e-4 * step) * merit0 or m1 < 1e-28:
                        x = x + xs
                        w = wn
                        pw = pwn
                        r = rn
                        accepted = True
                        break
                step *= 0.5
            if not accepted:
                if res < 1e3 * tol:  # round-off floor
                    conv = True
                break
        if not conv:
            return NO_CONVERGENCE
        p = r[13]
        q = r[14]
        px = r[15]
        y = r[12]
        gG = 0.0
        hG = 0.0
        if sec is not None:
            # trial data at the converged G = cnu (p - pn)/(dev - x)
            _, _, Kbx, dKbx = ksec(pn, dev - x, a, pmin)
            G = cnu * Kbx
            Gp = cnu * dKbx
            st, snorm, qtr, hG, gx, g, dg, gG = _trial_sec(sn, dxs, G, alpha)
            st0, st1, st2, st3, st4, st5 = st
        if want_tangent:
            J11 = r[3]
            J12 = r[4]
            J21 = r[5]
            J22 = r[6]
            det = J11 * J22 - J12 * J21
            i11 = J22 / det
            i12 = -J12 / det
            i21 = -J21 / det
            i22 = J11 / det
            Se1, Se2, Sq2, Sg1, Sg2 = r[7], r[8], r[9], r[10], r[11]
            Kt = r[16]
            Qw, Qp, Qg = r[17], r[18], r[19]
            Xe = -(i11 * Se1 + i12 * Se2)
            We = -(i21 * Se1 + i22 * Se2)
            Xq = -(i12 * Sq2)
            Wq = -(i22 * Sq2)
            Xg = -(i11 * Sg1 + i12 * Sg2)
            Wg = -(i21 * Sg1 + i22 * Sg2)
            Pe = Kt * (1.0 - Xe)
            Pq = -Kt * Xq
            Pg = -Kt * Xg
            Qe = Qw * We + Qp * Pe
            Qq = Qw * Wq + Qp * Pq
            Qgt = Qw * Wg + Qp * Pg + Qg
            if iso:
                _iso_tangent(D, Pe, G, Qq)
                if sec is not None:
                    for i in range(6):
                        for j in range(3):
                            D[i, j] += Qq * dxs[i] * Gp * (1.0 - Xe)
            else:
                # every entry of D is written below (no zeroing needed)
                isn = 1.0 / snorm
                nh0 = st0 * isn
                nh1 = st1 * isn
                nh2 = st2 * isn
                nh3 = st3 * isn
                nh4 = st4 * isn
                nh5 = st5 * isn
                nh = (nh0, nh1, nh2, nh3, nh4, nh5)
                ratio = q / qtr
                cg = 2.0 * G * dg
                for j in range(6):
                    mj = 1.0 if j < 3 else 0.0
                    aj = Pe * mj + Pq * SQ6 * G * nh[j] + Pg * cg * gx[j + 1]
                    bj = Qe * mj + Qq * SQ6 * G * nh[j] + Qgt * cg * gx[j + 1]
                    for i in range(6):
                        mi = 1.0 if i < 3 else 0.0
                        D[i, j] = mi * aj + SQ23 * nh[i] * bj - ratio * 2.0 * G * nh[i] * nh[j]
                    if sec is not None:
                        # dG/d eps_j through the elastic volumetric strain dev - x, and
                        # the trial deviator's dependence on G (magnitude, direction, g)
                        dGj = Gp * ((1.0 - Xe) * mj - Xq * SQ6 * G * nh[j]
                                    - Xg * cg * gx[j + 1])
                        bGj = Qg * gG * dGj
                        for i in range(6):
                            D[i, j] += (SQ23 * nh[i] * bGj
                                        + ratio * (dxs[i] - nh[i] * hG) * dGj)
                _write_dev_tangent(D, G, ratio)
    if vertex:
        ratio = 0.0
    else:
        ratio = q / qtr if qtr > 0.0 else 0.0
    sig_out[0] = p + ratio * st0
    sig_out[1] = p + ratio * st1
    sig_out[2] = p + ratio * st2
    sig_out[3] = ratio * st3
    sig_out[4] = ratio * st4
    sig_out[5] = ratio * st5
    sv_out[S_PX] = px
    sv_out[S_EVP] = evpn + x
    sv_out[S_EQP] = eqpn + abs(y)
    sv_out[S_NIT] = nit
    sv_out[S_PLASTIC] = 1.0
    return OK


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _finite(x):
    # x * 0 is 0 for a finite x and NaN for inf or NaN (no nnan/ninf in _FM, so it is
    # not folded away): one test of a branch-free, vectorisable sum instead of a branch
    # per component
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * 0.0
    return s == 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _finite_point(sig, sv, de):
    """:func:`_finite` of a Cam-clay point's stress, NSTATV state variables and strain
    increment in one branch-free sum (constant trip counts: unrolled)."""
    s = 0.0
    for i in range(6):
        s += sig[i] * 0.0 + de[i] * 0.0
    for i in range(NSTATV):
        s += sv[i] * 0.0
    return s == 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def _g_over_k(props):
    """G/K = 3(1 - 2 nu)/(2(1 + nu)) at constant Poisson's ratio nu (``props[P_NU]``)."""
    return 1.5 * (1.0 - 2.0 * props[P_NU]) / (1.0 + props[P_NU])


# inlined into its callers (the batch loop): one call level less on every point
@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def implicit_update(sig, sv, de, props, sig_out, sv_out, D, sec):
    """Implicit update with automatic subdivision of the increment (2, 4, ... 2^MAXSUB
    equal parts) when Newton fails. The tangent of a subdivided increment is the
    consistent tangent of its last part (documented). ``sec`` as for
    :func:`implicit_step` (None: G frozen; c = G/K: secant_G), a compile-time choice of
    the batch kernel, so that a model compiles only the variant it uses."""
    if not (_finite_point(sig, sv, de) and _in_domain(sv, props)):
        _keep7(sig, sv, sig_out, sv_out)
        return BAD_INPUT
    # want_tangent as a runtime bool (D is always 6 x 6): a literal True would type as
    # Literal[bool] and compile a second specialisation of implicit_step, besides the
    # one _subdivide uses -- a third of the cold compile of an update
    st = implicit_step(sig, sv, de, 1.0, props, sig_out, sv_out, D, D.shape[0] == 6, sec)
    if st == OK and _finite_out(sig_out, sv_out, D):
        return OK
    st = _subdivide(sig, sv, de, props, sig_out, sv_out, D, sec)
    if st == OK and not _finite_out(sig_out, sv_out, D):
        _keep7(sig, sv, sig_out, sv_out)
        return NON_FINITE
    return st


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _keep7(sig, sv, sig_out, sv_out):
    """A failed Cam-clay point keeps its input state."""
    for i in range(6):
        sig_out[i] = sig[i]
    for i in range(NSTATV):
        sv_out[i] = sv[i]


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _subdivide(sig, sv, de, props, sig_out, sv_out, D, sec):
    """The retries of :func:`implicit_update` in 2, 4, ... 2^MAXSUB equal parts."""
    maxsub = int(props[P_MAXSUB])
    st = NO_CONVERGENCE
    for level in range(1, maxsub + 1):
        nsub = 2 ** level
        # the parts step in place on the outputs
        for i in range(6):
            sig_out[i] = sig[i]
        for i in range(NSTATV):
            sv_out[i] = sv[i]
        fde = 1.0 / nsub
        tot = 0.0
        for k in range(nsub):
            st = implicit_step(sig_out, sv_out, de, fde, props, sig_out, sv_out, D,
                               k == nsub - 1, sec)
            if st != OK:
                break
            tot += sv_out[S_NIT]
        if st == OK:
            sv_out[S_NIT] = tot
            return OK
    for i in range(6):
        sig_out[i] = sig[i]
    for i in range(NSTATV):
        sv_out[i] = sv[i]
    return st


# ====================================================================== explicit
@njit(cache=True, fastmath=_FM, error_model="numpy")
def _grads(model, flow, sig, px, props, fa, ga, gx):
    """Gradient of the raw yield function (tensor components) into ``fa``, flow direction
    into ``ga``; returns (F_norm, F_px, tr(g) = g_p, g_q)."""
    p = (sig[0] + sig[1] + sig[2]) / 3.0
    s0 = sig[0] - p
    s1 = sig[1] - p
    s2 = sig[2] - p
    s3 = sig[3]
    s4 = sig[4]
    s5 = sig[5]
    q = SQ32 * math.sqrt(s0 * s0 + s1 * s1 + s2 * s2 + 2.0 * (s3 * s3 + s4 * s4 + s5 * s5))
    alpha = props[P_ME] / props[P_MC]
    g = 1.0
    dg = 0.0
    if alpha != 1.0 and q > 1e-13 * px:
        x3 = sin3theta_and_grad(s0, s1, s2, s3, s4, s5, gx)
        g, dg = lode(x3, alpha)
    else:
        for i in range(6):
            gx[i] = 0.0
    Mc = props[P_MC]
    M = Mc * g
    pp = max(p, 1e-300)
    if model == MODEL_MCC:
        F = q * q + M * M * p * (p - px)
        Fp = M * M * (2.0 * p - px)
        Fq = 2.0 * q
        Fpx = -M * M * p
        Fg = 2.0 * M * Mc * p * (p - px)
        Fn = F / (px * px)
    elif model == MODEL_OCC:
        L = math.log(pp / px)
        F = q + M * p * L
        Fp = M * (L + 1.0)
        Fq = 1.0
        Fpx = -M * p / px
        Fg = Mc * p * L
        Fn = F / px
    else:
        k = props[P_K]
        n = props[P_N]
        m = 1.0 / n
        ke = k * g
        r = q / (ke * pp)
        rm = r ** m
        F = p * rm + p - px
        Fp = 1.0 - (m - 1.0) * rm
        Fq = m * r ** (m - 1.0) / ke
        Fpx = -1.0
        Fg = -m * p * rm / g
        Fn = F / px
    if flow == FLOW_ASSOC:
        Gp = Fp
        Gq = Fq
    else:
        eta = q / pp
        Gp = M * M - eta * eta
        Gq = 2.0 * eta
    if q > 1e-13 * px:
        cf = 1.5 * Fq / q
        cg = 1.5 * Gq / q
    else:
        cf = 0.0
        cg = 0.0
    sv_ = (s0, s1, s2, s3, s4, s5)
    for i in range(6):
        mi = 1.0 / 3.0 if i < 3 else 0.0
        fa[i] = Fp * mi + cf * sv_[i] + Fg * dg * gx[i]
        ga[i] = Gp * mi + cg * sv_[i]
    return Fn, Fpx, Gp, Gq


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _elastic_D(p, a, G, pmin, De):
    _iso_tangent(De, a * max(p, pmin), G, 1.0)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def ksec(pn, de, a, pmin):
    """As :func:`pel`, plus the secant bulk modulus Kb = (p - pn)/de and dKb/dde (exact
    at de -> 0 by series). Returns (p, K_t, Kb, dKb)."""
    p, Kt = pel(pn, de, a, pmin)
    if pn >= pmin and p >= pmin:
        z = a * de
        if abs(z) < 1e-3:
            Kb = a * pn * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))
            dKb = a * a * pn * (0.5 + z * (1.0 / 3.0 + z * (0.125 + z / 30.0)))
        else:
            Kb = pn * math.expm1(z) / de
            dKb = (Kt - Kb) / de
    elif pn <= pmin and p <= pmin:
        Kb = a * pmin
        dKb = 0.0
    else:
        Kb = (p - pn) / de
        dKb = (Kt - Kb) / de
    return p, Kt, Kb, dKb


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _gat(p, a, pmin, G, cnu):
    """Shear modulus at pressure p: cnu K(p) with constant nu (cnu > 0), else G."""
    if cnu > 0.0:
        return cnu * a * max(p, pmin)
    return G


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _elastic_trial(sig, de, alpha_, a, G, cnu, pmin, out):
    """Elastic stress after alpha_ * de. With constant nu (cnu > 0) the deviator uses the
    secant shear modulus G = cnu (p - pn)/d eps_v, the exact integral of G(p) = cnu K(p)
    along the straight strain path."""
    pn = (sig[0] + sig[1] + sig[2]) / 3.0
    dev = alpha_ * (de[0] + de[1] + de[2])
    if cnu > 0.0:
        p, _, Kb, _ = ksec(pn, dev, a, pmin)
        G = cnu * Kb
    else:
        p, _ = pel(pn, dev, a, pmin)
    d3 = dev / 3.0
    for i in range(3):
        out[i] = p + sig[i] - pn + 2.0 * G * (alpha_ * de[i] - d3)
    for i in range(3, 6):
        out[i] = sig[i] + G * alpha_ * de[i]


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def pegasus_step(al, Fn, a0, F0, a1, F1):
    """Pegasus update of the bracket [a0, a1] (values F0, F1) after the new iterate al
    with value Fn; returns (a0, F0, a1, F1). Shared by the elastic-plastic intersections
    of the explicit integrators (here and constitutive._sand_kernels)."""
    if Fn * F0 < 0.0:
        a1 = a0
        F1 = F0
    else:
        F1 = F1 * F0 / (F0 + Fn)
    return al, Fn, a1, F1


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _fval(model, sig, px, props):
    p = (sig[0] + sig[1] + sig[2]) / 3.0
    s0 = sig[0] - p
    s1 = sig[1] - p
    s2 = sig[2] - p
    ss = s0 * s0 + s1 * s1 + s2 * s2 + 2.0 * (sig[3] ** 2 + sig[4] ** 2 + sig[5] ** 2)
    q = SQ32 * math.sqrt(ss)
    alpha = props[P_ME] / props[P_MC]
    g = 1.0
    if alpha != 1.0 and q > 1e-13 * px:
        gx = np.empty(6)
        x3 = sin3theta_and_grad(s0, s1, s2, sig[3], sig[4], sig[5], gx)
        g, _ = lode(x3, alpha)
    return fnorm(model, p, q, px, g, props)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _plastic_rate(model, flow, sig, px, de, a, b, G, cnu, props, dsig, fa, ga, gx, De, Dg):
    """Forward-Euler elastoplastic increment for strain ``de``: writes dsig; returns
    (dpx, dlam * g_p, dlam * g_q). G at the current pressure with constant nu."""
    p = (sig[0] + sig[1] + sig[2]) / 3.0
    pmin = props[P_PMIN]
    _elastic_D(p, a, _gat(p, a, pmin, G, cnu), pmin, De)
    Fn, Fpx, Gp, Gq = _grads(model, flow, sig, px, props, fa, ga, gx)
    num = 0.0
    den = 0.0
    for i in range(6):
        wi = 1.0 if i < 3 else 2.0
        s = 0.0
        t = 0.0
        for j in range(6):
            wj = 1.0 if j < 3 else 2.0
            s += De[i, j] * de[j]
            t += De[i, j] * wj * ga[j]
        dsig[i] = s
        Dg[i] = t
        num += wi * fa[i] * s
        den += wi * fa[i] * t
    A = -Fpx * b * px * Gp
    den += A
    if num <= 0.0 or den <= 0.0:
        return 0.0, 0.0, 0.0
    dl = num / den
    for i in range(6):
        dsig[i] -= dl * Dg[i]
    return dl * b * px * Gp, dl * Gp, dl * Gq


@njit(cache=True, fastmath=_FM, error_model="numpy")
def explicit_update(sig, sv, de, props, sig_out, sv_out, D):
    """Explicit substepping update (see :func:`_explicit_core`); a failed point keeps its
    input state and reports the status."""
    st = _explicit_core(sig, sv, de, props, sig_out, sv_out, D)
    if st == MAX_SUBSTEPS or st == NO_CONVERGENCE:
        # documented fallback (e.g. the OCC vertex, where the associated flow direction
        # is undefined and substepping chatters): the implicit return, flagged by a
        # negative iteration count in statev[S_NIT]
        # (G frozen, as the explicit integrator ignores secant_G)
        st = implicit_update(sig, sv, de, props, sig_out, sv_out, D, None)
        if st == OK:
            sv_out[S_NIT] = -max(sv_out[S_NIT], 1.0)
    if st == OK and not _finite_out(sig_out, sv_out, D):
        st = NON_FINITE
    if st != OK:
        for i in range(6):
            sig_out[i] = sig[i]
        for i in range(sv.shape[0]):
            sv_out[i] = sv[i]
    return st


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _explicit_core(sig, sv, de, props, sig_out, sv_out, D):
    """Explicit modified-Euler substepping with error control and consistent drift
    correction (Sloan, Abbo & Sheng 2001). Returns a status code; D = continuum
    elastoplastic tangent at the final state."""
    for i in range(6):
        sig_out[i] = sig[i]
    for i in range(sv.shape[0]):
        sv_out[i] = sv[i]
    if not (_finite(sig) and _finite(sv) and _finite(de)):
        return BAD_INPUT
    if not _in_domain(sv, props):
        return BAD_INPUT
    if not (sig[0] + sig[1] + sig[2]) > 0.0:
        # a start at or below the tension cut-off is the stress-free state
        sig = np.zeros(6)
    model = int(props[P_MODEL])
    flow = int(props[P_FLOW])
    pmin = props[P_PMIN]
    STOL = props[P_STOL]
    FTOL = props[P_FTOL]
    maxsteps = int(props[P_MAXSTEPS])
    px = sv[S_PX]
    en = sv[S_E]
    v = 1.0 + en if props[P_VMODE] == 0.0 else sv[S_V0]
    pn = (sig[0] + sig[1] + sig[2]) / 3.0
    a, G = _elastic_moduli(pn, v, props)
    # constant nu: G = cnu K(p) follows the pressure (secant over elastic parts, current
    # value in every substep); constant G: cnu = 0
    cnu = 0.0
    if props[P_EMODE] != 1.0:
        cnu = _g_over_k(props)
    b = v / (props[P_LAM] - props[P_KAP])
    dev = de[0] + de[1] + de[2]
    sv_out[S_E] = (1.0 + en) * math.exp(-dev) - 1.0
    fa = np.empty(6)
    ga = np.empty(6)
    gx = np.empty(6)
    De = np.empty((6, 6))
    Dg = np.empty(6)
    tmp = np.empty(6)
    se = np.empty(6)
    _elastic_trial(sig, de, 1.0, a, G, cnu, pmin, se)
    if not ((se[0] + se[1] + se[2]) > 0.0 or pn > 0.0):
        # np.bool_: a literal True would compile a second _stress_free (as the implicit
        # step's run-time want_tangent does not)
        return _stress_free(sv, sv_out[S_E], a, props, sig_out, sv_out, D, np.bool_(True))
    fe = _fval(model, se, px, props)
    if fe <= FTOL:
        sig_out[:] = se
        pe = (se[0] + se[1] + se[2]) / 3.0
        # tangent of the elastic update: K at the end pressure (exact for the
        # exponential law); with constant nu the secant G and its dependence on
        # d eps_v (column term 2 de_dev dG/d eps_v), else constant G
        _, Kt, Kb, dKb = ksec(pn, dev, a, pmin)
        Ge = cnu * Kb if cnu > 0.0 else G
        _iso_tangent(D, Kt, Ge, 1.0)
        if cnu > 0.0:
            dG = cnu * dKb
            d3 = dev / 3.0
            for i in range(6):
                dsi = 2.0 * (de[i] - d3) if i < 3 else de[i]
                for j in range(3):
                    D[i, j] += dsi * dG
        sv_out[S_NIT] = 0.0
        sv_out[S_PLASTIC] = 0.0
        return OK
    f0 = _fval(model, sig, px, props)
    # --- elastic fraction alpha (Pegasus on f(sigma_e(alpha)) = 0)
    a0 = 0.0
    a1 = 1.0
    F0 = f0
    F1 = fe
    if abs(f0) <= FTOL or f0 > 0.0:
        # on the surface: loading or unloading-reloading?
        p0 = pn
        _elastic_D(p0, a, _gat(p0, a, pmin, G, cnu), pmin, De)
        _grads(model, flow, sig, px, props, fa, ga, gx)
        dot = 0.0
        nf = 0.0
        nd = 0.0
        for i in range(6):
            wi = 1.0 if i < 3 else 2.0
            s = 0.0
            for j in range(6):
                s += De[i, j] * de[j]
            dot += wi * fa[i] * s
            nf += wi * fa[i] * fa[i]
            nd += wi * s * s
        if dot >= -1e-6 * math.sqrt(nf * nd):
            a1 = 0.0
            F0 = F1 = 0.0
        else:
            found = False
            for kk in range(1, 21):
                al = kk / 20.0
                _elastic_trial(sig, de, al, a, G, cnu, pmin, tmp)
                fv = _fval(model, tmp, px, props)
                if fv < -FTOL:
                    a0 = al
                    F0 = fv
                    found = True
                    break
            if not found:
                a1 = 0.0
                F0 = F1 = 0.0
    if a1 > 0.0:
        for it in range(60):
            al = a1 - F1 * (a1 - a0) / (F1 - F0)
            _elastic_trial(sig, de, al, a, G, cnu, pmin, tmp)
            Fn = _fval(model, tmp, px, props)
            if abs(Fn) <= FTOL:
                break
            a0, F0, a1, F1 = pegasus_step(al, Fn, a0, F0, a1, F1)
        alpha_el = al
    else:
        alpha_el = 0.0
    _elastic_trial(sig, de, alpha_el, a, G, cnu, pmin, se)
    # --- plastic substepping over (1 - alpha_el) de
    s = se.copy()
    dr = np.empty(6)
    for i in range(6):
        dr[i] = (1.0 - alpha_el) * de[i]
    ds1 = np.empty(6)
    ds2 = np.empty(6)
    s2 = np.empty(6)
    dsub = np.empty(6)
    T = 0.0
    dT = 1.0
    evp = 0.0
    eqp = 0.0
    nsteps = 0
    failed_prev = False
    while T < 1.0:
        nsteps += 1
        if nsteps > maxsteps:
            return MAX_SUBSTEPS
        for i in range(6):
            dsub[i] = dT * dr[i]
        dpx1, dv1, dq1 = _plastic_rate(model, flow, s, px, dsub, a, b, G, cnu, props, ds1,
                                       fa, ga, gx, De, Dg)
        for i in range(6):
            s2[i] = s[i] + ds1[i]
        px2 = px + dpx1
        if px2 <= 0.0 or (s2[0] + s2[1] + s2[2]) <= 0.0:
            dT *= 0.25
            failed_prev = True
            if dT < 1e-12:
                return NO_CONVERGENCE
            continue
        dpx2, dv2, dq2 = _plastic_rate(model, flow, s2, px2, dsub, a, b, G, cnu, props, ds2,
                                       fa, ga, gx, De, Dg)
        err = 0.0
        nrm = 0.0
        for i in range(6):
            wi = 1.0 if i < 3 else 2.0
            tmp[i] = s[i] + 0.5 * (ds1[i] + ds2[i])
            err += wi * (ds2[i] - ds1[i]) ** 2
            nrm += wi * tmp[i] ** 2
        pxn = px + 0.5 * (dpx1 + dpx2)
        R = max(0.5 * math.sqrt(err / max(nrm, 1e-300)), 0.5 * abs(dpx2 - dpx1) / pxn, 1e-16)
        if not math.isfinite(R) or pxn <= 0.0:
            dT *= 0.25
            failed_prev = True
            if dT < 1e-12:
                return NO_CONVERGENCE
            continue
        if R > STOL:
            dT *= max(0.9 * math.sqrt(STOL / R), 0.1)
            failed_prev = True
            if dT < 1e-12:
                return NO_CONVERGENCE
            continue
        # accept
        s[:] = tmp
        px = pxn
        evp += 0.5 * (dv1 + dv2)
        eqp += 0.5 * (dq1 + dq2)
        # drift correction (consistent, then normal if needed)
        for it in range(20):
            Fn = _fval(model, s, px, props)
            if abs(Fn) <= FTOL:
                break
            p = (s[0] + s[1] + s[2]) / 3.0
            _elastic_D(p, a, _gat(p, a, pmin, G, cnu), pmin, De)
            _, Fpx, Gp, Gq = _grads(model, flow, s, px, props, fa, ga, gx)
            # raw F = Fn * scale
            scale = px * px if model == MODEL_MCC else px
            Fraw = Fn * scale
            den = 0.0
            for i in range(6):
                wi = 1.0 if i < 3 else 2.0
                t = 0.0
                for j in range(6):
                    wj = 1.0 if j < 3 else 2.0
                    t += De[i, j] * wj * ga[j]
                Dg[i] = t
                den += wi * fa[i] * t
            A = -Fpx * b * px * Gp
            dl = Fraw / (den + A)
            for i in range(6):
                tmp[i] = s[i] - dl * Dg[i]
            pxt = px * math.exp(b * dl * Gp)
            if abs(_fval(model, tmp, pxt, props)) < abs(Fn):
                s[:] = tmp
                px = pxt
                evp += dl * Gp
                eqp += dl * Gq
            else:
                nf = 0.0
                for i in range(6):
                    wi = 1.0 if i < 3 else 2.0
                    nf += wi * fa[i] * fa[i]
                dl = Fraw / nf
                for i in range(6):
                    s[i] -= dl * fa[i]
        T += dT
        fac = min(0.9 * math.sqrt(STOL / R), 1.1)
        if failed_prev:
            fac = min(fac, 1.0)
            failed_prev = False
        dT = min(dT * max(fac, 0.1), 1.0 - T)
        if dT <= 0.0:
            break
    if not abs(_fval(model, s, px, props)) <= FTOL:
        # drift correction did not reach the surface (seen only next to the S apex,
        # p << p_min), or the state left the floating-point range: not a silent result,
        # the caller falls back to the implicit return
        return NO_CONVERGENCE
    sig_out[:] = s
    sv_out[S_PX] = px
    sv_out[S_EVP] = sv[S_EVP] + evp
    sv_out[S_EQP] = sv[S_EQP] + abs(eqp)
    sv_out[S_NIT] = nsteps
    sv_out[S_PLASTIC] = 1.0
    # continuum elastoplastic tangent at the final state
    p = (s[0] + s[1] + s[2]) / 3.0
    _elastic_D(p, a, _gat(p, a, pmin, G, cnu), pmin, De)
    _, Fpx, Gp, Gq = _grads(model, flow, s, px, props, fa, ga, gx)
    den = -Fpx * b * px * Gp
    fD = np.zeros(6)
    for i in range(6):
        wi = 1.0 if i < 3 else 2.0
        t = 0.0
        for j in range(6):
            wj = 1.0 if j < 3 else 2.0
            t += De[i, j] * wj * ga[j]
        Dg[i] = t
    for j in range(6):
        t = 0.0
        for i in range(6):
            wi = 1.0 if i < 3 else 2.0
            t += wi * fa[i] * De[i, j]
        fD[j] = t
    for i in range(6):
        wi = 1.0 if i < 3 else 2.0
        den += wi * fa[i] * Dg[i]
    for i in range(6):
        for j in range(6):
            D[i, j] = De[i, j] - (Dg[i] * fD[j] / den if den > 0.0 else 0.0)
    if not _finite_out(sig_out, sv_out, D):
        # e.g. the gradients at p -> 0 of the S surface: the implicit return instead
        return NO_CONVERGENCE
    return OK


# ====================================================================== batches
# One batch kernel per elasticity variant, each compiled on its first call only: the
# secant-G return is a second specialisation of implicit_step that a model with G frozen
# (the default) never runs.
@njit(cache=True, parallel=True, fastmath=_FM, error_model="numpy", _nrt=False)
def implicit_batch_frozen(sig, sv, de, props, sig_out, sv_out, D, status):
    for i in prange(sig.shape[0]):
        status[i] = implicit_update(sig[i], sv[i], de[i], props, sig_out[i], sv_out[i], D[i],
                                    None)


@njit(cache=True, parallel=True, fastmath=_FM, error_model="numpy", _nrt=False)
def implicit_batch_secant(sig, sv, de, props, sig_out, sv_out, D, status):
    c = _g_over_k(props)
    for i in prange(sig.shape[0]):
        status[i] = implicit_update(sig[i], sv[i], de[i], props, sig_out[i], sv_out[i], D[i],
                                    c)


# Serial twins for one point or a few (``update`` of one point, the material-point driver):
# the parallel loop is a compile of its own and a thread launch per call, both larger than
# a handful of returns; implicit_step and explicit_update are shared, not compiled again.
# Written out, not made by jitting one loop twice: Numba's cache is keyed by the Python
# function, not by its parallel flag, so two such dispatchers would share a cache entry.
@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def implicit_serial_frozen(sig, sv, de, props, sig_out, sv_out, D, status):
    for i in range(sig.shape[0]):
        status[i] = implicit_update(sig[i], sv[i], de[i], props, sig_out[i], sv_out[i], D[i],
                                    None)


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def implicit_serial_secant(sig, sv, de, props, sig_out, sv_out, D, status):
    c = _g_over_k(props)
    for i in range(sig.shape[0]):
        status[i] = implicit_update(sig[i], sv[i], de[i], props, sig_out[i], sv_out[i], D[i],
                                    c)


#: below this many points a batch runs on the serial twins: one point (``update``, the
#: driver). Two points of the sand model already run faster in parallel on two threads;
#: Cam-clay breaks even at 32-64 (docs/performance.md, "Serial twins")
PARALLEL_MIN_POINTS = 2


def serial_for(n) -> bool:
    """Whether a batch of ``n`` points (None: many) runs on the serial twins."""
    if n is None:
        return False
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n (number of points) must be None or an integer >= 0, got {n!r}")
    return n < PARALLEL_MIN_POINTS


def implicit_kernel(props, n=None):
    """The implicit batch kernel for ``props`` and ``n`` points (None: many):
    :func:`implicit_batch_secant` for secant_G (props[P_EMODE] = 2), else
    :func:`implicit_batch_frozen`; their serial twins where :func:`serial_for`."""
    serial = serial_for(n)
    if props[P_EMODE] == 2.0:
        return implicit_serial_secant if serial else implicit_batch_secant
    return implicit_serial_frozen if serial else implicit_batch_frozen


def implicit_batch(sig, sv, de, props, sig_out, sv_out, D, status):
    """Implicit update of N points (soil convention): stress (N, 6), statev (N, NSTATV),
    strain increment (N, 6) in; stress, statev, tangent (N, 6, 6) and status (N,) out
    (preallocated, C-contiguous float64 / int64). The kernel of :func:`implicit_kernel`."""
    implicit_kernel(props)(sig, sv, de, props, sig_out, sv_out, D, status)


@njit(cache=True, parallel=True, fastmath=_FM, error_model="numpy")
def explicit_batch(sig, sv, de, props, sig_out, sv_out, D, status):
    for i in prange(sig.shape[0]):
        status[i] = explicit_update(sig[i], sv[i], de[i], props, sig_out[i], sv_out[i], D[i])


@njit(cache=True, fastmath=_FM, error_model="numpy")
def explicit_serial(sig, sv, de, props, sig_out, sv_out, D, status):
    for i in range(sig.shape[0]):
        status[i] = explicit_update(sig[i], sv[i], de[i], props, sig_out[i], sv_out[i], D[i])


def explicit_kernel(n=None):
    """The explicit batch kernel for ``n`` points (None: many): :func:`explicit_batch`, or
    :func:`explicit_serial` where :func:`serial_for`."""
    return explicit_serial if serial_for(n) else explicit_batch


@njit(cache=True, fastmath=_FM, error_model="numpy")
def yield_batch(sig, sv, props, out):
    model = int(props[P_MODEL])
    for i in range(sig.shape[0]):
        out[i] = _fval(model, sig[i], sv[i, S_PX], props)


# ====================================================================== driver
# The driver's Newton loop (``_driver_kernels.drive``) on this module's batch kernels, one
# cached wrapper per kernel (a loop compiled with a kernel argument is not cached).


# The driver runs one point: on the serial twins (DRIVES is keyed by the kernel
# batch_kernel_of names, the parallel one).
@njit(cache=True, error_model="numpy")
def drive_implicit_frozen(args):
    return drive(implicit_serial_frozen, args)


@njit(cache=True, error_model="numpy")
def drive_implicit_secant(args):
    return drive(implicit_serial_secant, args)


@njit(cache=True, error_model="numpy")
def drive_explicit(args):
    return drive(explicit_serial, args)


DRIVES = {implicit_batch_frozen: drive_implicit_frozen,
          implicit_batch_secant: drive_implicit_secant,
          explicit_batch: drive_explicit}
