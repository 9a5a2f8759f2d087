"""control.delay_guard, omega_max, predictor_trust_s, delay_beyond: typed, checked, named."""

from pathlib import Path

import pytest
import yaml

from autopilot.config import DelayGuard, load_vehicle
from autopilot.errors import ConfigError
from autopilot.settings import Action

FILE = Path(__file__).resolve().parents[1] / "config" / "cyclops.yaml"


def with_control(**keys):
    data = yaml.safe_load(FILE.read_text())
    data["control"].update(keys)
    return load_vehicle(FILE, data=data)


def test_the_vehicle_file_widens_by_default():
    c = load_vehicle(FILE).control
    assert c.delay_guard is DelayGuard.WIDEN and c.delay_beyond is Action.WARN
    assert c.omega_max == (10.0, 10.0, 10.0, 2.0) and c.predictor_trust_s == 0.3
    assert with_control(delay_guard="warn", delay_beyond="hold").control.delay_beyond is Action.HOLD


@pytest.mark.parametrize(
    "keys, words",
    [
        ({"omega_maxx": 1.0}, "control.omega_maxx: unknown key"),
        ({"delay_guard": "bogus"}, "control.delay_guard: must be one of"),
        ({"delay_beyond": "explode"}, "control.delay_beyond: must be one of"),
        ({"omega_max": [1.0, 1.0, 1.0, 1.0]}, "is below smc.omega"),
        ({"omega_max": [10.0, 10.0]}, "omega_max must be 4 numbers"),
        ({"omega_max": ["a", 1, 1, 1]}, "control.omega_max[0]: must be a number"),
        ({"predictor_trust_s": 5.0}, "predictor_trust_s must be in [0, 1] s"),
    ],
)
def test_bad_guard_keys_are_refused_by_name(keys, words):
    with pytest.raises(ConfigError) as exc:
        with_control(**keys)
    assert words in str(exc.value)
