"""Byte-stream transports behind one small async interface.

A :class:`Transport` has ``read(n)`` (at least one byte, at most ``n``), ``write(data)`` and
``aclose()`` (idempotent), and is an async context manager. Failures are
:class:`~drivers.errors.TransportError` raised ``from`` the underlying exception; end of stream
is a failure too (the driver then reopens).

* :class:`TcpTransport`: an asyncio TCP client (the Water Linked JSON port 16171, PD6 on 1037).
* :class:`SerialTransport`: anything ``serial.serial_for_url`` opens — ``/dev/ttyUSB0``, a pty
  such as ``/dev/pts/5``, ``socket://127.0.0.1:5000``, ``rfc2217://…``, ``loop://``. pyserial is
  imported only here, lazily. Reads are non-blocking through ``loop.add_reader`` when the port
  has a file descriptor, else blocking reads with a short timeout in a thread executor; opens,
  writes and closes run in the executor.
"""

from __future__ import annotations

import asyncio
import contextlib
from abc import ABC, abstractmethod
from typing import Any

from drivers.errors import DriverTimeoutError, TransportError

__all__ = ["SerialTransport", "TcpTransport", "Transport"]


class Transport(ABC):
    """A bidirectional byte stream."""

    @abstractmethod
    async def read(self, n: int = 4096) -> bytes:
        """Return 1 to ``n`` bytes, waiting as long as needed.

        Raises
        ------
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

    async def __aenter__(self) -> Transport:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()


class TcpTransport(Transport):
    """A TCP client stream (asyncio streams).

    Use :meth:`connect` to make one.
    """

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._reader = reader
        self._writer = writer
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
        try:
            reader, writer = await asyncio.wait_for(asyncio.open_connection(host, port), timeout)
        except TimeoutError as exc:
            raise DriverTimeoutError(f"connect to {host}:{port} timed out after {timeout} s") from exc
        except OSError as exc:
            raise TransportError(f"connect to {host}:{port} failed: {exc}") from exc
        return cls(reader, writer)

    async def read(self, n: int = 4096) -> bytes:
        if self._closed:
            raise TransportError("transport closed")
        try:
            data = await self._reader.read(n)
        except OSError as exc:
            raise TransportError(f"TCP read failed: {exc}") from exc
        if not data:
            raise TransportError("TCP peer closed the connection")
        return data

    async def write(self, data: bytes) -> None:
        if self._closed:
            raise TransportError("transport closed")
        try:
            self._writer.write(data)
            await self._writer.drain()
        except OSError as exc:
            raise TransportError(f"TCP write failed: {exc}") from exc

    async def aclose(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self._writer.wait_closed(), 1.0)


class SerialTransport(Transport):
    """A pyserial port opened by URL.

    Use :meth:`open` to make one.
    """

    def __init__(self, port: Any) -> None:
        self._port = port
        self._closed = False
        try:
            self._fd: int | None = port.fileno()
        except Exception:  # loop:// and some URL handlers have none
            self._fd = None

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
            Longest blocking write, s.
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

    async def read(self, n: int = 4096) -> bytes:
        if self._closed:
            raise TransportError("transport closed")
        loop = asyncio.get_running_loop()
        while True:
            try:
                if self._fd is not None:
                    data = self._port.read(n)  # timeout=0: non-blocking
                else:
                    data = await loop.run_in_executor(None, self._blocking_read, n)
            except (OSError, ValueError, TypeError, AttributeError) as exc:
                # SerialException is an OSError; a port closed underneath gives the others
                raise TransportError(f"serial read failed: {exc}") from exc
            if data:
                return bytes(data)
            if self._fd is not None:
                await self._readable(loop)

    def _blocking_read(self, n: int) -> bytes:
        self._port.timeout = 0.05
        first = self._port.read(1)
        if not first:
            return b""
        self._port.timeout = 0
        return first + self._port.read(n - 1)

    async def _readable(self, loop: asyncio.AbstractEventLoop) -> None:
        fut: asyncio.Future[None] = loop.create_future()

        def _ready() -> None:
            if not fut.done():
                fut.set_result(None)

        assert self._fd is not None
        try:
            loop.add_reader(self._fd, _ready)
        except (OSError, ValueError) as exc:
            raise TransportError(f"cannot watch serial fd: {exc}") from exc
        try:
            await fut
        finally:
            with contextlib.suppress(Exception):
                loop.remove_reader(self._fd)

    async def write(self, data: bytes) -> None:
        if self._closed:
            raise TransportError("transport closed")
        try:
            await asyncio.get_running_loop().run_in_executor(None, self._write_all, data)
        except (OSError, ValueError, TypeError, AttributeError) as exc:
            raise TransportError(f"serial write failed: {exc}") from exc

    def _write_all(self, data: bytes) -> None:
        self._port.write(data)
        self._port.flush()

    async def aclose(self) -> None:
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            await asyncio.get_running_loop().run_in_executor(None, self._port.close)
