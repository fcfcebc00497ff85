"""Following one object through a frame sequence: candidates of independent motion, identified
by the phase-only matched filter, with identity kept when the frame rate is low.

Per frame, given the camera's frame-to-frame homography:

1. **Predict** where the object is: its last position carried by the camera's
   motion, plus its own image velocity (estimated from the last two fixes) times
   the time since.
2. **Search** the template with the phase-only filter (on derivatives) in windows
   around the prediction and around each candidate region of independent motion
   (:mod:`.independent_motion`); when the object is lost, around every candidate.
   The window's margin grows with the time since the last fix, so a low frame
   rate (a large jump) still falls inside.
3. **Decide**: the best peak-to-sidelobe ratio over ``min_psr`` is a fix
   (``found``); otherwise the prediction stands (``coasting``) for up to
   ``coast_s``, then the object is ``lost``.
4. **Verify, scale and adapt**: the peak is a fix only where the template also
   correlates (normalised correlation) and fits inside the frame; the template
   a step smaller and a step larger is compared there too (NCC is comparable
   between sizes, unlike the PSR), and one that leads on average over the last
   fixes becomes the template, so the track follows slow changes of the
   object's size (nearer, farther, a zoom). A fix that correlates well
   (``adapt_min_ncc``) also moves a second, **adapted** template a little
   (``adapt_rate``) toward what the object looks like now (a walking person, a
   vehicle turning, the light changing); it is searched for when the first
   template, which stays the object as it was cut, finds nothing. The first one
   keeps the fixes exact, the second keeps the object found as it changes.

Pure: frames in, :class:`TrackFix` out.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip_core.identification import ncc, pomf
from aiip_core.independent_motion import MotionParams, candidates


IDENTIFY = {"pomf": pomf, "ncc": ncc}


@dataclass(frozen=True)
class TrackerParams:
    min_psr: float = 5.0             # a fix on a region of independent motion needs this peak-to-sidelobe ratio
    static_extra_psr: float = 5.0    # ... and this much more where nothing moved and no track leads
    near_prediction_px: float = 6.0  # a fix this close to the track's prediction is expected
    margin_px: float = 24.0          # search margin around a prediction, at the last fix
    margin_growth_px_s: float = 60.0  # ... growing with the time since it
    max_margin_px: float = 120.0
    coast_s: float = 2.0             # how long a prediction stands without a fix
    scale_step: float = 0.07         # relative size step of the template tried after each fix
    scale_gain: float = 0.02         # ... taken when its normalised correlation leads by this much on average
    scale_memory: float = 0.5        # ... averaged over the fixes with this weight on the past
    scale_min_ncc: float = 0.6       # ... and at least this (the object's own scale correlates at 0.7-0.9)
    max_speed_px_s: float = 150.0    # the object's own image velocity is capped at this
    verify_ncc: float = 0.5          # a peak is a fix only if the template correlates there (NCC) this well
    adapt_rate: float = 0.15         # a well-correlated fix blends this much of the object's look into the template
    adapt_min_ncc: float = 0.6       # ... when the template correlates there at least this well
    motion: MotionParams = MotionParams()
    identify: str = "pomf"           # or "ncc": OpenCV's normalised correlation, for comparison


@dataclass(frozen=True)
class TrackFix:
    """Where the object is in one frame: ``state`` found / coasting / lost, ``centre`` (x, y) px, ``box``
    (x, y, w, h) px, ``score`` (the fix's PSR, 0 when not found)."""

    state: str
    centre: tuple[float, float] | None
    box: tuple[float, float, float, float] | None
    score: float


class Tracker:
    """One template followed through grey frames (H, W) uint8."""

    def __init__(self, template: np.ndarray, params: TrackerParams = TrackerParams()) -> None:
        if template.ndim != 2 or min(template.shape) < 8:
            raise ValueError("the template must be a grey image at least 8 × 8 pixels")
        self.original = template                    # as it was cut
        self.look = template.astype(np.float32)     # adapted to the object's look, at the first scale
        self.template = template                    # at the current scale
        self.scale = 1.0
        self._scale_lead = [0.0, 0.0]               # averaged NCC lead of the smaller and the larger scale
        self.params = params
        self.centre: np.ndarray | None = None       # last known (or predicted) centre, px
        self.velocity = np.zeros(2)                 # image velocity of the object itself, px/s
        self.last_fix_ns: int | None = None
        self.last_stamp_ns: int | None = None

    def step(self, previous: np.ndarray | None, current: np.ndarray, H_cur_from_prev: np.ndarray | None,
             stamp_ns: int, outliers_px: np.ndarray | None = None) -> TrackFix:
        """The object in ``current``; ``previous`` and the homography may be None (first frame, or the
        stabiliser failed), which leaves only a search around the prediction or, when lost, the whole frame."""
        h, w = current.shape
        dt = 0.0 if self.last_stamp_ns is None else max(0.0, (stamp_ns - self.last_stamp_ns) / 1e9)
        predicted = self._predict(H_cur_from_prev, dt)
        since_fix = np.inf if self.last_fix_ns is None else (stamp_ns - self.last_fix_ns) / 1e9
        margin = min(self.params.margin_px + self.params.margin_growth_px_s * min(since_fix, 10.0),
                     self.params.max_margin_px)
        moving = []
        if previous is not None and H_cur_from_prev is not None:
            moving = candidates(previous, current, H_cur_from_prev, outliers_px, self.params.motion)
        windows = [(np.array(c.centre), c.box) for c in moving]
        if predicted is not None and since_fix <= self.params.coast_s:
            windows.append((predicted, None))
        if not windows:
            windows, margin = [(np.array([w / 2, h / 2]), None)], max(w, h)   # nothing to go on: the whole frame
        fresh = self.last_fix_ns is None
        self.last_stamp_ns = stamp_ns
        adapted = self._at_scale(self.look, self.scale) if self.params.adapt_rate > 0 else None
        for template in (self.template, adapted):
            if template is None:
                continue
            found = self._identify(current, template, windows, margin, moving, predicted, fresh)
            if found is None:
                continue
            psr, at, correlation = found
            if predicted is not None and dt > 0:       # the object's own motion: the camera's taken out
                carried = predicted - self.velocity * dt
                velocity = 0.5 * self.velocity + 0.5 * (at - carried) / dt
                speed = float(np.linalg.norm(velocity))         # a jump to a look-alike must not fling the track
                self.velocity = velocity * min(1.0, self.params.max_speed_px_s / max(speed, 1e-9))
            if template is self.template:
                self._rescale(current, at, correlation)
            if correlation >= self.params.adapt_min_ncc and self.params.adapt_rate > 0:
                self._adapt(current, at)
            self.centre, self.last_fix_ns = at, stamp_ns
            return TrackFix("found", tuple(at), self._box(at), float(psr))
        self.centre = predicted
        if predicted is None or since_fix > self.params.coast_s:
            self.centre, self.velocity = None, np.zeros(2)
            return TrackFix("lost", None, None, 0.0)
        return TrackFix("coasting", tuple(predicted), self._box(predicted), 0.0)

    def _identify(self, current: np.ndarray, template: np.ndarray, windows, margin: float, moving,
                  predicted: np.ndarray | None, fresh: bool) -> tuple[float, np.ndarray, float] | None:
        """The best verified fix (PSR, centre (2,), its NCC) of ``template`` in the search windows, or None."""
        h, w = current.shape
        th, tw = template.shape
        passed = []
        for centre, _ in windows:
            x0 = int(max(0, centre[0] - tw / 2 - margin))
            y0 = int(max(0, centre[1] - th / 2 - margin))
            x1 = int(min(w, centre[0] + tw / 2 + margin))
            y1 = int(min(h, centre[1] + th / 2 + margin))
            if x1 - x0 < tw or y1 - y0 < th:
                continue
            match = IDENTIFY[self.params.identify](current[y0:y1, x0:x1], template)
            at = np.array([x0 + match.centre[0], y0 + match.centre[1]])
            # a fix where something moved on its own, or where the track said it would be, or the first of a
            # new track (its template was just cut from this stream), is what the method looks for; one
            # elsewhere (a look-alike in the scene) must be clearer
            expected = fresh or any(_inside(at, c.box, th / 2) for c in moving) or (
                predicted is not None and np.linalg.norm(at - predicted) <= self.params.near_prediction_px)
            needed = self.params.min_psr if expected else self.params.min_psr + self.params.static_extra_psr
            if match.psr >= needed:
                passed.append((match, at))
        for match, at in sorted(passed, key=lambda p: -p[0].psr):
            correlation = self._correlation(current, at, template)
            if correlation is not None and correlation >= self.params.verify_ncc:
                return match.psr, at, correlation
        return None                                    # not the template: texture, or the object half out of view

    @staticmethod
    def _correlation(current: np.ndarray, at: np.ndarray, template: np.ndarray) -> float | None:
        """The best normalised correlation of ``template`` within 3 px of ``at``; None when it does not fit
        inside the frame there (or is under 8 px)."""
        h, w = current.shape
        reach = 3 + max(template.shape) // 2 + 1
        x0, y0 = int(at[0]) - reach, int(at[1]) - reach
        x1, y1 = int(at[0]) + reach + 1, int(at[1]) + reach + 1
        if min(template.shape) < 8 or x0 < 0 or y0 < 0 or x1 > w or y1 > h:
            return None
        surface = cv2.matchTemplate(current[y0:y1, x0:x1], template, cv2.TM_CCOEFF_NORMED)
        return float(np.nan_to_num(surface, nan=-1.0).max())

    def _rescale(self, current: np.ndarray, at: np.ndarray, correlation: float) -> None:
        """Move to the neighbouring scale (a step smaller or larger) that has correlated better at the fixes
        than the current one's ``correlation`` (NCC is comparable between template sizes, which the PSR is
        not): each neighbour's lead is averaged (exponentially, ``scale_memory``) so that one noisy frame
        does not move it."""
        step = self.params.scale_step
        for i, scale in enumerate((self.scale * (1 - step), self.scale / (1 - step))):   # 0: smaller, 1: larger
            template = self._at_scale(self.original, scale)
            if template is None:
                continue
            neighbour = self._correlation(current, at, template)
            if neighbour is None:
                continue
            self._scale_lead[i] = self.params.scale_memory * self._scale_lead[i] + \
                (1 - self.params.scale_memory) * (neighbour - correlation)
            if self._scale_lead[i] > self.params.scale_gain and neighbour >= self.params.scale_min_ncc:
                self.scale, self.template = scale, template
                self._scale_lead = [0.0, 0.0]
                return

    @staticmethod
    def _at_scale(template: np.ndarray, scale: float) -> np.ndarray | None:
        """A template (the first, or the adapted one) resized by ``scale``, uint8; None under 8 px."""
        size = int(round(template.shape[1] * scale)), int(round(template.shape[0] * scale))
        if min(size) < 8:
            return None
        resized = cv2.resize(template, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
        return np.clip(resized.astype(np.float32) + 0.5, 0, 255).astype(np.uint8)

    def _adapt(self, current: np.ndarray, at: np.ndarray) -> None:
        """Blend the object's look at the fix ``at`` into the adapted template (``adapt_rate``)."""
        th, tw = self.template.shape
        if at[0] - tw / 2 < 0 or at[1] - th / 2 < 0 or at[0] + tw / 2 > current.shape[1] or at[1] + th / 2 > current.shape[0]:
            return
        # centred on the fix to the sub-pixel (the match's centre is its top-left + (size - 1) / 2): a patch
        # cut half a pixel off would walk the template away from the object, blend after blend
        patch = cv2.getRectSubPix(current, (tw, th), (float(at[0]), float(at[1])), patchType=cv2.CV_32F)
        look = cv2.resize(patch, self.look.shape[::-1], interpolation=cv2.INTER_LINEAR)
        self.look = (1 - self.params.adapt_rate) * self.look + self.params.adapt_rate * look

    def _predict(self, H_cur_from_prev: np.ndarray | None, dt: float) -> np.ndarray | None:
        if self.centre is None:
            return None
        centre = self.centre
        if H_cur_from_prev is not None:
            p = np.asarray(H_cur_from_prev) @ np.array([centre[0], centre[1], 1.0])
            centre = p[:2] / p[2]
        return centre + self.velocity * dt

    def _box(self, centre: np.ndarray) -> tuple[float, float, float, float]:
        th, tw = self.template.shape
        return (float(centre[0] - tw / 2), float(centre[1] - th / 2), float(tw), float(th))


def warm_up() -> None:
    """Load the compiled kernels (peak interpolation) on a synthetic sequence, so that a service's first
    frame is not late."""
    rng = np.random.default_rng(0)
    ground = cv2.GaussianBlur(rng.integers(0, 255, (120, 160), dtype=np.uint8), (5, 5), 0)
    tracker = Tracker(ground[50:70, 70:90].copy())
    tracker.step(None, ground, None, 0)
    tracker.step(ground, np.roll(ground, 2, axis=1), np.eye(3), 200_000_000)


def score(fixes: list[tuple[TrackFix, tuple[float, float, float, float] | None]]) -> tuple[float, float, float]:
    """Recall, precision and median centre error (px) of fixes against the true boxes (x, y, w, h) of
    their frames (None: not in view). A found fix is right when its centre is within the box's width of
    the true centre; a wrong fix on a frame where the object is in view also counts as a miss."""
    hits, errors, wrong, missed = 0, [], 0, 0
    for fix, box in fixes:
        truth = None if box is None else np.array([box[0] + box[2] / 2, box[1] + box[3] / 2])
        if fix.state == "found":
            error = np.inf if truth is None else float(np.linalg.norm(np.array(fix.centre) - truth))
            if truth is not None and error < box[2]:
                hits += 1
                errors.append(error)
            else:
                wrong += 1
                missed += truth is not None
        elif truth is not None:
            missed += 1
    return hits / max(hits + missed, 1), hits / max(hits + wrong, 1), float(np.median(errors)) if errors else np.inf


def _inside(point: np.ndarray, box: tuple[int, int, int, int], slack: float) -> bool:
    x, y, w, h = box
    return x - slack <= point[0] <= x + w + slack and y - slack <= point[1] <= y + h + slack
