"""The library pieces the C plant core mirrors: closed-form fits, RK4, the counter generator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lanekeep.control.vehicle import VehicleParams
from lanekeep.world import counter_rng, lsq
from lanekeep.world.camera import Camera, CameraParams
from lanekeep.world.plant import BicyclePlant
from lanekeep.world.road import straight_then_arc
from lanekeep.world.speed import SpeedProfile


def test_line_fit_equals_polyfit(rng):
    for n in (3, 5, 81):
        x = np.sort(rng.uniform(-1.0, 40.0, n))
        y = 0.3 - 0.02 * x + 1e-3 * rng.standard_normal(n)
        a1, a0 = lsq.line_fit(x.tolist(), y.tolist())
        r1, r0 = np.polyfit(x, y, 1)
        # both are backward stable on a centred, well-conditioned 2 x 2 problem: agreement
        # to a few hundred ulps of the coefficients' size
        assert abs(a1 - r1) <= 1e-13 * max(1.0, abs(r1)) and abs(a0 - r0) <= 1e-13


def test_cubic_terms_equal_lstsq(rng):
    x = np.arange(0.5, 40.0, 0.5)
    r = 1e-3 * x ** 2 - 2e-5 * x ** 3 + 1e-4 * rng.standard_normal(x.size)
    a2, a3 = lsq.cubic_terms(x.tolist(), r.tolist())
    ref = np.linalg.lstsq(np.column_stack([x * x, x ** 3]), r, rcond=None)[0]
    # normal equations square the condition number (~1e3 here): 1e-10 relative is ample
    assert a2 == pytest.approx(ref[0], rel=1e-10) and a3 == pytest.approx(ref[1], rel=1e-10)


def test_rk4_agrees_with_dop853():
    veh, road = VehicleParams(), straight_then_arc(20.0, 100.0, 1, 500.0)
    a = BicyclePlant(veh, road, SpeedProfile(15.0), 0.04, ey0=0.2)
    b = BicyclePlant(veh, road, SpeedProfile(15.0), 0.04, ey0=0.2, integrator="dop853")
    worst = 0.0
    for k in range(150):
        d = 0.03 + 0.02 * math.sin(k / 10.0)
        a.step(d)
        b.step(d)
        worst = max(worst, abs(a.outputs().e_y - b.outputs().e_y))
    # measured 3e-11 m on the scenarios (BicyclePlant docstring); DOP853 itself is good to
    # ~1e-10 at rtol 1e-9, so 1e-8 m leaves room without hiding a wrong integrator (a
    # first-order error would be ~1e-3 m)
    assert worst < 1e-8


def test_generator_is_splitmix64():
    # SplitMix64's published test vector (state 1234567)
    assert [counter_rng.bits(1234567, n) for n in range(3)] == \
        [6457827717110365317, 3203168211198807973, 9817491932198370423]
    k = counter_rng.stream_key(0, counter_rng.NOISE)
    assert k != counter_rng.stream_key(0, counter_rng.DROPOUT)
    assert 0.0 <= counter_rng.uniform(k, 0) < 1.0


def test_camera_state_round_trip_continues_the_draws():
    from lanekeep.world.plant import LinearErrorPlant
    plant = LinearErrorPlant(VehicleParams(), straight_then_arc(), SpeedProfile(20.0))
    cam = Camera(CameraParams(noise_ey=0.05, dropout=0.2, latency=0.08, seed=4), 0.04)
    for _ in range(10):
        cam.measure(plant)
    st = cam.get_state()
    a = [cam.measure(plant) for _ in range(20)]
    cam.set_state(st)
    assert [cam.measure(plant) for _ in range(20)] == a
