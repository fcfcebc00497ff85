"""Training the flame classifier (:mod:`.core.flame_classifier`) from photos with fire masks, and judging it
by leaving one image out.

The trees are grown by scikit-learn's histogram gradient boosting on every pixel of the training images
at working scale, each image weighing the same and, within it, fire and the rest weighing half each (so
that a photo with a small fire counts as much as one full of flames; a photo without fire weighs half an
image, all of it "not fire"); they are then flattened into a
:class:`~.core.flame_classifier.FlameModel`. The data a user trains on is theirs: the project ships no
model, since the fire photos it is judged on may not be redistributed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from aiip_core.flame_classifier import FlameModel, features, working_size
from bbcs.images import DEFAULT_MAX_IMAGE_PIXELS, check_file


@dataclass(frozen=True)
class Sample:
    """A photo ``bgr`` (H, W, 3) uint8 with its ``fire`` mask (H, W) bool."""

    name: str
    bgr: np.ndarray
    fire: np.ndarray


def read_samples(folder: Path, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS) -> list[Sample]:
    """The photos of ``folder/images`` with their masks ``folder/masks/<stem>_mask.png`` (255 = fire), as in
    ``fire_rgb_yang2021``; ValueError when there are none, a photo is larger than ``max_pixels`` (its header
    read before decoding) or a mask is missing or of another size."""
    samples = []
    for path in sorted((folder / "images").glob("*")):
        bgr = _read_photo(path, max_pixels)
        mask = cv2.imread(str(folder / "masks" / f"{path.stem}_mask.png"), cv2.IMREAD_GRAYSCALE)
        if mask is None or mask.shape != bgr.shape[:2]:
            raise ValueError(f"{path} has no mask of its size at {folder / 'masks' / (path.stem + '_mask.png')}")
        samples.append(Sample(path.stem, bgr, mask > 127))
    if not samples:
        raise ValueError(f"no images under {folder / 'images'}")
    return samples


def _read_photo(path: Path, max_pixels: int) -> np.ndarray:
    """The colour photo (H, W, 3) BGR uint8 at ``path``, its header checked against ``max_pixels`` before it
    is decoded; ValueError when it is too large or cannot be read."""
    check_file(path, max_pixels=max_pixels)
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"cannot read the image {path}")
    return bgr


IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp")


def read_fire_free(folder: Path, limit: int = 500, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS) -> list[Sample]:
    """Every image of ``folder`` (at most ``limit``) as a sample without fire: photos of what is not fire
    (red cars, orange roofs, sunsets, sunlit soil) for the trees to learn from. ValueError when it holds
    none, more than ``limit``, one larger than ``max_pixels`` (its header read before decoding) or one
    that cannot be read."""
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise ValueError(f"no images in {folder}")
    if len(paths) > limit:
        raise ValueError(f"{folder} holds {len(paths)} images, more than {limit}")
    samples = []
    for path in paths:
        bgr = _read_photo(path, max_pixels)
        samples.append(Sample(path.stem, bgr, np.zeros(bgr.shape[:2], bool)))
    return samples


def _training_set(samples: list[Sample]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xs, ys, ws = [], [], []
    for sample in samples:
        size = working_size(sample.bgr.shape)
        fire = cv2.resize(sample.fire.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).ravel() > 0
        xs.append(features(cv2.resize(sample.bgr, size, interpolation=cv2.INTER_AREA)))
        ys.append(fire)
        on, off = max(int(fire.sum()), 1), max(int((~fire).sum()), 1)
        ws.append(np.where(fire, 0.5 / on, 0.5 / off) * len(fire))
    return np.vstack(xs), np.concatenate(ys), np.concatenate(ws)


def train(samples: list[Sample], trees: int = 40, depth: int = 6, rate: float = 0.3, seed: int = 0) -> FlameModel:
    """A flame model grown on ``samples``."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    x, y, w = _training_set(samples)
    if y.all() or not y.any():
        raise ValueError("the training masks need both fire and not fire")
    classifier = HistGradientBoostingClassifier(max_iter=trees, max_depth=depth, learning_rate=rate,
                                                early_stopping=False, random_state=seed)
    classifier.fit(x, y, sample_weight=w)
    return flattened(classifier)


def flattened(classifier) -> FlameModel:
    """The trees of a fitted binary HistGradientBoostingClassifier as one FlameModel (global node indices)."""
    parts, roots, offset = [], [], 0
    for (tree,) in classifier._predictors:
        nodes = tree.nodes
        leaf = nodes["is_leaf"].astype(bool)
        parts.append((np.where(leaf, -1, nodes["feature_idx"]), nodes["num_threshold"],
                      np.where(leaf, 0, nodes["left"].astype(np.int64) + offset),
                      np.where(leaf, 0, nodes["right"].astype(np.int64) + offset), nodes["value"]))
        roots.append(offset)
        offset += len(nodes)
    feature, threshold, left, right, value = (np.concatenate(column) for column in zip(*parts))
    return FlameModel(feature.astype(np.int64), threshold.astype(np.float64), left, right, value.astype(np.float64),
                      np.array(roots, np.int64), float(np.ravel(classifier._baseline_prediction)[0]))


def chen_mask(bgr: np.ndarray) -> np.ndarray:
    """Chen et al. (2004)'s fire colour rule (H, W) bool: R > 115, R ≥ G > B, S ≥ (255 − R)·0.2/115·255."""
    b, g, r = (bgr[..., i].astype(np.float32) for i in range(3))
    saturation = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)[..., 1].astype(np.float32) / 255.0
    return (r > 115) & (r >= g) & (g > b) & (saturation >= (255.0 - r) * 0.2 / 115)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def leave_one_image_out(samples: list[Sample], progress=None, fire_free: list[Sample] = (),
                        **train_args) -> list[tuple[str, FlameModel]]:
    """(the left-out image's name, the model trained on all the others and on ``fire_free``) for each
    sample."""
    models = []
    for k, sample in enumerate(samples):
        if progress:
            progress(f"training without {sample.name} ({k + 1} of {len(samples)})")
        models.append((sample.name, train(samples[:k] + samples[k + 1:] + list(fire_free), **train_args)))
    return models
