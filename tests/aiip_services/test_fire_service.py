"""The fire service on a real blackboard, on the simulator's frames with their true geo-references."""

import threading

import cv2
import numpy as np
import pytest

from aiip_services.fire_service import FireService
from service_layer.pictures import Picture
from evaluation.fire_chain import true_georef
from bbcs import keys, messages as m, testing
from bbcs.delivery import Fifo


def publish(board, world, uav: str, camera: str, seq: int, data: bytes | None = None) -> m.Frame:
    """Camera info, the frame (its image replaced by ``data`` if given) and its true geo-reference."""
    stamp = 1_000_000_000_000 + seq
    rendered = world.render(uav, camera, seq, stamp)
    frame = rendered.frame if data is None else rendered.frame.model_copy(update={"data": data})
    spec = world.camera_spec(uav, camera)
    board.put(keys.camera_info("demo", uav, camera), m.CameraInfo(
        stamp_ns=stamp, uav=uav, camera=camera, channel=spec.channel, width_px=spec.width_px,
        height_px=spec.height_px, camera_matrix_px=world.intrinsics[(uav, camera)]))
    board.put(keys.frame("demo", uav, camera), frame)
    board.put(keys.georef("demo", uav, camera), true_georef(rendered, uav, camera, stamp, world.ground,
                                                            np.diag([1e-6] * 8 + [0.0])))
    return frame


def started(board_factory):
    """A writer, a reader and a running fire service on the blackboard."""
    writer, reader = board_factory("writer"), board_factory("reader")
    service = FireService(board_factory("fire"))
    threading.Thread(target=service.run, daemon=True).start()
    assert reader.wait_for_presence("aiip", "fire", 20)
    return writer, reader, service


def test_fire_is_observed_and_its_flames_stand_on_the_true_front(board_factory, burning_world):
    world = burning_world
    writer, reader, service = started(board_factory)
    with reader.subscribe(keys.fire("demo", "*", "*"), m.FireObservation, Fifo(16)) as observations:
        assert service.board.wait_for_subscribers(keys.fire("demo", "marvin", "ir"))
        frames = {}
        for seq, (uav, camera) in enumerate([("heron", "visual"), ("marvin", "ir")], 1):
            frames[uav] = publish(writer, world, uav, camera, seq)
        got = {e.message.uav: e.message for e in (observations.recv(timeout=60) for _ in range(2))}
    service.stop()
    front = world.fire.active_front(world.t_s)
    burning, burnt = world.fire.burning(world.t_s), world.fire.burnt(world.t_s)
    for uav, observation in got.items():
        labels = cv2.imdecode(np.frombuffer(observation.mask_png, np.uint8), cv2.IMREAD_UNCHANGED)
        assert labels.shape == (frames[uav].height_px, frames[uav].width_px)
        assert observation.fire_area_px == int((labels > 0).sum()) > 100
        ys, xs = np.nonzero(labels == 1)                     # fire on the ground: truly burning there
        pixels = np.column_stack([xs, ys]).astype(np.float64)
        H = np.asarray(observation.H_ground_from_image)
        ground = cv2.perspectiveTransform(pixels[None], H)[0]
        cells = np.round(world.fire.ground_to_grid(ground)).astype(int)
        inside = (cells >= 0).all(axis=1) & (cells < burning.shape[0]).all(axis=1)
        truth = burning if observation.channel == "visual" else burnt     # embers are hot long after
        assert truth[cells[inside, 1], cells[inside, 0]].mean() > 0.8
        # the rest within what one pixel covers on the ground (0.7 m for the heron's oblique view) and a cell
        footprint = np.maximum(*(np.linalg.norm(cv2.perspectiveTransform((pixels + step)[None], H)[0] - ground,
                                                axis=1) for step in ([1.0, 0.0], [0.0, 1.0])))
        off_m = cv2.distanceTransform((~truth).astype(np.uint8), cv2.DIST_L2, 5) * world.fire.resolution_m
        assert (off_m[cells[inside, 1], cells[inside, 0]] <= footprint[inside] + world.fire.resolution_m).mean() > 0.97

    heron, marvin = got["heron"], got["marvin"]
    assert set(np.unique(cv2.imdecode(np.frombuffer(marvin.mask_png, np.uint8), 0))) == {0, 1}   # infrared
    assert marvin.flame_height_m is None and len(marvin.base_enu_m) == 0
    assert len(heron.base_enu_m) >= 5 and heron.base_cov_m2.shape == (len(heron.base_enu_m), 2, 2)
    offsets = np.linalg.norm(np.asarray(heron.base_enu_m)[:, None, :2] - front[None], axis=2).min(axis=1)
    assert np.median(offsets) < 1.0
    assert heron.flame_height_m.value == pytest.approx(world.fire.metrics(world.t_s).flame_height_m, rel=0.35)


def test_a_corrupt_frame_is_counted_and_the_next_one_observed(board_factory, burning_world):
    world = burning_world
    writer, reader, service = started(board_factory)
    with reader.subscribe(keys.fire("demo", "heron", "visual"), m.FireObservation, Fifo(16)) as observations, \
            reader.subscribe(keys.errors("demo", "fire"), m.ErrorReport, Fifo(16)) as reports:
        assert service.board.wait_for_subscribers(keys.fire("demo", "heron", "visual"))
        assert service.board.wait_for_subscribers(keys.errors("demo", "fire"))
        publish(writer, world, "heron", "visual", 1, data=testing.jpeg_header(640, 480) + b"\x00" * 500)   # a JPEG in name only
        publish(writer, world, "heron", "visual", 2)
        entry = observations.recv(timeout=20)
        seen = []                                   # the pairs may complete in either order
        while not any("heron/visual frame 1: undecodable image" in r.reason for r in seen):
            report = reports.recv(timeout=20)
            assert report is not None, ([r.reason for r in seen], dict(service.skipped))
            seen.append(report.message)
    service.stop()
    assert entry.message.seq == 2 and service.skipped["undecodable image"] == 1, dict(service.skipped)
    assert all(r.kind == "corrupt_image" for r in seen)


def test_visual_fire_the_infrared_does_not_see_is_left_out(burning_world):
    world = burning_world
    service = FireService(board=None)
    seqs = iter(range(10, 20))

    def observe(camera, *decoys_enu_m):
        seq = next(seqs)
        rendered = world.render("marvin", camera, seq, 1_000_000_000_000 + seq)
        image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
        for east, north in decoys_enu_m:                           # flame-coloured vehicles, cold
            x, y, w = rendered.H_image_from_ground @ np.array([east, north, 1.0])
            cv2.circle(image, (int(x / w), int(y / w)), 15, (30, 160, 250), -1)
        georef = true_georef(rendered, "marvin", camera, rendered.frame.stamp_ns, world.ground)
        return service.observe(Picture(rendered.frame, image), world.intrinsics[("marvin", camera)], georef)

    infrared = world.render("marvin", "ir", 0, 0)
    visual = world.render("marvin", "visual", 0, 0)

    def ground(H_image_from_ground, x, y):
        g = np.linalg.solve(H_image_from_ground, [x, y, 1.0])
        return g[0] / g[2], g[1] / g[2]

    watched = ground(infrared.H_image_from_ground, 160, 120)      # in the infrared's view, off the plot
    unwatched = ground(visual.H_image_from_ground, 15, 15)         # a corner only the wider visual sees
    for point, in_infrared in ((watched, True), (unwatched, False)):
        assert not (0 <= point[0] <= 100 and 0 <= point[1] <= 100)         # off the plot: nothing burns there
        x, y, w = infrared.H_image_from_ground @ np.array([*point, 1.0])
        assert (0 <= x / w < 640 and 0 <= y / w < 480) == in_infrared
    alone = observe("visual", watched, unwatched)
    observe("ir")
    confirmed = observe("visual", watched, unwatched)
    assert service.unconfirmed_px == pytest.approx(np.pi * 15 ** 2, rel=0.1)       # one disc, not both
    for observation, kept in ((alone, (True, True)), (confirmed, (False, True))):
        labels = cv2.imdecode(np.frombuffer(observation.mask_png, np.uint8), cv2.IMREAD_UNCHANGED)
        for point, expected in zip((watched, unwatched), kept):
            x, y, w = visual.H_image_from_ground @ np.array([*point, 1.0])
            assert (labels[int(y / w), int(x / w)] > 0) == expected
