"""Feature description at the image's edge (a regression: the infrared stabiliser's thread died on it)."""

import cv2
import numpy as np

from aiip_core.features import FeatureParams, describe, select
from aiip_core.pyramid import Pyramid


def test_points_that_all_fall_off_the_image_give_no_blocks():
    gray = np.random.default_rng(1).integers(0, 255, (20, 20), dtype=np.uint8)
    blocks, mask = describe(gray, np.array([[1.0, 1.0], [19.0, 2.0]]), 7)
    assert blocks.shape == (0, 49) and mask.tolist() == [False, False]
    blocks, mask = describe(gray, np.array([[1.0, 1.0], [10.0, 10.0]]), 7)
    assert blocks.shape == (1, 49) and mask.tolist() == [False, True]


def _plain_ground_and_a_textured_thing():
    """A 480×640 frame: faint texture everywhere, a strongly textured 160×200 box (rows 100-260, columns
    300-500) on it; and the box's mask."""
    rng = np.random.default_rng(3)
    ground = 128 + 6 * cv2.GaussianBlur(rng.normal(0, 1, (480, 640)), (0, 0), 2)
    ground[100:260, 300:500] = 128 + 80 * cv2.GaussianBlur(rng.normal(0, 1, (160, 200)), (0, 0), 2)
    box = np.zeros((480, 640), bool)
    box[100:260, 300:500] = True
    return np.clip(ground, 0, 255).astype(np.uint8), box


def test_excluded_pixels_hold_no_block_and_do_not_set_the_bar():
    gray, box = _plain_ground_and_a_textured_thing()
    params = FeatureParams(quality=0.01)
    everywhere = select(gray, params)
    outside = select(gray, params, exclude=box)
    def in_box(points):
        return box[points[:, 1].astype(int), points[:, 0].astype(int)]
    assert in_box(everywhere).mean() > 0.5          # the textured box sets the bar: the faint ground keeps little
    assert len(outside) > 0 and not in_box(outside).any()
    assert (~in_box(outside)).sum() > 3 * (~in_box(everywhere)).sum()   # its bar from the ground: more blocks there


def test_a_pyramid_keeps_blocks_half_a_block_clear_of_what_moves_on_every_level():
    gray, box = _plain_ground_and_a_textured_thing()
    pyramid = Pyramid(gray, 2)
    params = FeatureParams(block_px=11, quality=0.01)
    before = [pyramid.selected(level, params) for level in range(3)]
    pyramid.exclude_moving(box[::2, ::2])                   # given on another level than it is read on
    for level in range(3):
        points = pyramid.selected(level, params) * 2 ** level
        inside = ((points[:, 0] > 300 - 5 * 2 ** level) & (points[:, 0] < 500 + 5 * 2 ** level)
                  & (points[:, 1] > 100 - 5 * 2 ** level) & (points[:, 1] < 260 + 5 * 2 ** level))
        assert len(points) > 0 and not inside.any(), level
        was = before[level] * 2 ** level
        assert ((was[:, 0] > 300) & (was[:, 0] < 500) & (was[:, 1] > 100) & (was[:, 1] < 260)).any(), level
