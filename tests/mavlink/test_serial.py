"""The serial endpoint (tether modem) over a pty: heartbeats out, commands in, acks back."""

import os
import select
import time

from autopilot.daemon.mavlink.dialect import mavlink
from autopilot.daemon.mavlink.settings import EndpointConfig, MavlinkConfig
from tests.mavlink.helpers import LinkHarness, M


def _read_until(fd, mav, mtype, timeout=3.0, cond=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        r, _, _ = select.select([fd], [], [], 0.1)
        if not r:
            continue
        for m in mav.parse_buffer(os.read(fd, 4096)) or []:
            if m.get_type() == mtype and (cond is None or cond(m)):
                return m
    return None


def test_serial_pty_roundtrip(fake, safety, tmp_path):
    master, slave = os.openpty()
    cfg = MavlinkConfig(endpoints=(EndpointConfig(kind="serial", address=os.ttyname(slave), baud=115200),))
    h = LinkHarness(cfg, fake, safety, str(tmp_path / "state")).start()
    try:
        gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        gcs.robust_parsing = True
        hb = _read_until(master, gcs, "HEARTBEAT")
        assert hb is not None and hb.type == M.MAV_TYPE_SUBMARINE
        cmd = mavlink.MAVLink_command_long_message(1, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        os.write(master, cmd.pack(gcs)[:7])  # a packet split across reads
        time.sleep(0.05)
        os.write(master, bytes(cmd.get_msgbuf()[7:]))
        ack = _read_until(master, gcs, "COMMAND_ACK")
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED and fake.armed
    finally:
        h.stop()
        os.close(master)
        os.close(slave)
