"""drivers.transport: one persistent reader per port, whole chunks per read, timeouts without a
wait_for task, a bounded inbox, batched reads (``hold``); and the KVH parser's batch stamps."""

from __future__ import annotations

import asyncio
import os
import select

import pytest

from drivers.errors import DriverTimeoutError, TransportError
from drivers.gyro.kvh_dsp1760 import KvhParser
from drivers.transport import Inbox, SerialTransport, TcpTransport
from sitl.devices.encoders import encode_kvh


@pytest.fixture
def pty():
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    yield master, path
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 10.0))


def _count_readers(monkeypatch, calls: dict) -> None:
    """Count the running loop's add_reader / remove_reader calls into ``calls``."""
    loop = asyncio.get_running_loop()
    add, remove = loop.add_reader, loop.remove_reader

    def counting_add(*a):
        calls["add"] += 1
        return add(*a)

    def counting_remove(*a):
        calls["remove"] += 1
        return remove(*a)

    monkeypatch.setattr(loop, "add_reader", counting_add)
    monkeypatch.setattr(loop, "remove_reader", counting_remove)


def test_serial_reads_whole_chunks_with_one_reader_for_the_port_life(pty, monkeypatch):
    master, path = pty
    calls = {"add": 0, "remove": 0}

    async def main():
        _count_readers(monkeypatch, calls)
        t = await SerialTransport.open(path)
        got = []
        for i in range(20):
            os.write(master, b"frame%02d;" % i * 3)
            got.append(await t.read(4096, timeout=2.0))
        with pytest.raises(DriverTimeoutError):  # nothing for 50 ms: a timeout, the port stays usable
            await t.read(4096, timeout=0.05)
        os.write(master, b"after")
        assert await t.read(4096, timeout=2.0) == b"after"
        await t.aclose()
        return got

    got = run(main())
    assert got == [b"frame%02d;" % i * 3 for i in range(20)]  # each write read whole, none split
    assert calls == {"add": 1, "remove": 1}  # one reader for the life of the port


def test_serial_write_is_byte_identical_and_end_of_stream_is_an_error(pty):
    master, path = pty

    async def main():
        t = await SerialTransport.open(path)
        await t.write(b"#01\r\n" * 10)
        data = b""
        while len(data) < 50:
            data += os.read(master, 4096)
        await t.aclose()
        with pytest.raises(TransportError):
            await t.read()
        return data

    assert run(main()) == b"#01\r\n" * 10


def test_hold_batches_a_stream_into_fewer_reads(pty):
    master, path = pty

    async def main():
        t = await SerialTransport.open(path)
        os.write(master, b"a")
        assert await t.read(timeout=2.0) == b"a"
        t.hold(1.0)
        for _ in range(5):
            os.write(master, b"b")
            for _ in range(10):
                await asyncio.sleep(0)
        held = len(t._inbox)  # nothing is read while held
        data = await t.read(timeout=5.0)  # then the five come as one read
        await t.aclose()
        return held, data

    assert run(main()) == (0, b"bbbbb")


def test_a_held_stream_is_read_when_the_hold_ends_without_re_registering_the_reader(pty, monkeypatch):
    """A stream read in batches: each hold ends with one read of what waits, no add/remove_reader
    pair per batch; a port empty at that moment (a tty with VMIN = 0 reads nothing) is watched
    again, not taken for the end of the stream."""
    master, path = pty
    calls = {"add": 0, "remove": 0}

    async def main():
        _count_readers(monkeypatch, calls)
        t = await SerialTransport.open(path)
        os.write(master, b"first")
        got = [await t.read(timeout=2.0)]
        for i in range(10):
            t.hold(0.02)
            os.write(master, b"batch%d;" % i)
            select.select([t._raw], [], [], 2.0)  # at the port before the hold ends (a pty delivers late)
            got.append(await t.read(timeout=2.0))
        t.hold(0.01)  # nothing comes during this hold: the port is watched again
        await asyncio.sleep(0.05)
        os.write(master, b"late")
        got.append(await t.read(timeout=2.0))
        await t.aclose()
        return got

    got = run(main())
    assert got == [b"first"] + [b"batch%d;" % i for i in range(10)] + [b"late"]
    assert calls == {"add": 2, "remove": 2}  # at the start and after the empty hold; not 12 pairs


def test_inbox_is_bounded_and_counts_what_it_drops():
    async def main():
        box = Inbox(limit=100)
        box.put(b"x" * 80)
        box.put(b"y" * 50)
        assert box.dropped == 30 and len(box) == 100
        data = await box.get(4096)
        box.fail(TransportError("gone"))
        with pytest.raises(TransportError, match="gone"):
            await box.get(10)
        return data

    assert run(main()) == b"x" * 50 + b"y" * 50


def test_inbox_gives_buffered_bytes_before_the_error():
    async def main():
        box = Inbox()
        box.put(b"last words")
        box.fail(TransportError("closed"))
        first = await box.get(4096)
        with pytest.raises(TransportError):
            await box.get(4096)
        return first

    assert run(main()) == b"last words"


def test_tcp_transport_reads_chunks_times_out_and_sees_the_peer_close():
    async def main():
        conns = []

        async def serve(reader, writer):
            conns.append(writer)
            writer.write(b"hello")
            await writer.drain()
            data = await reader.read(100)
            writer.write(data.upper())
            await writer.drain()

        server = await asyncio.start_server(serve, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        t = await TcpTransport.connect("127.0.0.1", port)
        first = await t.read(timeout=2.0)
        with pytest.raises(DriverTimeoutError):
            await t.read(timeout=0.05)
        await t.write(b"ping")
        echo = await t.read(timeout=2.0)
        conns[0].close()
        with pytest.raises(TransportError):
            await t.read(timeout=2.0)
        await t.aclose()
        server.close()
        return first, echo

    assert run(main()) == (b"hello", b"PING")


def test_kvh_frames_of_one_batch_are_stamped_a_data_period_apart():
    p = KvhParser(rotfmt="rate", rate_hz=100.0)
    frames = b"".join(encode_kvh((0.0, 0.0, 0.01 * i), i) for i in range(4))
    samples = p.feed(frames, 10.0)
    assert [round(s.t, 9) for s in samples] == [9.97, 9.98, 9.99, 10.0]
    assert [s.seq for s in samples] == [0, 1, 2, 3]
    (one,) = p.feed(encode_kvh((0.0, 0.0, 0.0), 4), 10.5)
    assert one.t == 10.5  # a frame read alone keeps its receive time


def test_tcp_protocol_takes_another_loops_transport():
    """uvloop's transports are not asyncio.Transport subclasses; an isinstance assert there made
    every Water Linked JSON connection fail and reopen under uvloop."""
    from drivers.transport import _InboxProtocol

    class ForeignTransport:  # duck-typed, as uvloop's TCPTransport
        def write(self, data):
            pass

    proto = _InboxProtocol(Inbox())
    proto.connection_made(ForeignTransport())
    assert isinstance(proto.transport, ForeignTransport)
