import math

import numpy as np
import pytest
from pydantic import ValidationError

from bbcs import messages as m, testing


def telemetry_fields(**change):
    fields = testing.telemetry().model_dump()
    fields.update(change)
    return fields


@pytest.mark.parametrize("change, where", [
    ({"position_enu_m": (math.inf, 0, 0)}, "position_enu_m"),
    ({"pose_cov_m_deg": np.eye(5)}, "pose_cov_m_deg"),
    ({"pose_cov_m_deg": np.diag([-1, 1, 1, 1, 1, 1.0])}, "pose_cov_m_deg"),
    ({"pose_cov_m_deg": np.eye(6) + np.triu(np.ones((6, 6)), 1)}, "pose_cov_m_deg"),
    ({"lat_deg": 91.0}, "lat_deg"),
    ({"uav": "Karma"}, "uav"),
    ({"stamp_ns": -1}, "stamp_ns"),
    ({"unknown_field": 1}, "unknown_field"),
])
def test_telemetry_refuses_bad_values_naming_the_field(change, where):
    with pytest.raises(ValidationError) as info:
        m.Telemetry(**telemetry_fields(**change))
    assert where in str(info.value)


def test_covariance_accepts_tiny_numerical_asymmetry():
    cov = np.diag([1.0, 2, 3, 4, 5, 6])
    cov[0, 1], cov[1, 0] = 0.1, 0.1 + 1e-13
    assert m.Telemetry(**telemetry_fields(pose_cov_m_deg=cov)).pose_cov_m_deg[0][1] == 0.1


def test_frame_refuses_negative_sizes_and_mislabelled_images():
    with pytest.raises(ValidationError, match="width_px"):
        m.Frame(**(testing.frame().model_dump() | {"width_px": -3}))
    with pytest.raises(ValidationError, match="does not start like a PNG"):
        m.Frame(**(testing.frame().model_dump() | {"data": b"\xff\xd8\xff..."}))
    with pytest.raises(ValidationError, match="empty"):
        m.Frame(**(testing.frame().model_dump() | {"data": b""}))


def test_camera_matrix_must_be_a_camera_matrix():
    _, info = next(p for p in testing.one_of_each() if p[1].schema_name == "CameraInfo")
    fields = info.model_dump()
    with pytest.raises(ValidationError, match="shape|3"):
        m.CameraInfo(**(fields | {"camera_matrix_px": [[1, 0], [0, 1]]}))
    with pytest.raises(ValidationError, match="focal"):
        m.CameraInfo(**(fields | {"camera_matrix_px": [[0, 0, 1], [0, 500, 1], [0, 0, 1]]}))


def test_command_needs_the_arguments_of_its_verb():
    with pytest.raises(ValidationError, match="needs target_enu_m"):
        m.Command(stamp_ns=1, uav="marvin", verb="goto", command_id="c", issuer="station")
    cmd = m.Command(stamp_ns=1, uav="marvin", verb="goto", command_id="c", issuer="station",
                    target_enu_m=(1, 2, 30))
    assert cmd.target_enu_m == (1.0, 2.0, 30.0)


def test_point_arrays_must_have_rows_of_the_right_width():
    with pytest.raises(ValidationError, match=r"\(N, 2\)"):
        m.FrameMotion(stamp_ns=1, uav="a", camera="b", seq=1, ref_seq=0, inliers_px=np.zeros((4, 3)))
    with pytest.raises(ValidationError, match="NaN"):
        m.FrameMotion(stamp_ns=1, uav="a", camera="b", seq=1, ref_seq=0, inliers_px=[[0, math.nan]])


def test_terrain_map_extent():
    _, tmap = next(p for p in testing.one_of_each() if p[1].schema_name == "TerrainMap")
    assert tmap.extent_m == (-50, -50, -49.75, -49.75)


def test_an_estimate_is_the_median_of_samples_with_its_standard_error():
    e = m.Estimate.median_of([1.0, 2.0, 3.0, float("nan"), 10.0])
    assert e.value == 2.5 and e.sigma == pytest.approx(1.25 * np.std([1, 2, 3, 10]) / 2)
    assert m.Estimate.median_of([4.0]).sigma == 4.0                 # one sample: as uncertain as itself
    assert m.Estimate.median_of([0.2, 0.2], floor=0.01).sigma == 0.01
    assert m.Estimate.median_of([float("nan")]) is None
