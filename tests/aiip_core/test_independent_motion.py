"""Independent motion on the simulator's `tracking` scenario: the airship sees the helicopter move."""

import cv2
import numpy as np
import pytest

from aiip_core.independent_motion import candidates, outlier_clusters, solid
from aiip_core.stabilisation import Stabiliser
from uav_agents.scenario import load_scenario
from uav_agents.world import World


def karma_candidates(frames=30, with_bodies=True):
    """Per frame pair of karma's camera at 5 frames/s: (candidates, marvin's true box or None)."""
    world = World(load_scenario("tracking"))
    if not with_bodies:
        world.bodies = lambda except_uav: []                      # nothing else in the sky: a static scene
    stabiliser, previous, out = Stabiliser(), None, []
    for seq in range(frames):
        for _ in range(4):
            world.step(0.05)
        rendered = world.render("karma", "visual", seq, 0)
        gray = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_GRAYSCALE)
        step = stabiliser.step(gray)
        if previous is not None and step.H_prev_from_cur is not None:
            found = candidates(previous, gray, np.linalg.inv(step.H_prev_from_cur), step.outliers_px)
            out.append((found, rendered.boxes_px.get("marvin")))
        previous = gray
    return out


def test_the_moving_helicopter_is_a_candidate_in_every_frame():
    pairs = karma_candidates()
    seen = [(found, box) for found, box in pairs if box is not None]
    assert len(seen) >= 25
    hits = 0
    for found, (x, y, w, h) in seen:
        centre = np.array([x + w / 2, y + h / 2])
        hits += any(np.all(np.abs(np.array(c.centre) - centre) < (w / 2, h / 2)) for c in found)
        assert len(found) <= 3                                  # the helicopter, and where it just was
    assert hits / len(seen) >= 0.95


def test_a_static_scene_gives_no_candidates():
    pairs = karma_candidates(frames=15, with_bodies=False)
    assert len(pairs) >= 12 and sum(len(found) for found, _ in pairs) == 0


def test_outliers_close_together_form_one_cluster_and_strays_none():
    rng = np.random.default_rng(1)
    blob = rng.normal((200, 150), 5, (12, 2))
    strays = np.array([[20.0, 20.0], [600.0, 400.0]])
    clusters = outlier_clusters(np.vstack([blob, strays]), link_px=20, min_points=3)
    assert len(clusters) == 1 and len(clusters[0]) == 12
    assert clusters[0].mean(axis=0) == pytest.approx(blob.mean(axis=0))


def test_a_moving_body_is_filled_to_its_hull_and_separate_bodies_stay_apart():
    """What differs of a moving body is its outline and texture; solid() fills each region to its hull."""
    mask = np.zeros((200, 300), np.uint8)
    cv2.rectangle(mask, (20, 30), (120, 130), 1, 3)         # a body's outline only
    cv2.circle(mask, (230, 100), 30, 1, 2)                  # another, a ring
    filled = solid(mask > 0)
    assert filled[80, 70] and filled[100, 230]             # their plain insides are filled
    assert not filled[80, 175]                             # the ground between them is not
    assert filled.sum() == pytest.approx(103 * 103 + np.pi * 32 ** 2, rel=0.05)   # to their outlines' outer edges
    assert not solid(np.zeros((10, 10), bool)).any()
