"""The bounded output queue: whole-line eviction, protected partial head, hard bound."""

from __future__ import annotations

import pytest

from usmdrive.transport import OutputQueue


def _drain(queue: OutputQueue) -> bytes:
    out = queue.peek(len(queue))
    queue.consume(len(out))
    return out


def test_queue_under_limit_keeps_everything_in_order() -> None:
    queue = OutputQueue(100)
    queue.push(b"one\ntw")
    queue.push(b"o\nthree\n")
    assert len(queue) == 14
    assert _drain(queue) == b"one\ntwo\nthree\n"
    assert queue.dropped_lines == 0
    assert not queue


def test_oldest_whole_lines_are_dropped_past_the_limit() -> None:
    queue = OutputQueue(10)
    queue.push(b"aaaa\nbbbb\ncccc\n")  # 15 bytes: the oldest line must go
    assert queue.dropped_lines == 1
    assert _drain(queue) == b"bbbb\ncccc\n"


def test_partially_written_line_is_finished_and_the_next_one_dropped() -> None:
    queue = OutputQueue(10)
    queue.push(b"aaaa\n")
    queue.consume(2)  # "aa" is on the wire already
    queue.push(b"bbbb\ncccc\n")  # 3 + 10 unsent bytes
    assert queue.dropped_lines == 1
    assert _drain(queue) == b"aa\ncccc\n"


def test_evicted_unterminated_line_swallows_its_continuation() -> None:
    queue = OutputQueue(6)
    queue.push(b"ab\n")
    queue.push(b"cdefgh")  # 9 bytes: "ab\n" goes, still 6
    assert queue.dropped_lines == 1
    queue.push(b"ijk")  # the open line itself must go now
    assert queue.dropped_lines == 2
    queue.push(b"lm\nok\n")  # the rest of that line is swallowed
    assert _drain(queue) == b"ok\n"


def test_single_line_larger_than_limit_is_cut_so_the_bound_holds() -> None:
    queue = OutputQueue(8)
    queue.push(b"0123")
    queue.consume(4)  # open line started on the wire
    queue.push(b"456789abcdef")
    assert len(queue) <= 8
    assert queue.dropped_lines == 1


def test_fully_written_open_line_is_still_protected() -> None:
    queue = OutputQueue(5)
    queue.push(b"ab")
    queue.consume(2)
    queue.push(b"c\ndefg\n")  # "c\n" finishes the line already on the wire
    assert _drain(queue) == b"c\n"
    assert queue.dropped_lines == 1


def test_consuming_more_than_queued_is_refused() -> None:
    queue = OutputQueue(10)
    queue.push(b"ab\n")
    with pytest.raises(ValueError, match="more bytes"):
        queue.consume(4)


@pytest.mark.parametrize("limit", [1, 7, 64])
def test_bound_holds_for_any_push_pattern(limit: int) -> None:
    queue = OutputQueue(limit)
    pushed = 0
    for i in range(500):
        chunk = (b"x" * (i % 13)) + (b"\n" if i % 3 else b"")
        queue.push(chunk)
        pushed += len(chunk)
        assert len(queue) <= limit
        if i % 7 == 0:
            queue.consume(min(len(queue), 3))
    assert queue.dropped_lines > 0


def test_a_protocol_ending_replies_in_cr_or_bel_is_framed_by_them() -> None:
    # SLCAN: a frame or reply ends in CR, a refusal is a lone BEL; no LF ever comes.
    queue = OutputQueue(12, b"\r\a")
    queue.push(b"t1002AB00\r")
    queue.push(b"\a")
    queue.push(b"z\r")  # 13 bytes: the oldest reply, and only it, goes
    assert queue.dropped_lines == 1
    assert _drain(queue) == b"\az\r"


def test_clearing_after_whole_replies_keeps_the_next_ones() -> None:
    # The queue of a host that left: with CR-ended replies and an LF-framed queue, the
    # queue waited for an LF that never came and swallowed every later reply.
    queue = OutputQueue(100, b"\r\a")
    queue.push(b"V1001\r")
    assert queue.clear() == 6
    queue.push(b"V1001\r")
    assert _drain(queue) == b"V1001\r"


def test_clearing_in_the_middle_of_a_reply_drops_its_rest() -> None:
    queue = OutputQueue(100, b"\r\a")
    queue.push(b"t100")
    queue.clear()
    queue.push(b"2AB00\rz\r")  # the rest of the cut frame, then a whole reply
    assert _drain(queue) == b"z\r"


def test_no_terminator_is_refused() -> None:
    with pytest.raises(ValueError, match="terminator"):
        OutputQueue(10, b"")
