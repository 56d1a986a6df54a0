"""What a ``Simulation`` reports: read-only observations of the engine's state.

``Measures`` is a part of ``Simulation`` (a mixin: it holds no state of its own and is not
used alone). It reads what ``Simulation`` keeps — ``state`` (the ``EngineState``),
``particles``, ``clumps``, ``dim``, ``law``, ``rows_to_particles`` and ``_component`` — and
changes none of it: counts, time and cell, particle quantities in the simulation's particle
order, stress and strain, porosity, coordination, the energy audit and the contact
snapshot. Conventions (SI, compression positive) as in ``dem.engine.simulation``.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from . import layout as K
from .cell import log_strain, engineering_strain
from .clumps import rotation_matrix
from .layout import PR, PV, PM, PW

if TYPE_CHECKING:  # the snapshot type lives with the microstructure measures
    from ..micro.network import ContactNetwork


class Measures:
    """The observations of a ``Simulation`` (see the module docstring)."""

    @property
    def n(self) -> int:
        """Spheres in the engine: free spheres plus clump members."""
        return self.state.pdat.shape[0]

    @property
    def n_bodies(self) -> int:
        """Rigid bodies: free spheres plus clumps."""
        return self.particles.n + self.state.bdat.shape[0]

    @property
    def solid_volume(self) -> float:
        """Spheres plus the clumps' union volumes, m³ (2D: area × 1 m)."""
        v = self.particles.solid_volume
        return v + (self.clumps.solid_volume if self.clumps is not None else 0.0)

    def body_state(self) -> dict:
        """Clump bodies: centre (nb, 3) m, fluctuating velocity m/s, orientation (w, x, y, z),
        world angular velocity rad/s, world angular momentum kg m²/s, mass kg, principal
        moments kg m²."""
        from .layout import BX, BV, BM, BQ, BL, BI, BW
        b = self.state.bdat
        lw = np.array([rotation_matrix(b[k, BQ:BQ + 4]) @ b[k, BL:BL + 3]
                       for k in range(b.shape[0])]).reshape(-1, 3)
        return {"positions": b[:, BX:BX + 3].copy(), "velocities": b[:, BV:BV + 3].copy(),
                "orientations": b[:, BQ:BQ + 4].copy(),
                "angular_velocities": b[:, BW:BW + 3].copy(), "angular_momentum": lw,
                "mass": b[:, BM].copy(), "inertia": b[:, BI:BI + 3].copy()}

    @property
    def step(self) -> int:
        return int(self.state.acc[K.A_STEP])

    @property
    def time(self) -> float:
        return float(self.state.acc[K.A_TIME])

    @property
    def cell(self) -> np.ndarray:
        return self.state.h.copy()

    @property
    def volume(self) -> float:
        return float(self.state.acc[K.A_VOL])

    @property
    def positions(self) -> np.ndarray:
        """Centres, m, (n, 3), in the simulation's particle order (``order``)."""
        return self._per_particle(slice(0, 3))

    @property
    def velocities(self) -> np.ndarray:
        """Fluctuating velocities (about the affine field), m/s."""
        return self._per_particle(slice(PV, PV + 3))

    @property
    def angular_velocities(self) -> np.ndarray:
        """rad/s, (n, 3)."""
        return self._per_particle(slice(PW, PW + 3))

    @property
    def radius(self) -> np.ndarray:
        """m, (n,)."""
        return self._per_particle(PR)

    @property
    def velocity_gradient(self) -> np.ndarray:
        return self.state.lgrad.copy()

    @property
    def stress(self) -> np.ndarray:
        """Love–Weber contact stress of the last step, Pa, compression positive."""
        return self.state.acc[K.A_STRESS:K.A_STRESS + 9].reshape(3, 3).copy()

    def kinetic_stress(self) -> np.ndarray:
        """(1/V) Σ m v'⊗v' of the fluctuating velocities, Pa (add it for the total stress);
        clumps count with their centre velocities (their members carry the body mass)."""
        from .layout import BV, BM
        p = self.state.pdat[:self.particles.n]
        v = p[:, PV:PV + 3]
        b = self.state.bdat
        vb = b[:, BV:BV + 3]
        return ((p[:, PM, None] * v).T @ v + (b[:, BM, None] * vb).T @ vb) / self.volume

    def strain(self, kind: str = "log") -> np.ndarray:
        """Cell strain since ``mark_reference`` (compression positive): "log" or "engineering"."""
        f = {"log": log_strain, "engineering": engineering_strain}.get(kind)
        if f is None:
            raise ValueError(f"strain kind must be 'log' or 'engineering', got {kind!r}")
        return f(self.state.h, self.state.hstart)

    def shear_strain(self, name: str = "13") -> float:
        """Engineering shear strain γ_ab = −F[a, b] (compression-positive convention)."""
        ia, ib = self._component(name)
        f = self.state.h @ np.linalg.inv(self.state.hstart)
        return float(-(f[ia, ib] + f[ib, ia]))

    @property
    def porosity(self) -> float:
        return 1.0 - self.solid_volume / self.volume

    @property
    def void_ratio(self) -> float:
        return self.volume / self.solid_volume - 1.0

    def coordination(self) -> dict:
        """Z = 2C/N, mechanical Zm = (2C − N1)/(N − N0 − N1) (Thornton 2000), contacts C,
        rattlers N0 + N1, and the contacts sliding at the Coulomb limit in the last step
        (the engine's count: trial shear force above μ f_n).

        These count the engine's spheres: with clumps, N is the member spheres and C the
        member–member contacts. The body-level counts — what seed 002 (and any DEM paper
        on clumps) calls the coordination number — are ``Z_bodies`` = 2 C_b / N_b,
        ``Zm_bodies``, ``body_contacts`` C_b (all member contacts of one pair of bodies are
        one contact) and ``body_rattlers``, N_b = ``n_bodies`` (free spheres + clumps). For
        a packing of spheres only they equal Z, Zm, contacts and rattlers."""
        from ..micro.forces import contact_counts, mechanical_coordination_number
        ci, cj = self.contact_pairs()
        deg = contact_counts(ci, cj, self.n)
        c = len(ci)
        zm = mechanical_coordination_number(ci, cj, self.n, method="thornton")
        out = {"Z": 2 * c / self.n,
               "Zm": zm if math.isfinite(zm) else 0.0,   # a gas: no load-bearing particles
               "contacts": c, "rattlers": int(np.sum(deg <= 1)),
               "sliding": int(self.state.acc[K.A_SLIP])}
        if self.clumps is None:
            out.update(Z_bodies=out["Z"], Zm_bodies=out["Zm"], body_contacts=c,
                       body_rattlers=out["rattlers"])
            return out
        # body index of each engine row (grp is the body's first row: non-decreasing)
        _, body = np.unique(self.state.grp, return_inverse=True)
        nb = self.n_bodies
        bi, bj = body[ci], body[cj]
        key = np.unique(np.minimum(bi, bj) * nb + np.maximum(bi, bj))
        bi, bj = key // nb, key % nb
        zb = mechanical_coordination_number(bi, bj, nb, method="thornton")
        out.update(Z_bodies=2 * len(key) / nb, Zm_bodies=zb if math.isfinite(zb) else 0.0,
                   body_contacts=len(key),
                   body_rattlers=int(np.sum(contact_counts(bi, bj, nb) <= 1)))
        return out

    @property
    def unbalanced_force(self) -> float:
        """mean |net force on a particle| / mean |contact force| of the last step."""
        return float(self.state.acc[K.A_UNBAL])

    def energy(self) -> dict:
        """Energy audit, J (2D: J per metre of thickness).

        balance = kinetic + elastic + dissipated − boundary_work − (initial total); it
        should stay a small fraction of the boundary work.
        """
        acc = self.state.acc
        e = {"kinetic_translational": acc[K.A_KE_T], "kinetic_rotational": acc[K.A_KE_R],
             "elastic": acc[K.A_E_EL], "friction": acc[K.A_D_FRIC],
             "viscous": acc[K.A_D_VISC], "local_damping": acc[K.A_D_DAMP],
             "boundary_work": acc[K.A_W]}
        e = {k: float(v) for k, v in e.items()}
        e["total"] = (e["kinetic_translational"] + e["kinetic_rotational"] + e["elastic"]
                      + e["friction"] + e["viscous"] + e["local_damping"] - e["boundary_work"])
        return e

    def _touching(self):
        a = self.state
        npairs = int(a.acc[K.A_NPAIRS])
        # the kernel zeroes the force of a separated pair
        return np.any(a.o[:3, :npairs] != 0, axis=0)

    def contact_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) of the force-carrying contacts of the last step — the pairs ``contacts``
        lists, without forming their geometry and forces (what the coordination numbers
        need, at every record of a test)."""
        pij = self.state.pij
        t = self._touching()
        n = len(t)
        i, j, _, _ = self._particle_pairs(pij[:n, 0][t], pij[:n, 1][t])
        return i, j

    def _particle_pairs(self, ri, rj):
        """Pairs of engine rows as (i, j) of the simulation's particles with i < j, sorted
        by (i, j) once the rows were reordered (before, as listed: sorted by i); also which
        were swapped (their branch vector and force on j change sign) and the order taken."""
        ri = ri.astype(np.int64)
        rj = rj.astype(np.int64)
        if self.rows_to_particles is None:
            return ri, rj, np.zeros(len(ri), bool), np.arange(len(ri))
        i = self.rows_to_particles[ri]
        j = self.rows_to_particles[rj]
        sw = i > j
        i, j = np.where(sw, j, i), np.where(sw, i, j)
        take = np.lexsort((j, i))
        return i[take], j[take], sw[take], take

    def contacts(self) -> ContactNetwork:
        """Snapshot of the force-carrying contacts (overlapping pairs) of the last step."""
        from ..micro.network import ContactNetwork
        a = self.state
        npairs = int(a.acc[K.A_NPAIRS])
        pij = a.pij[:npairs]
        out = a.o[:, :npairs].T
        h = a.h
        pdat = a.pdat
        # forces belong to the step's start positions; the branch vectors are taken from
        # the current (one step later) positions, a relative difference of order v dt / r
        k = pij[:, 2].astype(np.int64)
        kv = np.stack([k // 9 - 1, (k // 3) % 3 - 1, k % 3 - 1], axis=1)
        l = pdat[pij[:, 1], 0:3] - pdat[pij[:, 0], 0:3] + kv @ h.T
        d = np.linalg.norm(l, axis=1)
        touching = self._touching()
        l = l[touching]
        nrm = l / d[touching, None]
        f = out[touching, :3]
        ci, cj, sw, take = self._particle_pairs(pij[touching, 0], pij[touching, 1])
        sign = np.where(sw, -1.0, 1.0)[:, None]
        l = l[take] * sign
        nrm = nrm[take] * sign
        f = f[take] * sign
        fn = np.einsum("ij,ij->i", f, nrm)
        ft = f - fn[:, None] * nrm
        return ContactNetwork(dim=self.dim, i=ci, j=cj, normal=nrm, branch=l, fn=fn,
                              ft=ft, mu=self.law.mu, radius=self.radius,
                              positions=self.positions, cell=h.copy(), stress=self.stress,
                              strain=self.strain(), meta={"step": self.step, "time": self.time})

    def _rows(self):
        """Engine row of each particle of the simulation's order (None: the identity)."""
        if self.rows_to_particles is None:
            return None
        r = np.empty_like(self.rows_to_particles)
        r[self.rows_to_particles] = np.arange(len(r))
        return r

    def _per_particle(self, cols) -> np.ndarray:
        """Columns ``cols`` of the particle rows, in the simulation's particle order."""
        rows = self._rows()
        p = self.state.pdat
        return p[:, cols].copy() if rows is None else p[rows, cols]
