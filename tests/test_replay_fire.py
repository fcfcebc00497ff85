"""The whole path on real frames: FLAME 3 replayed (visual, thermal, radiometric) through the stabiliser,
the georef service, the fire service and DACLE, each on its own session of a real blackboard."""

import threading
import time

import numpy as np
import pytest

from aiip_services.fire_service import FireService
from aiip_services.georef_service import GeorefService
from aiip_services.stabilise_service import StabiliseService
from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from ground_segment.dacle import DacleConsumer
from tests.conftest import SHARED_DATA
from uav_agents.replay import Replayer

FLAME3 = SHARED_DATA / "flame3_wilamette"
pytestmark = pytest.mark.skipif(not FLAME3.exists(), reason=f"real test data not present at {FLAME3}")


def test_replayed_flame3_frames_become_fire_on_the_ground_and_an_alarm(board_factory):
    reader = board_factory("reader")
    services = [(StabiliseService(board_factory("stabiliser")), ("aiip", "stabiliser")),
                (GeorefService(board_factory("georef")), ("aiip", "georef")),
                (FireService(board_factory("fire")), ("aiip", "fire")),
                (DacleConsumer(board_factory("dacle")), ("ground", "dacle"))]
    threads = [threading.Thread(target=service.run, daemon=True) for service, _ in services]
    for thread in threads:
        thread.start()
    for _, (role, name) in services:
        assert reader.wait_for_presence(role, name, 20), name
    replayer = Replayer(board_factory("agent-flame3"), FLAME3, uav="flame3", rate_hz=2.0, start_ns=time.time_ns(),
                        height_agl_m=40.0)                # FLAME 3 records no height: an assumed 40 m
    with reader.subscribe(keys.fire("demo", "flame3", "*"), m.FireObservation, Fifo(64)) as fires, \
            reader.subscribe(keys.alarm("demo", "*"), m.Alarm, Fifo(64)) as alarms:
        assert replayer.board.wait_for_subscribers(keys.frame("demo", "flame3", "ir"))
        worker = threading.Thread(target=replayer.run, daemon=True)
        worker.start()
        infrared = []
        while len(infrared) < 3:                           # the first frames of each stream start its tracking
            observation = fires.recv(timeout=60).message
            if observation.channel == m.Channel.IR:
                infrared.append(observation)
        alarm = alarms.recv(timeout=60).message
        worker.join(60)
    for service, _ in services:
        service.stop()
    for thread in threads:                                 # each finishes its work before the boards close
        thread.join(30)
        assert not thread.is_alive()
    for observation in infrared:
        assert observation.threshold == pytest.approx(373.15)            # the floor of burning, in kelvin
        assert 0.015 * 640 * 512 < observation.fire_area_px < 0.03 * 640 * 512   # FLAME 3: 2.1 % of the frame
        hottest = max(region.peak_k for region in observation.regions)
        assert hottest > 700.0                                           # the TIFF saturates at 500 °C
        centres = np.array([region.enu_m[:2] for region in observation.regions])
        assert np.all(np.linalg.norm(centres, axis=1) < 200.0)           # on the ground below the drone
    assert np.linalg.norm(np.array(alarm.position_enu_m)[:2]) < 200.0 and "flame3" in alarm.uavs
