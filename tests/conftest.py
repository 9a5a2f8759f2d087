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


@pytest.fixture(autouse=True)
def delay_checks_inline():
    """The delay monitor's tables are filled by a worker beside the loop (autopilot.daemon.prefetch);
    a test steps a daemon many cycles a millisecond and would outrun it, so here a table is filled
    when it is submitted. tests/daemon/test_delay_guard.py checks the worker itself."""
    from autopilot.daemon import delay

    delay._PREFETCH.inline = True
    yield
    delay._PREFETCH.inline = False
