"""S/CASM: the microstructure-based yield surface of seed 000 made a state-parameter model
of sand in the manner of CASM (Yu 1998, "CASM: a unified state parameter model for clay
and sand", IJNAMG 22:621-653).

Equation numbers of Yu (1998) are not quoted: the paper's text was not available to check
them; the formulas are the published ones. Soil convention (compression positive), p, q,
p_x in Pa, psi = e - e_c(p) (Been & Jefferies 1985) from the model's critical-state line
(constitutive.csl).

* Yield surface (seed 000): f = q/p - k(theta) (p_x/p - 1)^n, 0 < n < 1, k > 0,
  k(theta) = k g(theta) with the Lode factor g of Sheng et al. (2000) (as
  :class:`constitutive.model.SSurface`).
* State-parameter spacing: the surface size is a function of the state,
  p_x = r p exp(-psi/psi_ref), i.e. f = eta - k [r exp(-psi/psi_ref) - 1]^n. This is
  CASM's link between the preconsolidation pressure and psi (Yu 1998:
  (eta/M)^n = -ln(p/p_0)/ln r = 1 - psi/psi_R with psi_R = (lambda - kappa) ln r),
  where psi_ref = lambda - kappa (``psi_ref=None``); a fitted psi_ref sets how fast the
  peak strength grows with density (a state relation eta_peak(psi), as Been & Jefferies
  1985 measured) without changing the critical state.
* Spacing ratio r = p_x/p at the critical state, fixed so that the critical state lies on
  the surface: r = 1 + (M/k)^(1/n) (= 1/(1 - n) when M = k (n/(1-n))^n, the critical
  state of the associated S surface). At psi = 0 the surface passes through eta = M; on
  the isotropic axis it lies on the normal compression line psi = psi_ref ln r.
* Flow: Rowe's stress-dilatancy (Rowe 1962, the flow rule of Yu 1998),
  D = d eps_v^p/d eps_q^p = 9 (M - eta)/(9 + 3M - 2 eta M), M = M(theta) = M_c g(theta),
  radial in the deviatoric plane; D = 0 at eta = M, where psi = 0: the critical state.
* Hardening: none as a separate law -- p_x follows e (updated from the total volumetric
  strain, e + 1 = (e_n + 1) exp(-d eps_v)) and p: dense states dilate, psi rises, the
  surface shrinks (softening); loose states contract and harden. With psi_ref =
  lambda - kappa and a linear CSL this is exactly Cam-clay's volumetric hardening
  dp_x/p_x = v d eps_v^p/(lambda - kappa) (CASM).
* Tension cutoff: eta <= 2.97 (sigma_3 = 0 at eta = 3 in triaxial compression), a cone
  with Rowe's dilatancy at 2.97; the corner with the S surface is not handled
  (OUTSIDE_DOMAIN).
* Elasticity: K = v_n p/kappa (exponential in eps_v^e within an increment), G =
  3(1 - 2nu)/(2(1 + nu)) K at max(p_n, p_min), frozen within an increment.

statev (``NSTATV_CASM`` = 7): 0 ``p_x`` (Pa; a record of the surface size, recomputed
from (p, e)), 1 ``e``, 2 ``eps_v_p``, 3 ``eps_q_p``, 4 ``psi``, 5 ``iterations``
(negative: subdivided), 6 ``plastic``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ._state_model import INF, StateModel
from .conventions import check_range, lode_factor
from .model import initial_stress

NSTATV_CASM = 7
STATEV_NAMES_CASM = ("p_x", "e", "eps_v_p", "eps_q_p", "psi", "iterations", "plastic")


@dataclass(frozen=True)
class SCASM(StateModel):
    """S/CASM. Parameters (``BOUNDS`` gives each range):

    ``k``, ``n`` seed-000 surface (-, (0, 10) and (0, 1)); ``M_c`` critical stress ratio
    in compression (None: k (n/(1-n))^n, the associated S-surface value); ``M_e`` in
    extension (None: M_c; M_e/M_c in [0.62, 1], Sheng et al. 2000 Lode factor, applied to
    k and M alike); ``psi_ref`` state-parameter spacing (void ratio, (0, 1); None:
    lam - kappa, CASM); ``kappa`` (-, (0, 1)), ``nu`` ((-1, 0.5)); CSL ``Gamma``, ``lam``,
    ``xi``, ``p_ref`` as for :class:`constitutive.norsand.NorSand`. ``psi_ref=None`` or
    ``M_c=None`` select the CASM and associated-S values.
    Options: ``p_min`` (Pa, floor of p in G), ``tol``, ``maxit``, ``max_subdivisions``.
    Defaults: the seed-000 surface of the benchmarks (k = 1.31, n = 0.7) with M_c = 1.25,
    a sand-like CSL and psi_ref = 0.15 (with CASM's psi_ref = lam - kappa = 0.015 a
    state at psi = -0.1 would be overconsolidated 1e3 times: elastic up to a tensile
    stress ratio) -- an illustration, not a calibration.
    """
    k: float = 1.31
    n: float = 0.7
    M_c: Optional[float] = 1.25
    M_e: Optional[float] = None
    psi_ref: Optional[float] = 0.15
    kappa: float = 0.005
    nu: float = 0.25
    Gamma: float = 0.9
    lam: float = 0.02
    xi: float = 0.0
    p_ref: float = 1e3
    p_min: float = 1e3
    tol: float = 1e-11
    maxit: int = 40
    max_subdivisions: int = 10

    BOUNDS = {"k": (0.0, 10.0), "n": (0.0, 1.0), "M_c": (0.0, 3.0), "M_e": (0.0, 3.0),
              "psi_ref": (0.0, 1.0), "kappa": (0.0, 1.0), "nu": (-1.0, 0.5),
              "Gamma": (0.0, 10.0), "lam": (0.0, 2.0), "xi": (0.0, 1.0),
              "p_ref": (0.0, INF)}
    CLOSED = frozenset({"xi"})
    nstatv = NSTATV_CASM
    statev_names = STATEV_NAMES_CASM

    def __post_init__(self):
        check_range("k", self.k, 0.0, 10.0, lo_open=True, hi_open=True)
        check_range("n", self.n, 0.0, 1.0, lo_open=True, hi_open=True)
        if self.M_c is None:
            object.__setattr__(self, "M_c", self.k * (self.n / (1.0 - self.n)) ** self.n)
        if self.M_e is None:
            object.__setattr__(self, "M_e", self.M_c)
        if self.psi_ref is None:
            object.__setattr__(self, "psi_ref", self.lam - self.kappa)
        self._check_bounds()
        check_range("M_e/M_c", self.M_e / self.M_c, 0.62, 1.0, lo_open=False, hi_open=False)
        check_range("p_min", self.p_min, 0.0, math.inf, lo_open=True, hi_open=True)
        if self.xi == 0.0 and not self.lam > self.kappa:
            raise ValueError(f"lam = {self.lam!r} must be > kappa = {self.kappa!r} "
                             "(allowed range: lam in (kappa, 2))")

    @property
    def r(self) -> float:
        """Spacing ratio r = 1 + (M_c/k)^(1/n): p_x/p at the critical state."""
        return 1.0 + (self.M_c / self.k) ** (1.0 / self.n)

    @property
    def psi_R(self) -> float:
        """State parameter of the normal compression line, psi_ref ln r (Yu 1998)."""
        return self.psi_ref * math.log(self.r)

    def _kernel(self, serial=False):
        from . import _casm_kernels as CK
        return CK.casm_serial if serial else CK.casm_batch

    def _yield_kernel(self):
        from . import _casm_kernels as CK
        return CK.casm_yield_batch

    @property
    def props(self) -> np.ndarray:
        from . import _casm_kernels as CK
        p = np.zeros(CK.NP)
        p[CK.C_M] = self.M_c
        p[CK.C_ALPHA] = self.M_e / self.M_c
        p[CK.C_K] = self.k
        p[CK.C_N] = self.n
        p[CK.C_LNR] = math.log(self.r)
        p[CK.C_PSIREF] = self.psi_ref
        p[CK.C_KAP] = self.kappa
        p[CK.C_GAM] = self.Gamma
        p[CK.C_LAM] = self.lam
        p[CK.C_XI] = self.xi
        p[CK.C_PREF] = self.p_ref
        p[CK.C_CG] = 1.5 * (1.0 - 2.0 * self.nu) / (1.0 + self.nu)
        p[CK.C_PMIN] = self.p_min
        p[CK.C_TOL] = self.tol
        p[CK.C_MAXIT] = self.maxit
        p[CK.C_MAXSUB] = self.max_subdivisions
        return p

    def p_x(self, p, e):
        """Surface size p_x = r p exp(-psi/psi_ref) (Pa) of the state (p, e)."""
        p = np.asarray(p, float)
        return self.r * p * np.exp(-self.psi(e, p) / self.psi_ref)

    def e_on_surface(self, p0: float, q0: float = 0.0, sin3theta: float = 1.0) -> float:
        """Void ratio of the state (p0, q0) (Pa; Lode angle ``sin3theta``, 1 = triaxial
        compression) on the surface: psi = psi_ref [ln r - ln(1 + (eta/k(theta))^(1/n))]."""
        check_range("p0", p0, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("q0", q0, 0.0, math.inf, lo_open=False, hi_open=True)
        check_range("sin3theta", sin3theta, -1.0, 1.0, lo_open=False, hi_open=False)
        g = float(lode_factor(sin3theta, self.M_e / self.M_c))
        Y = (q0 / (p0 * self.k * g)) ** (1.0 / self.n)
        return float(self.csl.e_c(p0)) + self.psi_ref * (math.log(self.r) - math.log1p(Y))

    def initial_state(self, p0: float, e0: float, q0: float = 0.0, stress=None):
        """(stress, statev) at mean stress ``p0`` (Pa), axial (axis 3) compression
        deviator ``q0`` or a soil-convention Voigt ``stress``, void ratio ``e0``; the
        surface follows from (p0, e0). ValueError if the state lies outside it (looser
        than the normal compression line psi = psi_R at q0 = 0)."""
        sig, p = initial_stress(p0, e0, q0, stress)
        sv = np.zeros(NSTATV_CASM)
        sv[0] = float(self.p_x(p, e0))
        sv[1] = e0
        sv[4] = float(self.psi(e0, p))
        f = self.yield_value(sig, sv)[0]
        if f > 1e-9:
            raise ValueError(f"e0 = {e0!r} at p0 = {p:g} Pa is outside the S/CASM surface "
                             f"(psi0 = {sv[4]:.4g}; allowed psi0 <= psi_R = "
                             f"{self.psi_R:.4g} on the isotropic axis, less with q0 > 0)")
        return sig, sv
