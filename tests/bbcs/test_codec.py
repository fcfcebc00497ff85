import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from bbcs import codec, messages as m, testing
from bbcs.errors import (CodecError, InvalidMessage, MalformedPayload, PayloadTooLarge, SchemaMismatch,
                         UnknownSchema, UnsupportedVersion)

EXAMPLES = testing.one_of_each()


def test_every_schema_has_an_example():
    assert {msg.schema_name for _, msg in EXAMPLES} == set(m.BY_SCHEMA)


@pytest.mark.parametrize("key, message", EXAMPLES, ids=[msg.schema_name for _, msg in EXAMPLES])
def test_round_trip_through_the_codec(key, message):
    payload = codec.encode(message)
    decoded = codec.decode(payload, type(message))
    assert type(decoded) is type(message)
    assert decoded.model_dump(mode="json") == message.model_dump(mode="json")
    body = msgpack.unpackb(payload, raw=False, ext_hook=lambda code, data: ("ext", code))
    assert body["_schema"] == message.schema_name and body["_v"] == message.schema_version


def test_arrays_travel_as_ndarray_extension_and_decode_as_views():
    _, motion = next(pair for pair in EXAMPLES if pair[1].schema_name == "FrameMotion")
    payload = codec.encode(motion)
    raw = msgpack.unpackb(payload, raw=False)
    ext = raw["inliers_px"]
    assert isinstance(ext, msgpack.ExtType) and ext.code == codec.NDARRAY_EXT
    assert raw["H_ref_from_cur"] == [list(r) for r in motion.H_ref_from_cur]  # small matrices are lists
    decoded = codec.decode(payload, m.FrameMotion)
    np.testing.assert_array_equal(decoded.inliers_px, motion.inliers_px)
    assert decoded.inliers_px.dtype == np.float64 and decoded.inliers_px.shape == (50, 2)


def test_frame_bytes_are_kept_as_they_are():
    jpeg = testing.JPEG_HEADER + bytes(range(256)) * 200
    frame = testing.frame(data=jpeg)
    assert codec.decode(codec.encode(frame), m.Frame).data == jpeg


def test_encoding_names_the_schema():
    assert codec.encoding_of(m.Telemetry) == "application/msgpack;Telemetry@1"
    assert codec.schema_from_encoding("application/msgpack;Telemetry@1") == ("Telemetry", 1)
    assert codec.schema_from_encoding("zenoh/bytes") is None


@pytest.mark.parametrize("payload, error", [
    (b"\xc1", MalformedPayload),                                       # never-used msgpack byte
    (b"", MalformedPayload),
    (msgpack.packb([1, 2, 3]), MalformedPayload),                      # not a map
    (msgpack.packb({"x": 1}), MalformedPayload),                       # no _schema
    (msgpack.packb({"_schema": "Nope", "_v": 1}), UnknownSchema),
    (msgpack.packb({"_schema": "Telemetry", "_v": 99}), UnsupportedVersion),
    (msgpack.packb({"_schema": "Telemetry", "_v": 1, "uav": "k"}), InvalidMessage),
    (msgpack.packb({"_schema": "FrameMotion", "_v": 1, "inliers_px": msgpack.ExtType(1, b"\x03<f8")}),
     MalformedPayload),                                                # truncated ndarray
    (msgpack.packb({"_schema": "ErrorReport", "_v": 1, "x": msgpack.ExtType(9, b"")}), MalformedPayload),
])
def test_bad_payloads_raise_a_named_codec_error(payload, error):
    with pytest.raises(error):
        codec.decode(payload)


def test_wrong_schema_for_the_target():
    payload = codec.encode(testing.frame())
    with pytest.raises(SchemaMismatch, match="expected a Telemetry payload, got Frame"):
        codec.decode(payload, m.Telemetry)


def test_size_limit_is_enforced_before_unpacking():
    payload = codec.encode(testing.frame(data=testing.JPEG_HEADER + b"\0" * 5000))
    with pytest.raises(PayloadTooLarge):
        codec.decode(payload, max_bytes=1000)


def test_nan_position_is_refused_with_the_field_name():
    body = msgpack.unpackb(codec.encode(testing.telemetry()), raw=False)
    body["position_enu_m"][1] = math.nan
    with pytest.raises(InvalidMessage, match="position_enu_m.1"):
        codec.decode(msgpack.packb(body))


def test_older_versions_decode_through_migrations(monkeypatch):
    monkeypatch.setattr(m.ErrorReport, "schema_version", 2)
    monkeypatch.setattr(m.ErrorReport, "migrations", {1: lambda body: body | {"reason": "v1: " + body["reason"]}})
    payload = msgpack.packb({"_schema": "ErrorReport", "_v": 1, "stamp_ns": 1, "component": "c", "key": "k",
                             "kind": "x", "reason": "old"})
    assert codec.decode(payload, m.ErrorReport).reason == "v1: old"


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_never_escape_as_anything_but_codec_errors(data):
    try:
        codec.decode(data)
    except CodecError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(["_schema", "_v", "stamp_ns", "uav", "position_enu_m", "data"]),
                       st.one_of(st.integers(-2**63, 2**63 - 1), st.floats(), st.text(max_size=8), st.binary(max_size=8),
                                 st.lists(st.floats(), max_size=4), st.sampled_from(list(m.BY_SCHEMA)))))
def test_random_maps_never_escape_as_anything_but_codec_errors(body):
    try:
        codec.decode(msgpack.packb(body))
    except CodecError:
        pass
