"""The mission frame every service reads: mission/origin from the store when it starts, else the first
telemetry until an origin is published, which then wins."""

import threading

from bbcs import keys, messages as m, testing
from geometry.geodesy import LocalFrame, origin_from
from service_layer.mission_frame import MissionFrame

ORIGIN = m.MissionOrigin(stamp_ns=1, lat_deg=40.116, lon_deg=-8.247, alt_m=780.0, source="scenario test")


def test_a_service_starting_late_takes_the_stored_origin(board_factory, store_factory):
    writer = board_factory("world")
    store = store_factory(writer)
    writer.put(keys.origin("demo"), ORIGIN)
    testing.wait_durable(writer, "store", 1)
    frame = MissionFrame(board_factory("late")).start()
    assert frame.frame == LocalFrame(40.116, -8.247, 780.0) and frame.source == "mission/origin (scenario test)"
    assert frame._telemetry is None                    # it never needed the telemetry
    store.stop()


def test_without_an_origin_the_telemetry_gives_it_until_one_is_published(board_factory):
    writer = board_factory("agent")
    known = threading.Event()
    frame = MissionFrame(board_factory("service"), on_known=lambda _: known.set()).start(timeout_s=0.5)
    assert frame.frame is None
    sample = testing.telemetry("karma", east_m=12.0)
    assert writer.wait_for_subscribers(keys.telemetry("demo", "karma"))
    writer.put(keys.telemetry("demo", "karma"), sample)
    assert known.wait(10)
    assert frame.frame == origin_from(sample) and frame.source.startswith("the telemetry of karma")
    known.clear()
    writer.put(keys.origin("demo"), ORIGIN)             # the world's, published later: it wins
    assert known.wait(10)
    assert frame.frame == LocalFrame(40.116, -8.247, 780.0)
