"""Numba helpers shared by the state-parameter models (``_norsand_kernels``,
``_casm_kernels``): the elastic trial of a pressure-proportional law, the critical-state
line in the kernels, a 3x3 inverse, and the assembly of the consistent tangent of a return
that is radial in the deviatoric plane.

Soil convention (compression positive), Voigt 11,22,33,12,13,23, stresses as tensor
components, strains with engineering shear. Both models write the return in the scalars
l = ln p, Delta lambda = Delta eps_q^p and h = ln(size of the yield surface); the flow is
radial in the deviatoric plane, so the Lode angle of the end state is the trial one and
sigma = p I + (q/q_tr) s_tr.
"""
import math

import numpy as np
from numba import njit, prange

from ._kernels import _FM, BAD_INPUT, OK, sin3theta_grad


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def csl(p, gam, lam, xi, pref):
    """Critical void ratio e_c(p) and its slope de_c/d ln p: Gamma - lam ln(p/pref)
    (xi = 0, :class:`constitutive.csl.LinearCSL` base e) or Gamma - lam (p/pref)^xi
    (:class:`constitutive.csl.PowerCSL`, pref = p_a)."""
    if xi == 0.0:
        return gam - lam * math.log(p / pref), -lam
    x = math.exp(xi * math.log(p / pref))
    return gam - lam * x, -lam * xi * x


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def trial(sig, de, G, s):
    """Deviatoric elastic trial with a frozen shear modulus G: writes s_tr (tensor
    components) into ``s``; returns (p_n, d eps_v, q_tr)."""
    pn = (sig[0] + sig[1] + sig[2]) / 3.0
    dev = de[0] + de[1] + de[2]
    for i in range(3):
        s[i] = sig[i] - pn + 2.0 * G * (de[i] - dev / 3.0)
    for i in range(3, 6):
        s[i] = sig[i] + G * de[i]
    ss = s[0] * s[0] + s[1] * s[1] + s[2] * s[2] + 2.0 * (s[3] * s[3] + s[4] * s[4]
                                                         + s[5] * s[5])
    return pn, dev, math.sqrt(1.5 * ss)


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def trial_state(sig, de, G, a, en, s, grad):
    """The trial of a step: :func:`trial` into ``s``, the void ratio from the total
    volumetric strain, e_1 = (1 + e_n) exp(-d eps_v) - 1 (<= 0: outside the model), ln of
    the elastic trial pressure l_tr = ln p_n + a d eps_v (K = a p), and sin 3theta_tr
    (gradient into ``grad``). Returns (p_n, d eps_v, q_tr, e_1, l_tr, sin3theta)."""
    pn, dev, qtr = trial(sig, de, G, s)
    e1 = (1.0 + en) * math.exp(-dev) - 1.0
    return pn, dev, qtr, e1, math.log(pn) + a * dev, lode_x3(s, qtr, grad)


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def lode_x3(s, qtr, grad):
    """sin 3theta of the trial deviator (1 for q_tr = 0) and its gradient w.r.t. the
    stress (tensor components) in ``grad``."""
    if qtr <= 0.0:
        for i in range(6):
            grad[i] = 0.0
        return 1.0
    r = sin3theta_grad(s[0], s[1], s[2], s[3], s[4], s[5])
    for i in range(6):
        grad[i] = r[i + 1]
    return r[0]


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def inv3(J, Ji):
    """Inverse of a 3x3 matrix into Ji (adjugate); False if singular or not finite."""
    c00 = J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1]
    c01 = J[1, 2] * J[2, 0] - J[1, 0] * J[2, 2]
    c02 = J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]
    det = J[0, 0] * c00 + J[0, 1] * c01 + J[0, 2] * c02
    if not (abs(det) > 1e-300) or not math.isfinite(det):
        return False
    d = 1.0 / det
    Ji[0, 0] = c00 * d
    Ji[1, 0] = c01 * d
    Ji[2, 0] = c02 * d
    Ji[0, 1] = (J[0, 2] * J[2, 1] - J[0, 1] * J[2, 2]) * d
    Ji[1, 1] = (J[0, 0] * J[2, 2] - J[0, 2] * J[2, 0]) * d
    Ji[2, 1] = (J[0, 1] * J[2, 0] - J[0, 0] * J[2, 1]) * d
    Ji[0, 2] = (J[0, 1] * J[1, 2] - J[0, 2] * J[1, 1]) * d
    Ji[1, 2] = (J[0, 2] * J[1, 0] - J[0, 0] * J[1, 2]) * d
    Ji[2, 2] = (J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]) * d
    return True


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def write_stress(P, rho, s, out):
    """sigma = P I + rho s_tr."""
    for i in range(3):
        out[i] = P + rho * s[i]
    for i in range(3, 6):
        out[i] = rho * s[i]


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def tangent(D, P, q, qtr, s, G, grad, lv, lq, lx, qv, qq, qx):
    """D = d sigma/d Delta eps of sigma = P I + (q/q_tr) s_tr, P = exp(l), given the
    derivatives of l and q w.r.t. the three inputs of the return: Delta eps_v (lv, qv),
    q_tr (lq, qq) and sin 3theta_tr (lx, qx). d q_tr/d Delta eps = 3 G s/q_tr and
    d sin3theta/d Delta eps = 2 G grad (both with engineering shear strains)."""
    if qtr > 0.0:
        rho = q / qtr
        c = 3.0 * G / qtr
    else:
        rho = 0.0
        c = 0.0
    for j in range(6):
        mj = 1.0 if j < 3 else 0.0
        dqt = c * s[j]
        dx = 2.0 * G * grad[j]
        dl = lv * mj + lq * dqt + lx * dx
        dqj = qv * mj + qq * dqt + qx * dx
        drho = (dqj - rho * dqt) / qtr if qtr > 0.0 else 0.0
        for i in range(6):
            mi = 1.0 if i < 3 else 0.0
            D[i, j] = mi * P * dl + s[i] * drho
    for i in range(3):
        for j in range(3):
            D[i, j] += rho * 2.0 * G * ((1.0 if i == j else 0.0) - 1.0 / 3.0)
    for i in range(3, 6):
        D[i, i] += rho * G


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def finite(sig, sv, de):
    """True when every input of one point is finite (x * 0 is NaN for inf or NaN)."""
    t = 0.0
    for i in range(6):
        t += sig[i] * 0.0 + de[i] * 0.0
    for i in range(sv.shape[0]):
        t += sv[i] * 0.0
    return t == 0.0


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def keep(sig, sv, sig_out, sv_out, D):
    """A failed point keeps its input state (tangent zeroed)."""
    for i in range(6):
        sig_out[i] = sig[i]
        for j in range(6):
            D[i, j] = 0.0
    for i in range(sv.shape[0]):
        sv_out[i] = sv[i]


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def deviator_q(sig, s):
    """Mean stress p and q of a Voigt stress; the deviator into ``s``."""
    p = (sig[0] + sig[1] + sig[2]) / 3.0
    for i in range(3):
        s[i] = sig[i] - p
    for i in range(3, 6):
        s[i] = sig[i]
    return p, math.sqrt(1.5 * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
                               + 2.0 * (s[3] * s[3] + s[4] * s[4] + s[5] * s[5])))


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def update_point(step, sig, sv, de, pr, sig_out, sv_out, D, w, J, Ji, maxsub, i_nit,
                 i_plastic):
    """One increment of a model's ``step(sig, sv, de, pr, sig_out, sv_out, D, w, J, Ji)``
    (a Numba function returning a status; sig/sv may alias sig_out/sv_out), retried in
    2^k equal parts (k <= maxsub) where the single return fails; the sub-increments'
    iterations are summed into statev[i_nit] with a negative sign, the tangent is that of
    the last part; a point that still fails keeps its input state. w[12:18] is used
    here: the steps keep off it."""
    if not finite(sig, sv, de):
        keep(sig, sv, sig_out, sv_out, D)
        return BAD_INPUT
    st = step(sig, sv, de, pr, sig_out, sv_out, D, w, J, Ji)
    if st == OK:
        return OK
    dd = w[12:18]
    for L in range(1, maxsub + 1):
        n = 1 << L
        for i in range(6):
            sig_out[i] = sig[i]
            dd[i] = de[i] / n
        for i in range(sv.shape[0]):
            sv_out[i] = sv[i]
        nit = 0.0
        plastic = 0.0
        for k in range(n):
            st = step(sig_out, sv_out, dd, pr, sig_out, sv_out, D, w, J, Ji)
            if st != OK:
                break
            nit += sv_out[i_nit]
            plastic = max(plastic, sv_out[i_plastic])
        if st == OK:
            sv_out[i_nit] = -nit
            sv_out[i_plastic] = plastic
            return OK
    keep(sig, sv, sig_out, sv_out, D)
    return st


@njit(cache=True, parallel=True, fastmath=_FM, error_model="numpy", inline="always")
def run_batch(step, sig, sv, de, pr, sig_out, sv_out, D, status, nw, maxsub, i_nit,
              i_plastic):
    """:func:`update_point` over N points, in chunks of 256 with their own work arrays
    (a heap allocation per point would be a large share of a return). Inlined into each
    model's batch kernel (``ns_batch``, ``casm_batch``): a compiled function taking the
    step as an argument is not cached by Numba, so every process would compile it."""
    n = sig.shape[0]
    nch = (n + 255) // 256
    for c in prange(nch):
        w = np.empty(nw)
        J = np.empty((3, 3))
        Ji = np.empty((3, 3))
        for k in range(c * n // nch, (c + 1) * n // nch):
            status[k] = update_point(step, sig[k], sv[k], de[k], pr, sig_out[k], sv_out[k],
                                     D[k], w, J, Ji, maxsub, i_nit, i_plastic)


@njit(cache=True, fastmath=_FM, error_model="numpy", inline="always")
def run_serial(step, sig, sv, de, pr, sig_out, sv_out, D, status, nw, maxsub, i_nit,
               i_plastic):
    """:func:`update_point` over N points on one thread with one set of work arrays: the
    kernel of the driver's one material point (``_driver_kernels.drive``), where a
    parallel region's launch would cost more than the return. Inlined, as
    :func:`run_batch`, into each model's kernel."""
    w = np.empty(nw)
    J = np.empty((3, 3))
    Ji = np.empty((3, 3))
    for k in range(sig.shape[0]):
        status[k] = update_point(step, sig[k], sv[k], de[k], pr, sig_out[k], sv_out[k],
                                 D[k], w, J, Ji, maxsub, i_nit, i_plastic)
