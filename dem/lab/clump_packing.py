"""Clump packings: random placement of rigid clumps in a periodic cell and their compaction.

:func:`random_clumps` places the bodies by random sequential addition of their bounding
spheres (``dem.lab.packing``), so no two clumps overlap, with random orientations and shapes
drawn as a mixture; :func:`clump_simulation` wraps them in a ``Simulation`` with the
peri-triax contact law; :func:`compact_clumps` compresses the gas at a fast strain rate to
a packing fraction below jamming and then settles it with ``dem.lab.samples.compact``.

SI units; stresses compression positive.
"""
from __future__ import annotations

import math

import numpy as np

from ..engine import ContactLaw, LinearNormal, CoulombTangential, Simulation, ServoSettings
from ..engine.clumps import Clumps, ClumpShape
from .packing import random_packing
from .shapes import mixture, random_orientations
from . import samples as _samples

__all__ = ["random_clumps", "clump_simulation", "compact_clumps"]


def random_clumps(n: int, shapes, *, fractions=None, dim: int = 3, density: float = 2650.0,
                  packing_fraction: float | None = None, seed: int = 0):
    """n clumps of ``shapes`` (a ClumpShape or a list, mixed by number ``fractions``, default
    equal), random orientations, in a cubic (square) periodic cell; ``packing_fraction`` is
    that of the bounding spheres (default that of ``dem.lab.packing.random_packing``).
    Returns (Clumps, cell)."""
    shapes = [shapes] if isinstance(shapes, ClumpShape) else list(shapes)
    if fractions is None:
        fractions = np.ones(len(shapes))
    if len(fractions) != len(shapes):
        raise ValueError(f"fractions must have one entry per shape ({len(shapes)}), "
                         f"got {len(fractions)}")
    idx = mixture(n, fractions, seed)
    ext = np.array([shapes[s].extent for s in idx])
    bound, cell = random_packing(n, dim=dim, radii=ext, seed=seed,
                                 packing_fraction=packing_fraction)
    # random_packing returns its spheres sorted largest first: give each its own shape
    order = np.argsort(-ext, kind="stable")
    pos = np.empty((n, 3))
    pos[order] = bound.positions[np.argsort(-bound.radius, kind="stable")]
    q = random_orientations(n, seed + 1, dim)
    return Clumps.create(shapes, idx, pos, q, density), cell


def clump_simulation(clumps: Clumps, cell, *, kn: float = 1e5, ks: float = 0.75e5,
                     mu: float = 0.0, rolling=None, local_damping: float = 0.2,
                     safety: float = 0.25, servo: ServoSettings | None = None,
                     **kw) -> Simulation:
    """A ``Simulation`` of the clumps with the linear peri-triax law (kn, ks N/m, Coulomb μ,
    optional ``RollingResistance``)."""
    law = ContactLaw(LinearNormal(kn=kn), CoulombTangential(mu=mu, ks=ks), rolling)
    return Simulation(None, cell, law, clumps=clumps, local_damping=local_damping,
                      safety=safety, servo=servo or ServoSettings(gain=0.05, max_rate=2.0), **kw)


def compact_clumps(sim: Simulation, p0: float, *, approach_fraction: float | None = None,
                   approach_inertia: float = 1e-2, tol_stress: float = 0.005,
                   tol_unbalanced: float = 0.01, max_steps: int = 2_000_000) -> int:
    """Isotropic compaction of a clump gas to p0 (Pa). The gas is first compressed at the
    strain rate of inertia number ``approach_inertia`` (I = ε̇ d √(ρ/p0), d the mean
    volume-equivalent diameter) up to ``approach_fraction`` (default
    ``samples.APPROACH_FRACTION`` less 0.05: clumps jam looser than spheres), then
    ``samples.compact`` settles it at the servo's own rate. Returns the steps used."""
    if sim.clumps is None and not len(sim.clump_spheres):
        raise ValueError("compact_clumps needs a Simulation with clumps")
    if not (math.isfinite(p0) and p0 > 0):
        raise ValueError(f"p0 must be a finite pressure > 0 Pa, got {p0!r}")
    s0 = sim.step
    phi1 = (_samples.APPROACH_FRACTION[sim.dim] - 0.05 if approach_fraction is None
            else approach_fraction)
    _samples.approach(sim, p0, phi1, approach_inertia, max_steps=max_steps)
    left = int(max_steps) - (sim.step - s0)
    _samples.compact(sim, p0, tol_stress=tol_stress, tol_unbalanced=tol_unbalanced,
                     max_steps=max(left, 1), approach_inertia=None)
    return sim.step - s0
