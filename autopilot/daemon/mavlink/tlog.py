"""Telemetry log (.tlog): every packet sent and received, each preceded by its wall-clock time
as a big-endian uint64 of microseconds since the Unix epoch (what pymavlink's mavlogdump.py and
MAVExplorer read). Written by a background thread from a bounded queue: the event loop never
touches the disk, and when the disk falls behind packets are dropped and counted. The packets
are handed to the thread in batches (:meth:`TlogWriter.flush`, called every link tick, hands
them over at most every :data:`HAND_OVER` s or :data:`BATCH` packets), so it wakes a few times a
second, not once per packet.

Rotated like the CSV cycle log (:class:`~autopilot.daemon.rotation.Rotation`): once the file
reaches ``rotate_bytes`` the next packets go to ``<stem>-001.tlog``, ``<stem>-002.tlog`` …, and
only the newest ``keep`` files of this start are kept (each file is a complete tlog: a packet
is never split)."""

from __future__ import annotations

import logging
import queue
import struct
import threading
import time
from pathlib import Path

from autopilot.daemon.rotation import Rotation

log = logging.getLogger(__name__)

BATCH = 256  # packets gathered before they are handed to the writer without waiting for flush()
HAND_OVER = 0.5  # s: flush() hands a batch over at most this often (the disk lags by about that)


class TlogWriter:
    """Append packets to ``path`` (created with its directory). ``{time}`` in the path becomes
    the start time (``YYYYmmdd-HHMMSS``): one file per daemon start, as ground stations keep."""

    def __init__(
        self,
        path: str | Path,
        maxsize: int = 10_000,
        flush_interval: float = 1.0,
        rotate_bytes: int = 50_000_000,
        keep: int = 20,
    ):
        self.path = Path(str(path).replace("{time}", time.strftime("%Y%m%d-%H%M%S")))
        self.rotation = Rotation(self._name, rotate_bytes, keep)
        self._q: queue.Queue = queue.Queue()  # batches; bounded by maxsize packets (below)
        self.maxsize = maxsize
        self.flush_interval = flush_interval
        self.dropped = 0
        self.written = 0
        self._batch: list[tuple[float, bytes]] = []  # written, not yet handed to the thread
        self._queued = 0  # packets handed to the thread (counted by the producer)
        self._taken = 0  # packets the thread took from the queue (counted by the thread)
        self._handed = 0.0  # time.monotonic() of the last hand-over
        self._thread: threading.Thread | None = None

    def _name(self, n: int) -> Path:
        return self.path if n == 0 else self.path.with_name(f"{self.path.stem}-{n:03d}{self.path.suffix}")

    @property
    def files(self) -> list[Path]:
        """The files of this start still on disk, oldest first."""
        return self.rotation.files

    def start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = open(self.path, "ab")  # noqa: SIM115 (owned by the thread)
        self.rotation.opened(self.path)
        self._thread = threading.Thread(target=self._run, args=(f,), name="tlog", daemon=True)
        self._thread.start()

    def write(self, packet: bytes, t: float | None = None) -> None:
        """Record one packet (never blocks); it reaches the writer at the next :meth:`flush`."""
        if self._thread is None:
            return
        self._batch.append((time.time() if t is None else t, bytes(packet)))
        if len(self._batch) >= BATCH:
            self.flush()

    def flush(self, force: bool = True) -> None:
        """Hand the packets written since the last hand-over to the writer thread; unless
        ``force``, only once :data:`HAND_OVER` s have passed. Never blocks: beyond ``maxsize``
        packets waiting, the batch is dropped and counted."""
        if not self._batch:
            return
        now = time.monotonic()
        if not force and now - self._handed < HAND_OVER and len(self._batch) < BATCH:
            return
        self._handed = now
        batch, self._batch = self._batch, []
        if self._queued - self._taken + len(batch) > self.maxsize:
            self.dropped += len(batch)
            return
        self._queued += len(batch)
        self._q.put_nowait(batch)

    def _run(self, f) -> None:
        last_flush = time.monotonic()
        try:
            while True:
                try:
                    batch = self._q.get(timeout=self.flush_interval)
                except queue.Empty:
                    batch = ()
                if batch is None:
                    break
                self._taken += len(batch)
                for t, pkt in batch:
                    try:
                        f.write(struct.pack(">Q", int(t * 1e6)) + pkt)
                        self.written += 1
                    except OSError as exc:
                        self.dropped += 1
                        log.error("tlog %s: %s", self.path, exc)
                    f = self._rotate(f)
                if time.monotonic() - last_flush >= self.flush_interval:
                    try:
                        f.flush()
                    except OSError:
                        pass
                    last_flush = time.monotonic()
        finally:
            try:
                f.close()
            except OSError as exc:
                log.error("tlog %s: %s", self.path, exc)

    def _rotate(self, f):
        """The next file when ``f`` is full (after a whole packet), else ``f``."""
        try:
            if not self.rotation.due(f.tell()):
                return f
            nxt = open(self.rotation.next_path(1), "ab")  # noqa: SIM115 (owned by the thread)
        except OSError as exc:
            log.error("tlog %s: cannot rotate: %s", self.path, exc)
            return f
        f.close()
        self.rotation.opened(Path(nxt.name))
        return nxt

    def close(self, timeout: float = 5.0) -> None:
        """Write what is queued, close the file (blocking: run it in an executor)."""
        if self._thread is None:
            return
        self.flush()
        self._q.put(None)
        self._thread.join(timeout)
        self._thread = None
