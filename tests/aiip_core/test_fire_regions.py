"""A fire mask's regions on the ground: where each lands, how far it reaches, how hot it is."""

import numpy as np
import pytest

from aiip_core.fire_regions import CENTROID_SIGMA_PX, fire_regions

H_NADIR = np.array([[0.1, 0, 0], [0, -0.1, 40.0], [0, 0, 1]])     # 0.1 m a pixel, north up, row 0 at 40 m north


def test_each_region_lands_where_its_pixels_are_with_its_reach_and_peak():
    fire = np.zeros((400, 300), bool)
    fire[50:60, 100:120] = True                  # 20 x 10 px: 2 m x 1 m
    fire[200:240, 20:30] = True                  # 1 m x 4 m
    fire[300, 290:293] = True                    # 3 px: too small to raise anything
    kelvin = np.full(fire.shape, 300.0)
    kelvin[55, 110], kelvin[220, 25] = 1150.0, 640.0
    regions = fire_regions(fire, H_NADIR, np.eye(9) * 1e-14, kelvin)
    assert [r.area_px for r in regions] == [400, 200]          # largest first, the speck left out
    tall, wide = regions
    assert wide.ground_m == pytest.approx([10.95, 34.55])
    assert tall.ground_m == pytest.approx([2.45, 18.05])
    assert wide.peak == 1150.0 and tall.peak == 640.0
    assert wide.outline_m[:, 0].min() == pytest.approx(10.0) and wide.outline_m[:, 0].max() == pytest.approx(11.9)
    assert tall.outline_m[:, 1].max() - tall.outline_m[:, 1].min() == pytest.approx(3.9)
    assert wide.radius_m == pytest.approx(np.hypot(0.95, 0.45), abs=1e-6)
    # the geo-reference's uncertainty is nearly nil here: what is left is the centroid's pixel, 0.1 m
    assert np.sqrt(np.diag(wide.cov_m2)) == pytest.approx([0.1 * CENTROID_SIGMA_PX] * 2, rel=1e-3)


def test_the_geo_reference_s_uncertainty_carries_into_the_region_s_covariance():
    fire = np.zeros((400, 300), bool)
    fire[190:210, 140:160] = True
    h_cov = np.zeros((9, 9))
    h_cov[2, 2] = h_cov[5, 5] = 4.0                 # the translation terms: 2 m east and north, 1 σ
    region, = fire_regions(fire, H_NADIR, h_cov)
    assert np.sqrt(np.diag(region.cov_m2)) == pytest.approx([np.hypot(2.0, 0.1)] * 2, rel=1e-3)
    assert np.isnan(region.peak)                    # no values: a visual mask


def test_a_region_beyond_the_horizon_raises_nothing():
    H = np.array([[0.1, 0, 0], [0, 0.1, 0], [0, 0.01, 1]])      # rows above -100 see the ground; row 0 is the horizon
    H = H @ np.array([[1, 0, 0], [0, 1, -150], [0, 0, 1]])      # now rows above 50 look at the sky
    fire = np.zeros((400, 300), bool)
    fire[10:20, 10:20] = True                                    # sky
    fire[300:310, 10:20] = True                                  # ground
    regions = fire_regions(fire, H, np.eye(9) * 1e-8)
    assert len(regions) == 1 and regions[0].centre_px[1] == pytest.approx(304.5)


def test_a_region_with_flames_is_placed_by_the_ground_they_stand_on():
    fire = np.zeros((400, 300), bool)
    fire[100:200, 140:160] = True                   # a flame 10 m tall in the image, standing on ...
    on_ground = np.zeros_like(fire)
    on_ground[190:200, 140:160] = True              # ... 1 m of burning ground at its foot
    placed, = fire_regions(fire, H_NADIR, np.eye(9) * 1e-14, on_ground=on_ground)
    loose, = fire_regions(fire, H_NADIR, np.eye(9) * 1e-14)
    assert placed.ground_m == pytest.approx([14.95, 40.0 - 19.45])
    assert loose.ground_m == pytest.approx([14.95, 40.0 - 14.95])                  # the flame's middle
    assert placed.outline_m[:, 1].max() == pytest.approx(40.0 - 19.0)             # its outline the foot's
    assert placed.area_px == loose.area_px == 2000 and placed.centre_px[1] == pytest.approx(149.5)
    speck = np.zeros_like(fire)
    speck[199, 150] = True                          # fewer ground pixels than a region needs: all of it
    assert fire_regions(fire, H_NADIR, np.eye(9) * 1e-14, on_ground=speck)[0].ground_m == pytest.approx(loose.ground_m)


def test_regions_keep_the_frame_s_coordinates_wherever_the_fire_lies_and_an_empty_mask_raises_nothing():
    assert fire_regions(np.zeros((400, 300), bool), H_NADIR, np.eye(9) * 1e-14) == []
    fire = np.zeros((400, 300), bool)
    fire[390:400, 290:300] = True                   # the bottom-right corner
    fire[0:5, 0:8] = True                           # the top-left corner
    kelvin = np.full(fire.shape, 300.0)
    kelvin[399, 299], kelvin[0, 0] = 900.0, 700.0
    corner, top = fire_regions(fire, H_NADIR, np.eye(9) * 1e-14, kelvin)
    assert corner.centre_px == pytest.approx([294.5, 394.5]) and top.centre_px == pytest.approx([3.5, 2.0])
    assert corner.ground_m == pytest.approx([29.45, 40.0 - 39.45]) and corner.peak == 900.0 and top.peak == 700.0
