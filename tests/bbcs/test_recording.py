"""`comets record` and `comets replay` (bbcs.recording): a mission to MCAP and back, through a real router.
The file is read back with the `mcap` library's own reader (schemas, counts, time order, Foxglove's
channels decoded by the protobuf library from the schemas the file carries, every payload accepted by a
standard JSON-schema validator); the replay puts the sources' messages back in order with their spacing,
never the commands, acknowledgements, plans or status; a file cut short, a file that is not MCAP, one of
another tool and files made to exhaust the reader are each dealt with clearly."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import cv2
import jsonschema
import lz4.frame
import msgpack
import numpy as np
import pytest
from mcap.data_stream import RecordBuilder
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer, Header
from mcap.writer import Writer

from bbcs import codec, keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
from tests.foxglove_client import protobuf_class

COMETS = [sys.executable, "-m", "bbcs"]
SPACING_S = 0.1
N = 12


def a_front() -> m.FireFront:
    ring = np.array([[-8.247, 40.116], [-8.246, 40.116], [-8.246, 40.117]])
    return m.FireFront(stamp_ns=time.time_ns(), front_lonlat_deg=[ring[1:]], burnt_lonlat_deg=ring, uavs=["karma"])


@pytest.fixture
def recorded(tmp_path):
    """A short mission recorded by `comets record`: N telemetry samples and frames SPACING_S apart (noise, so
    that the frames fill several of the file's chunks), a front."""
    jpeg = cv2.imencode(".jpg", np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8))[1].tobytes()
    out = tmp_path / "mission.mcap"
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="uav") as board:
        recorder = subprocess.Popen([*COMETS, "record", "--out", str(out), "--mission", "demo", "-e", endpoint],
                                    stderr=subprocess.PIPE, text=True)
        assert "recording" in recorder.stderr.readline()
        assert board.wait_for_subscribers(keys.front("demo"), timeout=20)
        sent = []
        for i in range(N):
            telemetry = testing.telemetry("karma", east_m=float(i))
            frame = testing.frame("karma", data=jpeg, seq=i)
            board.put(keys.telemetry("demo", "karma"), telemetry)
            board.put(keys.frame("demo", "karma", "visual"), frame)
            sent.append((telemetry, frame))
            time.sleep(SPACING_S)                       # the mission's own pace, which the replay must keep
        board.put(keys.front("demo"), a_front())
        for key, message in testing.one_of_each("demo"):             # every schema, commands and plans among them
            if not isinstance(message, (m.Telemetry, m.Frame, m.FireFront)):
                board.put(key, message)
        deadline = time.monotonic() + 10
        while out.stat().st_size == 0 and time.monotonic() < deadline:
            time.sleep(0.1)                             # the recorder writes its first chunk at the end
        time.sleep(1.0)                                 # pacing: the last samples on their way to the recorder
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(20) == 0, recorder.stderr.read()
    return out, sent, jpeg


def test_the_mcap_reader_finds_every_schema_message_and_foxglove_channel_in_time_order(recorded):
    out, sent, jpeg = recorded
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: (c.message_encoding, summary.schemas[c.schema_id].name) for c in summary.channels.values()}
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        f.seek(0)
        messages = list(make_reader(f).iter_messages(log_time_order=False))
    assert topics["comets/demo/uav/karma/telemetry"] == ("msgpack", "Telemetry")
    assert topics["comets/demo/uav/karma/camera/visual/frame"] == ("msgpack", "Frame")
    assert topics["comets/demo/ems/front"] == ("msgpack", "FireFront")
    assert topics["/karma/visual/frame"] == ("protobuf", "foxglove.CompressedImage")
    assert topics["/karma/fix"] == ("protobuf", "foxglove.LocationFix")
    assert topics["/tf"] == ("protobuf", "foxglove.FrameTransform")
    assert topics["/ems/front"] == ("protobuf", "foxglove.GeoJSON")
    assert counts["comets/demo/uav/karma/telemetry"] == N and counts["comets/demo/uav/karma/camera/visual/frame"] == N
    log_times = [message.log_time for _, _, message in messages]
    assert log_times == sorted(log_times)

    def foxglove(topic: str):
        schema, _, message = next(item for item in messages if item[1].topic == topic)
        return protobuf_class(schema.name, schema.data).FromString(message.data)
    image = foxglove("/karma/visual/frame")
    assert image.data == jpeg and image.format == "jpeg"          # the image as it is: no base64
    fix = foxglove("/karma/fix")
    assert fix.latitude == pytest.approx(sent[0][0].lat_deg) and fix.position_covariance[0] == pytest.approx(4.0)
    pose = foxglove("/tf")
    assert (pose.child_frame_id, pose.translation.x) == ("karma", pytest.approx(sent[0][0].position_enu_m[0]))
    front = json.loads(foxglove("/ems/front").geojson)
    assert [f["properties"]["what"] for f in front["features"]] == ["front", "burnt"]
    payload = next(msg.data for _, ch, msg in messages if ch.topic == "comets/demo/uav/karma/telemetry")
    assert codec.decode(payload, m.Telemetry) == sent[0][0]            # the blackboard's own payload
    validated = set()
    for schema, channel, message in messages:                          # as any tool would check them
        if channel.message_encoding == "msgpack":
            jsonschema.validate(msgpack.unpackb(message.data), json.loads(schema.data))
            validated.add(schema.name)
    assert len(validated) >= 15, validated


def replay(out, endpoint, *more, mission="again"):
    return subprocess.run([*COMETS, "replay", str(out), "--mission", mission, "-e", endpoint, *more],
                          capture_output=True, text=True, timeout=60)


def test_a_replay_puts_the_sources_back_in_order_with_their_spacing_into_another_mission(recorded, tmp_path):
    out, sent, jpeg = recorded
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint, mission="again"),
                                                        component="ground") as board:
        telemetry = board.subscribe(keys.telemetry("again", "*"), m.Telemetry, Fifo(64))
        frames = board.subscribe(keys.frame("again", "*", "*"), m.Frame, Fifo(64))
        fronts = board.subscribe(keys.front("again"), m.FireFront, Fifo(4))
        acting = [board.subscribe(selector, None, Fifo(16)) for selector in (
            keys.command("again", "*", "*"), keys.ack("again", "*"), keys.plan("again"), keys.status("again"))]
        done = replay(out, endpoint, "--speed", "2")
        assert done.returncode == 0, done.stderr
        got = [telemetry.recv(timeout=5) for _ in range(N)]
        assert [e.message.position_enu_m[0] for e in got] == [t.position_enu_m[0] for t, _ in sent]
        assert [e.message.stamp_ns for e in got] == [t.stamp_ns for t, _ in sent]      # the original stamps
        span = (got[-1].time_ns - got[0].time_ns) / 1e9
        assert span == pytest.approx((N - 1) * SPACING_S / 2, rel=0.3)                 # twice as fast
        assert [frames.recv(timeout=5).message.data for _ in range(N)] == [jpeg] * N
        assert fronts.recv(timeout=1) is None                                        # a result: computed again
        assert [sub.recv(timeout=0.5) for sub in acting] == [None] * 4               # nothing that acts on UAVs
        assert "command" in done.stderr and "plan" in done.stderr                    # said: not put back
        done = replay(out, endpoint, "--speed", "10", "--all")
        assert done.returncode == 0, done.stderr
        assert fronts.recv(timeout=5).message.uavs == ["karma"]


def test_a_file_cut_short_replays_up_to_its_end_and_others_are_refused_or_passed_over(recorded, tmp_path):
    out, sent, _ = recorded
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(out.read_bytes()[: int(out.stat().st_size * 0.6)])
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("these are not the frames you are looking for")
    ros = tmp_path / "ros.mcap"
    with open(ros, "wb") as f:                                   # another tool's file: ROS 1 messages
        writer = Writer(f)
        writer.start(profile="ros1", library="another tool")
        schema = writer.register_schema("std_msgs/String", "ros1msg", b"string data")
        channel = writer.register_channel("/chatter", "ros1", schema)
        for i in range(5):
            writer.add_message(channel, i, b"\x05\x00\x00\x00hello", i)
        writer.finish()
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint, mission="again"),
                                                        component="ground") as board:
        telemetry = board.subscribe(keys.telemetry("again", "*"), m.Telemetry, Fifo(64))
        done = replay(cut, endpoint, "--speed", "10")
        assert done.returncode == 0, done.stderr
        assert "ends early" in done.stderr
        got = []
        while (entry := telemetry.recv(timeout=2)) is not None:
            got.append(entry.message.position_enu_m[0])
        assert 0 < len(got) < N and got == [t.position_enu_m[0] for t, _ in sent][:len(got)]   # a prefix, in order
        done = replay(not_mcap, endpoint)
        assert done.returncode != 0 and "not an MCAP file" in done.stderr
        done = replay(ros, endpoint)
        assert done.returncode == 0 and "'ros1': 5" in done.stderr
        assert telemetry.recv(timeout=1) is None


def mcap_with_chunk(path, records: bytes, *, declared: int | None = None) -> None:
    """An MCAP file of one LZ4 chunk holding ``records`` (declaring ``declared`` bytes uncompressed)."""
    builder = RecordBuilder()
    Header(profile="", library="an attacker").write(builder)
    Chunk(compression="lz4", data=lz4.frame.compress(records), message_start_time=0, message_end_time=0,
          uncompressed_crc=0, uncompressed_size=len(records) if declared is None else declared).write(builder)
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    path.write_bytes(b"\x89MCAP0\r\n" + builder.end() + b"\x89MCAP0\r\n")


def test_files_made_to_exhaust_the_reader_are_refused_at_once(tmp_path):
    bomb = tmp_path / "bomb.mcap"                       # 96 MiB of zeros in a chunk of about 400 kB
    mcap_with_chunk(bomb, bytes(96 * 2**20))
    liar = tmp_path / "liar.mcap"                       # declares 1 kB and holds 40 MiB
    mcap_with_chunk(liar, bytes(40 * 2**20), declared=1024)
    swarm = tmp_path / "swarm.mcap"                     # 3 million empty records of an unknown kind
    mcap_with_chunk(swarm, (b"\x7f" + bytes(8)) * 3_000_000)
    binary = tmp_path / "binary.mcap"
    binary.write_bytes(bytes(range(256)) * 4)
    with testing.local_router() as endpoint:
        for path, said in ((bomb, "once decompressed, over"), (liar, "declares 1024 bytes and holds more"),
                           (swarm, "records of kinds"), (binary, "not an MCAP file")):
            started = time.monotonic()
            done = replay(path, endpoint, "--speed", "10")
            print(f"{path.name}: exit {done.returncode} in {time.monotonic() - started:.1f} s: "
                  f"{done.stderr.strip().splitlines()[-1][:160]}")
            assert done.returncode != 0 and said in done.stderr, done.stderr
    done = replay(binary, f"tcp/127.0.0.1:{testing.free_port()}")      # no router: the file is judged first
    assert done.returncode == 2 and "not an MCAP file" in done.stderr and "router" not in done.stderr
