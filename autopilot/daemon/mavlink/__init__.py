"""MAVLink 2 ground-station link of the daemon (QGroundControl, MAVProxy, MAVSDK).

Importing this package imports nothing heavy: :mod:`.settings` is pure (the config reader uses
it) and pymavlink is only imported by the modules that speak the protocol. Use::

    from autopilot.daemon.mavlink.link import Link
    from autopilot.daemon.mavlink.settings import MavlinkConfig
"""
