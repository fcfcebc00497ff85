"""Images as the matcher sees them: one 8-bit grey channel whatever the camera gives.

A radiometric infrared frame spans the cold ground and the fire: 10 °C to 500 °C in the same frame. A
linear stretch of its counts to 8 bits (min to max) gives the fire the whole range and leaves the ground
two or three grey levels: no texture to match. Ranking the counts instead (histogram equalisation)
gives every temperature band as many grey levels as it has pixels, so the ground's texture (trees,
tracks, the cooler burnt strips) survives; normalised correlation only needs the order of the values,
and ranking keeps it. A non-linear change of the tone between frames (auto-gain, a thermal palette)
keeps the order too.

Ranking also spreads the detector's noise: a thermal camera is noise-limited at its finest scale (its
NETD against a ground that varies a degree or two across a patch of grass), and once ranked that noise
fills as many grey levels as the texture. A radiometric frame is therefore smoothed by a Gaussian of
:data:`DENOISE_SIGMA_PX` before it is ranked: white noise falls by the kernel's area while the ground's
texture, correlated over several pixels (bushes, tracks, burnt strips), stays. On the simulator's
infrared (0.2 K of noise against 12 K of ground contrast) the stabiliser's inliers went from about 20 to
about 45 a frame and its time from 59 to 9 ms (docs/BENCHMARKS.md).
"""

from __future__ import annotations

import cv2
import numpy as np


def equalised(counts: np.ndarray) -> np.ndarray:
    """The ranks of an image's values (H, W) of any integer or float type as 8-bit grey (H, W) uint8:
    its histogram equalised. NaN (no data) becomes 0."""
    if counts.dtype == np.uint8:
        return cv2.equalizeHist(counts)
    if counts.dtype == np.uint16:
        histogram = np.bincount(counts.ravel(), minlength=65536)
        cdf = np.cumsum(histogram)
        low = cdf[counts.min()] if counts.size else 0
        lut = np.clip((cdf - low) * 255.0 / max(cdf[-1] - low, 1), 0, 255).astype(np.uint8)
        return lut[counts]
    values = counts.astype(np.float64)             # floats (kelvin, celsius): ranked in 65535 steps
    finite = np.isfinite(values)
    if not finite.any():
        return np.zeros(values.shape, np.uint8)
    low, high = values[finite].min(), values[finite].max()
    steps = np.zeros(values.shape, np.uint16)
    steps[finite] = np.round((values[finite] - low) / max(high - low, 1e-12) * 65534 + 1).astype(np.uint16)
    return equalised(steps)


DENOISE_SIGMA_PX = 1.0
"""The Gaussian a radiometric frame is smoothed by before it is ranked (its detector's noise down by its
area, the ground's texture kept)."""


def matchable(image: np.ndarray) -> np.ndarray:
    """A decoded image (H, W), (H, W, 3) or (H, W, 4) as the matcher's grey (H, W) uint8: colour to grey
    (luminance), 8-bit grey as it is, 16-bit and float (radiometric infrared) smoothed by
    :data:`DENOISE_SIGMA_PX`, then equalised."""
    if image.ndim == 3:
        image = cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2GRAY) if image.shape[2] >= 3 else image[..., 0]
    if image.dtype == np.uint8:
        return image
    return equalised(cv2.GaussianBlur(image, (0, 0), DENOISE_SIGMA_PX) if image.dtype in (np.uint16, np.float32)
                     else image)
