"""The mission frame's geodesy on arrays, both ways, as on single points."""

import numpy as np

from geometry.geodesy import LocalFrame

FRAME = LocalFrame(40.116, -8.247, 780.0)


def test_arrays_of_points_go_to_wgs84_and_back_as_single_points_do():
    rng = np.random.default_rng(3)
    enu = np.column_stack([rng.uniform(-2000, 2000, (50, 2)), rng.uniform(-50, 400, 50)])
    geodetic = FRAME.geodetic(enu)
    assert geodetic.shape == (50, 3)
    for point, (lat, lon, alt) in zip(enu[:5], geodetic[:5]):
        assert np.allclose((lat, lon, alt), FRAME.to_geodetic(point), atol=1e-9)
    assert np.allclose(FRAME.enu_m(geodetic), enu, atol=1e-4)               # a tenth of a millimetre
    north = FRAME.geodetic([[0.0, 1000.0, 0.0]])[0]                        # 1 km north: about 0.009 deg of latitude
    assert 0.0089 < north[0] - FRAME.lat_deg < 0.0091 and abs(north[1] - FRAME.lon_deg) < 1e-9
