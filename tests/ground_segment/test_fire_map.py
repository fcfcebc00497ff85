"""The EMS's ground raster of the fire: the vote of the sources, the active front, its rate of spread and
the fire base width, on a synthetic straight front moving east at a known speed."""

import numpy as np
import pytest

from ground_segment.core.fire_map import FireMap, GroundGrid

GRID = GroundGrid(0.0, 0.0, 40.0, 40.0, 0.25)
SPEED = 0.2          # m/s, the front's east position is 5 + SPEED t
BAND_S = 20.0        # a cell burns for this long


def nadir_view(east_min: float, east_max: float, m_per_px: float = 0.1) -> tuple[np.ndarray, tuple[int, int]]:
    """H_ground_from_image of a nadir camera covering [east_min, east_max] × [0, 40] m, and its image size."""
    width, height = int((east_max - east_min) / m_per_px), int(40 / m_per_px)
    H = np.array([[m_per_px, 0, east_min], [0, -m_per_px, 40.0], [0, 0, 1]])
    return H, (height, width)


def burning(H: np.ndarray, shape: tuple[int, int], t: float, lead_m: float = 0.0) -> np.ndarray:
    """The fire mask (burning band) of the straight front at t in a nadir view, its edge ``lead_m`` ahead."""
    east = H[0, 0] * np.arange(shape[1]) + H[0, 2]
    front = 5.0 + SPEED * t + lead_m
    row = (east <= front) & (east > front - SPEED * BAND_S - lead_m)
    return np.broadcast_to(row, shape).copy()


def observe(fire_map: FireMap, until: float, views: dict, step: float = 0.5, infrared: bool = True, **lead) -> None:
    """Every view's burning band every ``step`` s (infrared by default: its fire is heat, decided alone)."""
    for t in np.arange(0.0, until + 1e-9, step):
        for name, (H, shape) in views.items():
            fire_map.add(burning(H, shape, t, lead.get(name, 0.0)), H, t, source=name, infrared=infrared)


def test_the_front_and_its_rate_of_spread_follow_a_straight_front():
    fire_map = FireMap(GRID)
    views = {"a": nadir_view(0, 40), "b": nadir_view(0, 40, 0.2)}
    observe(fire_map, 60.0, views)
    front = fire_map.front_enu_m(60.0)
    inner = front[(front[:, 1] > 2) & (front[:, 1] < 38)]            # not the corners of the view
    assert len(inner) > 100
    assert np.median(inner[:, 0]) == pytest.approx(5.0 + SPEED * 60.0, abs=0.3)
    assert np.median(fire_map.rate_of_spread(60.0, 40.0)) == pytest.approx(SPEED, rel=0.05)
    assert fire_map.base_width(60.0) == pytest.approx(SPEED * BAND_S, rel=0.15)
    lines = fire_map.front_lines(60.0)
    assert lines and all(np.abs(line[:, 0] - (5.0 + SPEED * 60.0)).max() < 1.0 for line in lines)


def test_one_source_seeing_fire_ahead_is_outvoted_by_two():
    views = {"a": nadir_view(0, 40), "b": nadir_view(0, 40, 0.2), "c": nadir_view(0, 40)}
    fire_map = FireMap(GRID)
    observe(fire_map, 30.0, views, c=3.0)                  # c lays flames 3 m ahead on the ground
    front_east = np.median(fire_map.front_enu_m(30.0)[:, 0])
    assert front_east == pytest.approx(5.0 + SPEED * 30.0, abs=0.3)
    alone = FireMap(GRID)
    observe(alone, 30.0, {"c": views["c"]}, c=3.0)         # alone, it decides
    assert np.median(alone.front_enu_m(30.0)[:, 0]) == pytest.approx(8.0 + SPEED * 30.0, abs=0.3)


def test_the_edge_of_a_view_is_not_a_front():
    fire_map = FireMap(GRID)
    observe(fire_map, 60.0, {"a": nadir_view(14.0, 40)})   # the burnt area runs out of the view at 14 m
    front = fire_map.front_enu_m(60.0)
    assert len(front) and (front[:, 0] > 15.0).all()
    assert len(fire_map.rate_of_spread(60.0, 40.0)) == 0          # nothing in view had burnt 40 s before


def test_no_rate_of_spread_across_ground_nobody_saw():
    fire_map = FireMap(GRID)
    observe(fire_map, 60.0, {"a": nadir_view(14.0, 40), "b": nadir_view(0, 6)})   # 6-14 m never seen
    assert fire_map.burnt(20.0)[:, :int(6 / GRID.resolution_m)].any()           # b saw the start burn
    assert len(fire_map.rate_of_spread(60.0, 40.0)) == 0     # the fire may have come from the gap unseen


def test_a_streak_thinner_than_a_metre_is_not_burnt_ground():
    fire_map = FireMap(GRID)
    H, shape = nadir_view(0, 40)
    mask = np.zeros(shape, bool)
    mask[100:300, 100:104] = True                          # 0.4 m wide, 20 m long
    mask[100:140, 250:290] = True                          # 4 m square
    fire_map.add(mask, H, 1.0, source="a", infrared=True)
    burnt = fire_map.burnt(1.0)
    area_m2 = burnt.sum() * GRID.resolution_m ** 2
    assert area_m2 == pytest.approx(16.0, rel=0.15)


def test_embers_hot_in_infrared_do_not_widen_the_fire_base():
    fire_map = FireMap(GRID)
    H, shape = nadir_view(0, 40)
    for t in np.arange(0.0, 60.01, 0.5):
        fire_map.add(burning(H, shape, t), H, t, source="visual")
        hot = burning(H, shape, t, lead_m=0.0) | burning(H, shape, t - BAND_S)        # the band and embers behind
        fire_map.add(hot, H, t, source="infrared", flaming=False, infrared=True)
    assert fire_map.base_width(60.0) == pytest.approx(SPEED * BAND_S, rel=0.15)


def test_a_source_that_looks_only_after_the_fire_passed_does_not_vote():
    fire_map = FireMap(GRID)
    a, late = nadir_view(0, 40), nadir_view(0, 40, 0.2)
    for t in np.arange(0.0, 40.01, 0.5):
        fire_map.add(burning(*a, t), a[0], t, source="a", infrared=True)
        if t >= 30:                  # arrives late: sees the band, and the ash behind it as no fire
            fire_map.add(burning(*late, t), late[0], t, source="late", infrared=True)
    burnt_east = GRID.to_ground(np.argwhere(fire_map.burnt(40.0)))[:, 0]
    assert burnt_east.min() < 1.5 and burnt_east.max() == pytest.approx(5.0 + SPEED * 40.0, abs=0.3)


def red_vehicle(H: np.ndarray, shape: tuple[int, int], centre_m=(30.0, 20.0), radius_m: float = 2.0) -> np.ndarray:
    """A fire-coloured disc on the ground (a red vehicle) in a nadir view: fire to the eye, cold to the heat."""
    east = H[0, 0] * np.arange(shape[1]) + H[0, 2]
    north = H[1, 1] * np.arange(shape[0]) + H[1, 2]
    return np.hypot(east[None, :] - centre_m[0], north[:, None] - centre_m[1]) <= radius_m


def test_fire_to_one_eye_is_not_the_front_and_two_eyes_agreeing_are():
    H, shape = nadir_view(0, 40)
    one = FireMap(GRID)
    for t in np.arange(0.0, 20.0, 0.5):
        one.add(red_vehicle(H, shape), H, t, source="karma")
    assert not one.burnt(20.0).any()                        # one visual view alone: unconfirmed
    two = FireMap(GRID)
    for t in np.arange(0.0, 20.0, 0.5):
        for uav in ("karma", "heron"):
            two.add(red_vehicle(H, shape), H, t, source=uav)
    assert two.burnt(20.0).sum() * GRID.resolution_m ** 2 == pytest.approx(np.pi * 4.0, rel=0.3)


@pytest.mark.parametrize("hot", [False, True])
def test_an_infrared_look_after_the_eyes_keeps_a_cold_thing_out_and_lets_a_hot_one_in(hot):
    H, shape = nadir_view(0, 40)
    fire_map = FireMap(GRID)
    disc = red_vehicle(H, shape)
    for t in np.arange(0.0, 20.0, 0.5):
        for uav in ("karma", "heron"):
            fire_map.add(disc, H, t, source=uav)
    assert fire_map.burnt(20.0).any()                       # two eyes agree: fire, until the heat says
    for t in np.arange(20.0, 25.0, 0.5):                    # marvin's infrared looks: cold, or fire-hot
        fire_map.add(disc if hot else np.zeros(shape, bool), H, t, source="marvin", flaming=False, infrared=True)
    for t in np.arange(25.0, 40.0, 0.5):                    # the eyes go on seeing red
        for uav in ("karma", "heron"):
            fire_map.add(disc, H, t, source=uav)
    assert fire_map.burnt(40.0).any() == hot
    assert fire_map.vetoed.any() != hot


def test_ground_seen_cold_before_the_fire_came_is_no_evidence_against_it():
    H, shape = nadir_view(0, 40)
    fire_map = FireMap(GRID)
    for t in np.arange(0.0, 10.0, 0.5):                     # the infrared saw the ground cold first ...
        fire_map.add(np.zeros(shape, bool), H, t, source="marvin", flaming=False, infrared=True)
    for t in np.arange(10.0, 20.0, 0.5):                    # ... then the fire arrived, seen by two eyes
        for uav in ("karma", "heron"):
            fire_map.add(red_vehicle(H, shape), H, t, source=uav)
    assert fire_map.burnt(20.0).any() and not fire_map.vetoed.any()


@pytest.mark.parametrize("hot", [False, True])
def test_what_one_eye_sees_is_withheld_as_unconfirmed_until_an_infrared_look_decides(hot):
    H, shape = nadir_view(0, 40)
    fire_map = FireMap(GRID)
    disc = red_vehicle(H, shape)
    for t in np.arange(0.0, 10.0, 0.5):                     # a visual-only UAV, no infrared in view
        fire_map.add(disc, H, t, source="karma")
    (region,) = fire_map.withheld(10.0)
    assert not fire_map.burnt(10.0).any()
    assert region.status == "unconfirmed" and "1 UAV (2 needed)" in region.reason
    assert region.area_m2 == pytest.approx(np.pi * 4.0, rel=0.3)
    assert np.allclose(region.ring_enu_m.mean(axis=0), (30.0, 20.0), atol=0.5)
    for t in np.arange(10.0, 15.0, 0.5):                    # then an infrared camera looks
        fire_map.add(disc if hot else np.zeros(shape, bool), H, t, source="marvin", flaming=False, infrared=True)
    for t in np.arange(15.0, 25.0, 0.5):
        fire_map.add(disc, H, t, source="karma")
    burnt_m2 = fire_map.burnt(25.0).sum() * GRID.resolution_m ** 2
    statuses = [(r.status, "saw it cold" in r.reason) for r in fire_map.withheld(25.0)]
    if hot:
        assert burnt_m2 == pytest.approx(np.pi * 4.0, rel=0.3) and statuses == []
    else:
        assert burnt_m2 == 0 and statuses == [("rejected", True)]


def test_a_rejected_alarm_stays_out_until_dacle_reopens_it_or_infrared_sees_it_hot():
    H, shape = nadir_view(0, 40)
    fire_map = FireMap(GRID)
    disc = red_vehicle(H, shape)

    def eyes(t0: float, t1: float) -> None:
        for t in np.arange(t0, t1, 0.5):
            for uav in ("karma", "heron"):
                fire_map.add(disc, H, t, source=uav)
    eyes(0.0, 10.0)
    area = fire_map.burnt(10.0).sum()
    assert area > 0                                          # two eyes agree, no infrared: fire
    square = np.array([[28.5, 18.5], [31.5, 18.5], [31.5, 21.5], [28.5, 21.5]])
    fire_map.rule_out("a1", square, 10.0, "not fire-hot", margin_m=1.0)
    eyes(10.0, 20.0)
    assert not fire_map.burnt(20.0).any()
    (region,) = fire_map.withheld(20.0)
    assert (region.status, region.alarm_id, region.reason) == ("rejected", "a1", "DACLE rejected alarm a1: not fire-hot")
    fire_map.rule_in("a1")                                   # DACLE re-opened it
    assert fire_map.burnt(20.0).sum() == area and fire_map.withheld(20.0) == []
    fire_map.rule_out("a1", square, 20.0, "not fire-hot", margin_m=1.0)
    assert not fire_map.burnt(20.0).any()
    fire_map.add(disc, H, 21.0, source="marvin", flaming=False, infrared=True)    # stronger evidence: heat
    assert fire_map.burnt(21.0).sum() == area
