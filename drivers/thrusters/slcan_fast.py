"""python-can's ``slcan`` interface with a buffered reader (interface name ``auv_slcan``).

python-can 4.6's ``slcan`` reads its serial port one byte per call (a ``select`` and a
``read`` each): about 10 µs a byte here, so a 30-byte frame costs ~0.3 ms of CPU and a bus
with eight ESCs reporting at 10-20 Hz takes most of a core at the SITL's speedup. This subclass
keeps the protocol, the configuration and every other method of python-can's bus and only
replaces ``_read``: it takes everything waiting in one ``read`` and splits lines itself.

Registered with python-can as the ``auv_slcan`` interface (an entry point in pyproject.toml),
so ``can.Bus(interface="auv_slcan", channel="/dev/pts/3")`` works as ``slcan`` does.
"""

from __future__ import annotations

import select

import serial
from can.interfaces.slcan import slcanBus


class FastSlcanBus(slcanBus):
    def _take_line(self) -> str | None:
        buf = self._buffer
        for i, b in enumerate(buf):
            if b in (0x0D, 0x07):  # \r (OK) or BEL (error) ends every adapter reply
                line = bytes(buf[: i + 1]).decode(errors="replace")
                del buf[: i + 1]
                return line
        return None

    def _read(self, timeout: float | None) -> str | None:
        port = self.serialPortOrig
        deadline = serial.Timeout(timeout)
        while True:
            line = self._take_line()
            if line is not None:
                return line
            waiting = port.in_waiting
            if waiting:
                self._buffer.extend(port.read(waiting))
                continue
            if deadline.expired():
                return None
            left = deadline.time_left()
            try:
                fd = port.fileno()
            except (AttributeError, OSError, ValueError):  # no descriptor (socket:// …): short read
                chunk = port.read(1)
                if chunk:
                    self._buffer.extend(chunk)
                continue
            select.select([fd], [], [], left if left is not None else None)
