"""Feature matching and robust homography on known warps and on the real graf sequence."""

import cv2
import numpy as np
import pytest

from aiip_services.core.homography import HomographyFailure, corner_error_px, estimate
from tests.conftest import SHARED_DATA

GRAF = SHARED_DATA / "graf"
UAV_PAIRS = SHARED_DATA / "uav_pairs"


def textured(seed=0, size=(480, 640)):
    """A grey image with texture at several scales (a stand-in for terrain)."""
    rng = np.random.default_rng(seed)
    h, w = size
    img = np.zeros(size, np.float32)
    for cells, weight in ((8, 1.0), (32, 0.6), (128, 0.4)):
        img += weight * cv2.resize(rng.random((cells * h // w + 1, cells)).astype(np.float32), (w, h),
                                   interpolation=cv2.INTER_CUBIC)
    for _ in range(400):
        cv2.circle(img, (int(rng.integers(0, w)), int(rng.integers(0, h))), int(rng.integers(2, 9)),
                   float(rng.uniform(0, 2.5)), -1)
    img = (img - img.min()) / (img.max() - img.min())
    return (255 * img).astype(np.uint8)


def homography_about_centre(angle_deg, scale, tx, ty, px=0.0, py=0.0, size=(640, 480)):
    w, h = size
    c = np.array([[1, 0, -w / 2], [0, 1, -h / 2], [0, 0, 1.0]])
    a = np.radians(angle_deg)
    R = np.array([[scale * np.cos(a), -scale * np.sin(a), tx], [scale * np.sin(a), scale * np.cos(a), ty],
                  [px, py, 1.0]])
    return np.linalg.inv(c) @ R @ c


@pytest.mark.parametrize("angle, scale, tx, ty, px, py", [
    (0, 1.0, 15, -10, 0, 0),
    (0, 1.0, 130, 60, 0, 0),          # a fifth of the width: beyond optical flow's reach
    (25, 1.0, 40, 20, 0, 0),
    (-60, 1.1, -30, 10, 0, 0),
    (10, 0.75, 20, 30, 0, 0),
    (5, 1.3, -20, -15, 0, 0),
    (8, 1.0, 20, 0, 2e-4, -1e-4),     # perspective
    (180, 1.0, 0, 0, 0, 0),
])
def test_known_homographies_are_recovered(angle, scale, tx, ty, px, py):
    a = textured(1)
    H = homography_about_centre(angle, scale, tx, ty, px, py)
    b = cv2.warpPerspective(a, H, (640, 480))
    fit = estimate(a, b)
    assert fit, getattr(fit, "reason", "")
    assert corner_error_px(fit.H, H, 640, 480) < 1.0


def test_a_moving_object_ends_among_the_outliers():
    a = textured(2)
    H = homography_about_centre(3, 1.0, 25, 10)
    b = cv2.warpPerspective(a, H, (640, 480))
    patch = textured(9, (90, 90))
    a[200:290, 300:390] = patch                                  # an object at one place in A...
    moved = cv2.perspectiveTransform(np.array([[[345.0, 245.0]]]), H)[0, 0] + (60, -40)
    x0, y0 = int(moved[0]) - 45, int(moved[1]) - 45
    b[y0:y0 + 90, x0:x0 + 90] = patch                            # ...that moved on its own in B
    fit = estimate(a, b)
    assert fit and corner_error_px(fit.H, H, 640, 480) < 1.0
    in_object = lambda p: (p[:, 0] > 300) & (p[:, 0] < 390) & (p[:, 1] > 200) & (p[:, 1] < 290)
    inliers = fit.matches.a[fit.inliers]
    assert in_object(inliers).sum() == 0                          # none of the object is in the model


@pytest.mark.parametrize("image", [np.zeros((480, 640), np.uint8), np.full((480, 640), 3, np.uint8)])
def test_blank_or_dark_frames_give_a_failure_value(image):
    result = estimate(image, textured(3))
    assert isinstance(result, HomographyFailure) and not result
    assert "blank" in result.reason


needs_graf = pytest.mark.skipif(not GRAF.exists(), reason=f"real test data not present at {GRAF}")


@needs_graf
@pytest.mark.parametrize("n, limit_px", [(2, 1.5), (3, 2.5)])
def test_graf_sequence_against_its_ground_truth(n, limit_px):
    a = cv2.imread(str(GRAF / "img1.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(GRAF / f"img{n}.png"), cv2.IMREAD_GRAYSCALE)
    fit = estimate(a, b)
    assert fit, getattr(fit, "reason", "")
    assert corner_error_px(fit.H, np.loadtxt(GRAF / f"H1to{n}p"), a.shape[1], a.shape[0]) < limit_px


@pytest.mark.skipif(not UAV_PAIRS.exists(), reason=f"real test data not present at {UAV_PAIRS}")
@pytest.mark.parametrize("pair", ["A", pytest.param("B", marks=pytest.mark.xfail(strict=True, reason=(
    "known limitation: mountains, not planar, 80-105 px shifts; the coarse level finds 15 consistent pairs "
    "but no single homography holds them at finer levels"))),
    pytest.param("C", marks=pytest.mark.xfail(strict=True, reason="known limitation: as B (8 pairs at the coarse level)"))])
def test_real_drone_pairs_give_a_well_supported_homography(pair):
    a = cv2.imread(str(UAV_PAIRS / f"{pair}1.jpg"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(UAV_PAIRS / f"{pair}2.jpg"), cv2.IMREAD_GRAYSCALE)
    fit = estimate(a, b)
    assert fit, getattr(fit, "reason", "")
    assert fit.n_inliers >= 30 and fit.residual_px < 1.0


@pytest.mark.parametrize("guess_error", ["close", "wrong"])
def test_a_guess_guides_the_search_and_a_wrong_one_does_not_mislead(guess_error):
    a = textured(4)
    H = homography_about_centre(20, 1.05, 35, -20, 1e-4, 0)       # rotated: unwarped blocks would not correlate
    b = cv2.warpPerspective(a, H, (640, 480))
    guess = homography_about_centre(19, 1.05, 40, -17, 1e-4, 0) if guess_error == "close" \
        else homography_about_centre(-40, 1.0, -150, 90)
    fit = estimate(a, b, guess=guess)
    assert fit, getattr(fit, "reason", "")
    assert corner_error_px(fit.H, H, 640, 480) < 1.0 and fit.n_inliers >= 30


def test_matching_on_a_small_image_stays_at_full_resolution():
    a = textured(6, (120, 160))                                  # below the coarse level's size: no pyramid
    H = homography_about_centre(4, 1.0, 6, -4, size=(160, 120))
    b = cv2.warpPerspective(a, H, (160, 120))
    fit = estimate(a, b)
    assert fit and corner_error_px(fit.H, H, 160, 120) < 1.0
