"""The EMS consumer on a real blackboard: fire observations in, a front every period out, bad
observations reported and the service going on."""

import subprocess
import sys
import threading

import cv2
import numpy as np
import pytest

from bbcs import keys, messages as m, testing
from bbcs.delivery import Fifo
from geometry.geodesy import origin_from
from ground_segment.core.event_monitor import MonitorParams
from ground_segment.ems import EmsConsumer
from tests.ground_segment.test_dashboard import wait_until
from tests.ground_segment.test_fire_map import SPEED, burning, nadir_view, red_vehicle

T0_NS = 1_000 * 1_000_000_000          # a multiple of the period: fronts fall at T0 + 20 s, + 40 s, ...


def observation(t: float, seq: int, vehicle: bool = False, **changes) -> m.FireObservation:
    """The straight front's burning band at ``t`` in a nadir view (and a red vehicle at (30, 20) m: ``vehicle``)."""
    H, shape = nadir_view(0, 40)
    mask = (burning(H, shape, t) | (vehicle & red_vehicle(H, shape))).astype(np.uint8)
    fields = dict(stamp_ns=T0_NS + int(t * 1e9), uav="karma", camera="visual", seq=seq, channel="visual",
                  threshold=190.0, fire_area_px=int(mask.sum()), mask_png=cv2.imencode(".png", mask)[1].tobytes(),
                  H_ground_from_image=H)
    return m.FireObservation(**{**fields, **changes})


def test_the_ems_publishes_a_front_every_period_and_refuses_what_it_cannot_place(board_factory):
    writer, reader = board_factory("writer"), board_factory("reader")
    ems = EmsConsumer(board_factory("ems"), extent_m=(-10, -10, 50, 50), params=MonitorParams(period_s=20.0))
    worker = threading.Thread(target=ems.run, daemon=True)
    telemetry = testing.telemetry("karma")
    with reader.subscribe(keys.front("demo"), m.FireFront, Fifo(16)) as fronts, \
            reader.subscribe(keys.errors("demo", "ems"), m.ErrorReport, Fifo(16)) as errors:
        worker.start()
        assert reader.wait_for_presence("ground", "ems", 20)
        writer.put(keys.telemetry("demo", "karma"), telemetry)
        key = keys.fire("demo", "karma", "visual")
        for seq, t in enumerate(np.arange(0.0, 61.0, 0.5)):
            writer.put(key, observation(float(t), seq))          # two eyes agree: fire (one alone is not)
            writer.put(keys.fire("demo", "heron", "visual"), observation(float(t), seq, uav="heron"))
            if seq == 30:
                writer.put(key, observation(float(t), seq, H_ground_from_image=None))   # no geo-reference
        got = [fronts.recv(timeout=20) for _ in range(3)]
        report = errors.recv(timeout=20)
    ems.stop()
    worker.join(10)
    assert [e.message.stamp_ns - T0_NS for e in got] == [20_000_000_000, 40_000_000_000, 60_000_000_000]
    assert report.message.kind == "invalid_observation" and "karma/visual frame 30" in report.message.reason
    assert ems.refused == 1 and 2 * 122 - 1 <= ems.observations <= 2 * 122   # heron's last may be on its way
    last = got[-1].message
    origin = origin_from(telemetry)
    east = [origin.to_enu(lat, lon, origin.alt_m)[0] for line in last.front_lonlat_deg for lon, lat in line]
    assert np.median(east) == pytest.approx(5.0 + SPEED * 60.0, abs=0.3)
    assert last.rate_of_spread_mps.value == pytest.approx(SPEED, rel=0.05)
    assert last.flame_height_m is None and last.uavs == ["heron", "karma"]
    assert got[0].message.rate_of_spread_mps is None          # 20 s in: nothing burnt 40 s before


@pytest.mark.parametrize("extent", ["1,2,3", "5,5,1,1", "a,b,c,d"])
def test_the_station_refuses_an_extent_ems_cannot_use_before_joining(extent):
    done = subprocess.run([sys.executable, "-m", "bbcs", "station", "--consumer", "ems", "--set",
                           f"ems.extent_m={extent}", "-e", "tcp/127.0.0.1:1"], capture_output=True, text=True, timeout=60)
    said = " ".join(done.stderr.split())
    assert done.returncode == 2 and "--set ems.extent_m" in said and "router" not in said, said


def test_one_observation_a_camera_every_interval_goes_on_the_map(board):
    ems = EmsConsumer(board, extent_m=(-10, -10, 50, 50), min_interval_s=0.5)
    key = keys.fire("demo", "karma", "visual")
    for seq, t in enumerate(np.arange(0.0, 3.05, 0.1)):
        ems.handle(key, observation(float(t), seq))
    ems.handle(key, observation(1.0, 99, camera="ir", channel="ir"))    # another camera has its own interval
    ems.handle(key, observation(3.0, 100, H_ground_from_image=None))   # bad input is refused, never thinned
    assert ems.observations == 7 + 1 and ems.thinning.thinned == 31 - 7 and ems.refused == 1


def test_the_ems_holds_out_what_dacle_has_not_confirmed_and_says_so_until_it_does(board_factory):
    writer, reader = board_factory("dacle"), board_factory("reader")
    ems = EmsConsumer(board_factory("ems"), extent_m=(-10, -10, 50, 50), params=MonitorParams(period_s=10.0))
    worker = threading.Thread(target=ems.run, daemon=True)
    telemetry = testing.telemetry("karma")
    origin = origin_from(telemetry)
    at_vehicle = origin.ground_lonlat_deg(np.array([[28.0, 18.0], [32.0, 18.0], [32.0, 22.0], [28.0, 22.0]]))

    def verdict(t: float, state: m.AlarmState, reason: str) -> m.Alarm:
        lon, lat = at_vehicle.mean(axis=0)
        return m.Alarm(stamp_ns=T0_NS + int(t * 1e9), alarm_id="a-30-20", state=state,
                       position_enu_m=(30.0, 20.0, 0.0), lat_deg=float(lat), lon_deg=float(lon), cov_m2=np.eye(2),
                       outline_lonlat_deg=at_vehicle, radius_m=2.0, uavs=["karma", "heron"],
                       first_detected_ns=T0_NS, reason=reason)

    def vehicle_burnt(front: m.FireFront) -> bool:
        rings = [origin.ground_enu_m(ring) for ring in (front.burnt_lonlat_deg, *front.other_burnt_lonlat_deg)]
        return any((np.hypot(ring[:, 0] - 30.0, ring[:, 1] - 20.0) < 3.0).any() for ring in rings if len(ring))

    seq = 0

    def both_eyes(t0: float, t1: float) -> None:
        nonlocal seq
        for t in np.arange(t0, t1, 0.5):
            for uav in ("karma", "heron"):
                writer.put(keys.fire("demo", uav, "visual"), observation(float(t), seq, vehicle=t >= 5, uav=uav))
            seq += 1

    verdicts = [(m.AlarmState.CONFIRMING, "asked marvin/ir for a second look"),
                (m.AlarmState.REJECTED, "not fire-hot: infrared marvin/ir saw at most 313 K there"),
                (m.AlarmState.CONFIRMED, "fire-hot in infrared")]
    fronts_seen = []
    with reader.subscribe(keys.front("demo"), m.FireFront, Fifo(16)) as fronts:
        worker.start()
        assert reader.wait_for_presence("ground", "ems", 20)
        writer.put(keys.telemetry("demo", "karma"), telemetry)
        both_eyes(0.0, 11.0)          # two eyes agree on the vehicle, and DACLE has said nothing yet: in the fire
        fronts_seen.append(fronts.recv(timeout=20).message)
        for k, (state, reason) in enumerate(verdicts, start=1):
            writer.put(keys.alarm("demo", "a-30-20"), verdict(10.0 * k, state, reason))
            assert wait_until(lambda: ems.rulings + len(ems.verdicts) == k)
            both_eyes(10.0 * k + 1, 10.0 * k + 11)
            fronts_seen.append(fronts.recv(timeout=20).message)
    ems.stop()
    worker.join(10)
    assert [f.stamp_ns - T0_NS for f in fronts_seen] == [10_000_000_000 * k for k in range(1, 5)]
    before, confirming, rejected, confirmed = fronts_seen
    assert vehicle_burnt(before) and before.withheld == []
    for held_front, status, words in ((confirming, m.WithheldStatus.UNCONFIRMED, "is confirming"),
                                      (rejected, m.WithheldStatus.REJECTED, "313 K")):
        assert not vehicle_burnt(held_front) and held_front.front_lonlat_deg      # the real front is still there
        (held,) = held_front.withheld
        assert held.status is status and held.alarm_id == "a-30-20" and words in held.reason
        assert held.area_m2 == pytest.approx(np.pi * 4.0, rel=0.3)
    assert vehicle_burnt(confirmed) and confirmed.withheld == []
