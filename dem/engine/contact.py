"""Contact laws, composed of a normal part, a tangential part and an optional rolling part.

The Python side is a set of frozen dataclasses (``LinearNormal``, ``HertzNormal``,
``CoulombTangential``, ``MindlinTangential``, ``RollingResistance``) assembled into a
``ContactLaw``; ``ContactLaw.to_array()`` packs it into the flat float64 vector the Numba
kernel reads (indices ``LAW_*``); ``pair_loops`` gives the pair loops compiled for one kind
of law.

Sign conventions (kernel level)
-------------------------------
``n`` is the unit vector from particle i to particle j, ``delta = r_i + r_j - |l| > 0`` the
overlap. The returned force ``F`` is the force that i exerts on j; i feels ``-F``.
The normal force is not clipped at zero: a viscous dashpot may pull briefly at the end of an
impact, which is what the classical restitution formula e = exp(-ζπ/√(1-ζ²)) assumes. The
Coulomb cap uses the elastic part of the normal force, clipped at zero.

Units: SI throughout. In 2D (disks of unit thickness) forces are N per metre of thickness and
stiffnesses N/m per metre of thickness.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numba import njit, uint64

from .layout import (LAW_HERTZ, LAW_KN, LAW_KN_PER_R, LAW_KS, LAW_KS_PER_R, LAW_ESTAR, LAW_GSTAR,
                     LAW_MU, LAW_ZETA_N, LAW_ZETA_T, LAW_MU_R, LAW_KR, LAW_SIZE, G_RI, G_RJ,
                     G_MSTAR)




def _check(name, value, lo, hi, lo_open=False, hi_open=True, unit=""):
    bad = (not np.isfinite(value)) or (value <= lo if lo_open else value < lo) or \
        (value >= hi if hi_open else value > hi)
    if bad:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        hi_s = "inf" if hi == math.inf else f"{hi:g}"
        raise ValueError(f"{name} must be in {lb}{lo:g}, {hi_s}{rb}{unit}, got {value!r}")


@dataclass(frozen=True)
class LinearNormal:
    """Linear normal spring, kn in N/m, or kn = modulus·r_eff (r_eff = 2 r_i r_j/(r_i + r_j)).

    ``damping`` is the viscous dashpot as a ratio of critical damping of the two-particle
    system, c = 2 ζ √(m* kn) with m* = m_i m_j/(m_i + m_j).
    """
    kn: float | None = 1e5
    modulus: float | None = None
    damping: float = 0.0

    def __post_init__(self):
        if (self.kn is None) == (self.modulus is None):
            raise ValueError("LinearNormal: give exactly one of kn (N/m) or modulus (Pa)")
        if self.kn is not None:
            _check("kn", self.kn, 0.0, math.inf, lo_open=True, unit=" N/m")
        if self.modulus is not None:
            _check("modulus", self.modulus, 0.0, math.inf, lo_open=True, unit=" Pa")
        _check("normal damping ratio", self.damping, 0.0, 1.0)


@dataclass(frozen=True)
class HertzNormal:
    """Hertz normal contact of identical elastic spheres: fn = 4/3 E* √R* δ^{3/2}.

    E* = E / (2 (1 − ν²)) for two bodies of the same material. ``damping`` as for
    LinearNormal, with the tangent stiffness 2 E* √(R* δ).
    """
    youngs_modulus: float = 70e9
    poisson: float = 0.25
    damping: float = 0.0

    def __post_init__(self):
        _check("youngs_modulus", self.youngs_modulus, 0.0, math.inf, lo_open=True, unit=" Pa")
        _check("poisson", self.poisson, -1.0, 0.5, lo_open=True)
        _check("normal damping ratio", self.damping, 0.0, 1.0)

    @property
    def e_star(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 - self.poisson ** 2))

    @property
    def g_star(self) -> float:
        g = self.youngs_modulus / (2.0 * (1.0 + self.poisson))
        return g / (2.0 * (2.0 - self.poisson))


@dataclass(frozen=True)
class CoulombTangential:
    """Incremental linear tangential spring with a Coulomb slider.

    Give ``ks`` in N/m, or ``ks_over_kn`` (default 0.75; with a modulus-based normal spring
    this scales with r_eff too). ``damping``: tangential dashpot, ratio of critical (c = 2ζ√(m* ks)).
    """
    mu: float = 0.5
    ks: float | None = None
    ks_over_kn: float | None = None
    damping: float = 0.0

    def __post_init__(self):
        _check("friction mu", self.mu, 0.0, math.inf)
        if self.ks is not None and self.ks_over_kn is not None:
            raise ValueError("CoulombTangential: give one of ks (N/m) or ks_over_kn, not both")
        if self.ks is None and self.ks_over_kn is None:
            object.__setattr__(self, "ks_over_kn", 0.75)
        if self.ks is not None:
            _check("ks", self.ks, 0.0, math.inf, lo_open=True, unit=" N/m")
        if self.ks_over_kn is not None:
            _check("ks_over_kn", self.ks_over_kn, 0.0, math.inf, lo_open=True)
        _check("tangential damping ratio", self.damping, 0.0, 1.0)


@dataclass(frozen=True)
class MindlinTangential:
    """Mindlin no-slip tangential stiffness ks = 8 G* √(R* δ), incremental, Coulomb capped."""
    mu: float = 0.5
    damping: float = 0.0

    def __post_init__(self):
        _check("friction mu", self.mu, 0.0, math.inf)
        _check("tangential damping ratio", self.damping, 0.0, 1.0)


@dataclass(frozen=True)
class RollingResistance:
    """Elastic–perfectly-plastic rolling resistance.

    Rolling stiffness kr = stiffness_factor · ks · R*², moment capped at mu_r · fn · R*
    (R* = r_i r_j/(r_i + r_j)). Twisting is not resisted.
    """
    mu_r: float = 0.1
    stiffness_factor: float = 1.0

    def __post_init__(self):
        _check("rolling resistance mu_r", self.mu_r, 0.0, math.inf)
        _check("rolling stiffness_factor", self.stiffness_factor, 0.0, math.inf, lo_open=True)


@dataclass(frozen=True)
class ContactLaw:
    """A contact law composed of a normal, a tangential and an optional rolling part."""
    normal: LinearNormal | HertzNormal = field(default_factory=LinearNormal)
    tangential: CoulombTangential | MindlinTangential = field(default_factory=CoulombTangential)
    rolling: RollingResistance | None = None

    def __post_init__(self):
        hertz = isinstance(self.normal, HertzNormal)
        if hertz != isinstance(self.tangential, MindlinTangential):
            raise ValueError("Hertz normal contact pairs with MindlinTangential, "
                             "LinearNormal with CoulombTangential")

    @property
    def mu(self) -> float:
        return self.tangential.mu

    def with_friction(self, mu: float) -> "ContactLaw":
        from dataclasses import replace
        return replace(self, tangential=replace(self.tangential, mu=mu))

    def to_dict(self) -> dict:
        """Plain-data form (JSON-able) that ``from_dict`` turns back into the same law."""
        from dataclasses import asdict
        return {part: None if getattr(self, part) is None else
                {"type": type(getattr(self, part)).__name__, **asdict(getattr(self, part))}
                for part in ("normal", "tangential", "rolling")}

    @classmethod
    def from_dict(cls, d: dict) -> "ContactLaw":
        types = {c.__name__: c for c in (LinearNormal, HertzNormal, CoulombTangential,
                                         MindlinTangential, RollingResistance)}
        parts = {}
        for part, spec in d.items():
            if spec is None:
                parts[part] = None
                continue
            spec = dict(spec)
            parts[part] = types[spec.pop("type")](**spec)
        return cls(**parts)

    def to_array(self) -> np.ndarray:
        a = np.zeros(LAW_SIZE)
        nrm, tan = self.normal, self.tangential
        if isinstance(nrm, HertzNormal):
            a[LAW_HERTZ] = 1.0
            a[LAW_ESTAR] = nrm.e_star
            a[LAW_GSTAR] = nrm.g_star
        else:
            if nrm.kn is not None:
                a[LAW_KN] = nrm.kn
            else:
                a[LAW_KN_PER_R] = nrm.modulus
            if tan.ks is not None:
                a[LAW_KS] = tan.ks
            else:
                a[LAW_KS] = a[LAW_KN] * tan.ks_over_kn
                a[LAW_KS_PER_R] = a[LAW_KN_PER_R] * tan.ks_over_kn
        a[LAW_MU] = tan.mu
        a[LAW_ZETA_N] = nrm.damping
        a[LAW_ZETA_T] = tan.damping
        if self.rolling is not None:
            a[LAW_MU_R] = self.rolling.mu_r
            a[LAW_KR] = self.rolling.stiffness_factor
        return a

    def max_stiffness(self, r_max: float, overlap_fraction: float = 0.01) -> tuple[float, float]:
        """Largest normal and tangential stiffness (N/m) expected, for the critical time step.

        For Hertz–Mindlin the stiffness grows with overlap: it is evaluated at an overlap of
        ``overlap_fraction`` of the largest radius (1 % by default, far beyond a quasi-static
        packing's typical 0.1 %).
        """
        lp = self.to_array()
        kind = law_kind(lp)[0]
        # the kernels' own spring laws, for two spheres of the largest radius
        kn, ks, _, _, _ = _stiffness(kind == 2, kind == 1, *_law_constants(lp), r_max, r_max,
                                     2.0 * r_max, overlap_fraction * r_max)
        return float(kn), float(ks)


# Per-pair data is structure-of-arrays (row = quantity, column = pair) so that the force
# loop vectorises; the rows are named in ``layout``.


@njit(cache=True, error_model="numpy", inline="always")
def _stiffness(hertz, per_radius, kn0, knr, ks0, ksr, inv_ks0, estar, gstar, ri, rj, rsum, delta):
    """Normal and tangential stiffness (N/m), 1/ks, elastic normal force fne (N) and the
    normal spring's stored energy (J) at overlap ``delta`` (m): the one home of the
    normal and tangential spring laws, shared by the force and rolling loops."""
    if hertz:
        sq = math.sqrt(ri * rj / rsum * delta)
        kn = 2.0 * estar * sq
        ks = 8.0 * gstar * sq
        inv_ks = 1.0 / max(ks, 1e-300)
        fne = (2.0 / 3.0) * kn * delta
        e_n = 0.4 * fne * delta
    elif per_radius:
        reff = 2.0 * ri * rj / rsum
        kn = kn0 + knr * reff
        ks = ks0 + ksr * reff
        inv_ks = 1.0 / ks
        fne = kn * delta
        e_n = 0.5 * fne * delta
    else:
        kn = kn0
        ks = ks0
        inv_ks = inv_ks0
        fne = kn * delta
        e_n = 0.5 * fne * delta
    return kn, ks, inv_ks, fne, e_n


@njit(cache=True, inline="always")
def _law_constants(lp):
    """The packed law's constants that ``_stiffness`` takes (loop-invariant)."""
    kn0, knr, ks0, ksr = lp[LAW_KN], lp[LAW_KN_PER_R], lp[LAW_KS], lp[LAW_KS_PER_R]
    inv_ks0 = 1.0 / ks0 if ks0 > 0.0 else 0.0
    return kn0, knr, ks0, ksr, inv_ks0, lp[LAW_ESTAR], lp[LAW_GSTAR]


# ---- one compilation of the pair loops per kind of law ----------------------------------
# The law's switches are compile-time constants of each compilation (globals rebound by
# ``threads.renamed``; Numba freezes globals): LLVM does not unswitch run-time switches in a
# loop this long, so the vector code would compute every law's square roots and divisions
# for every pair, and the divider is what the loop waits on.
LAW_KINDS = ("linear", "linear_per_radius", "hertz_mindlin")
_HERTZ = False
_PER_RADIUS = False
_DAMPED = False
_FRICTION = True


def law_kind(lp) -> tuple[int, bool, bool]:
    """(index into ``LAW_KINDS``, dashpots on, frictional) of a packed law
    (``ContactLaw.to_array()``). Frictional: μ > 0 or rolling resistance μ_r > 0; a law with
    neither carries no tangential force or moment, and its loops skip them (see
    ``_contact_forces``)."""
    if len(lp) != LAW_SIZE:
        raise ValueError(f"lp must be a packed ContactLaw of {LAW_SIZE} numbers, got {len(lp)}")
    if lp[LAW_HERTZ] > 0.0:
        kind = 2
    else:
        kind = 1 if (lp[LAW_KN_PER_R] != 0.0 or lp[LAW_KS_PER_R] != 0.0) else 0
    return (kind, bool(lp[LAW_ZETA_N] > 0.0 or lp[LAW_ZETA_T] > 0.0),
            bool(lp[LAW_MU] > 0.0 or lp[LAW_MU_R] > 0.0))


# ``reassoc`` lets LLVM vectorise the chunk sums (it may regroup them, and other sums of the
# loop body, in a fixed order chosen at compile time): results stay bit-identical from run to
# run and for any number of threads, and differ from strict left-to-right evaluation by
# round-off only; ``contract`` lets it fuse multiplications and additions into FMAs. The
# sums are fused into the force loop to spare writing seven per-pair rows and reading them
# back in a second loop (figures: docs/performance.md, DEM throughput log).
def _contact_forces(lp, dt, p0, p1, g, hs, o, out):
    """Forces of pairs p0..p1−1 and their chunk sums, branch-free so that LLVM vectorises
    the loop; compiled once per kind of law (``pair_loops``), and ``lp`` must be of that kind.

    lp: the packed law as a tuple (``tuple(law.to_array())``); g: chunk scratch (column
    p − p0, rows ``G_*``) with the branch vector l = x_j − x_i (m), the relative velocity
    v_j − v_i including the affine part L·l (m/s), the angular velocities of i and j
    (rad/s), the radii (m) and, with dashpots, m* (kg); hs: history (shear force on j,
    rolling moment on j, viscous force on j of the previous step), updated in place; o:
    force on j, torques on i and j. Pairs not in contact get all outputs and history zero.

    out (``NACC`` slots) receives the chunk's sums: out[0:9] = Σ f ⊗ l (row major, f the
    force on j), then the stored elastic energy, the frictional and viscous dissipation of
    this step, the number of contacts, Σ elastic normal force, Σ kn l_a⁴/|l|² for a = x,
    y, z (the packing's axial contact stiffness times V) and the number of sliding contacts.

    A frictionless law (``_FRICTION`` False: μ = 0 and no rolling resistance) has no
    tangential force: its loop skips the spins, the tangential spring, its cap and dashpot
    and the torques (a Coulomb cap of zero gives exactly this: every tangential trial force
    slides to nothing) and keeps the shear history at zero.
    """
    hertz, per_radius, damped, frictional = _HERTZ, _PER_RADIUS, _DAMPED, _FRICTION
    kn0, knr, ks0, ksr, inv_ks0, estar, gstar = _law_constants(lp)
    mu = lp[LAW_MU]
    zeta_n, zeta_t = lp[LAW_ZETA_N], lp[LAW_ZETA_T]
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = 0.0
    eel = dfr = dvi = ncon = sfc = k0 = k1 = k2 = nslip = 0.0
    # an unsigned index spares Numba's negative-index wraparound, which blocks vectorising
    for q in range(p1 - p0):
        p = uint64(p0) + uint64(q)
        ri = g[G_RI, q]
        rj = g[G_RJ, q]
        lx = g[0, q]
        ly = g[1, q]
        lz = g[2, q]
        rsum = ri + rj
        d2 = lx * lx + ly * ly + lz * lz
        c = 1.0 if d2 < rsum * rsum else 0.0
        d = math.sqrt(d2)
        inv = 1.0 / d
        nx = lx * inv
        ny = ly * inv
        nz = lz * inv
        delta = max(rsum - d, 0.0)
        ai = ri - 0.5 * delta
        aj = rj - 0.5 * delta
        wix = wiy = wiz = wjx = wjy = wjz = 0.0
        if frictional:
            wix = g[6, q]
            wiy = g[7, q]
            wiz = g[8, q]
            wjx = g[9, q]
            wjy = g[10, q]
            wjz = g[11, q]
            # relative velocity of j with respect to i at the contact point
            sx = ai * wix + aj * wjx
            sy = ai * wiy + aj * wjy
            sz = ai * wiz + aj * wjz
            vx = g[3, q] - (sy * nz - sz * ny)
            vy = g[4, q] - (sz * nx - sx * nz)
            vz = g[5, q] - (sx * ny - sy * nx)
        else:
            # the spins add nothing along the normal
            vx = g[3, q]
            vy = g[4, q]
            vz = g[5, q]
        vn = vx * nx + vy * ny + vz * nz
        vtx = vx - vn * nx
        vty = vy - vn * ny
        vtz = vz - vn * nz
        kn, ks, inv_ks, fne, e_n = _stiffness(hertz, per_radius, kn0, knr, ks0, ksr, inv_ks0,
                                              estar, gstar, ri, rj, rsum, delta)
        cn = 0.0
        ct0 = 0.0
        if damped:
            mstar = g[G_MSTAR, q]
            cn = 2.0 * zeta_n * math.sqrt(mstar * kn)
            if frictional:
                ct0 = 2.0 * zeta_t * math.sqrt(mstar * ks)

        if frictional:
            # carry the stored shear force into the current tangent plane keeping its
            # magnitude, spin it with the pair about the normal, then add the increment
            fsx = hs[0, p]
            fsy = hs[1, p]
            fsz = hs[2, p]
            old2 = fsx * fsx + fsy * fsy + fsz * fsz
            fdn = fsx * nx + fsy * ny + fsz * nz
            fsx -= fdn * nx
            fsy -= fdn * ny
            fsz -= fdn * nz
            new2 = fsx * fsx + fsy * fsy + fsz * fsz
            sc = math.sqrt(old2 / max(new2, 1e-300))
            tw = 0.5 * dt * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
            cx = ny * fsz - nz * fsy
            cy = nz * fsx - nx * fsz
            cz = nx * fsy - ny * fsx
            f0x = sc * (fsx + tw * cx)
            f0y = sc * (fsy + tw * cy)
            f0z = sc * (fsz + tw * cz)
            tx = f0x - ks * vtx * dt
            ty = f0y - ks * vty * dt
            tz = f0z - ks * vtz * dt
            # Coulomb cap on the elastic normal force; a sliding contact has no shear dashpot
            fmax = mu * fne
            fs2 = tx * tx + ty * ty + tz * tz
            slide = fs2 > fmax * fmax
            cap = fmax / math.sqrt(fs2) if slide else 1.0
            fsx = tx * cap * c
            fsy = ty * cap * c
            fsz = tz * cap * c
            # slip dissipation, exact for the incremental spring over the step:
            # (trial − final)·(old + final) / (2 ks)
            dfric = ((tx - fsx) * (f0x + fsx) + (ty - fsy) * (f0y + fsy)
                     + (tz - fsz) * (f0z + fsz)) * 0.5 * inv_ks
            e_t = 0.5 * (fsx * fsx + fsy * fsy + fsz * fsz) * inv_ks
            hs[0, p] = fsx
            hs[1, p] = fsy
            hs[2, p] = fsz
        else:
            fsx = fsy = fsz = 0.0
            slide = True
            dfric = e_t = 0.0
            hs[0, p] = 0.0
            hs[1, p] = 0.0
            hs[2, p] = 0.0
        fn = fne * c
        ftx = fsx
        fty = fsy
        ftz = fsz
        dvisc = 0.0
        if damped:
            # viscous force on j; its dissipation over the step is the trapezoidal rule with
            # the previous step's viscous force, consistent with the leapfrog energy
            ct = 0.0 if slide else ct0
            fvx = -cn * vn * nx * c
            fvy = -cn * vn * ny * c
            fvz = -cn * vn * nz * c
            if frictional:
                fvx = (-cn * vn * nx - ct * vtx) * c
                fvy = (-cn * vn * ny - ct * vty) * c
                fvz = (-cn * vn * nz - ct * vtz) * c
            dvisc = -0.5 * dt * ((hs[6, p] + fvx) * vx + (hs[7, p] + fvy) * vy
                                 + (hs[8, p] + fvz) * vz)
            hs[6, p] = fvx
            hs[7, p] = fvy
            hs[8, p] = fvz
            fn -= cn * vn * c
            if frictional:
                ftx -= ct * vtx * c
                fty -= ct * vty * c
                ftz -= ct * vtz * c
        if frictional:
            # torques of the tangential force: on i (a_i n) x (-F), on j (-a_j n) x F
            qx = ny * ftz - nz * fty
            qy = nz * ftx - nx * ftz
            qz = nx * fty - ny * ftx
            fx = fn * nx + ftx
            fy = fn * ny + fty
            fz = fn * nz + ftz
        else:
            qx = qy = qz = 0.0
            fx = fn * nx
            fy = fn * ny
            fz = fn * nz
        o[0, p] = fx
        o[1, p] = fy
        o[2, p] = fz
        o[3, p] = -ai * qx
        o[4, p] = -ai * qy
        o[5, p] = -ai * qz
        o[6, p] = -aj * qx
        o[7, p] = -aj * qy
        o[8, p] = -aj * qz
        s0 += fx * lx
        s1 += fx * ly
        s2 += fx * lz
        s3 += fy * lx
        s4 += fy * ly
        s5 += fy * lz
        s6 += fz * lx
        s7 += fz * ly
        s8 += fz * lz
        eel += (e_n + e_t) * c
        dfr += dfric * c
        dvi += dvisc
        ncon += c
        sfc += fne * c
        kd = kn * inv * inv * c
        k0 += kd * (lx * lx) * (lx * lx)
        k1 += kd * (ly * ly) * (ly * ly)
        k2 += kd * (lz * lz) * (lz * lz)
        nslip += c if (slide and fne > 0.0 and mu > 0.0) else 0.0
    out[0] = s0
    out[1] = s1
    out[2] = s2
    out[3] = s3
    out[4] = s4
    out[5] = s5
    out[6] = s6
    out[7] = s7
    out[8] = s8
    out[9] = eel
    out[10] = dfr
    out[11] = dvi
    out[12] = ncon
    out[13] = sfc
    out[14] = k0
    out[15] = k1
    out[16] = k2
    out[17] = nslip


def _rolling_moments(lp, dt, p0, p1, g, hs, o, out):
    """Elastic–perfectly-plastic rolling resistance of pairs p0..p1−1 (after
    ``contact_forces``; same arrays): adds the moment on j to the torques, and its stored
    energy and slip dissipation (exact for the incremental spring, as for sliding) to the
    chunk sums out[9] and out[10]. Compiled once per kind of law, as ``_contact_forces``."""
    hertz, per_radius = _HERTZ, _PER_RADIUS
    kn0, knr, ks0, ksr, inv_ks0, estar, gstar = _law_constants(lp)
    mu_r, kr_f = lp[LAW_MU_R], lp[LAW_KR]
    eel = 0.0
    dfr = 0.0
    for q in range(p1 - p0):
        p = uint64(p0) + uint64(q)
        lx = g[0, q]
        ly = g[1, q]
        lz = g[2, q]
        ri = g[G_RI, q]
        rj = g[G_RJ, q]
        rsum = ri + rj
        d2 = lx * lx + ly * ly + lz * lz
        c = 1.0 if d2 < rsum * rsum else 0.0
        d = math.sqrt(d2)
        nx = lx / d
        ny = ly / d
        nz = lz / d
        delta = max(rsum - d, 0.0)
        rstar = ri * rj / rsum
        kn, ks, inv_ks, fne, e_n = _stiffness(hertz, per_radius, kn0, knr, ks0, ksr, inv_ks0,
                                              estar, gstar, ri, rj, rsum, delta)
        kr = max(kr_f * ks * rstar * rstar, 1e-300)
        mx = hs[3, p]
        my = hs[4, p]
        mz = hs[5, p]
        mdn = mx * nx + my * ny + mz * nz
        wrx = g[9, q] - g[6, q]
        wry = g[10, q] - g[7, q]
        wrz = g[11, q] - g[8, q]
        wdn = wrx * nx + wry * ny + wrz * nz
        m0x = mx - mdn * nx
        m0y = my - mdn * ny
        m0z = mz - mdn * nz
        tx = m0x - kr * (wrx - wdn * nx) * dt
        ty = m0y - kr * (wry - wdn * ny) * dt
        tz = m0z - kr * (wrz - wdn * nz) * dt
        mmax = mu_r * fne * c * rstar
        m2 = tx * tx + ty * ty + tz * tz
        slide = m2 > mmax * mmax
        cap = (mmax / math.sqrt(m2) if slide else 1.0) * c
        mx = tx * cap
        my = ty * cap
        mz = tz * cap
        dfr += ((tx - mx) * (m0x + mx) + (ty - my) * (m0y + my)
                + (tz - mz) * (m0z + mz)) * 0.5 / kr
        eel += 0.5 * (mx * mx + my * my + mz * mz) / kr
        hs[3, p] = mx
        hs[4, p] = my
        hs[5, p] = mz
        o[3, p] -= mx
        o[4, p] -= my
        o[5, p] -= mz
        o[6, p] += mx
        o[7, p] += my
        o[8, p] += mz
    out[9] += eel
    out[10] += dfr


_budget_raised = False


def raise_vectoriser_budget():
    """Let LLVM vectorise the force loop. It reads and writes some twenty rows of per-pair
    arrays; Numba cannot tell LLVM that they do not overlap, so the loop vectoriser must test
    it at run time, and its default budget for such tests (8 comparisons) is far too small:
    it would silently fall back to scalar code, 2–3× slower. The options matter only when a
    kernel is compiled (not when it is loaded from the cache), so ``pair_loops`` calls this
    before it hands out a loop (``step.kernel`` asks it for one before it compiles a
    kernel) rather than at import: importing grainlaw changes no LLVM setting.
    They stay set for the rest of the process; they only allow more run-time alias checks."""
    global _budget_raised
    if not _budget_raised:
        import llvmlite.binding as llvm
        llvm.set_option("", "-runtime-memory-check-threshold=4096")
        llvm.set_option("", "-vectorize-memory-check-threshold=4096")
        _budget_raised = True


_force_loops = {}     # (kind, damped, frictional) -> contact_forces
_rolling_loops = {}   # kind -> rolling_moments (the rolling loop has no dashpots)


def pair_loops(kind: int, damped: bool, frictional: bool = True):
    """(contact_forces, rolling_moments) compiled for one kind of law (``law_kind``)."""
    from .threads import renamed
    raise_vectoriser_budget()  # before anything is compiled: a cached loop stays as it is
    if kind not in (0, 1, 2):
        raise ValueError(f"kind must be 0, 1 or 2 (an index into LAW_KINDS), got {kind!r}")
    consts = dict(_HERTZ=kind == 2, _PER_RADIUS=kind == 1, _DAMPED=bool(damped))
    # reassoc and contract: see the comment above ``_contact_forces``
    jit = njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})
    if kind not in _rolling_loops:
        _rolling_loops[kind] = jit(renamed(_rolling_moments,
                                           "rolling_moments_" + LAW_KINDS[kind], **consts))
    key = (kind, bool(damped), bool(frictional))
    if key not in _force_loops:
        tag = (LAW_KINDS[kind] + ("_damped" if damped else "")
               + ("" if frictional else "_frictionless"))
        _force_loops[key] = jit(renamed(_contact_forces, "contact_forces_" + tag,
                                        _FRICTION=bool(frictional), **consts))
    return _force_loops[key], _rolling_loops[kind]
