"""Frames paired with the results they wait for (a motion, a geo-reference, both), whichever arrives first."""

from collections import Counter

import numpy as np
import pytest

from bbcs import messages as m, testing
from service_layer.pairing import FramePairing


def motion(seq: int, camera: str = "visual") -> m.FrameMotion:
    return m.FrameMotion(stamp_ns=seq, uav="karma", camera=camera, seq=seq, ref_seq=0)


def georef(seq: int) -> m.GeoReference:
    return m.GeoReference(stamp_ns=seq, uav="karma", camera="visual", seq=seq, H_ground_from_image=np.eye(3),
                          h_cov=np.eye(9))


def collecting(kinds=("motion",), **options) -> tuple[FramePairing, list]:
    pairs = []

    def on_pair(results, frame):
        seqs = tuple(r and r.seq for r in results) if isinstance(results, tuple) else results.seq
        pairs.append((seqs, None if frame is None else frame.seq))
    return FramePairing(Counter(), kinds, on_pair=on_pair, **options), pairs


def test_a_motion_meets_its_frame_in_either_order():
    pairing, pairs = collecting()
    pairing.frame(testing.frame(seq=1))
    pairing.result(motion(1))                      # the usual order
    pairing.result(motion(2))                      # the stabiliser was quicker than the frame's delivery
    pairing.frame(testing.frame(seq=2))
    pairing.frame(testing.frame(seq=3, camera="infrared"))
    pairing.result(motion(3))                      # another camera's seq 3: not a pair
    assert pairs == [(1, 1), (2, 2)]


def test_a_motion_whose_frame_never_comes_goes_on_alone_and_old_frames_are_dropped_and_counted():
    pairing, pairs = collecting(kept=2)
    for seq in range(5):
        pairing.result(motion(seq))                # no frames at all
    for seq in range(10, 15):
        pairing.frame(testing.frame(seq=seq))      # never a motion: only the last two are kept
    assert pairs == [(seq, None) for seq in range(5)]        # pushed out by newer ones, each goes on alone
    assert sorted(pairing.waiting[("karma", "visual")]) == [13, 14]
    assert pairing.skipped["dropped: its motion never came"] == 3                      # frames 10, 11, 12


def test_a_frame_that_waits_for_two_results_goes_on_with_both_in_order():
    pairing, pairs = collecting(("motion", "georef"))
    pairing.frame(testing.frame(seq=1))
    pairing.result(motion(1))
    assert pairs == []                             # its geo-reference not yet
    pairing.result(georef(1))
    pairing.result(georef(2))                      # any order
    pairing.frame(testing.frame(seq=2))
    pairing.result(motion(2))
    assert pairs == [((1, 1), 1), ((2, 2), 2)]


def test_only_the_results_a_pairing_waits_for_are_taken():
    with pytest.raises(ValueError, match="not \\['tracks'\\]"):
        collecting(("motion", "tracks"))
    pairing, _ = collecting(("georef",))
    assert pairing.kind_of(georef(1)) == "georef" and pairing.kind_of(motion(1)) is None


def test_an_optional_result_is_waited_for_until_the_next_frame_has_the_others():
    pairing, pairs = collecting(("motion", "georef"), optional=("georef",))
    pairing.frame(testing.frame(seq=1))
    pairing.result(motion(1))
    pairing.result(georef(1))                      # it came: the frame goes on with it
    pairing.frame(testing.frame(seq=2))
    pairing.result(motion(2))                      # no geo-reference (yet)
    assert pairs == [((1, 1), 1)]
    pairing.frame(testing.frame(seq=3))
    pairing.result(motion(3))                      # the next frame has its motion: 2 goes on without
    pairing.result(georef(3))
    assert pairs == [((1, 1), 1), ((2, None), 2), ((3, 3), 3)]
