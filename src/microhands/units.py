"""The one unit system of ``microhands``.

Every quantity in the package, the scenario files and the result files uses

============  ==================  ===========================================
quantity      unit                note
============  ==================  ===========================================
length        µm                  positions, radii, distances
time          s
force         pN                  trap, contact and stage-drive forces
stiffness     pN/µm               trap stiffness κ
drag          pN·s/µm             translational drag γ = 6πηa
rot. drag     pN·µm·s             rotational drag 8πηa³
viscosity     pN·s/µm²            1 Pa·s = 1 pN·s/µm² exactly
energy        pN·µm               kT ≈ 4.11e-3 pN·µm at 25 °C
mass (stage)  pN·s²/µm            effective mass of the stage's servo model
angle         rad
power         W                   laser power per trap
density       kg/m³               as quoted by bead and particle suppliers
temperature   K
============  ==================  ===========================================

Names of fields and arguments carry their unit as a suffix (``radius_um``,
``stiffness_pN_per_um``) wherever it is not obvious from this table.
"""

from __future__ import annotations

BOLTZMANN_pN_um_per_K: float = 1.380649e-23 * 1e18
"""Boltzmann constant k_B (exact SI value) in pN·µm/K (1 J = 1e18 pN·µm)."""

PA_S_TO_pN_s_per_um2: float = 1.0
"""1 Pa·s = 1 N·s/m² = 1e12 pN·s / 1e12 µm² = 1 pN·s/µm²."""

KG_PER_M3_TO_KG_PER_UM3: float = 1e-18
"""Density conversion, 1 m³ = 1e18 µm³."""

KG_TO_pN_s2_per_um: float = 1e6
"""Mass conversion, 1 kg = 1 N·s²/m = 1e12 pN·s² / 1e6 µm = 1e6 pN·s²/µm."""

ZERO_CELSIUS_K: float = 273.15


def thermal_energy_pN_um(temperature_K: float) -> float:
    """Return kT in pN·µm.

    Parameters
    ----------
    temperature_K
        Absolute temperature in K.

    Returns
    -------
    float
        k_B T in pN·µm (4.116e-3 at 298.15 K).
    """
    return BOLTZMANN_pN_um_per_K * temperature_K
