"""Flames in visual images by a pixel classifier: colour, brightness and their context, learnt from data.

Fixed colour rules (:func:`~aiip_core.fire_segmentation.visual_mask`, Chen's) fail on what real
fire photos hold: bright sky and flame cores are both near white, smoke and trunks are lit orange, the
crews' suits are fire-coloured. The classifier weighs each pixel's colour (BGR, HSV, YCrCb, Lab) with its
context at the working scale (``WORK_PX`` on the longer side): how much brighter and redder it is than
its surroundings at two scales, how far below the local maximum of brightness, the local texture, its
brightness and red excess against the image's own brightest, and how much fire colour lies near it
(flames are surrounded by their orange glow; sky is not). The model is a boosted tree ensemble trained by
:mod:`aiip_services.flame_training` (scikit-learn) and stored as flat arrays (``.npz``, no pickle).
Here each tree is padded into a complete one and evaluated with numba without branches, by predication
(Asadi, Lin & de Vries, "Runtime optimizations for tree-based machine learning models", IEEE TKDE 2014):
``node = 2 node + 1 + (x > threshold)``, a fixed number of levels, a block of pixels tree by tree (the
tree stays in cache; the pixels' descents overlap). Pure numpy/OpenCV/numba: a BGR image in, a
probability or mask out.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numba
import numpy as np

WORK_PX = 320
"""The longer side (px) at which the features are computed and the classifier runs."""

FEATURES = ("B", "G", "R", "H", "S", "V", "Cr", "Cb", "L", "a", "b",
            "V - local mean 15", "R - local mean 15", "V - local mean 61", "R - local mean 61",
            "local max V 15 - V", "local std V 7", "V / local mean 161",
            "fire colour near 31", "max R-B near 31",
            "max S of bright red near 31")
MAX_NODES = 2_000_000
"""A model file with more tree nodes than this is refused (a few hundred trees are some 10⁴)."""


def working_size(shape: tuple[int, ...]) -> tuple[int, int]:
    """(width, height) px of an image of ``shape`` (H, W, ...) scaled so its longer side is WORK_PX."""
    scale = WORK_PX / max(shape[0], shape[1])
    return max(1, round(shape[1] * scale)), max(1, round(shape[0] * scale))


def features(bgr: np.ndarray) -> np.ndarray:
    """The pixel features (h·w, len(FEATURES)) float32 of a BGR uint8 image (h, w, 3) at working scale."""
    return feature_planes(bgr).reshape(len(FEATURES), -1).T


def feature_planes(bgr: np.ndarray) -> np.ndarray:
    """The features as planes (len(FEATURES), h, w) float32 of a BGR uint8 image (h, w, 3)."""
    f = bgr.astype(np.float32)
    b, g, r = f[..., 0], f[..., 1], f[..., 2]
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV).astype(np.float32)
    ycc = cv2.cvtColor(bgr, cv2.COLOR_BGR2YCrCb).astype(np.float32)
    lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2Lab).astype(np.float32)
    v, s = hsv[..., 2], hsv[..., 1]
    columns = [b, g, r, hsv[..., 0], s, v, ycc[..., 1], ycc[..., 2], lab[..., 0], lab[..., 1], lab[..., 2]]
    for k in (15, 61):
        columns += [v - cv2.blur(v, (k, k)), r - cv2.blur(r, (k, k))]
    mean = cv2.blur(v, (7, 7))
    columns += [cv2.dilate(v, np.ones((15, 15), np.uint8)) - v,
                np.sqrt(np.maximum(cv2.blur(v * v, (7, 7)) - mean * mean, 0.0)),
                v / (cv2.blur(v, (161, 161)) + 1.0)]
    red_excess = r - b
    fire_colour = ((r >= 115) & (r >= g) & (g > b)).astype(np.float32)
    near = np.ones((31, 31), np.uint8)
    columns += [cv2.blur(fire_colour, (31, 31)), cv2.dilate(red_excess, near), cv2.dilate(s * (r > 150), near)]
    return np.stack(columns, axis=0)


DECIDED_LOG_ODDS = 3.0
"""A pixel whose running log-odds lies beyond ±this after any tree is decided (P < 5 % or > 95 %): the
later trees, shrunk by the learning rate, seldom turn it (on the model of all eight fire photos of
fire_rgb_yang2021, 1-118 pixels of 76 800 a photo, against the whole ensemble); most pixels of a frame
stop after the first ten trees."""
STRIDE = 2
"""Coarse to fine: the pixels of every STRIDE-th row and column are evaluated first; a pixel between
four such that are all decided the same way takes their mean, the others are evaluated (the flames'
edges, anything undecided)."""


MAX_DEPTH = 10
"""A model whose trees are deeper than this is refused (its complete trees would hold 2^depth leaves)."""
BLOCK = 256
"""Pixels evaluated together, tree by tree."""


def complete_trees(feature: np.ndarray, threshold: np.ndarray, left: np.ndarray, right: np.ndarray,
                   value: np.ndarray, roots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trees (flat node arrays, children below their parents) padded to complete trees of the deepest
    one's depth D: split features (T, 2^D − 1), thresholds (T, 2^D − 1) and leaf values (T, 2^D), in
    heap order (node k's children 2k + 1 and 2k + 2). A leaf above depth D becomes padding splits that
    always go left (threshold +inf) to its value."""
    depth = 0
    for root in roots:
        stack = [(int(root), 0)]
        while stack:
            node, d = stack.pop()
            depth = max(depth, d)
            if feature[node] >= 0:
                stack += [(int(left[node]), d + 1), (int(right[node]), d + 1)]
    if depth > MAX_DEPTH:
        raise ValueError(f"its trees are {depth} deep, more than {MAX_DEPTH}")
    inner = 2 ** depth - 1
    split_feature = np.zeros((len(roots), inner), np.int64)
    split_threshold = np.full((len(roots), inner), np.inf)
    leaf_value = np.zeros((len(roots), inner + 1))
    for t, root in enumerate(roots):
        stack = [(int(root), 0, 0)]
        while stack:
            node, slot, d = stack.pop()
            if feature[node] >= 0:
                split_feature[t, slot], split_threshold[t, slot] = feature[node], threshold[node]
                stack += [(int(left[node]), 2 * slot + 1, d + 1), (int(right[node]), 2 * slot + 2, d + 1)]
            else:
                for _ in range(depth - d):         # padding: always left, down to the leftmost leaf below
                    slot = 2 * slot + 1
                leaf_value[t, slot - inner] = value[node]
    return split_feature, split_threshold, leaf_value


@numba.njit(cache=True, nogil=True)
def _ensemble(planes, pixels, out, split_feature, split_threshold, leaf_value, baseline):  # pragma: no cover
    """Log-odds into ``out`` (N,) of the ``pixels`` (M,) (indices into the planes (F, N))."""
    trees, inner = split_feature.shape
    depth = 0
    while (1 << depth) - 1 < inner:
        depth += 1
    live = np.empty(BLOCK, np.int64)
    for start in range(0, pixels.shape[0], BLOCK):
        count = min(BLOCK, pixels.shape[0] - start)
        for k in range(count):
            live[k] = pixels[start + k]
            out[live[k]] = baseline
        for t in range(trees):
            feature, threshold, value = split_feature[t], split_threshold[t], leaf_value[t]
            kept = 0
            for k in range(count):
                i = live[k]
                node = 0
                for _ in range(depth):
                    node = 2 * node + 1 + (planes[feature[node], i] > threshold[node])
                out[i] += value[node - inner]
                if abs(out[i]) <= DECIDED_LOG_ODDS:
                    live[kept] = i
                    kept += 1
            count = kept
            if count == 0:
                break


@numba.njit(cache=True, nogil=True)
def _coarse_to_fine(planes, height, width, split_feature, split_threshold, leaf_value, baseline):  # pragma: no cover
    """Log-odds (height·width,) of every pixel, coarse to fine (:data:`STRIDE`)."""
    out = np.empty(height * width)
    if height < 2 or width < 2:
        _ensemble(planes, np.arange(height * width), out, split_feature, split_threshold, leaf_value, baseline)
        return out
    rows = np.append(np.arange(0, height - 1, STRIDE), height - 1)
    cols = np.append(np.arange(0, width - 1, STRIDE), width - 1)
    coarse = np.empty(rows.shape[0] * cols.shape[0], np.int64)
    for a in range(rows.shape[0]):
        for b in range(cols.shape[0]):
            coarse[a * cols.shape[0] + b] = rows[a] * width + cols[b]
    _ensemble(planes, coarse, out, split_feature, split_threshold, leaf_value, baseline)
    pending = np.zeros(height * width, np.bool_)     # to evaluate (a pixel on two cells' border: either says)
    for a in range(rows.shape[0] - 1):
        r0, r1 = rows[a], rows[a + 1]
        for b in range(cols.shape[0] - 1):
            c0, c1 = cols[b], cols[b + 1]
            corners = (out[r0 * width + c0], out[r0 * width + c1], out[r1 * width + c0], out[r1 * width + c1])
            low, high = min(corners), max(corners)
            decided = low > DECIDED_LOG_ODDS or high < -DECIDED_LOG_ODDS
            for r in range(r0, r1 + 1):
                for c in range(c0, c1 + 1):
                    if (r == r0 or r == r1) and (c == c0 or c == c1):
                        continue                      # a coarse pixel
                    if decided:
                        out[r * width + c] = 0.25 * (corners[0] + corners[1] + corners[2] + corners[3])
                    else:
                        pending[r * width + c] = True
    _ensemble(planes, np.flatnonzero(pending), out, split_feature, split_threshold, leaf_value, baseline)
    return out


@dataclass(frozen=True)
class FlameModel:
    """A boosted tree ensemble over :data:`FEATURES`: node arrays (N,) (``feature`` −1 at leaves, children
    indices global), the ``roots`` (T,) of the trees, the ``baseline`` log-odds and the probability
    ``threshold`` above which a pixel is fire."""

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    value: np.ndarray
    roots: np.ndarray
    baseline: float
    cut: float = 0.5

    def __post_init__(self) -> None:
        compiled = complete_trees(self.feature, self.threshold, self.left, self.right, self.value, self.roots)
        object.__setattr__(self, "_complete", compiled)

    def probability(self, bgr: np.ndarray) -> np.ndarray:
        """P(fire) (H, W) float32 of a BGR uint8 image (H, W, 3), computed at working scale."""
        if bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8:
            raise ValueError(f"a visual image is BGR uint8 (H, W, 3), not {bgr.dtype} {bgr.shape}")
        size = working_size(bgr.shape)
        small = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
        planes = feature_planes(small).reshape(len(FEATURES), -1)
        log_odds = _coarse_to_fine(planes, size[1], size[0], *self._complete, self.baseline)
        p = (1.0 / (1.0 + np.exp(-np.clip(log_odds, -50.0, 50.0)))).astype(np.float32).reshape(size[1], size[0])
        return cv2.resize(p, (bgr.shape[1], bgr.shape[0]), interpolation=cv2.INTER_LINEAR)

    def mask(self, bgr: np.ndarray) -> np.ndarray:
        """Fire pixels (H, W) bool of a BGR uint8 image (H, W, 3)."""
        return self.probability(bgr) > self.cut

    def save(self, path: Path) -> None:
        np.savez_compressed(path, feature=self.feature, threshold=self.threshold, left=self.left, right=self.right,
                            value=self.value, roots=self.roots, baseline=np.float64(self.baseline),
                            cut=np.float64(self.cut), features=np.array(FEATURES))

    @classmethod
    def load(cls, path: Path) -> FlameModel:
        """The model of an ``.npz`` file written by :meth:`save`; ValueError naming the file and the problem."""
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in ("feature", "threshold", "left", "right", "value", "roots",
                                              "baseline", "cut", "features")}
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"{path} is not a flame model ({type(exc).__name__}: {exc})") from None
        if tuple(arrays["features"].tolist()) != FEATURES:
            raise ValueError(f"{path} was trained on other features than this version computes: train it again")
        n = len(arrays["feature"])
        if not 0 < n <= MAX_NODES or any(len(arrays[k]) != n for k in ("threshold", "left", "right", "value")):
            raise ValueError(f"{path}: its node arrays are empty, unequal or over {MAX_NODES} nodes")
        feature = arrays["feature"].astype(np.int64)
        children = np.concatenate([arrays["left"][feature >= 0], arrays["right"][feature >= 0], arrays["roots"]])
        inner = np.flatnonzero(feature >= 0)
        if ((feature >= len(FEATURES)).any() or children.size and (children.min() < 0 or children.max() >= n)
                or (arrays["left"][inner] <= inner).any() or (arrays["right"][inner] <= inner).any()):
            raise ValueError(f"{path}: a node points outside the model or back up its tree")
        if not (np.isfinite(arrays["threshold"]).all() and np.isfinite(arrays["value"]).all()):
            raise ValueError(f"{path}: non-finite thresholds or values")
        try:
            return cls(feature, arrays["threshold"].astype(np.float64), arrays["left"].astype(np.int64),
                       arrays["right"].astype(np.int64), arrays["value"].astype(np.float64),
                       arrays["roots"].astype(np.int64), float(arrays["baseline"]), float(arrays["cut"]))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
