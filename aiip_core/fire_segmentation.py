"""Fire segmentation: infrared by the physics of burning where the temperature is known and by the image's
own histogram where it is not, visual by flame colour.

**Radiometric infrared** (the temperature is known: kelvin from a ``Frame``'s scale and offset, °C from a
radiometric TIFF). Flaming and smouldering vegetation is far hotter than anything else a fire scene holds in
quantity: FLAME 3's labels start their lowest band at 100 °C, the ground in the sun reaches 60-70 °C, a
cold sky −40 °C. Fire is every pixel at least ``burning_c`` (100 °C), in regions of ``min_area_px`` or
more; nothing else in the frame (sky, water, warm ground) moves that floor. A frame without such a pixel
has no fire, and says how hot its hottest pixel was.

**Thermal images without temperature** (8-bit grey levels of a palette, counts of unknown scale). The
palette stretches each frame between its own extremes, so only ratios of differences carry over: the
background (the warmest population of the histogram that holds at least ``background_share`` of the
pixels, so that a cold sky is passed over) has a spread (its median less its 16th percentile);
fire stands out by its **extent**, how far the hottest pixels lie above the background in spreads
(burning vegetation: hundreds of kelvin over a few; sunlit rock: tens over a few). A frame has fire when
the extent is at least ``min_extent``; its threshold is the knee of the log-histogram (the bin farthest
below the chord from the background's mode to the hottest bin, where the background's tail gives way to
the fire's broad distribution), at least ``min_contrast`` spreads above the background.

**Visual.** Fire is bright, red to yellow and vivid: R ≥ G > B (after Chen et al., 2004), R at least
``min_red`` and HSV saturation at least ``min_saturation`` (which dry grass, bare soil and smoke are not).
Of the fire, the flames are the part that glows brightest (R ≥ ``flame_min_red``, near saturation) or
yellow (G ≥ ``flame_green_ratio`` × R); the dimmer, redder rest is the glowing base on the ground. The
yellow flames alone are separate enough to be sized one by one.

**Both.** Where a UAV has both cameras, the visual fire is kept only where it touches the infrared
fire seen at the same time (warped into the visual image through the ground): the colour finds the
flames, the heat confirms them.

Pure numpy/OpenCV: images in, masks (H, W) bool out.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np

ZERO_C_K = 273.15


class Unit(str, Enum):
    """The unit of a radiometric infrared image."""

    celsius = "C"
    kelvin = "K"


@dataclass(frozen=True)
class InfraredParams:
    burning_c: float = 100.0         # radiometric: fire is at least this hot (FLAME 3's lowest label band)
    min_area_px: int = 1             # a fire region's pixels (1: a distant spot fire can be one pixel)
    bins: int = 128                  # no temperature: the histogram of the image's range
    smooth_bins: int = 5             # the knee's log-histogram smoothed over this many bins
    background_share: float = 0.2    # the background: the warmest population with this share of the pixels
    min_extent: float = 13.0         # fire's hottest pixels above the background, in background spreads
    min_contrast: float = 3.0        # the threshold at least this many spreads above the background


@dataclass(frozen=True)
class VisualParams:
    min_red: int = 190               # grey levels (0-255): fire is bright
    min_saturation: float = 0.4      # HSV saturation (0-1): and vivid (dry grass and smoke are not)
    open_px: int = 1                 # opening of the mask (1: none; flame lines can be a pixel thin)
    flame_min_red: int = 235         # flames glow brighter than the burning ground (R near saturation)
    flame_green_ratio: float = 0.65  # or are yellow (G ≥ this × R); the glowing base is redder


@dataclass(frozen=True)
class Threshold:
    """What decided an infrared frame: the threshold ``value`` (the image's unit; ``celsius`` where the
    unit is known), how far the fire stands out (``contrast``: the extent in background spreads without
    temperature, the hottest pixel over the floor in °C with it), whether the frame has fire and, when it
    has none, why."""

    value: float
    contrast: float
    fire: bool
    celsius: float | None = None
    reason: str = ""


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
        top = hi + max(1e-3 * width, 4 * float(np.finfo(np.float32).eps) * abs(hi))   # the hottest counted
        counts = cv2.calcHist([values.reshape(-1, 1)], [0], None, [bins], [lo, top]).ravel()
        return cls(counts, lo + width * (np.arange(bins) + 0.5))

    @property
    def width(self) -> float:
        return float(self.centres[1] - self.centres[0]) if len(self.centres) > 1 else 1.0

    def background(self, share: float, smooth_bins: int, valley_share: float = 0.05, depth: float = 0.5) -> tuple[int, int, int]:
        """The background: (its peak's bin, its population's first bin, the bin past its last). The peaks of the counts smoothed
        over ``smooth_bins`` split the histogram at the least populated bin between each two, where that
        falls to ``depth`` of the lower peak (shallower dips are one population's texture); the
        background is the warmest peak whose part holds at least ``share`` of the pixels (a cold sky,
        however large, is passed over for the ground; a fire's spike of equal temperatures is no
        background). Its population runs between its valleys with its neighbours; for the coolest peak it
        starts where the counts below it fall under ``valley_share`` of the peak's."""
        smooth = _smoothed(self.counts, smooth_bins)
        maxima = np.flatnonzero((smooth >= np.roll(smooth, 1)) & (smooth >= np.roll(smooth, -1)) & (smooth > 0))
        peaks, valleys = [int(maxima[0])], []
        for peak in maxima[1:]:
            valley = int(peaks[-1] + np.argmin(smooth[peaks[-1]:peak + 1]))
            if smooth[valley] <= depth * min(smooth[peaks[-1]], smooth[peak]):
                peaks.append(int(peak))                              # a population of its own
                valleys.append(valley)
            elif smooth[peak] > smooth[peaks[-1]]:
                peaks[-1] = int(peak)                                # a higher top of the same one
        edges = [0, *valleys, len(self.counts)]
        parts = np.array([self.counts[lo:hi].sum() for lo, hi in zip(edges[:-1], edges[1:])])
        large = np.flatnonzero(parts >= share * parts.sum())
        chosen = int(large[-1]) if len(large) else int(np.argmax(parts))
        mode = int(peaks[chosen])
        if chosen > 0:
            return mode, edges[chosen], edges[chosen + 1]
        below = np.flatnonzero(smooth[:mode + 1] < valley_share * smooth[mode])
        return mode, int(below[-1]) + 1 if len(below) else 0, edges[1]

    def quantile(self, q: float, start: int, end: int) -> float:
        """The value below which a share ``q`` of the pixels of bins ``start`` to ``end`` (excluded) lie
        (bin resolution)."""
        cumulative = np.cumsum(self.counts[start:end])
        return float(self.centres[start + int(np.searchsorted(cumulative, q * cumulative[-1]))])

    def knee(self, mode: int, smooth_bins: int) -> int:
        """The bin, above ``mode``, farthest below the chord of the log-histogram from the mode to the last
        bin: where the background's tail gives way to the fire's broad distribution."""
        log = _smoothed(np.log1p(self.counts), smooth_bins)
        last = int(np.flatnonzero(self.counts)[-1])
        if last <= mode:
            return last
        x = np.arange(mode, last + 1)
        chord = log[mode] + (log[last] - log[mode]) * (x - mode) / (last - mode)
        return int(x[int(np.argmax(chord - log[mode:last + 1]))])


def _smoothed(counts: np.ndarray, bins: int) -> np.ndarray:
    """``counts`` (N,) averaged over ``bins`` (odd) neighbours, the ends repeated; the same length."""
    half = bins // 2
    return np.convolve(np.pad(counts, half, mode="edge"), np.ones(2 * half + 1) / (2 * half + 1), mode="valid")


def _finite_values(image: np.ndarray) -> np.ndarray:
    """The finite pixels of an infrared image (H, W) as (N,) float32; ValueError when it has none."""
    if image.ndim != 2:
        raise ValueError(f"an infrared image is one channel, not shape {image.shape}")
    values = image.ravel().astype(np.float32, copy=False)
    if np.issubdtype(image.dtype, np.floating):
        values = values[np.isfinite(values)]
    if values.size == 0:
        raise ValueError("the infrared image has no finite pixel")
    return values


def to_celsius(value: float | np.ndarray, unit: Unit):
    return value - ZERO_C_K if unit is Unit.kelvin else value


def from_celsius(value: float, unit: Unit) -> float:
    return value + ZERO_C_K if unit is Unit.kelvin else value


def infrared_threshold(image: np.ndarray, params: InfraredParams = InfraredParams(),
                       unit: Unit | None = None) -> Threshold:
    """The fire threshold of an infrared image (H, W): radiometric in ``unit`` (the floor of burning), or
    grey levels or counts of an unknown scale (``unit`` None: the image's own histogram)."""
    values = _finite_values(image)
    if unit is not None:
        return _burning_floor(values, params, unit)
    return _palette_threshold(values, np.issubdtype(image.dtype, np.integer), params)


def _burning_floor(values: np.ndarray, params: InfraredParams, unit: Unit) -> Threshold:
    floor = from_celsius(params.burning_c, unit)
    hottest_c = float(to_celsius(float(values.max()), unit))
    hot = int(np.count_nonzero(values >= floor))
    reason = ""
    if hot == 0:
        reason = f"no pixel as hot as burning: the hottest is {hottest_c:.1f} °C, the floor {params.burning_c:g} °C"
    elif hot < params.min_area_px:
        reason = f"only {hot} pixel(s) at or above {params.burning_c:g} °C (a fire has {params.min_area_px})"
    return Threshold(floor, hottest_c - params.burning_c, not reason, params.burning_c, reason)


def _palette_threshold(values: np.ndarray, integer: bool, params: InfraredParams) -> Threshold:
    if values.max() <= values.min():
        return Threshold(float(values.max()), 0.0, False, reason="the image is uniform")
    bins = min(params.bins, int(values.max() - values.min()) + 1) if integer else params.bins
    histogram = Histogram.of(values, max(bins, 8))
    mode, start, end = histogram.background(params.background_share, params.smooth_bins)
    background = histogram.quantile(0.5, start, end)
    spread = max(background - histogram.quantile(0.16, start, end), histogram.width)
    extent = (float(values.max()) - background) / spread
    value = max(float(histogram.centres[histogram.knee(mode, params.smooth_bins)]),
                background + params.min_contrast * spread)
    above = int(np.count_nonzero(values > value))
    reason = ""
    if extent < params.min_extent:
        reason = (f"nothing stands out of the background: the hottest pixel is {extent:.1f} background "
                  f"spreads above it, fire needs {params.min_extent:g}")
    elif above < params.min_area_px:
        reason = f"only {above} pixel(s) above the threshold (a fire has {params.min_area_px})"
    return Threshold(value, extent, not reason, reason=reason)


def infrared_mask(image: np.ndarray, params: InfraredParams = InfraredParams(),
                  unit: Unit | None = None) -> tuple[np.ndarray, Threshold]:
    """Fire pixels (H, W) bool of an infrared image, and the threshold that decided them (see
    :func:`infrared_threshold`)."""
    threshold = infrared_threshold(image, params, unit)
    if not threshold.fire:
        return np.zeros(image.shape, bool), threshold
    with np.errstate(invalid="ignore"):
        mask = image >= threshold.value if unit is not None else image > threshold.value
    if np.issubdtype(image.dtype, np.floating):
        mask &= np.isfinite(image)                                   # a dead pixel's inf is no fire
    if params.min_area_px > 1:
        count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
        mask = (stats[:, cv2.CC_STAT_AREA] >= params.min_area_px)[labels] & mask
    return mask, threshold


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
