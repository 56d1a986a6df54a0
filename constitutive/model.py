"""Critical-state elastoplastic model assembled from parts, and the FE interface.

Parts (frozen dataclasses, validated on construction; bad values raise ValueError naming the
parameter and its allowed range):

* :class:`HypoElastic` -- K = v p / kappa (v = 1 + e), constant Poisson ratio ``nu`` or
  constant shear modulus ``G``; ``p_min`` (Pa) floors the pressure used for K.
* yield surfaces :class:`OCC`, :class:`MCC`, :class:`SSurface` (seed 000,
  f = q/p - k (p_x/p - 1)^n evaluated as F = p (q/(k p))^(1/n) + p - p_x), all with the
  Lode dependence M(theta) = M_c g(theta) of Sheng et al. (2000) from ``M_c``/``M_e``;
* :class:`Hardening` -- dp_x/p_x = v/(lambda - kappa) d eps_v^p;
* ``flow`` -- ``"associated"`` or ``"camclay"`` (modified Cam-clay potential with the same
  critical-state M(theta)).

:class:`CriticalStateModel` packs them into the ``props`` array of the kernels.

statev layout (``NSTATV`` = 7 floats per point)
----------------------------------------------
0 ``p_x`` preconsolidation pressure (Pa) -- the yield-surface size on the p axis
1 ``e`` void ratio (updated from the total volumetric strain, e+1 = (e_n+1) exp(-d eps_v))
2 ``eps_v^p`` accumulated plastic volumetric strain (compression positive)
3 ``eps_q^p`` accumulated plastic deviatoric strain (sum of |d eps_q^p|)
4 ``v0`` specific volume at initialisation (used when ``v_update=False``)
5 Newton iterations (implicit) or substeps (explicit) of the last increment
6 1.0 when the last increment was plastic, else 0.0
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Union

import numpy as np

from . import _kernels as K
from .conventions import check_range, fe_to_soil, soil_to_fe

NSTATV = K.NSTATV
STATUS = K.STATUS
STATEV_NAMES = ("p_x", "e", "eps_v_p", "eps_q_p", "v0", "iterations", "plastic")


@dataclass(frozen=True)
class HypoElastic:
    """Pressure-dependent hypoelasticity: K = v max(p, p_min)/kappa, and either
    G = 3 K (1 - 2 nu) / (2 (1 + nu)) (constant ``nu``, the default) or constant ``G`` (Pa).

    Hypoelastic, hence not derivable from an energy: closed stress cycles can create or
    dissipate energy (Zytynski et al. 1978); with constant G the law is conservative in
    shear only. Within an increment (constant nu) the implicit return freezes G at its
    start value, or with ``secant_G=True`` uses the secant G = c (p - p_n)/d eps_v^e,
    c = 3(1 - 2 nu)/(2(1 + nu)), coupled into the return (exact consistent tangent, about
    35 % more CPU); the explicit integrator always uses the secant G over elastic parts
    and G(p) in its substeps (docs/constitutive.md).
    """
    kappa: float
    nu: Optional[float] = 0.3
    G: Optional[float] = None
    p_min: float = 1.0e3
    secant_G: bool = False

    def __post_init__(self):
        check_range("kappa", self.kappa, 0.0, math.inf, lo_open=True, hi_open=True)
        if self.G is not None:
            check_range("G", self.G, 0.0, math.inf, lo_open=True, hi_open=True)
            if self.secant_G:
                raise ValueError("secant_G: only with constant nu (G must be None)")
        else:
            check_range("nu", self.nu, -1.0, 0.5, lo_open=True, hi_open=True)
        check_range("p_min", self.p_min, 0.0, math.inf, lo_open=True, hi_open=True)


@dataclass(frozen=True)
class _Surface:
    M_c: float
    M_e: Optional[float] = None

    def _check_M(self):
        check_range("M_c", self.M_c, 0.0, math.inf, lo_open=True, hi_open=True)
        me = self.M_c if self.M_e is None else self.M_e
        check_range("M_e", me, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("M_e/M_c", me / self.M_c, 0.62, 1.0, lo_open=False, hi_open=False)

    @property
    def alpha(self):
        return 1.0 if self.M_e is None else self.M_e / self.M_c


@dataclass(frozen=True)
class OCC(_Surface):
    """Original Cam-clay: f = q + M p ln(p/p_x). M = M_c at theta = +30 deg (compression)."""
    def __post_init__(self):
        self._check_M()


@dataclass(frozen=True)
class MCC(_Surface):
    """Modified Cam-clay: f = q^2 + M^2 p (p - p_x)."""
    def __post_init__(self):
        self._check_M()


@dataclass(frozen=True)
class SSurface(_Surface):
    """Seed-000 surface f = q/p - k (p_x/p - 1)^n, 0 < n < 1, k > 0, evaluated as
    F = p (q/(k p))^(1/n) + p - p_x (finite on the isotropic axis and as p -> 0).
    k(theta) = k g(theta) with the same Lode factor as M. ``M_c`` is the critical-state
    ratio used by the Cam-clay potential (non-associated flow); if None it defaults to
    the associated critical state eta_cs = k (n/(1-n))^n.

    With associated flow the critical state (dF/dp = 0) is at p_x/p = 1/(1-n),
    eta = k (n/(1-n))^n.
    """
    k: float = 1.0
    n: float = 0.5
    M_c: Optional[float] = None

    def __post_init__(self):
        check_range("k", self.k, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("n", self.n, 0.0, 1.0, lo_open=True, hi_open=True)
        if self.M_c is None:
            object.__setattr__(self, "M_c", self.eta_cs)
        self._check_M()

    @property
    def eta_cs(self) -> float:
        """Critical stress ratio of the associated S-model (compression)."""
        return self.k * (self.n / (1.0 - self.n)) ** self.n


@dataclass(frozen=True)
class Hardening:
    """Volumetric hardening dp_x/p_x = v/(lambda - kappa) d eps_v^p (``lam`` = lambda)."""
    lam: float


@dataclass(frozen=True)
class CriticalStateModel:
    """A critical-state model assembled from parts.

    ``v_update``: True uses the current v = 1 + e in K and in the hardening (the usual
    Cam-clay choice); False freezes v at its initial value v0 (kappa/v0 and lambda/v0
    constant, the form of the closed-form solutions of Borja & Lee 1990, Peric 2006).
    Numerical controls: ``tol`` Newton tolerance on the normalised residuals, ``maxit``,
    ``max_subdivisions`` (implicit retries with 2^k equal parts), ``stol`` and ``ftol``
    (explicit relative error and yield tolerance), ``max_substeps``.
    """
    elasticity: HypoElastic
    surface: Union[OCC, MCC, SSurface]
    hardening: Hardening
    flow: str = "associated"
    v_update: bool = True
    tol: float = 1e-12
    maxit: int = 40
    max_subdivisions: int = 8
    stol: float = 1e-6
    ftol: float = 1e-11
    max_substeps: int = 100000

    # every model names its own state variables (constitutive.sand likewise)
    nstatv = NSTATV
    statev_names = STATEV_NAMES

    def __post_init__(self):
        if not isinstance(self.elasticity, HypoElastic):
            raise ValueError("elasticity must be a HypoElastic")
        if not isinstance(self.surface, (OCC, MCC, SSurface)):
            raise ValueError("surface must be OCC, MCC or SSurface")
        check_range("lambda", self.hardening.lam, 0.0, math.inf, lo_open=True, hi_open=True)
        if not self.hardening.lam > self.elasticity.kappa:
            raise ValueError(f"lambda = {self.hardening.lam!r} must be > kappa = "
                             f"{self.elasticity.kappa!r} (allowed range: lambda in (kappa, inf))")
        if self.flow not in ("associated", "camclay"):
            raise ValueError(f"flow must be 'associated' or 'camclay', got {self.flow!r}")
        check_range("tol", self.tol, 0.0, 1e-3, lo_open=True, hi_open=True)
        check_range("stol", self.stol, 0.0, 1e-1, lo_open=True, hi_open=True)
        check_range("ftol", self.ftol, 0.0, 1e-3, lo_open=True, hi_open=True)

    @property
    def props(self) -> np.ndarray:
        """The float64 ``props`` array of the kernels (layout ``_kernels.P_*``)."""
        p = np.zeros(K.NPROPS)
        s = self.surface
        p[K.P_MODEL] = {OCC: K.MODEL_OCC, MCC: K.MODEL_MCC, SSurface: K.MODEL_S}[type(s)]
        p[K.P_MC] = s.M_c
        p[K.P_ME] = s.M_c * s.alpha
        if isinstance(s, SSurface):
            p[K.P_K] = s.k
            p[K.P_N] = s.n
        else:
            p[K.P_K] = s.M_c
            p[K.P_N] = 0.5
        el = self.elasticity
        p[K.P_LAM] = self.hardening.lam
        p[K.P_KAP] = el.kappa
        p[K.P_NU] = 0.0 if el.nu is None else el.nu
        p[K.P_EMODE] = 1.0 if el.G is not None else (2.0 if el.secant_G else 0.0)
        p[K.P_G] = 0.0 if el.G is None else el.G
        p[K.P_PMIN] = el.p_min
        p[K.P_FLOW] = K.FLOW_ASSOC if self.flow == "associated" else K.FLOW_MCC
        p[K.P_VMODE] = 0.0 if self.v_update else 1.0
        p[K.P_TOL] = self.tol
        p[K.P_MAXIT] = self.maxit
        p[K.P_MAXSUB] = self.max_subdivisions
        p[K.P_STOL] = self.stol
        p[K.P_FTOL] = self.ftol
        p[K.P_MAXSTEPS] = self.max_substeps
        return p

    # ------------------------------------------------------------ states
    def px_on_surface(self, p: float, q: float, lode_factor: float = 1.0) -> float:
        """p_x of the yield surface through (p, q) (Pa), compression-side theta."""
        s = self.surface
        g = lode_factor
        if isinstance(s, MCC):
            return p + q * q / ((s.M_c * g) ** 2 * p)
        if isinstance(s, OCC):
            return p * math.exp(q / (s.M_c * g * p))
        return p * (1.0 + (q / (s.k * g * p)) ** (1.0 / s.n))

    def initial_state(self, p0: float, e0: float, OCR: float = 1.0, q0: float = 0.0,
                      stress=None):
        """(stress, statev) for a point at mean stress ``p0`` (Pa) and deviator ``q0``
        (axial, triaxial compression, axis 3), void ratio ``e0`` and isotropic
        overconsolidation ratio ``OCR`` = p_x / p_x(surface through the state) >= 1.
        A full Voigt ``stress`` (soil convention) may be given instead of p0/q0.
        Returns soil-convention stress (6,) and statev (NSTATV,)."""
        check_range("OCR", OCR, 1.0, math.inf, lo_open=False, hi_open=True)
        sig, p = initial_stress(p0, e0, q0, stress)
        props = self.props
        px = OCR * self.px_on_surface(p, 0.0)
        # find px making the state lie on the surface (bisection on the kernel yield)
        lo, hi = p * 0.5, p
        while _yield_one(sig, hi, props) > 0:
            hi *= 2.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if _yield_one(sig, mid, props) > 0:
                lo = mid
            else:
                hi = mid
        px = OCR * hi
        sv = np.zeros(NSTATV)
        sv[K.S_PX] = px
        sv[K.S_E] = e0
        sv[K.S_V0] = 1.0 + e0
        return sig, sv

    def yield_value(self, stress, statev) -> np.ndarray:
        """Normalised yield function of soil-convention stresses (see ``_kernels.fnorm``)."""
        return batch_yield(K.yield_batch, stress, statev, self.props)


def batch_yield(kernel, stress, statev, props) -> np.ndarray:
    """Run a yield-function batch kernel ``kernel(sig (N, 6), sv (N, nstatv), props,
    out (N,))`` on soil-convention stresses and statev (one point or many)."""
    sig = np.ascontiguousarray(np.atleast_2d(stress), float)
    sv = np.ascontiguousarray(np.atleast_2d(statev), float)
    out = np.empty(sig.shape[0])
    kernel(sig, sv, props, out)
    return out


def initial_stress(p0, e0, q0=0.0, stress=None, p_min=0.0):
    """Soil-convention Voigt stress of an initial state -- mean stress ``p0`` (Pa) and
    axial (axis 3) triaxial-compression deviator ``q0``, or a given ``stress`` -- with its
    mean stress; ValueErrors for e0 <= 0 or a mean stress <= p_min."""
    check_range("e0", e0, 0.0, math.inf, lo_open=True, hi_open=True)
    if stress is None:
        check_range("p0", p0, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("q0", q0, -math.inf, math.inf, lo_open=True, hi_open=True)
        sig = np.array([p0 - q0 / 3, p0 - q0 / 3, p0 + 2 * q0 / 3, 0, 0, 0], float)
    else:
        sig = np.asarray(stress, float).reshape(6).copy()
    p = sig[:3].mean()
    check_range("p0 (mean stress)", p, p_min, math.inf, lo_open=True, hi_open=True)
    return sig, p


def _yield_one(sig, px, props):
    sv = np.zeros((1, NSTATV))
    sv[0, K.S_PX] = px
    out = np.empty(1)
    K.yield_batch(np.atleast_2d(sig), sv, props, out)
    return out[0]


# ---------------------------------------------------------------- FE interface
class ConstitutiveError(RuntimeError):
    """Raised by the Python API when a kernel reports a failure status."""


@dataclass(frozen=True)
class UpdateResult:
    """Result of :func:`update` / :func:`update_batch`; unpacks as
    ``stress, statev, ddsdde, status``."""
    stress: np.ndarray
    statev: np.ndarray
    ddsdde: np.ndarray
    status: Union[int, np.ndarray]

    def __iter__(self):
        return iter((self.stress, self.statev, self.ddsdde, self.status))


def _props_of(model):
    if isinstance(model, CriticalStateModel):
        return model.props
    p = np.ascontiguousarray(model, dtype=float)
    if p.shape != (K.NPROPS,):
        raise ValueError(f"props must be a CriticalStateModel or an array of {K.NPROPS}")
    return p


def _check_inputs(stress, statev, dstrain, model=None):
    for name, a in (("stress", stress), ("statev", statev), ("dstrain", dstrain)):
        if not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))
            raise ValueError(f"{name} contains NaN or inf (allowed: finite values) at "
                             f"index {tuple(int(i) for i in bad[0])}")
    if hasattr(model, "check_statev"):
        model.check_statev(statev)
        return
    if np.any(statev[..., K.S_PX] <= 0):
        raise ValueError("statev p_x (index 0) must be > 0 Pa (allowed range (0, inf))")
    if np.any(statev[..., K.S_E] <= -1):
        raise ValueError("statev e (index 1, void ratio) must be > -1 (specific volume "
                         "1 + e > 0; allowed range (-1, inf))")


def _compile_notice(kernel):
    """One line on stderr before a kernel's first compilation on this machine (no overload
    in this process, no current entry in Numba's on-disk cache): a silent minute reads as
    a hang. The same test as ``dem.lab.samples.numba_cache_cold``, kept here because
    ``constitutive`` imports nothing from ``dem``."""
    try:
        if kernel.overloads or kernel._cache._cache_file._load_index():
            return
    except Exception:  # noqa: BLE001 - not a Numba dispatcher, or other internals
        return
    import sys
    print("compiling the constitutive kernels, once: 10-40 s (Numba caches them for later "
          "runs)", file=sys.stderr, flush=True)


def batch_kernel_of(props, integrator: Optional[str] = None, n: Optional[int] = None):
    """(kernel, props array, nstatv) of a model, a props array or a model with kernels of
    its own (``batch_kernel``): the batch kernel :func:`update_batch` and the driver
    (``constitutive.run_path``) call for ``n`` points (None: many; fewer than
    ``_kernels.PARALLEL_MIN_POINTS`` run on the serial twins). ``integrator=None`` is the
    model's default ("implicit" for the Cam-clay family)."""
    if hasattr(props, "batch_kernel"):
        kernel, pr = props.batch_kernel(integrator, n=n)
        return kernel, pr, props.nstatv
    integrator = "implicit" if integrator is None else integrator
    pr = _props_of(props)
    if integrator == "implicit":
        return K.implicit_kernel(pr, n), pr, NSTATV
    if integrator == "explicit":
        return K.explicit_kernel(n), pr, NSTATV
    raise ValueError(f"integrator must be 'implicit' or 'explicit', got {integrator!r}")


def update_batch(stress, statev, dstrain, props, integrator: Optional[str] = None,
                 convention: str = "fe", check: bool = True) -> UpdateResult:
    """Update N points: stress (N, 6), statev (N, NSTATV), dstrain (N, 6) engineering shear,
    Voigt order 11,22,33,12,13,23. ``convention="fe"``: tension positive (Abaqus);
    ``"soil"``: compression positive. Returns stress, statev, ddsdde (N, 6, 6) =
    d(dsigma)/d(deps) (identical in both conventions), status (N,) int.
    With ``check=True`` a non-finite input or a state variable outside its domain raises
    a ValueError naming it, and any failure of the kernels raises
    :class:`ConstitutiveError` listing the statuses; with ``check=False`` nothing about
    the values raises: every point gets a status (BAD_INPUT for such inputs; never OK
    with a non-finite output) and failed points keep their input state -- what an FE code
    or :class:`constitutive.gauss.GaussPoints` wants. Array shapes and row counts are
    always checked (ValueError). ``integrator=None`` is the model's default ("implicit"
    here). A Cam-clay point at or below the tension cut-off (mean stress p <= 0) starts
    from the stress-free state, and an increment from it that does not compress returns
    the stress-free state with the elastic tangent at ``p_min`` (statev ``plastic`` = 2;
    docs/constitutive.md).

    ``props`` may also be a model with kernels of its own (``constitutive.sand``): it
    then supplies ``nstatv``, ``batch_kernel(integrator, n)`` -> (kernel, props array) for
    n points and ``check_statev(statev)``; the conventions, checks and status handling
    are these."""
    if convention not in ("fe", "soil"):
        raise ValueError(f"convention must be 'fe' or 'soil', got {convention!r}")
    sig = np.ascontiguousarray(np.atleast_2d(stress), float)
    kernel, pr, nsv = batch_kernel_of(props, integrator, sig.shape[0])
    sv = np.ascontiguousarray(np.atleast_2d(statev), float)
    de = np.ascontiguousarray(np.atleast_2d(dstrain), float)
    if (sig.ndim != 2 or sv.ndim != 2 or de.ndim != 2 or sig.shape[1] != 6
            or de.shape[1] != 6 or sv.shape[1] != nsv):
        raise ValueError(f"stress, statev, dstrain must have shapes (N, 6), (N, {nsv}), "
                         f"(N, 6), got {sig.shape}, {sv.shape}, {de.shape}")
    if not sig.shape[0] == sv.shape[0] == de.shape[0]:
        # the kernels index every array by the stress rows: a shorter statev or dstrain
        # would be read and written past its end
        raise ValueError(f"stress, statev and dstrain must have the same number of rows "
                         f"N (one per point), got {sig.shape[0]}, {sv.shape[0]} and "
                         f"{de.shape[0]}")
    if check:
        _check_inputs(sig, sv, de, props)
    if convention == "fe":
        sig = np.ascontiguousarray(fe_to_soil(sig))
        de = np.ascontiguousarray(fe_to_soil(de))
    n = sig.shape[0]
    so = np.empty_like(sig)
    svo = np.empty_like(sv)
    # zeroed, not empty: a point that fails (status != 0) leaves its tangent unwritten, and
    # what a caller reads there must not depend on what the allocator returned
    D = np.zeros((n, 6, 6))
    st = np.empty(n, dtype=np.int64)
    _compile_notice(kernel)
    kernel(sig, sv, de, pr, so, svo, D, st)
    if check and np.any(st != K.OK):
        codes, counts = np.unique(st[st != K.OK], return_counts=True)
        msg = ", ".join(f"{STATUS[int(c)]} ({int(c)}): {int(k)} point(s)"
                        for c, k in zip(codes, counts))
        raise ConstitutiveError(f"constitutive update failed: {msg}")
    if convention == "fe":
        so = soil_to_fe(so)
    return UpdateResult(so, svo, D, st)


def update(stress, statev, dstrain, props, integrator: Optional[str] = None,
           convention: str = "fe", check: bool = True) -> UpdateResult:
    """One point: ``update(stress (6,), statev (NSTATV,), dstrain (6,), props)`` ->
    ``(stress, statev, ddsdde (6, 6), status)``. See :func:`update_batch`."""
    nsv = getattr(props, "nstatv", NSTATV)
    r = update_batch(np.reshape(stress, (1, 6)), np.reshape(statev, (1, nsv)),
                     np.reshape(dstrain, (1, 6)), props, integrator, convention, check)
    return UpdateResult(r.stress[0], r.statev[0], r.ddsdde[0], int(r.status[0]))


def check_initial_state(model: CriticalStateModel, stress, statev, convention="soil",
                        tol: float = 1e-9):
    """ValueError if a state lies outside the yield surface (normalised f > tol)."""
    sig = np.atleast_2d(stress)
    if convention == "fe":
        sig = fe_to_soil(sig)
    f = model.yield_value(sig, statev)
    if np.any(f > tol):
        raise ValueError(f"initial state is outside the yield surface (normalised f = "
                         f"{f.max():.3g}; allowed range f <= 0)")
