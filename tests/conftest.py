"""Shared fixtures: the Cyclops vehicle file, loaded once."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def vehicle():
    from autopilot.config import load_vehicle

    return load_vehicle(ROOT / "config" / "cyclops.yaml")


@pytest.fixture(scope="session")
def params(vehicle):
    return vehicle.model
