"""The engine's state: every array the step kernel reads or writes, named once.

``EngineState`` is what a checkpoint stores, what grows when the pair arrays are full and
what the kernel receives: ``as_kernel_tuple()`` hands its fields to the step kernel as one
``KernelState`` named tuple (a Numba-typed tuple with one field per dataclass field, made
from the dataclass once, so that a field added here reaches the kernel by name;
``tests/dem/test_engine.py`` checks that the kernel reads exactly these fields).
Per-thread scratch is not state and lives in ``Simulation``.
"""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, field, fields
import operator

import numpy as np

from .layout import (HIST_ROWS, O_ROWS, PAIR_ROWS, S_SIZE, A_SIZE, A_VOL, A_REBUILD,
                     A_NPAIRS, BCOLS, MCOLS, BSCOLS)


def _pair(doc, axis=0):
    # arrays with one row (axis 0) or column (axis 1) per pair: they are re-allocated when
    # the pairs outgrow them
    return field(metadata={"pair_axis": axis, "doc": doc})


def _fixed(doc):
    return field(metadata={"pair_axis": None, "doc": doc})


@dataclass
class EngineState:
    """Arrays of one simulation (SI units; the layouts are named in ``dem.engine.layout``)."""
    pdat: np.ndarray = _fixed("(n, PCOLS) position, radius, fluctuating velocity, mass, "
                              "angular velocity, inertia")
    inv: np.ndarray = _fixed("(n, 2) 1/m, 1/I")
    frc: np.ndarray = _fixed("(n, 6) net force and torque of the last step, N, N m")
    disp: np.ndarray = _fixed("(n, 3) non-affine displacement since the last list build, m")
    pij: np.ndarray = _pair("(cap, 3) int32: i, j, periodic image of each listed pair")
    hs: np.ndarray = _pair("(HIST_ROWS, cap) contact history (shear force, rolling moment, "
                           "viscous force)", axis=1)
    o: np.ndarray = _pair("(O_ROWS, cap) force on j, torques on i and j of the last step", axis=1)
    adj: np.ndarray = _pair("(cap,) int32: pairs in which a particle is j (CSR, see adj_off)")
    pair_off: np.ndarray = _fixed("(n + 1,) CSR offsets of the pairs by i")
    adj_off: np.ndarray = _fixed("(n + 1,) CSR offsets of ``adj``")
    new_ij: np.ndarray = _pair("(cap, 3) int32 scratch of the list build")
    new_off: np.ndarray = _fixed("(n + 1,) scratch of the list build")
    h: np.ndarray = _fixed("(3, 3) cell vectors as columns, m")
    hstart: np.ndarray = _fixed("(3, 3) reference cell of the strains (mark_reference)")
    hbuild: np.ndarray = _fixed("(3, 3) cell at the last list build")
    lgrad: np.ndarray = _fixed("(3, 3) velocity gradient of the cell, 1/s (tension positive)")
    mode: np.ndarray = _fixed("(3, 3) int64 control mode per component (MODE_*)")
    target: np.ndarray = _fixed("(3, 3) stress targets, Pa, compression positive")
    rate: np.ndarray = _fixed("(3, 3) prescribed velocity gradient, 1/s")
    spar: np.ndarray = _fixed("(S_SIZE,) servo and stop parameters (S_*)")
    acc: np.ndarray = _fixed("(A_SIZE,) accumulators: step, time, energies, stress, ... (A_*)")
    grp: np.ndarray = _fixed("(n,) int64 rigid group of each sphere: its own row for a free "
                             "sphere, the first member row of its clump for a member (pairs "
                             "of one group are never listed)")
    bdat: np.ndarray = _fixed("(nb, BCOLS) clump bodies: centre, velocity, mass, quaternion, "
                              "body-frame angular momentum, principal moments, spin (B*)")
    mdat: np.ndarray = _fixed("(nm, MCOLS) clump members: principal-frame offset, periodic "
                              "image (M_*); member m is pdat row n - nm + m")
    boff: np.ndarray = _fixed("(nb + 1,) int64 CSR offsets of each body's members in mdat")
    bsum: np.ndarray = _fixed("(nb, BSCOLS) force, torque and branch correction of each body "
                              "in the last step (BS_*)")

    @classmethod
    def new(cls, pdat: np.ndarray, inv: np.ndarray, h: np.ndarray, volume: float,
            capacity: int, bodies=None) -> "EngineState":
        """``bodies``: (bdat, mdat, boff, grp) of rigid clumps whose members are the last
        rows of ``pdat``; None for spheres only."""
        n = pdat.shape[0]
        bodies = bodies or cls.no_bodies(n)
        bdat, mdat, boff, grp = bodies
        s = cls(pdat=pdat, grp=grp, bdat=bdat, mdat=mdat, boff=boff,
                bsum=np.zeros((bdat.shape[0], BSCOLS)), inv=inv, frc=np.zeros((n, 6)), disp=np.zeros((n, 3)),
                pair_off=np.zeros(n + 1, np.int64), adj_off=np.zeros(n + 1, np.int64),
                new_off=np.zeros(n + 1, np.int64), h=h.copy(), hstart=h.copy(),
                hbuild=h.copy(), lgrad=np.zeros((3, 3)), mode=np.zeros((3, 3), np.int64),
                target=np.zeros((3, 3)), rate=np.zeros((3, 3)), spar=np.zeros(S_SIZE),
                acc=np.zeros(A_SIZE), **cls._pair_arrays(capacity))
        s.acc[A_VOL] = volume
        s.acc[A_REBUILD] = 1.0  # build the list at the first step
        return s

    @staticmethod
    def no_bodies(n: int) -> tuple:
        return (np.zeros((0, BCOLS)), np.zeros((0, MCOLS)), np.zeros(1, np.int64),
                np.arange(n, dtype=np.int64))

    @staticmethod
    def _pair_arrays(cap: int) -> dict:
        return dict(pij=np.zeros((cap, PAIR_ROWS), np.int32), hs=np.zeros((HIST_ROWS, cap)),
                    o=np.zeros((O_ROWS, cap)), adj=np.zeros(cap, np.int32),
                    new_ij=np.zeros((cap, PAIR_ROWS), np.int32))

    @classmethod
    def names(cls) -> tuple:
        return tuple(f.name for f in fields(cls))

    def arrays(self) -> tuple:
        """The fields in order: the kernel's state arguments."""
        return tuple(getattr(self, f.name) for f in fields(self))

    def as_kernel_tuple(self) -> "KernelState":
        """The fields as one ``KernelState`` named tuple: the step kernel's state argument
        (built for each kernel call: ``grow`` and a reorder replace arrays)."""
        return _kernel_tuple(self)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def npairs(self) -> int:
        return int(self.acc[A_NPAIRS])

    @property
    def capacity(self) -> int:
        return self.pij.shape[0]

    def grow(self, needed: int) -> None:
        """Re-allocate the pair arrays for at least ``needed`` pairs, keeping the listed ones."""
        cap = int(needed * 1.2) + 64
        new = self._pair_arrays(cap)
        k = self.npairs
        for f in fields(self):
            axis = f.metadata["pair_axis"]
            if axis is None:
                continue
            old = getattr(self, f.name)
            if axis == 1:
                new[f.name][:, :k] = old[:, :k]
            else:
                new[f.name][:k] = old[:k]
            setattr(self, f.name, new[f.name])

    @classmethod
    def from_dict(cls, d: dict) -> "EngineState":
        if "grp" not in d:  # a checkpoint without the clump arrays holds spheres only
            d = dict(d)
            n = d["pdat"].shape[0]
            nb = cls.no_bodies(n)
            d.update(grp=nb[3], bdat=nb[0], mdat=nb[1], boff=nb[2], bsum=np.zeros((0, BSCOLS)))
        missing = [k for k in cls.names() if k not in d]
        if missing:
            raise ValueError(f"checkpoint lacks the engine arrays {missing}")
        return cls(**{k: d[k] for k in cls.names()})


#: the step kernel's view of an ``EngineState``: the same fields, in the same order, as a
#: named tuple (Numba passes a tuple of arrays to a compiled function; a dataclass it
#: cannot). Defined at module level so that Numba's on-disk cache finds the class by name.
KernelState = namedtuple("KernelState", EngineState.names())
_get_fields = operator.attrgetter(*EngineState.names())


def _kernel_tuple(s: EngineState) -> KernelState:
    # once per kernel call: attrgetter rather than dataclasses.fields (6 µs against 1)
    return tuple.__new__(KernelState, _get_fields(s))
