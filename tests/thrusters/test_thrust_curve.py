"""drivers.thrusters.curve: monotonic, dead band, clamp, asymmetric, inverse, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.errors import DriverConfigError
from drivers.thrusters.curve import ThrustCurve, command_to_raw, raw_to_command

C = ThrustCurve()


def test_defaults_are_t200_at_16v():
    assert (C.max_forward_N, C.max_reverse_N) == (51.5, 39.9)
    assert C.deadband == pytest.approx(28 / 400)


def test_monotonic_non_decreasing_over_the_whole_range():
    F = np.linspace(-60.0, 60.0, 20001)
    u = C.command(F)
    assert np.all(np.diff(u) >= 0.0)
    assert np.all(np.diff(C.thrust(np.linspace(-1, 1, 20001))) >= 0.0)


def test_dead_band_jump_and_zero():
    assert C.command(0.0) == 0.0
    assert C.command(C.min_thrust_N / 2) == 0.0
    assert C.command(0.05) > C.deadband
    assert C.command(-0.05) < -C.deadband
    assert C.thrust(np.array([-C.deadband, 0.0, C.deadband / 2, C.deadband])).tolist() == [0.0] * 4


def test_clamped_and_asymmetric():
    assert C.command(50.0) < 1.0
    assert C.command(1e6) == 1.0
    assert C.command(-50.0) == -1.0  # -50 N is beyond a T200 at 16 V
    assert C.thrust(1.0) == pytest.approx(51.5)
    assert C.thrust(-1.0) == pytest.approx(-39.9)
    assert C.thrust(5.0) == pytest.approx(51.5)
    assert C.clamp(-50.0) == -39.9


def test_nan_is_zero_and_scalar_in_scalar_out():
    assert C.command(float("nan")) == 0.0
    assert isinstance(C.command(1.0), float)
    assert C.command([1.0, 2.0]).shape == (2,)


def test_raw_mapping():
    assert command_to_raw(1.0) == 8191 and command_to_raw(-1.0) == -8191
    assert command_to_raw(2.0) == 8191 and command_to_raw(float("nan")) == 0
    assert raw_to_command(-8192) == -1.0
    assert C.raw(0.0) == 0


@settings(max_examples=300, deadline=None)
@given(
    F=st.floats(-39.9, 51.5, allow_nan=False),
    fwd=st.floats(5.0, 100.0),
    rev=st.floats(5.0, 100.0),
    db=st.floats(0.0, 0.3),
    p=st.floats(0.5, 2.0),
)
def test_inverse_property(F, fwd, rev, db, p):
    c = ThrustCurve(max_forward_N=fwd, max_reverse_N=rev, deadband=db, exponent_forward=p, exponent_reverse=p)
    F = float(np.clip(F, -rev, fwd))
    back = c.thrust(c.command(F))
    expected = F if abs(F) > c.min_thrust_N else 0.0
    assert back == pytest.approx(expected, abs=1e-9 * max(fwd, rev), rel=1e-9)


@settings(max_examples=300, deadline=None)
@given(F=st.floats(-39.9, 51.5, allow_nan=False))
def test_inverse_through_int14(F):
    back = C.thrust_from_raw(C.raw(F))
    # one int14 step (1/8191) is at most ~0.007 N on the default curve
    assert back == pytest.approx(F if abs(F) > C.min_thrust_N else 0.0, abs=0.01)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("max_forward_N", 0.0),
        ("max_reverse_N", -1.0),
        ("deadband", 1.0),
        ("exponent_forward", 0.0),
        ("exponent_reverse", 9.0),
        ("min_thrust_N", 100.0),
        ("max_forward_N", float("nan")),
        ("deadband", "0.1"),
    ],
)
def test_validation_names_the_field(field, value):
    with pytest.raises(DriverConfigError, match=field):
        ThrustCurve(**{field: value})


def test_from_options_rejects_unknown_keys():
    assert ThrustCurve.from_options({"max_forward_N": 50}).max_forward_N == 50.0
    with pytest.raises(DriverConfigError, match="max_fwd"):
        ThrustCurve.from_options({"max_fwd": 50})


def test_frozen():
    with pytest.raises(AttributeError):
        C.deadband = 0.0  # type: ignore[misc]
