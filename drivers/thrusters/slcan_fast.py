"""python-can's ``slcan`` interface with buffered, non-blocking I/O (interface name ``auv_slcan``).

python-can 4.6's ``slcan`` reads its serial port one byte per call (a ``select`` and a ``read``
each) and writes one frame per ``write`` + ``flush`` (a ``tcdrain``), blocking up to the send
timeout when the adapter's buffer is full. This subclass keeps the protocol (the bytes on the
wire are python-can's), the configuration and every other method of python-can's bus, and
replaces the I/O:

* **receive**: everything waiting is taken in one ``read`` and split into lines here; the
  adapter's acknowledgements (``z\\r``, ``Z\\r``, ``\\r``) are consumed here too (python-can
  returns ``None`` for each, so a poll loop could not tell "nothing more" from "an ack"), and a
  BEL (the adapter refused a line) is counted in :attr:`FastSlcanBus.tx_refused`.
* **send**: :meth:`FastSlcanBus.send_batch` writes many frames as one slcan buffer in one
  non-blocking ``write``, and :meth:`FastSlcanBus.send` is the batch of one. What the port does
  not take at once waits in a bounded queue, written out on the next send or receive; when the
  queue is over :attr:`FastSlcanBus.tx_limit` bytes the oldest whole batches are dropped and
  counted in :attr:`FastSlcanBus.tx_dropped` (frames). A send never blocks its caller's loop,
  and never leaves half a line on the wire.

Registered with python-can as the ``auv_slcan`` interface (an entry point in pyproject.toml),
so ``can.Bus(interface="auv_slcan", channel="/dev/pts/3")`` works as ``slcan`` does.
"""

from __future__ import annotations

import os
import select
from collections import deque
from collections.abc import Iterable
from typing import Any

import can
import serial
from can.interfaces.slcan import slcanBus

__all__ = ["FastSlcanBus", "slcan_line"]

_ACKS = (b"\r", b"z\r", b"Z\r")
_BEL = 0x07
READ_CHUNK = 65536


def slcan_line(msg: can.Message) -> bytes:
    """The Lawicel line of a classic CAN frame, exactly as python-can's ``slcanBus.send`` writes it."""
    if msg.is_remote_frame:
        head = (
            f"R{msg.arbitration_id:08X}{msg.dlc:d}" if msg.is_extended_id else f"r{msg.arbitration_id:03X}{msg.dlc:d}"
        )
        return head.encode("ascii") + b"\r"
    head = f"T{msg.arbitration_id:08X}{msg.dlc:d}" if msg.is_extended_id else f"t{msg.arbitration_id:03X}{msg.dlc:d}"
    return head.encode("ascii") + bytes(msg.data).hex().upper().encode("ascii") + b"\r"


class FastSlcanBus(slcanBus):
    """python-can's slcan bus with one-read receive and a bounded, non-blocking send queue."""

    tx_limit = 8192
    """Bound on the bytes queued for the port, bytes (about 100 frames, 0.1 s of a busy bus)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._txq: deque[tuple[bytes, int]] = deque()  # (lines, frames) not yet handed to the port
        self._txq_bytes = 0
        self._tx_head = memoryview(b"")  # the rest of a batch the port took only part of
        self._rx_fd: int | None = None
        self._rx_is_socket = False
        self.tx_dropped = 0
        self.tx_refused = 0
        self.tx_writes = 0
        super().__init__(*args, **kwargs)
        try:
            self._rx_fd = int(self.serialPortOrig.fileno())
        except (AttributeError, OSError, ValueError, TypeError):  # socket:// and the like: pyserial's read
            self._rx_fd = None
        mod = type(self.serialPortOrig).__module__
        if mod not in ("serial.serialposix", "serial.urlhandler.protocol_socket"):
            self._rx_fd = None
        self._rx_is_socket = mod == "serial.urlhandler.protocol_socket"

    # ------------------------------------------------------------------ receive

    def _take_line(self) -> str | None:
        """The next line that is not an acknowledgement, or None."""
        line = self._take_raw()
        return None if line is None else line.decode(errors="replace")

    def _take_raw(self) -> bytes | None:
        buf = self._buffer
        while buf:
            cr = buf.find(b"\r")
            bel = buf.find(b"\a", 0, cr if cr >= 0 else len(buf))
            if bel >= 0:  # the adapter refused a line we sent: BEL alone ends its reply
                del buf[: bel + 1]
                self.tx_refused += 1
                continue
            if cr < 0:
                return None
            line = bytes(buf[: cr + 1])
            del buf[: cr + 1]
            if line in _ACKS:
                continue
            return line
        return None

    def _read_some(self) -> bool:
        """Move what the port holds into the buffer in one read; False when it held nothing."""
        port = self.serialPortOrig
        if self._rx_fd is not None:
            try:
                chunk = os.read(self._rx_fd, READ_CHUNK)
            except (BlockingIOError, InterruptedError):
                return False
            if not chunk:  # a tty with VMIN = 0 reads nothing when it has nothing; a socket, at its end
                if self._rx_is_socket:
                    raise can.CanOperationError("slcan port closed")
                return False
        else:
            waiting = port.in_waiting
            if not waiting:
                return False
            chunk = port.read(waiting)
        self._buffer.extend(chunk)
        return bool(chunk)

    def _read(self, timeout: float | None) -> str | None:
        self._flush_tx()
        deadline = serial.Timeout(timeout)
        while True:
            line = self._take_line()
            if line is not None:
                return line
            if self._read_some():
                continue
            if deadline.expired():
                return None
            left = deadline.time_left()
            try:
                fd = self.serialPortOrig.fileno()
            except (AttributeError, OSError, ValueError):  # no descriptor: short blocking read
                chunk = self.serialPortOrig.read(1)
                if chunk:
                    self._buffer.extend(chunk)
                continue
            select.select([fd], [], [], left if left is not None else None)

    def recv_frames(self, limit: int) -> list[tuple[int, bytes] | None]:
        """Up to ``limit`` received extended-id data frames as ``(can_id, data)``, without
        building a :class:`can.Message` each (the DroneCAN poll's fast path; python-can's parse
        and Message cost more than the transfer decoding). A garbled ``T`` line is a ``None``
        entry; standard-id, remote and FD frames are skipped (DroneCAN uses none). Never blocks.

        Raises
        ------
        can.CanOperationError
            The port failed.
        """
        self._flush_tx()
        out: list[tuple[int, bytes] | None] = []
        while len(out) < limit:
            if self._take_lines(out, limit):  # the buffer's whole lines at once (no BEL among them)
                continue
            line = self._take_raw()
            if line is None:
                if self._read_some():
                    continue
                break
            if line[:1] != b"T":
                continue
            out.append(_frame(line, 11))  # the line still ends in its CR
        return out

    def _take_lines(self, out: list[tuple[int, bytes] | None], limit: int) -> bool:
        """:meth:`recv_frames`'s bulk path: every complete line of the buffer split at once,
        acknowledgements and non-``T`` lines skipped, frames parsed as the per-line path does;
        what is beyond ``limit`` frames goes back to the buffer. False (nothing taken) when the
        buffer holds no complete line or a BEL (the per-line path counts those)."""
        buf = self._buffer
        end = buf.rfind(b"\r")
        if end < 0 or buf.find(b"\a", 0, end) >= 0:
            return False
        lines = bytes(buf[: end + 1]).split(b"\r")
        del buf[: end + 1]
        lines.pop()  # the empty tail after the last CR
        for k, line in enumerate(lines):
            if len(out) >= limit:  # the rest stays buffered, in order, for the next call
                buf[:0] = b"\r".join(lines[k:]) + b"\r"
                break
            if line[:1] != b"T":  # the acknowledgements (b"", b"z", b"Z") and any other reply
                continue
            out.append(_frame(line, 10))  # split off its CR
        return True

    def pending(self) -> bool:
        """True when a complete line is buffered (the port itself was drained by the last read)."""
        return self._buffer.find(b"\r") >= 0 or self._buffer.find(b"\a") >= 0

    # ------------------------------------------------------------------ send

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue one frame and write what the port takes now (never blocks; see the module doc).
        A CAN FD frame (DroneCAN uses none) goes through python-can's own blocking send."""
        if msg.is_fd:
            self._flush_tx()
            super().send(msg, timeout)
            return
        self.send_batch([msg])

    def send_batch(self, msgs: Iterable[can.Message]) -> int:
        """Queue ``msgs`` as one buffer (one ``write``) and write what the port takes now.

        Returns
        -------
        int
            Frames dropped from the queue's oldest end to make room (0 when the port keeps up).

        Raises
        ------
        can.CanOperationError
            The port failed (not merely full).
        """
        msgs = list(msgs)
        if any(m.is_fd for m in msgs):
            raise ValueError("send_batch takes classic CAN frames only")
        return self._queue_lines([slcan_line(m) for m in msgs])

    def send_frames(self, frames: Iterable[tuple[int, bytes]]) -> int:
        """:meth:`send_batch` for extended-id data frames given as ``(can_id, data)``, without a
        :class:`can.Message` each (the DroneCAN command's fast path); the same lines on the wire."""
        lines = []
        for can_id, data in frames:
            if len(data) > 8:
                raise ValueError("send_frames takes classic CAN frames only")
            lines.append(b"T%08X%d%s\r" % (can_id, len(data), data.hex().upper().encode("ascii")))
        return self._queue_lines(lines)

    def _queue_lines(self, lines: list[bytes]) -> int:
        """Queue ``lines`` as one buffer and write what the port takes now; frames dropped."""
        if not lines:
            return 0
        data = b"".join(lines)
        self._flush_tx()  # room first: what the port took since the last send is not dropped
        self._txq.append((data, len(lines)))
        self._txq_bytes += len(data)
        dropped = 0
        while self._txq_bytes > self.tx_limit and len(self._txq) > 1:
            old, n = self._txq.popleft()
            self._txq_bytes -= len(old)
            dropped += n
        self.tx_dropped += dropped
        self._flush_tx()
        return dropped

    @property
    def tx_queued(self) -> int:
        """Bytes waiting for the port."""
        return len(self._tx_head) + self._txq_bytes

    def _flush_tx(self) -> None:
        """Write queued batches (joined, one ``write``) until the port is full or the queue empty."""
        while self._tx_head or self._txq:
            if not self._tx_head:
                batch = b"".join(d for d, _ in self._txq)
                self._txq.clear()
                self._txq_bytes = 0
                self._tx_head = memoryview(batch)
            try:
                n = self._write_some(self._tx_head)
            except (BlockingIOError, InterruptedError):
                return
            except (OSError, serial.SerialException) as exc:
                raise can.CanOperationError(f"slcan write failed: {exc}") from exc
            self.tx_writes += 1
            if n <= 0:
                return
            self._tx_head = self._tx_head[n:]

    def _write_some(self, view: memoryview) -> int:
        if self._rx_fd is not None:
            return os.write(self._rx_fd, view)
        port = self.serialPortOrig
        port.write_timeout = 0  # pyserial: write what fits, never wait
        try:
            return int(port.write(bytes(view)) or 0)
        except serial.SerialTimeoutException:
            return 0

    def shutdown(self) -> None:
        try:
            self._flush_tx()  # best effort: the zero command before "C"
        except can.CanError:
            pass
        super().shutdown()


def _frame(line: bytes, head: int) -> tuple[int, bytes] | None:
    """An extended-ID data frame ``Tiiiiiiiildd…`` as (CAN ID, data), or None if malformed; ``head``
    is the line's length with no data (10, or 11 with its CR still on)."""
    try:
        dlc = line[9] - 0x30
        data = bytes.fromhex(line[10 : 10 + 2 * dlc].decode("ascii"))
        if not 0 <= dlc <= 8 or len(data) != dlc or len(line) != head + 2 * dlc:
            raise ValueError(line)
        return int(line[1:9], 16), data
    except (ValueError, IndexError, UnicodeDecodeError):
        return None
