"""A client in another language needs only Zenoh and a msgpack library.

This test uses plain ``eclipse-zenoh`` and ``msgpack`` (no project code) to
read a telemetry message the store holds, as docs/payload.md describes.
"""

import json

import msgpack
import zenoh

from bbcs import keys, messages as m, testing


def test_plain_zenoh_and_msgpack_read_stored_telemetry(board, store_factory, endpoint):
    store_factory(board)
    key = keys.telemetry("demo", "karma")
    sent = testing.telemetry(east_m=12.5)
    board.put(key, sent)
    testing.wait_durable(board, "store", 1)
    assert board.latest(key, m.Telemetry).message == sent

    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(config) as session:
        replies = [r.ok for r in session.get("comets/demo/uav/karma/telemetry") if r.ok is not None]
    assert len(replies) == 1
    sample = replies[0]
    assert str(sample.encoding) == "application/msgpack;Telemetry@1"
    body = msgpack.unpackb(sample.payload.to_bytes(), raw=False)
    assert body["_schema"] == "Telemetry" and body["_v"] == 1
    assert body["position_enu_m"] == [12.5, 20.0, 150.0]
    assert body["pose_cov_m_deg"][2][2] == 9.0
    assert body["stamp_ns"] == sent.stamp_ns
    assert sample.timestamp is not None
