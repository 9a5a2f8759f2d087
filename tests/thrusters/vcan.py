"""Skip-or-fail helper for tests that need a real SocketCAN ``vcan0``."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

VCAN_SYSFS = Path("/sys/class/net/vcan0")
REQUIRE_ENV = "AUV_REQUIRE_VCAN"


def require_vcan0() -> None:
    """Skip the calling test when vcan0 does not exist; fail instead if ``AUV_REQUIRE_VCAN=1``.

    CI runners with ``modprobe vcan`` (or the qemu guest of .ci) set ``AUV_REQUIRE_VCAN=1`` so that
    a missing interface cannot pass silently as a skip.
    """
    if VCAN_SYSFS.exists():
        return
    reason = (
        f"SocketCAN vcan0 not present ({VCAN_SYSFS} missing; this kernel may lack CONFIG_CAN). "
        f"Create it with: ip link add dev vcan0 type vcan && ip link set up vcan0"
    )
    if os.environ.get(REQUIRE_ENV) == "1":
        pytest.fail(f"{REQUIRE_ENV}=1 but {reason}", pytrace=False)
    pytest.skip(reason)
