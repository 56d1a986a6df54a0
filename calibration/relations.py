"""Closed-form relations used by the fits and by the published-data module (one home each).

Units and signs: stresses in Pa (or any one unit, the relations are homogeneous),
compression positive; angles in degrees; strains dimensionless, compression positive.

Sources
-------
* [000] the microstructure yield function paper (seed 000,
  /work/shared/seeds/000_*.txt): eqs. (2)-(3) power laws of ΔS, eq. (5) ΔS_p = ΔS_q,
  eq. (6) f = q/p − k (p_x/p − 1)^n with k = (k1/k2)^(1/n2), n = n1/n2; eq. (9) original
  Cam-clay; eq. (10) modified Cam-clay; §5.2 M = 6 sin φ/(3 − sin φ).
* M in extension, M_e = 6 sin φ/(3 + sin φ): the Mohr-Coulomb cone in triaxial extension
  (e.g. Wood 1990, *Soil behaviour and critical state soil mechanics*, §7.4).
* 2D (seed 001's p = (σ1+σ2)/2, q = σ1 − σ2): Mohr's circle gives sin φ = q/(2p) = η/2.
* Li & Wang (1998), J. Geotech. Geoenviron. Eng. 124(12): CSL e_c = Γ − λ (p/p_a)^ξ.
"""
from __future__ import annotations

import math

import numpy as np

from grainlaw.constitutive import csl as _csl
from grainlaw.constitutive.conventions import check_range

__all__ = ["combine_power_laws", "M_from_phi", "phi_from_M", "phi_from_ratio",
           "csl_power", "q_s_surface", "q_mcc",
           "q_occ", "q_surface", "eta_cs_s_surface", "shape_distance"]


def combine_power_laws(k1: float, n1: float, k2: float, n2: float) -> tuple[float, float]:
    """[000] eqs. (5)→(6): from ΔS_p/S0 = k1 (p_x/p − 1)^n1 and ΔS_q/S0 = k2 (q/p)^n2,
    ΔS_p = ΔS_q gives q/p = k (p_x/p − 1)^n with k = (k1/k2)^(1/n2), n = n1/n2.
    All four > 0 (k1, k2 in the same unit; they cancel)."""
    k1, n1, k2, n2 = (check_range(name, v, 0, math.inf, lo_open=True, hi_open=True)
                      for name, v in (("k1", k1), ("n1", n1), ("k2", k2), ("n2", n2)))
    return (k1 / k2) ** (1.0 / n2), n1 / n2


def M_from_phi(phi_deg: float, mode: str = "compression") -> float:
    """Critical stress ratio M = q/p from a friction angle φ (degrees, 0 < φ < 90).

    mode "compression": M = 6 sin φ/(3 − sin φ) ([000] §5.2); "extension":
    M = 6 sin φ/(3 + sin φ) (both ``constitutive.csl.stress_ratio_from_angle``);
    "2d": M = 2 sin φ (seed 001 invariants)."""
    phi = check_range("phi (degrees)", phi_deg, 0, 90, lo_open=True, hi_open=True)
    if mode == "2d":
        return 2 * math.sin(math.radians(phi))
    if mode not in ("compression", "extension"):
        raise ValueError(f"mode must be 'compression', 'extension' or '2d', got {mode!r}")
    return float(_csl.stress_ratio_from_angle(phi, mode))


def phi_from_M(M: float, mode: str = "compression") -> float:
    """Inverse of :func:`M_from_phi` (degrees); ``constitutive.csl.friction_angle`` for
    the triaxial modes, sin φ = M/2 in 2D (0 < M < 2)."""
    M = check_range("M", M, 0, math.inf, lo_open=True, hi_open=True)
    if mode == "2d":
        if M >= 2:
            raise ValueError(f"M = {M} is outside its allowed range (0, 2) in 2D")
        return math.degrees(math.asin(M / 2))
    return float(_csl.friction_angle(eta=M, mode=mode))


def phi_from_ratio(ratio: float) -> float:
    """Mobilised friction angle (degrees) from σ1/σ3 ≥ 1: sin φ = (R − 1)/(R + 1)
    (``constitutive.csl.friction_angle``)."""
    ratio = check_range("sigma1/sigma3", ratio, 0, math.inf, lo_open=True, hi_open=True)
    return float(_csl.friction_angle(ratio=ratio))


def csl_power(p, Gamma: float, lam: float, xi: float, p_a: float):
    """Li & Wang (1998): e_c = Γ − λ (p/p_a)^ξ (``constitutive.csl.PowerCSL``); p and p_a
    in the same unit."""
    return _csl.PowerCSL(Gamma, lam, xi, p_a).e_c(np.asarray(p, float))


def q_s_surface(p, px: float, k: float, n: float):
    """[000] eq. (6): q = k p (p_x/p − 1)^n on the S yield surface, 0 < p ≤ p_x."""
    p = np.asarray(p, float)
    return k * p * np.clip(px / p - 1.0, 0.0, None) ** n


def q_mcc(p, px: float, M: float):
    """[000] eq. (10): modified Cam-clay q = M p (p_x/p − 1)^0.5."""
    return q_s_surface(p, px, M, 0.5)


def q_occ(p, px: float, M: float):
    """[000] eq. (9): original Cam-clay q = M p ln(p_x/p), 0 < p ≤ p_x."""
    p = np.asarray(p, float)
    return M * p * np.log(np.clip(px / p, 1.0, None))


def q_surface(kind: str, p, px: float, **par):
    """q(p) of a yield surface: kind "S" (k, n), "MCC" (M) or "OCC" (M)."""
    if kind == "S":
        return q_s_surface(p, px, par["k"], par["n"])
    if kind == "MCC":
        return q_mcc(p, px, par["M"])
    if kind == "OCC":
        return q_occ(p, px, par["M"])
    raise ValueError(f"yield surface kind must be 'S', 'MCC' or 'OCC', got {kind!r}")


def eta_cs_s_surface(k: float, n: float) -> float:
    """Stress ratio where the associated S surface has dq/dp = 0 — its critical state:
    p_x/p = 1/(1 − n), η = k (n/(1 − n))^n (constitutive.SSurface.eta_cs)."""
    k = check_range("k", k, 0, math.inf, lo_open=True, hi_open=True)
    n = check_range("n", n, 0, 1, lo_open=True, hi_open=True)
    return k * (n / (1 - n)) ** n


def shape_distance(a: dict, b: dict, n_points: int = 400, normalise: bool = True) -> float:
    """Distance between two yield surfaces drawn with the same p_x: the RMS over
    p/p_x ∈ (0, 1) of the difference of q/p_x. With ``normalise`` (default) each curve
    is first divided by its own apex q_max, so that the size (k or M) drops out and only
    the *shape* counts; ``normalise=False`` compares the curves as drawn.

    a, b : {"kind": "S"|"MCC"|"OCC", parameters...}. Dimensionless, 0 for equal curves."""
    x = (np.arange(n_points) + 0.5) / n_points

    def shape(d):
        d = dict(d)
        y = q_surface(d.pop("kind"), x, 1.0, **d)
        return y / y.max() if normalise else y

    return float(np.sqrt(np.mean((shape(a) - shape(b)) ** 2)))
