"""Bounding-surface sand plasticity of the SANISAND family: Dafalias & Manzari (2004),
"Simple plasticity sand model accounting for fabric change effects", J. Eng. Mech.
130(6):622-634, with an optional fabric-based noncoaxial flow term.

Soil convention inside (compression positive; Voigt 11,22,33,12,13,23; stresses as tensor
components, strains with engineering shear); ``update``/``update_batch`` of
:mod:`constitutive.model` take FE-convention (tension positive, Abaqus) input by default,
as for the Cam-clay family, and :func:`constitutive.run_path` drives it.

The model (p in Pa, r = s/p, alpha the deviatoric back-stress ratio, n the unit normal
(r - alpha)/||r - alpha||, psi = e - e_c(p) the state parameter of Been & Jefferies 1985):

* elasticity G = G0 p_a (2.97 - e)^2/(1 + e) (p/p_a)^(1/2), K = 2(1+nu)/(3(1-2nu)) G
  (eq. 16; the options ``e_g``, ``n_e``, ``c_k`` below generalise it);
* critical-state line e_c = e_c0 - lambda_c (p/p_a)^xi (Li & Wang 1998;
  :class:`constitutive.csl.PowerCSL`);
* yield surface, a narrow cone: f = ||s - p alpha|| - sqrt(2/3) m p = 0;
* bounding, dilatancy and critical surfaces (eq. 19):
  alpha^{b,d,c} = sqrt(2/3) [g(theta, c) M exp(-n_b psi | +n_d psi | 0) - m] n, with
  g = 2c/((1 + c) - (1 - c) cos 3theta), cos 3theta = sqrt6 tr n^3 (g = 1 in
  compression, c in extension);
* kinematic hardening d alpha = <L> 2/3 h (alpha^b - alpha), h = b0/((alpha - alpha_in):n),
  b0 = G0 h0 (1 - c_h e)(p/p_a)^(-1/2) (eq. 24), alpha_in = alpha at the last load
  reversal; plastic modulus K_p = 2/3 p h (alpha^b - alpha):n;
* flow d eps^p = <L> (R' + D/3 I), R' = B n - C (n^2 - I/3),
  B = 1 + 3/2 (1 - c)/c g cos 3theta, C = 3 sqrt(3/2) (1 - c)/c g; dilatancy
  D = A0 (1 + <z:n>)(alpha^d - alpha):n;
* fabric-dilatancy tensor dz = -c_z <-d eps_v^p> (z_max n + z).

Noncoaxiality (an addition, off by default, ``k_F = 0``): a deviatoric fabric tensor F
evolves with the plastic multiplier towards the loading direction, dF = c_F <L> (n - F),
and adds k_F (F - (F:n) n) to R' -- the part of F orthogonal to n, so the plastic
strain-rate direction differs from n (lags it: it is drawn towards the earlier loading
direction that F remembers) while principal axes rotate, and the loading index, K_p and
the consistency condition are unchanged. The misalignment of fabric and loading direction
as the driver of noncoaxial flow follows anisotropic critical state theory (Li &
Dafalias 2012), here in its simplest form (docs/sand.md).

statev (``NSTATV_SAND`` = 35, names in ``STATEV_NAMES_SAND``): 0 ``e``; 1-6 ``alpha_11``
... ``alpha_23``; 7-12 ``z_11`` ...; 13-18 ``alpha_in_11`` ...; 19 ``eps_v_p``; 20
``eps_q_p``; 21 ``iterations`` (substeps of the last increment); 22 ``plastic``; 23-28
``F_11`` ...; 29-34 ``eps_p_11`` ... ``eps_p_23`` (accumulated plastic strain, engineering
shear). Tensor components in Voigt order, soil convention.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _sand_kernels as SK
from . import _kernels as K
from .conventions import check_range, invariants, signed_q, stress_to_tensor
from .csl import P_ATM, PowerCSL
from .model import batch_yield, initial_stress

NSTATV_SAND = SK.NT
T_EPS_P = SK.T_EPS_P
T_F = SK.T_F
T_ALPHA = SK.T_ALPHA
_V = ("11", "22", "33", "12", "13", "23")
STATEV_NAMES_SAND = (("e",) + tuple(f"alpha_{c}" for c in _V) + tuple(f"z_{c}" for c in _V)
                     + tuple(f"alpha_in_{c}" for c in _V)
                     + ("eps_v_p", "eps_q_p", "iterations", "plastic")
                     + tuple(f"F_{c}" for c in _V) + tuple(f"eps_p_{c}" for c in _V))
assert len(STATEV_NAMES_SAND) == NSTATV_SAND
INTEGRATORS = ("explicit", "cutting_plane")


@dataclass(frozen=True)
class DafaliasManzari:
    """Dafalias & Manzari (2004) sand model. Defaults: their Toyoura sand set (Table 1),
    with p_a = 101.325 kPa (the paper's p_at, atmospheric pressure; not in the table).

    Elastic ``G0`` (-), ``nu``; critical state ``M`` (compression), ``c`` = M_e/M_c,
    ``lam_c``, ``e_c0``, ``xi``; yield ``m``; plastic modulus ``h0``, ``c_h``, ``n_b``;
    dilatancy ``A0``, ``n_d``; fabric-dilatancy ``z_max``, ``c_z``; ``p_a`` (Pa).
    Additions: ``p_min`` (Pa) -- an increment whose mean stress falls to p_min returns
    status LIQUEFIED (6), never NaN; ``k_F`` (noncoaxial flow term, 0 = coaxial) and
    ``c_F`` (rate of the fabric evolution, per unit plastic multiplier). Numerical:
    ``stol`` relative error of stress and alpha per substep, ``utol`` error of r - alpha
    relative to the cone radius, ``ftol`` yield tolerance (stress-ratio units),
    ``max_substeps``; ``tangent`` -- ``"continuum"`` (the elastoplastic tangent at the
    end state, the small-increment limit) or ``"algorithmic"`` (d sigma_{n+1}/d Delta eps
    of the update itself by forward differences: 7 integrations per point instead of 1,
    quadratic convergence of an FE Newton; docs/sand.md).
    ``integrator``: ``"explicit"`` (default, the reference) or ``"cutting_plane"`` (the
    return of Ortiz & Simo 1986, ~10x faster at 1e-4 increments, first order; docs/sand.md)
    with ``cp_maxit`` (corrections per return, [1, 1000]), ``cp_max_split`` (the
    increment is split into up to 2^cp_max_split equal parts where a return fails,
    [0, 20]), ``cp_tol`` (|f| in stress-ratio units), ``cp_midpoint`` (midpoint
    predictor, second order on proportional paths), ``cp_etol`` (its local error estimate,
    relative to the trial stress, above which the increment is split), ``cp_line``
    (below this fraction of the cone radius a correction goes to the exact root of f on
    its line, [0, 1]) and ``cp_dp`` (a return whose plastic stress change exceeds cp_dp of
    the trial stress, or whose alpha moves by more than cp_dp, is split).

    Three extensions, all off by default (the paper's model): ``n_e`` -- the exponent of
    the elastic moduli, G ∝ (p/p_a)^n_e, [0, 1); the paper's 1/2 is that of sands, a packing
    of linear contact springs (the DEM's) has 0.05–0.2, which decides its undrained
    response (docs/heldout.md); ``c_nb`` -- the ratio of n_b in triaxial extension to its
    value in compression, n_b(theta) = n_b ((1 + c_nb) + (1 - c_nb) cos 3theta)/2, (0, 2]:
    the peak's Lode dependence differs from the critical state's where c_nb != 1 (the
    paper has 1); at psi = 0 it has no effect, so the critical state stays unique;
    ``n_p`` -- the dilatancy's own pressure dependence, A_d = A0 (1 + <z:n>)(p/p_a)^-n_p,
    [-1, 1] (the paper has 0): the dense DEM's drained dilatancy falls with p at the same
    psi (docs/heldout.md).

    Two more of the elasticity, measured on the DEM by stiffness probes
    (docs/heldout.md): ``e_g`` -- the constant of Hardin's void-ratio function
    (e_g - e)^2/(1 + e) in G and K, (0, 10] and above every void ratio the point reaches
    (the paper's 2.97 is Hardin's for angular sands); ``c_k`` -- the moduli divided by
    1 + c_k eta^2, eta = q/p, [0, 10] (the paper has 0): a granular packing loses contacts
    normal to the minor stress and softens under a deviatoric stress, at constant void
    ratio too.
    """
    G0: float = 125.0
    nu: float = 0.05
    M: float = 1.25
    c: float = 0.712
    lam_c: float = 0.019
    e_c0: float = 0.934
    xi: float = 0.7
    m: float = 0.01
    h0: float = 7.05
    c_h: float = 0.968
    n_b: float = 1.1
    A0: float = 0.704
    n_d: float = 3.5
    z_max: float = 4.0
    c_z: float = 600.0
    p_a: float = P_ATM
    p_min: float = 100.0
    k_F: float = 0.0
    c_F: float = 0.0
    stol: float = 1e-4
    ftol: float = 1e-9
    max_substeps: int = 100000
    utol: float = 1e-2
    tangent: str = "continuum"
    integrator: str = "explicit"
    cp_maxit: int = 25
    cp_max_split: int = 10
    cp_tol: float = 1e-10
    cp_midpoint: bool = True
    cp_etol: float = 0.02
    cp_line: float = 0.5
    cp_dp: float = 0.5
    n_e: float = 0.5
    c_nb: float = 1.0
    n_p: float = 0.0
    e_g: float = 2.97
    c_k: float = 0.0

    nstatv = NSTATV_SAND
    statev_names = STATEV_NAMES_SAND
    e_index = SK.T_E
    # dyadic substeps and the stability bound make the update smooth in the increment, so
    # the driver's Newton reaches the Cam-clay tolerance (docs/sand.md)
    driver_rtol = 1e-10
    driver_broyden = True

    def __post_init__(self):
        check_range("G0", self.G0, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("nu", self.nu, -1.0, 0.5, lo_open=True, hi_open=True)
        check_range("M", self.M, 0.0, 3.0, lo_open=True, hi_open=True)
        # the section of g(theta, c) is convex only for c >= 7/9; Toyoura's published
        # c = 0.712 is below that, so (0, 1] is accepted
        check_range("c", self.c, 0.0, 1.0, lo_open=True, hi_open=False)
        check_range("lam_c", self.lam_c, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("e_c0", self.e_c0, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("xi", self.xi, 0.0, 1.0, lo_open=True, hi_open=False)
        check_range("m", self.m, 0.0, math.inf, lo_open=True, hi_open=True)
        if not self.m < self.c * self.M:
            raise ValueError(f"m = {self.m!r} must be < c M = {self.c * self.M!r} "
                             "(allowed range (0, c M))")
        check_range("n_e", self.n_e, 0.0, 1.0, lo_open=False, hi_open=True)
        check_range("c_nb", self.c_nb, 0.0, 2.0, lo_open=True, hi_open=False)
        check_range("n_p", self.n_p, -1.0, 1.0, lo_open=False, hi_open=False)
        check_range("e_g", self.e_g, 0.0, 10.0, lo_open=True, hi_open=False)
        check_range("c_k", self.c_k, 0.0, 10.0, lo_open=False, hi_open=False)
        check_range("h0", self.h0, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("c_h", self.c_h, 0.0, math.inf, lo_open=False, hi_open=True)
        check_range("n_b", self.n_b, 0.0, math.inf, lo_open=False, hi_open=True)
        check_range("A0", self.A0, 0.0, math.inf, lo_open=False, hi_open=True)
        check_range("n_d", self.n_d, 0.0, math.inf, lo_open=False, hi_open=True)
        check_range("z_max", self.z_max, 0.0, math.inf, lo_open=False, hi_open=True)
        check_range("c_z", self.c_z, 0.0, math.inf, lo_open=False, hi_open=True)
        check_range("p_a", self.p_a, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("p_min", self.p_min, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("k_F", self.k_F, -math.inf, math.inf, lo_open=True, hi_open=True)
        check_range("c_F", self.c_F, 0.0, math.inf, lo_open=False, hi_open=True)
        check_range("stol", self.stol, 0.0, 1e-1, lo_open=True, hi_open=True)
        check_range("ftol", self.ftol, 0.0, 1e-3, lo_open=True, hi_open=True)
        check_range("utol", self.utol, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range("max_substeps", self.max_substeps, 0.0, math.inf, lo_open=True,
                    hi_open=True)
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got "
                             f"{self.integrator!r}")
        for name, v, lo, hi in (("cp_maxit", self.cp_maxit, 1, 1000),
                                ("cp_max_split", self.cp_max_split, 0, 20)):
            if not (isinstance(v, (int, np.integer)) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} must be an integer in [{lo}, {hi}]")
        check_range("cp_tol", self.cp_tol, 0.0, 1e-4, lo_open=True, hi_open=True)
        check_range("cp_etol", self.cp_etol, 0.0, math.inf, lo_open=True, hi_open=True)
        check_range("cp_line", self.cp_line, 0.0, 1.0, lo_open=False, hi_open=False)
        check_range("cp_dp", self.cp_dp, 0.0, math.inf, lo_open=True, hi_open=True)
        if self.tangent not in ("continuum", "algorithmic"):
            raise ValueError(f"tangent must be 'continuum' or 'algorithmic', got "
                             f"{self.tangent!r}")

    # ------------------------------------------------------------------ kernels
    @property
    def props(self) -> np.ndarray:
        """The float64 props array of the kernels (layout ``_sand_kernels.Q_*``)."""
        p = np.zeros(SK.NQ)
        for k, v in ((SK.Q_G0, self.G0), (SK.Q_NU, self.nu), (SK.Q_M, self.M),
                     (SK.Q_C, self.c), (SK.Q_LAMC, self.lam_c), (SK.Q_EC0, self.e_c0),
                     (SK.Q_XI, self.xi), (SK.Q_MCONE, self.m), (SK.Q_H0, self.h0),
                     (SK.Q_CH, self.c_h), (SK.Q_NB, self.n_b), (SK.Q_A0, self.A0),
                     (SK.Q_ND, self.n_d), (SK.Q_ZMAX, self.z_max), (SK.Q_CZ, self.c_z),
                     (SK.Q_PA, self.p_a), (SK.Q_PMIN, self.p_min), (SK.Q_KF, self.k_F),
                     (SK.Q_CF, self.c_F), (SK.Q_STOL, self.stol), (SK.Q_FTOL, self.ftol),
                     (SK.Q_MAXSTEPS, self.max_substeps), (SK.Q_UTOL, self.utol),
                     (SK.Q_TANG, SK.TANGENT_ALGORITHMIC if self.tangent == "algorithmic"
                      else SK.TANGENT_CONTINUUM),
                     (SK.Q_INTEG, SK.INTEG_CUTTING_PLANE if self.integrator == "cutting_plane"
                      else SK.INTEG_EXPLICIT),
                     (SK.Q_CPIT, self.cp_maxit), (SK.Q_CPSPLIT, self.cp_max_split),
                     (SK.Q_CPTOL, self.cp_tol), (SK.Q_CPMID, float(bool(self.cp_midpoint))),
                     (SK.Q_CPETOL, self.cp_etol), (SK.Q_CPLINE, self.cp_line),
                     (SK.Q_CPDP, self.cp_dp), (SK.Q_NE, self.n_e),
                     (SK.Q_CNB, self.c_nb), (SK.Q_NP, self.n_p), (SK.Q_EG, self.e_g),
                     (SK.Q_CK, self.c_k)):
            p[k] = v
        return p

    def batch_kernel(self, integrator=None, n=None):
        """(kernel, props) for :func:`constitutive.model.update_batch` of ``n`` points
        (None: many; fewer than ``_kernels.PARALLEL_MIN_POINTS``: a serial kernel):
        ``integrator`` "explicit" (substepping) or "cutting_plane"; None is the model's
        ``integrator``."""
        if integrator not in (None,) + INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS} (or None) for the "
                             f"sand model, got {integrator!r}")
        pr = self.props
        if integrator is not None:
            pr[SK.Q_INTEG] = (SK.INTEG_CUTTING_PLANE if integrator == "cutting_plane"
                              else SK.INTEG_EXPLICIT)
        return SK.sand_kernel(pr, n), pr

    def check_statev(self, statev):
        sv = np.atleast_2d(statev)
        if np.any(sv[:, SK.T_E] <= 0):
            raise ValueError("statev e (index 0, void ratio) must be > 0 (allowed range "
                             "(0, inf))")

    @property
    def csl(self) -> PowerCSL:
        """The critical-state line of the model."""
        return PowerCSL(self.e_c0, self.lam_c, self.xi, self.p_a)

    def psi(self, e, p):
        """State parameter psi = e - e_c(p) (p in Pa)."""
        return self.csl.psi(e, p)

    # ------------------------------------------------------------------ states
    def initial_state(self, p0: float, e0: float, q0: float = 0.0, stress=None,
                      F0: float = 0.0):
        """(stress, statev) at mean stress ``p0`` (Pa), deviator ``q0`` (axial, axis 3,
        triaxial compression; or a full soil-convention Voigt ``stress``) and void ratio
        ``e0``: alpha = alpha_in = r (the cone centred on the stress ratio), z = 0, and
        the fabric F = F0 r/||r|| -- the fabric a sample consolidated along its present
        stress ratio (e.g. K0) would carry; 0 for an isotropic stress."""
        sig, p = initial_stress(p0, e0, q0, stress, self.p_min)
        if not e0 < self.e_g:
            raise ValueError(f"e0 = {e0!r} must be below e_g = {self.e_g!r}, the constant of "
                             "the elastic void-ratio function (allowed e0 in (0, e_g))")
        r = sig.copy()
        r[:3] -= p
        r /= p
        sv = np.zeros(NSTATV_SAND)
        sv[SK.T_E] = e0
        sv[SK.T_ALPHA:SK.T_ALPHA + 6] = r
        sv[SK.T_AIN:SK.T_AIN + 6] = r
        nr = np.sqrt(np.sum(r[:3] ** 2) + 2 * np.sum(r[3:] ** 2))
        if nr > 0:
            F0 = check_range("F0", F0, -math.inf, math.inf, lo_open=True, hi_open=True)
            sv[SK.T_F:SK.T_F + 6] = F0 * r / nr
        return sig, sv

    def yield_value(self, stress, statev) -> np.ndarray:
        """f/p = ||r - alpha|| - sqrt(2/3) m of soil-convention stresses (0 on the cone)."""
        return batch_yield(SK.sand_yield_batch, stress, statev, self.props)


def noncoaxiality(result, i: int = 0, j: int = 2):
    """Direction angles (degrees) of a driven path in the x_i-x_j plane (defaults: x-z of
    simple shear 13, angles from the x_j (vertical) axis), per increment (n - 1 values):
    alpha of the principal stress (seed 003 eq. 6, tan 2 alpha = 2 s_ij/(s_jj - s_ii),
    at the increment's mean stress), beta of the plastic strain increment (eq. 7, from the
    statev ``eps_p_*``, tan 2 beta = d gamma^p_ij/(d eps^p_jj - d eps^p_ii)), and
    alpha - beta (eq. 8). Soil convention for both, so alpha - beta < 0 means the stress
    direction lags the plastic strain-rate direction. ``result``: a DriverResult of a
    DafaliasManzari run. Returns (alpha, beta, alpha - beta)."""
    S = result.stress
    a = 0.5 * np.degrees(np.arctan2(2 * S[:, i, j], S[:, j, j] - S[:, i, i]))
    dep = np.diff(result.statev[:, SK.T_EPS_P:SK.T_EPS_P + 6], axis=0)
    k = {(0, 1): 3, (0, 2): 4, (1, 2): 5}[(min(i, j), max(i, j))]
    b = 0.5 * np.degrees(np.arctan2(dep[:, k], dep[:, j] - dep[:, i]))
    am = 0.5 * (a[1:] + a[:-1])
    return am, b, am - b


@dataclass
class CyclicResult:
    """Record of :func:`undrained_cyclic_triaxial`, one row per accepted increment:
    ``p``, ``q`` (Pa, soil convention, q = sigma_33 - sigma_11), ``eps_a`` (axial strain,
    compression positive), ``cycle`` (0-based index of the cycle the row belongs to),
    final ``stress``/``statev``; ``cycles_to_liquefaction`` -- the first cycle in which
    p fell below ``ru_limit`` p0 (initial liquefaction, excess pore pressure ratio
    r_u = 1 - p/p0 >= 1 - ru_limit), None if it never did; ``stopped``: why the run ended
    (``"completed"``, ``"flow"`` -- the amplitude q could no longer be held, the strain
    ran away: flow liquefaction -- or ``"status N"``, a kernel status such as
    LIQUEFIED = 6)."""
    p: np.ndarray
    q: np.ndarray
    eps_a: np.ndarray
    cycle: np.ndarray
    stress: np.ndarray
    statev: np.ndarray
    cycles_to_liquefaction: int | None
    stopped: str


def _q_axial(sig):
    """The signed deviator of the cyclic test (axis 3): sigma_33 - sigma_11 on its
    axisymmetric states (``conventions.signed_q``)."""
    return float(signed_q(stress_to_tensor(sig), axis=3))


def undrained_cyclic_triaxial(model, stress, statev, q_amp: float, n_cycles: int = 20,
                              steps_per_quarter: int = 20, ru_limit: float = 0.05,
                              max_dstrain: float = 1e-2, qtol: float = 1e-6):
    """Stress-controlled undrained cyclic triaxial test: q cycles 0 -> +q_amp -> -q_amp
    -> 0 at constant volume (eps_11 = eps_22 = -eps_33/2, soil convention, axis 3 axial).
    Each load step solves for the axial strain increment that reaches the target q with a
    Newton iteration on the model's tangent (dq/d eps_a along the undrained direction),
    as a stress-controlled cyclic triaxial apparatus would. Dense sand shows cyclic
    mobility (p passes near 0 at every load reversal and recovers by dilation); loose
    sand flows: the target q cannot be reached within ``max_dstrain`` per step and the run
    ends with ``stopped="flow"``. The kernels never return NaN here: a failed update
    ends the run with its status.

    ``q_amp`` (Pa, > 0); ``stress``/``statev`` soil convention (e.g. from
    ``model.initial_state``); ``ru_limit`` in (0, 1); ``max_dstrain`` the largest axial
    strain increment of one load step (0, 0.1]; ``qtol`` the q tolerance relative to p0."""
    from .model import update
    check_range("q_amp", q_amp, 0.0, math.inf, lo_open=True, hi_open=True)
    check_range("ru_limit", ru_limit, 0.0, 1.0, lo_open=True, hi_open=True)
    check_range("max_dstrain", max_dstrain, 0.0, 0.1, lo_open=True, hi_open=False)
    check_range("qtol", qtol, 0.0, 1e-2, lo_open=True, hi_open=True)
    for name, v in (("n_cycles", n_cycles), ("steps_per_quarter", steps_per_quarter)):
        if not (isinstance(v, (int, np.integer)) and v >= 1):
            raise ValueError(f"{name} = {v!r} must be an integer >= 1 (allowed range [1, inf))")
    sig = np.array(stress, float)
    sv = np.array(statev, float)
    if sig.shape != (6,) or sv.shape != (model.nstatv,):
        raise ValueError(f"stress must have shape (6,) and statev ({model.nstatv},) (one "
                         f"point, soil convention), got {sig.shape} and {sv.shape}")
    model.check_statev(sv)
    p0 = sig[:3].mean()
    u = np.array([-0.5, -0.5, 1.0, 0.0, 0.0, 0.0])
    rows = [(p0, _q_axial(sig), 0.0, 0)]
    eps_a = 0.0
    liq = None
    stopped = "completed"
    n = int(steps_per_quarter)
    legs = (np.linspace(0, 1, n + 1)[1:], np.linspace(1, -1, 2 * n + 1)[1:],
            np.linspace(-1, 0, n + 1)[1:])
    for cyc in range(int(n_cycles)):
        for leg in legs:
            for qt in q_amp * leg:
                x = 0.0
                ok = False
                for _ in range(40):
                    s, v, D, st = update(sig, sv, x * u, model, convention="soil",
                                         check=False)
                    if st != K.OK:
                        stopped = f"status {st}"
                        break
                    r = (s[2] - s[0]) - qt
                    if abs(r) <= qtol * p0:
                        ok = True
                        break
                    # a vanishing or negative slope (the peak of a flowing sample): step
                    # by the strain cap in the direction of the target instead
                    dq = (D[2] - D[0]) @ u
                    x_new = x - r / dq if dq > 1e-6 * p0 else x - np.sign(r) * max_dstrain
                    x = float(np.clip(x_new, -max_dstrain, max_dstrain))
                if not ok:
                    if stopped == "completed":
                        stopped = "flow"
                    break
                sig, sv = s, v
                eps_a += x
                rows.append((invariants(sig)[0], _q_axial(sig), eps_a, cyc))
                if liq is None and sig[:3].mean() < ru_limit * p0:
                    liq = cyc
            if stopped != "completed":
                break
        if stopped != "completed":
            break
    a = np.array(rows)
    return CyclicResult(a[:, 0], a[:, 1], a[:, 2], a[:, 3].astype(int), sig, sv, liq, stopped)


TOYOURA = DafaliasManzari()
"""Dafalias & Manzari (2004) Table 1, Toyoura sand, p_a = 101.325 kPa."""

LIQUEFIED = K.LIQUEFIED
