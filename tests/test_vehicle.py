"""Eq. (6)-(8): signs against the physical bicycle, ZOH against quadrature."""

import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import quad_vec

from lanekeep.control.vehicle import VehicleParams, continuous_error_model, discrete_error_model
from lanekeep.errors import ParameterError
from lanekeep.world.plant import BicyclePlant
from lanekeep.world.road import straight_then_arc
from lanekeep.world.speed import SpeedProfile


@pytest.mark.parametrize("vx", [5.0, 20.0, 35.0])
def test_error_model_matches_bicycle_equations(vehicle, rng, vx):
    # Independent oracle: the dynamic bicycle's force balance, mapped to error
    # coordinates with vy = de_y - vx*e_phi and r = de_phi + vx*c (c constant):
    # dde_y = dvy + vx*de_phi, dde_phi = dr.
    Ao, Bo, Do = continuous_error_model(vehicle, vx)
    plant = BicyclePlant(vehicle, straight_then_arc(), SpeedProfile(vx))
    for _ in range(5):
        x = rng.normal(size=4) * [0.2, 0.3, 0.02, 0.05]
        c = 1e-3 * rng.normal()
        vy, r = x[1] - vx * x[2], x[3] + vx * c
        _, _, _, dvy, dr = plant._rhs(0.0, [0, 0, 0, vy, r], 0.0, vx)
        xdot = Ao @ x + Do * c
        np.testing.assert_allclose([xdot[1], xdot[3]], [dvy + vx * x[3], dr], rtol=1e-10,
                                   atol=1e-12)
        assert xdot[0] == x[1] and xdot[2] == x[3]
    # B_o: derivative of the bicycle's accelerations in delta at delta = 0 (cos delta
    # is flat there, so the forward difference has an O(h) = 1e-6 relative error)
    h = 1e-6
    base = np.array(plant._rhs(0.0, [0, 0, 0, 0.0, 0.0], 0.0, vx))
    step = np.array(plant._rhs(0.0, [0, 0, 0, 0.0, 0.0], h, vx))
    np.testing.assert_allclose((step - base)[3:] / h, Bo[[1, 3]], rtol=1e-5)


def test_zoh_against_quadrature(vehicle):
    dt = 0.04
    Ao, Bo, Do = continuous_error_model(vehicle, 15.0)
    A, B, D = discrete_error_model(vehicle, 15.0, dt)
    np.testing.assert_allclose(A, scipy.linalg.expm(Ao * dt), rtol=1e-12, atol=1e-14)
    integ, _ = quad_vec(lambda t: scipy.linalg.expm(Ao * t), 0.0, dt, epsabs=1e-14, epsrel=1e-12)
    np.testing.assert_allclose(B, integ @ Bo, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(D, integ @ Do, rtol=1e-9, atol=1e-13)


def test_sigma_eq7(vehicle):
    s1, s2, s3 = vehicle.sigma
    assert s1 == 2 * (70000 + 60000)
    assert s2 == pytest.approx(2 * (1.65 * 60000 - 1.20 * 70000))
    assert s3 == pytest.approx(-2 * (1.2 ** 2 * 70000 + 1.65 ** 2 * 60000))


@pytest.mark.parametrize("vx", [0.0, -1.0, math.nan, math.inf])
def test_bad_speed_refused(vehicle, vx):
    with pytest.raises(ValueError, match=r"vx must lie in \(0, inf\)"):
        continuous_error_model(vehicle, vx)


def test_bad_vehicle_refused():
    with pytest.raises(ParameterError, match="m must lie in"):
        VehicleParams(m=0.0)


@pytest.mark.parametrize("vx", [0.0, 5e-324, 1e-300, 5e-4])
def test_linear_plant_at_a_tiny_speed_stays_finite(vx):
    """Eq. (6) is singular at vx = 0 and its 1/vx entries overflow at a denormal speed: below
    V_MOVING the error state holds, and every output stays finite."""
    import math

    from lanekeep.world.plant import LinearErrorPlant
    from lanekeep.world.speed import SpeedProfile
    plant = LinearErrorPlant(VehicleParams(), straight_then_arc(10.0, 200.0), SpeedProfile(vx),
                             0.04, 0.1, 0.01)
    for _ in range(5):
        plant.step(0.1)
    out = plant.outputs()
    assert all(math.isfinite(v) for v in out.__dict__.values() if isinstance(v, float))
    assert out.e_y == 0.1 and out.e_phi == 0.01          # held
