"""Frames paired with their stabiliser motions, whichever arrives first."""

from collections import Counter

from service_layer.pairing import FramePairing, process_each
from bbcs import messages as m, testing


def motion(seq: int, camera: str = "visual") -> m.FrameMotion:
    return m.FrameMotion(stamp_ns=seq, uav="karma", camera=camera, seq=seq, ref_seq=0)


def drained(pairing: FramePairing) -> list[tuple[int, int | None]]:
    pairing.close()
    out = []
    while (pair := pairing.pairs.pop(timeout=0)) is not None:
        out.append((pair[0].seq, None if pair[1] is None else pair[1].seq))
    return out


def test_a_motion_meets_its_frame_in_either_order():
    pairing = FramePairing(Counter())
    pairing.frame(testing.frame(seq=1))
    pairing.result(motion(1))                      # the usual order
    pairing.result(motion(2))                      # the stabiliser was quicker than the frame's delivery
    pairing.frame(testing.frame(seq=2))
    pairing.frame(testing.frame(seq=3, camera="infrared"))
    pairing.result(motion(3))                      # another camera's seq 3: not a pair
    assert drained(pairing) == [(1, 1), (2, 2)]


def test_a_motion_whose_frame_never_comes_goes_on_alone_and_old_frames_are_dropped():
    pairing = FramePairing(Counter(), kept=2)
    for seq in range(5):
        pairing.result(motion(seq))                # no frames at all
    for seq in range(10, 15):
        pairing.frame(testing.frame(seq=seq))      # never a motion: only the last two are kept
    assert drained(pairing) == [(0, None), (1, None), (2, None)]
    assert sorted(pairing.frames[("karma", "visual")]) == [13, 14]


def test_pairs_arriving_faster_than_they_are_processed_are_dropped_and_counted():
    skipped = Counter()
    pairing = FramePairing(skipped, queued=2)
    for seq in range(4):
        pairing.frame(testing.frame(seq=seq))
        pairing.result(motion(seq))
    assert skipped["dropped: frames arrive faster than they are processed"] == 2
    seen = []
    pairing.close()
    process_each(pairing.pairs, lambda mo, fr: seen.append((mo.seq, fr.seq)) if mo.seq != 3 else 1 / 0,
                 skipped, "test")
    assert seen == [(2, 2)] and skipped["internal error (see the log)"] == 1   # a failing frame is counted
