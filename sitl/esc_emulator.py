"""DroneCAN ESCs on the plant side of the CAN bus, driven by ``step(now)`` (no threads).

:class:`EscEmulator` reads ``esc.RawCommand`` transfers from any node (reassembled, CRC and
toggle checked by :mod:`drivers.thrusters.dronecan_codec`), keeps the latest command of each ESC,
turns it into thrust with the curve's inverse, and publishes ``esc.Status`` and ``NodeStatus`` for
each ESC from its own node id (``base_node_id + esc_index``), as separate ESC boards would.
ESCs in :attr:`EscEmulator.silent` stop answering (no Status, no NodeStatus) but still obey;
ESCs in :attr:`EscEmulator.dead` neither answer nor obey; ESCs in :attr:`EscEmulator.stuck`
keep the command they had when they got stuck and still answer (fault scenarios).

Spin-up (:mod:`sitl.thruster_model`): with ``spinup_tau_s`` > 0 the thrust and the rpm of each
thruster follow the command it obeys through a first-order lag, on the curve's own map (dead
band included); 0 is an instantaneous thruster.

Command timeout: an ESC stops when its last command is older than ``command_timeout_s``. A
command's age is counted from when it reached the bus, on ``arrival_clock`` when one is given (the
shared clock of the SITL): a plant that fell behind that clock and integrates the missed time in
one go drains the commands sent meanwhile at its first step, and must not count the time it
integrates after it as time without commands.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import can

from drivers.errors import FrameError
from drivers.thrusters import dronecan_codec as codec
from drivers.thrusters.curve import ThrustCurve, raw_to_command
from sitl.devices.encoders import encode_esc_status
from sitl.thruster_model import lag_factor


@dataclass(slots=True)
class _Esc:
    raw: int = 0
    t_cmd: float = -math.inf
    temperature_K: float = 288.15
    next_status: float = 0.0
    next_node_status: float = 0.0
    tid_status: int = 0
    tid_node: int = 0
    t_last_step: float | None = None
    thrust: float = 0.0  # N, lagged
    u: float = 0.0  # normalised command, lagged (the rotor speed / max_rpm)


class EscEmulator:
    """A set of DroneCAN ESCs on a python-can bus.

    Parameters
    ----------
    bus : can.BusABC
        The bus (``virtual``, ``socketcan``, or :class:`sitl.slcan_bridge.SlcanDeviceBus`).
    esc_indices : iterable of int
        ESC indices emulated (positions in ``RawCommand.cmd``), default 0..7.
    curves : ThrustCurve or mapping of int to ThrustCurve, optional
        Curve per ESC index (one shared by default, T200-like).
    base_node_id : int
        ESC ``i`` publishes from node ``base_node_id + i``.
    status_rate_hz : float
        ``esc.Status`` rate per ESC, Hz.
    node_status_rate_hz : float
        ``NodeStatus`` rate per ESC, Hz (DroneCAN nodes publish it at 1 Hz).
    command_timeout_s : float
        An ESC whose last command is older than this stops (thrust 0), s.
    arrival_clock : callable, optional
        The time a command that is read now reached the bus, s, on the clock ``step`` is given
        (the SITL's shared clock, which a plant behind it has not reached yet; default: the
        step's own time).
    supply_voltage : float
        Battery voltage at no load, V.
    max_rpm : float
        Shaft speed at command ±1, rev/min.
    max_current : float
        Current at command ±1, A.
    water_temperature_c : float
        Ambient temperature, °C.
    """

    def __init__(
        self,
        bus: can.BusABC,
        esc_indices: Iterable[int] = range(8),
        curves: ThrustCurve | Mapping[int, ThrustCurve] | None = None,
        *,
        base_node_id: int = 20,
        status_rate_hz: float = 20.0,
        node_status_rate_hz: float = 1.0,
        command_timeout_s: float = 0.5,
        supply_voltage: float = 16.0,
        max_rpm: float = 3800.0,
        max_current: float = 23.8,
        water_temperature_c: float = 15.0,
        source_resistance_ohm: float = 0.02,
        spinup_tau_s: float = 0.0,
        arrival_clock: Callable[[], float] | None = None,
    ) -> None:
        self.bus = bus
        self._arrival_clock = arrival_clock
        self.esc_indices = tuple(esc_indices)
        if not self.esc_indices or any(not 0 <= e < codec.RAW_COMMAND_MAX_LEN for e in self.esc_indices):
            raise ValueError(f"esc_indices must be in 0..19, got {self.esc_indices}")
        if base_node_id + max(self.esc_indices) > 127 or base_node_id < 1:
            raise ValueError(f"node ids base_node_id + index must fit in 1..127, got base {base_node_id}")
        if isinstance(curves, Mapping):
            self.curves = {e: curves.get(e, ThrustCurve()) for e in self.esc_indices}
        else:
            shared = curves or ThrustCurve()
            self.curves = {e: shared for e in self.esc_indices}
        self.base_node_id = base_node_id
        self.status_period_s = 1.0 / status_rate_hz if status_rate_hz > 0 else math.inf
        self.node_status_period_s = 1.0 / node_status_rate_hz if node_status_rate_hz > 0 else math.inf
        self.command_timeout_s = command_timeout_s
        self.supply_voltage = supply_voltage
        self.max_rpm = max_rpm
        self.max_current = max_current
        self.water_temperature_K = water_temperature_c + 273.15
        self.source_resistance_ohm = source_resistance_ohm
        if not 0.0 <= spinup_tau_s <= 5.0:
            raise ValueError(f"spinup_tau_s must be in [0, 5] s, got {spinup_tau_s}")
        self.spinup_tau_s = spinup_tau_s
        self.silent: set[int] = set()
        """ESC indices that stop publishing Status and NodeStatus (telemetry lost, motor runs)."""
        self.dead: set[int] = set()
        """ESC indices that neither publish nor obey (thrust 0)."""
        self.stuck: set[int] = set()
        """ESC indices that ignore new commands (keep the last one) but still publish."""
        self.error_count: dict[int, int] = dict.fromkeys(self.esc_indices, 0)
        """Reported ``error_count`` per ESC; a scenario may raise it."""
        self.transfers_received = 0
        self.bad_frames = 0
        self.frames_sent = 0
        self.send_errors = 0
        self.last_source_node_id: int | None = None
        self._esc = {e: _Esc(temperature_K=self.water_temperature_K) for e in self.esc_indices}
        self._rx = codec.TransferReassembler({codec.RAW_COMMAND_DTID: codec.RAW_COMMAND_SIGNATURE})
        self._t0: float | None = None
        self._now = 0.0

    # ------------------------------------------------------------------ state

    def _active_raw(self, e: int) -> int:
        s = self._esc[e]
        if e in self.dead or (e not in self.stuck and self._now - s.t_cmd > self.command_timeout_s):
            return 0
        return s.raw

    def raw_command(self, esc_index: int) -> int:
        """Latest RawCommand value the ESC obeys (0 when dead or its command timed out)."""
        return self._active_raw(esc_index)

    def command(self, esc_index: int) -> float:
        """Latest normalised command the ESC obeys, in [-1, 1]."""
        return float(raw_to_command(self._active_raw(esc_index)))

    def steady_thrust(self, esc_index: int) -> float:
        """Thrust the thruster settles to under the command it obeys (its curve's map), N."""
        return float(self.curves[esc_index].thrust_from_raw(self._active_raw(esc_index)))

    def thrust(self, esc_index: int) -> float:
        """Thrust of the ESC's thruster now, N: the steady thrust through the spin-up lag."""
        if self.spinup_tau_s <= 0.0:
            return self.steady_thrust(esc_index)
        return self._esc[esc_index].thrust

    def _spun(self, e: int) -> float:
        """Normalised rotor speed (rpm / max_rpm) now."""
        return self.command(e) if self.spinup_tau_s <= 0.0 else self._esc[e].u

    def thrusts(self, esc_indices: Iterable[int] | None = None) -> tuple[float, ...]:
        """Thrusts, N, for ``esc_indices`` (default: all emulated, in order)."""
        return tuple(self.thrust(e) for e in (self.esc_indices if esc_indices is None else esc_indices))

    def status_message(self, esc_index: int) -> codec.EscStatusMessage:
        """The ``esc.Status`` the ESC would publish now (wire units)."""
        u = self._spun(esc_index)
        total_current = sum(self._current(e) for e in self.esc_indices)
        return codec.EscStatusMessage(
            error_count=self.error_count[esc_index],
            voltage=self.supply_voltage - self.source_resistance_ohm * total_current,
            current=self._current(esc_index),
            temperature=self._esc[esc_index].temperature_K,
            rpm=int(round(self.max_rpm * u)),
            power_rating_pct=int(round(100 * abs(u))),
            esc_index=esc_index,
        )

    def _current(self, e: int) -> float:
        u = self._spun(e)
        return 0.05 + self.max_current * abs(u) ** 2  # idle electronics + roughly P ∝ u²

    # ------------------------------------------------------------------ step

    def step(self, now: float) -> None:
        """Drain received frames, update temperatures, publish what is due at ``now`` (s)."""
        if self._t0 is None:
            self._t0 = now
            for s in self._esc.values():
                s.next_status = s.next_node_status = now
        self._now = now
        self._receive(now)
        for e in self.esc_indices:
            s = self._esc[e]
            dt = 0.0 if s.t_last_step is None else max(0.0, now - s.t_last_step)
            s.t_last_step = now
            if self.spinup_tau_s > 0.0:
                a = lag_factor(dt, self.spinup_tau_s)
                s.thrust += (self.steady_thrust(e) - s.thrust) * a
                s.u += (self.command(e) - s.u) * a
            # first-order heating toward ambient + k·I², time constant 60 s
            target = self.water_temperature_K + 0.05 * self._current(e) ** 2
            s.temperature_K += (target - s.temperature_K) * min(1.0, dt / 60.0)
            if e in self.silent or e in self.dead:
                continue
            node = self.base_node_id + e
            if now >= s.next_status:
                s.next_status = max(s.next_status + self.status_period_s, now)
                self._send(encode_esc_status(self.status_message(e), node, s.tid_status))
                s.tid_status = (s.tid_status + 1) & 0x1F
            if now >= s.next_node_status:
                s.next_node_status = max(s.next_node_status + self.node_status_period_s, now)
                health = codec.HEALTH_OK if self.error_count[e] == 0 else codec.HEALTH_WARNING
                ns = codec.NodeStatus(uptime_sec=int(now - self._t0), health=health)
                self._send(codec.encode_node_status(ns, node, s.tid_node))
                s.tid_node = (s.tid_node + 1) & 0x1F

    def _receive(self, now: float) -> None:
        arrived = None  # read from the clock once, at the first transfer
        for _ in range(4096):
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            if msg.is_error_frame or not msg.is_extended_id or msg.is_remote_frame:
                continue
            try:
                transfer = self._rx.feed(msg.arbitration_id, msg.data)
                if transfer is None:
                    continue
                cmd = codec.decode_raw_command_payload(transfer.payload)
            except FrameError:
                self.bad_frames += 1
                continue
            self.transfers_received += 1
            self.last_source_node_id = transfer.source_node_id
            if arrived is None:
                arrived = now if self._arrival_clock is None else max(now, self._arrival_clock())
            for e in self.esc_indices:
                if e < len(cmd) and e not in self.stuck:
                    self._esc[e].raw = cmd[e]
                    self._esc[e].t_cmd = arrived

    def _send(self, frames: list[codec.Frame]) -> None:
        for f in frames:
            try:
                self.bus.send(can.Message(arbitration_id=f.can_id, is_extended_id=True, data=f.data), timeout=0.01)
            except (can.CanError, OSError):
                self.send_errors += 1
                return
            self.frames_sent += 1
