"""The smallest boundary layer Ω per axis stable at a delay (autopilot.control.widen)."""

import numpy as np
import pytest

from autopilot.control.gains import AXES
from autopilot.control.sampled import check_sampled
from autopilot.control.widen import axis_rho, guard_delay, smallest_omega, widened_omegas, with_omegas

T, RHO = 0.1, 0.98


@pytest.mark.parametrize("law", ["smc", "ismc"])
@pytest.mark.parametrize("d, axes", [(1.3, (1,)), (1.6, (1,)), (2.0, (0, 1, 2))])
def test_smallest_omega_passes_and_ten_percent_less_fails(vehicle, law, d, axes):
    g = getattr(vehicle.control.gains, law)
    for i in axes:  # the configured Ω fail there (sway's Ω 1.5 from ~1.1 samples on)
        w = smallest_omega(g, i, T, d, RHO, omega_max=20.0)
        assert w is not None and w > g.omega[i], AXES[i]
        assert axis_rho(g, i, w, T, d) <= RHO
        assert axis_rho(g, i, 0.9 * w, T, d) > RHO
        # the same ρ as the sampled-loop check of the whole law with that Ω on the axis
        widened = with_omegas(vehicle.control.gains, {"smc": g.omega, "ismc": g.omega, law: (w,) * 4})
        rep = check_sampled(law, getattr(widened, law), T, d, RHO)
        assert rep.rho[i] == pytest.approx(axis_rho(g, i, w, T, d))


def test_the_configured_omega_when_it_passes_and_none_beyond_the_ceiling(vehicle):
    ismc = vehicle.control.gains.ismc
    assert smallest_omega(ismc, 1, T, 1.0, RHO, omega_max=10.0) == ismc.omega[1]
    # at 3 samples ISMC's equivalent part (K_e = k_i/k_d, K_v = k_p/k_d) is itself unstable
    assert smallest_omega(ismc, 1, T, 3.0, RHO, omega_max=10.0) is None
    omegas, beyond = widened_omegas(vehicle.control.gains, T, 3.0, RHO, (10.0, 10.0, 10.0, 2.0))
    assert beyond[:3] == (True, True, True) and omegas["ismc"][:3] == (10.0, 10.0, 10.0)


@pytest.mark.parametrize("law", ["smc", "ismc"])
def test_smallest_omega_is_monotone_in_delay(vehicle, law):
    g = getattr(vehicle.control.gains, law)
    for i in range(4):
        ws = [smallest_omega(g, i, T, d, RHO, omega_max=50.0) for d in np.arange(0.0, 2.3, 0.1)]
        ws = [w for w in ws if w is not None]
        assert len(ws) > 5
        assert all(b >= a * (1 - 0.011) for a, b in zip(ws, ws[1:], strict=False)), (AXES[i], ws)
    assert smallest_omega(g, 1, T, 2.0, RHO, 50.0) > smallest_omega(g, 1, T, 1.3, RHO, 50.0)


def test_guard_delay_trusts_the_predictor_up_to_its_horizon():
    assert guard_delay(2.4, predicted=False, trust=3.0, base=1.0) == 2.4
    assert guard_delay(2.4, predicted=True, trust=3.0, base=1.0) == 1.0
    assert guard_delay(4.0, predicted=True, trust=3.0, base=1.0) == pytest.approx(2.0)


def test_with_omegas_changes_only_the_boundary_layers(vehicle):
    g = vehicle.control.gains
    w = with_omegas(g, {"smc": (3.0, 3.0, 3.0, 1.0), "ismc": (4.0, 4.0, 4.0, 1.0)})
    assert w.smc.omega == (3.0, 3.0, 3.0, 1.0) and w.ismc.omega == (4.0, 4.0, 4.0, 1.0)
    assert w.pd == g.pd and w.smc.k_sw == g.smc.k_sw and w.ismc.k_i == g.ismc.k_i
