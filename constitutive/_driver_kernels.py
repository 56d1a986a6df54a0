"""The material-point driver's Newton loop in Numba (``constitutive.driver``): the
increments of one segment of a loading path, each solving the mixed stress/strain
control ``A sigma(d_eps) + B d_eps = c_k`` by Newton on the strain increment with the
model's own batch kernel (``kernel(sig, sv, de, pr, sig_out, sv_out, D, status)`` on one
point) -- the same iteration as ``driver._Runner.increment``, without a Python round trip
per kernel call.

The loop takes the kernel as an argument and is inlined into its callers: a compiled
function with a kernel argument is not cached by Numba. Each kernel module wraps it for
its kernels in one-line module-level functions (``drive_*(args)``, cached, and
invalidated with the kernel's own source file), listed in that module's ``DRIVES``
(kernel -> wrapper); the caller allocates the work arrays (:func:`workspace`).
Soil convention (compression positive), Voigt 11, 22, 33, 12, 13, 23, engineering shear.
"""
import numpy as np
from numba import njit

#: codes of :func:`drive`: all increments ran; the kernel returned a status (in
#: ``info[0]``); unbounded strain: the strain increment exceeded ``max_dstrain``
#: (``info[1]`` = 0) or the Newton step of a singular control Jacobian was not finite
#: (``info[1]`` = 1); Newton did not converge in ``maxit`` iterations (``info[1]`` = 1
#: when the last Jacobian was singular or the increment large: unbounded strain)
DONE, KERNEL_FAILED, UNBOUNDED, NOT_CONVERGED, HANDOFF = 0, 1, 2, 3, 4
#: the 1-norm condition number of the control Jacobian above which an increment is handed
#: back to the Python driver (code HANDOFF): cond_2 <= 6 cond_1 for a 6 x 6 matrix, so
#: every Jacobian this loop solves has cond_2 < 1e12, where ``driver._solve`` solves too
#: (above it, its minimum-norm least squares: the critical state under stress control)
_HANDOFF = 1e10


@njit(cache=True, error_model="numpy")
def _inv_cond(J, Ji, a):
    """Ji = J^-1 by Gauss-Jordan elimination with partial pivoting (6 x 6, work array
    ``a`` (6, 12)); returns the 1-norm condition number ||J||_1 ||J^-1||_1 (inf when J is
    singular). No LAPACK (its function pointers would keep the callers out of Numba's
    cache)."""
    n = J.shape[0]
    for i in range(n):
        for j in range(n):
            a[i, j] = J[i, j]
            a[i, n + j] = 1.0 if i == j else 0.0
    for c in range(n):
        piv, big = c, abs(a[c, c])
        for r in range(c + 1, n):
            if abs(a[r, c]) > big:
                piv, big = r, abs(a[r, c])
        if not big > 0.0:
            return np.inf
        if piv != c:
            for j in range(2 * n):
                a[c, j], a[piv, j] = a[piv, j], a[c, j]
        f = 1.0 / a[c, c]
        for j in range(2 * n):
            a[c, j] *= f
        for r in range(n):
            if r != c and a[r, c] != 0.0:
                g = a[r, c]
                for j in range(2 * n):
                    a[r, j] -= g * a[c, j]
    nj = 0.0
    ni = 0.0
    for j in range(n):
        sj = 0.0
        si = 0.0
        for i in range(n):
            Ji[i, j] = a[i, n + j]
            sj += abs(J[i, j])
            si += abs(Ji[i, j])
        nj = max(nj, sj)
        ni = max(ni, si)
    c1 = nj * ni
    return c1 if np.isfinite(c1) else np.inf


@njit(cache=True, error_model="numpy")
def _solve(J, r, x, Ji, a):
    """x = J^-1 r where J is well conditioned. Returns 0 when done, 1 when J is too close
    to singular for this loop (1-norm condition number above ``_HANDOFF``: the 2-norm
    one may then reach the 1e12 at which ``driver._solve`` turns to least squares, so
    the increment is handed back to the Python driver), 2 when x is not finite."""
    if not _inv_cond(J, Ji, a) <= _HANDOFF:
        return 1
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += Ji[i, j] * r[j]
        if not np.isfinite(s):
            return 2
        x[i] = s
    return 0


@njit(cache=True, error_model="numpy")
def _jacobian(A, D, B, J):
    """J = A D + B."""
    for i in range(6):
        for j in range(6):
            s = B[i, j]
            for k in range(6):
                s += A[i, k] * D[k, j]
            J[i, j] = s


@njit(cache=True, error_model="numpy")
def workspace(nsv):
    """The work arrays of :func:`drive` for ``nsv`` state variables. Allocated by the
    caller: a function that takes a kernel argument and may raise (an allocation can)
    needs the kernel's Python object at run time, which keeps its callers out of Numba's
    cache."""
    return (np.empty((1, 6)), np.empty((1, nsv)), np.zeros((1, 6)), np.empty((1, 6)),
            np.empty((1, nsv)), np.zeros((1, 6, 6)), np.zeros(1, dtype=np.int64),
            np.zeros((7, 6)), np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((6, 12)),
            np.zeros(6, dtype=np.bool_))


@njit(error_model="numpy", inline="always")
def drive(kernel, args):
    """``args`` = (sig0, sv0, pr, A, B, C, rtol, maxit, max_dstrain, broyden, D, have_D,
    sig_out, sv_out, d_out, it_out, info, ws). Increments k = 0 .. len(C) - 1 from
    (sig0, sv0): each solves A sigma + B d = C[k]
    for the strain increment d (Newton on J = A D + B with the kernel's tangent D; a
    "good" Broyden update of J after two iterations when ``broyden``); writes the end
    state of each into sig_out[k], sv_out[k], d_out[k], the iterations into it_out[k].
    ``D`` (6, 6) is the tangent carried between increments (in/out; computed at d = 0
    first when ``have_D`` is False); ``ws``: :func:`workspace`. Returns (code,
    increments done); ``info`` as the codes above say. HANDOFF: increment k met a
    control Jacobian too close to singular for this loop; the caller runs it
    (``driver._Runner.increment``, from the same state and tangent) and calls again for
    the rest."""
    (sig0, sv0, pr, A, B, C, rtol, maxit, max_dstrain, broyden, D, have_D, sig_out, sv_out,
     d_out, it_out, info, ws) = args
    n = C.shape[0]
    nsv = sv0.shape[0]
    s1, v1, d1, so, vo, Do, st, vec, J, Ji, aug, strain_rows = ws
    d, dd, r, res, res_old, y = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5]
    any_stress = False
    for i in range(6):
        zero = True
        for j in range(6):
            if A[i, j] != 0.0:
                zero = False
        strain_rows[i] = zero
        if not zero:
            any_stress = True
    for i in range(6):
        s1[0, i] = sig0[i]
    for i in range(nsv):
        v1[0, i] = sv0[i]
    if not have_D:
        for i in range(6):
            d1[0, i] = 0.0
        kernel(s1, v1, d1, pr, so, vo, Do, st)
        if st[0] != 0:
            info[0] = st[0]
            return KERNEL_FAILED, 0
        D[:, :] = Do[0]
    for k in range(n):
        c = C[k]
        scale = 1.0
        for i in range(3):
            scale = max(scale, abs(s1[0, i]))
        # predictor with the last tangent
        _jacobian(A, D, B, J)
        for i in range(6):
            r[i] = c[i]
            for j in range(6):
                r[i] -= A[i, j] * s1[0, j]
        code = _solve(J, r, d, Ji, aug)
        if code == 1:
            return HANDOFF, k
        if code == 2:
            for i in range(6):
                d[i] = c[i] if strain_rows[i] else 0.0
        done = False
        for it in range(1, maxit + 1):
            big = 0.0
            for i in range(6):
                big = max(big, abs(d[i])) if np.isfinite(d[i]) else np.inf
            if big > max_dstrain:
                info[1] = 0
                return UNBOUNDED, k
            for i in range(6):
                d1[0, i] = d[i]
            kernel(s1, v1, d1, pr, so, vo, Do, st)
            if st[0] != 0:
                info[0] = st[0]
                return KERNEL_FAILED, k
            err = 0.0
            for i in range(6):
                res[i] = -c[i]
                for j in range(6):
                    res[i] += A[i, j] * so[0, j] + B[i, j] * d[j]
                if any_stress and not strain_rows[i]:
                    err = max(err, abs(res[i]))
            # stress rows measured against the stress level, strain rows exact
            err /= scale
            if err <= rtol:
                for i in range(6):
                    s1[0, i] = so[0, i]
                    sig_out[k, i] = so[0, i]
                    d_out[k, i] = d[i]
                    for j in range(6):
                        D[i, j] = Do[0, i, j]
                for i in range(nsv):
                    v1[0, i] = vo[0, i]
                    sv_out[k, i] = vo[0, i]
                it_out[k] = it
                done = True
                break
            if broyden and it > 2:
                # "good" Broyden update of the last Jacobian along the last step
                ddd = 0.0
                for i in range(6):
                    ddd += dd[i] * dd[i]
                for i in range(6):
                    y[i] = res[i] - res_old[i]
                    for j in range(6):
                        y[i] += J[i, j] * dd[j]
                for i in range(6):
                    for j in range(6):
                        J[i, j] -= y[i] * dd[j] / ddd
            else:
                _jacobian(A, Do[0], B, J)
            for i in range(6):
                res_old[i] = res[i]
            code = _solve(J, res, dd, Ji, aug)
            if code == 1:
                return HANDOFF, k
            if code == 2:
                info[1] = 1
                return UNBOUNDED, k
            for i in range(6):
                d[i] -= dd[i]
        if not done:
            big = 0.0
            for i in range(6):
                big = max(big, abs(d[i]))
            info[1] = 1 if big > 0.1 * max_dstrain else 0
            return NOT_CONVERGED, k
    return DONE, n
