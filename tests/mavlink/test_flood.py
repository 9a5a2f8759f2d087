"""Hostile input: a flood of garbage datagrams never crashes the link or starves the loop."""

import asyncio
import random
import socket
import threading
import time

import numpy as np

from autopilot.daemon.mavlink.dialect import mavlink
from tests.mavlink.helpers import Client, LinkHarness, M, udp_config

N_DATAGRAMS = 20_000
PERIOD = 0.01  # s, the stand-in control loop


def _garbage(rng: random.Random) -> bytes:
    kind = rng.random()
    if kind < 0.5:
        return rng.randbytes(rng.randint(1, 300))
    # MAVLink-looking: right marker, random header/length/CRC (bad CRC, wrong lengths, unknown ids)
    body = rng.randbytes(rng.randint(0, 280))
    return bytes([mavlink.PROTOCOL_MARKER_V2, rng.randint(0, 255), rng.choice((0, 1, 0x80))]) + body


def test_garbage_flood_keeps_loop_period(fake, safety, tmp_path):
    stop = threading.Event()

    async def periodic():
        late = []
        nxt = time.monotonic()
        while not stop.is_set():
            nxt += PERIOD
            await asyncio.sleep(max(0.0, nxt - time.monotonic()))
            late.append(time.monotonic() - nxt)
        return late

    h = LinkHarness(udp_config(), fake, safety, str(tmp_path / "state"), extra=periodic).start()
    c = Client(h.port)
    assert c.recv("HEARTBEAT") is not None
    rng = random.Random(4)
    payloads = [_garbage(rng) for _ in range(1000)]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic()
    for i in range(N_DATAGRAMS):
        sock.sendto(payloads[i % len(payloads)], ("127.0.0.1", h.port))
        if i % 100 == 0:
            time.sleep(0.004)  # ≤ ~20k datagrams/s: a flood, yet most of it reaches the link
    sent_s = time.monotonic() - t0
    time.sleep(0.3)
    ack = c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED  # still answering
    stop.set()
    st = h.link.stats_total()
    h.stop()
    late = np.array(h.extra_result)
    assert sent_s < 30
    assert len(late) > 10
    assert np.percentile(late, 99) < 0.05, f"p99 lateness {np.percentile(late, 99) * 1e3:.1f} ms"
    assert st.datagrams > 1000  # the kernel drops what the socket buffer cannot hold
    assert st.malformed + st.dropped_in > st.datagrams // 2
    assert st.bad_crc > 0 and st.bad_prefix > 0 and (st.truncated + st.bad_length) > 0
    assert st.handler_errors == 0
    sock.close()
    c.close()


def test_valid_but_hostile_messages_are_harmless(client, harness, fake):
    """Well-formed messages with absurd contents are refused or ignored, never crash."""
    mav = client.mav
    mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, float("nan"), 0, 0, 0, 0, 0, 0)
    assert client.recv("COMMAND_ACK").result == M.MAV_RESULT_DENIED
    mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 1e30, 1, 0, 0, 0, 0, 0)
    assert client.recv("COMMAND_ACK").result in (M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_DENIED)
    mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, float("inf"), 0, 0, 0, 0, 0)
    assert client.recv("COMMAND_ACK").result == M.MAV_RESULT_DENIED
    mav.param_request_read_send(1, 1, b"\xff\xfe", -1)
    assert client.recv("PARAM_ERROR") is not None
    mav.file_transfer_protocol_send(0, 1, 1, [0] * 251)
    mav.setup_signing_send(1, 1, [1] * 32, 0)  # untrusted link
    assert client.wait_text("SETUP_SIGNING refused") is not None
    assert harness.link.stats_total().handler_errors == 0 and not fake.armed
