"""Eight thrusters behind DroneCAN ESCs on a python-can bus.

Out: one ``uavcan.equipment.esc.RawCommand`` transfer (3 CAN frames) per :meth:`command` call,
plus our ``NodeStatus`` heartbeat at 1 Hz, all of a call's frames in one write on a bus that can
batch them (``auv_slcan``: one slcan buffer, never blocking). In: ``esc.Status`` from each ESC,
drained by the non-blocking :meth:`poll`.

Bus errors (``can.CanError``, ``OSError``, send timeouts, bus-off error frames) are counted in
:attr:`DroneCanThrusters.stats` and shown by :attr:`DroneCanThrusters.bus_ok`; they are never
raised out of :meth:`command`, :meth:`zero` or :meth:`poll`, which the daemon calls every cycle.
Our house rule holds on every exit path: :meth:`shutdown` commands zero thrust before it closes
the bus.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, Literal

import can

from drivers.errors import DriverConfigError, FrameError, TransportError
from drivers.thrusters import dronecan_codec as codec
from drivers.thrusters.base import N_THRUSTERS, EscStatus, ThrusterOptions, Thrusters
from drivers.thrusters.curve import RAW_MAX

__all__ = ["DEFAULTS", "DroneCanOptions", "DroneCanThrusters", "EscStatus", "ThrusterStats"]

log = logging.getLogger(__name__)

CAN_ERR_BUSOFF = 0x0040
"""Error class bit of a SocketCAN error frame (``linux/can/error.h``): the controller went bus-off."""
CAN_ERR_RESTARTED = 0x0100
"""Error class bit: the controller restarted after bus-off."""

INTERFACES = ("socketcan", "virtual", "slcan", "auv_slcan")  # auv_slcan: drivers.thrusters.slcan_fast
SLCAN = ("slcan", "auv_slcan")


@dataclass(slots=True)
class ThrusterStats:
    """Counters of a :class:`DroneCanThrusters` (a snapshot is returned by ``stats``).

    Attributes
    ----------
    frames_sent : int
        CAN frames accepted by the bus.
    transfers_sent : int
        Complete RawCommand transfers sent.
    send_errors : int
        Failed ``bus.send`` calls (CanError, OSError, timeouts) and commands while closed.
    bus_off_events : int
        Bus-off error frames received.
    error_frames : int
        Other CAN error frames received.
    status_frames : int
        ``esc.Status`` transfers decoded (each is 3 CAN frames).
    bad_frames : int
        DroneCAN frames that failed reassembly (toggle, CRC, sequence) or decoding.
    recv_errors : int
        Failed ``bus.recv`` calls.
    nonfinite_inputs : int
        NaN/inf thrusts replaced by zero.
    clamped : int
        Thrust requests outside the curve's range (clamped).
    unknown_esc : int
        ``esc.Status`` messages from an ESC index no thruster maps to.
    frames_dropped : int
        Frames a batching bus dropped, oldest first, because the adapter did not take them in time
        (``auv_slcan``'s bounded send queue).
    """

    frames_sent: int = 0
    transfers_sent: int = 0
    send_errors: int = 0
    bus_off_events: int = 0
    error_frames: int = 0
    status_frames: int = 0
    bad_frames: int = 0
    recv_errors: int = 0
    nonfinite_inputs: int = 0
    clamped: int = 0
    unknown_esc: int = 0
    frames_dropped: int = 0


@dataclass(frozen=True, slots=True)
class DroneCanOptions(ThrusterOptions):
    """Options of :class:`DroneCanThrusters` (plus those of :class:`ThrusterOptions`).

    Attributes
    ----------
    interface : {"socketcan", "virtual", "slcan", "auv_slcan"}
        python-can interface.
    channel : str
        python-can channel ("vcan0", a virtual channel name, or the slcan serial/pty path).
    bitrate : int
        CAN bit rate, bit/s (used by slcan; SocketCAN takes it from ``ip link``).
    node_id : int
        Our DroneCAN node id, 1..127.
    esc_indices : sequence of 8 int
        ``esc_indices[i]`` is the ESC index (position in ``RawCommand.cmd``, 0..19) of thruster i.
    send_timeout_s : float
        Timeout of each ``bus.send``, s.
    priority : int
        DroneCAN priority of RawCommand, 0 (highest) .. 31.
    heartbeat_period_s : float
        Period of our NodeStatus, s; 0 disables it.
    sleep_after_open_s : float
        slcan only: wait after opening the serial port (python-can's own default is 2 s, for
        adapters that reset on open), s.
    max_frames_per_poll : int
        Bound on the frames one :meth:`DroneCanThrusters.poll` drains.
    """

    interface: Literal["socketcan", "virtual", "slcan", "auv_slcan"] = "socketcan"
    channel: str = "can0"
    bitrate: int = 1_000_000
    node_id: int = 10
    esc_indices: Any = tuple(range(N_THRUSTERS))
    send_timeout_s: float = 0.005
    priority: int = codec.PRIORITY_HIGH
    heartbeat_period_s: float = 1.0
    sleep_after_open_s: float = 0.0
    max_frames_per_poll: int = 512

    def __post_init__(self) -> None:
        ThrusterOptions.__post_init__(self)
        if not self.channel:
            raise DriverConfigError(f"option 'channel' must be a non-empty string, got {self.channel!r}")
        for name, lo, hi in (
            ("bitrate", 10_000, 1_000_000),
            ("node_id", 1, 127),
            ("priority", 0, 31),
            ("max_frames_per_poll", 1, 100_000),
            ("send_timeout_s", 0.0, 1.0),
            ("heartbeat_period_s", 0.0, 60.0),
            ("sleep_after_open_s", 0.0, 10.0),
        ):
            if not lo <= getattr(self, name) <= hi:
                raise DriverConfigError(f"option {name!r} must be in [{lo}, {hi}], got {getattr(self, name)!r}")
        esc = self.esc_indices
        if isinstance(esc, str) or not isinstance(esc, Sequence) or len(esc) != N_THRUSTERS:
            raise DriverConfigError(f"option 'esc_indices' must be {N_THRUSTERS} integers, got {esc!r}")
        for i, e in enumerate(esc):
            if isinstance(e, bool) or not isinstance(e, int) or not 0 <= e < codec.RAW_COMMAND_MAX_LEN:
                raise DriverConfigError(
                    f"option 'esc_indices[{i}]' must be an integer in [0, {codec.RAW_COMMAND_MAX_LEN - 1}], got {e!r}"
                )
        if len(set(esc)) != N_THRUSTERS:
            raise DriverConfigError(f"option 'esc_indices' must be distinct, got {list(esc)}")
        object.__setattr__(self, "esc_indices", tuple(esc))


DEFAULTS: dict[str, Any] = {f.name: f.default for f in fields(DroneCanOptions)}
"""Option names and defaults (see :class:`DroneCanOptions`)."""


def _slcan_pending(bus: can.BusABC) -> bool:
    """True when python-can's slcan bus has unread serial bytes (its ``recv`` may return None early)."""
    pending = getattr(bus, "pending", None)
    if pending is not None:  # drivers.thrusters.slcan_fast: the port was drained by the last read
        return bool(pending())
    port = getattr(bus, "serialPortOrig", None)
    if b"\r" in getattr(bus, "_buffer", b""):  # a buffered reader holds a complete line already
        return True
    try:
        return port is not None and port.in_waiting > 0
    except (OSError, ValueError):
        return False


class DroneCanThrusters(Thrusters):
    """Eight thrusters commanded with DroneCAN ``esc.RawCommand``.

    Parameters
    ----------
    name : str
        Instance name, for logs and errors.
    options : dict
        :class:`DroneCanOptions` (all optional; an unknown key is a :class:`DriverConfigError`
        naming it).
    clock : callable, optional
        Monotonic time source, s. Defaults to :func:`time.monotonic`.
    """

    Options = DroneCanOptions
    options: DroneCanOptions  # what Thrusters.__init__ parses with Options

    def __init__(self, name: str, options: Mapping[str, Any] | None = None, clock: Callable[[], float] | None = None):
        super().__init__(name, options, clock)
        o = self.options
        self.interface: str = o.interface
        self.channel: str = o.channel
        self.bitrate: int = o.bitrate
        self.node_id: int = o.node_id
        self.status_timeout_s: float = o.status_timeout_s
        self.send_timeout_s: float = o.send_timeout_s
        self.priority: int = o.priority
        self.heartbeat_period_s: float = o.heartbeat_period_s
        self.sleep_after_open_s: float = o.sleep_after_open_s
        self.max_frames_per_poll: int = o.max_frames_per_poll
        self.esc_indices: tuple[int, ...] = o.esc_indices
        self._thruster_of_esc = {e: i for i, e in enumerate(self.esc_indices)}
        self._cmd_len = max(self.esc_indices) + 1
        self._bus: can.BusABC | None = None
        self._stats = ThrusterStats()
        self._bus_ok = False
        self._status: list[EscStatus | None] = [None] * N_THRUSTERS
        self._nodes: dict[int, tuple[float, codec.NodeStatus]] = {}
        self._rx = codec.TransferReassembler(
            {
                codec.ESC_STATUS_DTID: codec.ESC_STATUS_SIGNATURE,
                codec.NODE_STATUS_DTID: codec.NODE_STATUS_SIGNATURE,
            }
        )
        self._tid_cmd = 0
        self._tid_hb = 0
        self._t_open = 0.0
        self._next_hb = 0.0

    # ------------------------------------------------------------------ lifecycle

    def open(self) -> None:
        """Create the python-can bus (idempotent).

        Raises
        ------
        TransportError
            python-can could not open the interface (raised from the underlying error).
        """
        if self._bus is not None:
            return
        kwargs: dict[str, Any] = {"interface": self.interface, "channel": self.channel}
        if self.interface in SLCAN:
            kwargs.update(bitrate=self.bitrate, sleep_after_open=self.sleep_after_open_s)
        elif self.interface == "virtual":
            kwargs.update(bitrate=self.bitrate)
        try:
            self._bus = can.Bus(**kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise TransportError(f"{self.name}: cannot open {self.interface} bus {self.channel!r}: {exc}") from exc
        self._bus_ok = True
        self._rx.reset()
        self._t_open = self._clock()
        self._next_hb = self._t_open

    def attach_bus(self, bus: can.BusABC) -> None:
        """Use an already created bus instead of :meth:`open` (tests, stubs, shared buses).

        The driver owns the bus from now on: :meth:`shutdown` closes it.
        """
        if self._bus is not None:
            raise TransportError(f"{self.name}: a bus is already open")
        self._bus = bus
        self._bus_ok = True
        self._rx.reset()
        self._t_open = self._clock()
        self._next_hb = self._t_open

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`shutdown`."""
        return self._bus is not None

    def _close(self) -> None:
        bus, self._bus = self._bus, None
        self._bus_ok = False
        if bus is None:
            return
        try:
            bus.shutdown()
        except (can.CanError, OSError) as exc:
            log.warning("%s: error closing the CAN bus: %s", self.name, exc)

    # ------------------------------------------------------------------ commands

    @property
    def stats(self) -> ThrusterStats:
        """A snapshot of the counters."""
        return replace(self._stats)

    @property
    def bus_ok(self) -> bool:
        """False after a send/receive error or a bus-off frame, until the next successful transfer."""
        return self._bus is not None and self._bus_ok

    def raw_commands(self, thrusts_N: Sequence[float]) -> tuple[int, ...]:
        """Thrusts → per-thruster RawCommand values, without sending (NaN/inf → 0, not counted)."""
        vals = [float(x) for x in thrusts_N]
        if len(vals) != N_THRUSTERS:
            raise ValueError(f"{self.name}: expected {N_THRUSTERS} thrusts, got {len(vals)}")
        return tuple(int(c.raw(v if math.isfinite(v) else 0.0)) for c, v in zip(self.curves, vals, strict=True))

    def command(self, thrusts_N: Sequence[float]) -> None:
        """Send one RawCommand for the eight thrusters.

        Parameters
        ----------
        thrusts_N : sequence of 8 float
            Thrust per thruster, N. NaN/inf are sent as zero (counted in ``nonfinite_inputs``);
            values outside a curve's range are clamped (counted in ``clamped``).

        Raises
        ------
        ValueError
            Not exactly eight values (a caller bug, not a bus error).
        """
        vals = [float(x) for x in thrusts_N]
        if len(vals) != N_THRUSTERS:
            raise ValueError(f"{self.name}: expected {N_THRUSTERS} thrusts, got {len(vals)}")
        for i, v in enumerate(vals):
            if not math.isfinite(v):
                self._stats.nonfinite_inputs += 1
                vals[i] = 0.0
            elif not -self.curves[i].max_reverse_N <= v <= self.curves[i].max_forward_N:
                self._stats.clamped += 1
        self._send_raw(self.raw_commands(vals))

    def zero(self) -> None:
        """Send a zero RawCommand (all ESCs stop)."""
        self._send_raw((0,) * N_THRUSTERS)

    def _send_raw(self, raw: tuple[int, ...]) -> None:
        cmd = [0] * self._cmd_len
        for i, e in enumerate(self.esc_indices):
            cmd[e] = raw[i]
        frames = codec.encode_raw_command(cmd, self.node_id, self._tid_cmd, self.priority)
        self._tid_cmd = (self._tid_cmd + 1) & 0x1F
        if self._send_frames(frames + self._heartbeat_frames()):  # one write per cycle
            self._stats.transfers_sent += 1
            self._sent([r / RAW_MAX for r in raw])

    def _send_frames(self, frames: list[codec.Frame]) -> bool:
        bus = self._bus
        if bus is None:
            self._stats.send_errors += 1
            return False
        batch = getattr(bus, "send_batch", None)
        if batch is not None:
            fast = getattr(bus, "send_frames", None)  # drivers.thrusters.slcan_fast: no can.Message per frame
            try:
                if fast is not None:
                    dropped = fast(frames)
                else:
                    dropped = batch(
                        [can.Message(arbitration_id=f.can_id, is_extended_id=True, data=f.data) for f in frames]
                    )
            except (can.CanError, OSError) as exc:
                self._stats.send_errors += 1
                if self._bus_ok:
                    log.warning("%s: CAN send failed: %s", self.name, exc)
                self._bus_ok = False
                return False
            self._stats.frames_sent += len(frames)
            self._stats.frames_dropped += dropped
            # frames dropped to make room: the adapter is not keeping up, like a send timeout
            # (debounced by the daemon's thruster_fault_time, not a fault at once)
            self._bus_ok = not dropped
            return True
        for f in frames:
            msg = can.Message(arbitration_id=f.can_id, is_extended_id=True, data=f.data)
            try:
                bus.send(msg, timeout=self.send_timeout_s)
            except (can.CanError, OSError) as exc:
                # The rest of the transfer is dropped; receivers discard the partial one.
                self._stats.send_errors += 1
                if self._bus_ok:
                    log.warning("%s: CAN send failed: %s", self.name, exc)
                self._bus_ok = False
                return False
            self._stats.frames_sent += 1
        self._bus_ok = True
        return True

    def _heartbeat_frames(self) -> list[codec.Frame]:
        """Our NodeStatus frames when one is due, else none."""
        if self.heartbeat_period_s <= 0.0 or self._bus is None:
            return []
        now = self._clock()
        if now < self._next_hb:
            return []
        self._next_hb = max(self._next_hb + self.heartbeat_period_s, now)
        health = codec.HEALTH_OK if self._bus_ok else codec.HEALTH_WARNING
        msg = codec.NodeStatus(uptime_sec=int(max(0.0, now - self._t_open)), health=health)
        frames = codec.encode_node_status(msg, self.node_id, self._tid_hb)
        self._tid_hb = (self._tid_hb + 1) & 0x1F
        return frames

    def _maybe_heartbeat(self) -> None:
        frames = self._heartbeat_frames()
        if frames:
            self._send_frames(frames)

    # ------------------------------------------------------------------ receive

    def poll(self) -> int:
        """Drain received frames without blocking; decode ``esc.Status`` and ``NodeStatus``.

        Returns
        -------
        int
            Number of ``esc.Status`` messages decoded in this call.
        """
        bus = self._bus
        if bus is None:
            return 0
        decoded = 0
        fast = getattr(bus, "recv_frames", None)  # drivers.thrusters.slcan_fast: no can.Message per frame
        if fast is not None:
            try:
                frames = fast(self.max_frames_per_poll)
            except (can.CanError, OSError) as exc:
                self._stats.recv_errors += 1
                if self._bus_ok:
                    log.warning("%s: CAN receive failed: %s", self.name, exc)
                self._bus_ok = False
                frames = []
            for f in frames:
                if f is None:
                    self._stats.bad_frames += 1
                else:
                    decoded += self._handle_frame(*f)
            self._maybe_heartbeat()
            return decoded
        for _ in range(self.max_frames_per_poll):
            try:
                msg = bus.recv(timeout=0.0)
            except ValueError:  # a garbled line from an slcan adapter (python-can's hex parse): bad bytes
                self._stats.bad_frames += 1
                continue
            except (can.CanError, OSError) as exc:
                self._stats.recv_errors += 1
                if self._bus_ok:
                    log.warning("%s: CAN receive failed: %s", self.name, exc)
                self._bus_ok = False
                break
            if msg is None:
                if self.interface in SLCAN and _slcan_pending(bus):
                    continue  # python-can's slcan returns None for each ack line ("Z\r")
                break
            decoded += self._handle(msg)
        self._maybe_heartbeat()
        return decoded

    def _handle(self, msg: can.Message) -> int:
        if msg.is_error_frame:
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self._stats.bus_off_events += 1
                self._bus_ok = False
                log.warning("%s: CAN bus-off", self.name)
            elif msg.arbitration_id & CAN_ERR_RESTARTED:
                self._bus_ok = True
            else:
                self._stats.error_frames += 1
            return 0
        if not msg.is_extended_id or msg.is_remote_frame or msg.is_fd:
            return 0
        return self._handle_frame(msg.arbitration_id, msg.data)

    def _handle_frame(self, can_id: int, data: bytes | bytearray) -> int:
        """One extended-id data frame: feed the reassembler, decode what completes (1: a status)."""
        try:
            transfer = self._rx.feed(can_id, data)
            if transfer is None:
                return 0
            if transfer.dtid == codec.NODE_STATUS_DTID:
                self._nodes[transfer.source_node_id] = (
                    self._clock(),
                    codec.decode_node_status_payload(transfer.payload),
                )
                return 0
            status = codec.decode_esc_status_payload(transfer.payload)
        except FrameError:
            self._stats.bad_frames += 1
            return 0
        self._stats.status_frames += 1
        thruster = self._thruster_of_esc.get(status.esc_index)
        if thruster is None:
            self._stats.unknown_esc += 1
            return 0
        prev = self._status[thruster]
        self._status[thruster] = EscStatus(
            t=self._clock(),
            rpm=status.rpm,
            voltage=status.voltage,
            current=status.current,
            temperature_c=status.temperature - 273.15,
            error_count=status.error_count,
            power_rating_pct=status.power_rating_pct,
            esc_index=status.esc_index,
            source_node_id=transfer.source_node_id,
            seq=(prev.seq if prev is not None else 0) + 1,
        )
        return 1

    def status(self) -> tuple[EscStatus | None, ...]:
        """Latest status per thruster 0..7 (None until the first ``esc.Status`` of its ESC)."""
        return tuple(self._status)

    def nodes(self) -> dict[int, tuple[float, codec.NodeStatus]]:
        """NodeStatus heard per source node id: ``{node_id: (t, NodeStatus)}``."""
        return dict(self._nodes)
