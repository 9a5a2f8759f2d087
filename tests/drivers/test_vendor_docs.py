"""Driver and emulator behaviour checked against what the vendors document (issue 11, item 9).

Each test names the public source it follows: Water Linked's DVL protocol document
(``waterlinked/waterlinked.github.io`` ``docs/dvl/dvl-protocol.md``) and TCP parser
(``waterlinked/dvl-python``), KELLER's official Python library
(``KELLERAGfuerDruckmesstechnik/keller_protocol_python``) and the DSP-1760 driver of ESA-PRL
(``ESA-PRL/drivers-dsp1760``), which encodes the data rates of KVH's ICD.
"""

from __future__ import annotations

import json
import math
import struct

import pytest
from driver_peer import Peer, run, wait_until

from drivers import registry
from drivers.base import ParserStats
from drivers.dvl.pd6 import Pd6Options, Pd6Parser
from drivers.dvl.waterlinked_json import WaterLinkedJsonParser
from drivers.errors import DriverConfigError
from drivers.gyro.kvh_dsp1760 import DATA_RATES, KvhDsp1760, KvhOptions
from drivers.pressure.keller import (
    KellerParser,
    crc16_keller,
    f48_request,
    f66_request,
    f69_request,
)
from drivers.samples import PositionSample, VelocitySample
from sitl.devices.dvl import WaterLinkedDvlServer
from sitl.devices.encoders import encode_pd6
from sitl.devices.gyro import KvhGyroServer
from sitl.devices.keller_device import KellerDevice
from sitl.devices.pressure import KellerServer
from sitl.scenario import DvlEmulation, GyroEmulation, PressureEmulation

# -- Water Linked JSON over TCP: lines end with CR LF ---------------------------------------------


def _split_like_water_linked(stream: bytes) -> list[str]:
    """Cut a TCP stream into messages the way Water Linked's ``dvl_tcp_parser.py`` does: on
    ``"\\r\\n"`` only (a bare LF stays inside the message, which then fails to decode)."""
    *messages, _tail = stream.decode().split("\r\n")
    return messages


def _emulated_stream(commands: list[bytes]) -> bytes:
    dvl = WaterLinkedDvlServer(DvlEmulation(latency=0.0))
    x = (0.0, 0.0, 2.0, 0.0, 0.2, -0.1, 0.05, 0.0)  # 8 m above the bottom, moving
    for k in range(20):
        dvl.tick(0.05 * k, x)
    stream = b"".join(dvl.line.pop_due(10.0))
    return stream + b"".join(dvl._respond(c.rstrip(b"\n")) for c in commands)  # as on_data splits


def test_emulator_lines_end_in_crlf_and_split_as_water_linked_splits_them():
    """Water Linked's TCP parser (``waterlinked/dvl-python``, ``tcp/dvl_tcp_parser.py``,
    ``buffer.split("\\r\\n")``) only ends a message at CR LF: every line of the emulated A50 must
    end so, reports and command responses alike, or that parser glues reports together."""
    stream = _emulated_stream([b'{"command":"get_config"}\n', b'{"command":"reset_dead_reckoning"}\r\n'])
    assert stream.endswith(b"\r\n")
    assert stream.count(b"\n") == stream.count(b"\r\n")  # no bare LF anywhere
    messages = [json.loads(m) for m in _split_like_water_linked(stream)]
    types = [m["type"] for m in messages]
    assert {"velocity", "position_local", "response"} <= set(types)
    assert len(messages) == stream.count(b"\r\n")
    assert [m["response_to"] for m in messages if m["type"] == "response"] == ["get_config", "reset_dead_reckoning"]


def test_json_driver_accepts_crlf_lf_and_cr():
    """The driver reads the A50's CR LF and a bare LF or CR (older firmware, other tools)."""
    stream = _emulated_stream([])
    n_crlf = len(WaterLinkedJsonParser().feed(stream, 0.0))
    assert n_crlf == stream.count(b"\r\n") > 0
    for eol in (b"\n", b"\r"):
        p = WaterLinkedJsonParser()
        out = p.feed(stream.replace(b"\r\n", eol), 0.0)
        assert len(out) == n_crlf
        assert {type(s) for s in out} == {VelocitySample, PositionSample}
        assert p.stats.frames_bad == 0


# -- PD6 from a Water Linked DVL ---------------------------------------------------------------------

WL_PD6_EXAMPLE = (
    b":SA, +0.00, +0.00,  0.00\r\n"
    b":TS,22020812061800, 0.0, +0.0,   0.0,1475.0,  0\r\n"
    b":WI,    +0,    +0,    +0,    +0,V\r\n"
    b":WS,    +0,    +0,    +0,V\r\n"
    b":WE,    +0,    +0,    +0,V\r\n"
    b":WD,       +0.00,       +0.00,       +0.00,   0.00,  0.00\r\n"
    b":BI,  +123,  -420, +2000,    +0,A\r\n"
    b":BS,  -420,  +123, +2000,A\r\n"
    b":BE,    +0,    +0,    +0,V\r\n"
    b":BD,       +0.00,       +0.00,       +0.00,   5.32,  0.00\r\n"
)
"""Water Linked's PD6 example output (``docs/dvl/dvl-protocol.md``, "PD6 protocol (TCP/Serial)",
"Example output"). The same document defines: ``:BI`` "Axis used in the BI sentence is the
vehicle frame" (x forward, y starboard, z down); ``:BS`` T = "Y axis velocity", L = "X axis
velocity", N = "Z axis velocity" (positive down, as ``wrz``'s vz); ``:BD`` east, north, up
distances and time since the last good velocity "Always 0", range to bottom = "Current
altitude"; ``:BS`` fields ``±TTTTTTTT.TT`` (mm/s, with decimals)."""


def wl_pd6(**kw) -> Pd6Parser:
    return Pd6Parser(vendor="waterlinked", **kw)


def test_wl_pd6_example_ship_frame_gives_the_vehicle_velocity_down_positive():
    p = wl_pd6()
    v1, v2 = p.feed(WL_PD6_EXAMPLE + WL_PD6_EXAMPLE, 3.0)
    # BS T = vy, L = vx, N = vz (down): the heave velocity is +2.0 m/s down, not -2.0
    assert (v1.vx, v1.vy, v1.vz, v1.valid) == (0.123, -0.42, 2.0, True)
    assert math.isnan(v1.altitude) and v2.altitude == 5.32
    assert p.stats == ParserStats(frames_ok=20)


def test_wl_pd6_bd_gives_no_position():
    """``:BD`` distances are always 0 on a Water Linked unit: a 'valid' (0, 0) position per
    ensemble would pin the position estimate at the origin, so none is reported; the range to
    bottom is still used as the altitude."""
    p = wl_pd6()
    out = p.feed(WL_PD6_EXAMPLE * 5, 0.0)
    assert not [s for s in out if isinstance(s, PositionSample)]
    assert [s.altitude for s in out][1:] == [5.32] * 4
    # a Teledyne unit's :BD is a real distance made good, still reported
    teledyne = Pd6Parser().feed(encode_pd6(0.1, 0.0, 0.0, distance=(1.5, 2.5, -0.5)), 0.0)
    assert teledyne[1] == PositionSample(t=0.0, x=2.5, y=1.5, z=0.5, valid=True)


def test_wl_pd6_instrument_frame_is_the_vehicle_frame():
    """Water Linked's ``:BI`` X is forward and Y starboard (not Teledyne's X starboard, Y
    forward): frame=instrument and frame=ship agree on the example."""
    (v,) = wl_pd6(frame="instrument").feed(WL_PD6_EXAMPLE, 0.0)
    assert (v.vx, v.vy, v.vz, v.valid, v.fom) == (0.123, -0.42, 2.0, True, 0.0)
    (ship,) = wl_pd6().feed(WL_PD6_EXAMPLE, 0.0)
    assert (ship.vx, ship.vy, ship.vz) == (v.vx, v.vy, v.vz)


def test_wl_pd6_bs_decimals_are_parsed():
    """``:BS,±TTTTTTTT.TT,±LLLLLLLL.LL,±NNNNNNN.NN,S`` (mm/s with two decimals)."""
    p = wl_pd6()
    (v,) = p.feed(b":BS,     -420.50,     +123.25,    +2000.00,A\r\n", 0.0)
    assert (v.vx, v.vy, v.vz, v.valid) == (0.12325, -0.4205, 2.0, True)
    (v,) = Pd6Parser().feed(b":BS,  -420.5,  +123.25, +2000.0,A\r\n", 0.0)  # Teledyne too
    assert (v.vx, v.vy, v.vz) == (0.12325, -0.4205, -2.0)
    assert p.stats.frames_bad == 0


def test_wl_pd6_encoder_reproduces_the_documented_lines():
    lines = encode_pd6(0.123, -0.42, 2.0, altitude=5.32, vendor="waterlinked")
    assert lines == b"".join(x + b"\r\n" for x in WL_PD6_EXAMPLE.split(b"\r\n") if x[:3] in (b":BI", b":BS", b":BD"))
    (v,) = wl_pd6().feed(lines, 0.0)
    assert (v.vx, v.vy, v.vz) == (0.123, -0.42, 2.0)


def test_wl_pd6_driver_option():
    o = Pd6Options(vendor="waterlinked")
    assert o.vertical is None  # the vendor's: down
    drv = registry.create("dvl", "pd6", {"vendor": "waterlinked", "frame": "instrument"})
    (v,) = drv.parser.feed(WL_PD6_EXAMPLE, 0.0)
    assert (v.vx, v.vy, v.vz) == (0.123, -0.42, 2.0)
    # an explicit vertical still wins over the vendor's
    (v,) = registry.create("dvl", "pd6", {"vendor": "waterlinked", "vertical": "up"}).parser.feed(WL_PD6_EXAMPLE, 0.0)
    assert v.vz == -2.0
    with pytest.raises(DriverConfigError, match="vendor"):
        registry.create("dvl", "pd6", {"vendor": "nortek"})


# -- KELLER bus: F69 (serial number) and F66 (address), as KELLER's library calls them -------------


def _library_read(device, command: list[int], read_byte_count: int) -> bytes:
    """What ``KellerProtocol._send_receive`` of KELLER's library
    (``keller_protocol/keller_protocol.py``) does with a reply: append the CRC (high byte
    first), send, read exactly ``read_byte_count`` bytes, check their CRC-16 and refuse a
    function byte > 127 (a device error)."""
    request = bytes(command) + crc16_keller(bytes(command))
    answer = device.feed(request)
    assert len(answer) == read_byte_count, answer.hex()
    assert crc16_keller(answer[:-2]) == answer[-2:]
    assert answer[1] <= 127, f"device error {answer[1]}"
    return answer


def _emulated_keller() -> KellerDevice:
    server = KellerServer(PressureEmulation(), {"address": 1}, 1025.0, 9.81, lambda: (0.0,) * 8, lambda: 0.0)
    return server.device


def test_emulator_answers_f69_and_f66_as_kellers_library_reads_them():
    """KELLER's official library (``KELLERAGfuerDruckmesstechnik/keller_protocol_python``):
    ``f48`` reads 10 bytes; ``f69`` sends ``[addr, 69]``, reads 8 bytes and takes the serial
    number as big-endian ``answer[2:6]``; ``f66`` sends ``[addr, 66, new]``, reads 5 bytes and
    takes the address from ``answer[2]`` (its test reads the address back with ``f66(250, 0)``
    after setting it). The SITL emulator answered both with "not implemented"."""
    dev = _emulated_keller()
    _library_read(dev, [1, 48], 10)  # the library (and its tests) call F48 first
    answer = _library_read(dev, [1, 69], 8)
    assert int.from_bytes(answer[2:6], byteorder="big", signed=False) == dev.serial_number
    assert _library_read(dev, [250, 66, 0], 5)[2] == 1  # read the address
    assert _library_read(dev, [1, 66, 42], 5)[2] == 42  # set it: confirmed by the device
    assert _library_read(dev, [250, 66, 0], 5)[2] == 42
    assert dev.feed(f69_request(1)) == b""  # the old address is no longer answered
    assert _library_read(dev, [42, 69], 8)[:2] == bytes([42, 69])
    assert _library_read(dev, [42, 66, 1], 5)[2] == 1  # and back, as the library's test does


def test_f69_f66_need_f48_and_bad_address_refused():
    dev = KellerDevice(address=1)
    assert dev.feed(f69_request(1))[1] == 69 | 0x80  # not initialised
    dev.feed(f48_request(1))
    assert dev.feed(f66_request(1, 0))[1] == 66 | 0x80  # 0 only reads, and only through 250
    assert dev.address == 1


def test_parser_decodes_f69_and_f66_replies():
    dev = KellerDevice(address=1, serial_number=0xDEADBEEF, require_init=False)
    p = KellerParser(address=1)
    for req in (f69_request(1), f66_request(1, 1)):
        p.expect(req)
        # through an echoing RS-485 adapter (an F66 reply is byte for byte its request, so
        # without the echo it would be taken for one: the driver never sends F66)
        assert p.feed(req + dev.feed(req), 0.0) == []
    assert p.serial_number == 0xDEADBEEF
    assert [(e.kind, e.value) for e in p.events] == [("f69", 0xDEADBEEF), ("f66", 1)]
    assert p.stats.frames_ok == 2 and p.stats.frames_bad == 0 and p.stats.device_errors == 0
    assert struct.pack(">I", 0xDEADBEEF) in dev.feed(f69_request(1))


def test_driver_reads_the_serial_number_once_per_connection():
    """The driver logs which transmitter it reads (F69 after the first poll of a connection)."""

    async def body():
        async with Peer(responder=lambda: KellerDevice(address=1, serial_number=7654321)) as peer:
            opts = {"url": f"socket://127.0.0.1:{peer.port}", "rate_hz": 50.0, "reply_timeout": 0.5}
            async with registry.create("pressure", "keller", opts) as drv:
                await wait_until(lambda: drv.stats.samples >= 3)
                assert drv.serial_number == 7654321 and drv.firmware is not None
                assert peer.received.count(f69_request(1)) == 1
                assert drv.stats.device_errors == 0

    run(body)


# -- KVH DSP-1760: =DR takes a fixed set of rates -----------------------------------------------------

ICD_RATES = (1, 5, 10, 25, 50, 100, 250, 500, 750, 1000)
"""The ``=DR`` rates of ESA-PRL's DSP-1760 driver (``ESA-PRL/drivers-dsp1760``
``src/dsp1760.cpp``, ``setDataRate``: any other rate is "Data rate not valid"), from KVH's ICD."""


def test_driver_options_take_only_the_documented_data_rates():
    assert tuple(DATA_RATES) == ICD_RATES
    for hz in ICD_RATES:
        assert KvhOptions(rate_hz=float(hz)).rate_hz == hz
    for hz in (0.5, 2.0, 200.0, 333.0, 999.0, 1001.0):
        with pytest.raises(DriverConfigError, match="rate_hz"):
            KvhOptions(rate_hz=hz)
    cmds = KvhDsp1760("gyro", {"rate_hz": 250, "configure": True}).config_commands()
    assert b"=DR,250\r\n" in cmds


def test_emulated_unit_ignores_an_undocumented_data_rate():
    """Like the unit, the emulator keeps its rate on ``=DR,200`` (not in the set) and takes
    ``=DR,250``; it cannot be started at a rate the unit does not have."""
    gyro = KvhGyroServer(GyroEmulation(), {"rate_hz": 100.0})
    gyro.on_data(b"=CONFIG,1\r\n=DR,200\r\n=DR,0\r\n=DR,fast\r\n=CONFIG,0\r\n", None)
    assert gyro.rate_hz == 100.0 and gyro.rejected_commands == 3
    gyro.on_data(b"=DR,250\r\n", None)
    assert gyro.rate_hz == 250.0
    with pytest.raises(ValueError, match="rate_hz"):
        KvhGyroServer(GyroEmulation(rate_hz=200.0), {})
