"""custom_mode numbering: one value per controller mode, in PX4's layout so every client works.

HEARTBEAT.custom_mode (and AVAILABLE_MODES / CURRENT_MODE) carries

===========  ==================  ============  =============================================
Mode         custom_mode         hex           PX4 reading (MAVSDK)
===========  ==================  ============  =============================================
STANDBY      65536               0x00010000    main 1 MANUAL, sub 0   → FlightMode.MANUAL
PD           17170432            0x01060000    main 6 OFFBOARD, sub 1 → FlightMode.OFFBOARD
SMC          33947648            0x02060000    main 6 OFFBOARD, sub 2 → FlightMode.OFFBOARD
ISMC         50724864            0x03060000    main 6 OFFBOARD, sub 3 → FlightMode.OFFBOARD
===========  ==================  ============  =============================================

i.e. ``custom_mode = (Mode << 24) | (main << 16)``: bits 24-31 are the :class:`Mode` value,
bits 16-23 PX4's main mode (MAVSDK reads main mode from bits 16-23 and sub mode from 24-31 for
any non-ArduPilot autopilot). Every controller shows as OFFBOARD, so MAVSDK's offboard plugin
keeps streaming whichever controller flies. All values are exact in a float32 (DO_SET_MODE
carries custom_mode in a float param).

Accepted requests (SET_MODE.custom_mode, or DO_SET_MODE param2 with param3 the sub mode):

- the full values above (QGC after AVAILABLE_MODES; MAVProxy ``mode 50724864``; SET_MODE);
- PX4 split form (MAVSDK ``DO_SET_MODE(129, main, sub)``): main 1 → STANDBY; main 6 with
  sub 1/2/3 → PD/SMC/ISMC; main 6 with sub 0 (``Offboard.start()``) → stay in the current
  controller if one is engaged, else ``offboard_mode`` (config, default ISMC);
- MAVProxy's ArduSub names for a generic submarine: ``mode MANUAL`` (19) → STANDBY,
  ``mode GUIDED`` (4, sub 0) → as offboard above; MAVProxy ``mode 6`` and ``mode 1`` work as
  the PX4 split form.

Anything else (PX4 AUTO sub modes such as MAVSDK ``hold()``, ArduSub STABILIZE …) is refused.
"""

from __future__ import annotations

from autopilot.control.modes import Mode

PX4_MANUAL = 1
PX4_AUTO = 4
PX4_OFFBOARD = 6
ARDUSUB_GUIDED = 4
ARDUSUB_MANUAL = 19

OFFBOARD = "offboard"  # a request for "the setpoint-following mode", resolved by the caller


def custom_mode(mode: Mode) -> int:
    """HEARTBEAT.custom_mode of ``mode``."""
    mode = Mode(mode)
    main = PX4_MANUAL if mode is Mode.STANDBY else PX4_OFFBOARD
    return (int(mode) << 24) | (main << 16)


CUSTOM_MODES = {m: custom_mode(m) for m in Mode}
BY_VALUE = {v: m for m, v in CUSTOM_MODES.items()}


def decode_request(value: float, sub: float = 0.0) -> Mode | str:
    """Mode (or :data:`OFFBOARD`) asked for by a custom_mode value and optional PX4 sub mode.

    Raises
    ------
    ValueError
        Not a mode of ours; the message lists what is.
    """
    try:
        v = int(round(float(value)))
        s = int(round(float(sub)))
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"bad custom mode {value!r}") from exc
    if v in BY_VALUE:
        return BY_VALUE[v]
    if 0 <= v < 0x10000:  # a short form: PX4 main mode (MAVSDK) or an ArduSub number (MAVProxy)
        if v in (PX4_MANUAL, ARDUSUB_MANUAL) and s == 0:
            return Mode.STANDBY
        if v == PX4_OFFBOARD:
            if s == 0:
                return OFFBOARD
            if s in (1, 2, 3):
                return Mode(s)
        if v == ARDUSUB_GUIDED and s == 0:
            return OFFBOARD
    raise ValueError(f"unsupported mode {v} (sub {s}); modes: "
                     + ", ".join(f"{m.name} {c}" for m, c in CUSTOM_MODES.items()))
