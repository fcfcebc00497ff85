"""Masked writes into windows of rasters, in place, as numpy's masked assignment writes them."""

import numpy as np
import pytest

from ground_segment.core.masked import copy_where, set_where


@pytest.mark.parametrize("dtype, channels", [(np.uint8, 3), (np.float32, 0), (np.float64, 0), (np.uint8, 0)])
def test_a_window_of_a_raster_is_written_where_the_mask_says_as_numpy_writes_it(dtype, channels):
    rng = np.random.default_rng(0)
    shape = (60, 80, channels) if channels else (60, 80)
    raster = (rng.random(shape) * 200).astype(dtype)
    expected = raster.copy()
    window = np.s_[7:41, 13:70]
    source = (rng.random(raster[window].shape) * 200).astype(np.float64)   # another dtype: cast as numpy casts
    where = rng.random(raster[window].shape[:2]) < 0.4
    expected[window][where] = source.astype(dtype)[where]
    copy_where(source, where, raster[window])
    assert np.array_equal(raster, expected)
    set_where(raster[window], 9, ~where)
    expected[window][~where] = 9
    assert np.array_equal(raster, expected) and raster[:7].tolist() == expected[:7].tolist()


def test_a_write_that_cannot_land_in_place_is_refused():
    with pytest.raises(ValueError, match="in place"):
        copy_where(np.ones((4, 5)), np.ones((4, 5), bool), np.zeros((5, 4)))
