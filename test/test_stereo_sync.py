import threading

import pytest

from sganvo_ros.vo.stereo_sync import LatestMailbox, StereoPairer

MS = 1_000_000


def test_pairs_equal_stamps_in_either_arrival_order():
    pairer = StereoPairer(tolerance_ns=2 * MS)
    assert pairer.add_left(100 * MS, "L0") is None
    pair = pairer.add_right(100 * MS, "R0")
    assert (pair.stamp_ns, pair.left, pair.right) == (100 * MS, "L0", "R0")
    assert pairer.add_right(200 * MS, "R1") is None
    pair = pairer.add_left(201 * MS, "L1")
    assert (pair.stamp_ns, pair.left, pair.right, pair.right_stamp_ns) == (
        201 * MS,
        "L1",
        "R1",
        200 * MS,
    )
    assert pairer.paired == 2 and pairer.pending() == 0


def test_stamps_beyond_tolerance_do_not_pair():
    pairer = StereoPairer(tolerance_ns=2 * MS)
    assert pairer.add_left(100 * MS, "L") is None
    assert pairer.add_right(103 * MS, "R") is None
    assert pairer.pending() == 2


def test_nearest_partner_wins_and_older_items_are_discarded():
    pairer = StereoPairer(tolerance_ns=10 * MS)
    pairer.add_left(100 * MS, "L100")  # its right never comes
    pairer.add_left(200 * MS, "L200")
    pairer.add_left(205 * MS, "L205")
    pair = pairer.add_right(204 * MS, "R204")
    assert pair.left == "L205"
    # nothing older than the pair can pair any more: L100 and L200 are gone
    assert pairer.pending() == 0
    assert pairer.unpaired == 2


def test_pending_queue_is_bounded():
    pairer = StereoPairer(tolerance_ns=0, max_pending=3)
    for i in range(5):
        pairer.add_left(i * 100 * MS, i)
    assert pairer.pending() == 3
    assert pairer.unpaired == 2
    pairer.reset()
    assert pairer.pending() == 0 and pairer.unpaired == 5


def test_invalid_arguments_are_rejected():
    with pytest.raises(ValueError, match="tolerance"):
        StereoPairer(tolerance_ns=-1)
    with pytest.raises(ValueError, match="max_pending"):
        StereoPairer(tolerance_ns=0, max_pending=0)


def test_mailbox_keeps_the_latest_and_counts_drops():
    box: LatestMailbox[int] = LatestMailbox()
    assert box.put(1) is False
    assert box.put(2) is True
    assert box.put(3) is True
    assert box.get(timeout=0) == 3
    assert box.get(timeout=0) is None
    assert box.dropped == 2


def test_a_larger_mailbox_hands_out_the_oldest_and_pushes_it_out_when_full():
    box: LatestMailbox[int] = LatestMailbox(capacity=2)
    assert box.put(1) is False and box.put(2) is False
    assert box.put(3) is True  # 1 is pushed out, never taken
    assert [box.get(timeout=0), box.get(timeout=0), box.get(timeout=0)] == [2, 3, None]
    assert box.dropped == 1
    with pytest.raises(ValueError, match="capacity"):
        LatestMailbox(capacity=0)


def test_mailbox_wakes_a_blocked_reader():
    box: LatestMailbox[str] = LatestMailbox()
    received = []
    reader = threading.Thread(target=lambda: received.append(box.get(timeout=10)))
    reader.start()
    box.put("frame")
    reader.join(timeout=10)
    assert received == ["frame"]

    closed = []
    reader = threading.Thread(target=lambda: closed.append(box.get(timeout=10)))
    reader.start()
    box.close()
    reader.join(timeout=10)
    assert closed == [None] and box.closed
