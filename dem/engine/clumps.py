"""Rigid clumps: bodies made of overlapping member spheres (3D) or disks (2D).

Mass properties
---------------
Mass, centre and inertia are integrals over the *union* of the members, so a point inside
two members counts once (as in Yade's ``clumpPlugin``/``Clump::updateProperties`` and
LIGGGHTS' multisphere templates, which both integrate on a grid or by Monte Carlo). Here
the integration is exact along one axis and a midpoint rule across it: for every column
(x, y) of a ``resolution`` × ``resolution`` grid over the bounding box the members cut
intervals of z; their union is formed exactly and its length and its first and second
z-moments are closed-form (∫dz, ∫z dz = ½(b² − a²), ∫z² dz = ⅓(b³ − a³)). 2D: resolution²
columns in x, exact in y (area within 1e-7 of the analytic two-disk lens). The column integrand is continuous with square-root behaviour at the
silhouette rims, so the error falls as about resolution^-1.5 (not monotonically: it depends
on how the rims fall on the grid). Measured against the analytic two-sphere lens
(``tests/dem/test_clumps.py``, three radius/spacing pairs) at the default resolution 384:
volume within 1.3e-5, centre within 6e-6 of the member spacing, principal moments within
4.3e-5 (relative); at 768 all within 1.1e-5. The stated accuracy is 5e-5.

State and integration
---------------------
A body stores its centre X, translational (fluctuating) velocity V, mass M, orientation as a
unit quaternion q = (w, x, y, z) (body frame → world), its angular momentum in the body
frame L_b, its principal moments I_1..3 and its world angular velocity ω (layout ``B*``).
Members keep their offsets b in the principal frame (``M_B*``); their world centres are
x = X + R(q) b + H k with an integer periodic image k fixed at each list build, so a clump
straddling a face needs no special case.

Translation: the engine's leapfrog with Cundall local damping. Rotation: the leapfrog in
angular momentum — a kick L_b ← L_b + dt τ_b in the body frame at q_n (with the same local
damping per principal component, so that the energy audit of the sphere kernel carries
over: rotational energy ½ Σ I_k ω_k,n−½ ω_k,n+½) — followed by the free-rotation drift of
q and L_b over dt by the symplectic splitting of Dullweber, Leimkuhler & McLachlan (1997,
J. Chem. Phys. 107, 5840, Sec. III: T = T_1 + T_2 + T_3, each flow an exact rotation about a
principal axis, composed R1(dt/2) R2(dt/2) R3(dt) R2(dt/2) R1(dt/2)). Each sub-flow is a
rotation, so |L| and the world angular momentum R(q) L_b are conserved to round-off and q
stays a unit quaternion; the energy error is O((ω dt)²) and bounded (symplectic). It was
chosen over Yade's Allen–Tildesley/Omelyan predictor (Yade ``NewtonIntegrator::
leapfrogAsphericalRotate``), which conserves neither exactly, and over the fixed-point
iteration of Euler's equations (PFC, MercuryDPM), whose cost depends on the number of
iterations: this one is explicit, five trigonometric pairs per body and step.
In 2D (disks in the x–y plane) L_b = (0, 0, L_z) and the splitting reduces to the exact
rotation about z.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numba import njit

from .bodies import Particles
from .layout import (BX, BV, BM, BQ, BL, BI, BW, M_B, M_K, BS_F, BS_T, BS_C)

DEFAULT_RESOLUTION = 384
# members must overlap or touch: a gap above this fraction of the smaller radius is refused
TOUCH_TOLERANCE = 1e-9


# ---------------------------------------------------------------- quaternion helpers
@njit(cache=True, error_model="numpy")
def quat_matrix(w, x, y, z, r):
    """r ← the rotation matrix of the unit quaternion (w, x, y, z) (body → world)."""
    r[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[0, 1] = 2.0 * (x * y - w * z)
    r[0, 2] = 2.0 * (x * z + w * y)
    r[1, 0] = 2.0 * (x * y + w * z)
    r[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[1, 2] = 2.0 * (y * z - w * x)
    r[2, 0] = 2.0 * (x * z - w * y)
    r[2, 1] = 2.0 * (y * z + w * x)
    r[2, 2] = 1.0 - 2.0 * (x * x + y * y)


def rotation_matrix(q) -> np.ndarray:
    """(3, 3) rotation matrix of a unit quaternion (w, x, y, z)."""
    r = np.empty((3, 3))
    quat_matrix(float(q[0]), float(q[1]), float(q[2]), float(q[3]), r)
    return r


def quaternion_from_matrix(r) -> np.ndarray:
    """Unit quaternion (w ≥ 0) of a proper rotation matrix (Shepperd's branch choice)."""
    r = np.asarray(r, float)
    t = np.trace(r)
    if t > max(r[0, 0], r[1, 1], r[2, 2]):
        w = 0.5 * math.sqrt(1.0 + t)
        q = np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
                      (r[1, 0] - r[0, 1]) / (4 * w)])
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = np.empty(4)
        q[1 + i] = 0.25 * s
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def random_quaternions(n: int, rng, dim: int = 3) -> np.ndarray:
    """n orientations uniform on SO(3) (Shoemake 1992, Graphics Gems III: uniform random
    rotations), or uniform angles about z in 2D."""
    if dim == 2:
        t = rng.uniform(0.0, 2.0 * np.pi, n)
        return np.column_stack([np.cos(t / 2), np.zeros(n), np.zeros(n), np.sin(t / 2)])
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    q = np.column_stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                         b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)])
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)


# ---------------------------------------------------------------- union integrals
@njit(cache=True, error_model="numpy")
def _union_moments(c, r, dim, res, out):
    """out[0] = measure of the union, out[1:4] = ∫x, out[4:10] = ∫ x_a x_b (00, 11, 22, 01,
    02, 12); 3D: volume (m³), 2D: area × 1 m. ``c`` (k, 3), ``r`` (k,)."""
    k = r.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = 1e300
        hi[a] = -1e300
        for m in range(k):
            lo[a] = min(lo[a], c[m, a] - r[m])
            hi[a] = max(hi[a], c[m, a] + r[m])
    for q in range(10):
        out[q] = 0.0
    ia = np.empty(k)
    ib = np.empty(k)
    order = np.empty(k, np.int64)
    ny = res if dim == 3 else 1
    nx = res if dim == 3 else res * res   # 2D: as many columns as the 3D grid, in x alone
    hx = (hi[0] - lo[0]) / nx
    hy = (hi[1] - lo[1]) / res if dim == 3 else 1.0
    ax = 2 if dim == 3 else 1          # the exact axis
    for gx in range(nx):
        x = lo[0] + (gx + 0.5) * hx
        for gy in range(ny):
            y = lo[1] + (gy + 0.5) * hy if dim == 3 else 0.0
            nint = 0
            for m in range(k):
                dx = x - c[m, 0]
                d2 = dx * dx
                if dim == 3:
                    dy = y - c[m, 1]
                    d2 += dy * dy
                h2 = r[m] * r[m] - d2
                if h2 > 0.0:
                    hh = math.sqrt(h2)
                    ia[nint] = c[m, ax] - hh
                    ib[nint] = c[m, ax] + hh
                    nint += 1
            if nint == 0:
                continue
            # union of the intervals: insertion sort by start (k is small), then sweep
            for q in range(nint):
                order[q] = q
            for q in range(1, nint):
                t = order[q]
                s = q - 1
                while s >= 0 and ia[order[s]] > ia[t]:
                    order[s + 1] = order[s]
                    s -= 1
                order[s + 1] = t
            m0 = 0.0
            m1 = 0.0
            m2 = 0.0
            a0 = ia[order[0]]
            b0 = ib[order[0]]
            for q in range(1, nint + 1):
                if q < nint and ia[order[q]] <= b0:
                    b0 = max(b0, ib[order[q]])
                    continue
                m0 += b0 - a0
                m1 += 0.5 * (b0 * b0 - a0 * a0)
                m2 += (b0 * b0 * b0 - a0 * a0 * a0) / 3.0
                if q < nint:
                    a0 = ia[order[q]]
                    b0 = ib[order[q]]
            w = hx * hy
            # the midpoint rule in x (and y) of a cell of width h: ∫x² = x² h + h³/12
            cx = hx * hx / 12.0
            cy = hy * hy / 12.0 if dim == 3 else 0.0
            out[0] += w * m0
            out[1] += w * x * m0
            if dim == 3:
                out[2] += w * y * m0
                out[3] += w * m1
                out[4] += w * (x * x + cx) * m0
                out[5] += w * (y * y + cy) * m0
                out[6] += w * m2
                out[7] += w * x * y * m0
                out[8] += w * x * m1
                out[9] += w * y * m1
            else:
                out[2] += w * m1
                out[4] += w * (x * x + cx) * m0
                out[5] += w * m2
                out[7] += w * x * m1


def _connected(c, r) -> bool:
    k = len(r)
    d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=2)
    touch = d <= (r[:, None] + r[None, :]) * (1 + TOUCH_TOLERANCE)
    seen = np.zeros(k, bool)
    stack = [0]
    seen[0] = True
    while stack:
        i = stack.pop()
        for j in np.nonzero(touch[i] & ~seen)[0]:
            seen[j] = True
            stack.append(j)
    return bool(seen.all())


@dataclass(frozen=True)
class ClumpShape:
    """A rigid shape: member spheres (3D) or disks (2D) in its principal frame.

    offsets: (k, 3) member centres relative to the centre of mass in the principal frame, m
    (z = 0 in 2D); radius: (k,) m; volume: union volume, m³ (2D: area × 1 m); inertia: (3,)
    principal second moments ∫(r² δ − r⊗r) dV per unit density, m⁵ (2D: only the z moment
    is used; the x and y entries are set equal to it); frame: (3, 3) the principal axes as
    columns in the input frame; centre: (3,) centre of mass in the input frame, m.
    """
    dim: int
    offsets: np.ndarray
    radius: np.ndarray
    volume: float
    inertia: np.ndarray
    frame: np.ndarray
    centre: np.ndarray
    resolution: int

    @classmethod
    def from_members(cls, centres, radius, dim: int = 3,
                     resolution: int = DEFAULT_RESOLUTION) -> "ClumpShape":
        """Principal-frame shape of the union of members (centres (k, 3) or (k, 2), m)."""
        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim!r}")
        if int(resolution) != resolution or not (16 <= resolution <= 4096):
            raise ValueError(f"resolution must be an integer in [16, 4096], got {resolution!r}")
        r = np.atleast_1d(np.asarray(radius, float))
        c = np.asarray(centres, float)
        if c.ndim != 2 or c.shape[0] != len(r) or c.shape[1] not in (2, 3) or len(r) == 0:
            raise ValueError(f"member centres must have shape (k, 3) or (k, 2) with k = "
                             f"len(radius) >= 1, got {c.shape} and {len(r)} radii")
        if c.shape[1] == 2:
            c = np.column_stack([c, np.zeros(len(r))])
        if not np.all(np.isfinite(c)):
            raise ValueError("member centres must be finite (NaN or inf found)")
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise ValueError(f"member radius must be finite and > 0 m (a zero radius has no "
                             f"mass), got {r[~(np.isfinite(r) & (r > 0))][:3].tolist()}")
        if dim == 2 and np.any(c[:, 2] != 0):
            raise ValueError("2D clump members must have z = 0")
        if not _connected(c, r):
            raise ValueError("clump members must overlap or touch: the members form more "
                             "than one connected piece")
        if len(r) == 1:
            # one member: the solid sphere (disk) itself, exact, and its member at the centre,
            # so that ``Simulation`` can run it as a free sphere (``split_spherical``)
            rr = float(r[0])
            vol = 4.0 / 3.0 * math.pi * rr ** 3 if dim == 3 else math.pi * rr * rr
            i0 = (0.4 if dim == 3 else 0.5) * rr * rr * vol
            return cls(dim, np.zeros((1, 3)), r.copy(), vol, np.full(3, i0), np.eye(3),
                       c[0].copy(), int(resolution))
        mom = np.zeros(10)
        _union_moments(c, r, dim, int(resolution), mom)
        vol = mom[0]
        if not vol > 0:
            raise ValueError("clump has zero volume")
        centre = np.zeros(3)
        centre[:dim] = mom[1:1 + dim] / vol
        if dim == 3:
            s = np.array([[mom[4], mom[7], mom[8]], [mom[7], mom[5], mom[9]],
                          [mom[8], mom[9], mom[6]]])
            s -= vol * np.outer(centre, centre)          # ∫ r⊗r about the centre
            inertia_t = np.trace(s) * np.eye(3) - s
            w, v = np.linalg.eigh(inertia_t)
        else:
            s = np.array([[mom[4], mom[7]], [mom[7], mom[5]]])
            s -= vol * np.outer(centre[:2], centre[:2])
            _, v2 = np.linalg.eigh(s)
            v = np.eye(3)
            v[:2, :2] = v2
            iz = float(np.trace(s))
            w = np.array([iz, iz, iz])
        if np.linalg.det(v) < 0:
            v[:, 0] = -v[:, 0]
        off = (c - centre) @ v
        if dim == 2:
            off[:, 2] = 0.0
        return cls(dim, off, r.copy(), float(vol), np.asarray(w, float), v, centre,
                   int(resolution))

    @property
    def k(self) -> int:
        return len(self.radius)

    @property
    def spherical(self) -> bool:
        """One member at the centre of mass: the body is a sphere (disk)."""
        return self.k == 1 and float(np.linalg.norm(self.offsets[0])) <= 1e-9 * float(self.radius[0])

    @property
    def extent(self) -> float:
        """Largest distance of a member surface from the centre of mass, m."""
        return float(np.max(np.linalg.norm(self.offsets, axis=1) + self.radius))

    def member_volume(self) -> float:
        """Sum of the member volumes (overlaps counted repeatedly), m³."""
        if self.dim == 3:
            return float(np.sum(4.0 / 3.0 * np.pi * self.radius ** 3))
        return float(np.sum(np.pi * self.radius ** 2))


def _unit_quaternions(q, nb, dim):
    q = np.asarray(q, float)
    if q.shape != (nb, 4):
        raise ValueError(f"orientations must have shape ({nb}, 4) (w, x, y, z), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("orientations must be finite quaternions (NaN or inf found)")
    nrm = np.linalg.norm(q, axis=1)
    if np.any(nrm < 1e-12):
        raise ValueError("orientations must be non-zero quaternions (w, x, y, z)")
    q = q / nrm[:, None]
    if dim == 2 and np.any(np.abs(q[:, 1:3]) > 1e-12):
        raise ValueError("2D clumps can only be rotated about z: orientations need x = y = 0")
    return q


@dataclass(frozen=True)
class Clumps:
    """A set of rigid clumps: shapes, which shape each body has, and the bodies' state.

    shapes: list of ``ClumpShape``; shape: (nb,) index into shapes; positions: (nb, 3)
    centres of mass, m; orientations: (nb, 4) unit quaternions (w, x, y, z), principal
    frame → world; density: (nb,) kg/m³; velocities (m/s), angular_velocities (rad/s,
    world frame): (nb, 3).
    """
    dim: int
    shapes: tuple
    shape: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    density: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray

    @classmethod
    def create(cls, shapes, shape, positions, orientations=None, density=2650.0,
               velocities=None, angular_velocities=None) -> "Clumps":
        shapes = tuple(shapes) if not isinstance(shapes, ClumpShape) else (shapes,)
        if not shapes or not all(isinstance(s, ClumpShape) for s in shapes):
            raise ValueError("shapes must be a non-empty list of ClumpShape")
        dim = shapes[0].dim
        if any(s.dim != dim for s in shapes):
            raise ValueError("all clump shapes must have the same dim")
        pos = np.asarray(positions, float)
        nb = pos.shape[0] if pos.ndim == 2 else -1
        if pos.ndim != 2 or pos.shape[1] not in (2, 3) or nb < 1:
            raise ValueError(f"positions must have shape (nb, 3), got {pos.shape}")
        if pos.shape[1] == 2:
            pos = np.column_stack([pos, np.zeros(nb)])
        if not np.all(np.isfinite(pos)):
            raise ValueError("clump positions must be finite (NaN or inf found)")
        idx = np.broadcast_to(np.asarray(shape), (nb,)).astype(np.int64)
        if np.any(idx < 0) or np.any(idx >= len(shapes)):
            raise ValueError(f"shape indices must be in [0, {len(shapes) - 1}]")
        if orientations is None:
            orientations = np.tile([1.0, 0.0, 0.0, 0.0], (nb, 1))
        q = _unit_quaternions(orientations, nb, dim)
        rho = np.broadcast_to(np.asarray(density, float), (nb,)).copy()
        if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
            raise ValueError("clump density must be finite and > 0 kg/m³ (zero mass refused)")

        def vec(v, name):
            if v is None:
                return np.zeros((nb, 3))
            v = np.asarray(v, float)
            if v.shape == (nb, 2):
                v = np.column_stack([v, np.zeros(nb)])
            if v.shape != (nb, 3) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be a finite ({nb}, 3) array")
            return v.copy()

        vel = vec(velocities, "velocities")
        ang = vec(angular_velocities, "angular_velocities")
        if dim == 2 and (np.any(pos[:, 2] != 0) or np.any(vel[:, 2] != 0)
                         or np.any(ang[:, :2] != 0)):
            raise ValueError("2D clumps: z position, z velocity and x, y spin must be 0")
        return cls(dim, shapes, idx, pos.copy(), q, rho, vel, ang)

    @property
    def n(self) -> int:
        return len(self.shape)

    @property
    def n_members(self) -> int:
        return int(sum(self.shapes[s].k for s in self.shape))

    @property
    def volume(self) -> np.ndarray:
        """Union volume of each body, m³ (2D: area × 1 m)."""
        return np.array([self.shapes[s].volume for s in self.shape])

    @property
    def mass(self) -> np.ndarray:
        return self.density * self.volume

    @property
    def inertia(self) -> np.ndarray:
        """(nb, 3) principal moments, kg m²."""
        return self.density[:, None] * np.array([self.shapes[s].inertia for s in self.shape])

    @property
    def solid_volume(self) -> float:
        return float(np.sum(self.volume))

    def members(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(body index (nm,), body-frame offsets (nm, 3), radii (nm,), world centres (nm, 3))."""
        body, off, rad, x = [], [], [], []
        for b in range(self.n):
            s = self.shapes[self.shape[b]]
            rot = rotation_matrix(self.orientations[b])
            body.append(np.full(s.k, b))
            off.append(s.offsets)
            rad.append(s.radius)
            x.append(self.positions[b] + s.offsets @ rot.T)
        return (np.concatenate(body), np.concatenate(off), np.concatenate(rad),
                np.concatenate(x))

    def take(self, order) -> "Clumps":
        """The same clumps in another order."""
        o = np.asarray(order)
        return Clumps(self.dim, self.shapes, self.shape[o].copy(), self.positions[o].copy(),
                      self.orientations[o].copy(), self.density[o].copy(),
                      self.velocities[o].copy(), self.angular_velocities[o].copy())

    def to_arrays(self) -> dict:
        """Plain arrays for a checkpoint (``from_arrays`` inverts it)."""
        ks = np.array([s.k for s in self.shapes])
        return dict(c_dim=np.array(self.dim), c_k=ks,
                    c_offsets=np.concatenate([s.offsets for s in self.shapes]),
                    c_radius=np.concatenate([s.radius for s in self.shapes]),
                    c_volume=np.array([s.volume for s in self.shapes]),
                    c_inertia=np.array([s.inertia for s in self.shapes]),
                    c_frame=np.array([s.frame for s in self.shapes]),
                    c_centre=np.array([s.centre for s in self.shapes]),
                    c_resolution=np.array([s.resolution for s in self.shapes]),
                    c_shape=self.shape, c_positions=self.positions,
                    c_orientations=self.orientations, c_density=self.density,
                    c_vel=self.velocities, c_ang=self.angular_velocities)

    @classmethod
    def from_arrays(cls, d) -> "Clumps":
        dim = int(d["c_dim"])
        off = np.concatenate([[0], np.cumsum(d["c_k"])])
        shapes = tuple(ClumpShape(dim, d["c_offsets"][off[s]:off[s + 1]].copy(),
                                  d["c_radius"][off[s]:off[s + 1]].copy(),
                                  float(d["c_volume"][s]), d["c_inertia"][s].copy(),
                                  d["c_frame"][s].copy(), d["c_centre"][s].copy(),
                                  int(d["c_resolution"][s]))
                       for s in range(len(d["c_k"])))
        return cls(dim, shapes, d["c_shape"].copy(), d["c_positions"].copy(),
                   d["c_orientations"].copy(), d["c_density"].copy(), d["c_vel"].copy(),
                   d["c_ang"].copy())


def split_spherical(clumps: Clumps):
    """Split off the bodies that are spheres (disks): a one-member clump whose member sits at
    the centre of mass (``ClumpShape.spherical``) moves like a free sphere of the same radius
    and density — the same contacts, mass 4/3 π ρ r³ and moment 2/5 m r² (2D: π ρ r², ½ m r²),
    its orientation irrelevant — but as a clump costs two body loops per step on top of its
    member. ``Simulation`` runs such bodies as free spheres.

    Returns (spheres, rest, sphere_index, rest_index): ``Particles`` at the members' world
    centres with the bodies' velocities and spins (None if there are none), the other clumps
    (None if none), and the indices in ``clumps`` of the bodies of each."""
    sph = np.array([clumps.shapes[s].spherical for s in clumps.shape], bool)
    si = np.flatnonzero(sph)
    ri = np.flatnonzero(~sph)
    spheres = None
    if si.size:
        body, _, rad, x = clumps.members()
        first = np.searchsorted(body, si)           # one member each: its row in members()
        spheres = Particles(clumps.dim, x[first].copy(), rad[first].copy(),
                            clumps.density[si].copy(), clumps.velocities[si].copy(),
                            clumps.angular_velocities[si].copy())
    rest = clumps.take(ri) if ri.size else None
    return spheres, rest, si, ri


# ---------------------------------------------------------------- kernels
_F2, _F3, _F4, _F5, _F6, _F7, _F8, _F9 = (1.0 / math.factorial(k) for k in range(2, 10))


@njit(cache=True, error_model="numpy")
def _cos_sin(x):
    """cos x, sin x; below |x| = 0.02 (every DEM step: ω dt is 1e-6..1e-3) by their Taylor
    series to x⁸ and x⁹, whose remainders (x¹⁰/10!, x¹¹/11!) are below 3e-24, i.e. exact
    to round-off; without divisions the five dependent flows of a step are not latency bound."""
    if abs(x) < 0.02:
        # Horner in x² with the reciprocal factorials as constants: multiplications only
        x2 = x * x
        c = 1.0 - x2 * (_F2 - x2 * (_F4 - x2 * (_F6 - x2 * _F8)))
        s = x * (1.0 - x2 * (_F3 - x2 * (_F5 - x2 * (_F7 - x2 * _F9))))
        return c, s
    return math.cos(x), math.sin(x)


@njit(cache=True, error_model="numpy")
def _axis_rotation(k, phi, w, x, y, z, l0, l1, l2):
    """Exact flow of T_k = L_k²/(2 I_k) for an angle phi = dt L_k / I_k: q ← q ⊗
    (cos φ/2, sin φ/2 e_k) and L_b rotated by −φ about e_k, so R(q) L_b is unchanged.
    Scalars in and out (the body's row stays in registers through the five flows)."""
    c, s = _cos_sin(0.5 * phi)
    cp = c * c - s * s          # cos φ, sin φ from the half angle
    sp = 2.0 * s * c
    if k == 0:
        return (w * c - x * s, w * s + x * c, y * c + z * s, z * c - y * s,
                l0, cp * l1 + sp * l2, -sp * l1 + cp * l2)
    if k == 1:
        return (w * c - y * s, x * c - z * s, w * s + y * c, z * c + x * s,
                -sp * l2 + cp * l0, l1, cp * l2 + sp * l0)
    return (w * c - z * s, x * c + y * s, y * c - x * s, w * s + z * c,
            cp * l0 + sp * l1, -sp * l0 + cp * l1, l2)


@njit(cache=True, error_model="numpy")
def free_rotation(bdat, b, dt):
    """Drift of torque-free body b over dt (Dullweber, Leimkuhler & McLachlan 1997, the
    symmetric splitting R1(dt/2) R2(dt/2) R3(dt) R2(dt/2) R1(dt/2)) of its quaternion and
    body-frame angular momentum (bdat row b, in place); q renormalised."""
    w, x, y, z = bdat[b, BQ], bdat[b, BQ + 1], bdat[b, BQ + 2], bdat[b, BQ + 3]
    l0, l1, l2 = bdat[b, BL], bdat[b, BL + 1], bdat[b, BL + 2]
    h0 = 0.5 * dt / bdat[b, BI]
    h1 = 0.5 * dt / bdat[b, BI + 1]
    f2 = dt / bdat[b, BI + 2]
    w, x, y, z, l0, l1, l2 = _axis_rotation(0, h0 * l0, w, x, y, z, l0, l1, l2)
    w, x, y, z, l0, l1, l2 = _axis_rotation(1, h1 * l1, w, x, y, z, l0, l1, l2)
    w, x, y, z, l0, l1, l2 = _axis_rotation(2, f2 * l2, w, x, y, z, l0, l1, l2)
    w, x, y, z, l0, l1, l2 = _axis_rotation(1, h1 * l1, w, x, y, z, l0, l1, l2)
    w, x, y, z, l0, l1, l2 = _axis_rotation(0, h0 * l0, w, x, y, z, l0, l1, l2)
    nq = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    bdat[b, BQ] = w * nq
    bdat[b, BQ + 1] = x * nq
    bdat[b, BQ + 2] = y * nq
    bdat[b, BQ + 3] = z * nq
    bdat[b, BL] = l0
    bdat[b, BL + 1] = l1
    bdat[b, BL + 2] = l2


@njit(cache=True, error_model="numpy")
def body_loads(b, nfree, bdat, mdat, boff, frc, bsum, rot):
    """Net force and torque about the centre of body b from its members' forces (frc rows
    nfree + m, already reduced), and Σ F_m ⊗ a_m (a_m = R b_m, the member arm): the Love–Weber
    sum over member branch vectors minus this is the sum over body-centre branch vectors."""
    quat_matrix(bdat[b, BQ], bdat[b, BQ + 1], bdat[b, BQ + 2], bdat[b, BQ + 3], rot)
    for q in range(bsum.shape[1]):
        bsum[b, q] = 0.0
    for m in range(boff[b], boff[b + 1]):
        i = nfree + m
        ax = rot[0, 0] * mdat[m, M_B] + rot[0, 1] * mdat[m, M_B + 1] + rot[0, 2] * mdat[m, M_B + 2]
        ay = rot[1, 0] * mdat[m, M_B] + rot[1, 1] * mdat[m, M_B + 1] + rot[1, 2] * mdat[m, M_B + 2]
        az = rot[2, 0] * mdat[m, M_B] + rot[2, 1] * mdat[m, M_B + 1] + rot[2, 2] * mdat[m, M_B + 2]
        fx = frc[i, 0]
        fy = frc[i, 1]
        fz = frc[i, 2]
        bsum[b, BS_F] += fx
        bsum[b, BS_F + 1] += fy
        bsum[b, BS_F + 2] += fz
        bsum[b, BS_T] += ay * fz - az * fy + frc[i, 3]
        bsum[b, BS_T + 1] += az * fx - ax * fz + frc[i, 4]
        bsum[b, BS_T + 2] += ax * fy - ay * fx + frc[i, 5]
        bsum[b, BS_C] += fx * ax
        bsum[b, BS_C + 1] += fx * ay
        bsum[b, BS_C + 2] += fx * az
        bsum[b, BS_C + 3] += fy * ax
        bsum[b, BS_C + 4] += fy * ay
        bsum[b, BS_C + 5] += fy * az
        bsum[b, BS_C + 6] += fz * ax
        bsum[b, BS_C + 7] += fz * ay
        bsum[b, BS_C + 8] += fz * az


@njit(cache=True, error_model="numpy")
def place_members(b, nfree, bdat, mdat, boff, pdat, h, lgrad, rot):
    """World centres x = X + R b + H k, fluctuating velocities V + ω × a − L a (a = R b) and
    the spin ω of the members of body b, from the body state; ``rot`` holds R(q) already."""
    for m in range(boff[b], boff[b + 1]):
        i = nfree + m
        a0 = rot[0, 0] * mdat[m, M_B] + rot[0, 1] * mdat[m, M_B + 1] + rot[0, 2] * mdat[m, M_B + 2]
        a1 = rot[1, 0] * mdat[m, M_B] + rot[1, 1] * mdat[m, M_B + 1] + rot[1, 2] * mdat[m, M_B + 2]
        a2 = rot[2, 0] * mdat[m, M_B] + rot[2, 1] * mdat[m, M_B + 1] + rot[2, 2] * mdat[m, M_B + 2]
        k0 = mdat[m, M_K]
        k1 = mdat[m, M_K + 1]
        k2 = mdat[m, M_K + 2]
        pdat[i, 0] = bdat[b, BX] + a0 + h[0, 0] * k0 + h[0, 1] * k1 + h[0, 2] * k2
        pdat[i, 1] = bdat[b, BX + 1] + a1 + h[1, 0] * k0 + h[1, 1] * k1 + h[1, 2] * k2
        pdat[i, 2] = bdat[b, BX + 2] + a2 + h[2, 0] * k0 + h[2, 1] * k1 + h[2, 2] * k2
        wx = bdat[b, BW]
        wy = bdat[b, BW + 1]
        wz = bdat[b, BW + 2]
        pdat[i, 4] = bdat[b, BV] + wy * a2 - wz * a1 - (lgrad[0, 0] * a0 + lgrad[0, 1] * a1 + lgrad[0, 2] * a2)
        pdat[i, 5] = bdat[b, BV + 1] + wz * a0 - wx * a2 - (lgrad[1, 0] * a0 + lgrad[1, 1] * a1 + lgrad[1, 2] * a2)
        pdat[i, 6] = bdat[b, BV + 2] + wx * a1 - wy * a0 - (lgrad[2, 0] * a0 + lgrad[2, 1] * a1 + lgrad[2, 2] * a2)
        pdat[i, 8] = wx
        pdat[i, 9] = wy
        pdat[i, 10] = wz


@njit(cache=True, error_model="numpy")
def wrap_bodies(bdat, mdat, boff, pdat, nfree, h, hinv, dim, rot):
    """At a list build (after ``wrap_positions`` wrapped every member centre): bring each
    body centre into the primary cell and record each member's integer image k so that
    x = X + R b + H k is the wrapped centre."""
    nb = bdat.shape[0]
    for b in range(nb):
        s = np.empty(3)
        for a in range(3):
            s[a] = hinv[a, 0] * bdat[b, BX] + hinv[a, 1] * bdat[b, BX + 1] + hinv[a, 2] * bdat[b, BX + 2]
        f0 = math.floor(s[0])
        f1 = math.floor(s[1])
        f2 = math.floor(s[2]) if dim == 3 else 0.0
        for a in range(3):
            bdat[b, BX + a] -= h[a, 0] * f0 + h[a, 1] * f1 + h[a, 2] * f2
        quat_matrix(bdat[b, BQ], bdat[b, BQ + 1], bdat[b, BQ + 2], bdat[b, BQ + 3], rot)
        for m in range(boff[b], boff[b + 1]):
            i = nfree + m
            d = np.empty(3)
            for a in range(3):
                d[a] = (pdat[i, a] - bdat[b, BX + a]
                        - (rot[a, 0] * mdat[m, M_B] + rot[a, 1] * mdat[m, M_B + 1]
                           + rot[a, 2] * mdat[m, M_B + 2]))
            for a in range(3):
                mdat[m, M_K + a] = float(round(hinv[a, 0] * d[0] + hinv[a, 1] * d[1]
                                               + hinv[a, 2] * d[2]))


def body_arrays(clumps: Clumps, nfree: int):
    """The engine's clump arrays (bdat, mdat, boff) for ``clumps`` whose members follow
    ``nfree`` free spheres, and the member spheres (radius, world centres)."""
    from .layout import BCOLS, MCOLS
    nb = clumps.n
    bdat = np.zeros((nb, BCOLS))
    bdat[:, BX:BX + 3] = clumps.positions
    bdat[:, BV:BV + 3] = clumps.velocities
    bdat[:, BM] = clumps.mass
    bdat[:, BQ:BQ + 4] = clumps.orientations
    inertia = clumps.inertia
    bdat[:, BI:BI + 3] = inertia
    bdat[:, BW:BW + 3] = clumps.angular_velocities
    for b in range(nb):
        rot = rotation_matrix(clumps.orientations[b])
        bdat[b, BL:BL + 3] = inertia[b] * (rot.T @ clumps.angular_velocities[b])
    body, off, rad, x = clumps.members()
    mdat = np.zeros((len(rad), MCOLS))
    mdat[:, M_B:M_B + 3] = off
    boff = np.concatenate([[0], np.cumsum(np.bincount(body, minlength=nb))]).astype(np.int64)
    return bdat, mdat, boff, body, rad, x
