"""The vehicle's tunable parameters as REAL32 MAVLink parameters, validated as config is.

Names (≤ 16 chars) and meaning. Axis suffixes ``_X`` surge, ``_Y`` sway, ``_Z`` heave,
``_YAW`` yaw (the order of :data:`autopilot.control.gains.AXES`).

=================  =============================================  ==========================
name               config key                                     unit
=================  =============================================  ==========================
PD_KX_<ax>         control.gains.pd.k_x                           1/s²
PD_KV_<ax>         control.gains.pd.k_v                           1/s
SMC_LAM_<ax>       control.gains.smc.lam                          1/s
SMC_KSW_<ax>       control.gains.smc.k_sw                         m/s², rad/s²
SMC_OMEGA_<ax>     control.gains.smc.omega                        m/s, rad/s
SMC_SWITCH         control.gains.smc.switching                    0 = sign, 1 = tanh
ISMC_KP_<ax>       control.gains.ismc.k_p
ISMC_KI_<ax>       control.gains.ismc.k_i
ISMC_KD_<ax>       control.gains.ismc.k_d
ISMC_KSW_<ax>      control.gains.ismc.k_sw
ISMC_OMEGA_<ax>    control.gains.ismc.omega
ISMC_SLIM          control.gains.ismc.s_limit                     units of Ω
ISMC_SWITCH        control.gains.ismc.switching                   0 = sign, 1 = tanh
FS_DEPTH_LIM       daemon.safety.depth_limit                      m
FS_SURF_THR        daemon.safety.surface_thrust                   N
FS_GCS_TOUT        daemon.safety.gcs_timeout                      s
FS_SP_TOUT         daemon.safety.setpoint_timeout                 s
FS_OVERRUNS        daemon.safety.disarm_on_overruns               cycles (integer)
FS_ARM_FRESH       daemon.safety.arm_requires_fresh               bitmask 1 dvl, 2 gyro,
                                                                  4 pressure, 8 thrusters
FS_DVL_ACT …       daemon.safety.<x>  (DVL dvl_stale, GYRO gyro_stale, PRESS pressure_stale,
                   THR thruster_fault, DEPTH depth_exceeded, LOOP loop_fault, GCS gcs_lost,
                   SP setpoint_lost)                              action, see below
=================  =============================================  ==========================

Failsafe actions as REAL32: 0 = warn, 1 = hold, 2 = surface, 3 = disarm (:data:`ACTION_CODES`).

A set builds the candidate :class:`GainSet` or :class:`SafetyConfig` through the dataclasses
(positivity and Hurwitz errors come from the same code as config) and, for gains, runs
``ControlConfig.validate_gains`` (the sampled-loop check). A refusal keeps the old value.
Accepted values are handed to ``on_change`` and persisted as overrides in
``<state_dir>/params.json``, written atomically by a background thread (the event loop never
waits for the disk). At start the overrides are loaded; a corrupt or invalid file is reported
(:attr:`ParamStore.load_problems`) and ignored as a whole.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

from autopilot.control.gains import GainSet, Switching
from autopilot.daemon.api import CommandResult
from autopilot.daemon.settings import Action, SafetyConfig
from autopilot.errors import ConfigError

log = logging.getLogger(__name__)

AXIS_SUFFIX = ("X", "Y", "Z", "YAW")
ACTION_CODES = {Action.WARN: 0, Action.HOLD: 1, Action.SURFACE: 2, Action.DISARM: 3}
CODE_ACTIONS = {v: k for k, v in ACTION_CODES.items()}
SWITCH_CODES = {Switching.SIGN: 0, Switching.TANH: 1}
FRESH_BITS = {"dvl": 1, "gyro": 2, "pressure": 4, "thrusters": 8}
OVERRIDES_FILE = "params.json"
FILE_VERSION = 1

# (prefix, controller, field) of the per-axis gains
_VECTOR_GAINS = (
    ("PD_KX", "pd", "k_x"), ("PD_KV", "pd", "k_v"),
    ("SMC_LAM", "smc", "lam"), ("SMC_KSW", "smc", "k_sw"), ("SMC_OMEGA", "smc", "omega"),
    ("ISMC_KP", "ismc", "k_p"), ("ISMC_KI", "ismc", "k_i"), ("ISMC_KD", "ismc", "k_d"),
    ("ISMC_KSW", "ismc", "k_sw"), ("ISMC_OMEGA", "ismc", "omega"),
)
_SAFETY_FLOATS = (("FS_DEPTH_LIM", "depth_limit"), ("FS_SURF_THR", "surface_thrust"),
                  ("FS_GCS_TOUT", "gcs_timeout"), ("FS_SP_TOUT", "setpoint_timeout"))
_SAFETY_ACTIONS = (("FS_DVL_ACT", "dvl_stale"), ("FS_GYRO_ACT", "gyro_stale"),
                   ("FS_PRESS_ACT", "pressure_stale"), ("FS_THR_ACT", "thruster_fault"),
                   ("FS_DEPTH_ACT", "depth_exceeded"), ("FS_LOOP_ACT", "loop_fault"),
                   ("FS_GCS_ACT", "gcs_lost"), ("FS_SP_ACT", "setpoint_lost"))


class ParamError(ConfigError):
    """A parameter value is refused (the reason says why; the old value is kept)."""


def atomic_write(path: str | Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` so that a crash or power cut leaves either the old or
    the new file, never a mix: temp file in the same directory, write, flush, fsync,
    ``os.replace``, fsync of the directory. Blocking: call it from a thread.

    Raises
    ------
    OSError
        The write failed; ``path`` is unchanged and the temp file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


class _Writer:
    """Background thread writing the latest snapshot (older pending ones are superseded)."""

    def __init__(self, path: Path):
        self.path = path
        self._cond = threading.Condition()
        self._pending: bytes | None = None
        self._busy = False
        self._closed = False
        self.errors = 0
        self.writes = 0
        self._thread = threading.Thread(target=self._run, name="param-writer", daemon=True)
        self._thread.start()

    def submit(self, data: bytes) -> None:
        with self._cond:
            self._pending = data
            self._cond.notify_all()

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait until everything submitted is on disk (or failed); False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: self._pending is None and not self._busy, timeout)

    def close(self, timeout: float = 5.0) -> None:
        self.flush(timeout)
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._closed)
                if self._pending is None:
                    return
                data, self._pending, self._busy = self._pending, None, True
            try:
                atomic_write(self.path, data)
                self.writes += 1
            except OSError as exc:
                self.errors += 1
                log.error("cannot persist parameters to %s: %s", self.path, exc)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()


@dataclasses.dataclass(frozen=True)
class _Spec:
    name: str
    group: str  # "gains" | "safety"
    get: Callable
    put: Callable  # (gains, safety, value) -> (gains, safety); raises on a bad value


class ParamStore:
    """REAL32 parameters over the gains and safety settings of a :class:`VehicleConfig`.

    Parameters
    ----------
    vehicle : VehicleConfig
        Defaults, and ``control.validate_gains`` for the sampled-loop check.
    state_dir : str or Path, optional
        Where ``params.json`` (the overrides) lives; None = no persistence.
    on_change : callable, optional
        Called on the event loop thread with the new :class:`GainSet` or
        :class:`SafetyConfig` after an accepted set (the daemon applies it at the next cycle).
    safety : SafetyConfig, optional
        Starting safety settings (default ``vehicle.daemon.safety``).
    """

    def __init__(self, vehicle, state_dir=None, on_change: Callable | None = None,
                 safety: SafetyConfig | None = None):
        self.vehicle = vehicle
        self.control = vehicle.control
        self.gains: GainSet = vehicle.control.gains
        self.safety: SafetyConfig = safety or vehicle.daemon.safety
        self.on_change = on_change
        self.load_problems: list[str] = []
        self._specs = self._build_specs()
        self._index = {s.name: i for i, s in enumerate(self._specs)}
        self._defaults = {s.name: s.get(self.gains, self.safety) for s in self._specs}
        self.path = Path(state_dir) / OVERRIDES_FILE if state_dir else None
        if self.path is not None:
            self._load()
        self._writer = _Writer(self.path) if self.path is not None else None

    # ------------------------------------------------------------------ table
    @staticmethod
    def _build_specs() -> list[_Spec]:
        specs: list[_Spec] = []

        def vec(prefix, ctrl, fld, i):
            def get(g, s):
                return float(getattr(getattr(g, ctrl), fld)[i])

            def put(g, s, v):
                sub = getattr(g, ctrl)
                arr = list(getattr(sub, fld))
                arr[i] = v
                return dataclasses.replace(g, **{ctrl: dataclasses.replace(sub, **{fld: tuple(arr)})}), s
            return _Spec(f"{prefix}_{AXIS_SUFFIX[i]}", "gains", get, put)

        for prefix, ctrl, fld in _VECTOR_GAINS:
            specs.extend(vec(prefix, ctrl, fld, i) for i in range(4))

        def switch(ctrl):
            def get(g, s):
                return float(SWITCH_CODES[getattr(g, ctrl).switching])

            def put(g, s, v):
                code = _int_code(v, {0, 1}, "0 = sign, 1 = tanh")
                sw = next(k for k, c in SWITCH_CODES.items() if c == code)
                return dataclasses.replace(g, **{ctrl: dataclasses.replace(getattr(g, ctrl), switching=sw)}), s
            return _Spec(f"{ctrl.upper()}_SWITCH", "gains", get, put)

        specs.append(switch("smc"))
        specs.append(_Spec("ISMC_SLIM", "gains", lambda g, s: float(g.ismc.s_limit),
                           lambda g, s, v: (dataclasses.replace(
                               g, ismc=dataclasses.replace(g.ismc, s_limit=v)), s)))
        specs.append(switch("ismc"))

        def sfloat(name, fld):
            return _Spec(name, "safety", lambda g, s: float(getattr(s, fld)),
                         lambda g, s, v: (g, dataclasses.replace(s, **{fld: v})))

        def saction(name, fld):
            def put(g, s, v):
                code = _int_code(v, set(CODE_ACTIONS), "0 warn, 1 hold, 2 surface, 3 disarm")
                return g, dataclasses.replace(s, **{fld: CODE_ACTIONS[code]})
            return _Spec(name, "safety", lambda g, s: float(ACTION_CODES[Action(getattr(s, fld))]), put)

        specs.extend(sfloat(n, f) for n, f in _SAFETY_FLOATS)

        def put_overruns(g, s, v):
            return g, dataclasses.replace(s, disarm_on_overruns=_int_code(v, None, "an integer"))

        specs.append(_Spec("FS_OVERRUNS", "safety", lambda g, s: float(s.disarm_on_overruns), put_overruns))

        def get_fresh(g, s):
            return float(sum(FRESH_BITS[k] for k in s.arm_requires_fresh))

        def put_fresh(g, s, v):
            code = _int_code(v, set(range(16)), "a bitmask 0-15 (1 dvl, 2 gyro, 4 pressure, 8 thrusters)")
            return g, dataclasses.replace(s, arm_requires_fresh=tuple(k for k, b in FRESH_BITS.items() if code & b))

        specs.append(_Spec("FS_ARM_FRESH", "safety", get_fresh, put_fresh))
        specs.extend(saction(n, f) for n, f in _SAFETY_ACTIONS)
        for s in specs:
            assert len(s.name) <= 16, s.name
        return specs

    # ------------------------------------------------------------------ ParamStore protocol
    def names(self) -> list[str]:
        """All parameter names, in index order (the MAVLink param_index)."""
        return [s.name for s in self._specs]

    def index(self, name: str) -> int:
        """param_index of ``name``; KeyError if unknown."""
        return self._index[name]

    def get(self, name: str) -> float:
        """Current value; KeyError if unknown."""
        return self._specs[self._index[name]].get(self.gains, self.safety)

    def set(self, name: str, value: float) -> CommandResult:
        """Validate and apply one value. Refused (old value kept) with the reason from the
        same validation as config: positivity, Hurwitz, sampled-loop stability, ranges."""
        if name not in self._index:
            return CommandResult.refuse(f"unknown parameter {name}")
        try:
            gains, safety = self._apply(self.gains, self.safety, {name: value})
        except ConfigError as exc:
            return CommandResult.refuse(f"{name}: {exc.reason}")
        changed = self._commit(gains, safety)
        if changed:
            self._persist()
        return CommandResult.ok()

    # ------------------------------------------------------------------ internals
    def _apply(self, gains, safety, values: dict[str, float]):
        """Candidate (gains, safety) with ``values`` set; raises ConfigError (ParamError or
        GainError) naming the first problem. Nothing is changed on self."""
        touched = set()
        for name, value in values.items():
            spec = self._specs[self._index[name]]
            v = float(value)
            if not math.isfinite(v):
                raise ParamError(f"value {value!r} is not finite")
            try:
                gains, safety = spec.put(gains, safety, v)
            except ConfigError:
                raise
            except (ValueError, TypeError) as exc:
                raise ParamError(str(exc)) from exc
            touched.add(spec.group)
        if "gains" in touched:
            self.control.validate_gains(gains)  # GainError: sampled loop unstable / no margin
        return gains, safety

    def _commit(self, gains, safety) -> bool:
        changed = False
        if gains != self.gains:
            self.gains = gains
            changed = True
            self._notify(gains)
        if safety != self.safety:
            self.safety = safety
            changed = True
            self._notify(safety)
        return changed

    def _notify(self, obj) -> None:
        if self.on_change is None:
            return
        try:
            self.on_change(obj)
        except Exception:  # the daemon's bug must not lose the parameter protocol
            log.exception("on_change callback failed for %s", type(obj).__name__)

    def overrides(self) -> dict[str, float]:
        """Values that differ from the vehicle file's."""
        out = {}
        for s in self._specs:
            v = s.get(self.gains, self.safety)
            if v != self._defaults[s.name]:
                out[s.name] = v
        return out

    def _persist(self) -> None:
        if self._writer is None:
            return
        doc = {"version": FILE_VERSION, "params": self.overrides()}
        self._writer.submit(json.dumps(doc, indent=1, sort_keys=True).encode())

    def _load(self) -> None:
        """Apply the overrides file as a whole, or report it and keep the vehicle file's."""
        try:
            raw = self.path.read_bytes()
        except FileNotFoundError:
            return
        except OSError as exc:
            self._problem(f"cannot read {self.path}: {exc.strerror}")
            return
        try:
            doc = json.loads(raw.decode("utf-8"))
            if not isinstance(doc, dict) or not isinstance(doc.get("params"), dict):
                raise ValueError("expected an object with a 'params' object")
            if doc.get("version") != FILE_VERSION:
                raise ValueError(f"unsupported version {doc.get('version')!r}")
        except (UnicodeDecodeError, ValueError) as exc:
            self._problem(f"{self.path} is corrupt and was ignored: {exc}")
            return
        values = {}
        for k, v in doc["params"].items():
            if k not in self._index:
                self._problem(f"{self.path}: unknown parameter {k} skipped")
                continue
            if isinstance(v, bool) or not isinstance(v, int | float):
                self._problem(f"{self.path}: {k} is not a number; file ignored")
                return
            values[k] = v
        try:
            gains, safety = self._apply(self.gains, self.safety, values)
        except ConfigError as exc:
            self._problem(f"{self.path}: invalid overrides ignored: {exc.reason}")
            return
        self.gains, self.safety = gains, safety  # start-up: no on_change, the caller reads them
        if values:
            log.info("loaded %d parameter override(s) from %s", len(values), self.path)

    def _problem(self, text: str) -> None:
        log.warning("%s", text)
        self.load_problems.append(text)

    def flush(self, timeout: float = 5.0) -> bool:
        """Block until accepted values are on disk (tests, shutdown). False on timeout."""
        return self._writer.flush(timeout) if self._writer else True

    def close(self, timeout: float = 5.0) -> None:
        """Flush and stop the writer thread (safe to call twice)."""
        if self._writer is not None:
            self._writer.close(timeout)


def _int_code(v: float, allowed: set | None, what: str) -> int:
    if v != round(v):
        raise ParamError(f"must be {what}, got {v}")
    code = int(round(v))
    if allowed is not None and code not in allowed:
        raise ParamError(f"must be {what}, got {code}")
    return code


def attach_params(cfg, vehicle) -> ParamStore:
    """Give ``vehicle`` (the daemon's Autopilot) a ParamStore over ``cfg`` (a VehicleConfig).

    ``on_change`` goes to ``vehicle.apply_gains(GainSet)`` / ``vehicle.apply_safety(SafetyConfig)``;
    overrides loaded from ``<daemon.state_dir>/params.json`` are applied the same way at once,
    so the vehicle starts with the persisted values. Sets and returns ``vehicle.params``.
    """

    def on_change(obj):
        if isinstance(obj, GainSet):
            vehicle.apply_gains(obj)
        else:
            vehicle.apply_safety(obj)

    store = ParamStore(cfg, cfg.daemon.state_dir, on_change=on_change)
    if store.gains != cfg.control.gains:
        on_change(store.gains)
    if store.safety != cfg.daemon.safety:
        on_change(store.safety)
    vehicle.params = store
    return store
