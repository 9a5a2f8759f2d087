"""systemd's sd_notify protocol: one datagram on the AF_UNIX socket named by $NOTIFY_SOCKET.

No systemd library: the protocol is a newline-separated "KEY=VALUE" datagram. Without
$NOTIFY_SOCKET (not started by systemd) every call is a no-op. Abstract sockets ("@…") are
supported. Errors are counted, never raised: telling systemd must never stop the loop.
"""

from __future__ import annotations

import os
import socket


class SdNotify:
    def __init__(self, path: str | None = None):
        self.path = path if path is not None else os.environ.get("NOTIFY_SOCKET", "")
        self.errors = 0
        self.sent = 0
        self._sock: socket.socket | None = None
        if self.path:
            addr = self.path
            if addr.startswith("@"):
                addr = "\0" + addr[1:]
            self._addr = addr
            try:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)
            except OSError:
                self.errors += 1
                self._sock = None

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, **fields: str | int) -> bool:
        """Send e.g. ``notify(READY=1, STATUS="…")``; True if the datagram went out."""
        if self._sock is None:
            return False
        msg = "\n".join(f"{k}={v}" for k, v in fields.items()).encode()
        try:
            self._sock.sendto(msg, self._addr)
        except OSError:
            self.errors += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str = "") -> bool:
        return self.notify(READY=1, STATUS=status) if status else self.notify(READY=1)

    def watchdog(self) -> bool:
        return self.notify(WATCHDOG=1)

    def stopping(self) -> bool:
        return self.notify(STOPPING=1)

    def status(self, text: str) -> bool:
        return self.notify(STATUS=text)

    @staticmethod
    def watchdog_interval() -> float | None:
        """Half of $WATCHDOG_USEC in seconds (the recommended ping period), or None."""
        usec = os.environ.get("WATCHDOG_USEC")
        pid = os.environ.get("WATCHDOG_PID")
        if not usec or (pid and pid != str(os.getpid())):
            return None
        try:
            return int(usec) / 2e6
        except ValueError:
            return None

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
