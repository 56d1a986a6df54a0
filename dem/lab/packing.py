"""Random non-overlapping placement of spheres/disks in a periodic cell.

Random sequential addition with a cell-list overlap check: particles are placed largest
first (easier to fit), at a packing fraction well below jamming (default 0.30 in 3D, 0.45
in 2D); the cell servo then compacts them to the target stress.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..engine.bodies import Particles
from ..engine.cell import box


@njit(cache=True)
def _rsa(radius, lengths, dim, seed, max_tries):
    np.random.seed(seed)
    n = radius.shape[0]
    pos = np.zeros((n, 3))
    rmax = radius.max()
    cut = 2.0 * rmax
    nb = np.ones(3, np.int64)
    for a in range(dim):
        nb[a] = max(1, int(lengths[a] / cut))
    nbins = nb[0] * nb[1] * nb[2]
    cap = 64
    bins = -np.ones((nbins, cap), np.int64)
    fill = np.zeros(nbins, np.int64)
    for i in range(n):
        placed = False
        for t in range(max_tries):
            x = np.zeros(3)
            for a in range(dim):
                x[a] = np.random.random() * lengths[a]
            b = np.zeros(3, np.int64)
            for a in range(3):
                b[a] = min(nb[a] - 1, int(x[a] / lengths[a] * nb[a])) if a < dim else 0
            ok = True
            zr = 1 if dim == 3 else 0
            for dx in range(-1, 2):
                for dy in range(-1, 2):
                    for dz in range(-zr, zr + 1):
                        cx = (b[0] + dx) % nb[0]
                        cy = (b[1] + dy) % nb[1]
                        cz = (b[2] + dz) % nb[2]
                        bi = (cx * nb[1] + cy) * nb[2] + cz
                        for m in range(fill[bi]):
                            j = bins[bi, m]
                            d2 = 0.0
                            for a in range(dim):
                                d = pos[j, a] - x[a]
                                d -= lengths[a] * round(d / lengths[a])
                                d2 += d * d
                            if d2 < (radius[i] + radius[j]) ** 2:
                                ok = False
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                bi = (b[0] * nb[1] + b[1]) * nb[2] + b[2]
                if fill[bi] >= cap:
                    continue
                bins[bi, fill[bi]] = i
                fill[bi] += 1
                for a in range(3):
                    pos[i, a] = x[a]
                placed = True
                break
        if not placed:
            return pos, i
    return pos, n


def random_packing(n: int, radius_range=(0.7e-3, 1.3e-3), *, dim: int = 3, density=2650.0,
                   packing_fraction: float | None = None, radii=None, seed: int = 0,
                   aspect=(1.0, 1.0, 1.0)):
    """n particles with radii uniform in ``radius_range`` (m), or the given ``radii``,
    placed at random without overlap in a periodic box. Returns (Particles, cell)."""
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    n = int(n)
    rng = np.random.default_rng(seed)
    if radii is None:
        lo, hi = map(float, radius_range)
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise ValueError(f"radius_range must satisfy 0 < r_min <= r_max, got {radius_range!r}")
        radii = rng.uniform(lo, hi, n)
    radii = np.asarray(radii, dtype=float)
    if radii.shape != (n,) or np.any(~np.isfinite(radii)) or np.any(radii <= 0):
        raise ValueError("radius must be finite and > 0 m for every particle")
    if packing_fraction is None:
        packing_fraction = 0.30 if dim == 3 else 0.45
    if not (0 < packing_fraction < (0.5 if dim == 3 else 0.7)):
        raise ValueError("packing_fraction for random placement must be in (0, 0.5) in 3D, "
                         f"(0, 0.7) in 2D, got {packing_fraction!r}")
    radii = np.sort(radii)[::-1].copy()
    solid = np.sum(4 / 3 * np.pi * radii ** 3) if dim == 3 else np.sum(np.pi * radii ** 2)
    asp = np.asarray(aspect[:dim], dtype=float)
    scale = (solid / packing_fraction / np.prod(asp)) ** (1.0 / dim)
    lengths = scale * asp
    full = np.ones(3)
    full[:dim] = lengths
    pos, placed = _rsa(radii, full, dim, int(seed) & 0x7FFFFFFF, 100000)
    if placed < n:
        raise ValueError(f"could not place particle {placed} of {n}: lower packing_fraction")
    perm = rng.permutation(n)
    return (Particles.create(dim, pos[perm], radii[perm], density), box(lengths, dim))
