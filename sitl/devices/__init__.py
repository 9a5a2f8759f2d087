"""Sensor devices on the wire side, for the SITL plant process.

Each emulator serves one product's real protocol on a loopback TCP port, with bytes made by the
devices' encoders (:mod:`sitl.devices.encoders`, the DVLs' too;
the pressure sensor's in :mod:`sitl.devices.keller_device`):

* :class:`~sitl.devices.dvl.WaterLinkedDvlServer`: the A50's JSON port (velocity and
  dead-reckoning reports, commands answered).
* :class:`~sitl.devices.gyro.KvhGyroServer`: the DSP-1760's 36-byte frames on a serial line,
  reached as pyserial ``socket://``.
* :class:`~sitl.devices.pressure.KellerServer`: a Keller Series 30 answering F48/F73 polls,
  reached as pyserial ``socket://``.

The plant calls ``tick(t, x)`` after each integration step with the simulated time (s) and the
truth state x = (x, y, z, ψ, u, v, w, r), and ``pump(now)`` to write what is due: every
measurement reaches the wire ``latency`` s (simulated) after it was taken.
"""
