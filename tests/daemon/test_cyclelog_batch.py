"""The cycle log buffers rows and writes them in batches: nothing is lost on close, even when
the flush interval is far off, and a full buffer drops (and counts) instead of blocking."""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from autopilot.daemon.cyclelog import COLUMNS, CycleLog, csv_line


def _rows_on_disk(log: CycleLog) -> list[list[str]]:
    out: list[list[str]] = []
    for f in log.files:
        with f.open() as fh:
            out += list(csv.reader(fh))[1:]
    return out


def test_close_writes_every_buffered_row_without_waiting_for_the_interval(tmp_path):
    log = CycleLog(tmp_path, flush_interval=1.0)
    log.start()
    row = [0.0] * len(COLUMNS)
    for i in range(250):
        row[0] = float(i)
        log.write(tuple(row))
    writer = log._thread
    assert writer is not None
    log.close(timeout=30.0)
    assert not writer.is_alive()
    rows = _rows_on_disk(log)
    assert [float(r[0]) for r in rows] == [float(i) for i in range(250)]  # all, in order
    assert log.rows == 250 and log.dropped == 0


def test_a_full_buffer_drops_the_newest_rows_and_counts_them(tmp_path):
    log = CycleLog(tmp_path, maxsize=5)  # not started: nobody drains
    for i in range(8):
        log.write((float(i),))
    assert log.dropped == 3
    assert [float(line.split(",")[0]) for line in log.q] == [0.0, 1.0, 2.0, 3.0, 4.0]


def _old_line(row) -> str:
    """What the writer thread used to write for a row: csv.writer over ``.6g`` floats."""
    buf = io.StringIO()
    csv.writer(buf).writerow([f"{x:.6g}" if isinstance(x, float) else x for x in row])
    return buf.getvalue()


def test_a_line_is_what_csv_writer_wrote_for_the_row():
    rows = [
        (0.1, 3, 1, "", 1e-9, -2.5e12, math.nan, math.inf, np.float64(0.3333333333), np.int64(7), True, None),
        (12.0, 0, 0, "pressure_stale|dvl_lost", 123456.789, 0.0, -0.0),
        ("a,b", 'say "hi"', "two\nlines", "cr\r", 1.5),
        tuple(np.linspace(-1e6, 1e-7, 40)) + (np.float64(math.nan), -np.float64(math.inf), 2**40, np.float32(0.1)),
    ]
    for row in rows:
        assert csv_line(row) == _old_line(row)
    assert next(csv.reader([csv_line(rows[2])])) == ["a,b", 'say "hi"', "two\nlines", "cr\r", "1.5"]


def test_the_writer_thread_formats_no_number(tmp_path, monkeypatch):
    """The rows are formatted in write(), on the loop's side: the writer only joins lines, so it
    holds the GIL for microseconds, not the milliseconds a second of rows takes to format (those
    held the loop past its deadline in the soak)."""
    log = CycleLog(tmp_path, flush_interval=0.05)
    for i in range(100):
        log.write((float(i), 0.5, 2))
    formatted = []
    monkeypatch.setattr("autopilot.daemon.cyclelog._field", lambda x: formatted.append(x) or str(x))
    log.start()
    log.close(timeout=30.0)
    assert formatted == []  # neither a row nor the header (formatted once, at import)
    assert [float(r[0]) for r in _rows_on_disk(log)] == [float(i) for i in range(100)]
