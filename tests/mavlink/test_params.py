"""ParamStore: names, validation exactly as config, atomic persistence; the protocol over UDP."""

import json
import os

import numpy as np
import pytest

from autopilot.control.gains import GainSet
from autopilot.daemon import params as P
from autopilot.daemon.params import ParamStore, atomic_write
from autopilot.daemon.settings import Action, SafetyConfig
from tests.mavlink.helpers import M


def test_names_unique_short_and_complete(store):
    names = store.names()
    assert len(names) == len(set(names)) == 57
    assert all(len(n) <= 16 for n in names)
    for n in ("PD_KX_X", "SMC_OMEGA_YAW", "ISMC_KP_Z", "ISMC_SLIM", "ISMC_SWITCH", "FS_GCS_TOUT", "FS_GCS_ACT"):
        assert n in names
    assert store.get("ISMC_OMEGA_Z") == 2.5 and store.get("FS_GCS_ACT") == P.ACTION_CODES[Action.HOLD]


def test_set_valid_calls_on_change(store):
    assert store.set("ISMC_KP_Z", 5.0).accepted
    assert store.get("ISMC_KP_Z") == 5.0
    assert isinstance(store.changes[-1], GainSet) and store.changes[-1].ismc.k_p[2] == 5.0
    assert store.set("FS_GCS_ACT", 2).accepted
    assert isinstance(store.changes[-1], SafetyConfig) and store.changes[-1].gcs_lost is Action.SURFACE


@pytest.mark.parametrize("name, value, why", [
    ("ISMC_KI_Z", -1.0, "must be > 0"),  # k_d λ² + k_p λ + k_i not Hurwitz (caught as positivity)
    ("PD_KV_X", 0.0, "must be > 0"),
    ("SMC_KSW_Z", 50.0, "sampled loop unstable"),
    ("ISMC_OMEGA_X", 0.05, "sampled loop"),
    ("FS_GCS_TOUT", 0.01, "gcs_timeout"),
    ("FS_GCS_ACT", 7, "0 warn"),
    ("FS_OVERRUNS", 2.5, "integer"),
    ("ISMC_SWITCH", 3, "tanh"),
    ("PD_KX_X", float("nan"), "not finite"),
])
def test_set_refused_keeps_old_value(store, name, value, why):
    old = store.get(name)
    res = store.set(name, value)
    assert not res.accepted and why in res.reason and name in res.reason
    assert store.get(name) == old and store.changes == []


def test_unknown_name(store):
    assert not store.set("NOPE", 1).accepted
    with pytest.raises(KeyError):
        store.get("NOPE")


def test_persistence_across_restart(vehicle, tmp_path):
    a = ParamStore(vehicle, tmp_path)
    assert a.set("ISMC_KP_Z", 5.5).accepted and a.set("FS_ARM_FRESH", 3).accepted
    a.close()
    doc = json.loads((tmp_path / "params.json").read_text())
    assert doc == {"version": 1, "params": {"ISMC_KP_Z": 5.5, "FS_ARM_FRESH": 3.0}}
    b = ParamStore(vehicle, tmp_path)
    assert b.get("ISMC_KP_Z") == 5.5 and b.gains.ismc.k_p[2] == 5.5
    assert b.safety.arm_requires_fresh == ("dvl", "gyro") and b.load_problems == []
    b.close()


@pytest.mark.parametrize("content", [b"{not json", b"\xff\xfe", b'{"version": 1, "params": []}',
                                     b'{"version": 9, "params": {}}',
                                     b'{"version": 1, "params": {"SMC_KSW_Z": 50.0, "ISMC_KP_Z": 5.0}}',
                                     b'{"version": 1, "params": {"ISMC_KP_Z": "x"}}'])
def test_corrupt_or_invalid_file_is_ignored_whole(vehicle, tmp_path, content):
    (tmp_path / "params.json").write_bytes(content)
    s = ParamStore(vehicle, tmp_path)
    assert s.load_problems and s.gains == vehicle.control.gains  # nothing half-applied
    s.close()


@pytest.mark.parametrize("fail", ["replace", "fsync", "write"])
def test_write_killed_halfway_leaves_old_file(vehicle, tmp_path, monkeypatch, fail):
    a = ParamStore(vehicle, tmp_path)
    assert a.set("ISMC_KP_Z", 5.5).accepted and a.flush()
    good = (tmp_path / "params.json").read_bytes()

    def boom(*args, **kw):
        raise OSError(5, "simulated power cut")

    if fail == "write":
        real = os.fdopen

        def fdopen(fd, mode="r", *args, **kw):
            f = real(fd, mode, *args, **kw)
            f.write(b'{"version": 1, "par')  # half the new file, then the cut
            f.flush()
            raise OSError(5, "simulated power cut")
        monkeypatch.setattr(P.os, "fdopen", fdopen)
    else:
        monkeypatch.setattr(P.os, fail, boom)
    assert a.set("ISMC_KP_Z", 4.5).accepted  # accepted in memory; the write fails
    a.flush()
    monkeypatch.undo()
    assert a._writer.errors == 1
    assert (tmp_path / "params.json").read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["params.json"]  # temp file removed
    b = ParamStore(vehicle, tmp_path)
    assert b.get("ISMC_KP_Z") == 5.5 and not b.load_problems
    a.close()
    b.close()


def test_atomic_write_replaces(tmp_path):
    atomic_write(tmp_path / "f", b"one")
    atomic_write(tmp_path / "f", b"two")
    assert (tmp_path / "f").read_bytes() == b"two"


# ---------------------------------------------------------------- over MAVLink


def _values(client, n, timeout=3.0):
    out = {}
    while len(out) < n:
        m = client.recv("PARAM_VALUE", timeout)
        if m is None:
            break
        out[m.param_index] = m
    return out


def test_param_list_count_and_index(client, store):
    client.mav.param_request_list_send(1, 1)
    vals = _values(client, len(store.names()))
    n = len(store.names())
    assert sorted(vals) == list(range(n))
    for i, m in vals.items():
        assert m.param_count == n and m.param_id == store.names()[i]
        assert m.param_type == M.MAV_PARAM_TYPE_REAL32
        assert m.param_value == pytest.approx(store.get(m.param_id), rel=1e-6)


def test_param_read_by_name_and_index(client, store):
    client.mav.param_request_read_send(1, 1, b"ISMC_KP_Z", -1)
    m = client.recv("PARAM_VALUE")
    assert m.param_id == "ISMC_KP_Z" and m.param_index == store.names().index("ISMC_KP_Z") and m.param_value == 4.0
    client.mav.param_request_read_send(1, 1, b"", 3)
    assert client.recv("PARAM_VALUE").param_id == store.names()[3]
    client.mav.param_request_read_send(1, 1, b"NO_SUCH", -1)
    err = client.recv("PARAM_ERROR")
    assert err.param_id == "NO_SUCH" and err.error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST
    client.mav.param_request_read_send(1, 1, b"", 999)
    assert client.recv("PARAM_ERROR").param_index == 999


def test_param_set_valid_and_refused(client, store, tmp_path):
    client.mav.param_set_send(1, 1, b"ISMC_KP_Z", 5.0, M.MAV_PARAM_TYPE_REAL32)
    m = client.recv("PARAM_VALUE")
    assert m.param_id == "ISMC_KP_Z" and m.param_value == 5.0
    assert store.changes and store.changes[-1].ismc.k_p[2] == 5.0
    # sampled-unstable: refused, reason in STATUSTEXT, old value echoed, PARAM_ERROR
    client.mav.param_set_send(1, 1, b"SMC_KSW_Z", 50.0, M.MAV_PARAM_TYPE_REAL32)
    m = client.recv("PARAM_VALUE")
    assert m.param_id == "SMC_KSW_Z" and m.param_value == 5.0
    assert client.recv("PARAM_ERROR").error == M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    text = client.wait_text("param refused")
    assert "SMC_KSW_Z" in text and "sampled loop unstable" in text
    # non-Hurwitz / non-positive ISMC gains: refused the same way
    client.mav.param_set_send(1, 1, b"ISMC_KI_Y", -2.0, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_VALUE").param_value == 4.0
    assert "must be > 0" in client.wait_text("ISMC_KI_Y")
    client.mav.param_set_send(1, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_ERROR").error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST
    assert store.flush()
    doc = json.loads((tmp_path / "state" / "params.json").read_text())
    assert doc["params"] == {"ISMC_KP_Z": 5.0}


def test_float32_values_roundtrip(client, store):
    client.mav.param_set_send(1, 1, b"PD_KX_YAW", 0.3, M.MAV_PARAM_TYPE_REAL32)
    m = client.recv("PARAM_VALUE")
    assert m.param_value == np.float32(0.3)
