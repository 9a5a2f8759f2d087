"""Small interfaces shared by every sensor driver.

Two layers, kept apart so that each can be tested on its own:

* a **sans-IO parser** (:class:`Parser`): bytes in, samples out. It owns the framing, the
  checksums and the resynchronisation after garbage or a cut frame. It never raises and keeps
  its buffer bounded.
* an **asyncio driver** (:class:`SensorDriver`): opens a :class:`~drivers.transport.Transport`,
  runs its own reader task that feeds the parser, and keeps the latest sample of each type. The
  task survives bad data and transport failures (it counts them, backs off and reopens).

Options are typed frozen dataclasses (:class:`DriverOptions` and one subclass per driver) built
from a plain mapping by :func:`parse_options`; an unknown key is a
:class:`~drivers.errors.DriverConfigError` naming it.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import time
import types
import typing
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Protocol, TypeVar, runtime_checkable

from drivers.errors import DriverConfigError, DriverError, DriverTimeoutError, TransportError
from drivers.samples import GyroSample, PositionSample, PressureSample, VelocitySample

if typing.TYPE_CHECKING:
    from _typeshed import DataclassInstance

    from drivers.transport import Transport

__all__ = [
    "BufferedParser",
    "DriverOptions",
    "DriverStats",
    "LineParser",
    "Parser",
    "ParserStats",
    "Sample",
    "SensorDriver",
    "SerialOptions",
    "StreamDriver",
    "TcpOptions",
    "parse_options",
]

log = logging.getLogger(__name__)

Sample = VelocitySample | PositionSample | GyroSample | PressureSample
"""Any sample a sensor driver produces (see :mod:`drivers.samples`)."""

Clock = Callable[[], float]
"""A clock returning seconds (monotonic is the default)."""

DEFAULT_MAX_BUFFER = 4096
"""Default bound on a parser's internal buffer, bytes."""


# --------------------------------------------------------------------------------------------
# Parsers
# --------------------------------------------------------------------------------------------


@dataclass(slots=True)
class ParserStats:
    """Counters kept by a parser (mutable; read them, do not reset them while running).

    Attributes
    ----------
    frames_ok : int
        Frames that passed every check (including frames that carry no sample, e.g. an ack).
    frames_bad : int
        Frames or lines rejected by a checksum, length or field check.
    bytes_discarded : int
        Bytes thrown away: garbage between frames, rejected frames, and the oldest bytes dropped
        when the buffer overflowed.
    seq_gaps : int
        Discontinuities of a sequence counter (one per jump, whatever its size).
    device_errors : int
        Well-formed error or exception replies from the device (e.g. a Keller exception reply,
        a Water Linked ``wrn`` nak).
    """

    frames_ok: int = 0
    frames_bad: int = 0
    bytes_discarded: int = 0
    seq_gaps: int = 0
    device_errors: int = 0


@runtime_checkable
class Parser(Protocol):
    """A sans-IO protocol parser.

    ``feed`` takes any bytes (possibly a fraction of a frame, possibly garbage) and the receive
    time ``t`` (s, on the driver's clock) and returns the samples completed by those bytes. It
    never raises.
    """

    stats: ParserStats

    def feed(self, data: bytes, t: float) -> list[Sample]:  # pragma: no cover - protocol
        ...


class BufferedParser(ABC):
    """Helper base for parsers: a bounded byte buffer and a never-raising :meth:`feed`.

    Parameters
    ----------
    max_buffer : int
        Bound on the buffer, bytes. Beyond it the oldest bytes are dropped and counted in
        ``stats.bytes_discarded``.
    stats : ParserStats, optional
        Counters to update (a driver passes its own :class:`DriverStats`); a fresh
        :class:`ParserStats` by default.
    """

    def __init__(self, max_buffer: int = DEFAULT_MAX_BUFFER, stats: ParserStats | None = None) -> None:
        if max_buffer < 64:
            raise DriverConfigError(f"max_buffer must be >= 64 bytes, got {max_buffer}")
        self.max_buffer = max_buffer
        self.stats = stats if stats is not None else ParserStats()
        self._buf = bytearray()

    def feed(self, data: bytes, t: float) -> list[Sample]:
        """Append ``data`` received at time ``t`` (s) and return the samples it completes."""
        try:
            self._buf += data
            overflow = len(self._buf) - self.max_buffer
            if overflow > 0:
                del self._buf[:overflow]
                self.stats.bytes_discarded += overflow
            return self._parse(t)
        except Exception:  # a parser bug must not take the reader task down
            log.exception("%s: unexpected parser error; buffer cleared", type(self).__name__)
            self.stats.frames_bad += 1
            self.stats.bytes_discarded += len(self._buf)
            self._buf.clear()
            return []

    def reset(self) -> None:
        """Forget buffered bytes (e.g. after the transport was reopened); they are not counted."""
        self._buf.clear()

    @abstractmethod
    def _parse(self, t: float) -> list[Sample]:
        """Consume complete frames from ``self._buf``; leave an incomplete tail in place."""

    def _discard(self, n: int) -> None:
        del self._buf[:n]
        self.stats.bytes_discarded += n


class LineParser(BufferedParser):
    """Base for ASCII line protocols: a line ends at LF or CR (so CR LF works too).

    Subclasses implement :meth:`_parse_line`, which gets one line without its terminator and
    returns ``(samples, consumed_from)``: the samples and the index in the line where the
    accepted frame starts (bytes before it are counted as discarded), or ``None`` when the line
    holds no valid frame (counted in ``frames_bad`` and discarded). Empty lines are skipped.
    A partial line longer than ``max_line`` bytes is discarded and counted as bad.
    """

    max_line = 512

    def _parse(self, t: float) -> list[Sample]:
        out: list[Sample] = []
        buf = self._buf
        end = max(buf.rfind(b"\n"), buf.rfind(b"\r"))  # the last terminator: lines before it are whole
        if end >= 0:
            for line in bytes(buf[:end]).replace(b"\r", b"\n").split(b"\n"):  # C, not a loop per byte
                if line:
                    self._line(line, t, out)
            del buf[: end + 1]
        if len(buf) > self.max_line:
            self.stats.frames_bad += 1
            self._discard(len(buf))
        return out

    def _line(self, line: bytes, t: float, out: list[Sample]) -> None:
        result = self._parse_line(line, t)
        if result is None:
            self.stats.frames_bad += 1
            self.stats.bytes_discarded += len(line)
            return
        samples, offset = result
        self.stats.frames_ok += 1
        self.stats.bytes_discarded += offset
        out.extend(samples)

    @abstractmethod
    def _parse_line(self, line: bytes, t: float) -> tuple[list[Sample], int] | None:
        """Parse one line; see the class docstring."""


# --------------------------------------------------------------------------------------------
# Options
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class DriverOptions:
    """Options every driver accepts.

    Attributes
    ----------
    timeout : float
        A sample older than this is stale, s.
    reopen_backoff : float
        First wait before reopening a failed transport, s; doubles up to ``reopen_backoff_max``.
    reopen_backoff_max : float
        Longest wait between reopen attempts, s.
    silence_reopen : float
        Reopen the transport when no byte arrived for this long, s (0 disables).
    max_buffer : int
        Bound on the parser's buffer, bytes.
    """

    timeout: float = 1.0
    reopen_backoff: float = 0.1
    reopen_backoff_max: float = 2.0
    silence_reopen: float = 5.0
    max_buffer: int = DEFAULT_MAX_BUFFER

    def __post_init__(self) -> None:
        if not self.timeout > 0:
            raise DriverConfigError(f"timeout must be > 0 s, got {self.timeout!r}")
        if not 0 < self.reopen_backoff <= self.reopen_backoff_max:
            raise DriverConfigError("need 0 < reopen_backoff <= reopen_backoff_max (s)")
        if self.silence_reopen < 0:
            raise DriverConfigError(f"silence_reopen must be >= 0 s, got {self.silence_reopen!r}")
        if self.max_buffer < 64:
            raise DriverConfigError(f"max_buffer must be >= 64 bytes, got {self.max_buffer!r}")


OptionsT = TypeVar("OptionsT", bound="DataclassInstance")  # an options dataclass (DriverOptions, ThrusterOptions, …)


def _check_type(key: str, value: Any, hint: Any) -> Any:
    """Check (and lightly coerce: int → float) one option value against its annotation."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        allowed = typing.get_args(hint)
        if value not in allowed:
            raise DriverConfigError(f"option {key!r} must be one of {list(allowed)}, got {value!r}")
        return value
    if origin in (typing.Union, types.UnionType):
        for arm in typing.get_args(hint):
            if arm is type(None) and value is None:
                return None
            with contextlib.suppress(DriverConfigError):
                return _check_type(key, value, arm)
        raise DriverConfigError(f"option {key!r} has the wrong type: {value!r} (want {hint})")
    if hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif hint in (bool, str):
        if isinstance(value, hint):
            return value
    else:  # unannotated or exotic: accept as is
        return value
    raise DriverConfigError(f"option {key!r} must be {hint.__name__}, got {value!r}")


def parse_options(cls: type[OptionsT], options: Mapping[str, Any] | None) -> OptionsT:
    """Build the options dataclass ``cls`` from a mapping.

    Parameters
    ----------
    cls : type
        A frozen :class:`DriverOptions` subclass.
    options : mapping or None
        Option name → value, e.g. from the YAML config.

    Returns
    -------
    DriverOptions
        The validated options.

    Raises
    ------
    DriverConfigError
        An unknown key (the message names it and lists the known keys), a wrong type or a value
        out of range.
    """
    if isinstance(options, cls):
        return options
    options = dict(options or {})
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls)]
    for key in options:
        if key not in known:
            raise DriverConfigError(f"unknown option {key!r} for {cls.__name__}; known: {sorted(known)}")
    values = {k: _check_type(k, v, hints.get(k)) for k, v in options.items()}
    try:
        return cls(**values)
    except DriverConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise DriverConfigError(f"bad options for {cls.__name__}: {exc}") from exc


# --------------------------------------------------------------------------------------------
# Drivers
# --------------------------------------------------------------------------------------------


@dataclass(slots=True)
class DriverStats(ParserStats):
    """A driver's counters: the parser's (shared with it) plus the transport's.

    Attributes
    ----------
    transport_errors : int
        Failed opens, reads, writes, silences longer than ``silence_reopen`` and unexpected
        errors in the reader task; each one is followed by a back-off and a reopen.
    opens : int
        Successful transport opens.
    bytes_read : int
        Bytes received.
    samples : int
        Samples produced.
    timeouts : int
        Requests the device did not answer in time (polled devices only).
    last_error : str
        ``repr`` of the last transport error ("" if none).
    listener_errors : int
        Exceptions raised by :meth:`SensorDriver.add_listener` callbacks.
    """

    transport_errors: int = 0
    listener_errors: int = 0
    opens: int = 0
    bytes_read: int = 0
    samples: int = 0
    timeouts: int = 0
    last_error: str = ""


def _time_out(fut: asyncio.Future[Any]) -> None:
    """Fail ``fut`` with TimeoutError unless a response resolved it first."""
    if not fut.done():
        fut.set_exception(TimeoutError())


class SensorDriver(ABC):
    """Base of the asyncio sensor drivers.

    A subclass sets ``kind``, ``Options`` and ``sample_type``, and implements
    :meth:`_open_transport` and :meth:`_session` (or derives from :class:`StreamDriver`, whose
    session just feeds a parser).

    Parameters
    ----------
    name : str
        A label for logs (the registry passes the backend name).
    options : mapping, optional
        Driver options; see the driver's ``Options`` dataclass. Unknown keys raise
        :class:`~drivers.errors.DriverConfigError`.
    clock : callable, optional
        Returns the time in seconds used to stamp samples; ``time.monotonic`` by default.

    Notes
    -----
    Construction touches no event loop; :meth:`start` must run inside one. The reader task's
    failures never propagate into the caller: they are counted in ``stats.transport_errors``
    (``stats.last_error`` keeps the latest) and the transport is reopened after a back-off.
    """

    kind: ClassVar[str] = ""
    Options: ClassVar[type[DriverOptions]] = DriverOptions
    sample_type: ClassVar[type] = object

    def __init__(self, name: str, options: Mapping[str, Any] | None = None, clock: Clock | None = None):
        self.name = name
        self.options = parse_options(self.Options, options)
        self.clock: Clock = clock if clock is not None else time.monotonic
        # A clock that runs faster than real time (the SITL's) says so with a ``speedup``
        # attribute; rates the driver itself paces (polling) are then in the clock's time.
        self.speedup = float(getattr(self.clock, "speedup", 1.0))
        self.stats = DriverStats()
        self._latest: dict[type, Sample] = {}
        self._task: asyncio.Task[None] | None = None
        self._transport: Transport | None = None
        self._closed = False
        self._new_sample: asyncio.Event | None = None
        self._waiters: list[tuple[Callable[[Any], bool], asyncio.Future[Any]]] = []
        self._listeners: list[Callable[[Sample], None]] = []

    # -- public API ---------------------------------------------------------------------------

    def add_listener(self, callback: Callable[[Sample], None]) -> None:
        """Call ``callback(sample)`` for every sample, in order, from the reader task (so a
        consumer that integrates, such as heading from a rate gyro, sees all of them). It must
        be quick; an exception in it is counted in ``stats.listener_errors``, never raised."""
        self._listeners.append(callback)

    async def start(self) -> None:
        """Spawn the reader task, which opens the transport and keeps it open.

        Returns at once; the first open happens in the task (check ``stats.opens``, or await
        :meth:`wait_sample`). Calling it twice is an error.

        Raises
        ------
        DriverError
            Already started or closed.
        """
        if self._closed:
            raise DriverError(f"{self.name}: driver is closed")
        if self._task is not None:
            raise DriverError(f"{self.name}: already started")
        self._new_sample = asyncio.Event()
        self._task = asyncio.get_running_loop().create_task(self._supervise(), name=f"driver:{self.name}")

    def latest(self, sample_type: type | None = None) -> Sample | None:
        """The newest sample of ``sample_type`` (the driver's main type by default), or None."""
        return self._latest.get(sample_type or self.sample_type)

    def age(self, now: float, sample_type: type | None = None) -> float:
        """Seconds between ``now`` (s, same clock) and the newest sample; inf if there is none."""
        s = self.latest(sample_type)
        return math.inf if s is None else now - s.t

    def is_stale(self, now: float, sample_type: type | None = None) -> bool:
        """True when the newest sample is older than the ``timeout`` option (or missing)."""
        return self.age(now, sample_type) > self.options.timeout

    @property
    def running(self) -> bool:
        """True while the reader task is alive."""
        return self._task is not None and not self._task.done()

    async def wait_sample(self, timeout: float) -> Sample | None:
        """Wait up to ``timeout`` (s) for the next new sample of any type; None on time-out."""
        if self._new_sample is None:
            raise DriverError(f"{self.name}: not started")
        event = self._new_sample
        try:
            await asyncio.wait_for(event.wait(), timeout)
        except TimeoutError:
            return None
        return self._last_sample

    async def aclose(self) -> None:
        """Stop the reader task and close the transport. Safe to call more than once."""
        self._closed = True
        for _, fut in self._waiters:
            if not fut.done():
                fut.cancel()
        self._waiters.clear()
        task, self._task = self._task, None
        # Python 3.11's asyncio.wait_for can swallow a cancellation that races with a reply
        # (the task then goes on polling): cancel again until it is done, but never wait forever.
        for _ in range(20):
            if task is None or task.done():
                break
            task.cancel()
            await asyncio.wait({task}, timeout=0.25)
        if task is not None and task.done() and not task.cancelled():
            with contextlib.suppress(asyncio.CancelledError, Exception):
                task.result()
        await self._close_transport()

    async def __aenter__(self) -> SensorDriver:
        await self.start()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()

    # -- for subclasses -----------------------------------------------------------------------

    async def _open_transport(self) -> Transport:
        """Open and return the byte transport (raise :class:`TransportError` on failure).

        The default opens what the options describe (:class:`SerialOptions` and
        :class:`TcpOptions` know how); override for anything else."""
        opener = getattr(self.options, "open_transport", None)
        if opener is None:
            raise NotImplementedError(f"{type(self).__name__}: options do not say how to open a transport")
        return await opener()

    @abstractmethod
    async def _session(self, transport: Transport) -> None:
        """Talk to the device until the transport fails (raise) or the task is cancelled."""

    def _publish(self, samples: list[Sample]) -> None:
        """Record new samples as the latest of their type and wake :meth:`wait_sample`."""
        if not samples:
            return
        for s in samples:
            self._latest[type(s)] = s
            for cb in self._listeners:
                try:
                    cb(s)
                except Exception:  # a consumer's bug must not stop the reader
                    self.stats.listener_errors += 1
        self._last_sample = samples[-1]
        self.stats.samples += len(samples)
        if self._new_sample is not None:
            self._new_sample.set()
            self._new_sample = asyncio.Event()

    async def _write(self, data: bytes) -> None:
        """Write to the open transport.

        Raises
        ------
        TransportError
            No transport is open, or the write failed.
        """
        transport = self._transport
        if transport is None:
            raise TransportError(f"{self.name}: transport not open")
        await transport.write(data)

    async def _request(self, data: bytes, accept: Callable[[Any], bool], timeout: float) -> Any:
        """Send a command and wait for the first response that ``accept`` approves.

        The reader task hands responses to :meth:`_deliver`.

        Raises
        ------
        DriverTimeoutError
            No matching response within ``timeout`` (s).
        TransportError
            The transport is not open or the write failed.
        """
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[Any] = loop.create_future()
        entry = (accept, fut)
        self._waiters.append(entry)
        timer = loop.call_later(timeout, _time_out, fut)  # no wait_for task
        try:
            await self._write(data)
            return await fut
        except TimeoutError as exc:
            raise DriverTimeoutError(f"{self.name}: no response within {timeout} s") from exc
        finally:
            timer.cancel()
            if entry in self._waiters:
                self._waiters.remove(entry)

    def _deliver(self, response: Any) -> None:
        """Resolve the oldest waiter of :meth:`_request` that accepts ``response``."""
        for entry in self._waiters:
            accept, fut = entry
            if not fut.done() and accept(response):
                fut.set_result(response)
                self._waiters.remove(entry)
                return

    # -- internals ----------------------------------------------------------------------------

    _last_sample: Sample | None = None

    async def _supervise(self) -> None:
        opts = self.options
        backoff = opts.reopen_backoff
        while not self._closed:
            got_data_before = self.stats.bytes_read
            try:
                self._transport = await self._open_transport()
                self.stats.opens += 1
                await self._session(self._transport)
                raise TransportError("session ended")
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # never let the task die: count, back off, reopen
                self.stats.transport_errors += 1
                self.stats.last_error = repr(exc)
                log.warning("%s: %r; reopening in %.2f s", self.name, exc, backoff)
            finally:
                await self._close_transport()
            if self.stats.bytes_read > got_data_before:
                backoff = opts.reopen_backoff
            await asyncio.sleep(backoff)
            backoff = min(2 * backoff, opts.reopen_backoff_max)

    async def _close_transport(self) -> None:
        transport, self._transport = self._transport, None
        if transport is not None:
            with contextlib.suppress(Exception):
                await transport.aclose()

    async def _read(self, transport: Transport, n: int = 4096) -> bytes:
        """Read with the ``silence_reopen`` watchdog; count the bytes."""
        silence = self.options.silence_reopen
        try:  # the transport's own timer: no wait_for task per read
            data = await transport.read(n, timeout=silence if silence > 0 else None)
        except TimeoutError as exc:
            raise TransportError(f"{self.name}: no data for {silence} s") from exc
        self.stats.bytes_read += len(data)
        return data


class StreamDriver(SensorDriver):
    """A driver for a device that streams frames unasked: the session feeds :attr:`parser`.

    Subclasses implement :meth:`_make_parser` (called once, with the shared stats) and
    :meth:`_open_transport`.
    """

    def __init__(self, name: str, options: Mapping[str, Any] | None = None, clock: Clock | None = None):
        super().__init__(name, options, clock)
        self.parser = self._make_parser()

    @abstractmethod
    def _make_parser(self) -> BufferedParser:
        """Return the parser, built with ``stats=self.stats`` and ``max_buffer``."""

    async def _session(self, transport: Transport) -> None:
        self.parser.reset()
        while True:
            data = await self._read(transport)
            self._publish(self.parser.feed(data, self.clock()))
            self._after_feed()

    def _after_feed(self) -> None:
        """Run after each feed: hand the parser's command responses (a ``responses`` deque, for
        parsers that have one) to the waiting requests. Override for more."""
        responses = getattr(self.parser, "responses", None)
        while responses:
            self._deliver(responses.popleft())


# --------------------------------------------------------------------------------------------
# Transport options shared by the product drivers
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SerialOptions(DriverOptions):
    """Options of a driver on a serial line (or any pyserial URL).

    Attributes
    ----------
    url : str
        Device path or pyserial URL: ``/dev/ttyUSB0``, ``/dev/pts/5``, ``socket://host:port``.
    baudrate : int
        Line speed, bit/s.
    """

    url: str = "/dev/ttyUSB0"
    baudrate: int = 115200

    def __post_init__(self) -> None:
        DriverOptions.__post_init__(self)
        if self.baudrate <= 0:
            raise DriverConfigError(f"baudrate must be > 0 bit/s, got {self.baudrate!r}")

    async def open_transport(self) -> Transport:
        """Open the serial transport these options describe."""
        from drivers.transport import SerialTransport

        return await SerialTransport.open(self.url, self.baudrate)


@dataclass(frozen=True, slots=True)
class TcpOptions(DriverOptions):
    """Options of a driver on a TCP client connection.

    Attributes
    ----------
    host : str
        Server address (the Water Linked DVL's default is 192.168.194.95).
    port : int
        TCP port.
    connect_timeout : float
        Longest connection attempt, s.
    """

    host: str = "192.168.194.95"
    port: int = 16171
    connect_timeout: float = 2.0

    def __post_init__(self) -> None:
        DriverOptions.__post_init__(self)
        if not 0 < self.port < 65536:
            raise DriverConfigError(f"port must be in 1..65535, got {self.port!r}")
        if not self.connect_timeout > 0:
            raise DriverConfigError(f"connect_timeout must be > 0 s, got {self.connect_timeout!r}")

    async def open_transport(self) -> Transport:
        """Connect the TCP transport these options describe."""
        from drivers.transport import TcpTransport

        return await TcpTransport.connect(self.host, self.port, self.connect_timeout)
