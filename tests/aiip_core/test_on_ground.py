"""A frame's view and fire outlined on the ground (`aiip_core.on_ground`), and EMS's raster filled from them
(`FireMap.add_outlines`) against the same mask warped (`FireMap.add`)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from aiip_core.on_ground import outlines_on_ground, view_on_ground
from geometry.camera import CameraPose, homography_image_from_ground, intrinsics
from ground_segment.core.fire_map import FireMap, GroundGrid, _centres_inside
from tests.conftest import SHARED_DATA


def _blobs(rng: np.random.Generator, shape=(120, 160)) -> np.ndarray:
    """Fire-like regions with holes and specks."""
    mask = np.zeros(shape, np.uint8)
    for _ in range(6):
        centre = (int(rng.integers(10, shape[1] - 10)), int(rng.integers(10, shape[0] - 10)))
        axes = (int(rng.integers(3, 25)), int(rng.integers(3, 18)))
        cv2.ellipse(mask, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    for _ in range(4):                                  # holes
        cv2.circle(mask, (int(rng.integers(0, shape[1])), int(rng.integers(0, shape[0]))), int(rng.integers(1, 5)), 0, -1)
    specks = rng.random(shape) < 0.002
    return (mask > 0) | specks


@pytest.mark.parametrize("seed", range(5))
def test_the_outlines_hold_exactly_the_mask_s_pixels(seed):
    """With the ground the image's own pixels (H = identity), the cells whose centre lies inside the outlines
    are the mask's pixels, holes and single-pixel specks included."""
    mask = _blobs(np.random.default_rng(seed))
    rings = outlines_on_ground(mask, np.eye(3))
    assert rings
    inside = _centres_inside(rings, mask.shape)
    assert (inside == mask).all(), f"{(inside != mask).sum()} pixels differ"


def test_an_empty_mask_has_no_outline_and_the_vertices_are_bounded():
    assert outlines_on_ground(np.zeros((48, 64), bool), np.eye(3)) == []
    speckled = np.random.default_rng(9).random((240, 320)) < 0.3
    rings = outlines_on_ground(speckled, np.eye(3), max_points=2_000)
    assert 0 < sum(len(r) for r in rings) <= 2_000


def _H_ground_from_image(tilt_deg: float, height_m: float = 60.0) -> np.ndarray:
    """A camera 60 m up looking north, ``tilt_deg`` below the horizon; ground pixels map with a positive w."""
    pose = CameraPose.from_vehicle((0.0, 0.0, height_m), 0.0, 0.0, 0.0, tilt_deg=tilt_deg)
    return np.linalg.inv(homography_image_from_ground(intrinsics(640, 480, 60.0), pose))


def test_a_nadir_view_is_its_footprint_and_an_oblique_one_is_cut_at_the_horizon():
    H = _H_ground_from_image(-90.0)
    view = view_on_ground(H, (640, 480))
    corners = np.array([[-0.5, -0.5, 1], [639.5, -0.5, 1], [639.5, 479.5, 1], [-0.5, 479.5, 1]]) @ H.T
    assert np.allclose(view, corners[:, :2] / corners[:, 2:])
    oblique = view_on_ground(_H_ground_from_image(-10.0), (640, 480))   # 30° half field of view: the sky above
    assert len(oblique) >= 3 and np.isfinite(oblique).all()
    assert np.linalg.norm(oblique, axis=1).max() > 10 * np.linalg.norm(oblique, axis=1).min()   # out towards the horizon
    sky = view_on_ground(_H_ground_from_image(-10.0), (640, 40))   # the image's top 40 rows: above the horizon
    assert sky.shape == (0, 2)


@pytest.mark.parametrize("tilt_deg", [-90.0, -55.0, -35.0])
def test_the_raster_from_the_outlines_is_the_raster_from_the_warped_mask(tilt_deg):
    """EMS's two ways of taking one observation agree: the cells on fire, in view and their steepness."""
    H = _H_ground_from_image(tilt_deg)
    rng = np.random.default_rng(int(-tilt_deg))
    mask = np.zeros((480, 640), bool)
    mask[:, :] = cv2.resize(_blobs(rng).astype(np.uint8), (640, 480), interpolation=cv2.INTER_NEAREST) > 0
    grid = GroundGrid(-200, -50, 200, 400, 0.25)
    warped, outlined = FireMap(grid), FireMap(grid)
    n_warped = warped.add(mask, H, 1.0, "a", flaming=True)
    n_outlined = outlined.add_outlines(view_on_ground(H, (640, 480)), outlines_on_ground(mask, H), H, 1.0, "a",
                                       flaming=True)
    a, b = warped.layers["a"], outlined.layers["a"]
    fire_a, fire_b = np.isfinite(a.first_s), np.isfinite(b.first_s)
    view_a, view_b = np.isfinite(a.viewed_s), np.isfinite(b.viewed_s)
    assert n_warped > 1000
    # the same cells but at the fire's edge, where a cell's centre lies within a sixth of a cell of it
    assert (fire_a != fire_b).sum() <= 0.03 * fire_a.sum(), ((fire_a != fire_b).sum(), fire_a.sum())
    assert (view_a != view_b).sum() <= 0.01 * view_a.sum(), ((view_a != view_b).sum(), view_a.sum())
    both = view_a & view_b
    difference = np.abs(a.steepness[both] - b.steepness[both])   # the warp blends the view's edge with 0, and its grid
    #                                                                   is half a step off (a smooth field: a hundredth)
    assert np.median(difference) < 0.02 and np.percentile(difference, 99) < 0.05, np.percentile(difference, [50, 99])
    assert abs(n_outlined - n_warped) <= 0.03 * n_warped


def test_an_observation_of_before_the_outlines_is_still_placed_from_its_mask():
    """A version-2 payload (a plug-in's, an older recording's: no outlines) decodes and EMS warps its mask."""
    import msgpack

    from bbcs import codec, messages as m
    from ground_segment.core.event_monitor import EventMonitor

    H = _H_ground_from_image(-60.0)
    mask = np.zeros((480, 640), np.uint8)
    cv2.circle(mask, (320, 300), 40, int(m.MASK_GROUND_FIRE), -1)
    current = m.FireObservation(stamp_ns=10**9, uav="marvin", camera="visual", seq=1, channel="visual", threshold=150.0,
                                fire_area_px=int(mask.sum()), mask_png=cv2.imencode(".png", mask)[1].tobytes(),
                                H_ground_from_image=H, view_enu_m=view_on_ground(H, (640, 480)),
                                fire_outlines_enu_m=outlines_on_ground(mask == m.MASK_GROUND_FIRE, H))
    body = codec.unpack(codec.encode(current))
    body.update(_v=2)
    del body["view_enu_m"], body["fire_outlines_enu_m"]
    older = codec.decode(msgpack.packb(body, default=codec._default, use_bin_type=True), m.FireObservation)
    assert older.view_enu_m is None and older.fire_outlines_enu_m is None
    grid = GroundGrid(-100, 0, 100, 200, 0.25)
    from_mask, from_outlines = EventMonitor(grid).add(older), EventMonitor(grid).add(current)
    assert from_mask > 500 and abs(from_outlines - from_mask) <= 0.03 * from_mask


REAL_MASKS = sorted((SHARED_DATA / "flame3_wilamette" / "labels").glob("*.png")) \
    + sorted((SHARED_DATA / "fire_rgb_yang2021" / "masks").glob("*.png"))


@pytest.mark.skipif(not REAL_MASKS, reason=f"real fire masks not present under {SHARED_DATA}")
@pytest.mark.parametrize("path", REAL_MASKS, ids=lambda p: f"{p.parent.parent.name}/{p.name}")
def test_the_outlines_of_real_fire_masks_hold_exactly_their_pixels(path):
    """FLAME 3's fire labels and fire_rgb_yang2021's masks (real burns and photos, nobody on the team drew them):
    the cells whose centre lies inside their outlines are their pixels."""
    mask = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) > 0
    rings = outlines_on_ground(mask, np.eye(3))
    inside = _centres_inside(rings, mask.shape)
    assert mask.any() and (inside == mask).all(), f"{(inside != mask).sum()} of {mask.sum()} pixels differ"


def test_outlines_past_their_bound_are_refused_and_far_ones_cost_nothing():
    """Bad input: more vertices than a fire observation may carry is a clear refusal; a view and fire a
    thousand kilometres off (a wrong geo-reference, a hostile writer) put nothing on the raster."""
    from bbcs import codec, messages as m
    from bbcs.errors import InvalidMessage

    H = _H_ground_from_image(-90.0)
    base = dict(stamp_ns=1, uav="marvin", camera="ir", seq=1, channel="ir", threshold=500.0, fire_area_px=1,
                H_ground_from_image=H, view_enu_m=view_on_ground(H, (640, 480)))
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    circle = np.column_stack([np.cos(np.linspace(0, 6.28, m.MAX_OUTLINE_VERTICES // 2 + 1)),
                              np.sin(np.linspace(0, 6.28, m.MAX_OUTLINE_VERTICES // 2 + 1))])
    too_many = [circle, circle + 3.0]
    payload = codec.encode(m.FireObservation.model_construct(**base, fire_outlines_enu_m=too_many))
    with pytest.raises(InvalidMessage, match="fire_outlines_enu_m has more than 20000 vertices"):
        codec.decode(payload, m.FireObservation)
    far = FireMap(GroundGrid(-100, -100, 100, 100, 0.25))
    assert far.add_outlines(square * 1e6 + 1e9, [square * 1e6 + 1e9], H, 1.0, "x") == 0
    assert not far.layers or not np.isfinite(far.layers["x"].viewed_s).any()
