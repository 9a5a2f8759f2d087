"""Byte-stream transports behind one small async interface.

A :class:`Transport` has ``read(n, timeout)`` (at least one byte, at most ``n``), ``write(data)``
and ``aclose()`` (idempotent), and is an async context manager. Failures are
:class:`~drivers.errors.TransportError` raised ``from`` the underlying exception; end of stream
is a failure too (the driver then reopens).

* :class:`TcpTransport`: an asyncio TCP client (the Water Linked JSON port 16171, PD6 on 1037).
* :class:`SerialTransport`: anything ``serial.serial_for_url`` opens — ``/dev/ttyUSB0``, a pty
  such as ``/dev/pts/5``, ``socket://127.0.0.1:5000``, ``rfc2217://…``, ``loop://``. pyserial is
  imported only here, lazily.

Both receive the same way, with as few event-loop wakeups and system calls as a stream allows:
one reader is registered for the life of the port (a TCP :class:`asyncio.Protocol`; on a serial
port with a file descriptor one ``loop.add_reader``), it takes everything the kernel holds in one
``read`` into an :class:`Inbox`, and :meth:`Transport.read` hands out whole chunks. A read with a
``timeout`` arms one timer, not a ``wait_for`` task. The inbox is bounded: a consumer that stops
reading loses the oldest bytes (counted in :attr:`Transport.bytes_dropped`), never the loop's time.
A serial port without a descriptor (``loop://``, ``rfc2217://``) is read with short blocking reads
in a thread executor, as before.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
from abc import ABC, abstractmethod
from typing import Any, cast

from drivers.errors import DriverTimeoutError, TransportError

__all__ = ["Inbox", "SerialTransport", "TcpTransport", "Transport"]

INBOX_LIMIT = 65536
"""Bound on the bytes a transport holds unread, bytes (the oldest are dropped beyond it)."""
READ_CHUNK = 65536
"""Largest single read from the kernel, bytes."""


class Inbox:
    """Received bytes not yet read, and the one reader waiting for them (sans-IO but for the
    future it resolves).

    :meth:`put` appends (dropping and counting the oldest bytes beyond ``limit``), :meth:`fail`
    records why the stream ended (raised after what was already received has been read), and
    :meth:`get` waits for bytes with an optional timeout (one ``call_later``, no task).
    """

    def __init__(self, limit: int = INBOX_LIMIT) -> None:
        self.limit = limit
        self.dropped = 0
        self._buf = bytearray()
        self._error: TransportError | None = None
        self._waiter: asyncio.Future[bool] | None = None

    def __len__(self) -> int:
        return len(self._buf)

    @property
    def error(self) -> TransportError | None:
        """Why the stream ended, once it has."""
        return self._error

    def put(self, data: bytes) -> None:
        self._buf += data
        over = len(self._buf) - self.limit
        if over > 0:
            del self._buf[:over]
            self.dropped += over
        self._wake(True)

    def fail(self, exc: TransportError) -> None:
        if self._error is None:
            self._error = exc
        self._wake(True)

    def _wake(self, value: bool) -> None:
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(value)

    async def get(self, n: int, timeout: float | None = None) -> bytes:
        """Up to ``n`` bytes, waiting at most ``timeout`` s (None: forever) for the first.

        Raises
        ------
        DriverTimeoutError
            Nothing arrived within ``timeout``.
        TransportError
            The stream ended or failed (after its last bytes were read).
        """
        buf = self._buf
        if not buf:
            if self._error is not None:
                raise self._error
            loop = asyncio.get_running_loop()
            fut: asyncio.Future[bool] = loop.create_future()
            self._waiter = fut
            timer = None if timeout is None else loop.call_later(timeout, self._wake, False)
            try:
                got = await fut
            finally:
                self._waiter = None
                if timer is not None:
                    timer.cancel()
            if not buf:
                if self._error is not None:
                    raise self._error
                if not got:
                    raise DriverTimeoutError(f"no data within {timeout} s")
                return await self.get(n, timeout)  # pragma: no cover - woken with nothing to read
        if n >= len(buf):
            data = bytes(buf)
            buf.clear()
        else:
            data = bytes(buf[:n])
            del buf[:n]
        return data


class Transport(ABC):
    """A bidirectional byte stream."""

    @abstractmethod
    async def read(self, n: int = 4096, timeout: float | None = None) -> bytes:
        """Return 1 to ``n`` bytes, waiting as long as needed, or at most ``timeout`` s.

        Raises
        ------
        DriverTimeoutError
            Nothing arrived within ``timeout`` (the transport stays usable).
        TransportError
            The stream failed or ended.
        """

    @abstractmethod
    async def write(self, data: bytes) -> None:
        """Send all of ``data``.

        Raises
        ------
        TransportError
            The stream failed.
        """

    @abstractmethod
    async def aclose(self) -> None:
        """Close the stream; safe to call more than once."""

    @property
    def bytes_dropped(self) -> int:
        """Received bytes dropped because the consumer did not keep up (0 if none are)."""
        return 0

    def hold(self, seconds: float) -> None:
        """Let the kernel gather what arrives for ``seconds`` (real s) before the reader wakes
        again: a stream of small frames is then read in batches (one wakeup, one read each).
        The default does nothing."""
        return None

    async def __aenter__(self) -> Transport:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()


class _InboxProtocol(asyncio.Protocol):
    """Feeds a TCP connection's bytes into an :class:`Inbox`; flow control for writes."""

    def __init__(self, inbox: Inbox) -> None:
        self.inbox = inbox
        self.transport: asyncio.Transport | None = None
        self._resume: asyncio.Future[None] | None = None
        self.lost = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        # a cast, not an isinstance check: other loops' transports (uvloop's) are not subclasses
        self.transport = cast(asyncio.Transport, transport)

    def data_received(self, data: bytes) -> None:
        self.inbox.put(data)

    def eof_received(self) -> bool:
        self.inbox.fail(TransportError("TCP peer closed the connection"))
        return False  # close our side too

    def connection_lost(self, exc: Exception | None) -> None:
        self.lost = True
        err = TransportError(f"TCP connection lost: {exc}" if exc else "TCP peer closed the connection")
        if exc is not None:
            err.__cause__ = exc
        self.inbox.fail(err)
        self._release()

    def pause_writing(self) -> None:
        if self._resume is None or self._resume.done():
            self._resume = asyncio.get_running_loop().create_future()

    def resume_writing(self) -> None:
        self._release()

    def _release(self) -> None:
        if self._resume is not None and not self._resume.done():
            self._resume.set_result(None)

    async def drain(self) -> None:
        if self._resume is not None and not self._resume.done():
            await self._resume


class TcpTransport(Transport):
    """A TCP client stream (an asyncio Protocol feeding an :class:`Inbox`).

    Use :meth:`connect` to make one.
    """

    def __init__(self, transport: asyncio.Transport, protocol: _InboxProtocol) -> None:
        self._transport = transport
        self._protocol = protocol
        self._inbox = protocol.inbox
        self._closed = False

    @classmethod
    async def connect(cls, host: str, port: int, timeout: float = 2.0) -> TcpTransport:
        """Connect to ``host:port`` within ``timeout`` (s).

        Raises
        ------
        DriverTimeoutError
            The connection was not made in time.
        TransportError
            The connection was refused or failed.
        """
        loop = asyncio.get_running_loop()
        inbox = Inbox()
        try:
            transport, protocol = await asyncio.wait_for(
                loop.create_connection(lambda: _InboxProtocol(inbox), host, port), timeout
            )
        except TimeoutError as exc:
            raise DriverTimeoutError(f"connect to {host}:{port} timed out after {timeout} s") from exc
        except OSError as exc:
            raise TransportError(f"connect to {host}:{port} failed: {exc}") from exc
        return cls(cast(asyncio.Transport, transport), protocol)

    @property
    def bytes_dropped(self) -> int:
        return self._inbox.dropped

    async def read(self, n: int = 4096, timeout: float | None = None) -> bytes:
        if self._closed:
            raise TransportError("transport closed")
        return await self._inbox.get(n, timeout)

    def hold(self, seconds: float) -> None:
        if seconds <= 0 or self._closed or not self._transport.is_reading():
            return
        self._transport.pause_reading()
        asyncio.get_running_loop().call_later(seconds, self._resume)

    def _resume(self) -> None:
        if not self._closed and not self._transport.is_closing():
            self._transport.resume_reading()

    async def write(self, data: bytes) -> None:
        if self._closed or self._protocol.lost:
            raise TransportError("transport closed")
        try:
            self._transport.write(data)
        except (OSError, RuntimeError) as exc:
            raise TransportError(f"TCP write failed: {exc}") from exc
        await self._protocol.drain()
        if self._protocol.lost:
            raise TransportError("TCP connection lost while writing")

    async def aclose(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._transport.close()
        self._inbox.fail(TransportError("transport closed"))
        await asyncio.sleep(0)  # let the loop run connection_lost


def _wake(fut: asyncio.Future[None]) -> None:
    """Resolve ``fut`` unless it is already done (the writable and the timeout callbacks race)."""
    if not fut.done():
        fut.set_result(None)


def _raw_fd(port: Any) -> int | None:
    """The descriptor to ``os.read``/``os.write`` directly: a POSIX serial port (a tty or pty)
    or pyserial's ``socket://`` (a plain TCP socket). Other handlers with a descriptor (``spy://``
    logs, ``rfc2217://`` escapes) go through pyserial's ``read``/``write``."""
    mod = type(port).__module__
    if mod not in ("serial.serialposix", "serial.urlhandler.protocol_socket"):
        return None
    try:
        return int(port.fileno())
    except Exception:  # pragma: no cover - checked by the caller
        return None


class SerialTransport(Transport):
    """A pyserial port opened by URL.

    Use :meth:`open` to make one.
    """

    def __init__(self, port: Any) -> None:
        self._port = port
        self._closed = False
        self._inbox = Inbox()
        self._watching = False
        self._held = False
        try:
            self._fd: int | None = port.fileno()
        except Exception:  # loop:// and some URL handlers have none
            self._fd = None
        self._raw = _raw_fd(port) if self._fd is not None else None
        self.write_timeout = float(getattr(port, "write_timeout", None) or 1.0)

    @classmethod
    async def open(
        cls, url: str, baudrate: int = 115200, write_timeout: float = 1.0, **serial_kwargs: Any
    ) -> SerialTransport:
        """Open ``url`` with ``serial.serial_for_url`` in an executor.

        Parameters
        ----------
        url : str
            A device path or pyserial URL.
        baudrate : int
            Line speed, bit/s.
        write_timeout : float
            Longest a write may wait for room, s.
        **serial_kwargs
            Passed to pyserial (``bytesize``, ``parity``, ``stopbits``, …).

        Raises
        ------
        TransportError
            pyserial could not open the port.
        """
        try:
            import serial  # lazy: only serial-port users need pyserial
        except ImportError as exc:  # pragma: no cover - pyserial is a dependency
            raise TransportError("pyserial is not installed") from exc

        def _open() -> Any:
            return serial.serial_for_url(
                url, baudrate=baudrate, timeout=0, write_timeout=write_timeout, **serial_kwargs
            )

        try:
            port = await asyncio.get_running_loop().run_in_executor(None, _open)
        except (OSError, ValueError) as exc:  # SerialException is an OSError
            raise TransportError(f"cannot open serial {url!r}: {exc}") from exc
        return cls(port)

    @property
    def bytes_dropped(self) -> int:
        return self._inbox.dropped

    # ------------------------------------------------------------------ receive

    def _watch(self) -> None:
        assert self._fd is not None
        try:
            asyncio.get_running_loop().add_reader(self._fd, self._on_readable)
        except (OSError, ValueError) as exc:
            raise TransportError(f"cannot watch serial fd: {exc}") from exc
        self._watching = True

    def hold(self, seconds: float) -> None:
        if seconds <= 0 or self._held or self._closed or self._fd is None or self._inbox.error is not None:
            return
        self._unwatch()  # (a no-op after a hold that ended in a read: the reader is not registered)
        self._held = True
        asyncio.get_running_loop().call_later(seconds, self._rewatch)

    def _rewatch(self) -> None:
        """The hold is over. A stream almost always has data waiting by then: read it at once
        (one non-blocking read) instead of registering the reader only to be called back
        straight away; register it only when the port held nothing."""
        self._held = False
        if self._closed or self._watching or self._inbox.error is not None:
            return
        if self._raw is not None:
            try:
                data = os.read(self._raw, READ_CHUNK)
            except OSError:  # nothing yet (EAGAIN), or a failure the reader will meet and report
                data = b""
            if data:  # (empty: a tty with VMIN = 0 has nothing, or a socket's end: the reader sees it)
                self._inbox.put(data)
                return  # read() registers the reader again when the inbox runs dry
        with contextlib.suppress(TransportError):
            self._watch()

    def _unwatch(self) -> None:
        if self._watching:
            self._watching = False
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(self._fd)  # type: ignore[arg-type]

    def _on_readable(self) -> None:
        """The reader of the port's whole life: everything the kernel holds, in one read."""
        try:
            if self._raw is not None:
                data = os.read(self._raw, READ_CHUNK)
                if not data:
                    raise TransportError("serial peer closed the stream")
            else:
                data = self._port.read(max(1, self._port.in_waiting))
        except (BlockingIOError, InterruptedError):
            return
        except TransportError as exc:
            self._unwatch()
            self._inbox.fail(exc)
            return
        except (OSError, ValueError, TypeError, AttributeError) as exc:
            # SerialException is an OSError; a port closed underneath gives the others
            self._unwatch()
            err = TransportError(f"serial read failed: {exc}")
            err.__cause__ = exc
            self._inbox.fail(err)
            return
        if data:
            self._inbox.put(bytes(data))

    async def read(self, n: int = 4096, timeout: float | None = None) -> bytes:
        if self._closed:
            raise TransportError("transport closed")
        if self._fd is None:
            return await self._read_in_executor(n, timeout)
        if not (self._watching or self._held or len(self._inbox) or self._inbox.error):
            self._watch()
        return await self._inbox.get(n, timeout)

    async def _read_in_executor(self, n: int, timeout: float | None) -> bytes:
        loop = asyncio.get_running_loop()
        deadline = None if timeout is None else loop.time() + timeout
        while True:
            try:
                data = await loop.run_in_executor(None, self._blocking_read, n)
            except (OSError, ValueError, TypeError, AttributeError) as exc:
                raise TransportError(f"serial read failed: {exc}") from exc
            if data:
                return bytes(data)
            if deadline is not None and loop.time() >= deadline:
                raise DriverTimeoutError(f"no data within {timeout} s")

    def _blocking_read(self, n: int) -> bytes:
        self._port.timeout = 0.05
        first = self._port.read(1)
        if not first:
            return b""
        self._port.timeout = 0
        return first + self._port.read(n - 1)

    # ------------------------------------------------------------------ send

    async def write(self, data: bytes) -> None:
        if self._closed:
            raise TransportError("transport closed")
        if self._raw is not None:
            await self._write_raw(memoryview(data))
            return
        try:
            await asyncio.get_running_loop().run_in_executor(None, self._write_all, data)
        except (OSError, ValueError, TypeError, AttributeError) as exc:
            raise TransportError(f"serial write failed: {exc}") from exc

    async def _write_raw(self, view: memoryview) -> None:
        """Non-blocking writes on the loop; waits for room (at most ``write_timeout``) only when
        the kernel's buffer is full."""
        assert self._raw is not None
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.write_timeout
        while view:
            try:
                view = view[os.write(self._raw, view) :]
                continue
            except (BlockingIOError, InterruptedError):
                pass
            except OSError as exc:
                raise TransportError(f"serial write failed: {exc}") from exc
            left = deadline - loop.time()
            if left <= 0:
                raise TransportError(f"serial write timed out after {self.write_timeout} s ({len(view)} bytes left)")
            room: asyncio.Future[None] = loop.create_future()
            loop.add_writer(self._raw, _wake, room)
            timer = loop.call_later(left, _wake, room)
            try:
                await room
            finally:
                timer.cancel()
                loop.remove_writer(self._raw)

    def _write_all(self, data: bytes) -> None:
        self._port.write(data)
        self._port.flush()

    async def aclose(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._unwatch()
        self._inbox.fail(TransportError("transport closed"))
        with contextlib.suppress(Exception):
            await asyncio.get_running_loop().run_in_executor(None, self._port.close)
