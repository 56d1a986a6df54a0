"""Recipes: the parameters of :func:`dem.lab.samples.prepare` and :func:`dem.lab.runner.run`
in small frozen groups, each checked when it is made.

``prepare(n, dim=, p0=, material=, generation=, compaction=, stepping=, seed=, ...)``:

* :class:`Material` — the grains and their contact law (density, kn, ks, μ, dashpot) and the
  Cundall damping the sample runs with;
* :class:`Generation` — the particle sizes and how they are placed in the cell;
* :class:`Compaction` — how the gas is compacted to p0 (μ_prep, tolerances, rates);
* :class:`Stepping` — the time step the sample is tested at.

``run(sample, path, recording=, driving=, ...)``:

* :class:`Recording` — when rows and contact snapshots are taken;
* :class:`Driving` — how fast the path is driven and how its stresses are held.

Every field is also a flat keyword of its function (``prepare(..., mu_prep=0.3)``), the
shortcut the recipes were made from; a flat keyword overrides the field of a recipe given
beside it, and a keyword that names no field is a ``TypeError`` (``merge``). A bad value is
a ``ValueError`` naming the field and its allowed range, raised when the recipe is made —
before any particle is generated or any step runs. Units: SI (m, kg/m³, N/m, Pa, s, 1/s).
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math

import numpy as np

from grainlaw.constitutive.conventions import check_range
from ..engine.servo import ServoSettings
from ..engine.simulation import STABLE_FRACTION

__all__ = ["Material", "Generation", "Compaction", "Stepping", "Recording", "Driving",
           "merge", "PREPARE_RECIPES", "RUN_RECIPES"]

def _optional_positive(name, value, unit):
    if value is not None:
        check_range(name, value, 0.0, math.inf, lo_open=True, unit=unit)


@dataclass(frozen=True)
class Material:
    """The grains and their contact law (linear spring, Coulomb friction).

    density : grain density, kg/m³ (> 0).
    kn, ks : normal and tangential contact stiffness, N/m (2D: N/m per metre of
        thickness), > 0; None: the scene's (3D peri-triax 1e5 and 0.75e5; 2D seed 001 1e9).
    mu : the test's contact friction coefficient (>= 0), set after compaction.
    normal_damping : normal dashpot as a ratio of critical damping, in [0, 1].
    local_damping : Cundall local damping of the sample, in [0, 1); None: the scene's
        (3D 0.2, 2D 0.7).
    """
    density: float = 2650.0
    kn: float | None = None
    ks: float | None = None
    mu: float = 0.5
    normal_damping: float = 0.0
    local_damping: float | None = None

    def __post_init__(self):
        check_range("density", self.density, 0.0, math.inf, lo_open=True, unit="kg/m³")
        _optional_positive("kn", self.kn, "N/m")
        _optional_positive("ks", self.ks, "N/m")
        check_range("mu (test friction coefficient)", self.mu, 0.0)
        check_range("normal_damping (ratio of critical)", self.normal_damping, 0.0, 1.0)
        if self.local_damping is not None:
            check_range("local_damping", self.local_damping, 0.0, 1.0, hi_open=True)


@dataclass(frozen=True)
class Generation:
    """The particle sizes and their placement (``dem.lab.samples.generate``).

    Sizes: at most one of ``radius_range`` = (r_min, r_max), m, uniform; ``radii``, the n
    radii, m (kept as a tuple of floats); ``mixture``, a dict ``{"radii": (...),
    "fractions": (...), "by": "area"}`` (``samples.mixture_radii``). None of them: the
    scene's range (3D 0.7–1.3 mm, 2D 0.13–0.33 mm).
    method : "rsa" (random sequential addition, a gas) or "expansion" (seed 001's radius
        expansion in the final cell).
    packing_fraction : of the generated packing, in (0, 1); None: the method's default.
    """
    radius_range: tuple | None = None
    radii: tuple | None = None
    mixture: dict | None = None
    method: str = "rsa"
    packing_fraction: float | None = None

    def __post_init__(self):
        given = [k for k in ("radius_range", "radii", "mixture") if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"give only one of radius_range, radii, mixture (got {given})")
        if self.radius_range is not None:
            try:
                lo, hi = map(float, self.radius_range)
            except (TypeError, ValueError):
                raise ValueError(f"radius_range must be (r_min, r_max) in m, got "
                                 f"{self.radius_range!r}") from None
            if not (0 < lo <= hi and math.isfinite(hi)):
                raise ValueError(f"radius_range must satisfy 0 < r_min <= r_max (m), got "
                                 f"{self.radius_range!r}")
            object.__setattr__(self, "radius_range", (lo, hi))
        if self.radii is not None:
            r = np.asarray(self.radii, dtype=float).ravel()
            if r.size < 2 or not np.all(np.isfinite(r)) or np.any(r <= 0):
                raise ValueError("radii must be at least 2 finite radii > 0 m")
            object.__setattr__(self, "radii", tuple(r.tolist()))
        if self.mixture is not None:
            if not (isinstance(self.mixture, dict) and "radii" in self.mixture
                    and "fractions" in self.mixture):
                raise ValueError(f"mixture must be a dict with 'radii' (m) and 'fractions' "
                                 f"(and optionally 'by'), got {self.mixture!r}")
        if self.method not in ("rsa", "expansion"):
            raise ValueError(f"method must be 'rsa' or 'expansion', got {self.method!r}")
        if self.packing_fraction is not None:
            check_range("packing_fraction", self.packing_fraction, 0.0, 1.0,
                        lo_open=True, hi_open=True)


@dataclass(frozen=True)
class Compaction:
    """How the gas is compacted isotropically to p0 (``dem.lab.samples.compact``).

    mu_prep : contact friction during compaction (>= 0): 0 gives the densest sample.
    prep_safety : the compaction's time step / critical step, in (0, 0.7], never below the
        test's dt; None: the test's dt; "auto": ``samples.PREP_SAFETY`` (0.7) when
        mu_prep = 0, else the test's dt.
    tol_stress, tol_unbalanced : the equilibrium that ends it: every controlled stress
        within tol_stress · p0 of its target, unbalanced-force ratio below tol_unbalanced;
        both in (0, 1).
    max_steps : steps allowed (integer >= 1); more raise RuntimeError.
    servo : ``ServoSettings`` of the settling; None: gain 0.05, max_rate from
        ``inertia_prep``.
    inertia_prep : inertia number of the servo's rate cap (without ``servo``), in (0, 0.1].
    approach_inertia : inertia number of the fast approach of the gas, in (0, 0.1]; None:
        no approach.
    approach_fraction : packing fraction where the approach stops, in (0, 1); None: the
        default for μ_prep (``samples.approach_fraction_for``).
    shear_free : hold the shear stresses at zero while settling (an isotropic sample).
    """
    mu_prep: float = 0.0
    prep_safety: float | str | None = "auto"
    tol_stress: float = 0.005
    tol_unbalanced: float = 0.01
    max_steps: int = 2_000_000
    servo: ServoSettings | None = None
    inertia_prep: float = 1e-3
    approach_inertia: float | None = 1e-2
    approach_fraction: float | None = None
    shear_free: bool = True

    def __post_init__(self):
        check_range("mu_prep (friction during compaction)", self.mu_prep, 0.0)
        if isinstance(self.prep_safety, str):
            if self.prep_safety != "auto":
                raise ValueError(f"prep_safety must be a fraction of the critical step in "
                                 f"(0, {STABLE_FRACTION}], None or 'auto', got "
                                 f"{self.prep_safety!r}")
        elif self.prep_safety is not None:
            check_range("prep_safety (compaction time step / critical step)",
                        self.prep_safety, 0.0, STABLE_FRACTION, lo_open=True)
        check_range("tol_stress", self.tol_stress, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range("tol_unbalanced", self.tol_unbalanced, 0.0, 1.0, lo_open=True,
                    hi_open=True)
        _check_steps("max_steps", self.max_steps)
        if self.servo is not None and not isinstance(self.servo, ServoSettings):
            raise ValueError(f"servo must be a ServoSettings or None, got {self.servo!r}")
        check_range("inertia_prep", self.inertia_prep, 0.0, 0.1, lo_open=True)
        if self.approach_inertia is not None:
            check_range("approach_inertia (inertia number)", self.approach_inertia, 0.0, 0.1,
                        lo_open=True)
        if self.approach_fraction is not None:
            check_range("approach_fraction", self.approach_fraction, 0.0, 1.0, lo_open=True,
                        hi_open=True)
        if not isinstance(self.shear_free, (bool, np.bool_)):
            raise ValueError(f"shear_free must be True or False, got {self.shear_free!r}")


@dataclass(frozen=True)
class Stepping:
    """The time step the sample is tested at (the compaction's: ``Compaction.prep_safety``).

    dt : s, > 0; None: the scene's (3D peri-triax 1.5076e-6 s), else ``safety`` × the
        critical step. Above the engine's stability limit it is refused by ``Simulation``.
    safety : fraction of the critical step when ``dt`` is None, in (0, 0.7].
    """
    dt: float | None = None
    safety: float = 0.25

    def __post_init__(self):
        _optional_positive("dt (time step)", self.dt, "s")
        check_range("safety (time step / critical step)", self.safety, 0.0, STABLE_FRACTION,
                    lo_open=True)


@dataclass(frozen=True)
class Recording:
    """When ``run`` records (``dem.lab.record``).

    record_every : steps between records (int >= 1), or a float > 0: strain of the test
        quantity between records; None: 400 records over each straining segment.
    snapshots : values of ``snapshot_quantity`` at which contact networks are saved
        (0 = before shearing); kept as a tuple of floats.
    snapshot_quantity : e.g. "e33" or "g13"; None: the path's first strain end quantity.
    """
    record_every: int | float | None = None
    snapshots: tuple = ()
    snapshot_quantity: str | None = None

    def __post_init__(self):
        r = self.record_every
        if isinstance(r, (int, np.integer)) and not isinstance(r, bool):
            if r < 1:
                raise ValueError(f"record_every must be >= 1 step, got {r!r}")
        elif r is not None:
            check_range("record_every (strain between records)", r, 0.0, math.inf,
                        lo_open=True)
        try:
            snaps = tuple(float(s) for s in self.snapshots)
        except (TypeError, ValueError):
            raise ValueError(f"snapshots must be a sequence of numbers, got "
                             f"{self.snapshots!r}") from None
        object.__setattr__(self, "snapshots", snaps)
        if self.snapshot_quantity is not None and not isinstance(self.snapshot_quantity, str):
            raise ValueError(f"snapshot_quantity must be a quantity name such as 'e33', got "
                             f"{self.snapshot_quantity!r}")


@dataclass(frozen=True)
class Driving:
    """How ``run`` drives the path (``dem.lab.control``).

    inertia : target inertia number I (> 0) with ``rate="inertia"`` (above 1e-2 the test is
        not quasi-static: a RuntimeWarning).
    rate : "inertia" (the rate from I) or "path" (the path's rates as given).
    max_rate : cap of the strain rate, 1/s (> 0).
    servo : ``ServoSettings`` while a segment runs; None: gain 0.8, max_rate 10·ε̇.
    integral : integral correction of the stress targets between records (>= 0; 0: off).
    equilibrium_tol : (stress error / p*, unbalanced-force ratio) that end a stress-driven
        segment, each > 0.
    max_steps : steps per segment before it is abandoned with a RuntimeWarning (>= 1).
    """
    inertia: float = 1e-3
    rate: str = "inertia"
    max_rate: float = 100.0
    servo: ServoSettings | None = None
    integral: float = 0.3
    equilibrium_tol: tuple = (0.005, 0.01)
    max_steps: int = 50_000_000

    def __post_init__(self):
        if self.rate not in ("inertia", "path"):
            raise ValueError(f"rate must be 'inertia' or 'path', got {self.rate!r}")
        if not (_finite(self.inertia) and self.inertia > 0):
            raise ValueError(f"inertia (target inertia number) must be finite and > 0, got "
                             f"{self.inertia!r}")
        if not (_finite(self.max_rate) and self.max_rate > 0):
            raise ValueError(f"max_rate must be finite and > 0 1/s, got {self.max_rate!r}")
        if self.servo is not None and not isinstance(self.servo, ServoSettings):
            raise ValueError(f"servo must be a ServoSettings or None, got {self.servo!r}")
        check_range("integral (fraction of the stress error)", self.integral, 0.0)
        try:
            tol = [float(t) for t in self.equilibrium_tol]
        except (TypeError, ValueError):
            tol = []
        if len(tol) != 2 or not all(math.isfinite(t) and t > 0 for t in tol):
            raise ValueError(f"equilibrium_tol must be (stress error / p*, unbalanced ratio), "
                             f"both > 0, got {self.equilibrium_tol!r}")
        _check_steps("max_steps", self.max_steps)


def _finite(x) -> bool:
    try:
        return math.isfinite(x)
    except TypeError:
        return False


def _check_steps(name, value):
    try:
        ok = int(value) == value and value >= 1
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ValueError(f"{name} must be an integer >= 1 (steps), got {value!r}")


#: ``prepare``'s recipe keywords and their classes
PREPARE_RECIPES = {"material": Material, "generation": Generation, "compaction": Compaction,
                   "stepping": Stepping}
#: ``run``'s recipe keywords and their classes
RUN_RECIPES = {"recording": Recording, "driving": Driving}


def merge(function: str, table: dict, given: dict, flat: dict) -> dict:
    """The recipes of ``function`` with its flat keywords applied: ``given`` maps a recipe
    keyword to the recipe passed (or None: the defaults), ``flat`` the other keywords, each
    of which must name a field of one recipe (it overrides that field); returns
    ``{keyword: recipe}``. An unknown keyword is a ``TypeError`` naming it, as Python's
    own; a recipe of the wrong class is a ``TypeError`` too."""
    owner = {f.name: key for key, cls in table.items() for f in fields(cls)}
    unknown = [k for k in flat if k not in owner]
    if unknown:
        raise TypeError(f"{function}() got an unexpected keyword argument {unknown[0]!r} "
                        f"(the flat keywords are the fields of "
                        f"{', '.join(c.__name__ for c in table.values())})")
    out = {}
    for key, cls in table.items():
        r = given.get(key)
        if r is None:
            r = cls()
        elif not isinstance(r, cls):
            raise TypeError(f"{function}(): {key} must be a {cls.__name__}, got "
                            f"{type(r).__name__}")
        mine = {k: v for k, v in flat.items() if owner[k] == key}
        out[key] = replace(r, **mine) if mine else r
    return out
