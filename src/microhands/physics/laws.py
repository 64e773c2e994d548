"""Physical laws used by the plant: viscosity, drag, diffusion and trap calibration.

All functions take and return the units of :mod:`microhands.units`. Nothing here is tuned: each
formula is the textbook one and its source is named in the docstring.
"""

from __future__ import annotations

import math

from microhands.units import KG_PER_M3_TO_KG_PER_UM3, ZERO_CELSIUS_K, KG_TO_pN_s2_per_um


def water_viscosity_pN_s_per_um2(temperature_K: float) -> float:
    """Dynamic viscosity of liquid water.

    Vogel equation ``η = A·exp(B / (T − C))`` with A = 0.02939 mPa·s, B = 507.88 K,
    C = 149.3 K (fit to IAPWS data, better than 1 % from 0 to 100 °C); 0.890 mPa·s at 25 °C.

    Parameters
    ----------
    temperature_K
        Temperature in K, between 273.15 and 373.15.

    Returns
    -------
    float
        Viscosity in pN·s/µm² (numerically equal to Pa·s).
    """
    if not ZERO_CELSIUS_K <= temperature_K <= ZERO_CELSIUS_K + 100.0:
        raise ValueError(f"temperature_K={temperature_K} is outside liquid water (273.15–373.15 K)")
    return 0.02939e-3 * math.exp(507.88 / (temperature_K - 149.3))


def stokes_drag_pN_s_per_um(viscosity_pN_s_per_um2: float, radius_um: float) -> float:
    """Translational Stokes drag of a sphere, ``γ = 6πηa``."""
    return 6.0 * math.pi * viscosity_pN_s_per_um2 * radius_um


def stokes_rotational_drag_pN_um_s(viscosity_pN_s_per_um2: float, radius_um: float) -> float:
    """Rotational Stokes drag of a sphere about any axis, ``γ_r = 8πηa³``."""
    return 8.0 * math.pi * viscosity_pN_s_per_um2 * radius_um**3


def faxen_parallel_factor(radius_um: float, height_um: float) -> float:
    """Faxén's correction of the drag parallel to a plane wall.

    ``γ_∥ / γ_bulk = 1 / (1 − 9/16 p + 1/8 p³ − 45/256 p⁴ − 1/16 p⁵)`` with ``p = a / h`` and
    ``h`` the height of the sphere's centre above the wall (Faxén 1923; Happel & Brenner).

    Parameters
    ----------
    radius_um
        Sphere radius a.
    height_um
        Height h of the centre above the coverslip; must exceed the radius.
    """
    if height_um <= radius_um:
        raise ValueError(f"height_um={height_um} must exceed the radius {radius_um} µm")
    p = radius_um / height_um
    return 1.0 / (1.0 - 9.0 / 16.0 * p + p**3 / 8.0 - 45.0 / 256.0 * p**4 - p**5 / 16.0)


def wall_rotational_factor(radius_um: float, height_um: float) -> float:
    """Leading-order wall correction of rotational drag about the wall normal, ``1/(1 − p³/8)``.

    (Goldman, Cox & Brenner 1967, rotation about the axis normal to the wall; ``p = a/h``.)
    """
    if height_um <= radius_um:
        raise ValueError(f"height_um={height_um} must exceed the radius {radius_um} µm")
    p = radius_um / height_um
    return 1.0 / (1.0 - p**3 / 8.0)


def prolate_spheroid_drag(
    viscosity_pN_s_per_um2: float, semi_major_um: float, semi_minor_um: float
) -> tuple[float, float, float]:
    """Drag of a prolate spheroid (Perrin 1934; Happel & Brenner, ch. 5).

    An ellipse of semi-axes (a, b), a ≥ b, lying in the focal plane is modelled as the prolate
    spheroid with semi-axes (a, b, b). With ``e = sqrt(1 − b²/a²)`` and
    ``L = ln((1 + e)/(1 − e))``::

        γ_∥ = 16πηa e³ / ((1 + e²) L − 2e)            (along the long axis)
        γ_⊥ = 32πηa e³ / (2e + (3e² − 1) L)           (across it)
        γ_r = 32/3 πηa³ e³ (2 − e²) / ((1 + e²) L − 2e)  (rotation in the plane)

    Each tends to the sphere's value (6πηa, 8πηa³) as e → 0; below e = 1e-3 the sphere's values
    are returned to avoid cancellation.

    Returns
    -------
    tuple of float
        (γ_∥, γ_⊥) in pN·s/µm and γ_r in pN·µm·s.
    """
    a, b = semi_major_um, semi_minor_um
    if not a >= b > 0:
        raise ValueError(f"need semi_major_um >= semi_minor_um > 0, got {a}, {b}")
    eta = viscosity_pN_s_per_um2
    e = math.sqrt(1.0 - (b / a) ** 2)
    if e < 1e-3:
        return (
            stokes_drag_pN_s_per_um(eta, a),
            stokes_drag_pN_s_per_um(eta, a),
            stokes_rotational_drag_pN_um_s(eta, a),
        )
    log_term = math.log((1.0 + e) / (1.0 - e))
    denominator = (1.0 + e * e) * log_term - 2.0 * e
    drag_parallel = 16.0 * math.pi * eta * a * e**3 / denominator
    drag_perpendicular = (
        32.0 * math.pi * eta * a * e**3 / (2.0 * e + (3.0 * e * e - 1.0) * log_term)
    )
    drag_rotational = 32.0 / 3.0 * math.pi * eta * a**3 * e**3 * (2.0 - e * e) / denominator
    return drag_parallel, drag_perpendicular, drag_rotational


def sphere_mass_pN_s2_per_um(radius_um: float, density_kg_per_m3: float) -> float:
    """Mass of a sphere in pN·s²/µm."""
    volume_um3 = 4.0 / 3.0 * math.pi * radius_um**3
    return volume_um3 * density_kg_per_m3 * KG_PER_M3_TO_KG_PER_UM3 * KG_TO_pN_s2_per_um
