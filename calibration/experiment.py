"""One data vocabulary for calibration: an :class:`Experiment` is a loading path, a series
and its provenance, whatever produced it (the DEM, the material-point driver, a paper).

Columns (``COLUMNS``), all **compression positive**, SI units:

* ``time`` s; ``stress`` (n, 3, 3) Pa and ``strain`` (n, 3, 3) tensor strain (off-diagonal =
  γ/2), dimensionless — optional for published tables, which rarely give tensors;
* ``p``, ``q`` Pa, ``eta`` = q/p, ``ev``, ``eq``, ``e`` void ratio, with the definitions of
  ``constitutive.paths.measure`` for the experiment's ``dim`` (3D p = tr σ/3,
  q = √(3/2 s:s); 2D p = (σ1+σ2)/2, q = σ1 − σ2 as seed 001);
* any extra column (``S`` the microstructure parameter of seed 000 eq. 1 in N/m,
  ``ea`` axial strain, energy terms ...) rides along in the same dict.

Fits see experiments through one seam: ``simulate(params, experiment) -> series`` (a dict
of the same columns, see :func:`calibration.fits.fit_curves` and
:func:`driver_simulator`), so the DEM, the constitutive driver or a closed form are
fitted the same way.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from grainlaw.constitutive import paths as P

__all__ = ["COLUMNS", "Experiment", "check_series", "path_from_meta", "driver_simulator"]

COLUMNS = ("time", "stress", "strain", "p", "q", "eta", "ev", "eq", "e")
TENSOR = ("stress", "strain")


def path_from_meta(segments) -> Optional[P.Path]:
    """Rebuild a ``constitutive.paths.Path`` from the ``asdict`` list a DEM run stores in
    ``meta["run"]["path"]``; None when that is missing or not readable."""
    if not segments:
        return None
    try:
        segs = []
        for d in segments:
            d = dict(d)
            end = d.get("end")
            if isinstance(end, dict):
                d["end"] = P.EndCondition(**end)
            d["strain_rate"] = tuple(tuple(x) for x in d.get("strain_rate", ()))
            d["stress"] = tuple(tuple(x) for x in d.get("stress", ()))
            segs.append(P.Segment(**d))
        return P.Path(tuple(segs))
    except (TypeError, ValueError, KeyError):
        return None


@dataclass(frozen=True)
class Experiment:
    """A loading path, its recorded series and where it came from.

    name : identifier used in every error message and report.
    series : dict column -> array (see module docstring); scalars (n,), tensors (n, 3, 3).
    path : the ``constitutive.paths.Path`` that was run (None for tables without one).
    provenance : source, e.g. {"source": "DEM", "meta": {...}} or
        {"paper": ..., "table": ..., "units": ..., "conditions": ...}.
    dim : 2 or 3 (which definitions of p, q, ε_v, ε_q the series uses).
    """
    name: str
    series: dict
    path: Optional[P.Path] = None
    provenance: dict = field(default_factory=dict)
    dim: int = 3

    def __post_init__(self):
        if self.dim not in (2, 3):
            raise ValueError(f"experiment {self.name!r}: dim must be 2 or 3, got {self.dim!r}")
        ser = {}
        for k, v in dict(self.series).items():
            a = np.asarray(v, dtype=float)
            if k in TENSOR and a.ndim != 3:
                raise ValueError(f"experiment {self.name!r}, column {k!r}: a tensor column "
                                 f"must have shape (n, 3, 3), got {a.shape}")
            ser[k] = a
        lens = {k: len(v) for k, v in ser.items() if v.ndim >= 1}
        if len(set(lens.values())) > 1:
            raise ValueError(f"experiment {self.name!r}: columns have different lengths "
                             f"{lens}")
        object.__setattr__(self, "series", ser)

    def __len__(self):
        return len(next(iter(self.series.values()))) if self.series else 0

    def __contains__(self, column):
        return column in self.series

    def column(self, name: str) -> np.ndarray:
        """The column ``name`` (ValueError naming the experiment when absent)."""
        if name == "ea" and name not in self.series:
            return self.axial_strain
        if name not in self.series:
            raise ValueError(f"experiment {self.name!r} has no column {name!r} "
                             f"(has: {', '.join(sorted(self.series))})")
        return self.series[name]

    @property
    def axial_strain(self) -> np.ndarray:
        """Axial strain (compression positive): column ``ea`` if given, else the strain
        tensor's component on the path's axial axis (default 3 in 3D, 2 in 2D)."""
        if "ea" in self.series:
            return self.series["ea"]
        ax = int(self.provenance.get("axis", 3 if self.dim == 3 else 2)) - 1
        return self.column("strain")[:, ax, ax]

    def select(self, mask, name: Optional[str] = None) -> "Experiment":
        """The rows where ``mask`` (bool array, index array or slice) holds."""
        m = mask if isinstance(mask, slice) else np.asarray(mask)
        return Experiment(name or self.name, {k: v[m] for k, v in self.series.items()},
                          self.path, dict(self.provenance), self.dim)

    def with_columns(self, **cols) -> "Experiment":
        """A copy with extra or replaced columns."""
        return Experiment(self.name, {**self.series, **cols}, self.path,
                          dict(self.provenance), self.dim)

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_result(cls, result, name: Optional[str] = None, path: Optional[P.Path] = None,
                    extra: Optional[dict] = None) -> "Experiment":
        """From a DEM ``Result`` (duck-typed: anything with ``.series`` (dict of arrays,
        dem/lab/record.py conventions) and ``.meta`` (dict)). The path is taken from
        ``meta["run"]["path"]`` when not given."""
        ser, meta = result.series, dict(getattr(result, "meta", {}) or {})
        cols = {k: ser[k] for k in COLUMNS if k in ser}
        for k in ("segment", "q_signed", "eta_signed", "Z", "Zm", "Zs"):
            if k in ser:
                cols[k] = ser[k]
        cols.update(extra or {})
        if path is None:
            path = path_from_meta((meta.get("run") or {}).get("path"))
        dim = int(meta.get("dim", 3))
        prov = dict(source="DEM", label=meta.get("label"), axis=meta.get("axis"),
                    n=meta.get("n"), seed=meta.get("seed"), git_revision=meta.get("git_revision"),
                    conventions=meta.get("conventions"))
        if prov["axis"] is None:
            prov["axis"] = 3 if dim == 3 else 2
        return cls(name or meta.get("label") or "dem", cols, path, prov, dim)

    @classmethod
    def from_driver(cls, res, path: P.Path, name: str = "driver",
                    provenance: Optional[dict] = None) -> "Experiment":
        """From a ``constitutive.driver.DriverResult`` of ``path``."""
        cols = {k: getattr(res, k) for k in COLUMNS}
        cols["segment"] = res.segment
        prov = dict(source="grainlaw.constitutive.driver", status=int(res.status), message=res.message)
        prov.update(provenance or {})
        return cls(name, cols, path, prov, path.dim)

    @classmethod
    def from_table(cls, name: str, columns: dict, *, path: Optional[P.Path] = None,
                   provenance: Optional[dict] = None, dim: int = 3) -> "Experiment":
        """From published numbers: ``columns`` in the units of the module docstring
        (convert kPa and % before calling), ``provenance`` with paper, table/figure,
        units and test conditions."""
        return cls(name, dict(columns), path, dict(provenance or {}), dim)


def check_series(exp: Experiment, columns, *, min_points: int = 2, monotonic=(),
                 positive=(), n_free: int = 0) -> None:
    """Refuse data a fit cannot use: ValueError naming the experiment and the column when
    a column is missing, empty, non-finite, shorter than ``min_points`` (or than
    ``n_free`` + 1 free parameters), not strictly monotonic (``monotonic`` columns) or
    not > 0 (``positive`` columns)."""
    for c in columns:
        a = np.asarray(exp.column(c), float)
        if a.size == 0:
            raise ValueError(f"experiment {exp.name!r}, column {c!r}: empty")
        if not np.all(np.isfinite(a)):
            i = int(np.argwhere(~np.isfinite(a.reshape(len(a), -1)))[0][0])
            raise ValueError(f"experiment {exp.name!r}, column {c!r}: non-finite value at "
                             f"row {i} (allowed: finite numbers)")
        if len(a) < min_points:
            raise ValueError(f"experiment {exp.name!r}, column {c!r}: {len(a)} points, too "
                             f"short (needs >= {min_points})")
        if n_free and len(a) <= n_free:
            raise ValueError(f"experiment {exp.name!r}, column {c!r}: {len(a)} points for "
                             f"{n_free} free parameters (needs more points than parameters)")
        if c in monotonic:
            d = np.diff(a)
            if not (np.all(d > 0) or np.all(d < 0)):
                i = int(np.argmax(d <= 0) if d[0] > 0 else np.argmax(d >= 0)) + 1
                raise ValueError(f"experiment {exp.name!r}, column {c!r}: not strictly "
                                 f"monotonic (turns at row {i})")
        if c in positive and np.any(a <= 0):
            raise ValueError(f"experiment {exp.name!r}, column {c!r}: values must be > 0 "
                             f"(min {a.min():.4g})")


def driver_simulator(build: Callable, *, n_steps: int = 60, dstrain: Optional[float] = None,
                     integrator: Optional[str] = None, initial: Optional[Callable] = None,
                     refine: int = 0, extrapolate: bool = False) -> Callable:
    """A ``simulate(params, experiment) -> series`` seam over the constitutive
    material-point driver (``constitutive.run_path``).

    build(params) -> ``CriticalStateModel``; params is a dict of floats (lmfit values).
    initial(model, params, experiment) -> (stress (6,), statev) in the soil convention;
    default: ``model.initial_state`` at the experiment's first p and void ratio e, q0 = 0,
    and OCR = params["OCR"] when that is a parameter (the model's default otherwise). ``n_steps``, ``dstrain``: increments as in
    ``constitutive.run_path``; ``dstrain=None`` takes the experiment's axial-strain range
    over ``n_steps`` (stiff DEM packings strain by 1e-4 where a soil strains by 1e-2).
    ``integrator``: None takes the model's own default (implicit for the Cam-clay family,
    explicit substepping for the sand model, which has no implicit return).
    A run that stops (status ≠ 0) is repeated up to ``refine`` times (default 0: a fit
    penalises such a run instead) with 4× more, 4×
    smaller increments: the driver's Newton on a mixed stress/strain control fails when a
    stiff model's stress changes by more than p in one increment.
    ``extrapolate``: the driver's Richardson extrapolation of n and 2n increments
    (``constitutive.run_path``), for models whose return is first order.
    The series returned has the driver's columns plus ``ea`` (strain on the path's axis)
    and ``status`` (0 when the whole path ran)."""
    from grainlaw.constitutive import run_path

    def simulate(params, exp: Experiment) -> dict:
        if exp.path is None:
            raise ValueError(f"experiment {exp.name!r} has no loading path to simulate")
        model = build(params)
        if initial is not None:
            sig, sv = initial(model, params, exp)
        else:
            e0 = float(exp.column("e")[0]) if "e" in exp else float(params.get("e0", 0.6))
            # OCR only where it is a parameter: the sand model's state is e and ψ, not OCR
            extra = {"OCR": float(params["OCR"])} if "OCR" in params else {}
            sig, sv = model.initial_state(p0=float(exp.column("p")[0]), e0=e0, **extra)
        ax = int(exp.provenance.get("axis") or (3 if exp.dim == 3 else 2)) - 1
        ds = dstrain
        if ds is None:
            ea = np.abs(exp.axial_strain) if "strain" in exp or "ea" in exp else np.array([1.0])
            ds = max(float(np.max(ea)), 1e-7) / n_steps
        # one material point: the batch kernel's threads only cost wake-ups (under load,
        # milliseconds per increment), so the driver runs on one
        import numba
        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            for level in range(refine + 1):
                f = 4 ** level
                res = run_path(model, exp.path, sig, sv, integrator=integrator,
                               n_steps=n_steps * f, dstrain=ds / f, extrapolate=extrapolate)
                if res.status == 0:
                    break
        finally:
            numba.set_num_threads(threads)
        out = {k: getattr(res, k) for k in COLUMNS}
        out["ea"] = res.strain[:, ax, ax]
        out["segment"] = np.asarray(res.segment)
        out["statev"] = np.asarray(res.statev)
        out["status"] = int(res.status)
        out["message"] = res.message
        return out

    return simulate
