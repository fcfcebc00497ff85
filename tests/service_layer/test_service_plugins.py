"""The service plug-in API with a real third-party package: examples/smoke-detector installed (into a folder
of its own), discovered through comets.services, run by ``comets services run`` on a real blackboard, its
results under ext/smoke/ kept by a store that does not have its schema and decoded by ``comets bb get``,
which does; its broken sibling reported and skipped."""

import json
import signal
import subprocess
import sys

import cv2
import msgpack
import numpy as np
import pytest

from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from bbcs.errors import SchemaMismatch
from bbcs.extensions import ExtensionMessage
from tests.examples import installed, listed, names

SIZE = (320, 240)
SMOKE_AT, DECOY_AT = (160, 100), (285, 100)     # grey drifting texture above the fire, and beside it


@pytest.fixture(scope="module")
def example_path(tmp_path_factory):
    """The environment under which the example package is installed."""
    return installed("smoke-detector", tmp_path_factory)


def scene(t: int) -> bytes:
    """A JPEG: textured ground, a fire along the bottom left, and two smoke-grey patches whose texture
    drifts with ``t``: one above the fire, one above no fire."""
    rng = np.random.default_rng(1)
    image = np.empty((SIZE[1], SIZE[0], 3), np.uint8)
    image[...] = (40, 90, 60)
    image = np.clip(image + rng.integers(-10, 10, image.shape), 0, 255).astype(np.uint8)
    image[180:220, 100:220] = (0, 120, 255)                                   # orange flames (BGR)
    ys, xs = np.mgrid[0:SIZE[1], 0:SIZE[0]]
    for cx, cy in (SMOKE_AT, DECOY_AT):
        inside = (xs - cx) ** 2 + (ys - cy) ** 2 < 28 ** 2
        grey = 150 + 12 * np.sin(xs / 5.0 + t) * np.cos(ys / 7.0)
        image[inside] = np.repeat(grey[inside][:, None], 3, axis=1).astype(np.uint8)
    return cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()


def publish(board, seq: int) -> None:
    stamp = 1_000_000_000_000 + seq * 200_000_000
    board.put(keys.frame("demo", "heron", "visual"), m.Frame(
        stamp_ns=stamp, uav="heron", camera="visual", channel=m.Channel.VISUAL, seq=seq, width_px=SIZE[0],
        height_px=SIZE[1], encoding=m.ImageEncoding.JPEG, data=scene(seq)))
    board.put(keys.motion("demo", "heron", "visual"), m.FrameMotion(
        stamp_ns=stamp, uav="heron", camera="visual", seq=seq, ref_seq=0, prev_seq=seq - 1 if seq else None,
        H_prev_from_cur=np.eye(3), H_ref_from_cur=np.eye(3)))


def test_the_installed_services_are_listed_with_the_schemas_they_declare_and_what_is_wrong_with_the_broken_one(
        example_path):
    lines = listed("services", example_path)
    assert names(lines) == ["fire", "georef", "smoke", "smoke-broken", "stabiliser", "tracker"]
    broken = next(line for line in lines if line.startswith("smoke-broken"))
    assert "unusable" in broken and "does not load: ModuleNotFoundError" in broken
    smoke = lines.index(next(line for line in lines if line.startswith("smoke ")))
    assert "smoke_detector:SmokeDetector" in lines[smoke] and "ext/smoke/{uav}/{camera}/smoke" in lines[smoke + 2]
    assert lines[smoke + 3].split() == ["schemas", "smoke.SmokeObservation"]


def test_the_example_publishes_smoke_under_ext_which_the_store_keeps_and_bb_get_decodes(
        example_path, board, endpoint, store_factory):
    store_factory(board)                        # without the example on its path: it keeps what it cannot validate
    services = subprocess.Popen([sys.executable, "-m", "bbcs", "services", "run", "smoke", "smoke-broken",
                                 "-e", endpoint, "--mode", "client"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=example_path)
    try:
        with board.subscribe(keys.ext("demo", "smoke", "heron", "visual", "smoke"), None, Fifo(64)) as smoke, \
                board.subscribe(keys.errors("demo", "services"), m.ErrorReport, Fifo(16)) as errors:
            assert board.wait_for_presence("aiip", "smoke", 60), services.stderr.read() if services.poll() else ""
            assert board.wait_for_subscribers(keys.motion("demo", "heron", "visual"))
            for seq in range(6):
                publish(board, seq)
            got = [smoke.recv(timeout=30) for _ in range(6)]
            report = errors.recv(timeout=20)
        assert report.message.kind == "service_failed"
        assert "smoke-broken: does not load: ModuleNotFoundError" in report.message.reason
        # here, without the example's schema, each is an undeclared extension payload, seen as it came
        assert [e.message.declared_schema for e in got] == ["smoke.SmokeObservation"] * 6
        assert [e.message.fields["seq"] for e in got] == list(range(6))
        assert got[0].message.fields["regions"] == []                # no previous frame: no drift to see
        for entry in got[1:]:
            (region,) = entry.message.fields["regions"]             # above the fire, not the patch beside it
            x, y, w, h = region["box_px"]
            assert x <= SMOKE_AT[0] <= x + w and y <= SMOKE_AT[1] <= y + h and w < 80 and h < 80
        done = subprocess.run([sys.executable, "-m", "bbcs", "bb", "get", "comets/demo/ext/smoke/**", "-e", endpoint,
                               "--mode", "client"], capture_output=True, text=True, timeout=60, env=example_path)
        assert done.returncode == 0, done.stderr
        (line,) = [json.loads(text) for text in done.stdout.splitlines()]      # the store keeps the latest
        assert line["key"] == "comets/demo/ext/smoke/heron/visual/smoke" and line["schema"] == "smoke.SmokeObservation"
        assert "installed" not in line and line["value"]["seq"] == 5
        assert line["value"]["regions"] == got[-1].message.fields["regions"]
        assert services.poll() is None                                # the broken one did not stop the other
        services.send_signal(signal.SIGINT)
        assert services.wait(30) == 0
    finally:
        if services.poll() is None:
            services.kill()
            services.wait(10)


def test_a_plugin_writes_only_its_own_schemas_under_its_own_keys(board):
    class Fog(ExtensionMessage):
        plugin = "fog"
        level: float

    assert Fog.schema_name == "fog.Fog"
    board.put(keys.ext("demo", "fog", "karma", "level"), Fog(stamp_ns=1, level=0.5))
    for key, message in ((keys.ext("demo", "smoke", "karma", "level"), Fog(stamp_ns=1, level=0.5)),
                         (keys.ext("demo", "fog", "karma", "level"), m.MissionStatus(stamp_ns=1, mission="demo",
                                                                                       state="running"))):
        with pytest.raises(SchemaMismatch, match="takes fog.\\* schemas|takes smoke.\\* schemas"):
            board.put(key, message)
    with pytest.raises(ValueError, match="ext keys need at least one segment"):
        keys.ext("demo", "fog")


def test_an_undeclared_payload_nested_too_deeply_is_refused_and_counted(board_factory):
    writer, reader = board_factory("writer"), board_factory("reader")
    with reader.subscribe(keys.ext("demo", "deep", "**"), None, Fifo(8)) as got:
        assert writer.wait_for_subscribers(keys.ext("demo", "deep", "x"))
        head = msgpack.packb({"_schema": "deep.Thing", "_v": 1, "stamp_ns": 1})
        deep = b"\x84" + head[1:] + msgpack.packb("value") + b"\x91" * 900 + b"\x01"    # a list in a list ... 900 deep
        writer.session.put(keys.ext("demo", "deep", "x"), deep)
        writer.session.put(keys.ext("demo", "deep", "x"), msgpack.packb({"_schema": "deep.Thing", "_v": 1,
                                                                         "stamp_ns": 2, "value": [[1]]}))
        entry = got.recv(timeout=10)
    assert entry.message.stamp_ns == 2 and entry.message.fields == {"value": [[1]]}
    assert got.rejected == 1 and reader.rejections.total == 1


# -- a plug-in writes under its own ext/<name>/ only --------------------------------------------------

class Smoke2(ExtensionMessage):
    plugin = "smoke2"
    density: float


class Greedy:
    """A third party's service that writes its own result, then the AIIP's."""

    name, reads, schemas = "greedy", (), ()
    writes = ("ext/greedy/{uav}/x",)

    def __init__(self, board) -> None:
        self.board = board

    def run(self) -> None:
        self.board.put(keys.errors(self.board.mission, "greedy"), m.ErrorReport(
            stamp_ns=1, component="greedy", key="x", kind="example", reason="a report is anyone's to make"))
        self.board.put(keys.motion(self.board.mission, "karma", "visual"), m.FrameMotion(
            stamp_ns=1, uav="karma", camera="visual", seq=1, ref_seq=0, status="forged"))

    def stop(self) -> None:
        pass


def test_a_plugin_that_declares_or_writes_outside_its_own_keys_is_refused_and_reported(board_factory):
    from service_layer.host import Host
    from service_layer.plugins import Discovered, confinement_problem

    class Aiming:
        name, reads, schemas = "aiming", (), ()
        writes = ("aiip/{uav}/{camera}/motion",)

    class Borrowing:
        name, reads, writes, schemas = "borrowing", (), ("ext/borrowing/{uav}/x",), (Smoke2,)
    assert "ext/aiming/ only" in confinement_problem(Aiming)
    assert "smoke2.Smoke2" in confinement_problem(Borrowing)
    board = board_factory("services")
    reports = board.subscribe(keys.errors("demo", "services"), m.ErrorReport, Fifo(8))
    motions = board.subscribe(keys.motion("demo", "*", "*"), m.FrameMotion, Fifo(8))
    host = Host(board, [Discovered("greedy", "tests:Greedy", Greedy, own=False)], ["greedy"])
    hosted = host.start()["greedy"]
    assert hosted.done.wait(30)
    assert hosted.state == "failed" and "may write under ext/greedy/ only" in hosted.problem
    report = reports.recv(timeout=10).message
    assert report.kind == "service_failed" and "greedy" in report.reason
    assert motions.recv(timeout=1) is None                  # the forged motion never went out
