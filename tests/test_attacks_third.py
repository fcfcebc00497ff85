"""The third attack on the running system (docs/RELIABILITY.md, "Attacks tried (third round)"): each finding
replayed against real processes, and what each now gets."""

from __future__ import annotations

import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from websockets.exceptions import InvalidStatus

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback, Fifo
from bbcs.errors import AccessDenied
from bbcs.settings import Settings, ZenohSettings
from bbcs.durable import NotDurable, put_durable
from tests.foxglove_client import connected, first_messages
from tests.test_faults import wait_listening


def comets_process(*argv: str, log: Path, env: dict | None = None) -> subprocess.Popen:
    """``comets <argv>`` as its own process, its log in the file ``log``."""
    with open(log, "ab") as out:
        return subprocess.Popen([sys.executable, "-m", "bbcs", *argv], env={**os.environ, **(env or {})},
                                stdout=subprocess.DEVNULL, stderr=out)


def rss_mb(pid: int) -> float:
    """A process's resident memory (MiB), from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for {pid}")


def noisy_jpeg(width: int, height: int, seed: int = 0) -> bytes:
    """A JPEG of noise (it does not compress: about 1 MB at 1024 × 768)."""
    pixels = np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)
    return cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()


def store_stats(board, name: str = "store") -> m.StoreStats:
    entry = board.latest(keys.store_stats(board.mission, name), m.StoreStats, timeout=10)
    assert entry is not None, f"store {name} did not answer its stats"
    return entry.message


# -- 3. a full disk ----------------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """A 24 MiB file system of its own (tmpfs), to fill up; skipped where mounting is not allowed."""
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=24m", "tmpfs", str(mount)], capture_output=True,
                          text=True)
    if done.returncode != 0:
        pytest.skip(f"a small file system is needed to fill (mount -t tmpfs as root): {done.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def fill(disk: Path) -> Path:
    """Fill ``disk`` to the last byte with one file; the file."""
    filler = disk / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT)
    try:
        for size in (1 << 16, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError:
                pass
    finally:
        os.close(fd)
    return filler


def test_a_full_disk_is_reported_nothing_unwritten_is_durable_memory_stays_bounded_and_writing_resumes(
        board_factory, endpoint, small_disk, tmp_path):
    board = board_factory("writer")
    reports = board.subscribe(keys.errors("demo", "store"), m.ErrorReport, Fifo(256))
    log = tmp_path / "store.log"
    store = comets_process("store", "--data", str(small_disk / "store"), "--queue-mb", "16", "--frame-interval", "0",
                           "-e", endpoint, log=log)
    try:
        assert board.wait_for_presence("store", "store", 60), log.read_text()[-2000:]
        assert put_durable(board, keys.status("demo"), m.MissionStatus(stamp_ns=time.time_ns(), mission="demo",
                                                                       state="running")) == ("store",)
        filler = fill(small_disk)
        rss_before = rss_mb(store.pid)
        full_ns = time.time_ns()
        with pytest.raises(NotDurable):                   # not on disk: never acknowledged as if it were
            put_durable(board, keys.alarm("demo", "a1"), m.Alarm(
                stamp_ns=time.time_ns(), alarm_id="a1", state="detected", position_enu_m=(1, 2, 0), lat_deg=40.1,
                lon_deg=-8.2, cov_m2=np.eye(2), first_detected_ns=1), timeout=4)
        reported = None
        while reported is None and (entry := reports.recv(timeout=30)) is not None:
            if entry.message.kind == "disk_full":
                reported = (entry.message.stamp_ns - full_ns) / 1e9
        assert reported is not None, "the full disk was never reported under errors/store"

        jpeg = noisy_jpeg(1024, 768)                      # 300 frames of about 1 MB each: 300 MB, 16 MiB of queue
        for seq in range(300):
            board.put(keys.frame("demo", "karma", "visual"), testing.frame(data=jpeg, seq=seq))
            board.put(keys.telemetry("demo", "karma"), testing.telemetry())
        stats = store_stats(board)
        grown = rss_mb(store.pid) - rss_before
        print(f"full disk: reported after {reported:.2f} s; RSS +{grown:.0f} MiB for {300 * len(jpeg) / 2**20:.0f} MiB "
              f"of frames; {stats.unwritten} unwritten, error {stats.disk_error!r}")
        assert "full" in stats.disk_error and stats.unwritten > 0
        assert grown < 100, f"the store grew by {grown:.0f} MiB while its disk was full"
        assert board.latest(keys.telemetry("demo", "karma"), m.Telemetry) is not None   # it still answers

        filler.unlink()                                   # space returns: durable again
        assert put_durable(board, keys.status("demo"), m.MissionStatus(stamp_ns=time.time_ns(), mission="demo",
                                                                       state="running"), timeout=60) == ("store",)
        assert store_stats(board).disk_error == ""
    finally:
        store.terminate()
        store.wait(30)


# -- 7. a flood of keys ----------------------------------------------------------------------------

def test_a_flood_of_new_keys_is_bounded_counted_and_gets_are_still_answered(board_factory, store_factory):
    board = board_factory("flooder")
    asker = board_factory("asker")
    store_factory(board, "store", None, "--max-keys", "3000")
    key = keys.status("demo")
    put_durable(board, key, m.MissionStatus(stamp_ns=time.time_ns(), mission="demo", state="running"))
    before = store_stats(asker)
    sent, done = 12_000, threading.Event()

    def flood() -> None:
        for i in range(sent):
            board.put(keys.telemetry("demo", f"u{i}"), testing.telemetry(f"u{i}"))
        done.set()
    threading.Thread(target=flood, daemon=True).start()
    waits = []
    while not done.is_set():                          # the mission's status, asked for all through the flood
        started = time.monotonic()
        answer = asker.latest(key, m.MissionStatus, timeout=5)
        waits.append(time.monotonic() - started)
        assert answer is not None and answer.message.state == m.MissionState.RUNNING
    deadline = time.monotonic() + 60                  # every new key past the bound refused (the store's own
    while (refused := (stats := store_stats(asker)).rejected - before.rejected) < sent - 3000:    # reports count
        assert time.monotonic() < deadline, f"{sent} sent, {refused} refused"                  # as accepted)
    print(f"key flood: {sent} new keys, {stats.accepted - before.accepted} kept, {refused} refused; {len(waits)} gets "
          f"answered, the slowest in {max(waits):.2f} s (median {sorted(waits)[len(waits) // 2]:.3f} s)")
    assert stats.keys <= 3000 + 5 and refused >= sent - 3000
    assert stats.accepted - before.accepted + refused >= sent      # every put accounted for (and the store's reports)


# -- 2. Foxglove clients that never read ---------------------------------------------------------------

def open_fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def abort(ws) -> None:
    """Close a client's connection with a reset, as a process killed outright does."""
    ws.socket.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    ws.socket.close()


def test_foxglove_clients_that_never_read_cost_a_bounded_memory_and_new_clients_are_served(endpoint, board_factory,
                                                                                            tmp_path):
    board = board_factory("uav")
    port = testing.free_port()
    bridge = comets_process("foxglove", "--port", str(port), "-e", endpoint, log=tmp_path / "bridge.log")
    images = {f"/karma/{camera}/frame" for camera in ("visual", "wide")}
    jpeg = noisy_jpeg(1024, 768)
    stop = threading.Event()

    def cameras() -> None:                                 # two 1 MB cameras at 10 Hz
        seq = 0
        while not stop.is_set():
            for camera in ("visual", "wide"):
                board.put(keys.frame("demo", "karma", camera), testing.frame("karma", camera, data=jpeg, seq=seq))
            seq += 1
            stop.wait(0.1)                                 # the cameras' pace
    threading.Thread(target=cameras, daemon=True).start()
    try:
        with connected(port) as ws:                        # served as a reader is
            assert set(first_messages(ws, images)) == images
            baseline = rss_mb(bridge.pid)
        sleepers = []
        for _ in range(5):                                 # subscribe, take one image each, then read no more
            ws = connected(port)
            assert set(first_messages(ws, images)) == images
            sleepers.append(ws)
        peak = 0.0
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:                 # 20 s of 20 MB/s offered to each
            peak = max(peak, rss_mb(bridge.pid))
            stop.wait(0.5)                                 # sampling the memory, not synchronising
        crowd, refused = [], 0
        for _ in range(200):
            try:
                ws = connected(port, timeout=5)
                first_messages(ws, images, timeout=5)
                crowd.append(ws)
            except InvalidStatus as exc:
                refused += exc.response.status_code == 503
        peak = max(peak, rss_mb(bridge.pid))
        fds_full = open_fds(bridge.pid)
        for ws in sleepers + crowd:
            abort(ws)
        deadline = time.monotonic() + 60                   # every descriptor let go, once the server notices
        while open_fds(bridge.pid) > fds_full - len(crowd) and time.monotonic() < deadline:
            stop.wait(0.5)
        fds_after = open_fds(bridge.pid)
        with connected(port) as ws:                        # a newcomer is served
            assert set(first_messages(ws, images)) == images
        after = rss_mb(bridge.pid)
        print(f"foxglove: RSS {baseline:.0f} MiB with one reader, {peak:.0f} at most with 5 clients that never read "
              f"(closed after 10 s) and {len(crowd)} more ({refused} of 200 refused), {after:.0f} after; descriptors "
              f"{fds_full} -> {fds_after}")
        assert peak <= 500 and len(crowd) <= 16 and refused == 200 - len(crowd)
        assert fds_after <= fds_full - len(crowd)           # the sleepers' went when they were closed
    finally:
        stop.set()
        bridge.terminate()
        bridge.wait(20)


# -- 6. MAVLink: implausible positions, a flood, a second sender ---------------------------------------

def test_mavlink_positions_off_the_mission_a_flood_and_a_second_sender_are_refused(endpoint, board_factory, tmp_path):
    from tests.uav_agents.test_mavlink_agent import ABOVE_HOME, ALT_MSL, LAT, LON, Autopilot   # MAVLink 2 first
    from pymavlink import mavutil

    board = board_factory("gcs")
    telemetry = board.subscribe(keys.telemetry("demo", "drone"), m.Telemetry, Fifo(100_000))
    reports = board.subscribe(keys.errors("demo", "agent-drone"), m.ErrorReport, Fifo(1024))
    port = testing.free_port()
    agent = comets_process("agent", "--mavlink", f"udpin:127.0.0.1:{port}", "--uav", "drone", "-e", endpoint,
                           log=tmp_path / "agent.log")
    autopilot = Autopilot(port)
    rogue = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=2)
    try:
        first = telemetry.recv(timeout=60)
        assert first is not None, (tmp_path / "agent.log").read_text()[-2000:]
        link = autopilot.link.mav
        boot_ms = int((time.monotonic() - autopilot.start_s) * 1000) + 60_000
        for lat, lon, alt_m in ((LAT, LON, 2_147_000.0), (LAT, LON, -2_147_000.0), (0.0, 0.0, ALT_MSL),
                                (-LAT, LON + 180.0, ALT_MSL), (LAT + 0.5, LON, ALT_MSL)):   # 0.5°: 55 km, plausible
            link.global_position_int_send(boot_ms, int(lat * 1e7), int(lon * 1e7), int(alt_m * 1000),
                                          int(ABOVE_HOME * 1000), 0, 0, 0, 9000)
        flood_start = time.monotonic()
        for burst in range(100):                                   # the vehicle's own link: 10,000 positions in 2 s
            for i in range(100):
                link.global_position_int_send(boot_ms + 100 * burst + i, int(LAT * 1e7), int(LON * 1e7),
                                              int(ALT_MSL * 1000), int(ABOVE_HOME * 1000), 0, 0, 0, 9000)
            time.sleep(0.02)                                       # pacing the flood (the kernel drops a burst)
        flood_s = time.monotonic() - flood_start
        for _ in range(50):                                        # another sender as the same vehicle
            rogue.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 128, 0, 4)
            rogue.mav.global_position_int_send(boot_ms, int((LAT + 0.01) * 1e7), int(LON * 1e7),
                                               int(ALT_MSL * 1000), int(ABOVE_HOME * 1000), 0, 0, 0, 9000)
        wanted = {"implausible_position", "too_fast", "foreign_sender"}
        got = reports_until(reports, wanted, timeout=30)
        samples, window_end = [first.message], time.monotonic() + 3     # what reached the blackboard until then
        while (left := window_end - time.monotonic()) > 0 and (entry := telemetry.recv(timeout=left)) is not None:
            samples.append(entry.message)
        window_s = time.monotonic() - flood_start
        heard = 0                                                  # the agent's heartbeats come every second
        while (msg := rogue.recv_match(blocking=True, timeout=3)) is not None:
            heard += 1
        latitudes = np.array([s.lat_deg for s in samples])
        per_second = np.bincount(((np.array([s.stamp_ns for s in samples]) - samples[0].stamp_ns) // 10**9).astype(int))
        print(f"mavlink: 5 implausible positions, a flood of 10,000 in {flood_s:.1f} s and 100 messages of a second "
              f"sender: {len(samples)} telemetry samples, at most {per_second.max()} in a second; reports {dict(got)}; "
              f"the second sender heard {heard} messages from the agent")
        assert np.all(np.abs(latitudes - LAT) < 0.6) and np.all(np.array([s.alt_m for s in samples]) < 2000)
        assert not np.any(np.isclose(latitudes, LAT + 0.01)) and heard == 0      # nothing of the second sender
        assert per_second.max() <= 51                                             # the rate bound
        assert wanted <= set(got)
    finally:
        autopilot.close()
        rogue.close()
        agent.terminate()
        agent.wait(20)


def reports_until(subscription, wanted: set[str], timeout: float) -> dict[str, int]:
    """The kinds of refusal reported and the highest count of each, read until every wanted kind came or
    ``timeout``."""
    got: dict[str, int] = {}
    deadline = time.monotonic() + timeout
    while not wanted <= set(got) and (entry := subscription.recv(timeout=max(0.1, deadline - time.monotonic()))):
        got[entry.message.kind] = max(got.get(entry.message.kind, 0), entry.message.count)
    return got


# -- 1, 9. fake instances, a stopped instance ------------------------------------------------------------

def test_fake_instance_tokens_take_no_uav_and_a_stopped_instance_s_uavs_move_within_seconds(endpoint, board_factory,
                                                                                           tmp_path):
    from tests.service_layer.test_sharing import FLEET, Motions, publish_frames

    uavs = board_factory("fleet")
    for uav in FLEET:
        uavs.declare_presence("agent", uav)
    ground = board_factory("ground")
    motions = Motions()
    ground.subscribe(keys.motion("demo", "*", "visual"), m.FrameMotion, Callback(motions, direct=True))
    stop = threading.Event()
    threading.Thread(target=publish_frames, args=(uavs, stop), daemon=True).start()
    workers = [comets_process("services", "run", "stabiliser", "-e", endpoint, log=tmp_path / f"stabiliser{i}.log",
                              env={"COMETS_LOG": "INFO"}) for i in range(2)]
    try:
        deadline = time.monotonic() + 90
        while len(motions.since(0)) < len(FLEET):
            assert time.monotonic() < deadline, f"motions of {sorted(motions.since(0))} only"
            stop.wait(0.5)                                 # polling what arrived
        rogue = board_factory("rogue")
        fakes = [rogue.own(rogue.session.liveliness().declare_token(keys.worker("demo", "aiip", "stabiliser",
                                                                                f"f{i}00d")))
                 for i in range(4)]
        faked_at = time.monotonic()
        stop.wait(15)                                      # the fakes stand 15 s: a window to watch
        gaps = {uav: max_gap(motions, uav, faked_at, time.monotonic()) for uav in FLEET}
        for fake in fakes:
            rogue.disown(fake)

        writers = {w for seen in motions.since(time.monotonic() - 3).values() for w in seen}
        victim = workers[0]
        victim_id = re.search(r"stabiliser instance (\S+), one of", (tmp_path / "stabiliser0.log").read_text()).group(1)
        os.kill(victim.pid, signal.SIGSTOP)                # stopped, not dead: its token stands for the lease
        stopped_at = time.monotonic()
        orphans = [uav for uav, seen in motions.since(stopped_at - 2).items() if seen == {victim_id}]
        deadline = stopped_at + 30
        resumed = {}
        while len(resumed) < len(orphans) and time.monotonic() < deadline:
            with motions.lock:
                for uav in orphans:
                    later = [t for t, w in motions.arrivals[uav] if t > stopped_at and w != victim_id]
                    if later:
                        resumed[uav] = later[0] - stopped_at
            stop.wait(0.2)                                 # polling what arrived
        os.kill(victim.pid, signal.SIGCONT)
        print(f"4 fake tokens for 15 s: the longest gap between a UAV's motions {max(gaps.values()):.2f} s "
              f"({len(FLEET)} UAVs, {len(writers)} writers); SIGSTOP: {len(orphans)} UAVs resumed after "
              f"{', '.join(f'{t:.1f}' for t in sorted(resumed.values()))} s")
        assert max(gaps.values()) < 5.0 and len(writers) == 2   # every UAV served, by the real instances only
        assert orphans and set(resumed) == set(orphans) and max(resumed.values()) < 10.0   # within the lease
    finally:
        stop.set()
        for worker in workers:
            worker.terminate()
            worker.wait(30)


def max_gap(motions, uav: str, start: float, end: float) -> float:
    """The longest time between a UAV's motions (and the window's ends) from ``start`` to ``end``."""
    with motions.lock:
        times = [start] + [t for t, _ in motions.arrivals[uav] if start <= t <= end] + [end]
    return max(b - a for a, b in zip(times, times[1:]))


def test_under_access_control_a_plugin_cannot_pose_as_another_service_nor_write_outside_its_own(tmp_path):
    folder = tmp_path / "access"
    done = subprocess.run([sys.executable, "-m", "bbcs", "access", "init", "--out", str(folder), "--uav", "karma",
                           "--plugin", "smoke"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    port = testing.free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = comets_process("router", "-l", endpoint, "--access", str(folder), log=tmp_path / "router.log")
    try:
        assert wait_listening(port)
        boards = {}
        for user in ("plugin-smoke", "aiip", "ground"):
            password = dict(line.split("=", 1) for line in (folder / f"{user}.env").read_text().split())
            boards[user] = Blackboard(Settings(zenoh=ZenohSettings(mode="client", connect=[endpoint], user=user,
                                                                    password=password["COMETS_ZENOH__PASSWORD"])),
                                      component=user).open()
        plugin, aiip, ground = boards["plugin-smoke"], boards["aiip"], boards["ground"]
        for board, name in ((plugin, "stabiliser"), (plugin, "smoke"), (aiip, "stabiliser"), (aiip, "smoke")):
            board.own(board.session.liveliness().declare_token(keys.worker("demo", "aiip", name,
                                                                           f"{board.component[:2]}1")))
        deadline = time.monotonic() + 20
        seen: set[str] = set()
        while not {"smoke/pl1", "stabiliser/ai1"} <= seen and time.monotonic() < deadline:   # until the allowed came
            seen = {str(r.ok.key_expr).split("/alive/aiip/")[1] for r in
                    ground.session.liveliness().get(keys.worker("demo", "aiip", "*", "*"), timeout=3) if r.ok}
        print(f"instance tokens the router let through: {sorted(seen)}")
        assert seen == {"smoke/pl1", "stabiliser/ai1"}      # each only its own service's
        with pytest.raises(AccessDenied):
            plugin.put(keys.motion("demo", "karma", "visual"), m.FrameMotion(
                stamp_ns=1, uav="karma", camera="visual", seq=1, ref_seq=0, status="forged"))
        for board in boards.values():
            board.close()
    finally:
        router.terminate()
        router.wait(20)


# -- 10. the CLI's wrong inputs: one line each, the right exit code ------------------------------------

def test_wrong_command_lines_get_one_line_and_exit_2_before_anything_else_goes_wrong(tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("not a folder")
    binary = tmp_path / "binary.json5"
    binary.write_bytes(bytes(range(256)))
    nobody = f"tcp/127.0.0.1:{testing.free_port()}"
    busy = socket.socket()                                  # the dashboard's port taken: the config is said first
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = str(busy.getsockname()[1])
    cases = [
        (["certs", "--out", str(a_file)], 2, "a file, not a folder"),
        (["access", "init", "--out", str(a_file), "--uav", "karma"], 2, "a file, not a folder"),
        (["secrets", "--out", str(a_file), "--uav", "karma"], 2, "a file, not a folder"),
        (["up", "--config", str(binary), "--dashboard-port", port], 2, "cannot read Zenoh config"),
        (["replay", str(binary), "-e", nobody], 2, "not an MCAP file"),
        (["services", "workers", "-e", nobody], 1, "no router answers"),
    ]
    try:
        for argv, code, said in cases:
            done = subprocess.run([sys.executable, "-m", "bbcs", *argv], capture_output=True, text=True, timeout=60)
            lines = done.stderr.strip().splitlines()
            assert (done.returncode, len(lines)) == (code, 1) and said in lines[0], (argv, done.returncode, done.stderr)
            assert "Traceback" not in done.stderr and "router" not in lines[0] or argv[0] == "services"
    finally:
        busy.close()
