"""Template identification by the phase-only matched filter, against normalised correlation."""

import cv2
import numpy as np
import pytest

from aiip_core.identification import ncc, pomf
from tests.aiip_core.test_homography import textured


def helicopter(size=33):
    """A grey helicopter seen from above: fuselage, rotor bar, tail boom."""
    t = np.full((size, size), 90, np.uint8)
    c = size // 2
    cv2.circle(t, (c, c), size // 4 + 1, 200, -1)
    cv2.line(t, (2, c), (size - 3, c), 40, 2)
    cv2.line(t, (c, c), (c, size - 2), 170, 3)
    return t


def scenes(sigma, count=12, seed=0, gain=1.0):
    """(window, top-left) with the template pasted on terrain texture, then noise of ``sigma`` grey levels."""
    rng = np.random.default_rng(seed)
    background = textured(5, (160, 160)).astype(np.float32)
    template = helicopter().astype(np.float32)
    for _ in range(count):
        x0, y0 = (int(v) for v in rng.integers(10, 110, 2))
        window = background.copy()
        window[y0:y0 + 33, x0:x0 + 33] = gain * template
        ramp = np.linspace(0, 60, 160, dtype=np.float32)[None, :]            # uneven light across the window
        yield np.clip(window + ramp + rng.normal(0, sigma, window.shape), 0, 255).astype(np.uint8), (x0, y0)


@pytest.mark.parametrize("sigma", [20, 60])
def test_the_phase_only_filter_finds_the_template_with_a_far_sharper_peak_than_ncc(sigma):
    template = helicopter()
    ours, theirs = [], []
    for window, (x0, y0) in scenes(sigma):
        found, reference = pomf(window, template), ncc(window, template)
        assert np.hypot(found.top_left[0] - x0, found.top_left[1] - y0) < 1.0
        assert found.centre == pytest.approx((found.top_left[0] + 16, found.top_left[1] + 16))
        ours.append(found.psr)
        theirs.append(reference.psr)
    assert np.median(ours) > 1.5 * np.median(theirs)                 # NCC's peak is much flatter


def test_derivatives_beat_grey_levels_on_the_same_scenes():
    template = helicopter()
    derivative, grey = [], []
    for window, _ in scenes(20, gain=0.7):                           # the object darker than its template
        derivative.append(pomf(window, template).psr)
        grey.append(pomf(window, template, derivatives=False).psr)
    assert np.median(derivative) > 1.1 * np.median(grey)


def test_a_template_absent_from_the_window_gives_a_low_peak_to_sidelobe_ratio():
    template = helicopter()
    present = [pomf(w, template).psr for w, _ in scenes(20, count=6)]
    background = textured(5, (160, 160))
    absent = pomf(background, template).psr
    assert absent < 0.6 * min(present)


def test_a_template_larger_than_the_window_is_refused():
    with pytest.raises(ValueError, match="larger than the window"):
        pomf(np.zeros((20, 20), np.uint8), helicopter())
