"""The cell servo: the velocity gradient of the next step from the current stress, and the
stop conditions of a run. Both run inside the step kernel.

Stress control moves a component at gain·(σ − σ*)/(K dt) with K = (1/V) Σ kn n_a² l_a² the
current contact stiffness of the packing along that axis (compare Yade's
PeriTriaxController), capped at the maximum rate; constant mean stress shifts the stress
targets together; constant volume shares the volume change of the prescribed components
among the free normal ones multiplicatively, so the volume is constant to round-off.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numba import njit

from .cell import inverse3
from .layout import (A_STRESS, A_STIFF, A_UNBAL, A_NC, S_GAIN, S_MAXRATE, S_SMOOTH, S_CONSTP,
                     S_PTARGET, S_STOPMODE, S_STOPA, S_STOPB, S_STOPVAL, S_STOPDIR, S_TOLP,
                     S_TOLUNB, MODE_RATE, MODE_STRESS, MODE_VOLUME, STOP_NONE,
                     STOP_NORMAL_STRAIN, STOP_SHEAR_STRAIN)


@dataclass(frozen=True)
class ServoSettings:
    """Stress servo of the cell (compare Yade's PeriTriaxController).

    Each step a stress-controlled normal component moves at strain rate
    gain · (σ − σ*) / (K dt), with K = (1/V) Σ kn n_a² l_a² the current contact stiffness
    of the packing along that axis, capped at ``max_rate`` (1/s) and optionally smoothed
    (new = smoothing · old + (1 − smoothing) · servo).
    """
    gain: float = 0.05
    max_rate: float = 10.0
    smoothing: float = 0.0

    def __post_init__(self):
        if not (0 < self.gain <= 1):
            raise ValueError(f"servo gain must be in (0, 1], got {self.gain!r}")
        if not (self.max_rate > 0 and math.isfinite(self.max_rate)):
            raise ValueError(f"servo max_rate must be finite and > 0 1/s, got {self.max_rate!r}")
        if not (0 <= self.smoothing < 1):
            raise ValueError(f"servo smoothing must be in [0, 1), got {self.smoothing!r}")


@njit(cache=True, error_model="numpy")
def servo_rates(acc, lgrad, mode, target, rate, spar, dim, dt):
    """Velocity gradient for the next step from the current stress and the control mode."""
    gain = spar[S_GAIN]
    maxrate = spar[S_MAXRATE]
    beta = spar[S_SMOOTH]
    # stress targets, possibly shifted together to hold the mean stress
    tg = target.copy()
    if spar[S_CONSTP] > 0.0:
        ns = 0
        rest = dim * spar[S_PTARGET]
        for a in range(dim):
            if mode[a, a] == MODE_STRESS:
                ns += 1
                rest -= target[a, a]
            else:
                rest -= acc[A_STRESS + 4 * a]
        if ns > 0:
            c = rest / ns
            for a in range(dim):
                if mode[a, a] == MODE_STRESS:
                    tg[a, a] = target[a, a] + c
    new = np.zeros((3, 3))
    for a in range(3):
        for b in range(3):
            m = mode[a, b]
            if m == MODE_RATE:
                new[a, b] = rate[a, b]
            elif m == MODE_STRESS:
                if a == b:
                    k = acc[A_STIFF + a]
                else:
                    k = 0.25 * (acc[A_STIFF + a] + acc[A_STIFF + b])
                err = acc[A_STRESS + 3 * a + b] - tg[a, b]
                if k > 0.0:
                    r = gain * err / (k * dt)
                else:
                    r = maxrate if err > 0 else -maxrate
                if a != b:
                    r *= 0.5
                r = beta * lgrad[a, b] + (1.0 - beta) * r
                if r > maxrate:
                    r = maxrate
                elif r < -maxrate:
                    r = -maxrate
                new[a, b] = r
    # constant volume: the free normal components share the volume change exactly
    nv = 0
    prod = 1.0
    for a in range(dim):
        if mode[a, a] == MODE_VOLUME:
            nv += 1
        else:
            prod *= 1.0 + new[a, a] * dt
    if nv > 0:
        x = (math.pow(1.0 / prod, 1.0 / nv) - 1.0) / dt
        for a in range(dim):
            if mode[a, a] == MODE_VOLUME:
                new[a, a] = x
    for a in range(3):
        for b in range(3):
            lgrad[a, b] = new[a, b]
    return tg


@njit(cache=True, error_model="numpy")
def stop_reached(acc, h, h0, mode, tg, spar, dim):
    sm = int(spar[S_STOPMODE])
    if sm == STOP_NONE:
        return False
    if sm == STOP_NORMAL_STRAIN or sm == STOP_SHEAR_STRAIN:
        a = int(spar[S_STOPA])
        b = int(spar[S_STOPB])
        h0i = np.empty((3, 3))
        inverse3(h0, h0i)
        f = 0.0
        for k in range(3):
            f += h[a, k] * h0i[k, b]
        # normal: −ln F_aa (F = H H0⁻¹ stays upper triangular, so this is exactly the
        # integral of the prescribed rate, also under simple shear); shear: F_ab
        v = -math.log(f) if sm == STOP_NORMAL_STRAIN else f
        return (v - spar[S_STOPVAL]) * spar[S_STOPDIR] >= 0.0
    # equilibrium of the stress-controlled components (normal and shear, each within
    # tol · p of its target) and small unbalanced force
    pt = spar[S_PTARGET]
    for a in range(dim):
        for b in range(a, dim):
            if mode[a, b] == MODE_STRESS:
                if abs(acc[A_STRESS + 3 * a + b] - tg[a, b]) > spar[S_TOLP] * pt:
                    return False
    return acc[A_UNBAL] < spar[S_TOLUNB] and acc[A_NC] > 0
