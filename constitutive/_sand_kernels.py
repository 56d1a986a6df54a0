"""Numba kernels of the bounding-surface sand model (constitutive.sand): Dafalias & Manzari
(2004), soil convention (compression positive), Voigt order 11,22,33,12,13,23, stresses as
tensor components, strains with engineering shear.

Plain functions on arrays that never raise; they return the status codes of
``constitutive._kernels`` (``LIQUEFIED`` when p falls to p_min). Layouts: ``Q_*`` (props)
and ``T_*`` (statev) below, documented in constitutive.sand and docs/sand.md.

Integration: explicit modified-Euler substepping with relative error control (Sloan, Abbo
& Sheng 2001) on stress, back-stress ratio and fabric tensors together, on a dyadic grid of
substep sizes, each plastic substep also bounded for the stability of the stiff
cone-direction mode; the elastic-plastic intersection by Pegasus, unloading inside the
narrow cone detected from the loading index, and the drift correction an exact projection
of the deviator onto the cone at fixed p and alpha after every plastic substep. The
tangent returned is the continuum elastoplastic one at the final state, or (props[Q_TANG]
= 1) the algorithmic one, d sigma_{n+1}/d Delta eps of this update itself, by forward
differences of the update (6 more integrations: the dyadic substep grid makes the update a
smooth function of the increment, so the differences are accurate to ~1e-7).

props[Q_INTEG] = INTEG_CUTTING_PLANE selects the cutting-plane return instead
(:func:`_cp_step`, :func:`_cp_integrate`; Ortiz & Simo 1986): an elastic predictor and
corrections along the flow quantities of the current state from the consistency
condition linearised there (no Jacobian), with a midpoint predictor, subdivision and the
plain return as fallbacks; statuses and statev as above (``iterations`` = corrections).
"""
import math

import numpy as np
from numba import njit, prange

from ._kernels import (_FM, OK, NO_CONVERGENCE, BAD_INPUT, MAX_SUBSTEPS, LIQUEFIED,
                       VOID_RATIO, NON_FINITE, _finite, _iso_tangent, pegasus_step,
                       voigt_square, serial_for)
from ._driver_kernels import drive

# ---------------------------------------------------------------- layouts
(Q_G0, Q_NU, Q_M, Q_C, Q_LAMC, Q_EC0, Q_XI, Q_MCONE, Q_H0, Q_CH, Q_NB, Q_A0, Q_ND,
 Q_ZMAX, Q_CZ, Q_PA, Q_PMIN, Q_KF, Q_CF, Q_STOL, Q_FTOL, Q_MAXSTEPS, Q_UTOL,
 Q_TANG, Q_INTEG, Q_CPIT, Q_CPSPLIT, Q_CPTOL, Q_CPMID, Q_CPETOL, Q_CPLINE, Q_CPDP,
 Q_NE, Q_CNB, Q_NP, Q_EG, Q_CK) = range(37)
NQ = 37
SPLIT = -1           # internal status of _cp_step: the increment is too large, subdivide
TANGENT_CONTINUUM, TANGENT_ALGORITHMIC = 0, 1     # values of props[Q_TANG]
INTEG_EXPLICIT, INTEG_CUTTING_PLANE = 0, 1        # values of props[Q_INTEG]
NW = 29                                           # length of the work vector of _plastic

T_E = 0
T_ALPHA = 1          # 1..6 back-stress ratio alpha (deviatoric)
T_Z = 7              # 7..12 fabric-dilatancy tensor z
T_AIN = 13           # 13..18 alpha_in, alpha at the last load reversal
T_EVP = 19
T_EQP = 20
T_NIT = 21
T_PLASTIC = 22
T_F = 23             # 23..28 fabric tensor F (deviatoric) of the noncoaxial flow term
T_EPS_P = 29         # 29..34 accumulated plastic strain (Voigt, engineering shear)
NT = 35

# packed integration state y: sigma, alpha, z, F, e, eps_p, eps_q_p
Y_SIG, Y_AL, Y_Z, Y_F, Y_E, Y_EP, Y_EQ = 0, 6, 12, 18, 24, 25, 31
NY = 32

SQ23 = math.sqrt(2.0 / 3.0)
SQ6 = math.sqrt(6.0)
C3C = 3.0 * math.sqrt(1.5)


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _dd(a, i, b, j):
    """Double contraction a:b of two symmetric tensors stored as Voigt tensor components
    starting at a[i], b[j]."""
    return (a[i] * b[j] + a[i + 1] * b[j + 1] + a[i + 2] * b[j + 2]
            + 2.0 * (a[i + 3] * b[j + 3] + a[i + 4] * b[j + 4] + a[i + 5] * b[j + 5]))


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _pressure_factor(x, ne):
    """(p/p_a)^n_e of the elastic moduli, x = p/p_a > 0; the published n_e = 1/2 by a
    square root (the default's results stay those of the plain formula)."""
    if ne == 0.5:
        return math.sqrt(x)
    if ne == 0.0:
        return 1.0
    return math.exp(ne * math.log(x))


# called, not inlined: it runs only where c_k != 0, and each of the nine call sites would
# otherwise compile its loop again
@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _softening(y, p, ck):
    """1 + c_k eta^2, the divisor of the elastic moduli under a deviatoric stress, eta =
    q/p of the stress in y[0:6] (tensor shear components) at mean stress p > 0 (the DEM's
    loss of stiffness at constant void ratio; c_k = 0 in the paper, docs/heldout.md,
    "stiffness probes")."""
    s2 = 0.0
    for i in range(3):
        d = y[i] - p
        s2 += d * d
    s2 += 2.0 * (y[3] * y[3] + y[4] * y[4] + y[5] * y[5])
    return 1.0 + ck * 1.5 * s2 / (p * p)


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def moduli(p, e, pr, y):
    """Hypoelastic moduli (Pa) at mean stress p, void ratio e and the stress y[0:6]:
    G = G0 p_a (e_g - e)^2/(1 + e) (p/p_a)^n_e / (1 + c_k eta^2),
    K = 2(1 + nu)/(3(1 - 2 nu)) G, p floored at p_min. Dafalias & Manzari (2004) have
    n_e = 1/2, e_g = 2.97, c_k = 0; a packing of linear springs has n_e ≈ 0.05–0.2
    (docs/heldout.md)."""
    pa = pr[Q_PA]
    pp = max(p, pr[Q_PMIN])
    # (e_g - e)^2/(1 + e): Hardin's void-ratio function, e_g = 2.97 in the paper
    G = pr[Q_G0] * pa * (pr[Q_EG] - e) ** 2 / (1.0 + e) * _pressure_factor(pp / pa, pr[Q_NE])
    if pr[Q_CK] != 0.0:
        G /= _softening(y, pp, pr[Q_CK])
    nu = pr[Q_NU]
    return G, 2.0 * (1.0 + nu) / (3.0 * (1.0 - 2.0 * nu)) * G


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _ratio_from_cone_axis(y, p, ip):
    """r − α, the stress ratio s/p (ip = 1/p) measured from the cone's axis α (Voigt,
    tensor shear components)."""
    return ((y[0] - p) * ip - y[Y_AL], (y[1] - p) * ip - y[Y_AL + 1],
            (y[2] - p) * ip - y[Y_AL + 2], y[3] * ip - y[Y_AL + 3],
            y[4] * ip - y[Y_AL + 4], y[5] * ip - y[Y_AL + 5])


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def fcone(y, pr):
    """Normalised yield function f/p = ||r - alpha|| - sqrt(2/3) m, r = s/p (stress-ratio
    units, 0 on the cone, < 0 inside); 1.0 for p <= 0."""
    p = (y[0] + y[1] + y[2]) / 3.0
    if p <= 0.0:
        return 1.0
    ip = 1.0 / p
    d0, d1, d2, d3, d4, d5 = _ratio_from_cone_axis(y, p, ip)
    return (math.sqrt(d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (d3 * d3 + d4 * d4 + d5 * d5))
            - SQ23 * pr[Q_MCONE])


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _elastic_rate(y, de, G, K, dy):
    dev = de[0] + de[1] + de[2]
    d3 = dev / 3.0
    for i in range(3):
        dy[i] = K * dev + 2.0 * G * (de[i] - d3)
    for i in range(3, 6):
        dy[i] = G * de[i]
    for i in range(6, NY):
        dy[i] = 0.0
    dy[Y_E] = -(1.0 + y[Y_E]) * dev


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _plastic(y, ain, pr, w, stiff=True):
    """Everything of the plastic rate equations at state y that does not depend on the
    strain increment, written into the work vector w:
    w[0:6] n, w[6:12] R' (deviatoric flow), w[12:18] alpha_b - alpha, w[18] D, w[19] N,
    w[20] K_p, w[21] h, w[22] G, w[23] K, w[24] psi, w[25] (alpha - alpha_in):n,
    w[26] R':n, w[27] the stiffness of the cone direction (see the end; only if ``stiff``:
    the explicit scheme's step bound), w[28] ||r - alpha||.
    Dafalias & Manzari (2004): n = (r - alpha)/||r - alpha||, cos 3theta = sqrt6 tr n^3,
    g = 2c/((1 + c) - (1 - c) cos 3theta); alpha^b,d = sqrt(2/3)(g M exp(-+n_b,d psi) - m) n
    (eq. 19), n_b scaled by ((1 + c_nb) + (1 - c_nb) cos 3theta)/2 where c_nb != 1 (a
    DEM's peak is more Lode-dependent than its critical state, docs/heldout.md; at
    psi = 0 the surfaces meet whatever c_nb, so the critical state stays unique); K_p = 2/3 p h (alpha^b - alpha):n with h = b0/((alpha - alpha_in):n),
    b0 = G0 h0 (1 - c_h e)(p/p_a)^(-1/2) (eq. 24); D = A0 (1 + <z:n>)(alpha^d - alpha):n
    (times (p/p_a)^-n_p where n_p != 0);
    R' = B n - C (n^2 - I/3), B = 1 + 3/2 (1 - c)/c g cos 3theta,
    C = 3 sqrt(3/2) (1 - c)/c g; N = alpha:n + sqrt(2/3) m (df/dsigma = n - N/3 I);
    plus the fabric term k_F (F - (F:n) n) in R' (orthogonal to n, so it leaves the
    loading index unchanged). Returns False where n is undefined (r = alpha) or p <= 0."""
    p = (y[0] + y[1] + y[2]) / 3.0
    if p <= 0.0:
        return False
    ip = 1.0 / p
    for i in range(6):
        w[i] = (y[i] - (p if i < 3 else 0.0)) * ip - y[Y_AL + i]
    nr = math.sqrt(_dd(w, 0, w, 0))
    if not nr > 0.0:
        return False
    inr = 1.0 / nr
    for i in range(6):
        w[i] *= inr
    w[28] = nr
    e = y[Y_E]
    pa = pr[Q_PA]
    # one logarithm for both powers of p/p_a (the elastic 1/2 and the CSL's xi)
    lp = math.log(max(p, pr[Q_PMIN]) / pa)
    sp = math.sqrt(max(p, pr[Q_PMIN]) / pa)
    ne = pr[Q_NE]
    G = pr[Q_G0] * pa * (pr[Q_EG] - e) ** 2 / (1.0 + e) * (sp if ne == 0.5 else math.exp(ne * lp))
    if pr[Q_CK] != 0.0:
        G /= _softening(y, max(p, pr[Q_PMIN]), pr[Q_CK])
    nu = pr[Q_NU]
    K = 2.0 * (1.0 + nu) / (3.0 * (1.0 - 2.0 * nu)) * G
    c = pr[Q_C]
    M = pr[Q_M]
    m = pr[Q_MCONE]
    n0, n1, n2, n3, n4, n5 = w[0], w[1], w[2], w[3], w[4], w[5]
    # n.n (Voigt) and tr n^3
    q0, q1, q2, q3, q4, q5 = voigt_square(n0, n1, n2, n3, n4, n5)
    tn3 = q0 * n0 + q1 * n1 + q2 * n2 + 2.0 * (q3 * n3 + q4 * n4 + q5 * n5)
    c3 = min(max(SQ6 * tn3, -1.0), 1.0)
    g = 2.0 * c / ((1.0 + c) - (1.0 - c) * c3)
    cnb = pr[Q_CNB]
    nb = pr[Q_NB] if cnb == 1.0 else pr[Q_NB] * 0.5 * ((1.0 + cnb) + (1.0 - cnb) * c3)
    psi = e - (pr[Q_EC0] - pr[Q_LAMC] * math.exp(pr[Q_XI] * lp))
    ab = SQ23 * (g * M * math.exp(-nb * psi) - m)
    ad = SQ23 * (g * M * math.exp(pr[Q_ND] * psi) - m)
    an = _dd(y, Y_AL, w, 0)
    zn = _dd(y, Y_Z, w, 0)
    ain_n = 0.0
    for i in range(6):
        ain_n += (1.0 if i < 3 else 2.0) * ain[i] * w[i]
    a_ain = an - ain_n
    # h = b0/((alpha - alpha_in):n) with b0 = G0 h0 (1 - c_h e)/sqrt(p/p_a). At a load
    # reversal (alpha - alpha_in):n -> 0+ and h -> infinity: the response is elastic at
    # first (the paper's intent); the floor only keeps h finite
    h = pr[Q_G0] * pr[Q_H0] * (1.0 - pr[Q_CH] * e) / (sp * max(a_ain, 1e-12))
    Kp = 2.0 / 3.0 * p * h * (ab - an)
    Ad = pr[Q_A0] * (1.0 + max(zn, 0.0))
    if pr[Q_NP] != 0.0:
        Ad *= math.exp(-pr[Q_NP] * lp)
    D = Ad * (ad - an)
    ic = (1.0 - c) / c
    B = 1.0 + 1.5 * ic * g * c3
    C = C3C * ic * g
    kF = pr[Q_KF]
    Fn = _dd(y, Y_F, w, 0) if kF != 0.0 else 0.0
    t3 = 1.0 / 3.0
    w[6] = B * n0 - C * (q0 - t3)
    w[7] = B * n1 - C * (q1 - t3)
    w[8] = B * n2 - C * (q2 - t3)
    w[9] = B * n3 - C * q3
    w[10] = B * n4 - C * q4
    w[11] = B * n5 - C * q5
    for i in range(6):
        if kF != 0.0:
            w[6 + i] += kF * (y[Y_F + i] - Fn * w[i])
        w[12 + i] = ab * w[i] - y[Y_AL + i]
    w[18] = D
    w[19] = an + SQ23 * m
    w[20] = Kp
    w[21] = h
    w[22] = G
    w[23] = K
    w[24] = psi
    w[25] = a_ain
    w[26] = B - C * tn3          # R':n (the fabric term is orthogonal to n)
    # decay rate, per unit plastic multiplier, of a deviation of n from its direction:
    # through alpha_b = |alpha_b| n in d alpha and through R' in d sigma (both ~ 1/cone)
    if stiff:
        w[27] = ((2.0 / 3.0 * h * abs(ab) + 2.0 * G * (abs(B) + abs(C) + abs(kF)) * ip)
                 / (SQ23 * m))
    return True


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _loading(w, de):
    """Numerator and denominator of the loading index L = (df/dsigma : E : de) /
    (K_p + df/dsigma : E : R)."""
    G = w[22]
    K = w[23]
    dev = de[0] + de[1] + de[2]
    nde = (w[0] * de[0] + w[1] * de[1] + w[2] * de[2]
           + w[3] * de[3] + w[4] * de[4] + w[5] * de[5])
    num = 2.0 * G * nde - w[19] * K * dev
    den = w[20] + 2.0 * G * w[26] - K * w[18] * w[19]
    return num, den


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _plastic_rate(y, w, de, L, pr, dy):
    """Rates for a plastic increment with loading index L > 0 (w from :func:`_plastic`):
    d eps^p = L (R' + D/3 I); d sigma = E:(d eps - d eps^p); d alpha = L 2/3 h
    (alpha^b - alpha); dz = -c_z <-L D> (z_max n + z); dF = c_F L (n - F)."""
    G = w[22]
    K = w[23]
    D = w[18]
    dev = de[0] + de[1] + de[2]
    d3 = dev / 3.0
    for i in range(3):
        dy[i] = K * (dev - L * D) + 2.0 * G * (de[i] - d3 - L * w[6 + i])
    for i in range(3, 6):
        dy[i] = G * (de[i] - 2.0 * L * w[6 + i])
    ch = L * 2.0 / 3.0 * w[21]
    dvn = max(-L * D, 0.0) * pr[Q_CZ]
    zmax = pr[Q_ZMAX]
    cf = pr[Q_CF] * L
    for i in range(6):
        dy[Y_AL + i] = ch * w[12 + i]
        dy[Y_Z + i] = -dvn * (zmax * w[i] + y[Y_Z + i])
        dy[Y_F + i] = cf * (w[i] - y[Y_F + i])
        dy[Y_EP + i] = L * (w[6 + i] + (D / 3.0 if i < 3 else 0.0)) * (1.0 if i < 3 else 2.0)
    dy[Y_E] = -(1.0 + y[Y_E]) * dev
    # |d eps_q^p| = sqrt(2/3 de^p:de^p) = L sqrt(2/3 R':R')
    dy[Y_EQ] = L * SQ23 * math.sqrt(_dd(w, 6, w, 6))


# :func:`_plastic` and :func:`_plastic_rate` are inlined into the cutting-plane return,
# which is bound by their calls (each passes its arrays as 7 words on the stack); every
# inlined copy costs compile time, so the explicit scheme, whose substeps cost far more
# than a call, and the return's cold paths call them through these
@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _plastic_call(y, ain, pr, w):
    return _plastic(y, ain, pr, w)


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _plastic_rate_call(y, w, de, L, pr, dy):
    _plastic_rate(y, w, de, L, pr, dy)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _rate(y, ain, de, pr, w, dy):
    """Rate of the state for strain ``de`` at y: plastic if the state is on the cone and
    loading, else elastic. Returns 1 plastic, 0 elastic, -1 undefined (p <= 0)."""
    p = (y[0] + y[1] + y[2]) / 3.0
    if not p > 0.0:
        return -1
    if fcone(y, pr) >= -pr[Q_FTOL] and _plastic_call(y, ain, pr, w):
        num, den = _loading(w, de)
        if num > 0.0 and den > 0.0:
            _plastic_rate_call(y, w, de, num / den, pr, dy)
            return 1
        G, K = w[22], w[23]
    else:
        G, K = moduli(p, y[Y_E], pr, y)
    _elastic_rate(y, de, G, K, dy)
    return 0


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _project(y, pr, d):
    """Drift correction: put the deviator back on the cone, s = p (alpha + sqrt(2/3) m n),
    at fixed p and alpha (the exact closest point in deviatoric stress-ratio space);
    ``d`` is work space (>= 6)."""
    p = (y[0] + y[1] + y[2]) / 3.0
    if p <= 0.0:
        return
    ip = 1.0 / p
    for i in range(6):
        d[i] = (y[i] - (p if i < 3 else 0.0)) * ip - y[Y_AL + i]
    nr = math.sqrt(_dd(d, 0, d, 0))
    if not nr > 0.0:
        return
    s = SQ23 * pr[Q_MCONE] / nr
    for i in range(6):
        y[i] = (p if i < 3 else 0.0) + p * (y[Y_AL + i] + s * d[i])


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _elastic_to(y, de, a, pr, out):
    """Forward-Euler elastic state after the fraction a of de (for the intersection)."""
    p = (y[0] + y[1] + y[2]) / 3.0
    G, K = moduli(p, y[Y_E], pr, y)
    dev = a * (de[0] + de[1] + de[2])
    d3 = dev / 3.0
    for i in range(NY):
        out[i] = y[i]
    for i in range(3):
        out[i] += K * dev + 2.0 * G * (a * de[i] - d3)
    for i in range(3, 6):
        out[i] += G * a * de[i]
    out[Y_E] = (1.0 + y[Y_E]) * math.exp(-dev) - 1.0


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _intersect(y, de, pr, tmp, unloading):
    """Elastic fraction a of de at which the state reaches the cone (Pegasus). From inside
    (f < 0) the bracket is [0, 1]; when ``unloading`` from the cone the state first enters
    the cone, so the first fraction k/20 with f < 0 opens the bracket."""
    ftol = pr[Q_FTOL]
    a0 = 0.0
    F0 = fcone(y, pr)
    if unloading:
        found = False
        for k in range(1, 21):
            _elastic_to(y, de, k / 20.0, pr, tmp)
            fv = fcone(tmp, pr)
            if fv < -ftol:
                a0 = k / 20.0
                F0 = fv
                found = True
                break
            if fv > ftol:
                # crossed within the first fractions (a very narrow cone): bisect
                break
        if not found:
            a0 = 0.0
            F0 = -ftol
    a1 = 1.0
    _elastic_to(y, de, 1.0, pr, tmp)
    F1 = fcone(tmp, pr)
    if F1 <= ftol:
        return 1.0
    al = a1
    for it in range(80):
        if F1 == F0:
            break
        al = a1 - F1 * (a1 - a0) / (F1 - F0)
        _elastic_to(y, de, al, pr, tmp)
        Fn = fcone(tmp, pr)
        if abs(Fn) <= ftol:
            break
        a0, F0, a1, F1 = pegasus_step(al, Fn, a0, F0, a1, F1)
    return al


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _pack(sig, sv, y, ain):
    for i in range(6):
        y[Y_SIG + i] = sig[i]
        y[Y_AL + i] = sv[T_ALPHA + i]
        y[Y_Z + i] = sv[T_Z + i]
        y[Y_F + i] = sv[T_F + i]
        y[Y_EP + i] = sv[T_EPS_P + i]
        ain[i] = sv[T_AIN + i]
    y[Y_E] = sv[T_E]
    y[Y_EQ] = sv[T_EQP]


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _tangent_w(w, D):
    """D <- E - (E:R)(df/dsigma:E)/(K_p + df/dsigma:E:R) with everything from the work
    vector w of :func:`_plastic` (E of w's G, K); E alone if the denominator is <= 0."""
    G, K = w[22], w[23]
    _iso_tangent(D, K, G, 1.0)
    den = w[20] + 2.0 * G * w[26] - K * w[18] * w[19]
    if not den > 0.0:
        return
    Dv = w[18]
    NK = w[19] * K
    iden = 1.0 / den
    for i in range(6):
        er = ((K * Dv if i < 3 else 0.0) + 2.0 * G * w[6 + i]) * iden
        for j in range(6):
            D[i, j] -= er * (2.0 * G * w[j] - (NK if j < 3 else 0.0))


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _tangent(y, ain, pr, w, D, plastic):
    """Continuum tangent at y: E, or E - (E:R)(df/dsigma:E)/(K_p + df/dsigma:E:R)."""
    if plastic and _plastic_call(y, ain, pr, w):
        _tangent_w(w, D)
        return
    p = (y[0] + y[1] + y[2]) / 3.0
    G, K = moduli(p, y[Y_E], pr, y)
    _iso_tangent(D, K, G, 1.0)


# a stress ratio this far outside the yield cone (stress-ratio units, ~1e-4 of the cone
# radius of the usual m = 0.01) is no state of the model: every update ends on the cone
# to round-off (the drift correction projects exactly)
CONE_TOL = 1e-6


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _domain(sig, sv, de, pr):
    """The status of a start state before any integration: BAD_INPUT for a non-finite
    value, e <= 0 or a stress ratio outside the yield cone of axis alpha (f/p >
    CONE_TOL); LIQUEFIED for p <= p_min; VOID_RATIO when the increment would end at
    e = (1 + e_n) exp(-d eps_v) - 1 <= 0; else OK."""
    if not (_finite(sig) and _finite(sv) and _finite(de)):
        return BAD_INPUT
    if not sv[T_E] > 0.0:
        return BAD_INPUT
    p = (sig[0] + sig[1] + sig[2]) / 3.0
    if p <= pr[Q_PMIN]:
        return LIQUEFIED
    ip = 1.0 / p
    d = 0.0
    for i in range(6):
        u = (sig[i] - (p if i < 3 else 0.0)) * ip - sv[T_ALPHA + i]
        d += (1.0 if i < 3 else 2.0) * u * u
    if not math.sqrt(d) - SQ23 * pr[Q_MCONE] <= CONE_TOL:
        return BAD_INPUT
    if not (1.0 + sv[T_E]) * math.exp(-(de[0] + de[1] + de[2])) - 1.0 > 0.0:
        return VOID_RATIO
    return OK


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _finite_out(sig, sv, D):
    """Stress, state variables and tangent of an update all finite."""
    s = 0.0
    for i in range(6):
        s += sig[i] * 0.0
        for j in range(6):
            s += D[i, j] * 0.0
    for i in range(sv.shape[0]):
        s += sv[i] * 0.0
    return s == 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy")
def sand_update(sig, sv, de, pr, sig_out, sv_out, D, cp):
    """One strain increment ``de`` (soil convention) of the Dafalias-Manzari model from
    (sig, sv); writes sig_out, sv_out and the tangent D (continuum, or algorithmic when
    pr[Q_TANG] = 1); returns a status code (never OK with a non-finite output). A failed
    point keeps its input state. ``cp``: None for the explicit substepping, any other
    value for the cutting-plane return -- a compile-time choice (Numba prunes the
    ``cp is None`` branches), so that one integrator's update does not compile the
    other's."""
    st = _domain(sig, sv, de, pr)
    if st != OK:
        _keep(sig, sv, sig_out, sv_out)
        return st
    st = _sand_update(sig, sv, de, pr, sig_out, sv_out, D, cp)
    if st == OK and not _finite_out(sig_out, sv_out, D):
        st = NON_FINITE
    if st != OK:
        _keep(sig, sv, sig_out, sv_out)
    return st


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _sand_update(sig, sv, de, pr, sig_out, sv_out, D, cp):
    """:func:`sand_update` after the checks of the start state."""
    st = _integrate_any(sig, sv, de, pr, sig_out, sv_out, D, cp)
    if st != OK or pr[Q_TANG] != TANGENT_ALGORITHMIC:
        return st
    # forward differences of the whole update; the step is relative to the increment so
    # that the columns are the secant of the discrete map, not of the rate equations, and
    # large enough (1e-7) that the stress difference (~E h) is far above round-off
    nde = 0.0
    for i in range(6):
        nde = max(nde, abs(de[i]))
    h = 1e-7 * max(nde, 1e-6)
    d2 = de.copy()
    s2 = np.empty(6)
    v2 = np.empty(sv.shape[0])
    Dj = np.empty((6, 6))
    for j in range(6):
        d2[j] = de[j] + h
        sj = _integrate_any(sig, sv, d2, pr, s2, v2, Dj, cp)
        if sj != OK:
            # the forward point fails (e.g. reaches p_min): the backward difference
            d2[j] = de[j] - h
            sj = _integrate_any(sig, sv, d2, pr, s2, v2, Dj, cp)
            if sj != OK:
                return sj
            for i in range(6):
                D[i, j] = (sig_out[i] - s2[i]) / h
        else:
            for i in range(6):
                D[i, j] = (s2[i] - sig_out[i]) / h
        d2[j] = de[j]
    return OK


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _integrate(sig, sv, de, pr, sig_out, sv_out, D):
    """The integration of one increment (see the module docstring), continuum tangent."""
    for i in range(6):
        sig_out[i] = sig[i]
    for i in range(sv.shape[0]):
        sv_out[i] = sv[i]
    if not (_finite(sig) and _finite(sv) and _finite(de)):
        return BAD_INPUT
    pmin = pr[Q_PMIN]
    if (sig[0] + sig[1] + sig[2]) / 3.0 <= pmin:
        return LIQUEFIED
    STOL = pr[Q_STOL]
    FTOL = pr[Q_FTOL]
    maxsteps = int(pr[Q_MAXSTEPS])
    y = np.empty(NY)
    ain = np.empty(6)
    _pack(sig, sv, y, ain)
    w = np.empty(NW)
    w2 = np.empty(NW)
    d1 = np.empty(NY)
    d2 = np.empty(NY)
    y2 = np.empty(NY)
    tmp = np.empty(NY)
    dsub = np.empty(6)
    # dyadic substeps dT = span 2^-k of the span [T0, 1]: a Newton iteration in the
    # caller perturbs the increment slightly, and with step sizes on a dyadic grid the
    # accept/reject decisions (hence the substep sequence) stay the same, so the update is
    # a smooth function of the increment (what a tight driver or FE Newton needs)
    T = 0.0
    T0 = 0.0
    span = 1.0
    k = 0
    nsteps = 0
    last_plastic = False
    while T < 1.0:
        nsteps += 1
        if nsteps > maxsteps:
            return MAX_SUBSTEPS
        if k > 60:
            return NO_CONVERGENCE
        dT = min(span * 0.5 ** k, 1.0 - T)
        for i in range(6):
            dsub[i] = dT * de[i]
        f0 = fcone(y, pr)
        unloading = False
        loading = False
        num = den = 0.0
        on = f0 >= -FTOL
        if on:
            if _plastic_call(y, ain, pr, w):
                # load reversal (Dafalias & Manzari 2004): alpha_in <- alpha when
                # (alpha - alpha_in):n < 0
                if w[25] < 0.0:
                    for i in range(6):
                        ain[i] = y[Y_AL + i]
                    _plastic_call(y, ain, pr, w)
                num, den = _loading(w, dsub)
                unloading = num <= 0.0
                if den <= 0.0 and num > 0.0:
                    return NO_CONVERGENCE
                loading = not unloading
        crossing = False
        if (not on) or unloading:
            # elastic part up to the cone (or the whole substep)
            a = _intersect(y, dsub, pr, tmp, unloading)
            if a < 1.0:
                a = max(a, 0.0)
                for i in range(6):
                    dsub[i] *= a
                dT *= a
                crossing = True
        # modified Euler step over dsub (the first stage of a loading substep reuses w)
        if loading:
            # stability of the stiff cone-direction mode: z = L Lambda <= 1.5 keeps the
            # modified-Euler amplification |1 - z + z^2/2| < 1 (a bound on the step, not
            # an error estimate: that mode is invisible to the error estimate while small)
            z = num / den * w[27]
            if z > 1.5 and k < 50:
                k += max(1, int(math.log2(z / 1.5)) + 1)
                continue
            _plastic_rate_call(y, w, dsub, num / den, pr, d1)
            r1 = 1
        else:
            r1 = _rate(y, ain, dsub, pr, w, d1)
        if r1 < 0:
            return LIQUEFIED
        for i in range(NY):
            y2[i] = y[i] + d1[i]
        p2 = (y2[0] + y2[1] + y2[2]) / 3.0
        if not p2 > pmin:
            if k > 30:
                return LIQUEFIED
            k += 2
            continue
        if r1 == 1:
            # the second stage stays on the plastic branch (same loading process)
            if _plastic_call(y2, ain, pr, w2):
                num, den = _loading(w2, dsub)
                if num > 0.0 and den > 0.0:
                    _plastic_rate_call(y2, w2, dsub, num / den, pr, d2)
                else:
                    _elastic_rate(y2, dsub, w2[22], w2[23], d2)
            else:
                G2, K2 = moduli(p2, y2[Y_E], pr, y2)
                _elastic_rate(y2, dsub, G2, K2, d2)
        else:
            G2, K2 = moduli(p2, y2[Y_E], pr, y2)
            _elastic_rate(y2, dsub, G2, K2, d2)
        # relative error of stress and back-stress ratio (scaled by p and by the cone)
        es = 0.0
        ns = 0.0
        ea = 0.0
        for i in range(6):
            wi = 1.0 if i < 3 else 2.0
            es += wi * (d2[i] - d1[i]) ** 2
            ns += wi * (y[i] + 0.5 * (d1[i] + d2[i])) ** 2
            ea += wi * (d2[Y_AL + i] - d1[Y_AL + i]) ** 2
        # ... and of r - alpha relative to the cone radius: the direction n of the narrow
        # cone is the stiff mode of the equations (a deviation of n from the loading
        # direction decays at a rate ~ (2G/p + h |alpha_b|)/(sqrt(2/3) m) per unit plastic
        # strain), which explicit substeps must keep stable
        pE = (y2[0] + y2[1] + y2[2]) / 3.0
        pH = pE + 0.5 * (d2[0] + d2[1] + d2[2] - d1[0] - d1[1] - d1[2])
        eu = 0.0
        for i in range(6):
            uE = (y2[i] - (pE if i < 3 else 0.0)) / pE - y2[Y_AL + i]
            sH = y[i] + 0.5 * (d1[i] + d2[i])
            uH = (sH - (pH if i < 3 else 0.0)) / pH - (y[Y_AL + i] + 0.5 * (d1[Y_AL + i]
                                                                            + d2[Y_AL + i]))
            eu += (1.0 if i < 3 else 2.0) * (uH - uE) ** 2
        R = max(0.5 * math.sqrt(es / max(ns, 1e-300)),
                0.5 * math.sqrt(ea) / (pr[Q_MCONE] + math.sqrt(_dd(y, Y_AL, y, Y_AL))),
                (STOL / pr[Q_UTOL]) * math.sqrt(eu) / (SQ23 * pr[Q_MCONE]) if r1 == 1
                else 0.0,
                1e-16)
        if not math.isfinite(R):
            k += 2
            continue
        if R > STOL and k < 40:
            # the modified-Euler error estimate scales with dT^2: skip levels when far off
            k += 1 if R < 4.0 * STOL else 2
            continue
        e_old = y[Y_E]
        for i in range(NY):
            y[i] += 0.5 * (d1[i] + d2[i])
        # e from the total volumetric strain exactly (as the Cam-clay kernels)
        y[Y_E] = (1.0 + e_old) * math.exp(-(dsub[0] + dsub[1] + dsub[2])) - 1.0
        if (y[0] + y[1] + y[2]) / 3.0 <= pmin:
            return LIQUEFIED
        last_plastic = r1 == 1
        if last_plastic:
            # always (not only beyond ftol): a conditional projection would make the
            # result jump with the increment
            _project(y, pr, tmp)
        T += dT
        if crossing:
            # after reaching the cone the plastic rest is tried in one piece (Sloan et
            # al.), a new dyadic span
            T0 = T
            span = 1.0 - T
            k = 0
        elif k > 0 and R < 0.2 * STOL:
            # double when the error allows and the position is on the coarser grid
            pos = int(round((T - T0) / (span * 0.5 ** k)))
            if pos % 2 == 0:
                k -= 1
        if 1.0 - T <= 1e-14:
            break
    if not _finite(y):
        return NO_CONVERGENCE
    _cp_out(y, ain, nsteps, last_plastic, sig_out, sv_out)
    # the void ratio in closed form rather than the integrated one
    sv_out[T_E] = (1.0 + sv[T_E]) * math.exp(-(de[0] + de[1] + de[2])) - 1.0
    _tangent(y, ain, pr, w, D, last_plastic)
    return OK


# ---------------------------------------------------------------- cutting plane
@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _line_root(y, dy, dl, tol, rc, ntr):
    """The multiplier dl that puts y + dl dy on the cone: Newton on the scalar
    F(dl) = ||s - p alpha|| - sqrt(2/3) m p along the line (s - p alpha is quadratic in
    dl: its square norm a quartic, no flow quantities), from the estimate ``dl``.
    Returns (dl, found). Not found where the line misses the cone (the normal turns
    during the return); then dl is the iterate nearest to the cone on the near side of
    the cone axis ((s - p alpha):n_trial > 0; the quadratic's second root lies beyond
    the axis), or the estimate if none was, for the corrections that follow."""
    p = (y[0] + y[1] + y[2]) / 3.0
    dp = (dy[0] + dy[1] + dy[2]) / 3.0
    # x(dl) = s - p alpha = u + dl v + dl^2 t: ||x||^2 (quartic) and x:n_trial
    # (quadratic) from nine dot products once, the Newton iterations scalar
    uu = uv = vv = ut = vt = tt = un = vn = tn = 0.0
    for i in range(6):
        c2 = 1.0 if i < 3 else 2.0
        ai = y[Y_AL + i] + (1.0 if i < 3 else 0.0)
        ui = y[i] - p * ai
        vi = dy[i] - dp * ai - p * dy[Y_AL + i]
        ti = -dp * dy[Y_AL + i]
        uu += c2 * ui * ui
        uv += c2 * ui * vi
        vv += c2 * vi * vi
        ut += c2 * ui * ti
        vt += c2 * vi * ti
        tt += c2 * ti * ti
        un += c2 * ui * ntr[i]
        vn += c2 * vi * ntr[i]
        tn += c2 * ti * ntr[i]
    a2 = vv + 2.0 * ut
    best = dl
    fbest = math.inf
    for k in range(8):
        pc = p + dl * dp
        xx = uu + dl * (2.0 * uv + dl * (a2 + dl * (2.0 * vt + dl * tt)))
        # x:x' = (||x||^2)'/2
        xd = uv + dl * (a2 + dl * (3.0 * vt + dl * 2.0 * tt))
        xn = un + dl * (vn + dl * tn)
        nx = math.sqrt(xx)
        F = nx - rc * pc
        near = xn > 0.0 and dl > 0.0
        if near and abs(F) <= 1e-2 * tol * pc:
            return dl, True
        if near and abs(F) < fbest:
            fbest = abs(F)
            best = dl
        # F' = x:x'/||x|| - rc dp, as nx F' to keep one division
        dFn = xd - rc * dp * nx
        if not dFn < 0.0:
            break
        dl -= F * nx / dFn
    return best, False


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _cp_predictor(y, de, pr):
    """Elastic predictor on y in place; returns the end void ratio. With e at its mean
    over the increment, K = k p^n_e integrates exactly: p_1^(1 - n_e) = p_0^(1 - n_e)
    + (1 - n_e) k d eps_v; for n_e = 1/2 (Dafalias & Manzari 2004) sqrt(p) is linear in
    eps_v and averages to (sqrt(p_0) + sqrt(p_1))/2 for the deviator exactly, otherwise
    G takes the trapezoidal mean of its end values. p_1 <= p_min
    (a dilative increment that unloads to zero stress) is returned as it is for the
    caller's LIQUEFIED test."""
    p0 = (y[0] + y[1] + y[2]) / 3.0
    e0 = y[Y_E]
    dev = de[0] + de[1] + de[2]
    e1 = (1.0 + e0) * math.exp(-dev) - 1.0
    G, K = moduli(p0, 0.5 * (e0 + e1), pr, y)
    ne = pr[Q_NE]
    if ne == 0.5:
        s0 = math.sqrt(max(p0, pr[Q_PMIN]))
        s1 = s0 + 0.5 * K / s0 * dev
        if s1 > 0.0:
            dp = s1 * s1 - p0
            G *= 0.5 * (s0 + s1) / s0
        else:
            dp = -p0
            G *= 0.5
    else:
        # K = k p^n_e: p^(1 - n_e) is linear in eps_v; G by the trapezoidal rule
        pp = max(p0, pr[Q_PMIN])
        b = 1.0 + (1.0 - ne) * K / pp * dev
        if b > 0.0:
            lb = math.log(b)
            dp = pp * math.exp(lb / (1.0 - ne)) - p0
            G *= 0.5 * (1.0 + math.exp(lb * ne / (1.0 - ne)))
        else:
            dp = -p0
            G *= 0.5
    d3 = dev / 3.0
    for i in range(3):
        y[i] += dp + 2.0 * G * (de[i] - d3)
    for i in range(3, 6):
        y[i] += G * de[i]
    y[Y_E] = e1
    return e1


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _advance(y, out, dy, dl):
    """out = y + dl dy (dy: rates per unit multiplier) for stress, alpha and the plastic
    strains; z and F keep their start values during the return (:func:`_relax`).
    ``out`` may be ``y``."""
    for i in range(NY):
        if i < Y_Z or i >= Y_F + 6:
            out[i] = y[i] + dl * dy[i]
        else:
            out[i] = y[i]


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _relax(y, evp0, dlt, pr):
    """z and F at the end of a return, from their start values in y, the net plastic
    volumetric strain of the return (trace of eps^p minus ``evp0``) and its net
    multiplier ``dlt``, with the end normal n: the two relaxations integrated exactly for
    n fixed, z -> -z_max n at the rate c_z <-d eps_v^p> and F -> n at the rate c_F dl.
    Per correction they would be wrong twice over: c_z = 600 for Toyoura makes
    c_z |d eps_v^p| ~0.6 at a 1e-3 step (a linear step errs by several per cent), and a
    correction that overshoots and comes back leaves the one-sided <-d eps_v^p> of both
    (z grew twice as fast as the converged explicit scheme's in a test path)."""
    p = (y[0] + y[1] + y[2]) / 3.0
    ip = 1.0 / p
    d0, d1, d2, d3, d4, d5 = _ratio_from_cone_axis(y, p, ip)
    nn = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * (d3 * d3 + d4 * d4 + d5 * d5))
    if not nn > 0.0:
        return
    inn = 1.0 / nn
    devp = y[Y_EP] + y[Y_EP + 1] + y[Y_EP + 2] - evp0
    # exp(0) = 1 without the call: z is fixed while the return contracts, and F is
    # without its rate c_F = 0 (the coaxial default)
    xz = pr[Q_CZ] * max(-devp, 0.0)
    ez = math.exp(-xz) if xz != 0.0 else 1.0
    xF = pr[Q_CF] * dlt
    eF = math.exp(-xF) if xF != 0.0 else 1.0
    zm = pr[Q_ZMAX]
    dn = (d0, d1, d2, d3, d4, d5)
    for i in range(6):
        ni = dn[i] * inn
        y[Y_Z + i] = -zm * ni + (y[Y_Z + i] + zm * ni) * ez
        y[Y_F + i] = ni + (y[Y_F + i] - ni) * eF


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _same_side(y, ntr):
    """(s - p alpha):n_trial > 0: the end normal has not turned against the trial one."""
    p = (y[0] + y[1] + y[2]) / 3.0
    xn = 0.0
    for i in range(6):
        xn += ((1.0 if i < 3 else 2.0) * (y[i] - (p if i < 3 else 0.0) - p * y[Y_AL + i])
               * ntr[i])
    return xn > 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _cp_step(y, ain, de, pr, w, dy, zero, ntr, ym, wm, s0, can_split, mid):
    """One return over the strain increment ``de`` on the packed state y (in place;
    garbage on failure): a cutting-plane algorithm (Ortiz & Simo 1986). Elastic
    predictor with the moduli at the mid-increment state (p from the start moduli, e the
    mean of start and end); then, while |f| > tol, the consistency condition linearised
    at the current state, f + df/dsigma:d sigma + df/dalpha:d alpha = 0 with
    d sigma = -dl E:R and d alpha = dl 2/3 h (alpha^b - alpha) (the rates of
    :func:`_plastic_rate` with zero strain), gives dl = p f/(K_p + 2G R':n - K D N) --
    the denominator of the loading index, no Jacobian; each correction moves sigma,
    alpha, z, F and eps^p with the flow quantities of the current state.

    props[Q_CPMID] = 1 (default) adds two things: (i) a midpoint predictor -- the first
    return uses the flow quantities at the state half-way along the plain first
    correction (second order; the plain first correction, all of it with the trial
    state's hardening, is first order), its multiplier first from the consistency
    condition linearised at the trial state with the midpoint's rates; (ii) every
    correction goes to the exact root of f along its line (:func:`_line_root`) where the
    line meets the cone. The first-order step against the midpoint one is a local error
    estimate: above props[Q_CPETOL] (relative to the trial stress) the step returns
    SPLIT and the caller subdivides (``can_split``; at the finest subdivision the
    estimate is not applied: where principal axes rotate, the trial normal is far from
    the end one at any step size and the estimate overstates the midpoint step's error).

    A load reversal is detected at the elastic trial state ((alpha_n - alpha_in):n_trial
    < 0 -> alpha_in = alpha_n, as the explicit scheme does at the start of a plastic
    substep). The return is rejected when the end normal turns against the trial one
    (n:n_trial <= 0), the check OpenSees' ManzariDafalias applies to its backward-Euler
    return. Returns (status, corrections, plastic); w holds :func:`_plastic` of the end
    state when plastic."""
    e1 = _cp_predictor(y, de, pr)
    pmin = pr[Q_PMIN]
    p = (y[0] + y[1] + y[2]) / 3.0
    if not p > pmin:
        return LIQUEFIED, 0, False
    if fcone(y, pr) <= pr[Q_FTOL]:
        return OK, 0, False
    return _cp_return(y, ain, e1, pr, w, dy, zero, ntr, ym, wm, s0, can_split, mid)


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _cp_return(y, ain, e1, pr, w, dy, zero, ntr, ym, wm, s0, can_split, mid):
    """The plastic part of :func:`_cp_step` from the elastic trial state y (outside the
    cone), void ratio e1 at the end of the increment."""
    pmin = pr[Q_PMIN]
    evp0 = y[Y_EP] + y[Y_EP + 1] + y[Y_EP + 2]
    # a return whose plastic stress change (the sum of |dl| ||d sigma/dl|| over its
    # steps) exceeds props[Q_CPDP] of the trial stress is subdivided where subdivision
    # is left: the error estimate of the first step cannot see how far a large
    # increment carries the state (towards p_min, or a reversal into extension; the
    # cases: docs/performance.md, "Lab-tool fit", 2026-12-22)
    dpmax = (pr[Q_CPDP] * math.sqrt(_dd(y, 0, y, 0)) if can_split else math.inf)
    acc = 0.0
    # ... and so is one whose back-stress ratio moves by more than props[Q_CPDP] (in
    # stress-ratio units): after a load reversal h -> infinity at the start state, and a
    # single return with that h moves the cone to the trial stress ratio
    damax = pr[Q_CPDP] if can_split else math.inf
    acca = 0.0
    p = (y[0] + y[1] + y[2]) / 3.0
    if not _plastic(y, ain, pr, w, False):
        return NO_CONVERGENCE, 0, False
    if w[25] < 0.0:
        for i in range(6):
            ain[i] = y[Y_AL + i]
        _plastic_call(y, ain, pr, w)
    for i in range(6):
        ntr[i] = w[i]
    tol = pr[Q_CPTOL]
    rc = SQ23 * pr[Q_MCONE]
    maxit = int(pr[Q_CPIT])
    f = w[28] - rc
    den = w[20] + 2.0 * w[22] * w[26] - w[23] * w[18] * w[19]
    nit = 0
    # dy holds the rates of the trial state (those of the first plain correction)
    rates_of_y = False
    # the accepted returns leave through one exit (one inlined copy of _relax)
    done = False
    dlt = 0.0
    if mid and f > tol and den > 0.0:
        _plastic_rate(y, w, zero, 1.0, pr, dy)
        rates_of_y = True
        dl0 = p * f / den
        _advance(y, ym, dy, 0.5 * dl0)
        for i in range(6):
            s0[i] = dl0 * dy[i]
        if (ym[0] + ym[1] + ym[2]) > 3.0 * pmin and _plastic(ym, ain, pr, wm, False):
            ab_n = 0.0
            rn = 0.0
            for i in range(6):
                c2 = 1.0 if i < 3 else 2.0
                ab_n += c2 * wm[12 + i] * ntr[i]
                rn += c2 * wm[6 + i] * ntr[i]
            den1 = (2.0 * wm[22] * rn - w[19] * wm[23] * wm[18]
                    + p * 2.0 / 3.0 * wm[21] * ab_n)
            if den1 > 0.0:
                # the midpoint's rates overwrite ym (only wm is needed from it): dy keeps
                # the trial's, the first plain correction's if the midpoint's line misses
                dym = ym
                _plastic_rate(ym, wm, zero, 1.0, pr, dym)
                dl, found = _line_root(y, dym, p * f / den1, tol, rc, ntr)
            else:
                found = False
            if found:
                es = 0.0
                ns = 0.0
                for i in range(6):
                    c2 = 1.0 if i < 3 else 2.0
                    es += c2 * (s0[i] - dl * dym[i]) ** 2
                    ns += c2 * y[i] * y[i]
                if can_split and es > pr[Q_CPETOL] ** 2 * ns:
                    return SPLIT, 1, True
                _advance(y, y, dym, dl)
                y[Y_E] = e1
                nit = 1
                p = (y[0] + y[1] + y[2]) / 3.0
                if not p > pmin:
                    return LIQUEFIED, nit, True
                acc += abs(dl) * math.sqrt(_dd(dym, 0, dym, 0))
                acca += abs(dl) * math.sqrt(_dd(dym, Y_AL, dym, Y_AL))
                if acc > dpmax or acca > damax:
                    return SPLIT, nit, True
                # on the cone by construction: no evaluation at the end state; the
                # tangent is the continuum one of the midpoint state, whose flow
                # quantities made the step (the same small-increment limit)
                if not _same_side(y, ntr):
                    return NO_CONVERGENCE, nit, True
                for i in range(NW):
                    w[i] = wm[i]
                dlt = dl
                done = True
            # else the midpoint's line misses the cone (n turns during the return): the
            # corrections below from the trial state, as the plain return
    fprev = 0.0
    while not done:
        f = w[28] - rc
        if abs(f) <= tol:
            if _dd(w, 0, ntr, 0) <= 0.0:
                return NO_CONVERGENCE, nit, True
            if acc > dpmax or acca > damax:
                return SPLIT, nit, True
            break
        if nit >= maxit:
            return NO_CONVERGENCE, nit, True
        den = w[20] + 2.0 * w[22] * w[26] - w[23] * w[18] * w[19]
        if not den > 0.0:
            return NO_CONVERGENCE, nit, True
        dl = p * f / den
        if not rates_of_y:
            _plastic_rate(y, w, zero, 1.0, pr, dy)
        rates_of_y = False
        # close to the cone (|f| below props[Q_CPLINE] of the cone radius) the rest of
        # the return goes to the exact root along this line (:func:`_line_root`): the
        # rates barely change over what is left, and the corrections that would follow
        # are saved. Far from it, no: a whole return along the rates of one state is a
        # forward-Euler step, and re-evaluating them is what makes the return accurate
        found = False
        if abs(f) < pr[Q_CPLINE] * rc:
            dl, found = _line_root(y, dy, dl, tol, rc, ntr)
        _advance(y, y, dy, dl)
        dlt += dl
        acc += abs(dl) * math.sqrt(_dd(dy, 0, dy, 0))
        acca += abs(dl) * math.sqrt(_dd(dy, Y_AL, dy, Y_AL))
        y[Y_E] = e1
        nit += 1
        p = (y[0] + y[1] + y[2]) / 3.0
        if not p > pmin:
            return LIQUEFIED, nit, True
        # the corrections converge quadratically (|f| 5e-2, 7e-3, 4e-4, 3e-6, 1e-10 at a
        # typical 1e-4 increment): where the estimate of the next residual,
        # |f|^3/f_prev^2, is far below the tolerance, the state is accepted without
        # evaluating it (w, for the tangent, is that of the state one correction before:
        # a multiplier difference of ~1e-6 relative)
        if found or (fprev != 0.0 and abs(f) ** 3 <= 1e-2 * tol * fprev * fprev):
            if not _same_side(y, ntr):
                return NO_CONVERGENCE, nit, True
            if acc > dpmax or acca > damax:
                return SPLIT, nit, True
            break
        fprev = f
        if not _plastic(y, ain, pr, w, False):
            return NO_CONVERGENCE, nit, True
    _relax(y, evp0, dlt, pr)
    return OK, nit, True


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _cp_split(sig, sv, de, pr, y, ain, w, dy, zero, ntr, dd, ym, wm, s0, mid):
    """The increment in 2, 4, ... 2^props[Q_CPSPLIT] equal parts, each a
    :func:`_cp_step`, from the packed start state; returns (status, corrections of all
    parts, plastic)."""
    st = NO_CONVERGENCE
    nmax = int(pr[Q_CPSPLIT])
    for level in range(1, nmax + 1):
        nsub = 2 ** level
        for i in range(6):
            dd[i] = de[i] / nsub
        _pack(sig, sv, y, ain)
        nit = 0
        plastic = False
        for k in range(nsub):
            st, nk, plastic = _cp_step(y, ain, dd, pr, w, dy, zero, ntr, ym, wm, s0,
                                       level < nmax, mid)
            nit += nk
            if st != OK:
                break
        if st == OK:
            return OK, nit, plastic
    return (NO_CONVERGENCE if st == SPLIT else st), 0, False


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _cp_integrate(sig, sv, de, pr, sig_out, sv_out, D, y, ain, w, dy, zero, ntr, dd, ym, wm,
                  s0):
    """The cutting-plane update of one point: the whole increment in one return, and
    where that fails (no convergence in props[Q_CPIT] corrections, the end normal turned,
    p at p_min, the local error estimate above props[Q_CPETOL]) the increment in 2, 4,
    ... 2^props[Q_CPSPLIT] equal parts, as the Cam-clay implicit update does; statev
    ``iterations`` = the corrections of all parts. Status NO_CONVERGENCE (or LIQUEFIED
    when the last failure had p at p_min) if even the finest subdivision fails; a failed
    point keeps its input state. The tangent is the continuum one at the end state (w of
    the converged return: no extra evaluation). The elastic path stays in this small
    function and the plastic one is called only when needed: Numba initialises the
    locals of a function at every call, and the return's would cost an elastic update
    more than its own work. This function itself is inlined into the batch loop: its
    call passed 16 arrays of 7-9 words each on the stack, ~3 % of a plastic update."""
    if not (_finite(sig) and _finite(sv) and _finite(de)):
        _keep(sig, sv, sig_out, sv_out)
        return BAD_INPUT
    if (sig[0] + sig[1] + sig[2]) / 3.0 <= pr[Q_PMIN]:
        _keep(sig, sv, sig_out, sv_out)
        return LIQUEFIED
    _pack(sig, sv, y, ain)
    e1 = _cp_predictor(y, de, pr)
    nit = 0
    plastic = False
    st = OK
    mid = pr[Q_CPMID] != 0.0
    if not (y[0] + y[1] + y[2]) > 3.0 * pr[Q_PMIN]:
        st = LIQUEFIED
    elif fcone(y, pr) > pr[Q_FTOL]:
        st, nit, plastic = _cp_return(y, ain, e1, pr, w, dy, zero, ntr, ym, wm, s0,
                                      pr[Q_CPSPLIT] > 0, mid)
    if st != OK and pr[Q_CPSPLIT] > 0:
        st, nit, plastic = _cp_split(sig, sv, de, pr, y, ain, w, dy, zero, ntr, dd, ym, wm,
                                     s0, mid)
        if st != OK and mid:
            st_mid = st
            # the plain return as the last resort (its corrections re-orient n at every
            # step), whole and subdivided, flagged by a negative count
            _pack(sig, sv, y, ain)
            e1 = _cp_predictor(y, de, pr)
            # np.bool_(False), not False: a literal argument types as Literal[bool] and
            # compiles second and third specialisations of _cp_return, _cp_step and
            # _cp_split (12 s each with an empty cache)
            off = np.bool_(False)
            st, nit, plastic = _cp_return(y, ain, e1, pr, w, dy, zero, ntr, ym, wm, s0,
                                          off, off)
            if st != OK:
                st, nit, plastic = _cp_split(sig, sv, de, pr, y, ain, w, dy, zero, ntr, dd,
                                             ym, wm, s0, off)
            if st != OK and st_mid == LIQUEFIED:
                st = LIQUEFIED
            nit = -max(nit, 1)
    if st != OK:
        _keep(sig, sv, sig_out, sv_out)
        return NO_CONVERGENCE if st == SPLIT else st
    if not _finite(y):
        _keep(sig, sv, sig_out, sv_out)
        return NO_CONVERGENCE
    _cp_out(y, ain, nit, plastic, sig_out, sv_out)
    if plastic:
        _tangent_w(w, D)
    else:
        G, K = moduli((y[0] + y[1] + y[2]) / 3.0, y[Y_E], pr, y)
        _iso_tangent(D, K, G, 1.0)
    return OK


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _cp_integrate_call(sig, sv, de, pr, sig_out, sv_out, D, y, ain, w, dy, zero, ntr, dd, ym,
                       wm, s0):
    # one update (sand_update) is not call-bound: one inlined copy (the batch loop's)
    return _cp_integrate(sig, sv, de, pr, sig_out, sv_out, D, y, ain, w, dy, zero, ntr, dd,
                         ym, wm, s0)


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False)
def _keep(sig, sv, sig_out, sv_out):
    """A failed point keeps its input state."""
    for i in range(6):
        sig_out[i] = sig[i]
    for i in range(sv.shape[0]):
        sv_out[i] = sv[i]


@njit(cache=True, fastmath=_FM, error_model="numpy", _nrt=False, inline="always")
def _cp_out(y, ain, nit, plastic, sig_out, sv_out):
    """Every statev entry from the packed end state (in the cutting plane the void ratio
    e = (1 + e_n) exp(-d eps_v) - 1 was set by the predictor of each part)."""
    for i in range(6):
        sig_out[i] = y[Y_SIG + i]
        sv_out[T_ALPHA + i] = y[Y_AL + i]
        sv_out[T_Z + i] = y[Y_Z + i]
        sv_out[T_F + i] = y[Y_F + i]
        sv_out[T_EPS_P + i] = y[Y_EP + i]
        sv_out[T_AIN + i] = ain[i]
    sv_out[T_E] = y[Y_E]
    sv_out[T_EVP] = y[Y_EP] + y[Y_EP + 1] + y[Y_EP + 2]
    sv_out[T_EQP] = y[Y_EQ]
    sv_out[T_NIT] = nit
    sv_out[T_PLASTIC] = 1.0 if plastic else 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy")
def _integrate_any(sig, sv, de, pr, sig_out, sv_out, D, cp):
    """The integration of one increment: explicit substepping (``cp`` None) or the
    cutting-plane return (see :func:`sand_update`)."""
    if cp is not None:
        return _cp_integrate_call(sig, sv, de, pr, sig_out, sv_out, D, np.empty(NY),
                                  np.empty(6), np.empty(NW), np.empty(NY), np.zeros(6),
                                  np.empty(6), np.empty(6), np.empty(NY), np.empty(NW),
                                  np.empty(6))
    return _integrate(sig, sv, de, pr, sig_out, sv_out, D)


# One batch kernel per integrator, each compiled on its first call only (the explicit
# substepping and the cutting-plane return share no code worth a compile).
@njit(cache=True, parallel=True, fastmath=_FM, error_model="numpy")
def sand_batch_explicit(sig, sv, de, pr, sig_out, sv_out, D, status):
    for i in prange(sig.shape[0]):
        status[i] = sand_update(sig[i], sv[i], de[i], pr, sig_out[i], sv_out[i], D[i], None)


@njit(cache=True, parallel=True, fastmath=_FM, error_model="numpy")
def sand_batch_cutting_plane(sig, sv, de, pr, sig_out, sv_out, D, status):
    n = sig.shape[0]
    if pr[Q_TANG] != TANGENT_ALGORITHMIC:
        # chunks with their own work arrays: a heap allocation per point would be a
        # large share of a return (docs/performance.md)
        nch = (n + 255) // 256
        for c in prange(nch):
            y = np.empty(NY)
            ain = np.empty(6)
            w = np.empty(NW)
            dy = np.empty(NY)
            zero = np.zeros(6)
            ntr = np.empty(6)
            dd = np.empty(6)
            ym = np.empty(NY)
            wm = np.empty(NW)
            s0 = np.empty(6)
            for k in range(c * n // nch, (c + 1) * n // nch):
                st = _domain(sig[k], sv[k], de[k], pr)
                if st == OK:
                    st = _cp_integrate(sig[k], sv[k], de[k], pr, sig_out[k], sv_out[k],
                                       D[k], y, ain, w, dy, zero, ntr, dd, ym, wm, s0)
                    if st == OK and not _finite_out(sig_out[k], sv_out[k], D[k]):
                        st = NON_FINITE
                if st != OK:
                    _keep(sig[k], sv[k], sig_out[k], sv_out[k])
                status[k] = st
        return
    for i in prange(n):
        status[i] = sand_update(sig[i], sv[i], de[i], pr, sig_out[i], sv_out[i], D[i], 1)


# Serial twins for one point or a few (``update`` of one point, the driver): no parallel
# loop to compile or launch, and the cutting plane's one non-inlined copy of the return
# (_cp_integrate_call, through sand_update) instead of the batch's inlined one.
@njit(cache=True, fastmath=_FM, error_model="numpy")
def sand_serial_explicit(sig, sv, de, pr, sig_out, sv_out, D, status):
    for i in range(sig.shape[0]):
        status[i] = sand_update(sig[i], sv[i], de[i], pr, sig_out[i], sv_out[i], D[i], None)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def sand_serial_cutting_plane(sig, sv, de, pr, sig_out, sv_out, D, status):
    for i in range(sig.shape[0]):
        status[i] = sand_update(sig[i], sv[i], de[i], pr, sig_out[i], sv_out[i], D[i], 1)


def sand_kernel(pr, n=None):
    """The batch kernel of props ``pr`` for ``n`` points (None: many):
    :func:`sand_batch_cutting_plane` when pr[Q_INTEG] = INTEG_CUTTING_PLANE, else
    :func:`sand_batch_explicit`; their serial twins where ``_kernels.serial_for(n)``."""
    cp = pr[Q_INTEG] == INTEG_CUTTING_PLANE
    if serial_for(n):
        return sand_serial_cutting_plane if cp else sand_serial_explicit
    return sand_batch_cutting_plane if cp else sand_batch_explicit


def sand_batch(sig, sv, de, pr, sig_out, sv_out, D, status):
    """Update N points of the sand model (soil convention; preallocated C-contiguous
    outputs as for ``constitutive._kernels.implicit_batch``) with the integrator
    pr[Q_INTEG] selects (the kernel of :func:`sand_kernel`)."""
    sand_kernel(pr)(sig, sv, de, pr, sig_out, sv_out, D, status)


@njit(cache=True, fastmath=_FM, error_model="numpy")
def sand_yield_batch(sig, sv, pr, out):
    y = np.zeros(NY)
    for k in range(sig.shape[0]):
        for i in range(6):
            y[i] = sig[k, i]
            y[Y_AL + i] = sv[k, T_ALPHA + i]
        out[k] = fcone(y, pr)


# ====================================================================== driver
# The driver's Newton loop (``_driver_kernels.drive``) on one point: the serial twins, one
# cached wrapper per kernel (a loop compiled with a kernel argument is not cached);
# DRIVES is keyed by the kernel batch_kernel() names.
@njit(cache=True, error_model="numpy")
def drive_explicit(args):
    return drive(sand_serial_explicit, args)


@njit(cache=True, error_model="numpy")
def drive_cutting_plane(args):
    return drive(sand_serial_cutting_plane, args)


DRIVES = {sand_batch_explicit: drive_explicit,
          sand_batch_cutting_plane: drive_cutting_plane}
