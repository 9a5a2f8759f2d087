"""The one table of the vehicle's MAVLink parameters: name, config key, unit, range, default,
description, and how each one bears on safety.

Plain data: :data:`PARAMS` is a tuple of frozen :class:`ParamDef` built from literals at import
(no I/O, nothing else imported), so validation (:mod:`autopilot.daemon.params`), ground-station
parameter metadata and the docs can all read the same rows.

Ranges are physical limits of Cyclops (paper Section 4: T = 0.1 s, ±50 N per thruster, two
heave thrusters u7, u8 → at most 100 N of heave force; heave mass m_w = 639.6 kg, net buoyancy
2.5 N), not limits of a float: a value outside [min, max] is refused with the range and unit.

``default`` is the value of ``config/cyclops.yaml`` (the gains there; the safety section takes
the :class:`~autopilot.daemon.settings.SafetyConfig` defaults); ``tests/mavlink/test_params.py``
checks that they agree.

Safety. ``safety=True`` rows (every ``FS_*``) can be set only while disarmed. Some values of
them switch a failsafe off; those need ``daemon.safety.allow_disabling_failsafes: true``:

- ``safe_min``: a value below it disables the failsafe (an action 0 = warn only reports;
  a surface thrust below 10 N barely overcomes the hull's drag, k_w|w| ≈ 300 N·s²/m²);
- ``keep_bits``: a bitmask may not drop a bit of the vehicle file's value (a pre-arm
  freshness check switched off).
"""

from __future__ import annotations

from dataclasses import dataclass

AXIS_SUFFIX = ("X", "Y", "Z", "YAW")
ACTION_VALUES = ((0, "warn"), (1, "hold"), (2, "surface"), (3, "disarm"))
SWITCH_VALUES = ((0, "sign"), (1, "tanh"))
FRESH_VALUES = ((1, "dvl"), (2, "gyro"), (4, "pressure"), (8, "thrusters"))


@dataclass(frozen=True)
class ParamDef:
    """One parameter. ``kind``: "float", "int", "enum" (``values`` lists (code, label)) or
    "bitmask" (``values`` lists (bit, label)). ``key`` is the config key (``[i]`` = axis i of
    a per-axis gain)."""

    name: str
    key: str
    unit: str
    description: str
    default: float
    min: float
    max: float
    kind: str = "float"
    values: tuple[tuple[int, str], ...] = ()
    safety: bool = False
    safe_min: float | None = None
    keep_bits: bool = False
    readonly: bool = False

    def __post_init__(self):
        if len(self.name) > 16:
            raise ValueError(f"parameter name {self.name!r} is longer than MAVLink's 16 characters")
        if not self.min <= self.default <= self.max:
            raise ValueError(f"{self.name}: default {self.default:g} outside [{self.min:g}, {self.max:g}]")
        if self.kind not in ("float", "int", "enum", "bitmask"):
            raise ValueError(f"{self.name}: unknown kind {self.kind!r}")


# (prefix, config key, unit of x/y/z, unit of yaw, min, max, defaults per axis, description)
_AXES = (
    (
        "PD_KX",
        "control.gains.pd.k_x",
        "1/s²",
        "1/s²",
        0.01,
        25.0,
        (4.0, 4.0, 4.0, 0.5),
        "PD+NC position gain K_x (ω_n = √K_x; ≤ 5 rad/s at T = 0.1 s)",
    ),
    ("PD_KV", "control.gains.pd.k_v", "1/s", "1/s", 0.1, 20.0, (4.0, 4.0, 4.0, 1.0), "PD+NC velocity gain K_v"),
    (
        "SMC_LAM",
        "control.gains.smc.lam",
        "1/s",
        "1/s",
        0.05,
        10.0,
        (4.0, 4.0, 4.0, 1.0),
        "SMC surface slope λ, eq (15) (1/λ ≥ one sample)",
    ),
    (
        "SMC_KSW",
        "control.gains.smc.k_sw",
        "m/s²",
        "rad/s²",
        0.01,
        20.0,
        (5.0, 5.0, 5.0, 1.0),
        "SMC switching gain k_sw, eq (23) (0 would remove the robust term: fly PD instead)",
    ),
    (
        "SMC_OMEGA",
        "control.gains.smc.omega",
        "m/s",
        "rad/s",
        0.05,
        10.0,
        (2.5, 1.5, 2.5, 0.5),
        "SMC boundary layer Ω, eq (30)",
    ),
    (
        "ISMC_KP",
        "control.gains.ismc.k_p",
        "1/s",
        "1/s",
        0.01,
        50.0,
        (4.0, 4.0, 4.0, 1.0),
        "ISMC surface gain K_p, eq (16)",
    ),
    (
        "ISMC_KI",
        "control.gains.ismc.k_i",
        "1/s²",
        "1/s²",
        0.001,
        50.0,
        (4.0, 4.0, 4.0, 0.5),
        "ISMC surface integral gain K_i, eq (16)",
    ),
    (
        "ISMC_KD",
        "control.gains.ismc.k_d",
        "1",
        "1",
        0.1,
        10.0,
        (1.0, 1.0, 1.0, 1.0),
        "ISMC surface derivative gain K_d, eq (16) (dimensionless)",
    ),
    (
        "ISMC_KSW",
        "control.gains.ismc.k_sw",
        "m/s²",
        "rad/s²",
        0.01,
        20.0,
        (5.0, 5.0, 5.0, 0.5),
        "ISMC switching gain k_sw, eq (29) (0 would remove the robust term: fly PD instead)",
    ),
    (
        "ISMC_OMEGA",
        "control.gains.ismc.omega",
        "m/s",
        "rad/s",
        0.05,
        10.0,
        (2.5, 1.5, 2.5, 0.5),
        "ISMC boundary layer Ω, eq (30)",
    ),
)
_AXIS_NAMES = ("surge", "sway", "heave", "yaw")
#: (prefix, controller, field) of each per-axis gain: its config key is control.gains.<controller>.<field>
VECTOR_GAINS: tuple[tuple[str, str, str], ...] = tuple(
    (prefix, key.split(".")[2], key.split(".")[3]) for prefix, key, *_ in _AXES
)


def _axis_rows() -> tuple[ParamDef, ...]:
    rows = []
    for prefix, key, unit, unit_yaw, lo, hi, defaults, text in _AXES:
        for i, sfx in enumerate(AXIS_SUFFIX):
            rows.append(
                ParamDef(
                    f"{prefix}_{sfx}",
                    f"{key}[{i}]",
                    unit_yaw if i == 3 else unit,
                    f"{text}, {_AXIS_NAMES[i]}",
                    defaults[i],
                    lo,
                    hi,
                )
            )
    return tuple(rows)


_ACTIONS = (
    ("FS_DVL_ACT", "dvl_stale", 1, "failsafe action when the DVL is stale"),
    ("FS_GYRO_ACT", "gyro_stale", 2, "failsafe action when the FOG is stale"),
    ("FS_PRESS_ACT", "pressure_stale", 2, "failsafe action when the pressure sensor is stale"),
    ("FS_THR_ACT", "thruster_fault", 3, "failsafe action on a thruster or CAN fault"),
    ("FS_DEPTH_ACT", "depth_exceeded", 2, "failsafe action beyond FS_DEPTH_LIM"),
    ("FS_LOOP_ACT", "loop_fault", 3, "failsafe action after FS_OVERRUNS overruns in a row"),
    ("FS_GCS_ACT", "gcs_lost", 1, "failsafe action when GCS heartbeats stop for FS_GCS_TOUT"),
    ("FS_SP_ACT", "setpoint_lost", 1, "failsafe action when setpoints stop for FS_SP_TOUT"),
)

#: Every parameter, in MAVLink param_index order.
PARAMS: tuple[ParamDef, ...] = (
    *_axis_rows(),
    ParamDef(
        "SMC_SWITCH",
        "control.gains.smc.switching",
        "",
        "SMC switching function (eq 23 / eq 30)",
        1,
        0,
        1,
        kind="enum",
        values=SWITCH_VALUES,
    ),
    ParamDef(
        "ISMC_SLIM",
        "control.gains.ismc.s_limit",
        "Ω",
        "ISMC anti-windup bound |s_i| ≤ SLIM·Ω_i "
        "(tanh is saturated beyond ≈ 3Ω; below 1Ω the integral is clipped inside the boundary layer)",
        3.0,
        1.0,
        20.0,
    ),
    ParamDef(
        "ISMC_SWITCH",
        "control.gains.ismc.switching",
        "",
        "ISMC switching function (eq 23 / eq 30)",
        1,
        0,
        1,
        kind="enum",
        values=SWITCH_VALUES,
    ),
    ParamDef(
        "FS_DEPTH_LIM",
        "daemon.safety.depth_limit",
        "m",
        "depth beyond which FS_DEPTH_ACT is taken (also the deepest setpoint)",
        100.0,
        0.5,
        100.0,
        safety=True,
    ),
    ParamDef(
        "FS_SURF_THR",
        "daemon.safety.surface_thrust",
        "N",
        "upward heave force of the surface action (2 heave thrusters × 50 N)",
        20.0,
        0.0,
        100.0,
        safety=True,
        safe_min=10.0,
    ),
    ParamDef(
        "FS_GCS_TOUT",
        "daemon.safety.gcs_timeout",
        "s",
        "GCS heartbeat loss timeout (heartbeats come at 1 Hz)",
        5.0,
        1.0,
        120.0,
        safety=True,
    ),
    ParamDef(
        "FS_SP_TOUT",
        "daemon.safety.setpoint_timeout",
        "s",
        "setpoint stream loss timeout (≥ 3 cycles)",
        1.0,
        0.3,
        60.0,
        safety=True,
    ),
    ParamDef(
        "FS_OVERRUNS",
        "daemon.safety.disarm_on_overruns",
        "cycles",
        "control-loop overruns in a row that raise the loop fault (50 = 5 s without control)",
        20,
        1,
        50,
        kind="int",
        safety=True,
    ),
    ParamDef(
        "FS_ARM_FRESH",
        "daemon.safety.arm_requires_fresh",
        "",
        "sensors that must be fresh to arm",
        15,
        0,
        15,
        kind="bitmask",
        values=FRESH_VALUES,
        safety=True,
        keep_bits=True,
    ),
    *(
        ParamDef(
            name,
            f"daemon.safety.{fld}",
            "",
            text,
            default,
            0,
            3,
            kind="enum",
            values=ACTION_VALUES,
            safety=True,
            safe_min=1,
        )
        for name, fld, default, text in _ACTIONS
    ),
    # staged gain sets (autopilot.daemon.params: a gain edit that needs others is staged)
    ParamDef(
        "GAINS_APPLY",
        "",
        "",
        "set 1: validate the staged gain edits together (sampled-loop check) and "
        "fly them as one set, or refuse them all with the reason; always reads 0",
        0,
        0,
        1,
        kind="int",
    ),
    ParamDef(
        "GAINS_DISCARD",
        "",
        "",
        "set 1: drop the staged gain edits (the flying set is unchanged); always reads 0",
        0,
        0,
        1,
        kind="int",
    ),
    ParamDef(
        "GAINS_PENDING",
        "",
        "",
        "number of staged gain edits not yet flying (read-only); while it is "
        "above 0 a gain parameter reads its staged value",
        0,
        0,
        100,
        kind="int",
        readonly=True,
    ),
)

#: The staged-set control parameters (no config key: not part of the vehicle file).
GAIN_CONTROLS = ("GAINS_APPLY", "GAINS_DISCARD", "GAINS_PENDING")

BY_NAME: dict[str, ParamDef] = {p.name: p for p in PARAMS}


def markdown() -> str:
    """The table as Markdown (for the docs and the README)."""
    lines = ["| name | unit | range | default | config key | description |", "|---|---|---|---|---|---|"]
    for p in PARAMS:
        rng = f"[{p.min:g}, {p.max:g}]"
        if p.values:
            rng += " " + ", ".join(f"{c} {label}" for c, label in p.values)
        notes = []
        if p.safety:
            notes.append("disarmed only")
        if p.safe_min is not None:
            notes.append(f"< {p.safe_min:g} disables the failsafe")
        if p.keep_bits:
            notes.append("dropping a bit of the vehicle file disables a check")
        text = p.description + (f" ({'; '.join(notes)})" if notes else "")
        lines.append(f"| {p.name} | {p.unit} | {rng} | {p.default:g} | {p.key} | {text} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown())
