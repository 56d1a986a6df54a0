"""Sample preparation for DEM element tests (2D disks and 3D spheres, periodic cell).

What is here
------------
* size distributions: :func:`uniform_radii` (uniform in a radius range) and
  :func:`mixture_radii` (discrete sizes mixed by number, area or volume fraction; seed 000:
  5 and 9 mm *diameter* disks mixed 3:2 by area);
* generation: random sequential addition (``method="rsa"``, ``dem.generate``) or the
  radius-expansion method of seed 001 (``method="expansion"``: the particles are created
  with radii reduced by a factor in the final cell, then their radii are restored in stages
  with the cell fixed and the packing cycled to rest);
* :func:`compact`: isotropic compaction (or swelling) to p0 under stress control until the
  equilibrium criterion holds (every normal stress within ``tol_stress`` · p0 of p0 and the
  unbalanced-force ratio below ``tol_unbalanced``);
* density control through the friction used during compaction, μ_prep (μ_prep = 0 gives
  the densest packing, seeds 002/004), :func:`search_mu_prep` to hit a target void ratio
  e0 within 0.005, and :func:`densification_index` / :func:`void_ratio_bounds` for
  I_D = (e_up − e)/(e_up − e_low) (seed 002);
* :func:`prepare`: generation, compaction and the switch to the test friction in one call,
  its parameters in the recipes of ``dem.lab.recipes`` (``Material``, ``Generation``,
  ``Compaction``, ``Stepping``) or as flat keywords;
* :class:`Sample`: a prepared packing (a ``dem.Simulation``) plus its preparation record;
  ``save``/``load`` through engine checkpoints (``.npz``) and a JSON side file, and
  ``copy`` so that one sample is sheared along many paths (seed 004).

Units and signs: SI; stresses in Pa, compression positive (as ``dem.engine``); radii in m;
densities in kg/m³. 2D disks have unit thickness (1 m): contact stiffness is N/m per metre
of thickness, so 2D tests at 50 kPa–1 MPa need kn ≈ 1e9 N/m (seed 001), whereas the 3D
"peri-triax" mm spheres use kn = 1e5 N/m.
"""
from __future__ import annotations

import copy as _copy
from dataclasses import dataclass, field
import json
import math
from pathlib import Path

import numpy as np

from ..engine import (Particles, ContactLaw, LinearNormal, CoulombTangential, Simulation,
                      ServoSettings)
from ..engine.simulation import STABLE_FRACTION
from .control import strain_rate_for_inertia
from .packing import random_packing
from .recipes import (Material, Generation, Compaction, Stepping, PREPARE_RECIPES, merge)
from grainlaw.constitutive.paths import measure

__all__ = ["uniform_radii", "mixture_radii", "generate", "make_law", "compact", "Sample",
           "prepare", "Material", "Generation", "Compaction", "Stepping", "search_mu_prep", "densification_index", "void_ratio_bounds",
           "PERI_TRIAX", "BIAXIAL_2D"]

#: the "peri-triax" scene of the engine issue (3D, mm spheres)
PERI_TRIAX = dict(dim=3, radius_range=(0.7e-3, 1.3e-3), density=2650.0, kn=1e5, ks=0.75e5,
                  mu=0.5, mu_prep=0.0, local_damping=0.2, dt=1.5076e-6, p0=100e3)
#: compaction time step / critical step of a frictionless compaction (``prepare``'s
#: prep_safety="auto"): the largest allowed, STABLE_FRACTION; frictionless compactions of
#: the peri-triax scene stayed stable up to 1.2 (docs/element_tests.md)
PREP_SAFETY = STABLE_FRACTION
#: 2D biaxial defaults after seed 001 (0.26–0.66 mm diameters, kn = ks = 1e9 N/m per m)
BIAXIAL_2D = dict(dim=2, radius_range=(0.13e-3, 0.33e-3), density=2650.0, kn=1e9, ks=1e9,
                  mu=0.5, mu_prep=0.0, local_damping=0.7, dt=None, p0=100e3)


def _rng(seed):
    return np.random.default_rng(seed)


def _check_dim(dim):
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")


def _check_n(n):
    if int(n) != n or n < 2:
        raise ValueError(f"n (number of particles) must be an integer >= 2, got {n!r}")
    return int(n)


def uniform_radii(n: int, radius_range, seed: int = 0) -> np.ndarray:
    """``n`` radii (m) uniform in ``radius_range = (r_min, r_max)``, 0 < r_min <= r_max."""
    n = _check_n(n)
    lo, hi = map(float, radius_range)
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise ValueError(f"radius_range must satisfy 0 < r_min <= r_max (m), got {radius_range!r}")
    return _rng(seed).uniform(lo, hi, n)


def mixture_radii(n: int, radii, fractions, *, by: str = "area", dim: int = 2) -> np.ndarray:
    """``n`` radii (m) of a discrete mixture.

    radii : the distinct radii (m, > 0). Seed 000 gives *diameters* 5 and 9 mm: pass
        radii (2.5e-3, 4.5e-3).
    fractions : relative amounts (> 0, normalised here), e.g. (3, 2).
    by : "number", "area" (2D solid area; for spheres read it as volume) or "volume".
        Fractions by area/volume are converted to particle counts with n_k ∝ f_k / r_k^dim
        (area of a disk ∝ r², volume of a sphere ∝ r³), rounded by largest remainder so
        the counts sum to n.
    """
    n = _check_n(n)
    _check_dim(dim)
    r = np.asarray(radii, dtype=float).ravel()
    f = np.asarray(fractions, dtype=float).ravel()
    if r.size < 1 or r.shape != f.shape:
        raise ValueError(f"radii and fractions must be sequences of equal length, got "
                         f"{r.size} and {f.size}")
    if np.any(~np.isfinite(r)) or np.any(r <= 0):
        raise ValueError(f"mixture radii must be finite and > 0 m, got {r.tolist()}")
    if np.any(~np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"mixture fractions must be finite and > 0, got {f.tolist()}")
    if by == "number":
        w = f
    elif by in ("area", "volume"):
        w = f / r ** dim
    else:
        raise ValueError(f"by must be 'number', 'area' or 'volume', got {by!r}")
    share = w / w.sum() * n
    counts = np.floor(share).astype(int)
    for k in np.argsort(-(share - counts))[: n - counts.sum()]:
        counts[k] += 1
    return np.repeat(r, counts)


def make_law(kn: float, ks: float, mu: float, *, normal_damping: float = 0.0) -> ContactLaw:
    """Linear spring–Coulomb contact law: kn, ks in N/m (2D: N/m per metre of thickness),
    friction coefficient mu >= 0, normal dashpot as a ratio of critical damping."""
    if not (math.isfinite(mu) and mu >= 0):
        raise ValueError(f"mu (friction coefficient) must be finite and >= 0, got {mu!r}")
    return ContactLaw(LinearNormal(kn=kn, damping=normal_damping), CoulombTangential(mu=mu, ks=ks))


def generate(n: int, *, dim: int = 3, radius_range=None, radii=None, density: float = 2650.0,
             seed: int = 0, method: str = "rsa", packing_fraction: float | None = None,
             law: ContactLaw | None = None, local_damping: float = 0.2,
             expansion_stages: int = 4, stage_steps: int = 2000):
    """Random non-overlapping particles in a periodic box. Returns ``(Particles, cell)``.

    radius_range : (r_min, r_max), m, uniform distribution; or ``radii`` (N,) m given
        (e.g. from :func:`mixture_radii`).
    method : "rsa" — random sequential addition at ``packing_fraction`` (default 0.30 3D,
        0.45 2D) in a gas-like state; "expansion" — seed 001's radius expansion: the final
        cell is sized for ``packing_fraction`` (default 0.58 3D, 0.80 2D, below jamming),
        particles are placed with radii shrunk to fit RSA, then the radii are restored in
        ``expansion_stages`` equal steps with the cell fixed, each followed by
        ``stage_steps`` steps of cycling (``law`` and ``local_damping`` used there;
        ``law`` is required for this method).
    """
    n = _check_n(n)
    _check_dim(dim)
    if radii is None:
        if radius_range is None:
            raise ValueError("give radius_range=(r_min, r_max) in m or radii")
        radii = uniform_radii(n, radius_range, seed)
    radii = np.asarray(radii, dtype=float)
    if radii.shape != (n,):
        raise ValueError(f"radii must have shape ({n},), got {radii.shape}")
    if method == "rsa":
        return random_packing(n, dim=dim, density=density, radii=radii, seed=seed,
                              packing_fraction=packing_fraction)
    if method != "expansion":
        raise ValueError(f"method must be 'rsa' or 'expansion', got {method!r}")
    if law is None:
        raise ValueError("method='expansion' needs the contact law (law=...) to cycle the packing")
    if int(expansion_stages) != expansion_stages or expansion_stages < 1:
        raise ValueError(f"expansion_stages must be an integer >= 1, got {expansion_stages!r}")
    phi = packing_fraction if packing_fraction is not None else (0.58 if dim == 3 else 0.80)
    phi_max = 0.64 if dim == 3 else 0.84
    if not (0 < phi < phi_max):
        raise ValueError(f"packing_fraction for the expansion method must be in (0, {phi_max}) "
                         f"(below random close packing), got {phi!r}")
    phi_rsa = 0.30 if dim == 3 else 0.45
    shrink = (phi_rsa / phi) ** (1.0 / dim) if phi > phi_rsa else 1.0
    parts, cell = random_packing(n, dim=dim, density=density, radii=radii * shrink, seed=seed,
                                 packing_fraction=min(phi, phi_rsa))
    # the cell of the small particles is already the final cell: restore radii in stages
    order_r = parts.radius / shrink
    pos = parts.positions
    for k in range(1, int(expansion_stages) + 1):
        s = shrink + (1.0 - shrink) * k / expansion_stages
        p = Particles.create(dim, pos, order_r * s, density)
        sim = Simulation(p, cell, law, local_damping=max(local_damping, 0.5), safety=0.3,
                         sort=False)
        sim.control(strain_rate={c: 0.0 for c in (("11", "22", "12") if dim == 2 else
                                                  ("11", "22", "33", "12", "13", "23"))})
        sim.run(int(stage_steps))
        pos = sim.positions
        pos -= np.floor(pos @ np.linalg.inv(cell).T) @ cell.T  # wrap into the cell
        if dim == 2:
            pos[:, 2] = 0.0
    return Particles.create(dim, pos, order_r, density), cell


def servo_rate_for_inertia(sim: Simulation, p0: float, inertia: float) -> float:
    """Strain rate (1/s) at inertia number I = ε̇ d √(ρ/p0) for the sample's mean diameter
    d and density ρ: the rate cap of a stress servo that keeps compaction quasi-static."""
    if not (math.isfinite(inertia) and 0 < inertia <= 0.1):
        raise ValueError(f"inertia number must be in (0, 0.1], got {inertia!r}")
    if not (math.isfinite(p0) and p0 > 0):
        raise ValueError(f"p0 must be a finite pressure > 0 Pa, got {p0!r}")
    dmean, rho = body_scale(sim)
    return strain_rate_for_inertia(inertia, dmean, rho, p0)


def body_scale(sim: Simulation) -> tuple[float, float]:
    """(d, ρ): the mean diameter (m) and density (kg/m³) over the rigid bodies — free
    spheres and clumps, a clump by its volume-equivalent diameter (its members are smaller
    than the grain) — the scales of the inertia number I = ε̇ d √(ρ/p)."""
    d = [2.0 * sim.particles.radius]
    rho = [sim.particles.density]
    c = sim.clumps
    if c is not None and c.n:
        v = c.volume
        d.append((6.0 * v / math.pi) ** (1.0 / 3.0) if sim.dim == 3 else 2.0 * np.sqrt(v / math.pi))
        rho.append(c.density)
    d = np.concatenate(d)
    rho = np.concatenate(rho)
    if d.size == 0:
        raise ValueError("the simulation holds no bodies (no spheres, no clumps)")
    return float(d.mean()), float(rho.mean())


#: packing fraction up to which the gas is compressed fast: below the jamming fraction of the
#: preparation friction, so that the load-bearing network forms later, at the quasi-static
#: rate (the fast gas collides: Z ≈ 1.6 at 0.50 with μ = 1, 2.3 at 0.57 frictionless, with
#: 0.01–0.25 p0 of collisional stress; jammed would be Z ≈ 4 and 6). Frictional spheres
#: jam down to random loose packing, ~0.55 (Silbert 2010, Soft Matter 6, 2918; Jerkins et
#: al. 2008, PRL 101, 018301: 0.550), disks ~0.76: 0.50 and 0.70 (``APPROACH_FRACTION``).
#: Frictionless spheres jam only at random close packing, ~0.64 (O'Hern et al. 2003, PRE
#: 68, 011306): their approach goes on to 0.57 (``APPROACH_FRACTION_FRICTIONLESS``:
#: fewer compaction steps, the same mean e0; the figures are in docs/performance.md).
APPROACH_FRACTION = {3: 0.50, 2: 0.70}
APPROACH_FRACTION_FRICTIONLESS = {3: 0.57, 2: 0.70}


def approach_fraction_for(dim: int, mu: float) -> float:
    """The default packing fraction at which the fast approach of :func:`compact` stops
    for contact friction ``mu`` (the preparation friction μ_prep)."""
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    if not (math.isfinite(mu) and mu >= 0):
        raise ValueError(f"mu must be a finite friction coefficient >= 0, got {mu!r}")
    table = APPROACH_FRACTION_FRICTIONLESS if mu == 0.0 else APPROACH_FRACTION
    return table[dim]


def _check_fraction(phi):
    if not (0 < phi < 1):
        raise ValueError(f"approach_fraction must be in (0, 1), got {phi!r}")


def approach(sim: Simulation, p0: float, fraction: float, inertia: float = 1e-2, *,
             max_steps: int = 2_000_000, bar=None) -> int:
    """Compress the gas of ``sim`` isotropically, under strain-rate control at the rate of
    inertia number ``inertia`` for the pressure p0 (Pa; :func:`servo_rate_for_inertia`),
    until its packing fraction is ``fraction`` (nothing to do when it is already as
    dense). Returns the steps used. The first stage of :func:`compact`, and of
    ``clump_packing.compact_clumps``; ``bar``: a :class:`CompactionBar` or None."""
    _check_fraction(fraction)
    rate = servo_rate_for_inertia(sim, p0, inertia)
    s0 = sim.step
    phi0 = 1.0 - sim.porosity
    if phi0 < fraction:
        comps = ("11", "22") if sim.dim == 2 else ("11", "22", "33")
        eps = math.log(fraction / phi0) / sim.dim   # per axis, compression positive
        sim.control(strain_rate={c: rate for c in comps})
        if bar is not None:
            bar.approach(sim.strain()[0, 0], eps)
        sim.run(int(max_steps), until=("strain", "11", sim.strain()[0, 0] + eps),
                callback=None if bar is None else bar.update)
    return sim.step - s0


def compact(sim: Simulation, p0: float, *, tol_stress: float = 0.005,
            tol_unbalanced: float = 0.01, max_steps: int = 2_000_000,
            approach_inertia: float | None = 1e-2, approach_fraction: float | None = None,
            progress: bool = False, shear_free: bool = True) -> int:
    """Isotropic compaction (or swelling) of ``sim`` to mean stress p0 (Pa, > 0) under stress
    control; stops when every normal stress is within ``tol_stress`` · p0 of p0 and the
    unbalanced-force ratio is below ``tol_unbalanced``. Returns the steps used; raises
    RuntimeError when ``max_steps`` are not enough.

    Two stages. From the random gas most steps are contact-free and only the servo's rate
    cap limits them, so the *approach* compresses the gas isotropically at the strain rate
    of inertia number ``approach_inertia`` (default 1e-2, ten times the usual cap) until
    the packing fraction reaches ``approach_fraction`` (default
    :func:`approach_fraction_for` the current friction: 0.50 in 3D, 0.70 in 2D; 0.57 for
    frictionless spheres, which jam only near 0.64). The settling holds the shear stresses at zero too
    (``shear_free``, see ``Simulation.control_isotropic``; the cell shears by up to ~1 %),
    so that the sample is isotropic, not only its normal stresses; the equilibrium test
    then covers them as well. ``shear_free=False`` servos the normal stresses only (the
    behaviour before 2026-12-17). The contact network then forms at the sample's own quasi-static
    servo (``sim.servo``, I = 1e-3 by default). Jamming at the fast rate instead would make
    the void ratio depend on the rate: measured, e0 then stops growing monotonically with
    the preparation friction μ_prep. ``approach_inertia=None`` skips the approach.
    """
    if not (math.isfinite(p0) and p0 > 0):
        raise ValueError(f"p0 must be a finite pressure > 0 Pa, got {p0!r}")
    if not (0 < tol_stress < 1):
        raise ValueError(f"tol_stress must be in (0, 1), got {tol_stress!r}")
    if not (0 < tol_unbalanced < 1):
        raise ValueError(f"tol_unbalanced must be in (0, 1), got {tol_unbalanced!r}")
    s0 = sim.step
    bar = CompactionBar(sim, p0, tol_stress, tol_unbalanced) if progress else None
    if approach_inertia is not None:
        phi1 = (approach_fraction_for(sim.dim, sim.law.mu) if approach_fraction is None
                else approach_fraction)
        _check_fraction(phi1)
        # worth it only from a gas (no stress yet) and above the servo's own rate cap
        if (servo_rate_for_inertia(sim, p0, approach_inertia) > sim.servo.max_rate
                and np.all(np.diag(sim.stress) < tol_stress * p0)):
            approach(sim, p0, phi1, approach_inertia, max_steps=max_steps, bar=bar)
    left = int(max_steps) - (sim.step - s0)
    sim.control_isotropic(p0, shear_free=shear_free)  # as Simulation.compact, with our bar
    if bar is not None:
        bar.settle()
    status = "not run"
    try:
        status = sim.run(max(left, 0), until=("equilibrium", tol_stress, tol_unbalanced),
                         callback=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close(sim.step - s0, status == "stopped")
    if status != "stopped":
        raise RuntimeError(f"compaction to p0 = {p0:g} Pa did not reach equilibrium in "
                           f"{max_steps} steps (stress {np.diag(sim.stress)[:sim.dim]} Pa, "
                           f"unbalanced force {sim.unbalanced_force:.3g})")
    return sim.step - s0


def numba_cache_cold(*dispatchers) -> bool:
    """True when none of the Numba ``dispatchers`` (``@njit(cache=True)`` functions) is
    compiled in this process and none has a current entry in Numba's on-disk cache: the
    next call compiles. Unknown (a Numba without these internals) counts as warm."""
    try:
        for d in dispatchers:
            if d.overloads or d._cache._cache_file._load_index():
                return False
        return True
    except Exception:  # noqa: BLE001 - a notice is never worth a failure
        return False


def compile_notice(sim=None, stream=None) -> bool:
    """Print one line when the engine's step kernel is about to be compiled for the first
    time on this machine (cold Numba cache: ~25 s per compilation, then cached on disk).
    Returns whether it printed."""
    import sys
    from ..engine import step as _step
    from ..engine.contact import ContactLaw
    lp = tuple((sim.law if sim is not None else ContactLaw()).to_array())
    import numba
    from ..engine.simulation import PARALLEL_MIN_PARTICLES
    bodies = sim is not None and sim.n_bodies > 0
    # auto mode with threads to share runs the parallel compilation only (also on one thread)
    parallel = (numba.get_num_threads() > 1
                and (sim is None or sim.n >= PARALLEL_MIN_PARTICLES))
    kernel = _step.kernel(parallel, lp, bodies=bodies)
    if not numba_cache_cold(kernel):
        return False
    print(f"compiling the DEM kernel, once: ~{40 if parallel else 25} s of CPU (Numba "
          "caches it for later runs)", file=stream or sys.stderr, flush=True)
    return True


class CompactionBar:
    """The preparation's progress bar (tqdm, 0–100 %): the fast approach counts to 20 % by
    strain, then the settling counts towards equilibrium — the distance
    d = max(stress error / tol_stress, unbalanced ratio / tol_unbalanced), done at d ≤ 1,
    shown as log(d_start/d)/log(d_start) of the way — rather than towards a step cap
    (``max_steps``: the ETA of 2,000,000 steps read hours). Use ``update`` as the
    ``callback`` of ``Simulation.run``."""

    APPROACH = 20.0

    def __init__(self, sim, p0, tol_stress, tol_unbalanced):
        from tqdm.auto import tqdm
        compile_notice(sim)
        self.p0, self.tol = p0, (tol_stress, tol_unbalanced)
        self.stage, self.d0, self.n = "approach", None, 0.0
        self.bar = tqdm(total=100.0, desc=f"preparing {sim.n} {'disks' if sim.dim == 2 else 'spheres'}",
                        unit="%", dynamic_ncols=True,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}{postfix}]")

    def approach(self, start, eps):
        self.stage, self.eps0, self.eps = "approach", start, eps

    def settle(self):
        self.stage, self.d0 = "settle", None

    def update(self, sim):
        st = np.diag(sim.stress)[:sim.dim]
        p = float(st.mean())
        if self.stage == "approach":
            frac = (sim.strain()[0, 0] - self.eps0) / self.eps if self.eps > 0 else 1.0
            n = self.APPROACH * min(max(frac, 0.0), 1.0)
        else:
            d = max(float(np.max(np.abs(st - self.p0))) / (self.tol[0] * self.p0),
                    sim.unbalanced_force / self.tol[1], 1.0)
            self.d0 = d if self.d0 is None else max(self.d0, d)
            frac = 1.0 if self.d0 <= 1.0 else math.log(self.d0 / d) / math.log(self.d0)
            n = self.APPROACH + (100.0 - self.APPROACH) * frac
        self.n = max(self.n, n)  # never backwards: the stress overshoots and returns
        self.bar.n = round(self.n, 1)
        self.bar.set_postfix_str(f"p={p / 1e3:.4g}/{self.p0 / 1e3:.4g} kPa "
                                 f"unbalanced={sim.unbalanced_force:.3f}", refresh=False)
        self.bar.refresh()

    def close(self, done: int, reached: bool):
        if reached:
            self.bar.n = 100.0
        self.bar.set_postfix_str(f"{done} steps", refresh=False)
        self.bar.close()


@dataclass
class Sample:
    """A prepared packing ready for shearing: the simulation (compacted, at rest, friction
    set to the test value, strain reference marked) and ``meta``, the record of how it was
    made (all parameters, seed, e0, Z0, ...)."""
    sim: Simulation
    meta: dict = field(default_factory=dict)

    @property
    def dim(self) -> int:
        return self.sim.dim

    @property
    def e0(self) -> float:
        return float(self.meta.get("e0", self.sim.void_ratio))

    def copy(self) -> "Sample":
        """An independent copy (shearing the copy leaves this sample as it is)."""
        return Sample(_copy.deepcopy(self.sim), _copy.deepcopy(self.meta))

    def save(self, path) -> Path:
        """Checkpoint ``path`` (.npz) and ``path`` with suffix .json for ``meta``."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.sim.save_checkpoint(path)
        from .store import write_json
        write_json(path.with_suffix(".json"), self.meta)
        return path

    @classmethod
    def load(cls, path) -> "Sample":
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        sim = Simulation.load_checkpoint(path)
        js = path.with_suffix(".json")
        meta = json.loads(js.read_text()) if js.exists() else {}
        return cls(sim, meta)


def prepare(n: int = 2000, *, dim: int = 3, p0: float = 100e3,
            material: Material | None = None, generation: Generation | None = None,
            compaction: Compaction | None = None, stepping: Stepping | None = None,
            seed: int = 0, threads: int | None = None, progress: bool = False,
            **flat) -> Sample:
    """Generate, compact isotropically to ``p0`` with friction ``mu_prep``, switch the
    friction to ``mu`` and mark the strain reference. Returns a :class:`Sample`.

    n : number of particles (>= 2); dim : 2 (disks) or 3 (spheres); p0 : the isotropic
    pressure, Pa (> 0); seed : of the sizes and positions; threads : Numba threads
    (results do not depend on it); progress : a progress bar.

    The rest comes in four recipes (``dem.lab.recipes``, each checked when made):

    * ``material`` — :class:`~dem.lab.recipes.Material`: density (kg/m³), kn, ks (N/m),
      the test's friction mu, normal_damping, local_damping;
    * ``generation`` — :class:`~dem.lab.recipes.Generation`: radius_range, radii or
      mixture, method, packing_fraction;
    * ``compaction`` — :class:`~dem.lab.recipes.Compaction`: mu_prep, prep_safety,
      tol_stress, tol_unbalanced, max_steps, servo, inertia_prep, approach_inertia,
      approach_fraction, shear_free;
    * ``stepping`` — :class:`~dem.lab.recipes.Stepping`: the test's dt (s) and safety.

    Each field is also a flat keyword, ``prepare(500, mu_prep=0.3, kn=2e5)``, that
    overrides the field of a recipe given beside it (``search_mu_prep`` varies mu_prep that
    way); a keyword that names no field is a TypeError.

    Defaults follow the "peri-triax" scene in 3D (radii 0.7–1.3 mm, kn = 1e5 N/m,
    ks = 0.75e5 N/m, Cundall damping 0.2) and seed 001 in 2D (radii 0.13–0.33 mm,
    kn = ks = 1e9 N/m per metre of thickness, damping 0.7).

    mixture : optional dict ``{"radii": (...), "fractions": (...), "by": "area"}`` (see
        :func:`mixture_radii`), e.g. seed 000: ``{"radii": (2.5e-3, 4.5e-3),
        "fractions": (3, 2), "by": "area"}``.
    mu_prep : friction coefficient during compaction (>= 0): 0 gives the densest sample;
        larger values give looser ones (see :func:`search_mu_prep`).
    servo : servo for the compaction; default gain 0.05 and max_rate from the inertia number
        ``inertia_prep``: max_rate = I_prep · √(p0/ρ) / d_mean (1/s; 3.07 1/s for the
        peri-triax scene at I_prep = 1e-3).
    shear_free : hold the shear stresses at zero while settling (default), so that the
        sample is isotropic: ``meta["eta0"]`` is its q/p (all six components).
    dt, safety : the test's time step, s (default: the scene's, else ``safety`` × the
        critical step); the returned sample runs at it.
    prep_safety : the compaction's time step as a fraction of the critical step (at most
        ``dem.engine.simulation.STABLE_FRACTION``), never below the test's ``dt``; None
        compacts at the test's dt; "auto" (default): ``PREP_SAFETY`` = 0.7 when μ_prep = 0,
        else the test's dt. A frictionless compaction ends in the same static equilibrium
        whatever its step: over seeds 0–9 (N = 2000, the peri-triax scene,
        docs/element_tests.md) 0.7 instead of 0.5 gives the same e0 (0.5376 ± 0.0026 against
        0.5372 ± 0.0039), Z0, q/p, peak and critical-state strength in 33 % fewer steps
        (0.5 against the scene's 0.335: 35 % fewer). A
        frictional one does not: with μ_prep = 1 the larger step gave e0 0.005 denser on
        each of seeds 0–3 (μ_prep = 0.3: no shift), so it keeps the test's step unless asked.
    approach_inertia : the servo's rate cap while the gas is compressed towards p0 (see
        :func:`compact`; None: the whole compaction at ``inertia_prep``), up to the packing
        fraction ``approach_fraction``.

    ``meta`` records every field under its flat name, as before the recipes.
    """
    n = _check_n(n)
    _check_dim(dim)
    if not (math.isfinite(p0) and p0 > 0):
        raise ValueError(f"p0 must be a finite pressure > 0 Pa, got {p0!r}")
    r = merge("prepare", PREPARE_RECIPES, dict(material=material, generation=generation,
                                               compaction=compaction, stepping=stepping), flat)
    mat, gen, com, stp = r["material"], r["generation"], r["compaction"], r["stepping"]
    radius_range, radii, mixture = gen.radius_range, gen.radii, gen.mixture
    method, packing_fraction = gen.method, gen.packing_fraction
    density, kn, ks, mu = mat.density, mat.kn, mat.ks, mat.mu
    normal_damping, local_damping = mat.normal_damping, mat.local_damping
    dt, safety = stp.dt, stp.safety
    mu_prep, prep_safety, servo = com.mu_prep, com.prep_safety, com.servo
    tol_stress, tol_unbalanced, max_steps = com.tol_stress, com.tol_unbalanced, com.max_steps
    inertia_prep, approach_inertia = com.inertia_prep, com.approach_inertia
    approach_fraction, shear_free = com.approach_fraction, com.shear_free
    base = PERI_TRIAX if dim == 3 else BIAXIAL_2D
    kn = base["kn"] if kn is None else kn
    ks = base["ks"] if ks is None else ks
    local_damping = base["local_damping"] if local_damping is None else local_damping
    if dt is None and dim == 3 and radius_range is None and radii is None and mixture is None \
            and kn == PERI_TRIAX["kn"] and density == PERI_TRIAX["density"]:
        dt = PERI_TRIAX["dt"]
    prep_safety = _prep_safety(prep_safety, mu_prep)
    if mixture is not None:
        radii = mixture_radii(n, mixture["radii"], mixture["fractions"],
                              by=mixture.get("by", "area"), dim=dim)
        _rng(seed).shuffle(radii)
    if radii is None and radius_range is None:
        radius_range = base["radius_range"]
    law_prep = make_law(kn, ks, mu_prep, normal_damping=normal_damping)
    parts, cell = generate(n, dim=dim, radius_range=radius_range, radii=radii, density=density,
                           seed=seed, method=method, packing_fraction=packing_fraction,
                           law=law_prep, local_damping=local_damping)
    if servo is None:
        if not (math.isfinite(inertia_prep) and 0 < inertia_prep <= 0.1):
            raise ValueError(f"inertia_prep must be in (0, 0.1], got {inertia_prep!r}")
        dmean = 2.0 * float(parts.radius.mean())
        servo = ServoSettings(gain=0.05,
                              max_rate=strain_rate_for_inertia(inertia_prep, dmean, density, p0))
    sim = Simulation(parts, cell, law_prep, local_damping=local_damping, dt=dt, safety=safety,
                     servo=servo, threads=threads)
    dt_test = sim.dt
    if prep_safety is not None:
        sim.dt = max(dt_test, prep_safety * sim.dt_critical)
    dt_prep = sim.dt
    try:
        steps = compact(sim, p0, tol_stress=tol_stress, tol_unbalanced=tol_unbalanced,
                        max_steps=max_steps, approach_inertia=approach_inertia,
                        approach_fraction=approach_fraction, progress=progress,
                        shear_free=shear_free)
    finally:
        sim.dt = dt_test
    sim.set_friction(mu)
    sim.mark_reference()
    co = sim.coordination()
    meta = dict(n=n, dim=dim, p0=p0, radius_range=None if radius_range is None else
                list(map(float, radius_range)), mixture=mixture, density=density, kn=kn, ks=ks,
                mu=mu, mu_prep=mu_prep, normal_damping=normal_damping,
                local_damping=local_damping, dt=sim.dt, dt_critical=sim.dt_critical,
                safety=safety, dt_prep=dt_prep, prep_safety=prep_safety, seed=seed,
                method=method, packing_fraction=packing_fraction,
                tol_stress=tol_stress, tol_unbalanced=tol_unbalanced,
                approach_inertia=approach_inertia, approach_fraction=approach_fraction,
                shear_free=shear_free, servo_prep=dict(gain=servo.gain, max_rate=servo.max_rate,
                                smoothing=servo.smoothing),
                compaction_steps=steps, e0=sim.void_ratio, porosity0=sim.porosity,
                Z0=co["Z"], Zm0=co["Zm"], stress0=np.diag(sim.stress)[:dim].tolist(),
                eta0=measure("eta", sim.stress, np.zeros((3, 3)), dim=dim),
                mean_diameter=float(2 * sim.radius.mean()), threading=sim.threading())
    return Sample(sim, meta)


def _prep_safety(prep_safety, mu_prep):
    """``prepare``'s prep_safety resolved ("auto": PREP_SAFETY when frictionless) and checked."""
    if isinstance(prep_safety, str):
        if prep_safety != "auto":
            raise ValueError(f"prep_safety must be a fraction of the critical step in (0, "
                             f"{STABLE_FRACTION}], None or 'auto', got {prep_safety!r}")
        return PREP_SAFETY if mu_prep == 0 else None
    if prep_safety is not None and not (math.isfinite(prep_safety)
                                        and 0 < prep_safety <= STABLE_FRACTION):
        raise ValueError(f"prep_safety (compaction time step / critical step) must be in "
                         f"(0, {STABLE_FRACTION}], got {prep_safety!r}")
    return prep_safety


def densification_index(e: float, e_up: float, e_low: float) -> float:
    """I_D = (e_up − e)/(e_up − e_low) (seed 002), with e_up the loosest and e_low the densest
    void ratio after isotropic compaction to the same pressure: 0 loosest, 1 densest."""
    if not (e_up > e_low):
        raise ValueError(f"e_up must be > e_low, got e_up={e_up!r}, e_low={e_low!r}")
    return float((e_up - e) / (e_up - e_low))


def void_ratio_bounds(*, mu_loose: float = 1.0, **prepare_kw) -> dict:
    """Densest (μ_prep = 0) and loosest (μ_prep = ``mu_loose``; seed 002 raises μ_prep until
    e no longer changes, about 1 for spheres) void ratios at the same p0, same particles
    and seed. Returns ``{"e_low", "e_up", "dense", "loose"}`` (the two Samples)."""
    if not (math.isfinite(mu_loose) and mu_loose > 0):
        raise ValueError(f"mu_loose must be finite and > 0, got {mu_loose!r}")
    prepare_kw.pop("mu_prep", None)
    dense = prepare(mu_prep=0.0, **prepare_kw)
    loose = prepare(mu_prep=mu_loose, **prepare_kw)
    return dict(e_low=dense.e0, e_up=loose.e0, dense=dense, loose=loose)


def search_mu_prep(e_target: float, *, tol: float = 0.005, mu_max: float = 1.0,
                   max_iter: int = 12, **prepare_kw) -> Sample:
    """The sample whose void ratio after compaction is within ``tol`` of ``e_target``, found
    by bisection (regula falsi on the bracket) on μ_prep ∈ [0, ``mu_max``]; e0 grows with
    μ_prep. ``prepare_kw`` go to :func:`prepare` (same particles and seed each time).
    Raises ValueError when e_target is outside [e0(0) − tol, e0(mu_max) + tol], RuntimeError
    when ``max_iter`` compactions do not suffice. ``meta["mu_search"]`` lists (μ_prep, e0)."""
    if not (math.isfinite(e_target) and e_target > 0):
        raise ValueError(f"e_target must be a finite void ratio > 0, got {e_target!r}")
    if not (0 < tol < 1):
        raise ValueError(f"tol must be in (0, 1), got {tol!r}")
    prepare_kw.pop("mu_prep", None)
    hist = []

    def ev(mu):
        s = prepare(mu_prep=mu, **prepare_kw)
        hist.append((float(mu), s.e0))
        return s

    lo_s = ev(0.0)
    if abs(lo_s.e0 - e_target) <= tol:
        lo_s.meta["mu_search"] = hist
        return lo_s
    if e_target < lo_s.e0:
        raise ValueError(f"e_target = {e_target:.4f} is below the densest void ratio "
                         f"{lo_s.e0:.4f} (mu_prep = 0) at p0; allowed range "
                         f"[{lo_s.e0 - tol:.4f}, e0(mu_max)]")
    hi_s = ev(mu_max)
    if abs(hi_s.e0 - e_target) <= tol:
        hi_s.meta["mu_search"] = hist
        return hi_s
    if e_target > hi_s.e0:
        raise ValueError(f"e_target = {e_target:.4f} is above the loosest void ratio "
                         f"{hi_s.e0:.4f} reached with mu_prep = mu_max = {mu_max}; allowed "
                         f"range [{lo_s.e0:.4f}, {hi_s.e0 + tol:.4f}] (raise mu_max)")
    a, ea, b, eb = 0.0, lo_s.e0, float(mu_max), hi_s.e0
    for it in range(max_iter):
        # interpolate in the bracket, kept away from its ends
        t = (e_target - ea) / (eb - ea) if eb != ea else 0.5
        t = min(max(t, 0.15), 0.85)
        mu = a + t * (b - a)
        s = ev(mu)
        if abs(s.e0 - e_target) <= tol:
            s.meta["mu_search"] = hist
            return s
        if s.e0 < e_target:
            a, ea = mu, s.e0
        else:
            b, eb = mu, s.e0
    raise RuntimeError(f"search_mu_prep: no mu_prep within {max_iter} compactions gave "
                       f"e0 = {e_target} ± {tol}; tried {hist}")
