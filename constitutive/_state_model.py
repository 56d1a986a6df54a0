"""What the state-parameter models (constitutive.norsand, constitutive.casm) share on the
Python side: validation of their parameters against documented bounds, the CSL object of
their flat CSL fields, and the hooks of :func:`constitutive.model.update_batch` and
:func:`constitutive.run_path` (``nstatv``, ``batch_kernel``, ``check_statev``,
``yield_value``).

Parameters are plain dataclass fields of floats with their bounds in the class attribute
``BOUNDS`` (name -> (lo, hi), open intervals unless listed in ``CLOSED``), so that a fit
(lmfit) can take ``BOUNDS`` as its parameter limits and rebuild a model with
``dataclasses.replace(model, **values)`` or ``Model.from_dict``.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .conventions import check_range
from .csl import LinearCSL, PowerCSL
from .model import batch_yield

INF = math.inf


class StateModel:
    """Mixin of the state-parameter models (see the module docstring)."""

    BOUNDS: dict = {}
    CLOSED: frozenset = frozenset()
    driver_rtol = 1e-10
    e_index = 1

    def _check_bounds(self):
        for name, (lo, hi) in self.BOUNDS.items():
            closed = name in self.CLOSED
            check_range(name, getattr(self, name), lo, hi, lo_open=not closed,
                        hi_open=not closed)
        for name in ("maxit", "max_subdivisions"):
            v = getattr(self, name)
            lo, hi = (1, 200) if name == "maxit" else (0, 20)
            if not (isinstance(v, (int, np.integer)) and lo <= v <= hi):
                raise ValueError(f"{name} = {v!r} must be an integer in [{lo}, {hi}]")
        check_range("tol", self.tol, 0.0, 1e-4, lo_open=True, hi_open=True)

    @classmethod
    def from_dict(cls, d):
        """Model from a dict of field values (unknown keys: ValueError naming them)."""
        names = {f.name for f in dataclasses.fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise ValueError(f"unknown parameter(s) {bad} for {cls.__name__}; allowed: "
                             f"{sorted(names)}")
        return cls(**d)

    def parameters(self) -> dict:
        """The material parameters (the fields named in ``BOUNDS``) as a dict."""
        return {k: getattr(self, k) for k in self.BOUNDS}

    @property
    def csl(self):
        """The critical-state line of the flat fields Gamma, lam, xi, p_ref: a
        :class:`LinearCSL` (xi = 0) or a :class:`PowerCSL` (p_ref = p_a)."""
        if self.xi == 0.0:
            return LinearCSL(self.Gamma, self.lam, "e", self.p_ref)
        return PowerCSL(self.Gamma, self.lam, self.xi, self.p_ref)

    @staticmethod
    def csl_fields(line) -> dict:
        """The flat fields (Gamma, lam, xi, p_ref) of a LinearCSL or PowerCSL."""
        if isinstance(line, LinearCSL):
            lam = line.lam if line.base == "e" else line.lam / math.log(10.0)
            return dict(Gamma=line.Gamma, lam=lam, xi=0.0, p_ref=line.p_ref)
        if isinstance(line, PowerCSL):
            return dict(Gamma=line.Gamma, lam=line.lam, xi=line.xi, p_ref=line.p_a)
        raise ValueError("csl must be a LinearCSL or a PowerCSL")

    def psi(self, e, p):
        """State parameter psi = e - e_c(p) (Been & Jefferies 1985), p in Pa."""
        return self.csl.psi(e, p)

    def batch_kernel(self, integrator=None, n=None):
        """(kernel, props) for :func:`constitutive.model.update_batch` of ``n`` points
        (None: many; fewer than ``_kernels.PARALLEL_MIN_POINTS``: the serial kernel)."""
        if integrator not in (None, "implicit"):
            raise ValueError(f"integrator must be 'implicit' (or None) for "
                             f"{type(self).__name__}, got {integrator!r}")
        from ._kernels import serial_for
        return self._kernel(serial_for(n)), self.props

    def check_statev(self, statev):
        sv = np.atleast_2d(statev)
        if np.any(sv[:, 0] <= 0):
            raise ValueError(f"statev {self.statev_names[0]} (index 0, Pa) must be > 0 "
                             "(allowed range (0, inf))")
        if np.any(sv[:, 1] <= 0):
            raise ValueError("statev e (index 1, void ratio) must be > 0 (allowed range "
                             "(0, inf))")

    def yield_value(self, stress, statev) -> np.ndarray:
        """Yield function of soil-convention stresses (0 on the surface, < 0 inside)."""
        return batch_yield(self._yield_kernel(), stress, statev, self.props)
