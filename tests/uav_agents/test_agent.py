"""An agent on a real blackboard: what it publishes, and that commands steer it."""

import threading
import time

import cv2
import numpy as np
import pytest

from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from uav_agents.agent import Agent
from uav_agents.scenario import load_scenario


@pytest.fixture
def running_agent(board_factory):
    started = []

    def start(uav, duration_s=3.0, speed=10.0):
        board = board_factory(f"agent-{uav}")
        agent = Agent(board, load_scenario("gestosa_g520"), uav, speed=speed, duration_s=duration_s, drop_late_frames=False,
                      start_ns=time.time_ns())
        thread = threading.Thread(target=agent.run, daemon=True)
        started.append((agent, thread))
        return agent, thread
    yield start
    for agent, thread in started:
        agent.stop()
        if thread.is_alive():
            thread.join(30)


def test_agent_publishes_telemetry_frames_and_truth(board_factory, running_agent):
    reader = board_factory("reader")
    agent, thread = running_agent("marvin")
    with reader.subscribe(keys.telemetry("demo", "marvin"), m.Telemetry, Fifo(10_000)) as telemetry, \
            reader.subscribe(keys.truth("demo", "uav", "marvin", "pose"), m.TruthPose, Fifo(10_000)) as poses, \
            reader.subscribe(keys.frame("demo", "marvin", "*"), m.Frame, Fifo(1000)) as frames, \
            reader.subscribe(keys.truth("demo", "uav", "marvin", "camera", "*", "frame"), m.TruthFrame,
                             Fifo(1000)) as truths:
        thread.start()
        thread.join(120)
        assert not thread.is_alive()
        assert agent.ticks == 60                         # 3 s at 20 Hz
        tel = [telemetry.recv(timeout=10).message for _ in range(agent.ticks)]
        true = [poses.recv(timeout=10).message for _ in range(agent.ticks)]
        got = [frames.recv(timeout=10).message for _ in range(agent.frames_sent)]
        truth_frames = [truths.recv(timeout=10).message for _ in range(agent.frames_sent)]
    assert agent.frames_sent == 2 * 16                   # two cameras at 5 frames/s: t = 0, 0.2 ... 3.0
    assert [t.stamp_ns for t in tel] == [p.stamp_ns for p in true]
    assert tel[1].stamp_ns - tel[0].stamp_ns == 50_000_000
    errors = np.array([np.subtract(t.position_enu_m, p.position_enu_m) for t, p in zip(tel, true)])
    sigma = np.sqrt(np.diag(np.array(tel[0].pose_cov_m_deg))[:3])
    assert (np.abs(errors) < 5 * sigma).all()
    visual = [f for f in got if f.camera == "visual"]
    ir = [f for f in got if f.camera == "ir"]
    assert len(visual) == len(ir) == 16
    image = cv2.imdecode(np.frombuffer(visual[0].data, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (480, 640, 3)
    counts = cv2.imdecode(np.frombuffer(ir[0].data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert counts.dtype == np.uint16 and 250 < np.median(counts) * ir[0].ir_scale_k_per_count < 330
    assert {(f.camera, f.seq, f.stamp_ns) for f in got} == {(t.camera, t.seq, t.stamp_ns) for t in truth_frames}


def test_published_homography_truth_maps_the_ground_into_the_frame(board_factory, running_agent):
    """A ground point mapped by the published H lands where the published camera pose projects it
    (that the renderer draws it there is test_camera_render's)."""
    reader = board_factory("reader")
    agent, thread = running_agent("karma", duration_s=1.0)
    with reader.subscribe(keys.truth("demo", "uav", "karma", "camera", "visual", "frame"), m.TruthFrame,
                          Fifo(100)) as truths, \
            reader.subscribe(keys.camera_info("demo", "karma", "visual"), m.CameraInfo, Fifo(100)) as infos:
        thread.start()
        thread.join(120)
        truth = truths.recv(timeout=10).message
        info = infos.recv(timeout=10).message
    K, R, c = (np.asarray(x) for x in (info.camera_matrix_px, truth.R_world_from_cam, truth.centre_enu_m))
    ground = np.array([[50.0, 50.0], [20.0, 80.0], [80.0, 10.0]])
    mapped = np.column_stack([ground, np.ones(3)]) @ np.asarray(truth.H_image_from_ground).T
    mapped = mapped[:, :2] / mapped[:, 2:]
    cam = (np.column_stack([ground, agent.world.ground.height_at(ground)]) - c) @ R     # on the hillside
    projected = (cam @ K.T)[:, :2] / cam[:, 2:]
    np.testing.assert_allclose(mapped, projected, atol=1e-6)
    assert ((mapped > 0) & (mapped < [640, 480])).all()          # the plot is in the airship's view


def test_commands_through_the_blackboard_move_the_gimbal_and_are_acknowledged(board_factory, running_agent):
    station = board_factory("station")
    agent, thread = running_agent("heron", duration_s=6.0, speed=5.0)
    with station.subscribe(keys.camera_info("demo", "heron", "visual"), m.CameraInfo, Fifo(100)) as infos, \
            station.subscribe(keys.ack("demo", "heron"), m.CommandAck, Fifo(16)) as acks:
        thread.start()
        first = infos.recv(timeout=30).message
        assert station.wait_for_subscribers(keys.command("demo", "heron", "gimbal"))
        station.put(keys.command("demo", "heron", "gimbal"),
                    m.Command(stamp_ns=1, uav="heron", verb="gimbal", command_id="c1", issuer="station",
                              camera="visual", pan_deg=first.pan_deg + 60, tilt_deg=-20))
        station.put(keys.command("demo", "heron", "look_at"),
                    m.Command(stamp_ns=1, uav="heron", verb="look_at", command_id="c2", issuer="station",
                              camera="ir", target_enu_m=(0, 0, 0)))
        answers = {a.message.command_id: a.message for a in (acks.recv(timeout=30), acks.recv(timeout=30))}
        thread.join(120)
        last = None
        while (entry := infos.recv(timeout=1)) is not None:
            last = entry.message
    assert agent.commands_applied == 1
    assert last.pan_deg == pytest.approx(first.pan_deg + 60) and last.tilt_deg == pytest.approx(-20)
    applied, rejected = answers["c1"], answers["c2"]
    assert (applied.status, applied.verb, applied.issuer) == ("applied", "gimbal", "station")
    assert f"pan {first.pan_deg + 60:.1f}, tilt -20.0" in applied.reason
    assert rejected.status == "rejected" and "heron has no camera 'ir'" in rejected.reason


def test_a_busy_agent_drops_late_frames_and_keeps_its_clock(board_factory):
    """At 40 times real time a 640x480 render takes longer than a frame period: frames are dropped (their
    seq skipped), never sent late, while every telemetry tick still goes out."""
    reader = board_factory("reader")
    agent = Agent(board_factory("agent-marvin"), load_scenario("gestosa_g520"), "marvin", speed=40.0, duration_s=3.0,
                  start_ns=time.time_ns())
    with reader.subscribe(keys.frame("demo", "marvin", "*"), m.Frame, Fifo(1000)) as frames:
        thread = threading.Thread(target=agent.run, daemon=True)
        thread.start()
        thread.join(120)
        assert not thread.is_alive()
        got = [frames.recv(timeout=10).message for _ in range(agent.frames_sent)]
    assert agent.ticks == 60
    assert agent.frames_dropped > 0 and agent.frames_sent + agent.frames_dropped == 2 * 16
    for camera in ("visual", "ir"):
        seqs = [f.seq for f in got if f.camera == camera]
        assert seqs == sorted(set(seqs)) and all(0 <= s <= 15 for s in seqs)
    assert all(f.stamp_ns - agent.start_ns == pytest.approx(f.seq * 0.2e9, abs=1e6) for f in got)
