"""Constitutive laws of the porous layer: solid fractions, porosity, Carman-Kozeny (eq. 3).

The simulation is two-dimensional: a cell's solid fraction is the 2D area fraction of the
discs, ``rho_2d``. Carman-Kozeny is a 3D law, so (paper IV.A) it is fed the 3D solid fraction
``rho_3d = (2/3) rho_2d``, which maps 2D random close packing onto its 3D counterpart. The
gas occupies the 3D porosity ``phi = 1 - rho_3d``.
"""

from __future__ import annotations

import numpy as np

#: rho_3d = (2/3) rho_2d (paper IV.A, end).
SOLID_FRACTION_3D_PER_2D = 2.0 / 3.0


def solid_fraction_3d(solid_fraction_2d: np.ndarray) -> np.ndarray:
    """3D solid volume fraction ``(2/3) rho_2d`` (dimensionless, paper IV.A)."""
    return SOLID_FRACTION_3D_PER_2D * np.asarray(solid_fraction_2d, dtype=float)


def porosity(solid_fraction_2d: np.ndarray) -> np.ndarray:
    """Gas volume fraction ``phi = 1 - (2/3) rho_2d`` (dimensionless), NOT clipped.

    The cutoff ``rho_min`` of the paper applies to the permeability only; the gas storage
    ``phi * P`` uses the true porosity so that gas mass is counted right.
    """
    return 1.0 - solid_fraction_3d(solid_fraction_2d)


def carman_kozeny(solid_fraction_3d_: np.ndarray, bead_radius_m: float,
                  rho_min_3d: float = 0.25) -> np.ndarray:
    """Carman-Kozeny permeability [m^2] (paper eq. 3).

    ``kappa = a^2/45 * (1 - rho)^3 / rho^2`` with ``a`` the radius of the REAL beads [m] and
    ``rho`` the 3D solid fraction clipped below at ``rho_min_3d`` (paper IV.A: 0.25), which
    caps the permeability of empty regions at ``kappa(rho_min)`` (6.75 a^2/45 for 0.25).

    Examples
    --------
    >>> round(float(carman_kozeny(np.array(0.5), 56e-6)) / (56e-6**2 / 45), 12)
    0.5
    >>> float(carman_kozeny(np.array(0.0), 56e-6)) == float(carman_kozeny(np.array(0.25), 56e-6))
    True
    """
    rho = np.maximum(np.asarray(solid_fraction_3d_, dtype=float), rho_min_3d)
    return (bead_radius_m * bead_radius_m / 45.0) * (1.0 - rho) ** 3 / (rho * rho)


def permeability_from_solid_fraction_2d(solid_fraction_2d: np.ndarray, bead_radius_m: float,
                                        rho_min_3d: float = 0.25) -> np.ndarray:
    """Carman-Kozeny permeability [m^2] of cells with 2D solid fraction ``rho_2d``.

    Applies ``rho_3d = (2/3) rho_2d``, the cutoff ``rho_min_3d`` and eq. 3.
    """
    return carman_kozeny(solid_fraction_3d(solid_fraction_2d), bead_radius_m, rho_min_3d)
