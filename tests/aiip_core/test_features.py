"""Feature description at the image's edge (a regression: the infrared stabiliser's thread died on it)."""

import numpy as np

from aiip_core.features import describe


def test_points_that_all_fall_off_the_image_give_no_blocks():
    gray = np.random.default_rng(1).integers(0, 255, (20, 20), dtype=np.uint8)
    blocks, mask = describe(gray, np.array([[1.0, 1.0], [19.0, 2.0]]), 7)
    assert blocks.shape == (0, 49) and mask.tolist() == [False, False]
    blocks, mask = describe(gray, np.array([[1.0, 1.0], [10.0, 10.0]]), 7)
    assert blocks.shape == (1, 49) and mask.tolist() == [False, True]
