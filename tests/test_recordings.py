"""What pidoc-record says of its topics, without a graph or a bag (`online.recordings`)."""
import struct

from pidoc_ros.nodes.recorder.recordings import Recorded, Recordings, counts_text, header_stamp_ns

DT_NS = 10_000_000


def cdr_stamp(sec, nanosec, little=True):
    """A serialized message's first bytes: the encapsulation header, then a Header's stamp."""
    return (b"\x00\x01\x00\x00" if little else b"\x00\x00\x00\x00") + \
        struct.pack("<iI" if little else ">iI", sec, nanosec)


def stream(recordings, topic, stamps_ns, written=None):
    record = Recorded(topic, connection=None, stream=True)
    for stamp in stamps_ns:
        record.receive(cdr_stamp(*divmod(stamp, 1_000_000_000)))
    record.written = len(stamps_ns) if written is None else written
    recordings.recorded[topic] = record
    return record


def test_a_header_stamp_is_read_in_either_byte_order():
    assert header_stamp_ns(cdr_stamp(3, 250)) == 3_000_000_250
    assert header_stamp_ns(cdr_stamp(3, 250, little=False)) == 3_000_000_250


def test_counts_in_the_recorders_words():
    assert counts_text({"/vdp/charge": 1000, "/clock": 3}) == \
        "1003 messages: /vdp/charge 1000, /clock 3"
    assert counts_text({}) == "0 messages"


def test_topics_wait_until_recorded_or_refused_in_the_order_wanted():
    recordings = Recordings(["/a", "/b", "/a", "/c"])
    assert recordings.wanted == ["/a", "/b", "/c"]
    stream(recordings, "/b", [0, DT_NS])
    recordings.refused["/c"] = "no definition"
    assert recordings.waiting() == ["/a"]


def test_every_message_written_is_ok_and_a_stream_that_missed_some_warns():
    recordings = Recordings(["/vdp/charge"])
    stream(recordings, "/vdp/charge", [k * DT_NS for k in range(5)])
    assert recordings.level(False) == ("OK", "recording")
    values = recordings.status_values("/tmp/bag")
    assert values == {"state": "recording", "bag": "/tmp/bag", "messages_received": 5,
                      "messages_written": 5, "messages_unwritten": 0, "last_write_failure": "",
                      "topics_waiting": "", "/vdp/charge": 5}
    stream(recordings, "/vdp/truth", [3 * DT_NS, 4 * DT_NS, 7 * DT_NS])
    assert recordings.status_values("b")["missed /vdp/truth"] == 5
    level, message = recordings.level(False)
    assert level == "WARN" and message.startswith("recording; never received: /vdp/truth: ")


def test_unwritten_messages_are_an_error_and_fail_the_last_line():
    recordings = Recordings(["/vdp/charge", "/gone"])
    stream(recordings, "/vdp/charge", [0, DT_NS, 2 * DT_NS], written=2)
    recordings.last_failure = "/vdp/charge: disk full"
    assert recordings.unwritten() == 1
    assert recordings.level(True) == ("ERROR", "recording; messages not written: "
                                               "/vdp/charge: disk full")
    recordings.state = "closed"
    assert recordings.last_line("bag") == ("ERROR", (
        "bag bag closed: 2 messages: /vdp/charge 2; 1 received messages NOT written "
        "(/vdp/charge: disk full); not recorded: /gone (no publisher)"))


def test_the_last_line_of_a_clean_recording_and_of_a_bag_not_closed():
    recordings = Recordings(["/vdp/charge"])
    stream(recordings, "/vdp/charge", [0, DT_NS])
    recordings.state = "closed"
    assert recordings.last_line("bag") == (
        "OK", "bag bag closed: 2 messages: /vdp/charge 2; every message received was written")
    recordings.state = "not closed"
    assert recordings.last_line("bag")[0] == "ERROR"
    recordings.refused["/x"] = "two types"
    assert recordings.level(False) == ("WARN", "not closed; 1 topics refused")
