"""Fire segmentation: infrared by a threshold found in the image itself, visual by flame colour.

**Infrared.** Burning vegetation is a small, very hot minority of the pixels; the
background (the ground, warm or not) is the dominant mode of the histogram, whose
upper tail falls steeply and then levels off where the fire's broad distribution
takes over. The threshold is that knee: on the log-histogram (128 bins from the
image's minimum to its maximum, smoothed over 5), the bin farthest below the chord
from the background's mode (the most pixels) to the hottest bin. It needs no temperature constant, works the same
on radiometric temperatures (any unit) and on 8-bit thermal images (grey levels of
a palette), and moves with a hot background. A frame has fire only when the knee
stands well above the background's mode: at least ``min_contrast`` times the
background's cooler half-range (the mode minus the 2nd percentile), with
``min_area_px`` pixels above it; otherwise the mask is empty.

**Visual.** Fire is bright, red to yellow and vivid: R ≥ G > B (after Chen et al.,
2004), R at least ``min_red`` and HSV saturation at least ``min_saturation`` (which
dry grass, bare soil and smoke are not). Of the fire, the flames are the part that
glows brightest (R ≥ ``flame_min_red``, near saturation) or yellow (G ≥
``flame_green_ratio`` × R); the dimmer, redder rest is the glowing base on the ground. The
yellow flames alone are separate enough to be sized one by one.

**Both.** Where a UAV has both cameras, the visual fire is kept only where it touches the infrared
fire seen at the same time (warped into the visual image through the ground): the colour finds the
flames, the heat confirms them.

Pure numpy/OpenCV: images in, masks (H, W) bool out.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class InfraredParams:
    bins: int = 128
    smooth_bins: int = 5
    min_contrast: float = 3.0        # the knee above the mode, in the background's cooler half-ranges
    min_area_px: int = 4


@dataclass(frozen=True)
class VisualParams:
    min_red: int = 190               # grey levels (0-255): fire is bright
    min_saturation: float = 0.4      # HSV saturation (0-1): and vivid (dry grass and smoke are not)
    open_px: int = 1                 # opening of the mask (1: none; flame lines can be a pixel thin)
    flame_min_red: int = 235         # flames glow brighter than the burning ground (R near saturation)
    flame_green_ratio: float = 0.65  # or are yellow (G ≥ this × R); the glowing base is redder


@dataclass(frozen=True)
class Threshold:
    """The knee ``value`` (the image's unit), how far it stands out (``contrast``, robust deviations) and
    whether the frame has fire at all."""

    value: float
    contrast: float
    fire: bool


@dataclass(frozen=True)
class Histogram:
    """Counts of ``values`` in ``bins`` equal bins from their minimum to their maximum."""

    counts: np.ndarray
    centres: np.ndarray

    @classmethod
    def of(cls, values: np.ndarray, bins: int) -> Histogram:
        """``values`` (N,) float32, finite, not all equal."""
        lo, hi = float(values.min()), float(values.max())
        width = (hi - lo) / bins
        counts = cv2.calcHist([values.reshape(-1, 1)], [0], None, [bins], [lo, hi + 1e-6 * width]).ravel()
        return cls(counts, lo + width * (np.arange(bins) + 0.5))

    def mode(self) -> int:
        """The bin of the background: the most pixels."""
        return int(np.argmax(self.counts))

    def knee(self, mode: int, smooth_bins: int) -> int:
        """The bin, above ``mode``, farthest below the chord of the log-histogram from the mode to the last
        bin: where the background's tail gives way to the fire's broad distribution."""
        log = np.convolve(np.log1p(self.counts), np.ones(smooth_bins) / smooth_bins, mode="same")
        last = int(np.flatnonzero(self.counts)[-1])
        if last <= mode:
            return last
        x = np.arange(mode, last + 1)
        chord = log[mode] + (log[last] - log[mode]) * (x - mode) / (last - mode)
        return int(x[int(np.argmax(chord - log[mode:last + 1]))])


def infrared_threshold(image: np.ndarray, params: InfraredParams = InfraredParams()) -> Threshold:
    """The fire threshold of an infrared image (H, W): radiometric (float, any unit) or 8/16-bit counts.

    ``contrast`` is how far the knee stands above the background's mode, in units of the background's
    cooler half-range (mode minus the 2nd percentile, at least one quantisation step): fire's knee stands
    several of them above, a frame without fire bends just past its mode; warm ground (on the hot side)
    and a hot vehicle (a handful of pixels) leave this scale alone."""
    if image.ndim != 2:
        raise ValueError(f"an infrared image is one channel, not shape {image.shape}")
    v = image.ravel().astype(np.float32, copy=False)
    if np.issubdtype(image.dtype, np.floating):
        v = v[np.isfinite(v)]
    if v.size == 0:
        raise ValueError("the infrared image has no finite pixel")
    if v.max() <= v.min():
        return Threshold(float(v.max()), 0.0, False)
    histogram = Histogram.of(v, params.bins)
    mode = histogram.mode()
    value = float(histogram.centres[histogram.knee(mode, params.smooth_bins)])
    background = float(histogram.centres[mode])
    step = 1.0 if np.issubdtype(image.dtype, np.integer) else 1e-6 * float(np.ptp(v))
    cool = max(background - float(np.percentile(v[::7], 2)), step)
    contrast = (value - background) / cool
    above = int(np.count_nonzero(v > value))
    return Threshold(value, float(contrast), bool(contrast >= params.min_contrast and above >= params.min_area_px))


def infrared_mask(image: np.ndarray, params: InfraredParams = InfraredParams()) -> tuple[np.ndarray, Threshold]:
    """Fire pixels (H, W) bool of an infrared image, and the threshold used."""
    threshold = infrared_threshold(image, params)
    if not threshold.fire:
        return np.zeros(image.shape, bool), threshold
    with np.errstate(invalid="ignore"):
        return image > threshold.value, threshold


def visual_mask(bgr: np.ndarray, params: VisualParams = VisualParams()) -> np.ndarray:
    """Fire pixels (H, W) bool of a visual image (H, W, 3) BGR uint8, by colour: flames and glowing base."""
    if bgr.ndim != 3 or bgr.shape[2] != 3:
        raise ValueError(f"a visual image is BGR (H, W, 3), not shape {bgr.shape}")
    b, g, r = (bgr[..., i].astype(np.int16) for i in range(3))
    saturation = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)[..., 1]
    mask = ((r >= params.min_red) & (r >= g) & (g > b)
            & (saturation >= round(params.min_saturation * 255))).astype(np.uint8)
    if params.open_px > 1:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((params.open_px, params.open_px), np.uint8))
    return mask > 0


def flame_masks(bgr: np.ndarray, fire: np.ndarray, params: VisualParams = VisualParams()
                ) -> tuple[np.ndarray, np.ndarray]:
    """(flames, yellow) (H, W) bool among a visual image's ``fire`` pixels (:func:`visual_mask`): the
    flames (brightest or yellow: what stands above the ground) and of them the yellow ones."""
    g, r = bgr[..., 1].astype(np.float32), bgr[..., 2].astype(np.float32)
    yellow = fire & (g >= params.flame_green_ratio * r)
    return yellow | (fire & (r >= params.flame_min_red)), yellow


def confirmed_by_infrared(fire: np.ndarray, infrared_fire: np.ndarray, infrared_view: np.ndarray,
                          reach_px: int = 5) -> np.ndarray:
    """The regions of a visual ``fire`` mask (H, W) bool that touch (within ``reach_px``) the fire an
    infrared camera sees, or lie outside its view, both warped into this image (H, W) bool:
    fire-coloured things the infrared sees cold (a red vehicle, sunlit rock) are left out."""
    count, labels = cv2.connectedComponents(fire.astype(np.uint8), connectivity=8)
    kernel = np.ones((2 * reach_px + 1,) * 2, np.uint8)
    near_hot = cv2.dilate(infrared_fire.astype(np.uint8), kernel) > 0
    watched = cv2.erode(infrared_view.astype(np.uint8), kernel) > 0
    kept = np.ones(count, bool)
    kept[np.unique(labels[fire & watched])] = False                # seen by the infrared ...
    kept[np.unique(labels[fire & near_hot])] = True                # ... and hot there, or not seen
    kept[0] = False
    return kept[labels]
