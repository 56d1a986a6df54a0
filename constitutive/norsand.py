"""Nor-Sand: the state-parameter critical-state model of Jefferies (1993), "Nor-Sand: a
simple critical state model for sand", Géotechnique 43(1):91-103, in the form of
Jefferies & Been, *Soil Liquefaction*, 2nd ed. (2015), with the N = 0 yield surface and
the Lode dependence of Jefferies & Shuttle (2002), Géotechnique 52(9):625-638.

Soil convention (compression positive), p, q, p_i in Pa; psi = e - e_c(p) (Been &
Jefferies 1985), e_c from the model's critical-state line (constitutive.csl). Equations
(J&B 2015, ch. 3 and app. C; numbers of the 1993 paper are not quoted here because the
text of the paper was not available to check them):

* yield surface (N = 0): eta = M_i [1 - ln(p/p_i)], M_i = M(theta); p_i is the image
  pressure, where the surface has eta = M_i and zero dilatancy, and the surface meets the
  p axis at p = e p_i (e = 2.718...);
* associated flow: D^p = d eps_v^p/d eps_q^p = M_i - eta (stress-dilatancy);
* image state on the CSL: psi_i = e - e_c(p_i);
* dilatancy limit D_min = chi_i psi_i, hence the hardening limit
  (p_i/p)_max = exp(-chi_i psi_i/M_tc);
* hardening towards the limit: dp_i/d eps_q^p = H (M_i/M_tc) (p_i,max - p_i),
  p_i,max = p exp(-chi_i psi_i/M_tc), H = H0 - Hy psi (J&B 2015); so p_i -> p, psi_i ->
  0 and eta -> M(theta) at the critical state;
* Lode dependence (``lode=True``, Jefferies & Shuttle 2002):
  M(theta) = M_tc - M_tc^2/(3 + M_tc) cos(3 theta/2 + pi/4), theta = +30 deg in
  triaxial compression (M = M_tc) and -30 deg in extension (M = 3 M_tc/(3 + M_tc), the
  Mohr-Coulomb ratio); the deviatoric section has a corner in compression;
* elasticity: G = I_r p (shear rigidity I_r), K = 2(1 + nu)/(3(1 - 2 nu)) G; integrated
  as p = p_n exp(K/p Delta eps_v^e) (exact for K proportional to p), G frozen at
  I_r max(p_n, p_min) within an increment.

Additions of this implementation (docs/state_models.md): beyond the nose of the surface
(isotropic loading past p = e p_i) the image pressure is dragged with the stress, without
plastic strain -- Nor-Sand has no plastic compaction under isotropic loading; H is
evaluated with psi at the start of each increment and floored at ``H_min``.

statev (``NSTATV_NS`` = 8): 0 ``p_i`` (Pa), 1 ``e``, 2 ``eps_v_p``, 3 ``eps_q_p``, 4
``psi``, 5 ``psi_i``, 6 ``iterations`` (negative: the increment was subdivided), 7
``plastic``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._state_model import INF, StateModel
from .conventions import check_range
from .model import initial_stress

NSTATV_NS = 8
STATEV_NAMES_NS = ("p_i", "e", "eps_v_p", "eps_q_p", "psi", "psi_i", "iterations",
                   "plastic")


@dataclass(frozen=True)
class NorSand(StateModel):
    """Nor-Sand (N = 0). Parameters (``BOUNDS`` gives each range):

    ``M_tc`` critical stress ratio in triaxial compression (-, (0, 3));
    ``chi_i`` image-state dilatancy coefficient, D_min = chi_i psi_i (-, (0, 20));
    ``H0``, ``Hy`` plastic hardening modulus H = H0 - Hy psi (-, (0, 1e4) and [0, 1e5]);
    ``I_r`` shear rigidity G/p (-, (0, 1e5)); ``nu`` Poisson ratio ((-1, 0.5));
    CSL ``Gamma`` (e_c at p_ref), ``lam`` (slope), ``xi`` (0: e_c = Gamma - lam
    ln(p/p_ref); > 0: Gamma - lam (p/p_ref)^xi), ``p_ref`` (Pa).
    Options: ``lode`` (Jefferies & Shuttle M(theta); False: M = M_tc everywhere),
    ``p_min`` (Pa, floor of the p in G), ``H_min`` (floor of H), ``tol`` (Newton,
    normalised residuals), ``maxit``, ``max_subdivisions``.

    Defaults: values of the order Jefferies & Been (2015) report for Erksak sand
    (Gamma = 0.875 at 1 kPa, lam_10 = 0.04, M_tc = 1.27, chi_tc ~ 4), an illustration,
    not a calibration.
    """
    M_tc: float = 1.27
    chi_i: float = 4.0
    H0: float = 100.0
    Hy: float = 0.0
    I_r: float = 300.0
    nu: float = 0.15
    Gamma: float = 0.875
    lam: float = 0.04 / math.log(10.0)
    xi: float = 0.0
    p_ref: float = 1e3
    lode: bool = True
    p_min: float = 1e3
    H_min: float = 1.0
    tol: float = 1e-11
    maxit: int = 40
    max_subdivisions: int = 10

    BOUNDS = {"M_tc": (0.0, 3.0), "chi_i": (0.0, 20.0), "H0": (0.0, 1e4),
              "Hy": (0.0, 1e5), "I_r": (0.0, 1e5), "nu": (-1.0, 0.5),
              "Gamma": (0.0, 10.0), "lam": (0.0, 2.0), "xi": (0.0, 1.0),
              "p_ref": (0.0, INF)}
    CLOSED = frozenset({"Hy", "xi"})
    nstatv = NSTATV_NS
    statev_names = STATEV_NAMES_NS

    def __post_init__(self):
        self._check_bounds()
        check_range("p_min", self.p_min, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("H_min", self.H_min, 0.0, math.inf, lo_open=True, hi_open=True)

    def _kernel(self, serial=False):
        from . import _norsand_kernels as NK
        return NK.ns_serial if serial else NK.ns_batch

    def _yield_kernel(self):
        from . import _norsand_kernels as NK
        return NK.ns_yield_batch

    @property
    def props(self) -> np.ndarray:
        from . import _norsand_kernels as NK
        p = np.zeros(NK.NP)
        p[NK.N_MTC] = self.M_tc
        p[NK.N_LODE] = 1.0 if self.lode else 0.0
        p[NK.N_CHI] = self.chi_i
        p[NK.N_H0] = self.H0
        p[NK.N_HY] = self.Hy
        p[NK.N_IR] = self.I_r
        p[NK.N_A] = self.I_r * 2.0 * (1.0 + self.nu) / (3.0 * (1.0 - 2.0 * self.nu))
        p[NK.N_GAM] = self.Gamma
        p[NK.N_LAM] = self.lam
        p[NK.N_XI] = self.xi
        p[NK.N_PREF] = self.p_ref
        p[NK.N_PMIN] = self.p_min
        p[NK.N_TOL] = self.tol
        p[NK.N_MAXIT] = self.maxit
        p[NK.N_MAXSUB] = self.max_subdivisions
        p[NK.N_HMIN] = self.H_min
        return p

    def M_theta(self, sin3theta):
        """M(theta) of Jefferies & Shuttle (2002) (M_tc without ``lode``)."""
        x = np.asarray(sin3theta, float)
        if not self.lode:
            return np.full_like(x, self.M_tc)
        return self.M_tc - self.M_tc ** 2 / (3 + self.M_tc) * np.sqrt(np.maximum(0.5 * (1 - x) - 1e-12, 0.0))

    def p_i_max(self, p, e):
        """Hardening limit p_i,max = p exp(-chi_i psi_i/M_tc) at image pressure p_i = p
        (Pa; J&B 2015): the image pressure a state at (p, e) hardens towards when
        p_i = p."""
        return p * np.exp(-self.chi_i * self.psi(e, p) / self.M_tc)

    def initial_state(self, p0: float, e0: float, OCR: float = 1.0, q0: float = 0.0,
                      stress=None):
        """(stress, statev) at mean stress ``p0`` (Pa), axial (axis 3) compression
        deviator ``q0`` or a soil-convention Voigt ``stress``, void ratio ``e0``, and
        ``OCR`` = p_i / p_i(surface through the state) >= 1 (1: on the surface)."""
        check_range("OCR", OCR, 1.0, math.inf, lo_open=False, hi_open=True)
        sig, p = initial_stress(p0, e0, q0, stress)
        from .conventions import invariants
        _, q, th = invariants(sig)
        M = float(self.M_theta(np.sin(3 * th)))
        pi = OCR * p * math.exp(q / (M * p) - 1.0)
        sv = np.zeros(NSTATV_NS)
        sv[0] = pi
        sv[1] = e0
        sv[4] = float(self.psi(e0, p))
        sv[5] = float(self.psi(e0, pi))
        return sig, sv
