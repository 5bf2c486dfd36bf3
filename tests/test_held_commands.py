"""The commands a controller holds while its readers cannot take them: in order, bounded,
sent as soon as they can be."""
from pidoc_ros.nodes.controller.held_commands import HeldCommands


class Readers:
    """What publishing does: each command sent is kept, while `taking`."""

    def __init__(self, taking: bool = True):
        self.taking, self.got = taking, []

    def send(self, command: bytes) -> bool:
        if self.taking:
            self.got.append(command)
        return self.taking


def test_a_command_goes_at_once_while_the_readers_take_it():
    readers, held = Readers(), HeldCommands(limit=5)
    assert held.send(b"1", True, readers.send)
    assert readers.got == [b"1"] and (len(held), held.held, held.dropped) == (0, 0, 0)


def test_commands_are_held_until_the_readers_match_then_sent_in_order():
    readers, held = Readers(), HeldCommands(limit=5)
    assert not held.send(b"1", False, readers.send) and not held.send(b"2", False, readers.send)
    assert readers.got == [] and len(held) == 2
    assert not held.retry(readers.send)
    assert readers.got == [b"1", b"2"] and held.held == 2


def test_one_held_back_by_a_full_queue_keeps_those_after_it_behind_it():
    readers, held = Readers(taking=False), HeldCommands(limit=5)
    assert not held.send(b"1", True, readers.send)
    readers.taking = True
    assert not held.send(b"2", True, readers.send)      # not before 1, though it could go
    assert readers.got == []
    assert not held.retry(readers.send) and readers.got == [b"1", b"2"]


def test_a_retry_stops_at_the_first_command_that_does_not_go():
    readers, held = Readers(), HeldCommands(limit=5)
    for command in (b"1", b"2", b"3"):
        held.send(command, False, readers.send)

    def two(command: bytes) -> bool:
        return len(readers.got) < 2 and readers.send(command)

    assert held.retry(two) and readers.got == [b"1", b"2"] and len(held) == 1


def test_past_the_limit_the_oldest_is_dropped_and_counted():
    readers, held = Readers(), HeldCommands(limit=2)
    for command in (b"1", b"2", b"3"):
        held.send(command, False, readers.send)
    assert (len(held), held.held, held.dropped) == (2, 3, 1)
    held.retry(readers.send)
    assert readers.got == [b"2", b"3"]
