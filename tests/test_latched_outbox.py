"""The order in which trained windows go out on latched topics (`online.latched_outbox`)."""
import math

from pidoc_ros.nodes.trainer.latched_outbox import LatchedOutbox


def test_windows_wait_in_order_and_the_oldest_goes_past_the_limit():
    outbox = LatchedOutbox(limit=2)
    assert outbox.add("w0") is None and outbox.add("w1") is None
    assert outbox.add("w2") == "w0"
    assert (len(outbox), outbox.dropped) == (2, 1)
    assert outbox.next_due(True, 0.0).item == "w1"
    assert outbox.next_due(True, 0.1).item == "w2"
    assert outbox.next_due(True, 0.2) is None and not outbox
    assert (outbox.published, outbox.dropped, outbox.unacknowledged) == (2, 1, 0)


def test_the_first_window_goes_at_once():
    outbox = LatchedOutbox()
    assert outbox.published_at == -math.inf
    outbox.add("w0")
    due = outbox.next_due(False, 5.0)
    assert (due.item, due.over) == ("w0", None)
    assert outbox.published_at == 5.0


def test_the_next_waits_for_the_readers_then_goes_over_them_after_the_ack_wait():
    outbox = LatchedOutbox(ack_wait_s=10.0)
    outbox.add("w0")
    outbox.next_due(True, 100.0)
    outbox.add("w1")
    assert outbox.next_due(False, 109.9) is None
    assert len(outbox) == 1 and outbox.unacknowledged == 0
    due = outbox.next_due(False, 110.0)
    assert (due.item, due.over) == ("w1", "w0")
    assert (outbox.published, outbox.unacknowledged, outbox.published_at) == (2, 1, 110.0)


def test_acknowledged_the_next_goes_at_once():
    outbox = LatchedOutbox(ack_wait_s=10.0)
    outbox.add("w0")
    outbox.next_due(True, 100.0)
    outbox.add("w1")
    due = outbox.next_due(True, 100.01)
    assert (due.item, due.over) == ("w1", None) and outbox.unacknowledged == 0
