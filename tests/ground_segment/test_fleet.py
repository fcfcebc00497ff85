"""The fleet's status from what arrives: link by the age of the last telemetry, rates and latencies
over the window, gone when the presence leaves."""

import pytest

from bbcs import testing
from bbcs import messages as m
from ground_segment.core.fleet import FleetMonitor, status_table

S = 10**9


def test_link_rates_and_latency_follow_what_arrives():
    fleet = FleetMonitor()
    fleet.presence("heron", True)
    fleet.state(m.UavState(stamp_ns=0, uav="heron", kind="teleoperated", mode="mission", battery_fraction=0.8))
    for i in range(100):                                   # 20 Hz for 5 s
        fleet.telemetry(testing.telemetry("heron", stamp_ns=i * S // 20), arrived_ns=i * S // 20 + 3 * 10**6)
    for i in range(20):                                    # 4 frames/s, 80-120 ms late
        fleet.frame("heron", "visual", exposure_ns=i * S // 4, arrived_ns=i * S // 4 + (80 + 2 * i) * 10**6)
    heron, = fleet.status(5 * S)
    assert (heron.present, heron.link, heron.mode, heron.battery_fraction) == (True, "ok", "mission", 0.8)
    assert heron.telemetry_hz == pytest.approx(20.0, abs=0.2) and heron.telemetry_age_s == pytest.approx(0.047)
    camera, = heron.cameras
    assert camera.frame_hz == pytest.approx(4.0) and camera.latency_ms == pytest.approx(99.0)
    assert fleet.status(7 * S)[0].link == "late"                  # 2 s without telemetry
    late = fleet.status(11 * S)[0]
    assert late.link == "lost" and late.telemetry_hz == 0.0 and late.cameras[0].frame_hz == 0.0
    fleet.presence("heron", False)
    assert fleet.status(11 * S)[0].link == "gone"
    table = status_table(fleet.status(11 * S)).splitlines()
    assert table[1].startswith("heron    gone") and "80%" in table[1] and "visual -" in table[1]


def test_the_services_line_marks_those_gone():
    from ground_segment.core.fleet import services_line
    assert services_line({("store", "store"): True, ("ground", "dacle"): False}) == \
        "services: store/store, ground/dacle (gone)"
    assert services_line({}) == "services: none heard of"
