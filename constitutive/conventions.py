"""Sign, ordering and invariant conventions -- the ONE place where they are defined.

Voigt order (Abaqus): 11, 22, 33, 12, 13, 23.

* Stress vectors hold the tensor components (s11, s22, s33, s12, s13, s23).
* Strain vectors hold *engineering* shear strains (e11, e22, e33, g12, g13, g23),
  g_ij = 2 e_ij, so that sigma . eps (plain dot product) is the work density.
* Mandel vectors (for norms and eigen-analysis) scale the shear entries by sqrt(2) for both.

Sign conventions
----------------
* **FE side** (``update(..., convention="fe")``, Abaqus UMAT): tension positive.
* **Soil side** (everything inside the kernels, ``constitutive.paths``, the driver):
  compression positive, sigma_soil = -sigma_fe, eps_soil = -eps_fe.
  The tangent d(dsigma)/d(deps) is the same matrix in both conventions (both signs flip).
  :func:`fe_to_soil` / :func:`soil_to_fe` are the only conversion functions.

Invariants (soil side, compression positive)
---------------------------------------------
p = tr(sigma)/3, s = sigma - p I, q = sqrt(3/2 s:s), eta = q/p,
sin(3 theta) = (3 sqrt(3)/2) J3 / J2^(3/2) with J2 = s:s/2, J3 = det s, so that
theta = +30 deg in triaxial compression (sigma1 > sigma2 = sigma3) and -30 deg in triaxial
extension. Strain invariants: eps_v = tr(eps), eps_q = sqrt(2/3 e:e), e = eps - eps_v/3 I.
"""
from __future__ import annotations

import numpy as np

VOIGT = ("11", "22", "33", "12", "13", "23")
_IJ = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
MANDEL_W = np.array([1.0, 1.0, 1.0, np.sqrt(2.0), np.sqrt(2.0), np.sqrt(2.0)])


def fe_to_soil(x):
    """FE (tension positive) -> soil (compression positive), for stresses or strains
    (vectors or tensors, any leading batch shape). The one conversion of the package."""
    return -np.asarray(x, dtype=float)


def soil_to_fe(x):
    """Soil (compression positive) -> FE (tension positive). Inverse of :func:`fe_to_soil`."""
    return -np.asarray(x, dtype=float)


def stress_to_tensor(v):
    """Voigt stress vector(s) (..., 6) -> symmetric tensor(s) (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    t = np.empty(v.shape[:-1] + (3, 3))
    for k, (i, j) in enumerate(_IJ):
        t[..., i, j] = v[..., k]
        t[..., j, i] = v[..., k]
    return t


def tensor_to_stress(t):
    """Symmetric tensor(s) (..., 3, 3) -> Voigt stress vector(s) (..., 6)."""
    t = np.asarray(t, dtype=float)
    return np.stack([0.5 * (t[..., i, j] + t[..., j, i]) for i, j in _IJ], axis=-1)


def strain_to_tensor(v):
    """Voigt strain vector(s) with engineering shear (..., 6) -> tensor(s) (..., 3, 3)."""
    v = np.asarray(v, dtype=float).copy()
    v[..., 3:] *= 0.5
    return stress_to_tensor(v)


def tensor_to_strain(t):
    """Strain tensor(s) -> Voigt strain vector(s) with engineering shear."""
    v = tensor_to_stress(t)
    v[..., 3:] *= 2.0
    return v


def stress_to_mandel(v):
    v = np.asarray(v, dtype=float)
    return v * MANDEL_W


def strain_to_mandel(v):
    v = np.asarray(v, dtype=float)
    return v * np.array([1.0, 1.0, 1.0, 1 / np.sqrt(2.0), 1 / np.sqrt(2.0), 1 / np.sqrt(2.0)])


def mandel_to_stress(m):
    return np.asarray(m, dtype=float) / MANDEL_W


def mandel_to_strain(m):
    return np.asarray(m, dtype=float) * np.array([1.0, 1.0, 1.0] + [np.sqrt(2.0)] * 3)


def invariants(stress):
    """(p, q, theta) of Voigt stress vector(s), compression positive; theta in radians,
    +pi/6 in triaxial compression. eta = q/p is :func:`stress_ratio`."""
    s = np.asarray(stress, dtype=float)
    p = (s[..., 0] + s[..., 1] + s[..., 2]) / 3.0
    d = s.copy()
    d[..., :3] -= p[..., None]
    ss = np.sum(d[..., :3] ** 2, axis=-1) + 2 * np.sum(d[..., 3:] ** 2, axis=-1)
    q = np.sqrt(1.5 * ss)
    J2 = 0.5 * ss
    J3 = np.linalg.det(stress_to_tensor(d))
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(J2 > 0, 1.5 * np.sqrt(3.0) * J3 / np.maximum(J2, 1e-300) ** 1.5, 1.0)
    theta = np.arcsin(np.clip(x, -1.0, 1.0)) / 3.0
    return p, q, theta


def stress_ratio(stress):
    p, q, _ = invariants(stress)
    return q / p


def strain_invariants(strain):
    """(eps_v, eps_q) of Voigt strain vector(s) with engineering shear."""
    e = np.asarray(strain, dtype=float)
    ev = e[..., 0] + e[..., 1] + e[..., 2]
    d = e[..., :3] - ev[..., None] / 3.0
    ee = np.sum(d ** 2, axis=-1) + 0.5 * np.sum(e[..., 3:] ** 2, axis=-1)
    return ev, np.sqrt(2.0 / 3.0 * ee)


def lode_factor(sin3theta, alpha):
    """g(theta) = M(theta)/M_c of Sheng, Sloan & Yu (2000):
    g = (2 a^4 / (1 + a^4 - (1 - a^4) sin 3theta))^(1/4), a = M_e/M_c, written for
    sin 3theta = +1 in compression (g = 1) and -1 in extension (g = a). Smooth; convex
    deviatoric section for 0.6 <= a <= 1 (checked numerically in the tests)."""
    a4 = alpha ** 4
    return (2 * a4 / (1 + a4 - (1 - a4) * np.asarray(sin3theta))) ** 0.25
