"""Feature matching and robust homography on known warps and on the real graf sequence."""

import cv2
import numpy as np
import pytest

from aiip_core.homography import HomographyFailure, corner_error_px, estimate, fit
from evaluation.known_motions import scene_correspondences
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
needs_data = pytest.mark.skipif(not SHARED_DATA.exists(), reason=f"real test data not present at {SHARED_DATA}")


def sift_fit(a, b):
    """The baselines: SIFT (ratio test) or ORB (cross-checked), each with the same robust estimator."""
    sift = cv2.SIFT_create(1000)
    ka, da = sift.detectAndCompute(a, None)
    kb, db = sift.detectAndCompute(b, None)
    pairs = [m for m, n in cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2) if m.distance < 0.8 * n.distance]
    return fit(np.float32([ka[m.queryIdx].pt for m in pairs]), np.float32([kb[m.trainIdx].pt for m in pairs]))


def orb_fit(a, b):
    orb = cv2.ORB_create(1000)
    ka, da = orb.detectAndCompute(a, None)
    kb, db = orb.detectAndCompute(b, None)
    pairs = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(da, db)
    return fit(np.float32([ka[m.queryIdx].pt for m in pairs]), np.float32([kb[m.trainIdx].pt for m in pairs]))


@needs_graf
@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_graf_wherever_a_baseline_agrees_with_the_truth_so_do_we(n):
    a = cv2.imread(str(GRAF / "img1.png"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(GRAF / f"img{n}.png"), cv2.IMREAD_GRAYSCALE)
    truth = np.loadtxt(GRAF / f"H1to{n}p")
    error = lambda found: corner_error_px(found.H, truth, 800, 640) if found else np.inf
    baselines = {"SIFT": error(sift_fit(a, b)), "ORB": error(orb_fit(a, b))}
    ours = error(estimate(a, b))
    print(f"graf 1->{n}: ours {ours:.2f} px, " + ", ".join(f"{k} {v:.2f} px" for k, v in baselines.items()))
    if min(baselines.values()) < 2.0:
        assert ours < 2.0
    if n <= 5:
        assert ours < 1.5                          # and where neither does: up to img5, a 60 degree change of view


def held_within(H, pa, pb, px=2.0) -> float:
    moved = cv2.perspectiveTransform(pa.reshape(-1, 1, 2), H).reshape(-1, 2)
    return float(np.mean(np.linalg.norm(moved - pb, axis=1) < px))


@pytest.mark.skipif(not UAV_PAIRS.exists(), reason=f"real test data not present at {UAV_PAIRS}")
@pytest.mark.parametrize("pair", ["A", "B", "C"])
def test_real_drone_pairs_hold_as_much_of_the_scene_as_orb(pair):
    """Mountains seen from 80-115 px apart: no homography holds the whole scene (B and C least). Ours must
    hold about as much of it (within 2 px) as ORB + MAGSAC's does."""
    a = cv2.imread(str(UAV_PAIRS / f"{pair}1.jpg"), cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(str(UAV_PAIRS / f"{pair}2.jpg"), cv2.IMREAD_GRAYSCALE)
    pa, pb = scene_correspondences(a, b)
    ours, orb = estimate(a, b), orb_fit(a, b)
    assert ours, getattr(ours, "reason", "")
    held, by_orb = held_within(ours.H, pa, pb), held_within(orb.H, pa, pb)
    print(f"uav_pairs {pair}: {len(pa)} scene correspondences, held within 2 px by ours {held:.0%}, ORB {by_orb:.0%}")
    assert held >= 0.65 * by_orb
    if pair == "A":
        assert held >= by_orb - 0.05 and ours.residual_px < 1.0


@needs_data
def test_real_photographs_warped_by_known_homographies_are_recovered_whatever_the_tones_and_blur():
    """Real texture (a DJI nadir photo, a UAV123 frame, a fire photo, FLAME 3's radiometric frame) cut
    and warped: shifts up to a quarter of the width, turns up to 10 deg, zooms 0.8-1.25, perspective,
    with non-linear tone changes and motion blur on the second view."""
    from aiip_core.intensity import matchable
    from evaluation.known_motions import Motion, warped_pair

    def source(path, factor):
        image = matchable(cv2.imread(str(SHARED_DATA / path), cv2.IMREAD_UNCHANGED))
        return cv2.resize(image, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_CUBIC)
    sources = [source("dji_brighton/images/DJI_0019.JPG", 0.4), source("uav123/person12/000010.jpg", 1.25),
               source("fire_rgb_yang2021/images/fire6.jpg", 1.0), source("flame3_wilamette/tiff/00002.tiff", 1.76)]
    rng = np.random.default_rng(18)
    cases = [("none", 0, (0.01, 0.05)), ("none", 0, (0.20, 0.25)), ("gamma", 0, (0.05, 0.15)),
             ("curve", 0, (0.05, 0.15)), ("contrast", 5, (0.05, 0.15)), ("none", 9, (0.05, 0.15))]
    errors = []
    for k, (tone, blur, band) in enumerate(cases * 2):
        pair = warped_pair(sources[k % len(sources)], rng, motion=Motion(shift=band), tone_kind=tone, blur_px=blur)
        assert pair is not None
        found = estimate(pair.a, pair.b)
        errors.append(corner_error_px(found.H, pair.H_b_from_a, 640, 480) if found else np.inf)
    errors = np.array(errors)
    print("corner errors (px):", np.round(errors, 2).tolist())
    assert (errors < 2.0).mean() >= 11 / 12 and np.median(errors) < 0.5


@needs_data
def test_unrelated_real_images_give_the_failure_value():
    names = ["graf/img1.png", "uav_pairs/A1.jpg", "uav123/building4/000001.jpg", "fire_rgb_yang2021/images/fire5.jpg",
             "flame3_wilamette/rgb/00001.jpg", "dji_brighton/images/DJI_0018.JPG"]
    images = [cv2.resize(cv2.imread(str(SHARED_DATA / n), cv2.IMREAD_GRAYSCALE), (640, 480), interpolation=cv2.INTER_AREA)
              for n in names]
    for i in range(len(images)):
        for j in range(i + 1, len(images)):
            found = estimate(images[i], images[j])
            assert not found, (names[i], names[j], found.n_inliers)
            assert isinstance(found.reason, str) and found.reason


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


def test_a_vibrating_sequence_is_exactly_related_by_its_truth():
    """Each frame of a camera vibrating over a photograph, mapped by the true H_next_from_prev, lands on the
    next one (up to the noise and JPEG it was given); the vibration itself moves the view by pixels."""
    from evaluation.known_motions import vibrating_sequence
    sequence = vibrating_sequence(textured(9, (900, 1200)), np.random.default_rng(2), frames=6, noise_sigma=0.0,
                                  jpeg_quality=100)
    assert sequence is not None and len(sequence.frames) == 6 and len(sequence.H_next_from_prev) == 5
    for prev, nxt, H in zip(sequence.frames, sequence.frames[1:], sequence.H_next_from_prev):
        moved = cv2.warpPerspective(prev, H, (640, 480))
        inner = (slice(40, 440), slice(40, 600))
        held = np.abs(moved[inner].astype(int) - nxt[inner]).mean()
        unmoved = np.abs(prev[inner].astype(int) - nxt[inner]).mean()
        assert held < 2.0 < unmoved, (held, unmoved)
        assert 0.5 < corner_error_px(H, np.eye(3), 640, 480) < 40
    assert vibrating_sequence(textured(9, (400, 500)), np.random.default_rng(2)) is None    # smaller than a view



def _ground_and_object(rng, ground_n, object_n, object_shift):
    """Correspondences (a, b) of the ground (spread over a 640×480 frame, moved by a known homography) and of
    a compact object (a 120×90 box) that moves by ``object_shift`` px on top of it; the ground's true H."""
    H = homography_about_centre(1.5, 1.01, 6.0, -4.0, 1e-5, 0)
    ground = rng.uniform([0, 0], [640, 480], (ground_n, 2))
    thing = rng.uniform([300, 250], [420, 340], (object_n, 2))
    a = np.vstack([ground, thing])
    b = cv2.perspectiveTransform(a.reshape(-1, 1, 2), H).reshape(-1, 2)
    b[ground_n:] += object_shift
    b[:ground_n] += rng.normal(0, 0.1, (ground_n, 2))           # the ground's matches, to a tenth of a pixel
    return a, b, H


def test_the_tight_fit_keeps_the_ground_where_a_loose_one_bends_to_a_moving_object():
    from aiip_core.homography import precise_fit
    from aiip_core.refinement import Matches
    rng = np.random.default_rng(3)
    a, b, H = _ground_and_object(rng, 50, 25, np.array([2.5, 1.5]))
    found = precise_fit(Matches(a, b, np.ones(len(a))), threshold_px=1.5, min_inliers=8)
    assert found and corner_error_px(found.H, H, 640, 480) < 0.5
    assert found.n_inliers >= 48 and not found.inliers[50:].any()      # the object's pairs are not the ground's


def test_of_two_motions_the_one_spread_over_the_frame_is_the_ground():
    """A compact, textured object holds more pairs than the plain ground around it: the ground is the motion
    that reaches the most of the frame, not the one with the most pairs."""
    from aiip_core.homography import precise_fit, widest_motion
    from aiip_core.refinement import Matches
    rng = np.random.default_rng(4)
    a, b, H = _ground_and_object(rng, 30, 60, np.array([14.0, -9.0]))
    matches = Matches(a, b, np.ones(len(a)))
    largest = precise_fit(matches, threshold_px=1.5, min_inliers=8)
    assert largest and largest.inliers[30:].sum() >= 55               # the most pairs: the object's
    ground = widest_motion(largest, (640, 480), threshold_px=1.5, min_inliers=8)
    assert corner_error_px(ground.H, H, 640, 480) < 0.5 and ground.inliers[:30].sum() >= 28


@pytest.fixture(scope="module")
def person12_with_references():
    """person12's first 24 frames (grey) and, for each consecutive pair, the homography fitted on the clip's
    own frames (H_prev_from_cur): computed once for every moving-object case."""
    frames = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted((SHARED_DATA / "uav123/person12").glob("*.jpg"))][:24]
    references = [fit(*scene_correspondences(frames[k], frames[k - 1]), threshold_px=1.0).H for k in range(1, len(frames))]
    return frames, references


@needs_data
@pytest.mark.parametrize("area, speed, water, share", [(0.1, 12, 0.0, 0.9), (0.1, 12, 0.5, 0.95), (0.3, 20, 0.0, 0.95)])
def test_a_real_clip_with_a_moving_object_pasted_in_is_stabilised_on_its_ground(person12_with_references, area, speed,
                                                                              water, share):
    """person12 (a plain plaza seen from above) with a textured crop of a DJI photo (``area`` of the frame,
    crossing it at ``speed`` px a frame) and (``water``) the bottom half of the plaza turned to water: every
    frame-to-frame motion against the one fitted on the clip's own frames. The plaza's plain texture must
    keep its refinement blocks beside the object's strong one (no bar set by the frame's most stable block),
    and a reference must hold no block on the object (a third of the frame took the fit from frame 18 on, 0.74
    of these motions, before references left out what moved; with water, 0.87)."""
    from aiip_core.intensity import matchable
    from aiip_core.stabilisation import Stabiliser
    from evaluation.known_motions import with_moving_object
    frames, references = person12_with_references
    thing = matchable(cv2.imread(str(SHARED_DATA / "dji_brighton/images/DJI_0018.JPG"), cv2.IMREAD_UNCHANGED))
    thing = cv2.resize(thing, None, fx=0.4, fy=0.4, interpolation=cv2.INTER_AREA)
    moved = with_moving_object(frames, thing, np.random.default_rng(5), area=area, speed_px=speed, water=water)
    assert all((m != f).any() for m, f in zip(moved, frames))
    stabiliser, errors = Stabiliser(), []
    stabiliser.step(moved[0])
    for k in range(1, len(moved)):
        step = stabiliser.step(moved[k])
        errors.append(corner_error_px(step.H_prev_from_cur, references[k - 1], 1280, 720) if step.status == "ok" else np.inf)
    assert np.mean(np.array(errors) < 2.0) >= share, np.round(errors, 2).tolist()


def test_a_pasted_object_crosses_the_frames_at_its_speed_over_calmed_water():
    from evaluation.known_motions import with_moving_object
    plain = [np.full((480, 640), 128, np.uint8)] * 4
    moved = with_moving_object(plain, textured(99, (600, 800)), np.random.default_rng(1), area=0.1, speed_px=4.0)
    boxes = [np.argwhere(m != 128) for m in moved]
    corners = np.array([box.min(axis=0) for box in boxes], float)
    sizes = np.array([box.max(axis=0) - box.min(axis=0) + 1 for box in boxes])
    assert np.allclose(np.linalg.norm(np.diff(corners, axis=0), axis=1), 4.0, atol=1.0)   # 4 px a frame
    assert np.prod(sizes[0]) == pytest.approx(0.1 * 640 * 480, rel=0.05)                 # a tenth of the frame
    frames = [textured(k, (480, 640)) for k in range(2)]
    calmed = with_moving_object(frames, textured(99, (600, 800)), np.random.default_rng(1), area=0.01, water=0.5)
    assert calmed[0][300:].std() < 0.5 * frames[0][300:].std()                # the water's texture flattened
    assert not np.array_equal(calmed[0][400:, :100], calmed[1][400:, :100])   # its glints change each frame
