"""The onboard daemon: the only asyncio part of the autopilot (loop, drivers, MAVLink, logs).

Importing this package imports nothing; import the submodules you need.
"""
