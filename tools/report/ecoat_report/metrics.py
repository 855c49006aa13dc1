"""Image error metrics of the fidelity report: PSNR on linear values, and
PU21-PSNR (Mantiuk and Azimi's PU21 encoding of luminance, 2021, before PSNR).

The project's one PU21: nothing else computes it.
"""

from __future__ import annotations

import math

import numpy as np

# PU21 "banding with glare" parameters p1 .. p7 (Mantiuk and Azimi 2021, Table 1).
PU21 = (0.353487901, 0.3734658629, 8.277049286e-05, 0.9062562627, 0.09150303166, 0.9099517204, 596.3148142)
PU21_RANGE = (0.005, 10000.0)  # cd/m^2 the encoding is defined over; beyond it, clamped
LUMA = np.array([0.2126, 0.7152, 0.0722])  # linear Rec.709 luminance
DISPLAY_WHITE = 100.0  # cd/m^2 the reference's white maps to


def pu21(luminance: np.ndarray) -> np.ndarray:
    """PU21 values of absolute luminances (cd/m^2), about 0 .. 600."""
    p = PU21
    y = np.clip(luminance, *PU21_RANGE) ** p[3]
    return np.maximum(0.0, p[6] * (((p[0] + p[1] * y) / (1.0 + p[2] * y)) ** p[4] - p[5]))


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """PSNR in dB of linear values, the reference's maximum as the peak."""
    mse = float(np.mean((image - reference) ** 2))
    return math.inf if mse == 0 else 10 * math.log10(float(reference.max()) ** 2 / mse)


def pu21_psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """PSNR in dB of PU21 values of linear RGB images, both shown on a display
    whose white (100 cd/m^2) is the reference's 95th percentile of luminance,
    with PU21(100) as the peak."""
    li, lr = image.reshape(-1, 3) @ LUMA, reference.reshape(-1, 3) @ LUMA
    white = np.percentile(lr, 95) or 1.0
    mse = float(np.mean((pu21(li * DISPLAY_WHITE / white) - pu21(lr * DISPLAY_WHITE / white)) ** 2))
    peak = float(pu21(np.array(DISPLAY_WHITE)))
    return math.inf if mse == 0 else 10 * math.log10(peak**2 / mse)
