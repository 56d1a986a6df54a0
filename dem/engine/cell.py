"""Periodic cell: H is a 3×3 matrix whose columns are the cell vectors (m).

The cell deforms homogeneously under a velocity gradient L (1/s, tension positive in the
continuum sense: L = ∂v/∂x), H ← (I + L dt) H, and particles follow the same affine map
plus their own (fluctuating) motion. Compression, extension and simple shear are all the
same mechanism: only L differs. In 2D the third cell vector is (0, 0, 1 m) and never moves.

Strain measures here are *soil-mechanics* quantities, compression positive: the negative
of the continuum strain of the deformation gradient F = H H0⁻¹.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


def box(lengths, dim: int = 3) -> np.ndarray:
    """Rectangular cell with edge lengths (m); in 2D give two lengths."""
    lengths = np.asarray(lengths, dtype=float).ravel()
    if len(lengths) != dim or not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
        raise ValueError(f"cell lengths must be {dim} finite values > 0 m, got {lengths.tolist()}")
    h = np.eye(3)
    h[:dim, :dim] = np.diag(lengths)
    return h


def validate(h: np.ndarray, dim: int) -> np.ndarray:
    h = np.array(h, dtype=float)
    if h.shape != (3, 3) or not np.all(np.isfinite(h)):
        raise ValueError("cell must be a finite 3x3 matrix of cell vectors (columns), m")
    if dim == 2 and (np.any(h[2, :2] != 0) or np.any(h[:2, 2] != 0) or h[2, 2] != 1.0):
        raise ValueError("a 2D cell must have third column (0, 0, 1) and H[2, :2] = 0")
    if volume(h, dim) <= 0 or np.linalg.det(h) <= 0:
        raise ValueError("cell must have a positive volume (right-handed cell vectors)")
    return h


def volume(h: np.ndarray, dim: int) -> float:
    """m³ (2D: area × 1 m)."""
    return float(abs(np.linalg.det(h if dim == 3 else h[:2, :2])))


def displacement_gradient(h, h0) -> np.ndarray:
    """F − I = (H − H0) H0⁻¹, formed from the difference so that it is exactly zero at the
    reference cell (and free of cancellation at small strains) for any cell shape."""
    h0 = np.asarray(h0)
    return (np.asarray(h) - h0) @ np.linalg.inv(h0)


def deformation_gradient(h, h0) -> np.ndarray:
    return np.eye(3) + displacement_gradient(h, h0)


def log_strain(h, h0) -> np.ndarray:
    """Logarithmic (Hencky) strain, compression positive: −½ ln(F Fᵀ)."""
    f = deformation_gradient(h, h0)
    w, v = np.linalg.eigh(f @ f.T)
    return -(v * (0.5 * np.log(w))) @ v.T


def engineering_strain(h, h0) -> np.ndarray:
    """Small-strain tensor, compression positive: −sym(F − I)."""
    g = displacement_gradient(h, h0)
    return -0.5 * (g + g.T)


# ---- 3×3 helpers for the kernels -----------------------------------------------------------
@njit(cache=True, error_model="numpy")
def inverse3(h, out):
    a, b, c = h[0, 0], h[0, 1], h[0, 2]
    d, e, f = h[1, 0], h[1, 1], h[1, 2]
    g, hh, i = h[2, 0], h[2, 1], h[2, 2]
    det = a * (e * i - f * hh) - b * (d * i - f * g) + c * (d * hh - e * g)
    out[0, 0] = (e * i - f * hh) / det
    out[0, 1] = (c * hh - b * i) / det
    out[0, 2] = (b * f - c * e) / det
    out[1, 0] = (f * g - d * i) / det
    out[1, 1] = (a * i - c * g) / det
    out[1, 2] = (c * d - a * f) / det
    out[2, 0] = (d * hh - e * g) / det
    out[2, 1] = (b * g - a * hh) / det
    out[2, 2] = (a * e - b * d) / det
    return det


@njit(cache=True, error_model="numpy")
def face_thickness(h, axis):
    """Distance between the two cell faces spanned by the other two cell vectors."""
    a1 = (axis + 1) % 3
    a2 = (axis + 2) % 3
    cx = h[1, a1] * h[2, a2] - h[2, a1] * h[1, a2]
    cy = h[2, a1] * h[0, a2] - h[0, a1] * h[2, a2]
    cz = h[0, a1] * h[1, a2] - h[1, a1] * h[0, a2]
    vol = abs(h[0, axis] * cx + h[1, axis] * cy + h[2, axis] * cz)
    return vol / math.sqrt(cx * cx + cy * cy + cz * cz)
