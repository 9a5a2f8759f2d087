"""The CAN link between the SITL plant process and the daemon, on the plant's side.

Three transports, all of which leave the daemon on python-can's Bus API:

* ``socketcan``: SocketCAN ``vcan0`` (the vehicle path, ``can0`` on the vehicle). The plant
  opens ``can.Bus(interface="socketcan", channel="vcan0")``; the daemon the same.
* ``slcan-pty`` (``slcan``): the plant plays a Lawicel/SLCAN USB adapter on a pty master; a
  stable symlink to the slave (``/tmp/auv-sitl/slcan``) is the daemon's channel
  (``can.Bus(interface="slcan", channel=PATH)``). For machines whose kernel has no CAN.
* ``slcan-tcp``: the same adapter behind a TCP server; the daemon's channel is
  ``socket://127.0.0.1:PORT`` (python-can 4.6 opens slcan channels with
  ``serial.serial_for_url``, so this works). Not the default: pyserial's ``socket://``
  ``in_waiting`` is only 0 or 1, so python-can's ``slcan`` ``recv(timeout=0)`` returns after one
  byte, and with the driver's ``max_frames_per_poll`` (512 calls per poll) the daemon reads
  about 5 kB/s: less than eight ESCs' status at 10 Hz (measured: 63 of 80 status/s at
  real time, 44 at speedup 10, a growing backlog). The pty keeps up (80/80, 160/160).

:func:`resolve` picks one from ``--can`` / ``AUV_SITL_CAN`` (``auto`` | ``vcan0`` |
``socketcan:IFACE`` | ``slcan[-pty][:PATH]`` | ``slcan-tcp[:HOST:PORT]``); ``auto`` (the
default) takes ``vcan0`` when ``/sys/class/net/vcan0`` exists and ``slcan`` otherwise.
:class:`CanLink` opens it and exposes the bus the ESC emulator uses, the daemon-side thruster
options that match (:meth:`CanLink.daemon_options`), and :meth:`CanLink.set_bus_off` for the
CAN bus-off fault.
"""

from __future__ import annotations

import contextlib
import os
import socket
import termios
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlsplit

import can

from drivers.thrusters.dronecan import CAN_ERR_BUSOFF, CAN_ERR_RESTARTED
from sitl.slcan_bridge import SlcanDeviceBus, open_pty

__all__ = ["CanChoice", "CanLink", "SlcanSocketDeviceBus", "resolve", "vcan_present"]

ENV_VAR = "AUV_SITL_CAN"
DEFAULT_PTY_LINK = "/tmp/auv-sitl/slcan"


def vcan_present(name: str = "vcan0") -> bool:
    """True when the kernel has a network interface ``name`` (``/sys/class/net/NAME``)."""
    return Path("/sys/class/net", name).exists()


@dataclass(frozen=True)
class CanChoice:
    """The transport chosen: ``kind`` socketcan | slcan-tcp | slcan-pty; ``channel`` the
    interface name (socketcan), ``host:port`` to listen on (slcan-tcp; port 0 = any free one)
    or the symlink path for the pty (slcan-pty)."""

    kind: str
    channel: str


def _socket_url_address(url: str) -> tuple[str, int] | None:
    parts = urlsplit(url)
    if parts.scheme != "socket" or parts.hostname is None or parts.port is None:
        return None
    return parts.hostname, parts.port


def resolve(spec: str | None, configured: Mapping[str, Any], *, any_port: bool = False) -> CanChoice:
    """Pick the CAN transport.

    Parameters
    ----------
    spec : str or None
        ``auto`` (None too): ``vcan0`` when it exists, else ``slcan``. ``vcan0`` or
        ``socketcan:IFACE``. ``slcan`` or ``slcan-pty[:PATH]``: the adapter on a pty, linked
        from PATH (default: the configured channel when it is a path, else
        ``/tmp/auv-sitl/slcan``). ``slcan-tcp[:HOST:PORT]``: the adapter behind a TCP server
        (default: the configured ``socket://`` channel, else 127.0.0.1 and a free port).
    configured : mapping
        The daemon's thruster options from the SITL config (``channel`` is used as above).
    any_port : bool
        slcan-tcp: listen on a free port instead of the configured one.

    Raises
    ------
    ValueError
        Unknown ``spec``.
    """
    spec = (spec or "auto").strip() or "auto"
    channel = str(configured.get("channel", ""))
    if spec == "auto":
        spec = "vcan0" if vcan_present() else "slcan"
    kind, _, arg = spec.partition(":")
    if spec == "vcan0":
        return CanChoice("socketcan", "vcan0")
    if kind == "socketcan":
        return CanChoice("socketcan", arg or "vcan0")
    if kind in ("slcan", "slcan-pty"):
        return CanChoice("slcan-pty", arg or (channel if channel.startswith("/") else DEFAULT_PTY_LINK))
    if kind == "slcan-tcp":
        port: str | int  # the text after the last ':' of the spec, or the configured channel's port
        host, _, port = arg.rpartition(":") if arg else ("", "", "")
        if not arg:
            host, port = _socket_url_address(channel) or ("127.0.0.1", 0)
        return CanChoice("slcan-tcp", f"{host or '127.0.0.1'}:{0 if any_port else int(port)}")
    raise ValueError(
        f"{ENV_VAR}/--can must be auto, vcan0, socketcan:IFACE, slcan[-pty][:PATH] or slcan-tcp[:HOST:PORT], "
        f"got {spec!r}"
    )


if TYPE_CHECKING:  # the mixin's methods use and extend SlcanDeviceBus's; at run time it derives from object
    _AdapterBase = SlcanDeviceBus
else:
    _AdapterBase = object


class _PlantAdapterMixin(_AdapterBase):
    """What the emulated adapter adds to :class:`SlcanDeviceBus`: frames from the bus are only
    forwarded to the host while it has the channel open (as a real adapter), and in bus-off
    the adapter neither forwards nor acknowledges (``T`` lines are answered with BEL)."""

    bus_off = False

    def _answer(self, line: str) -> None:
        if self.bus_off and line[:1] in ("T", "t", "R", "r"):
            self.lines_rejected += 1
            self._ack(b"\a")
            return
        if line[:1] in ("O", "L"):
            self._host_opened()
        super()._answer(line)

    def _host_opened(self) -> None:
        """Hook: the host (re)opened the channel."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self.is_open or self.bus_off:
            return  # nobody listening on the host side: the frame is simply not forwarded
        super().send(msg, timeout)


class PtySlcanDeviceBus(_PlantAdapterMixin, SlcanDeviceBus):
    """The SLCAN adapter on a pty master; stale bytes are flushed when the host opens."""

    def __init__(self, pty, **kwargs: Any) -> None:
        self.pty = pty
        super().__init__(pty.master_fd, channel=pty.slave_path, unread_fd=pty.slave_fd, **kwargs)

    def _host_opened(self) -> None:
        self.clear_tx()
        with contextlib.suppress(OSError, termios.error):
            termios.tcflush(self.pty.slave_fd, termios.TCIFLUSH)

    def shutdown(self) -> None:
        super().shutdown()
        self.pty.close()


class SlcanSocketDeviceBus(_PlantAdapterMixin, SlcanDeviceBus):
    """The SLCAN adapter behind a TCP server (one host at a time; a new one replaces the old).

    The host connects with pyserial's ``socket://HOST:PORT`` (python-can ``slcan`` channel).

    Parameters
    ----------
    host : str
        Address to listen on.
    port : int
        TCP port; 0 = a free one (see :attr:`port`).
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, **kwargs: Any) -> None:
        self._listen = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listen.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listen.bind((host, port))
        except OSError as exc:
            self._listen.close()
            raise can.CanInitializationError(f"slcan adapter: cannot listen on {host}:{port}: {exc}") from exc
        self._listen.listen(1)
        self._listen.setblocking(False)
        self.host = host
        self.port = self._listen.getsockname()[1]
        self._client: socket.socket | None = None
        self.connections = 0
        super().__init__(-1, channel=f"socket://{host}:{self.port}", **kwargs)
        self.channel_info = f"slcan adapter on tcp {host}:{self.port}"

    # ------------------------------------------------------------------ connection

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._listen.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self._drop_client()
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = conn
            self._inbuf.clear()
            self.is_open = False
            self.connections += 1

    def _drop_client(self) -> None:
        self.clear_tx()
        if self._client is not None:
            with contextlib.suppress(OSError):
                self._client.close()
            self._client = None
        self.is_open = False

    # ------------------------------------------------------------------ SlcanDeviceBus I/O

    def _read_available(self) -> None:
        self._accept()
        while self._client is not None:
            try:
                chunk = self._client.recv(4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self._drop_client()
                return
            if not chunk:
                self._drop_client()
                return
            self._inbuf += chunk
            self._parse()

    def _write_some(self, data: bytes) -> int:
        client = self._client
        if client is None:
            self.clear_tx()
            raise can.CanOperationError("slcan adapter: no host connected")
        try:
            return client.send(data)
        except (BlockingIOError, InterruptedError):
            raise
        except OSError as exc:
            self._drop_client()
            raise can.CanOperationError(f"slcan adapter: write failed: {exc}") from exc

    def _readable_fds(self) -> list:
        # a new client connecting, or bytes from the connected one
        return [self._listen] + ([self._client] if self._client is not None else [])

    def shutdown(self) -> None:
        self._drop_client()
        with contextlib.suppress(OSError):
            self._listen.close()
        self._fd = -1
        can.BusABC.shutdown(self)


class BusOffGate(can.BusABC):
    """Wraps the plant's bus; while :attr:`bus_off`, nothing is delivered either way."""

    def __init__(self, inner: can.BusABC, **kwargs: Any) -> None:
        self.inner = inner
        self.bus_off = False
        self.dropped = 0
        self.channel_info = getattr(inner, "channel_info", "plant CAN")
        super().__init__(channel=self.channel_info, **kwargs)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self.inner.recv(timeout)
        if not self.bus_off:
            return msg, False
        while msg is not None:  # drain: the controller is off the bus
            self.dropped += 1
            msg = self.inner.recv(0.0)
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.bus_off:
            raise can.CanOperationError("bus-off")
        self.inner.send(msg, timeout)

    def shutdown(self) -> None:
        with contextlib.suppress(can.CanError, OSError):
            self.inner.shutdown()
        super().shutdown()


class CanLink:
    """The opened plant side of the link.

    Parameters
    ----------
    choice : CanChoice
        From :func:`resolve`.
    bitrate : int
        CAN bit rate, bit/s (reported to the daemon's options; vcan ignores it).

    Attributes
    ----------
    bus : can.BusABC
        What the ESC emulator reads and writes (a :class:`BusOffGate`).
    """

    def __init__(self, choice: CanChoice, bitrate: int = 1_000_000) -> None:
        self.choice = choice
        self.bitrate = bitrate
        self._symlink: Path | None = None
        if choice.kind == "socketcan":
            try:
                inner = can.Bus(interface="socketcan", channel=choice.channel)
            except (can.CanError, OSError, ValueError) as exc:
                raise OSError(f"cannot open socketcan {choice.channel!r}: {exc}") from exc
            self.daemon_channel = choice.channel
        elif choice.kind == "slcan-tcp":
            host, _, port = choice.channel.rpartition(":")
            inner = SlcanSocketDeviceBus(host or "127.0.0.1", int(port))
            self.daemon_channel = f"socket://{inner.host}:{inner.port}"
        elif choice.kind == "slcan-pty":
            pty = open_pty()
            link = Path(choice.channel)
            link.parent.mkdir(parents=True, exist_ok=True)
            with contextlib.suppress(FileNotFoundError):
                link.unlink()
            os.symlink(pty.slave_path, link)
            self._symlink = link
            inner = PtySlcanDeviceBus(pty)
            self.daemon_channel = str(link)
        else:
            raise ValueError(f"unknown CAN transport {choice.kind!r}")
        self.inner = inner
        self.bus = BusOffGate(inner)

    @property
    def label(self) -> str:
        """What the plant prints at start, e.g. ``vcan0 (socketcan)``."""
        if self.choice.kind == "socketcan":
            return f"{self.choice.channel} (socketcan)"
        if self.choice.kind == "slcan-tcp":
            return f"slcan over {self.daemon_channel}"
        return f"slcan over pty {self.daemon_channel}"

    def daemon_options(self) -> dict[str, Any]:
        """The daemon's thruster options that reach this link (merge into thrusters.options)."""
        if self.choice.kind == "socketcan":
            return {"interface": "socketcan", "channel": self.daemon_channel}
        # python-can's slcan with a buffered reader: the stock one reads a byte per call
        return {"interface": "auv_slcan", "channel": self.daemon_channel, "bitrate": self.bitrate}

    @property
    def bus_off(self) -> bool:
        return self.bus.bus_off

    def set_bus_off(self, on: bool) -> None:
        """Enter or leave bus-off: stop delivering and acknowledging frames; on SocketCAN also
        send an error frame (CAN_ERR_BUSOFF, then CAN_ERR_RESTARTED) for the daemon to see."""
        if on == self.bus.bus_off:
            return
        if hasattr(self.inner, "bus_off"):
            self.inner.bus_off = on
        if self.choice.kind == "socketcan":
            err = can.Message(
                is_error_frame=True,
                arbitration_id=CAN_ERR_BUSOFF if on else CAN_ERR_RESTARTED,
                is_extended_id=False,
                dlc=8,
                data=bytes(8),
            )
            with contextlib.suppress(can.CanError, OSError, ValueError):
                self.inner.send(err, timeout=0.01)
        self.bus.bus_off = on

    def close(self) -> None:
        """Shut the bus down and remove the pty symlink (idempotent)."""
        with contextlib.suppress(can.CanError, OSError):
            self.bus.shutdown()
        if self._symlink is not None:
            with contextlib.suppress(OSError):
                if self._symlink.is_symlink():
                    self._symlink.unlink()
            self._symlink = None
