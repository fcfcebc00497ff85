"""DACLE's rule on made-up observations: what confirms an alarm, what rejects it, how views fuse, who is
asked to look."""

import numpy as np
import pytest

from bbcs import messages as m
from geometry.geodesy import LocalFrame
from ground_segment.core.alarms import AlarmBook, DacleParams, information_fusion
from geometry.camera import CameraModel, GimbalLimits
from ground_segment.core.second_look import CameraState

T0 = 10**12
SIZE = (400, 400)
H_PLOT = np.array([[0.25, 0, 0], [0, -0.25, 100.0], [0, 0, 1]])        # nadir over the 100 m plot
CHANNEL = {"visual": m.Channel.VISUAL, "ir": m.Channel.IR}


def region(east, north, sigma=1.0, peak=None, half_m=1.0):
    square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * half_m + [east, north]
    return m.FireRegion(centre_px=(east * 4, (100 - north) * 4), area_px=64, enu_m=(east, north, 0.0),
                        cov_m2=np.eye(2) * sigma ** 2, outline_enu_m=square, radius_m=half_m * np.sqrt(2), peak_k=peak)


def observation(uav, camera, t, regions=(), seq=0, H=H_PLOT):
    return m.FireObservation(stamp_ns=T0 + int(t * 1e9), uav=uav, camera=camera, seq=seq, channel=CHANNEL[camera],
                             threshold=0.0, fire_area_px=64 * len(regions), regions=list(regions),
                             H_ground_from_image=H)


def feed(book, looks, infrared_can_look=True):
    """looks: (t, uav, camera, regions)."""
    for seq, (t, uav, camera, regions) in enumerate(looks):
        book.add(observation(uav, camera, t, regions, seq), SIZE, lambda place: infrared_can_look)
    return book


def only(book):
    alarm, = book.alarms.values()
    return alarm


def test_two_uavs_and_fire_hot_infrared_confirm_and_the_views_fuse():
    book = feed(AlarmBook(), [(0.0, "karma", "visual", [region(52, 50, sigma=2.0)]),
                              (0.2, "heron", "visual", [region(49, 51, sigma=1.0)]),
                              (0.5, "karma", "visual", [region(51, 50, sigma=2.0)]),
                              (0.7, "heron", "visual", [region(49, 50, sigma=1.0)])])
    alarm = only(book)
    assert alarm.state is m.AlarmState.CONFIRMING and "waiting for infrared" in alarm.reason
    feed(book, [(0.8, "marvin", "ir", [region(50, 50, sigma=1.0, peak=1150.0)]),
                (1.0, "marvin", "ir", [region(50, 51, sigma=1.0, peak=1100.0)])])
    assert alarm.state is m.AlarmState.CONFIRMED and alarm.confirmed_ns == T0 + 10**9
    assert "heron and karma and marvin" in alarm.reason and "marvin/ir" in alarm.reason
    karma, heron, marvin = (np.array([51.5, 50.0]), 4.0), (np.array([49.0, 50.5]), 1.0), (np.array([50.0, 50.5]), 1.0)
    expected, P = information_fusion([(x, np.eye(2) * v) for x, v in (karma, heron, marvin)])
    assert alarm.position_m == pytest.approx(expected) and alarm.cov_m2 == pytest.approx(P)
    assert P[0, 0] == pytest.approx(1 / (1 / 4 + 1 + 1))                  # smaller than any single UAV's
    message = alarm.to_message(LocalFrame(40.1, -8.2, 800.0))
    assert message.state == "confirmed" and message.uavs == ["heron", "karma", "marvin"]
    assert {(e.uav, e.camera): (e.looks, e.fire_looks) for e in message.evidence} == {
        ("karma", "visual"): (2, 2), ("heron", "visual"): (2, 2), ("marvin", "ir"): (2, 2)}
    assert message.frames[-1] == "marvin/ir/1" and len(message.outline_lonlat_deg) >= 4


def test_information_fusion_weighs_by_the_inverse_covariances():
    x, P = information_fusion([(np.array([0.0, 0.0]), np.diag([1.0, 4.0])), (np.array([3.0, 3.0]), np.diag([2.0, 4.0]))])
    assert x == pytest.approx([1.0, 1.5]) and P == pytest.approx(np.diag([2 / 3, 2.0]))


def test_infrared_that_finds_it_not_fire_hot_rejects_it():
    book = feed(AlarmBook(), [(0.0, "marvin", "ir", [region(70, 45, peak=345.0)]),
                              (0.2, "marvin", "ir", [region(70, 45, peak=346.0)])])
    alarm = only(book)
    assert alarm.state is m.AlarmState.REJECTED and "at most 346 K" in alarm.reason


def test_infrared_that_looks_and_sees_nothing_rejects_what_two_visual_cameras_saw():
    glint = [region(80, 80)]
    book = feed(AlarmBook(), [(0.0, "karma", "visual", glint), (0.1, "heron", "visual", glint),
                              (0.5, "karma", "visual", glint), (0.6, "heron", "visual", glint)])
    assert only(book).state is m.AlarmState.CONFIRMING
    feed(book, [(0.8, "marvin", "ir", []), (1.0, "marvin", "ir", [])])       # the place in view, nothing hot
    alarm = only(book)
    assert alarm.state is m.AlarmState.REJECTED and "nothing warmer" in alarm.reason
    assert alarm.evidence[("marvin", "ir")].looks[-1].fire is False


def test_without_an_infrared_camera_that_can_look_two_uavs_visual_confirm():
    fire = [region(30, 30)]
    book = feed(AlarmBook(), [(0.0, "karma", "visual", fire), (0.1, "heron", "visual", fire),
                              (0.5, "karma", "visual", fire), (0.6, "heron", "visual", fire)], infrared_can_look=False)
    alarm = only(book)
    assert alarm.state is m.AlarmState.CONFIRMED and "no infrared camera can look" in alarm.reason


def test_an_alarm_not_confirmed_in_time_is_rejected_and_comes_back_only_on_infrared_fire():
    params = DacleParams(give_up_s=20.0)
    book = feed(AlarmBook(params), [(0.0, "karma", "visual", [region(30, 30)])])
    elsewhere = [(t, "heron", "visual", [region(90, 90)]) for t in np.arange(1.0, 22.0, 1.0)]
    feed(book, elsewhere)
    first = book.alarms[f"karma-visual-{T0 // 10**6}-0"]
    assert first.state is m.AlarmState.REJECTED and "not confirmed within 20 s" in first.reason
    # the fire reaches the place later: infrared sees it fire-hot, and two UAVs see it
    feed(book, [(30.0, "marvin", "ir", [region(30, 30, peak=900.0)]), (30.2, "marvin", "ir", [region(30, 30, peak=950.0)])])
    assert first.state is m.AlarmState.CONFIRMING and "now sees fire-hot" in first.reason
    feed(book, [(30.5, "karma", "visual", [region(30, 30)]), (31.0, "karma", "visual", [region(30, 30)])])
    assert first.state is m.AlarmState.CONFIRMED


def test_a_rejected_alarm_nobody_looks_at_any_more_is_let_go():
    book = feed(AlarmBook(DacleParams(retire_after_s=100.0)), [(0.0, "marvin", "ir", [region(70, 45, peak=345.0)]),
                                                               (0.2, "marvin", "ir", [region(70, 45, peak=345.0)])])
    far = np.array([[0.01, 0, 500.0], [0, -0.01, 500.0], [0, 0, 1]])        # looking elsewhere
    feed(book, [(t, "karma", "visual", []) for t in (50.0, 99.0)])
    assert len(book.alarms) == 1                                            # karma still looks at it
    book.add(observation("karma", "visual", 150.0, H=far), SIZE)
    assert len(book.alarms) == 1
    book.add(observation("karma", "visual", 301.0, H=far), SIZE)
    assert not book.alarms and book.retired == 1


def test_regions_join_an_alarm_by_their_outlines_so_a_long_fire_is_one_alarm():
    line = m.FireRegion(centre_px=(4, 200), area_px=800, enu_m=(1.0, 50.0, 0.0), cov_m2=np.eye(2),
                        outline_enu_m=np.array([[0, 5], [2, 5], [2, 95], [0, 95]], float), radius_m=45.0)
    book = feed(AlarmBook(), [(0.0, "karma", "visual", [line]),
                              (0.5, "heron", "visual", [region(1.5, 88.0)]),          # the line's north end
                              (0.6, "heron", "visual", [region(30.0, 45.0)])])        # 28 m east of it
    assert len(book.alarms) == 2
    line_alarm = book.alarms[f"karma-visual-{T0 // 10**6}-0"]
    assert [look.fire for look in line_alarm.evidence[("heron", "visual")].looks] == [True]
    beside, = (a for a in book.alarms.values() if a is not line_alarm)
    assert beside.position_m == pytest.approx([30.0, 45.0]) and list(beside.evidence) == [("heron", "visual")]
    assert line_alarm.radius_m > 40


def test_a_region_placed_too_unsurely_raises_nothing():
    book = feed(AlarmBook(), [(0.0, "heron", "visual", [region(450, 120, sigma=30.0)])])
    assert not book.alarms and book.unplaced == 1


def cameras(marvin_view=None):
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])

    def state(uav, camera, channel, position, view=None):
        gimbal = GimbalLimits((-170.0, 170.0), (-90.0, 0.0))
        return CameraState(CameraModel(K, 640, 480, gimbal=gimbal, uav=uav, camera=camera, channel=channel),
                           np.asarray(position, float), 0.0, view)
    return [state("karma", "visual", "visual", (50, -110, 160), H_PLOT), state("heron", "visual", "visual", (140, 50, 40)),
            state("marvin", "visual", "visual", (50, -20, 45)), state("marvin", "ir", "ir", (50, -20, 45), marvin_view)]


def test_the_infrared_camera_is_asked_for_a_look_once_and_not_when_it_already_looks():
    book = feed(AlarmBook(), [(0.0, "karma", "visual", [region(20, 60)])])
    asked = book.requests(T0, cameras())
    assert [(r.camera.name, r.target_enu_m) for r in asked] == [("marvin/ir", (20.0, 60.0, 0.0))]
    alarm = only(book)
    assert alarm.asked == ["marvin/ir"] and alarm.state is m.AlarmState.CONFIRMING
    assert book.requests(T0 + 10**9, cameras()) == []                 # busy with this look for its dwell
    feed(book, [(0.5, "karma", "visual", [region(80, 20)])])           # a second alarm while it is busy
    assert book.requests(T0 + 2 * 10**9, cameras()) == []
    later = T0 + int((book.params.dwell_s + 3) * 1e9)
    assert [r.alarm_id for r in book.requests(later, cameras())] == [f"karma-visual-{T0 // 10**6 + 500}-0"]
    fresh = feed(AlarmBook(), [(0.0, "karma", "visual", [region(20, 60)])])
    assert fresh.requests(T0, cameras(marvin_view=H_PLOT)) == []       # already in its view: its looks will tell


def test_with_fire_hot_infrared_from_one_uav_the_best_placed_other_uav_is_asked():
    book = feed(AlarmBook(), [(0.0, "marvin", "ir", [region(50, 30, peak=1100.0)]),
                              (0.2, "marvin", "ir", [region(50, 30, peak=1100.0)])])
    states = [c for c in cameras() if c.uav != "karma"]                # karma's view holds the place: leave it out
    asked = book.requests(T0 + 3 * 10**8, states)
    assert [r.camera.name for r in asked] == ["heron/visual"]


def test_alarms_are_published_on_each_change_and_at_most_once_a_period_while_they_grow():
    book = feed(AlarmBook(), [(0.0, "karma", "visual", [region(20, 60)])])
    assert [a.alarm_id for a in book.due(T0)] == [f"karma-visual-{T0 // 10**6}-0"]
    feed(book, [(0.3, "karma", "visual", [region(20, 60)])])
    assert book.due(T0 + 3 * 10**8) == []                              # news, but within the period
    feed(book, [(1.2, "karma", "visual", [region(20, 60)])])
    assert len(book.due(T0 + 12 * 10**8)) == 1
    feed(book, [(1.3, "marvin", "ir", [region(20, 60, peak=320.0)]), (1.4, "marvin", "ir", [region(20, 60, peak=320.0)])])
    assert [a.state for a in book.due(T0 + 14 * 10**8)] == [m.AlarmState.REJECTED]      # a change: at once
