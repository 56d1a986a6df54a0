"""Material-point driver: runs a :mod:`constitutive.paths` loading path (mixed stress and
strain control) through the constitutive update, with Newton on the unknown strain
components using the returned tangent.

Everything is in the soil convention (compression positive). 2D paths are run in plane
strain (eps_33 = gamma_13 = gamma_23 = 0) with the 2D definitions of p and q of
``constitutive.paths``. Small strains: strains are summed; shear kinematics (simple/pure)
does not matter for the isotropic small-strain model and rotations are ignored.

Each increment solves ``A sigma(d_eps) + B d_eps = c0 + c1 dt`` (from
``Segment.constraint_rows``) by Newton: J = A D + B with D the tangent of the update.
Stress-driven segments (no nonzero strain rate, e.g. isotropic compression) ramp their
stress targets linearly in ``n_steps`` increments; strain-driven segments take ``n_steps``
equal time steps when the end time is known (time, or a prescribed strain) and otherwise
steps of ``dstrain`` on the largest prescribed rate, the last one cut to land on the end
condition.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import _driver_kernels as DK
from . import _kernels as K
from . import paths as P
from .conventions import pq, strain_to_tensor, strain_vq, stress_to_tensor
from .model import CriticalStateModel, batch_kernel_of, update_batch, check_initial_state

_IDX2 = (0, 1, 3)  # 2D components 11, 22, 12 in the 3D Voigt vector
#: run the increments of a segment in Numba (``_driver_kernels.drive``) where the model's
#: kernel module offers it; False: one Python Newton per increment (the same iteration)
NUMBA_LOOP = True


@dataclass(frozen=True)
class DriverResult:
    """Time series of a driven path (soil convention, compression positive).

    ``stress``/``strain`` (n, 3, 3) tensors (strain = tensor strain, summed small
    increments); ``p``, ``q``, ``eta``, ``ev``, ``eq`` as defined in ``constitutive.paths``
    for the path's dim; ``e`` void ratio; ``statev`` (n, NSTATV); ``segment`` index;
    ``iterations`` Newton iterations of each increment (0 for the initial row);
    ``status`` 0 when the whole path ran, else a ``_kernels`` code (e.g.
    UNBOUNDED_STRAIN) with ``message``; the rows up to the failure are kept (no NaN)."""
    time: np.ndarray
    stress: np.ndarray
    strain: np.ndarray
    p: np.ndarray
    q: np.ndarray
    eta: np.ndarray
    ev: np.ndarray
    eq: np.ndarray
    e: np.ndarray
    statev: np.ndarray
    segment: np.ndarray
    iterations: np.ndarray
    status: int
    message: str


class _Fail(Exception):
    def __init__(self, code, msg):
        super().__init__(msg)
        self.code = code


def _embed(seg: P.Segment, A, B, c0, c1):
    if seg.dim == 3:
        return A, B, c0, c1
    A6 = np.zeros((6, 6)); B6 = np.zeros((6, 6)); c06 = np.zeros(6); c16 = np.zeros(6)
    for r, i in enumerate(_IDX2):
        for c, j in enumerate(_IDX2):
            A6[i, j] = A[r, c]
            B6[i, j] = B[r, c]
        c06[i] = c0[r]
        c16[i] = c1[r]
    for i in (2, 4, 5):
        B6[i, i] = 1.0
    return A6, B6, c06, c16


def _stress_vec_for(seg, sig6):
    return sig6 if seg.dim == 3 else sig6[list(_IDX2)]


def _solve(J, r):
    """Newton step; minimum-norm least squares when J is (nearly) singular; None if the
    result is not finite."""
    try:
        if np.linalg.cond(J) < 1e12:
            x = np.linalg.solve(J, r)
        else:
            x = np.linalg.lstsq(J, r, rcond=1e-12)[0]
    except np.linalg.LinAlgError:
        return None
    return x if np.all(np.isfinite(x)) else None


class _Runner:
    def __init__(self, model, integrator, rtol, maxit, max_dstrain):
        # a model with kernels of its own is passed whole; else its props array, built once
        self.props = model if hasattr(model, "batch_kernel") else model.props
        self.integrator = integrator
        # models whose returned tangent is the continuum one (explicit substepping) may
        # ask for Broyden updates of the control Jacobian after the first Newton steps
        self.broyden = bool(getattr(model, "driver_broyden", False))
        self.rtol = rtol
        self.maxit = maxit
        self.max_dstrain = max_dstrain
        self.D = None
        # the Numba loop over a segment's increments (``_driver_kernels.drive``) where the
        # model's kernel module has one; else increment by increment in Python
        kernel, self.pr, _ = batch_kernel_of(model, integrator)
        mod = sys.modules.get(getattr(kernel, "__module__", ""), None)
        self.drive = getattr(mod, "DRIVES", {}).get(kernel) if NUMBA_LOOP else None

    def segment(self, sig, sv, A, B, C):
        """The increments of right-hand sides ``C`` (n, 6) under fixed control rows A, B
        from (sig, sv): a list of (sig, sv, d_eps, iterations) per increment done, and
        the :class:`_Fail` that stopped them (None when all ran)."""
        if self.drive is None:
            out = []
            try:
                for c in C:
                    sig, sv, d, it = self.increment(sig, sv, A, B, c)
                    out.append((sig, sv, d, it))
            except _Fail as exc:
                return out, exc
            return out, None
        out = []
        while True:
            n = C.shape[0]
            so, svo, do = np.empty((n, 6)), np.empty((n, sv.shape[0])), np.empty((n, 6))
            ito = np.zeros(n, dtype=np.int64)
            info = np.zeros(2, dtype=np.int64)
            D = np.zeros((6, 6)) if self.D is None else self.D.copy()
            code, k = self.drive((np.ascontiguousarray(sig, float),
                                  np.ascontiguousarray(sv, float), self.pr,
                                  np.ascontiguousarray(A, float), np.ascontiguousarray(B, float),
                                  np.ascontiguousarray(C, float), float(self.rtol),
                                  int(self.maxit), float(self.max_dstrain), self.broyden, D,
                                  self.D is not None, so, svo, do, ito, info,
                                  DK.workspace(sv.shape[0])))
            if k > 0:
                self.D = D
                sig, sv = so[k - 1], svo[k - 1]
            out += [(so[i], svo[i], do[i], int(ito[i])) for i in range(k)]
            if code != DK.HANDOFF:
                break
            # a control Jacobian near singular (least squares): this increment in Python
            try:
                sig, sv, d, it = self.increment(sig, sv, A, B, C[k])
            except _Fail as exc:
                return out, exc
            out.append((sig, sv, d, it))
            C = C[k + 1:]
            if C.shape[0] == 0:
                return out, None
        if code == DK.DONE:
            return out, None
        if code == DK.KERNEL_FAILED:
            return out, _Fail(int(info[0]), f"update failed: {K.STATUS[int(info[0])]}")
        if code == DK.UNBOUNDED:
            return out, _Fail(K.UNBOUNDED_STRAIN, (
                "unbounded strain: singular control Jacobian (zero stiffness in a "
                "stress-controlled direction)") if info[1] else (
                "unbounded strain: the strain increment needed exceeds "
                f"{self.max_dstrain} (stress control beyond the limit state, e.g. the "
                "critical-state line)"))
        return out, _Fail(K.UNBOUNDED_STRAIN if info[1] else K.NO_CONVERGENCE,
                          f"driver Newton did not converge in {self.maxit} iterations")

    def increment(self, sig, sv, A, B, c):
        """Solve one increment; returns (sig, sv, d_eps, iterations)."""
        scale = max(np.max(np.abs(sig[:3])), 1.0)
        strain_rows = ~A.any(axis=1)
        d = np.zeros(6)
        D = self.D
        if D is None:
            r = update_batch(sig[None], sv[None], d[None], self.props, self.integrator,
                             "soil", check=False)
            if r.status[0] != K.OK:
                raise _Fail(int(r.status[0]), f"update failed: {K.STATUS[int(r.status[0])]}")
            D = r.ddsdde[0]
        # predictor with the last tangent
        d = _solve(A @ D + B, c - A @ sig)
        if d is None:
            d = np.where(strain_rows, c, 0.0)
        singular = False
        J = dd = res_old = None
        for it in range(1, self.maxit + 1):
            if not np.all(np.isfinite(d)) or np.max(np.abs(d)) > self.max_dstrain:
                raise _Fail(K.UNBOUNDED_STRAIN, "unbounded strain: the strain increment "
                            f"needed exceeds {self.max_dstrain} (stress control beyond the "
                            "limit state, e.g. the critical-state line)")
            r = update_batch(sig[None], sv[None], d[None], self.props, self.integrator,
                             "soil", check=False)
            if r.status[0] != K.OK:
                raise _Fail(int(r.status[0]), f"update failed: {K.STATUS[int(r.status[0])]}")
            s_new = r.stress[0]
            D = r.ddsdde[0]
            res = A @ s_new + B @ d - c
            # stress rows measured against the stress level, strain rows exact
            err = np.max(np.abs(res[~strain_rows])) / scale if (~strain_rows).any() else 0.0
            if err <= self.rtol:
                self.D = D
                return s_new, r.statev[0], d, it
            if self.broyden and it > 2:
                # "good" Broyden update of the last Jacobian along the last step
                y = res - res_old
                J = J + np.outer(y + J @ dd, -dd) / (dd @ dd)
            else:
                J = A @ D + B
            res_old = res
            singular = np.linalg.cond(J) > 1e12
            # a singular J (zero stiffness in a controlled direction: the critical state,
            # or the isotropic tip of an S-surface with n > 1/2) -> minimum-norm step
            dd = _solve(J, res)
            if dd is None:
                raise _Fail(K.UNBOUNDED_STRAIN, "unbounded strain: singular control "
                            "Jacobian (zero stiffness in a stress-controlled direction)")
            d = d - dd
        raise _Fail(K.UNBOUNDED_STRAIN if singular or np.max(np.abs(d)) > 0.1 * self.max_dstrain
                    else K.NO_CONVERGENCE,
                    f"driver Newton did not converge in {self.maxit} iterations")


def run_path(model: CriticalStateModel, path: P.Path, stress, statev,
             integrator: Optional[str] = None, n_steps: int = 100, dstrain: float = 1e-3,
             rtol: Optional[float] = None, maxit: int = 25, max_dstrain: float = 0.05,
             check_state: bool = True, extrapolate: bool = False) -> DriverResult:
    """Run ``path`` from ``stress`` (soil Voigt, Pa) and ``statev``.

    ``n_steps``: increments per segment (stress-driven segments and strain-driven ones
    whose end time is known); ``dstrain``: increment of the largest prescribed strain rate
    otherwise. ``rtol``: Newton tolerance on the stress constraints relative to the stress
    level; None is the model's ``driver_rtol`` (1e-10 for the Cam-clay family, whose
    updates are smooth in the strain increment). ``max_dstrain``: an increment needing a
    larger strain component returns status UNBOUNDED_STRAIN (the path cannot be followed
    under stress control).
    ``model``: a :class:`CriticalStateModel` or a model with kernels of its own
    (``constitutive.sand.DafaliasManzari``); ``integrator=None`` is the model's default.
    ``extrapolate``: run the path twice, with ``n_steps``/``dstrain`` and with twice the
    increments, and return the Richardson extrapolation 2 y(2n) - y(n) of stress, strain
    and void ratio on the coarse run's rows (:func:`richardson`): for a return whose
    error is first order in the increment (Nor-Sand, S/CASM: backward Euler with H and G
    taken at the increment's start) the result is second order, at three times the cost
    of the coarse run. Extrapolated states need not lie on the yield surface (the
    difference is of the order of the remaining error); ``statev`` and ``iterations``
    are the fine run's. A run that stops is returned as it ran, not extrapolated."""
    if not isinstance(path, P.Path):
        if isinstance(path, P.Segment):
            path = P.Path((path,))
        else:
            raise ValueError("path must be a constitutive.paths.Path or Segment")
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    if extrapolate:
        kw = dict(integrator=integrator, rtol=rtol, maxit=maxit, max_dstrain=max_dstrain,
                  check_state=check_state)
        coarse = run_path(model, path, stress, statev, n_steps=n_steps, dstrain=dstrain, **kw)
        if coarse.status != K.OK:
            return coarse
        fine = run_path(model, path, stress, statev, n_steps=2 * n_steps,
                        dstrain=dstrain / 2, **kw)
        if fine.status != K.OK:
            return fine
        return richardson(coarse, fine, path.dim, getattr(model, "e_index", K.S_E))
    sig = np.asarray(stress, float).reshape(6).copy()
    sv = np.asarray(statev, float).copy()
    if not (np.all(np.isfinite(sig)) and np.all(np.isfinite(sv))):
        raise ValueError("stress and statev must be finite")
    if check_state:
        check_initial_state(model, sig, sv)
    if rtol is None:
        rtol = getattr(model, "driver_rtol", 1e-10)
    run = _Runner(model, integrator, rtol, maxit, max_dstrain)
    dim = path.dim
    eps = np.zeros(6)
    t = 0.0
    rows = []

    def record(seg_i, it):
        rows.append((t, sig.copy(), eps.copy(), sv.copy(), seg_i, it))

    record(0, 0)
    status, message = K.OK, ""
    try:
        for si, seg in enumerate(path):
            S0 = stress_to_tensor(sig)
            E0 = strain_to_tensor(eps)
            end = seg.end
            q_start = P.measure(end.quantity, S0, E0, 0.0, dim)
            goal = end.goal(q_start)
            tseg = 0.0
            if seg.is_stress_driven():
                start = _stress_vec_for(seg, sig).copy()
                rows_k = [_embed(seg, *seg.constraint_rows(start, k / n_steps))
                          for k in range(1, n_steps + 1)]
                A, B = rows_k[0][0], rows_k[0][1]
                if all(np.array_equal(r[0], A) and np.array_equal(r[1], B) for r in rows_k):
                    steps = [(A, B, np.array([r[2] for r in rows_k]))]
                else:
                    steps = [(r[0], r[1], r[2][None]) for r in rows_k]
                for A, B, C in steps:
                    done, fail = run.segment(sig, sv, A, B, C)
                    for sig, sv, d, it in done:
                        eps = eps + d
                        record(si, it)
                    if fail is not None:
                        raise fail
                continue
            rates = seg.strain_rates_vector()
            rmax = np.nanmax(np.abs(rates))
            known_T = None
            if end.quantity == "time":
                known_T = goal
            elif end.quantity in P._STRAIN_Q:
                comp = end.quantity[1:]
                if comp in seg.components:
                    rk = rates[seg.components.index(comp)]
                    if np.isfinite(rk) and rk != 0:
                        known_T = (goal - q_start) / rk
            A, B, c0, c1 = _embed(seg, *seg.constraint_rows())
            if known_T is not None:
                dt = known_T / n_steps
                done, fail = run.segment(sig, sv, A, B, np.tile(c0 + c1 * dt, (n_steps, 1)))
                for sig, sv, d, it in done:
                    eps = eps + d
                    t += dt
                    record(si, it)
                if fail is not None:
                    raise fail
                continue
            dt = dstrain / rmax
            for k in range(100000):
                s_old, v_old, e_old = sig.copy(), sv.copy(), eps.copy()
                s1, v1, d, it = run.increment(sig, sv, A, B, c0 + c1 * dt)
                val = P.measure(end.quantity, stress_to_tensor(s1),
                                strain_to_tensor(eps + d), tseg + dt, dim)
                if not end.reached(q_start, val):
                    sig, sv, eps = s1, v1, eps + d
                    t += dt
                    tseg += dt
                    record(si, it)
                    continue
                # cut the last step onto the end condition (bisection on the time step)
                lo, hi = 0.0, dt
                for b in range(60):
                    mid = 0.5 * (lo + hi)
                    s1, v1, d, it = run.increment(s_old, v_old, A, B, c0 + c1 * mid)
                    val = P.measure(end.quantity, stress_to_tensor(s1),
                                    strain_to_tensor(e_old + d), tseg + mid, dim)
                    if end.reached(q_start, val):
                        hi = mid
                    else:
                        lo = mid
                    if abs(val - goal) <= 1e-9 * max(abs(goal), 1e-12):
                        break
                sig, sv, eps = s1, v1, e_old + d
                t += mid
                record(si, it)
                break
    except _Fail as exc:
        status, message = exc.code, str(exc)

    T = np.array([r[0] for r in rows])
    S = stress_to_tensor(np.array([r[1] for r in rows]))
    E = strain_to_tensor(np.array([r[2] for r in rows]))
    SV = np.array([r[3] for r in rows])
    p, q = pq(S, dim)          # the invariants of paths.measure, on every row at once
    ev, eq = strain_vq(E, dim)
    return DriverResult(time=T, stress=S, strain=E, p=p, q=q, eta=q / p, ev=ev,
                        eq=eq, e=SV[:, getattr(model, "e_index", K.S_E)], statev=SV,
                        segment=np.array([r[4] for r in rows]),
                        iterations=np.array([r[5] for r in rows]), status=status,
                        message=message)


def _pair_rows(coarse: DriverResult, fine: DriverResult) -> np.ndarray:
    """For each row of ``coarse``, the row of ``fine`` (twice the increments) at the same
    point of the path: per segment the fine run's increment 2j at the coarse one's j, and
    the segments' last rows (cut onto their end condition) paired with each other."""
    idx = np.empty(len(coarse.segment), dtype=np.int64)
    idx[0] = 0
    for s in np.unique(coarse.segment):
        rc = np.flatnonzero(coarse.segment == s)
        rf = np.flatnonzero(fine.segment == s)
        if s == coarse.segment[0]:
            rc, rf = rc[1:], rf[1:]          # the shared initial row
        if len(rc) == 0:
            continue
        j = 2 * np.arange(1, len(rc) + 1) - 1
        if len(rf) < 2 * len(rc) - 1:
            raise ValueError(f"the runs of segment {s} do not pair: {len(rc)} coarse and "
                             f"{len(rf)} fine increments (need about twice as many)")
        j[-1] = len(rf) - 1
        idx[rc] = rf[j]
    return idx


def richardson(coarse: DriverResult, fine: DriverResult, dim: int = 3,
               e_index: int = K.S_E) -> DriverResult:
    """Richardson extrapolation (Richardson 1911; Hairer, Nørsett & Wanner, *Solving
    Ordinary Differential Equations I*, 2nd ed. 1993, sec. II.9) of two runs of one path
    with n and 2n increments: y = 2 y_2n - y_n on the coarse run's rows, for stress,
    strain and void ratio (invariants recomputed from the extrapolated tensors). The
    first-order term of the discretisation error cancels. ``statev``, ``iterations`` and
    ``time`` are the fine run's at the paired rows. Both runs must have ended with
    status 0 (a stopped run's rows end at different points of the path) and ``dim`` be
    the path's, 2 or 3; ValueError otherwise, or when the runs' segments do not pair."""
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    for name, r in (("coarse", coarse), ("fine", fine)):
        if r.status != K.OK:
            raise ValueError(f"the {name} run stopped (status {r.status}: {r.message}); "
                             "only complete runs can be extrapolated")
    i = _pair_rows(coarse, fine)
    S = 2.0 * fine.stress[i] - coarse.stress
    E = 2.0 * fine.strain[i] - coarse.strain
    e = 2.0 * fine.e[i] - coarse.e
    sv = fine.statev[i].copy()
    sv[:, e_index] = e
    p, q = pq(S, dim)
    ev, eq = strain_vq(E, dim)
    return DriverResult(time=fine.time[i], stress=S, strain=E, p=p, q=q, eta=q / p, ev=ev,
                        eq=eq, e=e, statev=sv, segment=coarse.segment.copy(),
                        iterations=fine.iterations[i], status=K.OK, message="")
