"""The daemon process wiring: start-up, READY/WATCHDOG/STOPPING, zero thrust on SIGTERM."""

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace

import can
import pytest

from autopilot.daemon.app import SWITCH_INTERVAL_S, Daemon
from autopilot.daemon.mavlink.settings import MavlinkConfig
from autopilot.daemon.settings import LogConfig, SensorsConfig, ThrustersConfig
from autopilot.errors import ConfigError
from sitl.esc_emulator import EscEmulator
from tests.conftest import ROOT


def daemon_cfg(vehicle, tmp_path, channel):
    d = replace(
        vehicle.daemon,
        sensors=SensorsConfig(),
        thrusters=ThrustersConfig("dronecan", {"interface": "virtual", "channel": channel}),
        log=LogConfig(dir=str(tmp_path / "log"), flush_interval=0.1),
        state_dir=str(tmp_path / "state"),
        mavlink=MavlinkConfig(endpoints=()),
    )
    return replace(vehicle, daemon=d)


@pytest.fixture
def notify_socket(tmp_path, monkeypatch):
    path = str(tmp_path / "notify.sock")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.setblocking(False)
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    monkeypatch.setenv("WATCHDOG_USEC", "200000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    yield s
    s.close()


def received(sock):
    out = []
    while True:
        try:
            out.append(sock.recv(4096).decode())
        except BlockingIOError:
            return out


def test_run_ready_watchdog_stop_and_zero_before_close(vehicle, tmp_path, notify_socket):
    cfg = daemon_cfg(vehicle, tmp_path, "app-test-1")
    esc_bus = can.Bus(interface="virtual", channel="app-test-1", receive_own_messages=False)
    esc = EscEmulator(esc_bus)

    async def scenario():
        d = Daemon(cfg)
        d.build()
        stop = asyncio.Event()
        task = asyncio.create_task(d.run(stop))
        # until it has flown 10 cycles (about 1 s; the bound only ends a broken run: on a busy
        # machine the start-up alone can take most of a second, which is not what is tested)
        t_end = time.monotonic() + 30.0
        while d.autopilot.cycles < 10 and time.monotonic() < t_end:
            esc.step(time.monotonic())
            await asyncio.sleep(0.01)
        seen = {e: esc.raw_command(e) for e in range(8)}
        seen["switch"] = sys.getswitchinterval()
        stop.set()
        rc = await task
        for _ in range(20):
            esc.step(time.monotonic())
        return d, rc, seen

    switch = sys.getswitchinterval()
    d, rc, seen = asyncio.run(scenario())
    esc_bus.shutdown()
    assert rc == 0
    # a thread gives the GIL back to the loop within SWITCH_INTERVAL_S while it runs, and the
    # process's own setting comes back after
    assert seen.pop("switch") == pytest.approx(SWITCH_INTERVAL_S) and sys.getswitchinterval() == switch
    assert all(v == 0 for v in seen.values())  # disarmed: zero on every thruster
    msgs = "\n".join(received(notify_socket))
    assert "READY=1" in msgs and "WATCHDOG=1" in msgs and "STOPPING=1" in msgs
    assert not d.thrusters.is_open  # closed, after the zero of shutdown
    assert d.cycle_log.rows > 5
    assert d.autopilot.cycles >= 8


def test_unknown_driver_is_a_config_error_naming_the_key(vehicle, tmp_path):
    cfg = daemon_cfg(vehicle, tmp_path, "app-test-2")
    cfg = replace(cfg, daemon=replace(cfg.daemon, thrusters=ThrustersConfig("warpdrive", {})))
    with pytest.raises(ConfigError, match="daemon.thrusters") as ei:
        Daemon(cfg).build()
    assert "warpdrive" in str(ei.value)


def test_sigterm_on_the_real_process(tmp_path):
    """auv-autopilot as a process: SIGTERM ends it cleanly (exit 0) after READY."""
    import yaml

    data = yaml.safe_load((ROOT / "config" / "cyclops.yaml").read_text())
    data.setdefault("daemon", {})
    data["daemon"].update(
        {
            "sensors": {},
            "thrusters": {"driver": "dronecan", "options": {"interface": "virtual", "channel": "x"}},
            "log": {"dir": str(tmp_path / "log")},
            "state_dir": str(tmp_path / "st"),
            "mavlink": {"endpoints": []},
        }
    )
    cfgp = tmp_path / "v.yaml"
    cfgp.write_text(yaml.safe_dump(data))
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "n.sock"))
    sock.settimeout(20)
    env = dict(os.environ, NOTIFY_SOCKET=str(tmp_path / "n.sock"))
    p = subprocess.Popen(
        [sys.executable, "-m", "autopilot", "--config", str(cfgp)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        msg = sock.recv(4096).decode()
        assert "READY=1" in msg
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=20)
        assert p.returncode == 0, out
        assert "STOPPING=1" in sock.recv(4096).decode()
    finally:
        if p.poll() is None:
            p.kill()
        sock.close()


def test_check_flag_reports_bad_config(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("model: {m_u: 1}\n")
    out = subprocess.run(
        [sys.executable, "-m", "autopilot", "--check", "--config", str(bad)], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert "bad.yaml" in out.stderr and "model" in out.stderr
