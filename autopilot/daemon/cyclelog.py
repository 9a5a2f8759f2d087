"""The per-cycle record, written as CSV by a background thread so the loop never waits on disk.

The loop calls :meth:`CycleLog.write` with a tuple of numbers. It turns the row into its CSV
line there and then (about 15 µs) and appends it to a bounded buffer that never blocks and wakes
no thread; a full buffer drops the row and counts it. The writer thread formats nothing: it holds
the GIL only to join lines, so it cannot keep the loop from its deadline. (Formatting a second's
rows in the thread held the GIL 4–25 ms a batch at 10× and was most of the soak's overruns.) The
thread wakes every ``flush_interval`` (≤ 1 s, so a power cut loses at most that), writes what
was buffered as one batch, flushes and fsyncs (one wakeup per interval, not one per row), and rotates
to a new file at ``rotate_bytes``, keeping ``keep`` files (:class:`~autopilot.daemon.rotation.Rotation`,
which the tlog shares). Files open in pandas and spreadsheets.

``late_ms`` is the true lateness of the cycle's start after its deadline (an 850 ms stall reads
850, not its remainder modulo the period); ``missed`` the deadlines that stall skipped (0 when on
time); ``overruns`` the running total of skipped deadlines. ``sigma_*`` the estimate's 1σ (m,
rad, m/s, rad/s); ``delay_*`` per sensor, s from its newest measurement to the instant the
cycle's force acts (the measured delay). ``widened`` 1 while the delay guard flies a widened
boundary layer, ``omega_*`` the ISMC law's Ω in use per axis (m/s, rad/s; SMC's is widened alike).
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from autopilot.daemon.rotation import Rotation

COLUMNS = (
    ["t", "mode", "armed", "failsafe"]
    + [f"eta_{a}" for a in ("x", "y", "z", "psi")]
    + [f"nu_{a}" for a in ("u", "v", "w", "r")]
    + [f"eta_r_{a}" for a in ("x", "y", "z", "psi")]
    + [f"s{i}" for i in range(1, 5)]
    + [f"F_{a}" for a in ("u", "v", "w", "r")]
    + [f"thrust{i}" for i in range(1, 9)]
    + ["saturated", "compute_ms", "late_ms", "overruns", "age_dvl", "age_gyro", "age_pressure", "missed"]
    + [f"sigma_{a}" for a in ("x", "y", "z", "psi")]
    + [f"sigma_{a}" for a in ("u", "v", "w", "r")]
    + ["delay_dvl", "delay_gyro", "delay_pressure"]
    + ["widened"]
    + [f"omega_{a}" for a in ("u", "v", "w", "r")]
    + [f"probe{i}" for i in range(1, 9)]  # N: the null-space probe inside thrust1..8 (demand = thrust − probe)
)

RETRY_S = 5.0  # s between attempts to open a new file after the disk failed
_QUOTE = frozenset(',"\r\n')
_FLOATS = frozenset((float, np.float64))


def csv_line(row) -> str:
    """One row as the line :func:`csv.writer` writes for it (floats as ``.6g``, ``\r\n`` end)."""
    # the floats (numpy's too) and ints, most of a row, without a call each (what _field gives them)
    return (
        ",".join([f"{x:.6g}" if type(x) in _FLOATS else str(x) if type(x) is int else _field(x) for x in row]) + "\r\n"
    )


def _field(x) -> str:
    if isinstance(x, float):  # numpy's float64 too
        return f"{x:.6g}"
    if x is None:
        return ""
    text = str(x)
    if _QUOTE.isdisjoint(text):
        return text
    return '"' + text.replace('"', '""') + '"'


HEADER = csv_line(COLUMNS)


class CycleLog:
    def __init__(
        self,
        directory: str | Path,
        rotate_bytes: int = 50_000_000,
        keep: int = 20,
        flush_interval: float = 1.0,
        prefix: str = "cycles",
        maxsize: int = 1000,
    ):
        self.dir = Path(directory)
        self.rotate_bytes = rotate_bytes
        self.keep = keep
        self.flush_interval = flush_interval
        self.prefix = prefix
        self.maxsize = maxsize
        self.q: deque = deque()  # CSV lines not yet written; append/popleft are atomic (one producer, one consumer)
        self.dropped = 0
        self.rows = 0
        self._errors = 0
        self.problem = ""  # why rows are being dropped (a failing disk), "" while they are written
        self.rotation = Rotation(self._name, rotate_bytes, keep)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def files(self) -> list[Path]:
        return self.rotation.files

    @property
    def errors(self) -> int:
        return self._errors + self.rotation.errors

    def start(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        self._thread = threading.Thread(target=self._run, name="cycle-log", daemon=True)
        self._thread.start()

    def write(self, row) -> None:
        """Queue one row (a sequence matching :data:`COLUMNS`) as its CSV line; never blocks."""
        if len(self.q) >= self.maxsize:
            self.dropped += 1
        else:
            self.q.append(csv_line(row))

    def close(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    # -- writer thread -----------------------------------------------------------------------
    def _name(self, n: int) -> Path:
        return self.dir / f"{self.prefix}-{time.strftime('%Y%m%d-%H%M%S')}-{n:03d}.csv"

    def _open(self):
        path = self.rotation.next_path()
        f = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115 - closed by _run
        f.write(HEADER)
        self.rotation.opened(path)
        return f

    def _run(self) -> None:
        """Write until closed. A failing disk (full, gone, read-only) never reaches the loop: the
        rows meanwhile are dropped and counted, :attr:`problem` says why, and a new file is
        tried every :data:`RETRY_S`."""
        while not (self._stop.is_set() and not self.q):
            try:
                self._write_files()
            except OSError as exc:
                self._errors += 1
                self.problem = f"cannot write the cycle log in {self.dir}: {exc.strerror or exc}"
                self._drop_for(RETRY_S)

    def _drop_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while not self._stop.is_set() and time.monotonic() < end:
            self._stop.wait(min(0.2, max(end - time.monotonic(), 0.0)))
            self.dropped += self._take(len(self.q))
        if self._stop.is_set():  # closing: nothing more will be written
            self.dropped += self._take(len(self.q))

    def _take(self, n: int) -> int:
        """Remove the ``n`` oldest rows (the writer is the only consumer); returns n."""
        for _ in range(n):
            self.q.popleft()
        return n

    def _write_files(self) -> None:
        f = self._open()
        last_flush = time.monotonic()
        try:
            while not (self._stop.is_set() and not self.q):
                if not self._stop.is_set():
                    self._stop.wait(max(last_flush + self.flush_interval - time.monotonic(), 0.0))
                q = self.q  # the rows there now; those appended meanwhile wait for the next batch
                batch = [q.popleft() for _ in range(len(q))]
                try:
                    f.write("".join(batch))
                except OSError:
                    self.dropped += len(batch)
                    raise
                self.rows += len(batch)
                now = time.monotonic()
                if now - last_flush >= self.flush_interval:
                    f.flush()
                    os.fsync(f.fileno())
                    self.problem = ""  # on disk again
                    last_flush = now
                    if self.rotation.due(f.tell()):
                        f.close()
                        f = self._open()
            f.flush()
            os.fsync(f.fileno())
        finally:
            with contextlib.suppress(OSError, ValueError):
                f.close()
