"""What the synthetic camera's image kernels share in both precisions
(:mod:`microhands.vision.camera_kernels`, :mod:`microhands.vision.camera_kernels32`): the
layout of the image model's ``params`` array and the angle-addition recurrence of the texture."""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Indices of the model parameters in the ``params`` array (built by the camera module).
P_SX, P_SY = 0, 1  # pixel size, µm
P_RING_RADIUS, P_RING_WIDTH, P_INTERIOR, P_SPOT_WIDTH = 2, 3, 4, 5  # in bead radii / fraction
P_BEAD_CONTRAST, P_SPOT_CONTRAST = 6, 7
P_RIM_WIDTH, P_RIM, P_OBJECT_CONTRAST, P_TEXTURE3 = 8, 9, 10, 11  # µm, fraction, -, texture / 3
P_SOFT, P_ROUGHNESS, P_MIN_TRANSMISSION = 12, 13, 14  # µm, 1 + 3|roughness|, -
N_PARAMS = 15


_RESEED = 32
"""Steps of an angle-addition recurrence between exact evaluations of cos and sin."""


@numba.njit(cache=True, error_model="numpy")
def _cos_sin(first: float, step: float, cosines: FloatArray, sines: FloatArray) -> None:
    """cos and sin of ``first + k step``, k = 0, 1, …: exact every :data:`_RESEED` values,
    rotated by ``step`` in between (error ≲ 1e-14)."""
    cs, ss = math.cos(step), math.sin(step)
    c = s = 0.0
    for k in range(cosines.shape[0]):
        if k % _RESEED == 0:
            c, s = math.cos(first + k * step), math.sin(first + k * step)
        else:
            c, s = c * cs - s * ss, s * cs + c * ss
        cosines[k], sines[k] = c, s
