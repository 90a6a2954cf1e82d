"""Eq. (1)-(5): correction, one- and two-side fusion, quality, width memory."""

import math

import pytest

from lanekeep.control.lane import FusionParams, LaneFusion, MarkerObservation


def mk(ey, ephi=0.0, c=0.0, dc=0.0, q=1.0, rng=40.0):
    return MarkerObservation(ey, ephi, c, dc, q, rng)


def test_two_sides_centre_and_eq3():
    f = LaneFusion(FusionParams(d_s=0.4, lane_width=3.6))
    # car 0.2 m left of centre, heading 0.01 rad left of the lane: camera sees
    # markers at +1.8 - 0.2 - 0.4*0.01 and -1.8 - 0.2 - 0.4*0.01, heading -0.01
    p = f.fuse(mk(1.6 - 0.004, -0.01, 0.002), mk(-2.0 - 0.004, -0.01, 0.002))
    assert p.sides == 2 and p.mu == 0.5
    assert p.ey == pytest.approx(-0.2, abs=1e-12)       # e_y = -ey = +0.2
    assert p.ephi == -0.01 and p.c == 0.002


def test_quality_weights_heading_not_position():
    f = LaneFusion(FusionParams(d_s=0.0))
    p = f.fuse(mk(1.7, ephi=0.02, q=0.9), mk(-1.9, ephi=0.0, q=0.3))
    assert p.mu == pytest.approx(0.75)
    assert p.ey == pytest.approx(-0.1, abs=1e-12)       # centre, whatever mu
    assert p.ephi == pytest.approx(0.015)


def test_one_side_uses_remembered_width():
    f = LaneFusion(FusionParams(d_s=0.0, lane_width=3.6))
    f.fuse(mk(1.5), mk(-2.3))                           # width 3.8 measured
    p = f.fuse(mk(1.5), None)
    assert p.sides == 1 and p.ey == pytest.approx(1.5 - 1.9)
    p = f.fuse(None, mk(-2.3))
    assert p.ey == pytest.approx(-2.3 + 1.9)


def test_desired_offset_eq4():
    f = LaneFusion(FusionParams(d_s=0.0, d_o=0.25))
    p = f.fuse(mk(1.8), mk(-1.8))
    assert p.ey == pytest.approx(0.25)


@pytest.mark.parametrize("bad", [mk(math.nan), mk(1.8, q=0.1), mk(1.8, rng=1.0),
                                 mk(1.8, c=math.inf)])
def test_unusable_markers(bad):
    f = LaneFusion()
    assert not f.usable(bad)
    assert f.fuse(bad, None) is None
    assert f.fuse(bad, mk(-1.8)).sides == 1
