"""Sensor and thruster adapters for the AUV autopilot.

Drivers speak the real products' wire protocols. They never import ``autopilot`` or ``sitl``:
the autopilot picks them by name through :mod:`drivers.registry`.
"""
