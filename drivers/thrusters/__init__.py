"""Thruster path: thrust curves, a DroneCAN codec and the DroneCAN ESC driver.

Modules: :mod:`.curve` (pure numpy), :mod:`.dronecan_codec` (pure Python),
:mod:`.dronecan` (python-can bus, :class:`~drivers.thrusters.dronecan.DroneCanThrusters`).
Nothing is imported here, so importing the curve does not pull in python-can.
"""
