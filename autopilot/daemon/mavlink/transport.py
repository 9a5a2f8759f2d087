"""Byte transports of the link: UDP (asyncio datagram protocol) and serial (pyserial threads).

A transport only moves bytes: it hands every datagram / serial read to ``on_data(endpoint,
data, addr)`` (which must be cheap: the link queues it) and sends what it is given, dropping
(and counting) when its buffer is full rather than blocking or growing without bound.

Between :meth:`hold_sends` and :meth:`flush_sends` (one link tick) the packets broadcast are
gathered and leave together: on UDP as few datagrams as fit in :data:`DATAGRAM_BYTES`, each
carrying whole MAVLink packets, as ArduPilot and PX4 send them (pymavlink, MAVSDK and
QGroundControl parse every packet of a datagram); on serial as one write.
"""

from __future__ import annotations

import asyncio
import logging
import queue
import threading
from typing import Any

from autopilot.daemon.mavlink.errors import EndpointError
from autopilot.daemon.mavlink.settings import EndpointConfig, split_host_port
from autopilot.daemon.mavlink.stats import LinkStats

log = logging.getLogger(__name__)

WRITE_BUFFER_LIMIT = 64 * 1024  # bytes queued in a transport before we drop
PEER_TIMEOUT = 30.0  # s without valid MAVLink before a udpin peer is forgotten
DATAGRAM_BYTES = 1200  # largest datagram of gathered packets (under a 1500-byte MTU with headers)


class _Gather:
    """Packets broadcast between ``hold_sends`` and ``flush_sends``, to send together."""

    _held: list[bytes] | None = None

    def send(self, data: bytes, addr=None) -> None:  # pragma: no cover - every transport has its own
        raise NotImplementedError

    def hold_sends(self) -> None:
        """Gather broadcasts (``send`` without ``addr``) until :meth:`flush_sends`."""
        if self._held is None:
            self._held = []

    def flush_sends(self) -> None:
        """Send what was gathered and stop gathering."""
        held, self._held = self._held, None
        if not held:
            return
        if len(held) == 1:
            self.send(held[0])
            return
        chunk: list[bytes] = []
        size = 0
        for pkt in held:
            if chunk and size + len(pkt) > self.max_gather:
                self.send(b"".join(chunk))
                chunk, size = [], 0
            chunk.append(pkt)
            size += len(pkt)
        self.send(b"".join(chunk))

    max_gather = DATAGRAM_BYTES


class UdpTransport(_Gather, asyncio.DatagramProtocol):
    """``udpin``: bound to ``address``, replies go to the peers that sent valid MAVLink.
    ``udpout``: connected to ``address``, so only its replies are received."""

    def __init__(self, cfg: EndpointConfig, stats: LinkStats, on_data, max_peers: int = 8):
        self.cfg = cfg
        self.stats = stats
        self.on_data = on_data
        self.max_peers = max_peers
        self.transport: asyncio.DatagramTransport | None = None
        self.peers: dict[tuple, float] = {}  # addr → last time valid MAVLink came from it

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        host, port = split_host_port(self.cfg.address)
        try:
            if self.cfg.kind == "udpin":
                await loop.create_datagram_endpoint(lambda: self, local_addr=(host, port))
            else:
                await loop.create_datagram_endpoint(lambda: self, remote_addr=(host, port))
        except OSError as exc:
            raise EndpointError(f"{self.cfg.label}: cannot open: {exc.strerror or exc}") from exc

    @property
    def local_address(self) -> tuple:
        return self.transport.get_extra_info("sockname") if self.transport else ()

    # asyncio callbacks
    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        self.stats.datagrams += 1
        self.on_data(self, data, addr)

    def error_received(self, exc) -> None:  # e.g. ICMP port unreachable on udpout
        log.debug("%s: %s", self.cfg.label, exc)

    def connection_lost(self, exc) -> None:
        self.transport = None

    # link side
    @property
    def has_destination(self) -> bool:
        """A broadcast would reach someone: udpout, or a udpin that has peers."""
        return self.cfg.kind != "udpin" or bool(self.peers)

    def note_peer(self, addr, now: float) -> None:
        """Remember ``addr`` (it sent valid MAVLink) as a destination of telemetry."""
        if self.cfg.kind != "udpin" or addr is None:
            return
        if addr not in self.peers and len(self.peers) >= self.max_peers:
            self.expire(now)
            if len(self.peers) >= self.max_peers:
                self.stats.peers_refused += 1
                return
        self.peers[addr] = now

    def expire(self, now: float) -> None:
        for a in [a for a, t in self.peers.items() if now - t > PEER_TIMEOUT]:
            del self.peers[a]

    def send(self, data: bytes, addr=None) -> None:
        """Send to ``addr``, or to every peer (udpin) / the remote (udpout); a broadcast is
        gathered while :meth:`hold_sends` is in effect."""
        if addr is None and self._held is not None:
            self._held.append(data)
            return
        tr = self.transport
        if tr is None:
            return
        # the selector datagram transport has it; typeshed's DatagramTransport does not declare it
        if tr.get_write_buffer_size() > WRITE_BUFFER_LIMIT:  # type: ignore[attr-defined]
            self.stats.dropped_out += 1
            return
        try:
            if self.cfg.kind == "udpout":
                tr.sendto(data)
            elif addr is not None:
                tr.sendto(data, addr)
            else:
                for a in self.peers:
                    tr.sendto(data, a)
        except OSError as exc:
            self.stats.dropped_out += 1
            log.debug("%s: send failed: %s", self.cfg.label, exc)

    async def aclose(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None


class SerialTransport(_Gather):
    """A serial port or pyserial URL (tether modem). One reader and one writer thread; the
    loop only sees ``call_soon_threadsafe`` hand-offs and a bounded write queue."""

    peers: dict = {}

    def __init__(self, cfg: EndpointConfig, stats: LinkStats, on_data, max_peers: int = 1):
        self.cfg = cfg
        self.stats = stats
        self.on_data = on_data
        self.ser: Any = None  # a serial.Serial once open (pyserial has no type information)
        self._wq: queue.Queue = queue.Queue(maxsize=256)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    @property
    def local_address(self) -> tuple:
        return (self.cfg.address,)

    async def open(self) -> None:
        import serial  # pyserial: only the serial endpoint needs it

        loop = asyncio.get_running_loop()
        try:
            self.ser = await loop.run_in_executor(
                None,
                lambda: serial.serial_for_url(self.cfg.address, baudrate=self.cfg.baud, timeout=0.1, write_timeout=1.0),
            )
        except (OSError, ValueError, serial.SerialException) as exc:
            raise EndpointError(f"{self.cfg.label}: cannot open: {exc}") from exc
        self._threads = [
            threading.Thread(target=self._reader, args=(loop,), daemon=True, name=f"mav-rx-{self.cfg.address}"),
            threading.Thread(target=self._writer, daemon=True, name=f"mav-tx-{self.cfg.address}"),
        ]
        for t in self._threads:
            t.start()

    def _reader(self, loop) -> None:
        while not self._stop.is_set():
            try:
                data = self.ser.read(max(1, min(4096, self.ser.in_waiting)))
            except Exception as exc:  # port gone, closed under us
                if not self._stop.is_set():
                    log.warning("%s: read failed: %s", self.cfg.label, exc)
                    self._stop.wait(1.0)
                continue
            if data:
                try:
                    loop.call_soon_threadsafe(self._deliver, data)
                except RuntimeError:  # loop closed
                    return

    def _deliver(self, data: bytes) -> None:
        self.stats.datagrams += 1
        self.on_data(self, data, None)

    def _writer(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._wq.get(timeout=0.2)
            except queue.Empty:
                continue
            if data is None:
                return
            try:
                self.ser.write(data)
            except Exception as exc:
                self.stats.dropped_out += 1
                log.debug("%s: write failed: %s", self.cfg.label, exc)

    has_destination = True

    def note_peer(self, addr, now: float) -> None:
        pass

    def expire(self, now: float) -> None:
        pass

    max_gather = 4096  # a byte stream: one write per tick, bounded

    def send(self, data: bytes, addr=None) -> None:
        if self._held is not None:
            self._held.append(data)
            return
        try:
            self._wq.put_nowait(data)
        except queue.Full:
            self.stats.dropped_out += 1

    async def aclose(self) -> None:
        self._stop.set()
        try:
            self._wq.put_nowait(None)
        except queue.Full:
            pass
        loop = asyncio.get_running_loop()
        for t in self._threads:
            await loop.run_in_executor(None, t.join, 2.0)
        if self.ser is not None:
            await loop.run_in_executor(None, self.ser.close)
            self.ser = None


def make_transport(cfg: EndpointConfig, stats: LinkStats, on_data, max_peers: int):
    if cfg.kind == "serial":
        return SerialTransport(cfg, stats, on_data, max_peers)
    return UdpTransport(cfg, stats, on_data, max_peers)
