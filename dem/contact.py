"""Contact laws, composed of a normal part, a tangential part and an optional rolling part.

The Python side is a set of frozen dataclasses (``LinearNormal``, ``HertzNormal``,
``CoulombTangential``, ``MindlinTangential``, ``RollingResistance``) assembled into a
``ContactLaw``; ``ContactLaw.to_array()`` packs it into the flat float64 vector the Numba
kernel reads (indices ``LAW_*``). The kernel ``pair_force`` evaluates one contact.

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
from numba import njit

# layout of the packed law vector
LAW_HERTZ = 0          # 0: linear spring, 1: Hertz–Mindlin
LAW_KN = 1             # constant normal stiffness, N/m
LAW_KN_PER_R = 2       # kn = LAW_KN + LAW_KN_PER_R * r_eff  (PFC-like "kn = E r"), Pa
LAW_KS = 3             # constant tangential stiffness, N/m
LAW_KS_PER_R = 4       # ks = LAW_KS + LAW_KS_PER_R * r_eff, Pa
LAW_ESTAR = 5          # Hertz effective modulus E*, Pa
LAW_GSTAR = 6          # Mindlin effective shear modulus G*, Pa
LAW_MU = 7             # Coulomb friction coefficient
LAW_ZETA_N = 8         # normal dashpot, ratio of critical damping
LAW_ZETA_T = 9         # tangential dashpot, ratio of critical damping
LAW_MU_R = 10          # rolling resistance coefficient (dimensionless, moment cap mu_r*fn*R*)
LAW_KR = 11            # rolling stiffness factor: kr = LAW_KR * ks * R*^2
LAW_SIZE = 12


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
        a = self.to_array()
        if a[LAW_HERTZ] > 0:
            rs = 0.5 * r_max
            d = overlap_fraction * r_max
            return 2 * a[LAW_ESTAR] * math.sqrt(rs * d), 8 * a[LAW_GSTAR] * math.sqrt(rs * d)
        kn = a[LAW_KN] + a[LAW_KN_PER_R] * r_max
        ks = a[LAW_KS] + a[LAW_KS_PER_R] * r_max
        return kn, ks


@njit(cache=True, inline="always")
def pair_force(law, dt, lx, ly, lz, ri, rj, mi, mj,
               dvx, dvy, dvz, wix, wiy, wiz, wjx, wjy, wjz, hist, p, out):
    """Force of one contact; updates the tangential/rolling history ``hist[p]`` in place.

    (lx, ly, lz): branch vector x_j − x_i (m); (dvx, dvy, dvz): v_j − v_i including the
    affine part L·l (m/s); w: angular velocities (rad/s); mi, mj masses (kg).
    ``out[p]`` receives F (on j, 0:3), torque on i (3:6), torque on j (6:9), stored elastic
    energy (9), frictional dissipation increment (10), viscous dissipation increment (11).
    Returns the elastic normal force (N), or -1.0 when the pair is not in contact.
    """
    d2 = lx * lx + ly * ly + lz * lz
    rsum = ri + rj
    if d2 >= rsum * rsum:
        for k in range(6):
            hist[p, k] = 0.0
        for k in range(12):
            out[p, k] = 0.0
        return -1.0
    d = math.sqrt(d2)
    inv = 1.0 / d
    nx = lx * inv
    ny = ly * inv
    nz = lz * inv
    delta = rsum - d
    ai = ri - 0.5 * delta
    aj = rj - 0.5 * delta
    rstar = ri * rj / rsum
    mstar = mi * mj / (mi + mj)
    # relative velocity of j with respect to i at the contact point
    sx = ai * wix + aj * wjx
    sy = ai * wiy + aj * wjy
    sz = ai * wiz + aj * wjz
    vx = dvx - (sy * nz - sz * ny)
    vy = dvy - (sz * nx - sx * nz)
    vz = dvz - (sx * ny - sy * nx)
    vn = vx * nx + vy * ny + vz * nz
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz

    if law[LAW_HERTZ] > 0.0:
        sq = math.sqrt(rstar * delta)
        kn = 2.0 * law[LAW_ESTAR] * sq
        fne = (2.0 / 3.0) * kn * delta
        ks = 8.0 * law[LAW_GSTAR] * sq
        e_n = 0.4 * fne * delta
    else:
        reff = 2.0 * rstar
        kn = law[LAW_KN] + law[LAW_KN_PER_R] * reff
        ks = law[LAW_KS] + law[LAW_KS_PER_R] * reff
        fne = kn * delta
        e_n = 0.5 * fne * delta
    cn = 2.0 * law[LAW_ZETA_N] * math.sqrt(mstar * kn)
    fn = fne - cn * vn
    dvisc = cn * vn * vn * dt

    # carry the stored shear force into the current tangent plane (keep its magnitude),
    # then spin it with the pair about the normal
    fsx = hist[p, 0]
    fsy = hist[p, 1]
    fsz = hist[p, 2]
    old2 = fsx * fsx + fsy * fsy + fsz * fsz
    if old2 > 0.0:
        fdn = fsx * nx + fsy * ny + fsz * nz
        fsx -= fdn * nx
        fsy -= fdn * ny
        fsz -= fdn * nz
        new2 = fsx * fsx + fsy * fsy + fsz * fsz
        if new2 > 0.0:
            sc = math.sqrt(old2 / new2)
            fsx *= sc
            fsy *= sc
            fsz *= sc
        tw = 0.5 * dt * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
        cx = ny * fsz - nz * fsy
        cy = nz * fsx - nx * fsz
        cz = nx * fsy - ny * fsx
        fsx += tw * cx
        fsy += tw * cy
        fsz += tw * cz
    fsx -= ks * vtx * dt
    fsy -= ks * vty * dt
    fsz -= ks * vtz * dt
    fmax = law[LAW_MU] * max(fne, 0.0)
    fs2 = fsx * fsx + fsy * fsy + fsz * fsz
    dfric = 0.0
    ct = 2.0 * law[LAW_ZETA_T] * math.sqrt(mstar * ks)
    if fs2 > fmax * fmax:
        fsn = math.sqrt(fs2)
        sc = fmax / fsn
        fsx *= sc
        fsy *= sc
        fsz *= sc
        dfric = (fsn - fmax) * fmax / ks
        ct = 0.0  # a sliding contact has no tangential dashpot
    e_t = 0.5 * (fsx * fsx + fsy * fsy + fsz * fsz) / ks
    hist[p, 0] = fsx
    hist[p, 1] = fsy
    hist[p, 2] = fsz
    ftx = fsx - ct * vtx
    fty = fsy - ct * vty
    ftz = fsz - ct * vtz
    dvisc += ct * (vtx * vtx + vty * vty + vtz * vtz) * dt

    # torques of the tangential force: on i (a_i n) x (-F), on j (-a_j n) x F
    qx = ny * ftz - nz * fty
    qy = nz * ftx - nx * ftz
    qz = nx * fty - ny * ftx
    tix = -ai * qx
    tiy = -ai * qy
    tiz = -ai * qz
    tjx = -aj * qx
    tjy = -aj * qy
    tjz = -aj * qz

    e_r = 0.0
    if law[LAW_MU_R] > 0.0:
        kr = law[LAW_KR] * ks * rstar * rstar
        mx = hist[p, 3]
        my = hist[p, 4]
        mz = hist[p, 5]
        mdn = mx * nx + my * ny + mz * nz
        mx -= mdn * nx
        my -= mdn * ny
        mz -= mdn * nz
        wrx = wjx - wix
        wry = wjy - wiy
        wrz = wjz - wiz
        wdn = wrx * nx + wry * ny + wrz * nz
        mx -= kr * (wrx - wdn * nx) * dt
        my -= kr * (wry - wdn * ny) * dt
        mz -= kr * (wrz - wdn * nz) * dt
        mmax = law[LAW_MU_R] * max(fne, 0.0) * rstar
        m2 = mx * mx + my * my + mz * mz
        if m2 > mmax * mmax:
            mn = math.sqrt(m2)
            sc = mmax / mn
            mx *= sc
            my *= sc
            mz *= sc
            dfric += (mn - mmax) * mmax / kr
        e_r = 0.5 * (mx * mx + my * my + mz * mz) / kr
        hist[p, 3] = mx
        hist[p, 4] = my
        hist[p, 5] = mz
        tjx += mx
        tjy += my
        tjz += mz
        tix -= mx
        tiy -= my
        tiz -= mz

    out[p, 0] = fn * nx + ftx
    out[p, 1] = fn * ny + fty
    out[p, 2] = fn * nz + ftz
    out[p, 3] = tix
    out[p, 4] = tiy
    out[p, 5] = tiz
    out[p, 6] = tjx
    out[p, 7] = tjy
    out[p, 8] = tjz
    out[p, 9] = e_n + e_t + e_r
    out[p, 10] = dfric
    out[p, 11] = dvisc
    return fne
