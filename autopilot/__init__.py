"""Onboard autopilot for hovering AUVs (Cyclops).

``autopilot.model`` and ``autopilot.control`` are pure numpy (no I/O, no asyncio) and are shared
by the daemon, the SITL plant and the tests. Importing this package imports nothing else.
"""

__version__ = "0.1.0"
