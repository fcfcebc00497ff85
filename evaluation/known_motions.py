"""Known motions applied to real photographs: pairs with a true homography, for tests and benchmarks.

A pair is cut from one source photograph (a real drone frame, a real fire photo): the first image is a
crop of it, the second the view of a camera that moved (shifted by a fraction of the width, turned,
zoomed, tilted), sampled from the same photograph, so that both are real texture to their borders (no
black margins). The second view then gets what a real camera adds between two frames: a non-linear
tone curve (auto-exposure, gamma, contrast), sensor noise, motion blur and JPEG compression.

numpy and OpenCV (the rotations of :mod:`geometry.camera`); every random draw comes from the ``rng`` given.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from geometry.camera import rot_x, rot_y, rot_z


@dataclass(frozen=True)
class WarpedPair:
    """Two grey images (H, W) uint8 and the true ``H_b_from_a`` (3×3) mapping pixels of A onto B."""

    a: np.ndarray
    b: np.ndarray
    H_b_from_a: np.ndarray
    displacement: float          # the second view's shift, fraction of the width
    tone: str                    # what was done to the second view's tones


@dataclass(frozen=True)
class Motion:
    """The ranges of the second camera's motion: shift (fraction of the width), rotation (deg), zoom, the
    perspective (corner offsets, fraction of the size)."""

    shift: tuple[float, float] = (0.01, 0.02)
    rotation_deg: float = 10.0
    scale: tuple[float, float] = (0.8, 1.25)
    perspective: float = 0.03


def _camera_motion(size: tuple[int, int], motion: Motion, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """``M`` (3×3) mapping pixels of the second view into the first (the second camera's footprint in
    the first image) and the shift drawn."""
    w, h = size
    shift = float(rng.uniform(*motion.shift))
    direction = rng.uniform(0, 2 * np.pi)
    angle = np.radians(rng.uniform(-motion.rotation_deg, motion.rotation_deg))
    scale = float(np.exp(rng.uniform(np.log(motion.scale[0]), np.log(motion.scale[1]))))
    c, s = np.cos(angle) * scale, np.sin(angle) * scale
    centre = np.array([w / 2, h / 2])
    moved = centre + shift * w * np.array([np.cos(direction), np.sin(direction)])
    M = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    M[:2, 2] = moved - M[:2, :2] @ centre
    corners = np.float32([[0, 0], [w, 0], [w, h], [0, h]])
    jitter = rng.uniform(-motion.perspective, motion.perspective, (4, 2)) * [w, h]
    P = cv2.getPerspectiveTransform(corners, (corners + jitter).astype(np.float32))
    return M @ P, shift


def tone(image: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    """A tone change between two frames, (H, W) uint8 in and out: ``none``, ``gamma`` (0.5 to 2),
    ``contrast`` (gain 0.6–1.5 and offset ±40, clipped), ``curve`` (an S-curve with a gamma), or
    ``palette`` (a thermal camera's iron-like palette rendered to grey, a non-monotone mapping)."""
    x = image.astype(np.float32) / 255.0
    if kind == "none":
        y = x
    elif kind == "gamma":
        y = x ** float(np.exp(rng.uniform(np.log(0.5), np.log(2.0))))
    elif kind == "contrast":
        y = x * float(rng.uniform(0.6, 1.5)) + float(rng.uniform(-40, 40)) / 255.0
    elif kind == "curve":
        k = float(rng.uniform(4, 10))
        y = 1 / (1 + np.exp(-k * (x ** float(rng.uniform(0.6, 1.6)) - 0.5)))
        y = (y - y.min()) / max(float(y.max() - y.min()), 1e-6)
    elif kind == "palette":
        coloured = cv2.applyColorMap(image, cv2.COLORMAP_INFERNO)
        return cv2.cvtColor(coloured, cv2.COLOR_BGR2GRAY)
    else:
        raise ValueError(f"unknown tone change {kind!r}")
    return np.clip(y * 255.0 + 0.5, 0, 255).astype(np.uint8)


def degrade(image: np.ndarray, rng: np.random.Generator, *, noise_sigma: float = 2.0, blur_px: int = 0,
            jpeg_quality: int = 85) -> np.ndarray:
    """A frame as a camera delivers it, (H, W) uint8: motion blur along a random direction over
    ``blur_px`` pixels, Gaussian sensor noise, JPEG compression."""
    out = image
    if blur_px > 1:
        kernel = np.zeros((blur_px, blur_px), np.float32)
        kernel[blur_px // 2, :] = 1.0 / blur_px
        R = cv2.getRotationMatrix2D((blur_px / 2 - 0.5, blur_px / 2 - 0.5), float(rng.uniform(0, 180)), 1.0)
        kernel = cv2.warpAffine(kernel, R, (blur_px, blur_px))
        out = cv2.filter2D(out, -1, kernel / max(float(kernel.sum()), 1e-6))
    if noise_sigma > 0:
        out = np.clip(out + rng.normal(0, noise_sigma, out.shape), 0, 255).astype(np.uint8)
    if jpeg_quality < 100:
        out = cv2.imdecode(cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])[1], cv2.IMREAD_GRAYSCALE)
    return out


def warped_pair(source: np.ndarray, rng: np.random.Generator, *, size: tuple[int, int] = (640, 480),
                motion: Motion = Motion(), tone_kind: str = "none", blur_px: int = 0, noise_sigma: float = 2.0,
                jpeg_quality: int = 85, tries: int = 50) -> WarpedPair | None:
    """A pair of ``size`` (width, height) cut from ``source`` (H, W) uint8 grey, the second view moved by
    ``motion``; None when no such motion keeps both views inside the source within ``tries`` draws."""
    sh, sw = source.shape
    w, h = size
    corners = np.float32([[0, 0], [w, 0], [w, h], [0, h]]).reshape(-1, 1, 2)
    for _ in range(tries):
        M, shift = _camera_motion(size, motion, rng)
        room = np.array([sw - w, sh - h], np.float64)
        if (room < 0).any():
            return None
        footprint = cv2.perspectiveTransform(corners.astype(np.float64), M).reshape(-1, 2)
        low, high = footprint.min(axis=0), footprint.max(axis=0)
        # place the first view so that both footprints lie inside the source, 2 px from its edges
        lo = np.maximum(2 - np.minimum(low, 0), 2)
        hi = np.array([sw, sh]) - 2 - np.maximum(high, [w, h])
        if (hi < lo).any():
            continue
        offset = rng.uniform(lo, hi)
        T = np.array([[1, 0, offset[0]], [0, 1, offset[1]], [0, 0, 1.0]])
        a = cv2.warpPerspective(source, T, size, flags=cv2.WARP_INVERSE_MAP | cv2.INTER_LINEAR)
        b = cv2.warpPerspective(source, T @ M, size, flags=cv2.WARP_INVERSE_MAP | cv2.INTER_AREA)
        b = degrade(tone(b, tone_kind, rng), rng, noise_sigma=noise_sigma, blur_px=blur_px, jpeg_quality=jpeg_quality)
        a = degrade(a, rng, noise_sigma=noise_sigma, jpeg_quality=jpeg_quality)
        H = np.linalg.inv(M)
        return WarpedPair(a, b, H / H[2, 2], shift, tone_kind)
    return None


@dataclass(frozen=True)
class VibratingSequence:
    """Frames (H, W) uint8 of a camera vibrating over a real photograph and the true ``H_next_from_prev``
    (3×3) of every consecutive pair (``len(frames) - 1`` of them)."""

    frames: list[np.ndarray]
    H_next_from_prev: list[np.ndarray]


def vibrating_sequence(source: np.ndarray, rng: np.random.Generator, *, frames: int = 20,
                       size: tuple[int, int] = (640, 480), hfov_deg: float = 55.0, jitter_deg: float = 0.4,
                       drift_deg: float = 0.3, noise_sigma: float = 2.0, jpeg_quality: int = 85,
                       tries: int = 20) -> VibratingSequence | None:
    """A camera of ``size`` (width, height) and ``hfov_deg`` turning about its optical centre over
    ``source`` (H, W) uint8 grey, taken as the image plane of the first frame's camera: a steady pan and
    tilt of up to ``drift_deg`` a frame, and on top of it each frame's vibration, independent from frame to
    frame, of ``jitter_deg`` (σ) about each axis (MARVIN's 0.4° by default; at 55° and 640 px, 0.4° is
    about 4 px, so two frames differ by about 6 px on each axis). A pure rotation makes every frame a
    homography of the first, ``K R K⁻¹``, whatever the scene's relief: the truth is exact. Each frame is
    degraded as a camera delivers it (noise, JPEG). None when the views leave the source within ``tries``
    placements."""
    sh, sw = source.shape
    w, h = size
    f = (w / 2) / np.tan(np.radians(hfov_deg) / 2)
    K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])
    corners = np.float64([[0, 0], [w, 0], [w, h], [0, h]]).reshape(-1, 1, 2)
    for _ in range(tries):
        drift = rng.uniform(-drift_deg, drift_deg, 2)
        jitter = rng.normal(0, jitter_deg, (frames, 3))
        pan_tilt = drift * np.arange(frames)[:, None] + jitter[:, :2]    # pan about y, tilt about x, roll about z
        rotations = [rot_z(roll) @ rot_x(tilt) @ rot_y(pan) for (pan, tilt), roll in zip(pan_tilt, jitter[:, 2])]
        # x_first = K R_i^T K^-1 x_i: where frame i's pixels lie on the first frame's image plane
        first_from = [K @ R.T @ np.linalg.inv(K) for R in rotations]
        footprints = np.vstack([cv2.perspectiveTransform(corners, M).reshape(-1, 2) for M in first_from])
        low, high = footprints.min(axis=0), footprints.max(axis=0)
        lo, hi = 2 - low, np.array([sw, sh]) - 2 - high
        if (hi < lo).any():
            continue
        offset = rng.uniform(lo, hi)
        T = np.array([[1, 0, offset[0]], [0, 1, offset[1]], [0, 0, 1.0]])
        images = [degrade(cv2.warpPerspective(source, T @ M, size, flags=cv2.WARP_INVERSE_MAP | cv2.INTER_LINEAR),
                          rng, noise_sigma=noise_sigma, jpeg_quality=jpeg_quality) for M in first_from]
        truths = []
        for prev, nxt in zip(first_from, first_from[1:]):
            H = np.linalg.solve(nxt, prev)              # next-from-first @ first-from-prev
            truths.append(H / H[2, 2])
        return VibratingSequence(images, truths)
    return None


def scene_correspondences(a: np.ndarray, b: np.ndarray, ratio: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """Correspondences (N, 2) px of two grey images whatever the scene's relief: SIFT (8000 features,
    Lowe's ``ratio`` test) verified by the epipolar geometry alone (MAGSAC, 1 px). The reference a
    homography is judged against where no truth exists."""
    sift = cv2.SIFT_create(8000)
    (ka, da), (kb, db) = (sift.detectAndCompute(image, None) for image in (a, b))
    pairs = [m for m, n in cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2) if m.distance < ratio * n.distance]
    pa = np.float64([ka[m.queryIdx].pt for m in pairs])
    pb = np.float64([kb[m.trainIdx].pt for m in pairs])
    _, mask = cv2.findFundamentalMat(pa, pb, cv2.USAC_MAGSAC, 1.0, 0.9999, 10000)
    keep = mask.ravel() == 1
    return pa[keep], pb[keep]


def with_moving_object(frames: list[np.ndarray], object_image: np.ndarray, rng: np.random.Generator, *,
                       area: float = 0.15, speed_px: float = 12.0, water: float = 0.0) -> list[np.ndarray]:
    """Real frames (H, W) uint8 with what moves on its own pasted in: a textured object (a crop of
    ``object_image``, ``area`` of the frame, e.g. a boat or a vehicle) crossing the frames at ``speed_px`` a
    frame in a random direction, bouncing off the edges; and, with ``water`` > 0, that fraction of the frame
    (a band along its bottom) turned to water: the scene's texture flattened to a tenth of its contrast under
    glints that change from frame to frame. The scene's own motion is untouched: the stabilisation judged on
    these frames is judged against the reference made on the original ones."""
    h, w = frames[0].shape
    side_h = int(round(np.sqrt(area * w * h * 3 / 4)))
    side_w = int(round(side_h * 4 / 3))
    oh, ow = object_image.shape
    y0, x0 = rng.integers(0, oh - side_h), rng.integers(0, ow - side_w)
    patch = object_image[y0:y0 + side_h, x0:x0 + side_w]
    position = np.array([rng.uniform(0, w - side_w), rng.uniform(0, h - side_h)])
    angle = rng.uniform(0, 2 * np.pi)
    velocity = speed_px * np.array([np.cos(angle), np.sin(angle)])
    band = int(round(water * h))
    out = []
    for frame in frames:
        image = frame.copy()
        if band:
            calm = image[h - band:].astype(np.float32)
            calm = calm.mean() + 0.1 * (calm - calm.mean())
            glints = cv2.GaussianBlur(rng.normal(0, 12, calm.shape).astype(np.float32), (0, 0), 1.5)
            image[h - band:] = np.clip(calm + glints, 0, 255).astype(np.uint8)
        x, y = np.round(position).astype(int)
        image[y:y + side_h, x:x + side_w] = patch
        out.append(image)
        position += velocity
        for axis, limit in ((0, w - side_w), (1, h - side_h)):
            if not 0 <= position[axis] <= limit:
                velocity[axis] = -velocity[axis]
                position[axis] = np.clip(position[axis], 0, limit)
    return out
