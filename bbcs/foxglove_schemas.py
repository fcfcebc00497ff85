"""The blackboard's messages in Foxglove's own schemas, protobuf-encoded (the foxglove-sdk's
``foxglove.messages``): what ``comets record`` writes beside the blackboard's payloads and ``comets foxglove``
serves live, so that Foxglove's panels open them as they are.

| topic | Foxglove schema | from |
|---|---|---|
| ``/<uav>/<camera>/frame``, ``/<uav>/<camera>/stabilised`` | ``foxglove.CompressedImage`` | Frame, StabilisedFrame |
| ``/<uav>/fix`` | ``foxglove.LocationFix`` | Telemetry (WGS84, the 3×3 position covariance, m²) |
| ``/tf`` | ``foxglove.FrameTransform`` | Telemetry: the UAV's pose in the mission frame (ENU; the UAV's frame x forward, y left, z up) |
| ``/ems/front`` | ``foxglove.GeoJSON`` | FireFront: its lines, the burnt area and the spot fires |

Images travel as their encoded bytes (protobuf ``bytes``): no base64, unlike Foxglove's JSON encoding.
"""

from __future__ import annotations

import functools
import json
import math

import foxglove.messages as fox

from bbcs import messages as m

MISSION_FRAME = "mission"
"""The frame id of the mission's ENU frame in ``/tf``."""


def stamp(stamp_ns: int) -> fox.Timestamp:
    """Foxglove's timestamp of UTC ns."""
    return fox.Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)


def quaternion(telemetry: m.Telemetry) -> dict[str, float]:
    """The UAV's attitude as a rotation of its x-forward, y-left, z-up frame in ENU (x, y, z, w): heading
    (clockwise from north) about up, then pitch (nose up) and roll (right wing down)."""
    yaw = math.radians(90.0 - telemetry.yaw_deg)
    pitch, roll = -math.radians(telemetry.pitch_deg), math.radians(telemetry.roll_deg)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return {"w": cr * cp * cy + sr * sp * sy, "x": sr * cp * cy - cr * sp * sy,
            "y": cr * sp * cy + sr * cp * sy, "z": cr * cp * sy - sr * sp * cy}


def pose_of(telemetry: m.Telemetry) -> fox.Pose:
    """The UAV's pose in the mission frame."""
    e, n, u = telemetry.position_enu_m
    return fox.Pose(position=fox.Vector3(x=e, y=n, z=u), orientation=fox.Quaternion(**quaternion(telemetry)))


def front_geojson(front: m.FireFront) -> dict:
    """A FireFront as a GeoJSON FeatureCollection: the front's lines, the burnt area and the spot fires."""
    features = [{"type": "Feature", "properties": {"what": "front"},
                 "geometry": {"type": "MultiLineString", "coordinates": [line.tolist() for line in front.front_lonlat_deg]}}]
    for ring, what in [(front.burnt_lonlat_deg, "burnt")] + [(r, "spot") for r in front.other_burnt_lonlat_deg]:
        if len(ring) >= 3:
            closed = ring.tolist() + [ring[0].tolist()]
            features.append({"type": "Feature", "properties": {"what": what},
                             "geometry": {"type": "Polygon", "coordinates": [closed]}})
    return {"type": "FeatureCollection", "features": features}


def foxglove_of(message: m.Message) -> list[tuple[str, fox.FoxgloveMessage]]:
    """The Foxglove messages of a blackboard message: (topic, message) each; [] for the others."""
    if isinstance(message, (m.Frame, m.StabilisedFrame)):
        what = "frame" if isinstance(message, m.Frame) else "stabilised"
        return [(f"/{message.uav}/{message.camera}/{what}", fox.CompressedImage(
            timestamp=stamp(message.stamp_ns), frame_id=f"{message.uav}/{message.camera}", data=message.data,
            format=message.encoding.value))]
    if isinstance(message, m.Telemetry):
        cov = [float(message.pose_cov_m_deg[i][j]) for i in range(3) for j in range(3)]
        e, n, u = message.position_enu_m
        return [(f"/{message.uav}/fix", fox.LocationFix(
                    timestamp=stamp(message.stamp_ns), frame_id=message.uav, latitude=message.lat_deg,
                    longitude=message.lon_deg, altitude=message.alt_m, position_covariance=cov,
                    position_covariance_type=fox.LocationFixPositionCovarianceType.Known)),
                ("/tf", fox.FrameTransform(
                    timestamp=stamp(message.stamp_ns), parent_frame_id=MISSION_FRAME, child_frame_id=message.uav,
                    translation=fox.Vector3(x=e, y=n, z=u), rotation=fox.Quaternion(**quaternion(message))))]
    if isinstance(message, m.FireFront):
        return [("/ems/front", fox.GeoJson(geojson=json.dumps(front_geojson(message))))]
    return []


@functools.cache
def schema_of(kind: type) -> tuple[str, str, bytes]:
    """A Foxglove message type's schema: (name, encoding, data), as MCAP and the WebSocket protocol carry it
    (``protobuf``: a FileDescriptorSet)."""
    schema = kind.get_schema()
    return schema.name, schema.encoding, bytes(schema.data)
