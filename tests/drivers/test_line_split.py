"""drivers.base.LineParser splits lines with bytes methods: the same lines, in the same order,
as the byte-at-a-time scan it replaced, however the stream is cut into reads."""

from __future__ import annotations

import random

from drivers.base import LineParser


class Recorder(LineParser):
    def __init__(self) -> None:
        super().__init__(max_buffer=1 << 20)
        self.lines: list[bytes] = []

    def _parse_line(self, line, t):
        self.lines.append(line)
        return [], 0


def scan(stream: bytes) -> tuple[list[bytes], bytes]:
    """The reference: a line ends at LF or CR, empty lines are skipped, the tail waits."""
    lines, start = [], 0
    for i, c in enumerate(stream):
        if c in (0x0A, 0x0D):
            if stream[start:i]:
                lines.append(stream[start:i])
            start = i + 1
    return lines, stream[start:]


def test_lines_and_tail_match_the_byte_scan_for_any_cut_of_the_stream():
    rng = random.Random(3)
    alphabet = b"ab{}:,\r\n\r\n"
    for _ in range(300):
        stream = bytes(rng.choice(alphabet) for _ in range(rng.randrange(0, 200)))
        p = Recorder()
        i = 0
        while i < len(stream):
            n = rng.randrange(1, 40)
            p.feed(stream[i : i + n], 0.0)
            i += n
        lines, tail = scan(stream)
        assert p.lines == lines
        assert bytes(p._buf) == (tail if len(tail) <= p.max_line else b"")
        assert p.stats.frames_ok == len(lines)


def test_a_long_partial_line_is_still_discarded_and_counted():
    p = Recorder()
    p.feed(b"x" * (p.max_line + 1), 0.0)
    assert p.lines == [] and len(p._buf) == 0 and p.stats.frames_bad == 1
    p.feed(b"ok\r\n", 0.0)
    assert p.lines == [b"ok"]
