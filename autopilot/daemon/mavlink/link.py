"""The MAVLink link: endpoints, streams, dispatch, failsafes, signing, tlog.

Usage (on the daemon's event loop)::

    link = Link(cfg.daemon.mavlink, vehicle, cfg.daemon.safety, clock, state_dir=cfg.daemon.state_dir)
    await link.start()      # opens every endpoint; raises EndpointError / SigningError
    ...
    await link.aclose()     # persists the signing state, closes endpoints and the tlog

The link runs its own tasks: a ticker every ``tick_period`` s (streams, STATUSTEXT of the
vehicle's events, the GCS-loss and setpoint-loss failsafes, paced parameter lists, signing
state persistence) and an input worker. Input is queued by the transports (bounded; overflow
dropped and counted) and parsed by the worker within a time budget per loop iteration, so a
flood of datagrams cannot starve the control loop. Nothing here blocks: disk work (tlog,
signing state, a new key) runs in threads.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from autopilot.control.modes import Mode
from autopilot.daemon.durable import atomic_write, clean_temp_files
from autopilot.daemon.mavlink import commands, ftp, missions, paramproto
from autopilot.daemon.mavlink import signing as sg
from autopilot.daemon.mavlink import telemetry as tm
from autopilot.daemon.mavlink.codec import Codec
from autopilot.daemon.mavlink.dialect import mavlink as M
from autopilot.daemon.mavlink.errors import SigningError
from autopilot.daemon.mavlink.failsafe import GcsWatchdog, SetpointWatchdog
from autopilot.daemon.mavlink.setpoints import SetpointRejected, parse_local_ned
from autopilot.daemon.mavlink.settings import DEFAULT_RATES, MavlinkConfig
from autopilot.daemon.mavlink.stats import LinkStats
from autopilot.daemon.mavlink.tlog import TlogWriter
from autopilot.daemon.mavlink.transport import make_transport

log = logging.getLogger(__name__)

INPUT_QUEUE = 1024  # datagrams waiting to be parsed (all endpoints)
MAX_HELD = 64  # signed packets waiting for the replay lease to reach the disk
WORK_BUDGET = 0.004  # s of parsing per loop iteration before yielding
PARAMS_PER_TICK = 20
MAX_IDLE = 0.1  # s: the ticker runs at least this often (failsafes, events, missions) when no stream is due
STATUSTEXT_HOLDOFF = 1.0  # s between repeats of the same text


@dataclass(frozen=True)
class Request:
    """Where a message came from: the endpoint, the UDP address, its sender ids."""

    ep: Endpoint
    addr: object
    sysid: int
    compid: int
    signed: bool

    @property
    def source(self) -> str:
        return f"mavlink {self.ep.cfg.label} {self.sysid}/{self.compid}"


class Endpoint:
    """One configured endpoint: transport, its own pymavlink parser/packer, stats, rates."""

    def __init__(self, index: int, cfg, link: Link):
        self.index = index
        self.cfg = cfg
        self.link = link
        self.stats = LinkStats()
        self.codec = Codec(link.config.system_id, link.config.component_id, self.stats, datagram=cfg.kind != "serial")
        self.transport = make_transport(cfg, self.stats, link._on_data, link.config.max_peers)
        self.rates = {name: link.config.rate(name) for name in set(DEFAULT_RATES) | set(link.config.rates)}
        self.rates["HEARTBEAT"] = 1.0
        self.next_due: dict[str, float] = {}
        self.pack_failed: set[str] = set()
        self.require_signing = link.config.requires_signing(cfg)  # this link's signing policy

    @property
    def trusted(self) -> bool:
        return self.cfg.trusted

    @property
    def local_address(self):
        return self.transport.local_address

    def rate(self, name: str) -> float:
        return self.rates.get(name, 0.0)

    def set_rate(self, name: str, hz: float) -> None:
        self.rates[name] = hz
        self.next_due.pop(name, None)
        self.link.poke()

    def send(self, msg, addr=None) -> None:
        if addr is None and not getattr(self.transport, "has_destination", True):
            return  # a udpin link no ground station has spoken to yet: nothing to pack or log
        try:
            buf = self.codec.encode(msg)
        except Exception:  # a bug in a builder must not kill the link
            self.stats.handler_errors += 1
            if msg.get_type() not in self.pack_failed:  # once per type: a traceback per message costs the loop
                self.pack_failed.add(msg.get_type())
                log.exception("cannot pack %s (logged once; counted in handler_errors)", msg.get_type())
            return
        self.transport.send(buf, addr)
        self.link._tlog_write(buf)


class Link:
    """MAVLink 2 ground-station link over the configured endpoints.

    Parameters
    ----------
    config : MavlinkConfig
    vehicle : VehicleAPI
        The only view of the vehicle (snapshot, requests, events, failsafes, params).
    safety : SafetyConfig
        gcs_timeout / gcs_lost / setpoint_timeout / setpoint_lost. When ``vehicle.params``
        has a ``safety`` attribute (our :class:`~autopilot.daemon.params.ParamStore`), its
        current value is used instead, so FS_* parameter changes apply at once.
    clock : callable
        Daemon time, s (failsafe timing). Streams are paced on the event loop's clock.
    state_dir : str, optional
        Signing key (default location) and replay-protection state; overridden by
        ``config.state_dir`` when that is set.
    tick_period : float
        s between ticks of the link's own ticker task; ``autotick=False`` leaves calling
        :meth:`tick` to the caller.
    """

    def __init__(
        self,
        config: MavlinkConfig,
        vehicle,
        safety,
        clock=time.monotonic,
        *,
        state_dir: str | None = None,
        tick_period: float = 0.02,
        autotick: bool = True,
    ):
        self.config = config
        self.vehicle = vehicle
        self._safety = safety
        self.clock = clock
        sd = config.state_dir or state_dir
        self.state_dir = Path(sd) if sd else None
        self.tick_period = tick_period
        self.autotick = autotick
        self.endpoints = [Endpoint(i, c, self) for i, c in enumerate(config.endpoints)]
        self.gcs = GcsWatchdog()
        self.setpoints = SetpointWatchdog()
        self._inq: collections.deque = collections.deque()
        self._wake: asyncio.Event | None = None
        self._tick_wait: asyncio.Future | None = None  # the ticker's sleep (poke() ends it)
        self._tasks: list[asyncio.Task] = []
        self._param_queue: collections.deque = collections.deque()
        self._param_req: Request | None = None
        self._text_last: dict[str, float] = {}
        self._tlog: TlogWriter | None = (
            TlogWriter(config.tlog, rotate_bytes=config.tlog_rotate_bytes, keep=config.tlog_keep)
            if config.tlog
            else None
        )
        key_path = config.signing.key_file or (str(self.state_dir / sg.DEFAULT_KEY_FILE) if self.state_dir else "")
        self.key_path = Path(key_path) if key_path else None
        self.signing = sg.SigningState(
            self.state_dir / sg.STATE_FILE if self.state_dir else None,
            window=int(2 * config.signing.persist_interval * 100_000),
        )
        self._held: collections.deque = collections.deque()  # signed beyond the lease: (ep, addr, msg)
        self.key: bytes | None = None
        self._persisting = False
        self._persist_task: asyncio.Task | None = None
        self._retry_at = 0.0  # after a failed write of the signing state
        self._next_persist = 0.0
        self._started = False
        self.owned_params = None  # a ParamStore made for us by make_link: closed in aclose
        self.missions = missions.MissionProtocol(self)
        mp = self.missions
        self._handlers: dict[str, Callable[..., None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": commands.handle_command,
            "COMMAND_INT": commands.handle_command,
            "SET_MODE": commands.handle_set_mode,
            "PARAM_REQUEST_LIST": paramproto.request_list,
            "PARAM_REQUEST_READ": paramproto.request_read,
            "PARAM_SET": paramproto.param_set,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint,
            "MISSION_REQUEST_LIST": mp.on_request_list,
            "MISSION_CLEAR_ALL": mp.on_clear_all,
            "MISSION_COUNT": mp.on_count,
            "MISSION_ITEM_INT": mp.on_item,
            "MISSION_ITEM": mp.on_item,
            "MISSION_REQUEST_INT": mp.on_request_item,
            "MISSION_REQUEST": mp.on_request_item,
            "MISSION_SET_CURRENT": mp.on_set_current,
            "FILE_TRANSFER_PROTOCOL": ftp.handle,  # read-only: the component metadata files
            "SETUP_SIGNING": self._on_setup_signing,
        }

    # ------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Load the signing key and state, open the tlog and every endpoint, start tasks.

        Raises
        ------
        SigningError
            The key file is unreadable or malformed, or signing is required without a key.
        EndpointError
            An endpoint cannot be opened (the ones already open are closed again).
        """
        loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        await loop.run_in_executor(None, self.signing.load)
        if self.key_path is not None:  # a SETUP_SIGNING key write cut by a crash
            await loop.run_in_executor(None, clean_temp_files, self.key_path)
        if self.key_path is not None and (self.config.signing.key_file or self.key_path.exists()):
            self.key = await loop.run_in_executor(None, sg.read_key, self.key_path)
        if self.key is None and all(ep.require_signing for ep in self.endpoints):
            raise SigningError(
                "every endpoint requires signing but there is no key (signing.key_file; "
                "auv-autopilot keygen writes one)"
            )
        if self.key is None and any(ep.require_signing for ep in self.endpoints):
            log.warning(
                "no signing key (auv-autopilot keygen writes one): commands on %s are refused",
                ", ".join(ep.cfg.label for ep in self.endpoints if ep.require_signing),
            )
        self._apply_key(self.key)
        if self._tlog is not None:
            await loop.run_in_executor(None, self._tlog.start)
        opened = []
        try:
            for ep in self.endpoints:
                await ep.transport.open()
                opened.append(ep)
        except BaseException:
            for ep in opened:
                await ep.transport.aclose()
            if self._tlog is not None:
                await loop.run_in_executor(None, self._tlog.close)
            raise
        self._started = True
        self._tasks.append(asyncio.create_task(self._worker(), name="mavlink-input"))
        if self.autotick:
            self._tasks.append(asyncio.create_task(self._ticker(), name="mavlink-tick"))
        log.info("mavlink link up on %s", ", ".join(f"{e.cfg.label} {e.local_address}" for e in self.endpoints))

    async def aclose(self) -> None:
        """Stop tasks, persist the signing state, close endpoints and the tlog. Idempotent."""
        if not self._started:
            return
        self._started = False
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):
                pass
        self._tasks.clear()
        loop = asyncio.get_running_loop()
        if self._persist_task is not None and not self._persist_task.done():
            await asyncio.wait([self._persist_task], timeout=5)  # never let an older lease land last
        await self._persist_signing(force=True)
        for ep in self.endpoints:
            await ep.transport.aclose()
        if self._tlog is not None:
            await loop.run_in_executor(None, self._tlog.close)
        if self.owned_params is not None:
            await loop.run_in_executor(None, self.owned_params.close)

    async def __aenter__(self) -> Link:
        await self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.aclose()

    # ------------------------------------------------------------------ public helpers
    @property
    def safety(self):
        return getattr(self.vehicle.params, "safety", None) or self._safety

    def stats_total(self) -> LinkStats:
        total = LinkStats()
        for ep in self.endpoints:
            total.add(ep.stats)
        return total

    def period(self, tel) -> float:
        return float(tel.extra.get("period", 0.1)) if isinstance(tel.extra, dict) else 0.1

    # ------------------------------------------------------------------ sending
    def reply(self, req: Request, msg) -> None:
        """Send to the one peer a request came from."""
        req.ep.send(msg, req.addr)

    def broadcast(self, msg) -> None:
        for ep in self.endpoints:
            ep.send(msg)

    def statustext(self, severity: int, text: str, holdoff: bool = True, *, logged: bool = False) -> None:
        """STATUSTEXT on every link, in ASCII (see :func:`telemetry.ascii_text`); the same text
        goes out at most once per second, whoever sends it (``holdoff`` is kept for callers and
        ignored). A warning or worse that is not already in the daemon's log (``logged``: the
        vehicle's own events are) is logged there once, when it is sent."""
        text = tm.ascii_text(text)
        now = time.monotonic()
        if now - self._text_last.get(text, -1e9) < STATUSTEXT_HOLDOFF:
            return
        if len(self._text_last) > 256:
            self._text_last = {k: t for k, t in self._text_last.items() if now - t < STATUSTEXT_HOLDOFF}
        self._text_last[text] = now
        if not logged and severity <= M.MAV_SEVERITY_WARNING:
            log.warning("%s", text)
        for m in tm.statustext(severity, text):
            self.broadcast(m)

    def queue_param_list(self, req: Request, n: int) -> None:
        self._param_queue = collections.deque(i for i in range(n))
        self._param_req = req
        self.poke()

    def poke(self) -> None:
        """Run the ticker now (a stream's rate changed, a parameter list was asked for)."""
        w = self._tick_wait
        if w is not None and not w.done():
            w.set_result(None)

    def _tlog_write(self, buf) -> None:
        if self._tlog is not None:
            self._tlog.write(buf)

    # ------------------------------------------------------------------ input path
    def _on_data(self, transport, data: bytes, addr) -> None:
        if len(self._inq) >= INPUT_QUEUE:
            transport.stats.dropped_in += 1
            return
        self._inq.append((transport, data, addr))
        if self._wake is not None:
            self._wake.set()

    async def _worker(self) -> None:
        by_transport = {id(ep.transport): ep for ep in self.endpoints}
        wake = self._wake
        if wake is None:
            raise RuntimeError("the input worker runs only after start()")
        while True:
            await wake.wait()
            wake.clear()
            t0 = time.perf_counter()
            while self._inq:
                transport, data, addr = self._inq.popleft()
                ep = by_transport.get(id(transport))
                if ep is not None:
                    self._process(ep, data, addr)
                if time.perf_counter() - t0 > WORK_BUDGET:
                    await asyncio.sleep(0)  # let timers and the control loop run
                    t0 = time.perf_counter()

    def _process(self, ep: Endpoint, data: bytes, addr) -> None:
        before = ep.stats.signing_rejected
        msgs = ep.codec.parse(data)
        if ep.stats.signing_rejected != before:
            self.statustext(M.MAV_SEVERITY_WARNING, "rejected a message without a valid signature")
        for m in msgs:
            self._tlog_write(m.get_msgbuf())
            if self._looped_back(m):
                continue  # our own packet looped back (serial echo, loop://)
            if ep.require_signing and not m.get_signed() and m.get_msgId() not in sg.UNSIGNED_OK:
                # the codec refuses these when there is a key; without one, nothing is signed
                ep.stats.signing_rejected += 1
                self.statustext(M.MAV_SEVERITY_WARNING, "rejected a message without a valid signature")
                continue
            if self.key is not None and self.signing.beyond_lease(m):
                self._hold(ep, addr, m)  # acted on once the replay lease covers it on disk
                continue
            self._handle(ep, addr, m)

    def _looped_back(self, m) -> bool:
        hdr = m.get_header()
        return hdr.srcSystem == self.config.system_id and hdr.srcComponent == self.config.component_id

    def _handle(self, ep: Endpoint, addr, m) -> None:
        hdr = m.get_header()
        if self._looped_back(m):
            return  # our own packet looped back (serial echo, loop://)
        ep.transport.note_peer(addr, time.monotonic())
        fn = self._handlers.get(m.get_type())
        if fn is None:
            return
        if not self._for_us(m):
            ep.stats.not_for_us += 1
            return
        req = Request(ep, addr, hdr.srcSystem, hdr.srcComponent, bool(m.get_signed()))
        try:
            if getattr(fn, "__self__", None) is self:
                fn(req, m)
            else:
                fn(self, req, m)
        except Exception:
            ep.stats.handler_errors += 1
            log.exception("handling %s failed", m.get_type())

    def _hold(self, ep: Endpoint, addr, m) -> None:
        if len(self._held) >= MAX_HELD:
            ep.stats.signing_rejected += 1  # cannot make it replay-safe in time: refused
            return
        self._held.append((ep, addr, m))

    def _release_held(self, failed: bool = False) -> None:
        """Act on the held packets the lease on disk now covers (or drop all: the write failed)."""
        keep: collections.deque = collections.deque()
        while self._held:
            ep, addr, m = self._held.popleft()
            if failed:
                ep.stats.signing_rejected += 1
            elif self.signing.beyond_lease(m):
                keep.append((ep, addr, m))
            else:
                self._handle(ep, addr, m)
        self._held = keep

    def _for_us(self, m) -> bool:
        ts = getattr(m, "target_system", None)
        if ts is not None and ts not in (0, self.config.system_id):
            return False
        tc = getattr(m, "target_component", None)
        return tc is None or tc in (0, self.config.component_id)

    # ------------------------------------------------------------------ handlers
    def _on_heartbeat(self, req: Request, m) -> None:
        if m.type == M.MAV_TYPE_GCS:
            self.gcs.heartbeat(self.clock())

    def _on_setpoint(self, req: Request, m) -> None:
        try:
            sp = parse_local_ned(m)
        except SetpointRejected as exc:
            req.ep.stats.rejected_setpoints += 1
            self.statustext(M.MAV_SEVERITY_WARNING, str(exc))
            return
        res = self.vehicle.set_setpoint(sp, req.source)
        if not res.accepted:
            req.ep.stats.rejected_setpoints += 1
            self.statustext(M.MAV_SEVERITY_WARNING, f"setpoint refused: {res.reason}")
            return
        self.setpoints.setpoint(self.clock(), self.safety.setpoint_timeout)

    def _on_setup_signing(self, req: Request, m) -> None:
        if not req.ep.trusted:
            req.ep.stats.setup_signing_refused += 1
            self.statustext(M.MAV_SEVERITY_WARNING, f"SETUP_SIGNING refused: {req.ep.cfg.label} is not a trusted link")
            return
        key = bytes(m.secret_key)
        if len(key) != 32:
            key = key.ljust(32, b"\0")[:32]
        if key == bytes(32):
            self._apply_key(None)
            self.statustext(M.MAV_SEVERITY_NOTICE, "signing disabled by SETUP_SIGNING")
            new = None
        else:
            self.signing.timestamp = max(self.signing.timestamp, int(m.initial_timestamp))
            self._apply_key(key)
            self.statustext(M.MAV_SEVERITY_NOTICE, "signing key set by SETUP_SIGNING")
            new = key
        if self.key_path is not None:
            asyncio.get_running_loop().run_in_executor(None, self._store_key, self.key_path, new)

    def _store_key(self, path: Path, key: bytes | None) -> None:
        try:
            if key is None:
                path.unlink(missing_ok=True)
            else:
                atomic_write(path, key.hex().encode() + b"\n")
                path.chmod(0o600)
        except OSError as exc:
            log.error("cannot store signing key in %s: %s", self.key_path, exc)

    def _apply_key(self, key: bytes | None) -> None:
        self.key = key
        ts = max(self.signing.timestamp, sg.now_timestamp(), self.signing.streams.floor + 1)
        for ep in self.endpoints:
            allow = sg.allow_unsigned(ep.require_signing)
            s = ep.codec.mav.signing
            s.secret_key = key
            s.sign_outgoing = key is not None
            s.link_id = ep.index & 0xFF
            s.allow_unsigned_callback = allow if key is not None else None
            s.stream_timestamps = self.signing.streams  # shared: replay protection across links
            s.timestamp = max(s.timestamp, ts)

    # ------------------------------------------------------------------ periodic work
    async def _ticker(self) -> None:
        """Tick when something is due, not at a fixed rate: the earliest stream due on any
        endpoint, at most :data:`MAX_IDLE` s apart, every ``tick_period`` while a parameter
        list or held packets are being worked through (one wakeup covers every stream due)."""
        loop = asyncio.get_running_loop()
        while True:
            try:
                self.tick(self.clock())
            except Exception:
                log.exception("mavlink tick failed")
            fut = self._tick_wait = loop.create_future()
            timer = loop.call_later(self.next_tick_delay(), _wake_future, fut)
            try:
                await fut
            finally:
                timer.cancel()
                self._tick_wait = None

    def next_tick_delay(self) -> float:
        """s until the ticker has work: the earliest stream due (just after it, so it is due
        then), else :data:`MAX_IDLE`; ``tick_period`` while parameters or held packets wait."""
        if self._param_queue or self._held:
            return self.tick_period
        mono = time.monotonic()
        delay = MAX_IDLE
        for ep in self.endpoints:
            for name, hz in ep.rates.items():
                if hz > 0:
                    due = ep.next_due.get(name)
                    if due is None:
                        return 0.0
                    delay = min(delay, due - mono)
        return min(max(delay + 0.0005, 0.0), MAX_IDLE)

    def tick(self, now: float) -> None:
        """Streams due, events → STATUSTEXT, failsafes, paced param list, signing persistence.
        What it broadcasts goes out at the end, packed into as few datagrams as fit
        (:meth:`UdpTransport.flush_sends`), and its tlog records are handed over at once."""
        for ep in self.endpoints:
            ep.transport.hold_sends()
        try:
            self._tick(now)
        finally:
            for ep in self.endpoints:
                ep.transport.flush_sends()
            if self._tlog is not None:
                self._tlog.flush(force=False)

    def _tick(self, now: float) -> None:
        mono = time.monotonic()
        tel = None
        built: dict[str, list] = {}
        for ep in self.endpoints:
            ep.transport.expire(mono)
            for name, hz in ep.rates.items():
                if hz <= 0:
                    continue
                due = ep.next_due.get(name)
                if due is not None and mono < due:
                    continue
                period = 1.0 / hz
                ep.next_due[name] = mono + period if due is None or mono - due > period else due + period
                if name not in built:
                    if tel is None:
                        tel = self.vehicle.snapshot()
                    msgs = tm.STREAMS[name](tel, self)
                    built[name] = msgs if isinstance(msgs, list) else [msgs]
                for m in built[name]:
                    ep.send(m)
        for ev in self.vehicle.drain_events()[:32]:
            self.statustext(int(ev.severity), ev.text, logged=True)
        self._failsafes(now, tel)
        self._send_params()
        self.missions.tick(mono)
        self._signing_tick(mono)

    def _failsafes(self, now: float, tel) -> None:
        tel = tel or self.vehicle.snapshot()
        sc = self.safety
        tr = self.gcs.update(now, tel.armed, sc.gcs_timeout)
        if tr is not None:
            self.vehicle.set_failsafe(self.gcs.name, tr.active, str(sc.gcs_lost.value), tr.reason)
        flying = tel.armed and tel.mode is not Mode.STANDBY
        tr = self.setpoints.update(now, flying, sc.setpoint_timeout)
        if tr is not None:
            self.vehicle.set_failsafe(self.setpoints.name, tr.active, str(sc.setpoint_lost.value), tr.reason)

    def _send_params(self) -> None:
        if not self._param_queue or self._param_req is None:
            return
        store = self.vehicle.params
        names = store.names()
        for _ in range(PARAMS_PER_TICK):
            if not self._param_queue:
                break
            i = self._param_queue.popleft()
            if i < len(names):
                self.reply(self._param_req, paramproto.value_msg(store, names[i]))

    def _signing_tick(self, mono: float) -> None:
        if self.key is None:
            return
        wall = sg.now_timestamp()
        for ep in self.endpoints:  # keep our outgoing timestamp on the wall clock
            s = ep.codec.mav.signing
            s.timestamp = max(s.timestamp, wall)
        if self._persisting or not self._started or mono < self._retry_at:
            return
        due = self.signing.renewal_due(bool(self._held)) or (mono >= self._next_persist and self.signing.dirty())
        if due:
            self._next_persist = mono + self.config.signing.persist_interval
            self._persisting = True  # (set before the task runs: one write at a time)
            self._persist_task = asyncio.get_running_loop().create_task(self._persist_signing())

    async def _persist_signing(self, force: bool = False) -> None:
        """Write the state with a renewed lease (the newest accepted or held timestamp + the
        window), then act on the held packets it covers. On shutdown (``force``) the lease is
        kept as it is."""
        self._persisting = True
        try:
            if self.signing.path is None or (self.key is None and not force):
                return
            self.signing.timestamp = max(
                [self.signing.timestamp] + [ep.codec.mav.signing.timestamp for ep in self.endpoints]
            )
            held_high = max((sg.signed_timestamp(m) or 0 for _, _, m in self._held), default=0)
            lease = self.signing.lease if force else self.signing.next_lease(held_high)
            if not (force or self.signing.dirty() or lease != self.signing.lease):
                return
            data = self.signing.snapshot(lease)
            try:
                await asyncio.get_running_loop().run_in_executor(None, atomic_write, self.signing.path, data)
            except (OSError, RuntimeError) as exc:  # RuntimeError: the executor is shut down
                log.error("cannot persist signing state %s: %s", self.signing.path, exc)
                self._release_held(failed=True)
                self._retry_at = time.monotonic() + self.config.signing.persist_interval
                return
            self.signing.saved(lease)
            self._release_held()
        finally:
            self._persisting = False


def _wake_future(fut: asyncio.Future) -> None:
    if not fut.done():
        fut.set_result(None)
