"""Front geometry: the camera from its ground homography, flame tips, bases and size, on synthetic flames
and on the simulator's frames against its truth."""

import cv2
import numpy as np
import pytest

from aiip_core.fire_front import (_set_pixels, flame_bases, flame_runs, front_geometry, lean_and_heights,
                                  projection_from_homography, standing_edge)
from aiip_core.fire_segmentation import flame_masks, visual_mask
from geometry.camera import project


@pytest.mark.parametrize("uav", ["karma", "marvin", "heron"])
def test_the_camera_comes_back_from_its_ground_homography(burning_world, uav):
    rendered = burning_world.render(uav, "visual", 1, 0)
    K = burning_world.intrinsics[(uav, "visual")]
    P = projection_from_homography(rendered.H_image_from_ground, K, burning_world.ground, (320, 470))
    points = np.array([[50, 50, 0], [40, 60, 5], [60, 30, 12], [55, 45, 30]], float)
    assert not burning_world.ground.flat                            # the plot is on a hillside
    expected, _ = project(K, rendered.pose, points)
    got = np.column_stack([points, np.ones(4)]) @ P.T
    assert np.abs(got[:, :2] / got[:, 2:] - expected).max() < 1e-6


def synthetic_flames(world, uav, lean_m=1.5, heights=(3.0, 4.0, 2.5, 3.5, 5.0)):
    rendered = world.render(uav, "visual", 1, 0)
    K = world.intrinsics[(uav, "visual")]
    en = np.column_stack([np.full(len(heights), 50.0), np.linspace(30, 70, len(heights))])
    bases = np.column_stack([en, world.ground.height_at(en)])
    tops = bases + np.column_stack([np.full(len(heights), lean_m), np.zeros(len(heights)), heights])
    P = projection_from_homography(rendered.H_image_from_ground, K, world.ground, (320, 470))
    return P, bases[:, :2], project(K, rendered.pose, tops)[0]


def test_a_front_s_shared_lean_and_each_flame_s_height_are_solved(burning_world):
    P, bases, tips = synthetic_flames(burning_world, "heron")
    ground = burning_world.ground
    lean, heights = lean_and_heights(P, bases, tips, np.array([1.0, 0.0]), ground)
    assert lean == pytest.approx(1.5, abs=1e-6) and heights == pytest.approx([3.0, 4.0, 2.5, 3.5, 5.0], abs=1e-6)
    tips[2] += (12.0, 0.0)              # one tip found on something else, aside (up or down is another height)
    lean, heights = lean_and_heights(P, bases, tips, np.array([1.0, 0.0]), ground)
    assert np.isnan(heights[2]) and lean == pytest.approx(1.5, abs=1e-3)
    assert np.delete(heights, 2) == pytest.approx([3.0, 4.0, 3.5, 5.0], abs=1e-3)


def test_the_standing_edge_is_the_flames_lower_edge():
    flames = np.zeros((40, 40), bool)
    flames[10:30, 15:20] = True
    edge = standing_edge(flames, flames, np.array([0.0, -1.0]))     # the vertical rises up the image
    assert np.argwhere(edge).tolist() == [[29, x] for x in range(15, 20)]
    tilted = standing_edge(flames, flames, np.array([-0.7071, -0.7071]))   # rising up and left: lower right edge
    assert edge.sum() < tilted.sum() and tilted[10:30, 19].all()
    wall = flames.copy()
    wall[20, 15:20] = False                                        # a gap in the wall, glowing fire behind
    fire = flames.copy()
    fire[30:33, 15:20] = True                                      # and glowing ground below its base
    assert not standing_edge(wall, fire | flames, np.array([0.0, -1.0])).any()


def test_the_simulated_flames_are_sized_and_stand_on_the_front(burning_world):
    world = burning_world
    truth = world.fire.metrics(world.t_s)
    front = world.fire.active_front(world.t_s)
    heights, lengths, offsets = [], [], []
    for seq in range(8):                               # eight frames of the heron's view, flickering flames
        world.step(0.25)
        rendered = world.render("heron", "visual", seq, 0)
        image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_COLOR)
        fire = visual_mask(image)
        flames, yellow = flame_masks(image, fire)
        assert (yellow <= flames).all() and (flames <= fire).all()
        H = np.linalg.inv(rendered.H_image_from_ground)
        geometry = front_geometry(fire, yellow, world.intrinsics[("heron", "visual")], H / abs(H[2, 2]), world.ground)
        assert len(geometry.base_enu_m) >= 5
        heights.append(np.nanmedian(geometry.height_m))
        lengths.append(np.nanmedian(geometry.length_m))
        offsets.extend(np.linalg.norm(geometry.base_enu_m[:, None] - front[None], axis=2).min(axis=1))
    assert np.median(heights) == pytest.approx(truth.flame_height_m, rel=0.2)
    assert np.median(lengths) == pytest.approx(truth.flame_length_m, rel=0.35)
    assert np.median(offsets) < 1.0                    # the flames stand on the front (within 4 s of it)


def test_flames_whose_centre_lies_beyond_the_horizon_have_no_geometry_and_raise_no_warning():
    import warnings

    from geometry.camera import intrinsics

    H = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, -0.01, 1.0]])       # the horizon at row 100, the ground above it
    fire = np.zeros((480, 640), bool)
    fire[120:200, 200:400] = True                                   # below the horizon row: off the ground
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        geometry = front_geometry(fire, fire.copy(), intrinsics(640, 480, 60.0), H)
    assert len(geometry.base_px) == 0 and len(geometry.base_enu_m) == 0


def test_flame_runs_and_bases_found_in_the_fire_s_box_are_those_of_the_whole_frame():
    """The pixels are looked for in the masks' box only: the same runs and bases as a whole-frame search
    would give (np.nonzero's order kept), on fires of 1-5 ellipses anywhere, the frame's edges included."""
    rng = np.random.default_rng(3)
    compared = 0
    for _ in range(40):
        fire = np.zeros((120, 160), np.uint8)
        for _ in range(rng.integers(1, 6)):
            cv2.ellipse(fire, (int(rng.integers(0, 160)), int(rng.integers(0, 120))),
                        (int(rng.integers(2, 30)), int(rng.integers(2, 20))), float(rng.uniform(0, 180)), 0, 360, 1, -1)
        fire = fire.astype(bool)
        flames = fire & (rng.random(fire.shape) < 0.7)
        up = np.array([rng.uniform(-0.5, 0.5), -1.0])
        up /= np.linalg.norm(up)
        ys, xs = np.nonzero(fire)
        assert [a.tolist() for a in _set_pixels(fire)] == [ys.tolist(), xs.tolist()]
        base_px, top_px, _ = flame_runs(fire, flames, up)
        if len(top_px) == 0:
            continue
        count, labels = cv2.connectedComponents(flames.astype(np.uint8), connectivity=8)
        for top, base in zip(top_px, flame_bases(flames, up, top_px)):      # each against its whole-frame region
            region = labels == labels[int(top[1]), int(top[0])]
            ry, rx = np.nonzero(region)
            along = rx * up[0] + ry * up[1]
            bottom = along <= along.min() + 1.5
            assert np.allclose(base, [rx[bottom].mean(), ry[bottom].mean()])
            compared += 1
    assert compared > 100
