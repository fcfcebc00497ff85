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
from bbcs.geodesy import origin_from
from ground_segment.core.event_monitor import MonitorParams
from ground_segment.ems import EmsConsumer
from tests.ground_segment.test_fire_map import SPEED, burning, nadir_view

T0_NS = 1_000 * 1_000_000_000          # a multiple of the period: fronts fall at T0 + 20 s, + 40 s, ...


def observation(t: float, seq: int, **changes) -> m.FireObservation:
    H, shape = nadir_view(0, 40)
    mask = burning(H, shape, t).astype(np.uint8)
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
def test_comets_ems_refuses_an_extent_it_cannot_use_before_joining(extent):
    done = subprocess.run([sys.executable, "-m", "bbcs", "ems", "--extent", extent, "-e", "tcp/127.0.0.1:1"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "maximum above its minimum" in " ".join(done.stderr.split())


def test_one_observation_a_camera_every_interval_goes_on_the_map(board):
    ems = EmsConsumer(board, extent_m=(-10, -10, 50, 50), min_interval_s=0.5)
    key = keys.fire("demo", "karma", "visual")
    for seq, t in enumerate(np.arange(0.0, 3.05, 0.1)):
        ems.handle(key, observation(float(t), seq))
    ems.handle(key, observation(1.0, 99, camera="ir", channel="ir"))    # another camera has its own interval
    ems.handle(key, observation(3.0, 100, H_ground_from_image=None))   # bad input is refused, never thinned
    assert ems.observations == 7 + 1 and ems.thinned == 31 - 7 and ems.refused == 1
