"""Stabilisation: every frame of a sequence referred to a reference frame.

Each frame is matched against the current reference (the motion predicted from
the previous frames is the guess, so matching is guided from the start); when
the support or the overlap with the reference falls too low, the previous frame
becomes the reference (at once, without a search, when the guess already puts
the frame mostly outside it). The predicted motion is the mean of the last
motions, not the last one alone: a vibrating camera's jitter, random from frame
to frame, enters one motion twice and the mean of three about half as much. The
search around the guess is as wide as the prediction typically missed over
the last frames (their median; at least the matching's own window, at most
three times it), so a camera whose jitter
outgrows the window is still found around its guess rather than searched for
from scratch. The reference's pyramid and its selected blocks are made
once (:func:`~aiip_core.homography.prepare`), and the reference's blocks
are searched in each new frame. The chain of homographies is kept, so every frame still
relates to the first frame of the sequence: ``H_first_from_cur =
H_first_from_ref @ H_ref_from_cur``.

What moves on its own (a boat, a vehicle, glinting water) is kept out of a
reference: before a frame becomes one, its pixels that the frame before it,
warped by the ground's motion, does not explain hold none of its blocks, so a
textured moving thing cannot take the fit from the plainer ground around it.

Matching is on the coarse level only (fast); a frame that even the previous
frame does not match that way (a fast turn) gets the slow full-resolution
search. A frame that nothing matches is a failure step; when the next frame does
not match the last good one either, it starts a new **segment** (a new first
frame): the chain cannot cross frames that relate to nothing before them.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from aiip_core.features import FeatureParams, select
from aiip_core.homography import HomographyFailure, HomographyFit, estimate, prepare, reversed_fit
from aiip_core.independent_motion import difference_mask, solid
from aiip_core.matching import MatchParams
from aiip_core.pyramid import Pyramid, coarse_levels, rescale


@dataclass(frozen=True)
class StabiliserParams:
    min_inliers: int = 40
    min_overlap: float = 0.5
    max_moving: float = 0.5      # a reference's pixels that moved on their own, above this share: not trusted
    motion_memory: int = 3       # the last motions whose mean predicts the next one
    miss_margin: float = 1.25    # the search around the prediction: this times its median recent miss
    match: MatchParams = MatchParams(fallback=None)   # a weak match renews the reference: no slow search first
    rescue: MatchParams = MatchParams()               # for a frame the previous one does not match on the coarse level


@dataclass(frozen=True)
class Step:
    """What the stabiliser made of one frame. Homographies are None when ``status`` is not "ok"."""

    index: int
    status: str
    ref_index: int
    H_ref_from_cur: np.ndarray | None
    H_first_from_cur: np.ndarray | None
    H_prev_from_cur: np.ndarray | None
    inliers: int
    outliers_px: np.ndarray          # (N, 2) current-frame points that do not follow the homography
    residual_px: float
    inliers_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    segment: int = 0                 # counts the times the chain had to start again
    prev_index: int | None = None    # the frame H_prev_from_cur maps to (the last one that was ok)


def has_texture(gray: np.ndarray, min_blocks: int = 8) -> bool:
    """Whether a frame has enough stable blocks to be matched at all (not blank, dark or blurred)."""
    return len(select(gray, FeatureParams(max_features=min_blocks, min_distance_px=8))) >= min_blocks


@lru_cache(maxsize=8)
def _grid(width: int, height: int, samples: int, inner: bool) -> np.ndarray:
    """Homogeneous points (samples², 3) spread over a width × height frame: edge to edge, or (``inner``) over
    its middle two thirds."""
    (x0, x1), (y0, y1) = ((width / 6, 5 * width / 6), (height / 6, 5 * height / 6)) if inner else \
        ((0, width - 1), (0, height - 1))
    xs, ys = np.meshgrid(np.linspace(x0, x1, samples), np.linspace(y0, y1, samples))
    points = np.column_stack([xs.ravel(), ys.ravel(), np.ones(xs.size)])
    points.flags.writeable = False
    return points


def overlap(H_ref_from_cur: np.ndarray, width: int, height: int, samples: int = 16) -> float:
    """Fraction of the current frame that lands inside the reference frame."""
    pts = _grid(width, height, samples, False) @ H_ref_from_cur.T
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = pts[:, :2] / pts[:, 2:]
    inside = (pts[:, 2] > 0) & (xy[:, 0] >= 0) & (xy[:, 0] < width) & (xy[:, 1] >= 0) & (xy[:, 1] < height)
    return float(inside.mean())


def miss_px(predicted: np.ndarray, found: np.ndarray, width: int, height: int) -> float:
    """Largest distance (px) between where two homographies put a 3×3 grid of the frame's inner points."""
    points = _grid(width, height, 3, True)
    a, b = points @ predicted.T, points @ found.T
    return float(np.max(np.linalg.norm(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:], axis=1)))


class Stabiliser:
    """Feed grey frames in order with :meth:`step`; it owns the reference and the chain."""

    def __init__(self, params: StabiliserParams = StabiliserParams(), rng: np.random.Generator | None = None) -> None:
        self.params = params
        self.rng = rng or np.random.default_rng(0)
        self._ref = None             # (index, pyramid, H_first_from_ref)
        self._prev = None            # (index, pyramid, H_first_from_prev, H_ref_from_prev)
        self._before_prev: Pyramid | None = None   # the frame before prev (prev from it: the last motion)
        self._motions: deque[np.ndarray] = deque(maxlen=params.motion_memory)  # H_prev_from_cur, last frames
        self._misses_px: deque[float] = deque(maxlen=params.motion_memory)     # their prediction's misses
        self._count = 0
        self._segment = 0
        self._lost = False

    def _match(self, frame: Pyramid, ref: Pyramid, guess: np.ndarray,
               params: MatchParams | None = None) -> HomographyFit | HomographyFailure:
        """H_ref_from_cur of a frame, given a guess of it: the reference's blocks searched in the frame."""
        found = estimate(ref, frame, params or self.params.match, guess=np.linalg.inv(guess), rng=self.rng)
        return reversed_fit(found) if found else found

    def _predicted_motion(self) -> np.ndarray:
        """H_prev_from_cur expected of the next frame: the mean of the last motions (a vibrating camera's jitter
        enters the last motion twice, a mean of three of them about half as much; the element-wise mean of
        homographies normalised to h33 = 1, near enough for motions between frames)."""
        if not self._motions:
            return np.eye(3)
        mean = sum(self._motions) / len(self._motions)
        return mean / mean[2, 2]

    def _search_params(self, shape: tuple[int, int]) -> MatchParams:
        """The matching's params with the search around the guess wide enough for the prediction's
        typical miss (the median of the last ones, a vibrating camera's), at least the params' own window, at
        most three times it."""
        base = self.params.match
        misses = sorted(self._misses_px) or [0.0]
        scale = 2.0 ** -coarse_levels(shape, base.coarse_min_side_px)
        need = math.ceil(misses[len(misses) // 2] * scale * self.params.miss_margin)
        window = min(max(need, base.guess_window_px), 3 * base.guess_window_px)
        return base if window == base.guess_window_px else replace(base, guess_window_px=window)

    def _exclude_moving(self, prev: Pyramid) -> None:
        """Before the previous frame becomes the reference: its pixels that the frame before it, warped by
        the ground's motion, does not explain (:func:`~aiip_core.independent_motion.difference_mask` on the
        half-resolution level, each region filled to its convex hull) hold none of its blocks. A reference's
        blocks on a boat, a vehicle or glinting water would otherwise be matched in every frame after it,
        and where they reach more of the frame than the plain ground left around them, they take the fit.
        Not when they are more than ``max_moving`` of the frame: the ground fills the view, so the motion
        was not the ground's."""
        if self._before_prev is None:
            return
        H_before_from_prev = self._motions[-1]           # the motion of the step that made prev the last frame
        level = min(1, len(prev) - 1)
        moving = solid(difference_mask(self._before_prev[level], prev[level],
                                       rescale(np.linalg.inv(H_before_from_prev), 2.0 ** -level)))
        if moving.mean() <= self.params.max_moving:
            prev.exclude_moving(moving)

    def _start(self, index: int, frame: Pyramid) -> Step:
        """Make a frame the first of a (new) segment."""
        identity = np.eye(3)
        self._ref = (index, frame, identity)
        self._prev = (index, frame, identity, identity)
        self._before_prev = None
        self._motions.clear()
        self._misses_px.clear()
        return Step(index, "ok", index, identity, identity, None, 0, np.zeros((0, 2)), 0.0, segment=self._segment)

    def step(self, gray: np.ndarray) -> Step:
        """Refer one grey frame (H, W) uint8 to the reference."""
        index = self._count
        self._count += 1
        h, w = gray.shape
        frame = prepare(gray, self.params.match)
        if self._ref is None:
            return self._start(index, frame)
        ref_index, ref, H_first_from_ref = self._ref
        motion = self._predicted_motion()
        guess = self._prev[3] @ motion                   # the camera keeps moving as it did
        search = self._search_params(gray.shape)
        if self._prev[0] != ref_index and overlap(guess, w, h) < self.params.min_overlap:
            fit = HomographyFailure("the guess leaves the reference")
        else:
            fit = self._match(frame, ref, guess, search)
        weak = (not fit) or fit.n_inliers < self.params.min_inliers or overlap(fit.H, w, h) < self.params.min_overlap
        if weak and self._prev[0] != ref_index:          # renew the reference with the previous frame
            prev_index, prev, H_first_from_prev, _ = self._prev
            self._exclude_moving(prev)
            self._ref = (prev_index, prev, H_first_from_prev)
            ref_index, ref, H_first_from_ref = self._ref
            fit = self._match(frame, ref, motion, search)
        if not fit or fit.n_inliers < self.params.min_inliers // 2:
            if self._prev[0] == ref_index:               # even the previous frame: search it thoroughly
                rescued = self._match(frame, ref, motion, self.params.rescue)
                if rescued and rescued.n_inliers >= self.params.min_inliers // 2:
                    fit = rescued
        if not fit or fit.n_inliers < self.params.min_inliers // 2:
            if self._lost and has_texture(gray):         # two frames in a row relate to nothing before
                self._lost = False
                self._segment += 1
                return self._start(index, frame)
            reason = fit.reason if not fit else f"too little support ({fit.n_inliers} inliers)"
            self._lost = True
            return Step(index, reason, ref_index, None, None, None, 0 if not fit else fit.n_inliers,
                        np.zeros((0, 2)), 0.0, segment=self._segment)
        H_first_from_cur = H_first_from_ref @ fit.H
        H_first_from_cur /= H_first_from_cur[2, 2]
        H_prev_from_cur = np.linalg.solve(self._prev[2], H_first_from_cur)
        H_prev_from_cur /= H_prev_from_cur[2, 2]
        prev_index = self._prev[0]
        self._before_prev = self._prev[1]
        self._prev = (index, frame, H_first_from_cur, fit.H)
        self._misses_px.append(miss_px(motion, H_prev_from_cur, w, h))
        self._motions.append(H_prev_from_cur)
        self._lost = False
        return Step(index, "ok", ref_index, fit.H, H_first_from_cur, H_prev_from_cur, fit.n_inliers,
                    fit.outliers_a, fit.residual_px, fit.matches.a[fit.inliers], segment=self._segment,
                    prev_index=prev_index)
