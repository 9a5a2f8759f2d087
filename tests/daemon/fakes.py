"""Fakes for daemon tests: sensors fed from the truth model, a recording thruster driver."""

from __future__ import annotations

import math

import numpy as np

from drivers.samples import GyroSample, PressureSample, VelocitySample
from sitl.plant import PlantCoeffs, advance

P_ATM = 101_325.0


class FakeSensor:
    """Duck-types a SensorDriver: latest/age/is_stale/add_listener/running."""

    def __init__(self, timeout: float):
        self.timeout = timeout
        self.listeners = []
        self.last = None
        self.running = True
        self.silent = False

    def add_listener(self, cb):
        self.listeners.append(cb)

    def push(self, sample):
        if self.silent:
            return
        self.last = sample
        for cb in self.listeners:
            cb(sample)

    def latest(self, sample_type=None):
        return self.last

    def age(self, now, sample_type=None):
        return float("inf") if self.last is None else now - self.last.t

    def is_stale(self, now, sample_type=None):
        return self.age(now) > self.timeout


class FakeThrusters:
    """Duck-types DroneCanThrusters; records every command."""

    def __init__(self):
        self.is_open = True
        self.bus_ok = True
        self.commands: list[np.ndarray] = []
        self.zeros = 0
        self.shut = False
        self.stale = set()
        self.events: list[str] = []

    def open(self):
        self.is_open = True

    def poll(self):
        return 0

    def fresh(self, now=None):
        return tuple(i not in self.stale for i in range(8))

    def status(self):
        return (None,) * 8

    def command(self, u):
        self.commands.append(np.array(u, dtype=float))
        self.events.append("command")

    def zero(self):
        self.zeros += 1
        self.commands.append(np.zeros(8))
        self.events.append("zero")

    def shutdown(self):
        if not self.shut:
            self.zero()
            self.events.append("close")
        self.shut = True
        self.is_open = False


class World:
    """Truth model + fake sensors; ``step(dt)`` advances the plant under the last thrusts."""

    def __init__(self, vehicle, buoyancy=2.5, rho=1025.0, g=9.80665):
        from dataclasses import replace

        self.p = replace(vehicle.model, buoyancy=buoyancy)
        self.c = PlantCoeffs.from_params(self.p)
        self.B = vehicle.allocation.allocator().B
        self.x = (0.0,) * 8
        self.t = 0.0
        self.rho, self.g = rho, g
        self.dvl, self.gyro, self.pressure = FakeSensor(0.5), FakeSensor(0.2), FakeSensor(0.5)
        self.thrusters = FakeThrusters()

    def sensors(self):
        return {"dvl": self.dvl, "gyro": self.gyro, "pressure": self.pressure}

    def emit(self):
        X, Y, Z, P, U, V, W, R = self.x
        self.dvl.push(VelocitySample(self.t, U, V, W, True))
        self.gyro.push(GyroSample(self.t, R))
        self.pressure.push(PressureSample(self.t, P_ATM + self.rho * self.g * Z, 10.0))

    def step(self, dt):
        u = self.thrusters.commands[-1] if self.thrusters.commands else np.zeros(8)
        F = self.B @ u
        n = max(1, int(round(dt / 0.01)))
        # sensors at 10x the loop rate: the gyro heading integration sees every sample
        for _ in range(n):
            self.x = advance(self.x, tuple(F), self.c, self.t, dt / n, 1)
            self.t += dt / n
            self.emit()
        return self.x

    @property
    def depth(self):
        return self.x[2]

    @property
    def heading(self):
        return math.atan2(math.sin(self.x[3]), math.cos(self.x[3]))
