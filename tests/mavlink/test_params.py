"""ParamStore: names, validation exactly as config, atomic persistence; the protocol over UDP."""

import json
import os
import subprocess
import sys
import threading
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from autopilot.control.gains import GainSet
from autopilot.daemon import durable as D
from autopilot.daemon import params as P
from autopilot.daemon import paramtable as T
from autopilot.daemon.params import ParamStore, atomic_write
from autopilot.daemon.settings import Action, SafetyConfig
from tests.mavlink.helpers import M, wait_for


def test_names_unique_short_and_complete(store):
    names = store.names()
    assert len(names) == len(set(names)) == 60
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


@pytest.mark.parametrize(
    "name, value, why",
    [
        ("ISMC_KI_Z", -1.0, "outside [0.001, 50] 1/s²"),  # k_d λ² + k_p λ + k_i not Hurwitz
        ("PD_KV_X", 0.0, "outside [0.1, 20] 1/s"),
        ("FS_GCS_TOUT", 0.01, "outside [1, 120] s"),
        ("FS_GCS_ACT", 7, "0 warn"),
        ("FS_OVERRUNS", 2.5, "integer"),
        ("ISMC_SWITCH", 3, "tanh"),
        ("PD_KX_X", float("nan"), "not finite"),
    ],
)
def test_set_refused_keeps_old_value(store, name, value, why):
    old = store.get(name)
    res = store.set(name, value)
    assert not res.accepted and why in res.reason and name in res.reason
    assert store.get(name) == old and store.changes == []


# ---------------------------------------------------------------- the table, safety


def test_table_matches_the_store_and_the_vehicle_file(vehicle):
    st = ParamStore(vehicle)
    assert [d.name for d in T.PARAMS] == st.names()
    for d in T.PARAMS:
        assert d.min <= d.default <= d.max and d.unit is not None and d.description
        assert st.get(d.name) == d.default, d.name  # config/cyclops.yaml = the table's defaults
        assert st.definition(d.name) is d
    for prefix, ctrl, fld in T.VECTOR_GAINS:  # the table's config keys are the store's
        for i, sfx in enumerate(T.AXIS_SUFFIX):
            assert T.BY_NAME[f"{prefix}_{sfx}"].key == f"control.gains.{ctrl}.{fld}[{i}]"
    assert all(d.safety for d in T.PARAMS if d.name.startswith("FS_"))
    assert not any(d.safety for d in T.PARAMS if not d.name.startswith("FS_"))
    assert "| FS_SURF_THR | N | [0, 100] |" in T.markdown()


def test_table_imports_nothing_with_side_effects():
    code = (
        "import sys; import autopilot.daemon.paramtable; print(sorted(k for k in sys.modules if k in "
        "('asyncio', 'numpy', 'yaml', 'pymavlink', 'autopilot.daemon.params')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# Accepted and persisted before the table (the reliability campaign's list).
HOSTILE = [
    ("FS_DEPTH_LIM", 1e-38, "outside [0.5, 100] m"),
    ("ISMC_SLIM", 3.4e38, "outside [1, 20] Ω"),
    ("FS_SURF_THR", 0.0, "disables the failsafe"),
    ("FS_ARM_FRESH", 0.0, "switches off the dvl/gyro/pressure/thrusters check"),
    ("FS_DVL_ACT", 0.0, "0 (warn) disables the failsafe"),
    ("ISMC_KSW_Z", 0.0, "outside [0.01, 20] m/s²"),
    ("FS_GCS_TOUT", 1e6, "outside [1, 120] s"),
    ("FS_OVERRUNS", 1000, "outside [1, 50] cycles"),
    ("PD_KX_X", 1e9, "outside [0.01, 25] 1/s²"),
]


@pytest.mark.parametrize("name, value, why", HOSTILE)
def test_hostile_values_refused_with_range_and_not_persisted(vehicle, tmp_path, name, value, why):
    st = ParamStore(vehicle, tmp_path)
    old = st.get(name)
    res = st.set(name, value)
    assert not res.accepted and why in res.reason and res.reason.startswith(name)
    assert st.get(name) == old and not (tmp_path / "params.json").exists()
    st.close()


def test_disabling_a_failsafe_needs_the_config_switch(vehicle):
    st = ParamStore(vehicle, safety=replace(vehicle.daemon.safety, allow_disabling_failsafes=True))
    assert st.set("FS_DVL_ACT", 0).accepted and st.safety.dvl_stale is Action.WARN
    assert st.set("FS_SURF_THR", 5).accepted and st.set("FS_ARM_FRESH", 3).accepted
    assert st.safety.arm_requires_fresh == ("dvl", "gyro")
    res = st.set("FS_SURF_THR", 150)  # the range still holds
    assert not res.accepted and "outside [0, 100] N" in res.reason
    strict = ParamStore(vehicle)
    assert strict.set("FS_ARM_FRESH", 15).accepted  # keeping every bit is fine
    assert strict.set("FS_SURF_THR", 10).accepted and strict.set("FS_GCS_ACT", 3).accepted
    assert strict.definition("FS_ARM_FRESH").keep_bits


def test_safety_parameters_only_disarmed(vehicle):
    armed = [True]
    st = ParamStore(vehicle, armed=lambda: armed[0])
    for name, value in (("FS_DEPTH_LIM", 50.0), ("FS_SURF_THR", 30.0), ("FS_GCS_ACT", 2), ("FS_GCS_TOUT", 10)):
        res = st.set(name, value)
        assert not res.accepted and res.temporarily and res.error == "armed" and "disarmed" in res.reason
        assert st.get(name) != value
    assert st.set("ISMC_KP_Z", 5.0).accepted  # tuning gains in flight is allowed
    armed[0] = False
    assert st.set("FS_DEPTH_LIM", 50.0).accepted and st.safety.depth_limit == 50.0


def test_attach_params_knows_the_armed_state(vehicle, tmp_path):
    class Vehicle:
        armed = True

        def snapshot(self):
            return SimpleNamespace(armed=self.armed)

        def apply_gains(self, g):
            pass

        def apply_safety(self, s):
            pass

    cfg = replace(vehicle, daemon=replace(vehicle.daemon, state_dir=str(tmp_path)))
    v = Vehicle()
    st = P.attach_params(cfg, v)
    assert st.set("FS_DEPTH_LIM", 10).error == "armed"
    v.armed = False
    assert st.set("FS_DEPTH_LIM", 10).accepted
    st.close()


def test_hostile_overrides_file_ignored_whole(vehicle, tmp_path):
    (tmp_path / "params.json").write_text('{"version": 1, "params": {"ISMC_KP_Z": 5.0, "FS_SURF_THR": 0.0}}')
    st = ParamStore(vehicle, tmp_path)
    assert st.load_problems and "disables" in st.load_problems[0]
    assert st.get("ISMC_KP_Z") == 4.0 and st.get("FS_SURF_THR") == 20.0
    st.close()


# ---------------------------------------------------------------- durability


def test_stale_temp_files_removed_at_start(vehicle, tmp_path):
    (tmp_path / ".params.json.abc123.tmp").write_bytes(b'{"version": 1, "par')
    (tmp_path / ".params.json.x.tmp").write_bytes(b"")
    (tmp_path / "other.tmp").write_bytes(b"keep")
    st = ParamStore(vehicle, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.tmp"]
    st.close()


def test_failed_write_voids_the_sets_queued_on_top(vehicle, tmp_path, monkeypatch):
    """Set B validated on top of A's pending value must not reach the disk when A's write fails."""
    st = ParamStore(vehicle, tmp_path)
    gate, calls = threading.Event(), []
    real = D.atomic_write

    def write(path, data):
        calls.append(json.loads(data))
        if len(calls) == 1:
            gate.wait(5)
            raise OSError(28, "No space left on device")
        real(path, data)

    monkeypatch.setattr(D, "atomic_write", write)
    results = []
    now = lambda fn, *a: fn(*a)  # noqa: E731 (deliver on the writer thread)
    st.submit("ISMC_KP_Z", 5.0, results.append, deliver=now)
    assert wait_for(lambda: calls)
    st.submit("ISMC_KI_Z", 3.0, results.append, deliver=now)  # validated with KP_Z = 5 pending
    gate.set()
    assert st.flush() and len(results) == 2
    assert not results[0].accepted and "No space left" in results[0].reason
    assert not results[1].accepted and len(calls) == 1  # never written
    assert st.get("ISMC_KP_Z") == 4.0 and st.get("ISMC_KI_Z") == 4.0
    assert st.set("ISMC_KI_Z", 3.0).accepted  # a fresh set after the failure works
    assert json.loads((tmp_path / "params.json").read_text())["params"] == {"ISMC_KI_Z": 3.0}
    st.close()


def test_unknown_name(store):
    assert not store.set("NOPE", 1).accepted
    with pytest.raises(KeyError):
        store.get("NOPE")


def test_persistence_across_restart(vehicle, tmp_path):
    a = ParamStore(vehicle, tmp_path)
    assert a.set("ISMC_KP_Z", 5.5).accepted and a.set("FS_GCS_TOUT", 9).accepted
    a.close()
    doc = json.loads((tmp_path / "params.json").read_text())
    assert doc == {"version": 1, "params": {"ISMC_KP_Z": 5.5, "FS_GCS_TOUT": 9.0}}
    b = ParamStore(vehicle, tmp_path)
    assert b.get("ISMC_KP_Z") == 5.5 and b.gains.ismc.k_p[2] == 5.5
    assert b.safety.gcs_timeout == 9.0 and b.load_problems == []
    b.close()


@pytest.mark.parametrize(
    "content",
    [
        b"{not json",
        b"\xff\xfe",
        b'{"version": 1, "params": []}',
        b'{"version": 9, "params": {}}',
        b'{"version": 1, "params": {"SMC_KSW_Z": 50.0, "ISMC_KP_Z": 5.0}}',
        b'{"version": 1, "params": {"ISMC_KP_Z": "x"}}',
    ],
)
def test_corrupt_or_invalid_file_is_ignored_whole(vehicle, tmp_path, content):
    (tmp_path / "params.json").write_bytes(content)
    s = ParamStore(vehicle, tmp_path)
    assert s.load_problems and s.gains == vehicle.control.gains  # nothing half-applied
    s.close()


@pytest.mark.parametrize("fail", ["replace", "fsync", "write"])
def test_write_killed_halfway_refuses_and_keeps_old_value(vehicle, tmp_path, monkeypatch, fail):
    """A set whose write fails is refused (it used to be accepted in memory and lost on restart)."""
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

        monkeypatch.setattr(D.os, "fdopen", fdopen)
    else:
        monkeypatch.setattr(D.os, fail, boom)
    res = a.set("ISMC_KP_Z", 4.5)
    monkeypatch.undo()
    assert not res.accepted and res.error == "storage" and "simulated power cut" in res.reason
    assert a.get("ISMC_KP_Z") == 5.5 and a._writer.errors == 1  # old value kept in memory
    assert (tmp_path / "params.json").read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["params.json"]  # temp file removed
    assert a.set("ISMC_KP_Z", 4.5).accepted  # the disk is back: the next set works
    b = ParamStore(vehicle, tmp_path)
    assert b.get("ISMC_KP_Z") == 4.5 and not b.load_problems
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
    # sampled-unstable alone: staged, not flying (tests/mavlink/test_gain_sets.py applies and refuses sets)
    # (Ω 0.2 with k_sw 5: unstable even with the predictor, which makes SMC_KSW_Z 15 a stable set)
    client.mav.param_set_send(1, 1, b"SMC_OMEGA_Z", 0.2, M.MAV_PARAM_TYPE_REAL32)
    m = client.recv("PARAM_VALUE")
    assert m.param_id == "SMC_OMEGA_Z" and m.param_value == pytest.approx(0.2) and len(store.changes) == 1
    assert "staged, not flying" in client.wait_text("SMC_OMEGA_Z")
    # non-Hurwitz / non-positive ISMC gains: refused the same way
    client.mav.param_set_send(1, 1, b"ISMC_KI_Y", -2.0, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_VALUE").param_value == 4.0
    assert "outside [0.001, 50]" in client.wait_text("ISMC_KI_Y")
    client.mav.param_set_send(1, 1, b"NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_ERROR").error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST
    assert store.flush()
    doc = json.loads((tmp_path / "state" / "params.json").read_text())
    assert doc["params"] == {"ISMC_KP_Z": 5.0}


def test_float32_values_roundtrip(client, store):
    client.mav.param_set_send(1, 1, b"PD_KX_YAW", 0.3, M.MAV_PARAM_TYPE_REAL32)
    m = client.recv("PARAM_VALUE")
    assert m.param_value == np.float32(0.3)


def test_param_value_only_after_the_value_is_on_disk(client, store, tmp_path, monkeypatch):
    """The ack used to go out before the write (41 % of acked sets lost on kill -9)."""
    gate = threading.Event()
    real = D.atomic_write

    def slow_write(path, data):
        gate.wait(5)
        real(path, data)

    monkeypatch.setattr(D, "atomic_write", slow_write)
    client.mav.param_set_send(1, 1, b"ISMC_KP_Z", 5.0, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_VALUE", 0.5) is None  # not on disk: no ack yet
    assert store.get("ISMC_KP_Z") == 4.0 and store.changes == []  # and not applied
    gate.set()
    m = client.recv("PARAM_VALUE")
    assert m.param_id == "ISMC_KP_Z" and m.param_value == 5.0
    doc = json.loads((tmp_path / "state" / "params.json").read_text())  # on disk when acked
    assert doc["params"] == {"ISMC_KP_Z": 5.0} and store.changes[-1].ismc.k_p[2] == 5.0


def test_param_set_refused_when_it_cannot_be_saved(client, store, harness, monkeypatch):
    def broken(path, data):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(D, "atomic_write", broken)
    client.mav.param_set_send(1, 1, b"ISMC_KP_Z", 5.0, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_ERROR").error == M.MAV_PARAM_ERROR_READ_ONLY
    assert client.recv("PARAM_VALUE").param_value == 4.0  # the old value
    assert "Read-only file system" in client.wait_text("param refused: ISMC_KP_Z")
    assert store.get("ISMC_KP_Z") == 4.0 and harness.link.stats_total().refused_params == 1


def test_param_error_codes_say_why(client, store):
    client.mav.param_set_send(1, 1, b"FS_DVL_ACT", 0, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_ERROR").error == M.MAV_PARAM_ERROR_PERMISSION_DENIED
    assert "disables the failsafe" in client.wait_text("param refused: FS_DVL_ACT")
    client.mav.param_set_send(1, 1, b"FS_DEPTH_LIM", 1e-38, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_ERROR").error == M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    store.armed = lambda: True
    client.mav.param_set_send(1, 1, b"FS_DEPTH_LIM", 50, M.MAV_PARAM_TYPE_REAL32)
    assert client.recv("PARAM_ERROR").error == M.MAV_PARAM_ERROR_READ_ONLY
    assert "disarmed" in client.wait_text("param refused: FS_DEPTH_LIM")
    assert store.get("FS_DEPTH_LIM") == 100.0


def test_refused_set_answers_the_error_before_the_old_value(client, store):
    """MAVSDK re-sends a set whose PARAM_VALUE differs from what it asked for; the answers to the
    repeats then reach its next get. With PARAM_ERROR first its set ends before the old value."""
    client.mav.param_set_send(1, 1, b"ISMC_KI_Z", -1.0, M.MAV_PARAM_TYPE_REAL32)
    kinds = ["PARAM_ERROR", "PARAM_VALUE"]
    first = client.recv(kinds, cond=lambda m: m.param_id == "ISMC_KI_Z")
    second = client.recv(kinds, cond=lambda m: m.param_id == "ISMC_KI_Z")
    assert first.get_type() == "PARAM_ERROR" and first.error == M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
    assert second.get_type() == "PARAM_VALUE" and second.param_value == store.get("ISMC_KI_Z") == 4.0
