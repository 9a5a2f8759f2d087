"""Work the loop will need, done beside it: one worker thread that runs submitted jobs in order
and ends when there are none (no thread outlives its work; tests build many daemons).

The sampled-loop check and the delay guard's Ω search take 1-15 ms per delay level (eigenvalues
of the loop with the predictor), an overrun at 10× if one runs inside a cycle. When a cycle finds
a level missing, the delay monitor submits that one level and acts on it at a later check, when
it is cached. A job's exception is logged, never raised into the loop.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable

log = logging.getLogger(__name__)


class Prefetch:
    def __init__(self, name: str):
        self.name = name
        self._jobs: deque[Callable[[], None]] = deque()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._idle = threading.Event()
        self._idle.set()
        self.failures = 0
        self.inline = False  # run each job in submit() instead (tests that step a daemon cycle by cycle)

    def submit(self, job: Callable[[], None]) -> None:
        """Run ``job()`` in the worker thread, after the jobs already waiting; never blocks
        (unless :attr:`inline`: then it runs here and now)."""
        if self.inline:
            job()
            return
        with self._lock:
            self._jobs.append(job)
            self._idle.clear()
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
                self._thread.start()

    def wait(self, timeout: float | None = None) -> bool:
        """Until every submitted job has run (True) or ``timeout`` s passed (False)."""
        return self._idle.wait(timeout)

    def _run(self) -> None:
        while True:
            with self._lock:
                if not self._jobs:
                    self._thread = None
                    self._idle.set()
                    return
                job = self._jobs.popleft()
            try:
                job()
            except Exception:  # a bug in a job must not end the worker, nor reach the loop
                self.failures += 1
                log.exception("%s: a background job failed", self.name)
