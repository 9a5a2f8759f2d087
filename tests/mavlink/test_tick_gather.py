"""The link ticks when a stream is due (no fixed 50 Hz tick), a tick's broadcasts leave in as few
datagrams as fit, each a run of whole MAVLink packets a pymavlink ground station parses one by
one, and the tlog is handed to its writer in batches."""

import asyncio
import socket

from autopilot.daemon.mavlink import link as link_mod
from autopilot.daemon.mavlink.link import Link
from autopilot.daemon.mavlink.settings import EndpointConfig
from autopilot.daemon.mavlink.tlog import TlogWriter
from autopilot.daemon.mavlink.transport import DATAGRAM_BYTES, _Gather
from tests.mavlink.helpers import M, udp_config

STREAMS = {"ATTITUDE": 10.0, "LOCAL_POSITION_NED": 10.0, "SYS_STATUS": 10.0}


def _listener():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(2.0)
    return s


def _datagrams(sock):
    out = []
    sock.settimeout(0.3)
    try:
        while True:
            out.append(sock.recv(65536))
    except TimeoutError:
        return out


def _one_tick(fake, safety, tmp_path, sock, rates):
    cfg = udp_config(
        endpoints=(EndpointConfig(kind="udpout", address=f"127.0.0.1:{sock.getsockname()[1]}"),),
        rates={**{n: 0.0 for n in link_mod.DEFAULT_RATES}, **rates},
        tlog=str(tmp_path / "t.tlog"),
    )

    async def main():
        link = Link(cfg, fake, safety, state_dir=str(tmp_path / "state"), autotick=False)
        await link.start()
        try:
            link.tick(0.0)
            delay = link.next_tick_delay()
            await asyncio.sleep(0.05)
        finally:
            await link.aclose()
        return link, delay

    return asyncio.run(main())


def test_a_ticks_streams_leave_in_one_datagram_and_each_packet_parses(fake, safety, tmp_path):
    sock = _listener()
    try:
        link, delay = _one_tick(fake, safety, tmp_path, sock, STREAMS)
        grams = _datagrams(sock)
    finally:
        sock.close()
    assert len(grams) == 1  # HEARTBEAT + three streams (five packets): one sendto, not five
    mav = M.MAVLink(None)
    types = [m.get_type() for m in mav.parse_buffer(grams[0])]
    assert sorted(types) == ["ATTITUDE", "HEARTBEAT", "LOCAL_POSITION_NED", "ODOMETRY", "SYS_STATUS"]
    assert link.endpoints[0].stats.dropped_out == 0
    # the next tick is when the 10 Hz streams are due again, not a fixed 20 ms later
    assert 0.05 < delay <= link_mod.MAX_IDLE
    # the tlog still holds each packet as its own record
    tlog = [m.get_type() for m in M.MAVLink(None).parse_buffer(_strip_times((tmp_path / "t.tlog").read_bytes()))]
    assert sorted(tlog) == sorted(types)


def _strip_times(b: bytes) -> bytes:
    """A tlog's packets without their 8-byte time stamps (MAVLink 2, unsigned)."""
    out, i = bytearray(), 0
    while i + 10 <= len(b):
        n = 12 + b[i + 9]
        out += b[i + 8 : i + 8 + n]
        i += 8 + n
    return bytes(out)


def test_gathered_packets_are_split_at_packet_boundaries_under_the_datagram_size():
    class Rec(_Gather):
        def __init__(self):
            self.sent = []

        def send(self, data, addr=None):
            if addr is None and self._held is not None:
                self._held.append(data)
                return
            self.sent.append(data)

    r = Rec()
    pkts = [bytes([k]) * (100 + 7 * k) for k in range(30)]
    r.hold_sends()
    for p in pkts:
        r.send(p)
    assert r.sent == []  # nothing leaves before the flush
    r.flush_sends()
    assert len(r.sent) > 1 and all(len(d) <= DATAGRAM_BYTES for d in r.sent)
    assert b"".join(r.sent) == b"".join(pkts)  # every packet once, in order, never split
    assert all(any(d.startswith(p) for p in pkts) for d in r.sent)
    r.send(b"x")  # not holding any more: straight out
    assert r.sent[-1] == b"x"


def test_the_ticker_waits_for_a_parameter_list_at_the_tick_period(fake, safety, tmp_path):
    link = Link(udp_config(), fake, safety, state_dir=str(tmp_path / "state"), autotick=False, tick_period=0.02)
    for ep in link.endpoints:
        ep.next_due = {name: 1e12 for name in ep.rates}  # nothing due for ages
    assert link.next_tick_delay() == link_mod.MAX_IDLE  # failsafes and events still run at 10 Hz
    link._param_queue.extend(range(5))
    assert link.next_tick_delay() == 0.02


def test_tlog_packets_reach_the_writer_in_batches_and_all_are_written_on_close(tmp_path):
    w = TlogWriter(tmp_path / "a.tlog")
    w.start()
    pkts = [M.MAVLink_heartbeat_message(6, 8, 0, k, 0, 3).pack(M.MAVLink(None)) for k in range(10)]
    for p in pkts:
        w.write(p)
    assert w._q.qsize() == 0  # no wakeup of the writer per packet
    w.flush()
    w.write(pkts[0])  # after the flush: handed over by close()
    w.close()
    assert w.written == 11 and w.dropped == 0
    got = [m.custom_mode for m in M.MAVLink(None).parse_buffer(_strip_times((tmp_path / "a.tlog").read_bytes()))]
    assert got == list(range(10)) + [0]


def test_tlog_drops_and_counts_a_batch_beyond_its_bound(tmp_path):
    w = TlogWriter(tmp_path / "b.tlog", maxsize=5)
    w.start()
    pkt = M.MAVLink_heartbeat_message(6, 8, 0, 1, 0, 3).pack(M.MAVLink(None))
    for _ in range(8):
        w.write(pkt)
    w.flush()  # 8 > 5 waiting: refused, never an unbounded queue
    w.close()
    assert w.dropped == 8 and w.written == 0


def test_a_udpin_link_nobody_spoke_to_packs_and_logs_no_stream(fake, safety, tmp_path):
    cfg = udp_config(tlog=str(tmp_path / "c.tlog"))  # udpin on an ephemeral port, no client

    async def main():
        link = Link(cfg, fake, safety, state_dir=str(tmp_path / "state"), autotick=False)
        await link.start()
        try:
            seq0 = link.endpoints[0].codec.mav.seq
            link.tick(0.0)
            return link, link.endpoints[0].codec.mav.seq - seq0
        finally:
            await link.aclose()

    link, packed = asyncio.run(main())
    assert packed == 0
    assert link._tlog.written == 0 and (tmp_path / "c.tlog").read_bytes() == b""


def test_tlog_hands_a_ticks_batch_over_only_every_half_second(tmp_path):
    w = TlogWriter(tmp_path / "d.tlog")
    w.start()
    pkt = M.MAVLink_heartbeat_message(6, 8, 0, 1, 0, 3).pack(M.MAVLink(None))
    try:
        w.write(pkt)
        w.flush(force=False)  # the first hand-over is due at once
        assert w._q.qsize() + w._taken == 1
        w.write(pkt)
        w.flush(force=False)  # a tick later: kept for the next hand-over
        assert len(w._batch) == 1
    finally:
        w.close()
    assert w.written == 2
