"""Eq. (12)-(24): closed-form gains against the augmented DARE, MPC and geometric sums."""

import math

import numpy as np
import pytest
import scipy.linalg

from lanekeep.control.preview import (
    GainTable,
    _check_stabilisable,
    augmented_system,
    design_preview,
    design_preview_augmented,
)
from lanekeep.control.vehicle import discrete_error_model
from lanekeep.errors import DesignError, ParameterError

Q1 = np.diag([1.0, 0.0, 1.0, 0.0])
Q2 = np.diag([5.0, 0.1, 2.0, 0.05])


@pytest.mark.parametrize("vx", [5.0, 12.0, 20.0, 35.0])
@pytest.mark.parametrize("N", [0, 10, 50])
@pytest.mark.parametrize("Q,R", [(Q1, 1000.0), (Q2, 50.0)])
def test_closed_form_equals_augmented_dare(vehicle, vx, N, Q, R):
    g = design_preview(vehicle, vx, Q, R, N)
    Kb, Kf, _ = design_preview_augmented(vehicle, vx, Q, R, N)
    # Both routes end in LAPACK solves of well-conditioned 4x4 / (N+5)x(N+5)
    # systems; 1e-9 relative is the bound and ~1e3 above observed round-off.
    np.testing.assert_allclose(g.Kb, Kb, rtol=1e-9, atol=1e-9 * np.abs(Kb).max())
    np.testing.assert_allclose(g.Kf, Kf, rtol=1e-9, atol=1e-9 * np.abs(Kf).max())


@pytest.mark.parametrize("vx", [3.0, 20.0, 40.0])
def test_dare_residual_and_stability(vehicle, vx):
    g = design_preview(vehicle, vx, Q1, 1000.0, 20)
    A, B, D = discrete_error_model(vehicle, vx, 0.04)
    P = g.P
    Bc = B.reshape(4, 1)
    res = Q1 + A.T @ P @ A - A.T @ P @ Bc @ np.linalg.solve(1000.0 + Bc.T @ P @ Bc,
                                                            Bc.T @ P @ A) - P
    assert np.abs(res).max() <= 1e-10 * np.abs(P).max()
    assert np.abs(np.linalg.eigvals(A - np.outer(B, g.Kb))).max() < 1.0
    # zeta of Eq. (18) in the paper's form equals (A - B Kb)^T
    zeta_paper = A.T @ np.linalg.inv(np.eye(4) + P @ Bc @ Bc.T / 1000.0)
    np.testing.assert_allclose(g.zeta, zeta_paper, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("vx,N", [(8.0, 30), (20.0, 50), (30.0, 100)])
def test_eq22_equals_eq20_for_linear_curvature(vehicle, vx, N):
    g = design_preview(vehicle, vx, Q1, 1000.0, N)
    c0, dc = 3e-3, -2e-5
    c = c0 + dc * vx * 0.04 * np.arange(N + 1)
    ff20 = g.feedforward_samples(c)
    ff22 = g.feedforward_polynomial(c0, dc)
    assert ff22 == pytest.approx(ff20, rel=1e-11)
    # Eq. (22) closed forms are the sums of Eq. (20)'s gains
    assert g.Kc == pytest.approx(g.Kf.sum(), rel=1e-11)
    assert g.Kcd == pytest.approx(vx * 0.04 * (np.arange(N + 1) @ g.Kf), rel=1e-10)


def test_eq23_limits(vehicle):
    g = design_preview(vehicle, 10.0, Q1, 1000.0, 2000)
    rho = np.abs(np.linalg.eigvals(g.zeta)).max()
    assert rho ** 2000 < 1e-12       # the neglected tail of the geometric series
    assert g.Kc == pytest.approx(g.Kc_inf, rel=1e-9)
    assert g.Kcd == pytest.approx(g.Kcd_inf, rel=1e-9)


@pytest.mark.parametrize("vx,N", [(10.0, 20), (20.0, 50)])
def test_preview_equals_unconstrained_mpc(vehicle, rng, vx, N):
    """Finite-horizon MPC, terminal cost P, straight road beyond the window, solved
    as one least-squares problem: its first move is the preview law's delta."""
    Q, R = Q1, 1000.0
    g = design_preview(vehicle, vx, Q, R, N)
    A, B, D = discrete_error_model(vehicle, vx, 0.04)
    H = N + 10                       # past the window the preview is zero: P is exact
    x0 = np.array([0.1, -0.05, 0.01, 0.02])
    c = np.zeros(H)
    c[:N + 1] = 2e-3 + 1e-3 * rng.standard_normal(N + 1)
    # x_k = Phi_k x0 + sum_i G_{k,i} u_i + free response to c
    n = 4
    Phi = np.zeros(((H + 1) * n, n))
    G = np.zeros(((H + 1) * n, H))
    f = np.zeros((H + 1) * n)
    xk, fk = np.eye(n), np.zeros(n)
    Phi[:n] = xk
    for k in range(H):
        G[(k + 1) * n:(k + 2) * n] = A @ G[k * n:(k + 1) * n]
        G[(k + 1) * n:(k + 2) * n, k] += B
        fk = A @ fk + D * c[k]
        xk = A @ xk
        Phi[(k + 1) * n:(k + 2) * n] = xk
        f[(k + 1) * n:(k + 2) * n] = fk
    W = scipy.linalg.block_diag(*([Q] * H + [g.P]))
    lam, V = np.linalg.eigh(W)                   # W is PSD (Q has zero entries)
    Wh = (V * np.sqrt(np.clip(lam, 0.0, None))) @ V.T
    M = np.vstack([Wh @ G, math.sqrt(R) * np.eye(H)])
    rhs = np.concatenate([-Wh @ (Phi @ x0 + f), np.zeros(H)])
    u = np.linalg.lstsq(M, rhs, rcond=None)[0]
    delta = g.feedback(x0) + g.feedforward_samples(c[:N + 1])
    # a least-squares solve of a (5H x H) system with condition ~1e4: 1e-7 relative
    assert u[0] == pytest.approx(delta, rel=1e-7, abs=1e-10)


def test_kf_decay_bands(vehicle):
    from lanekeep.study.paper import fig3_gains, kf_decay_step
    gains = fig3_gains(vehicle, N=100)
    assert 40 <= kf_decay_step(gains[8.0]) <= 70
    assert 20 <= kf_decay_step(gains[15.0]) <= 45


def test_gain_table_interpolation(vehicle):
    speeds = np.arange(5.0, 30.01, 0.5)
    t = GainTable(vehicle, Q1, 1000.0, 30, 0.04, speeds)
    Kb, Kf, Kc, Kcd = t.at(20.0)                 # a grid point: exactly the design
    g = design_preview(vehicle, 20.0, Q1, 1000.0, 30)
    np.testing.assert_array_equal(Kb, g.Kb)
    np.testing.assert_array_equal(Kf, g.Kf)
    Kb, Kf, Kc, Kcd = t.at(17.25)                # mid-cell: interpolation error small
    g = design_preview(vehicle, 17.25, Q1, 1000.0, 30)
    # linear interpolation over 0.5 m/s of gains varying like 1/vx: error ~ (dv)^2/8 * |K''|
    # which is < 0.1 % here; 0.5 % bounds it with margin
    assert np.abs(Kb - g.Kb).max() <= 5e-3 * np.abs(g.Kb).max()
    assert np.abs(Kf - g.Kf).max() <= 5e-3 * np.abs(g.Kf).max()
    with pytest.raises(ParameterError, match=r"vx must lie in \[5, 30\]"):
        t.at(31.0)


@pytest.mark.parametrize("kwargs,pattern", [
    (dict(vx=0.0), r"vx must lie in \(0, inf\), got 0.0"),
    (dict(vx=-3.0), r"vx must lie in \(0, inf\), got -3.0"),
    (dict(R=0.0), r"R must lie in \(0, inf\), got 0.0"),
    (dict(R=-1.0), r"R must lie in \(0, inf\)"),
    (dict(N=-1), r"N must be an integer in \[0, inf\], got -1"),
    (dict(N=2.5), r"N must be an integer"),
    (dict(Q=np.diag([1.0, -1.0, 1.0, 0.0])), r"Q must be positive semi-definite.*-1"),
    (dict(Q=np.eye(3)), r"Q must have shape \(4, 4\), got shape \(3, 3\)"),
    (dict(Q=np.array([[1, 1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])),
     r"Q must be symmetric"),
])
def test_bad_design_parameters(vehicle, kwargs, pattern):
    args = dict(vx=20.0, Q=Q1, R=1000.0, N=10)
    args.update(kwargs)
    with pytest.raises(ValueError, match=pattern):
        design_preview(vehicle, **args)


def test_non_stabilising_designs(vehicle):
    with pytest.raises(DesignError, match="does not stabilise|no stabilising"):
        design_preview(vehicle, 20.0, np.zeros((4, 4)), 1000.0, 10)
    A = np.diag([1.2, 0.5, 0.5, 0.5])
    with pytest.raises(DesignError, match="not stabilisable"):
        _check_stabilisable(A, np.array([0.0, 1.0, 1.0, 1.0]))
    assert issubclass(DesignError, ValueError)


def test_augmented_structure(vehicle):
    Abar, Bbar, Qbar, _ = augmented_system(vehicle, 20.0, Q1, 1000.0, 3)
    L = Abar[4:, 4:]
    np.testing.assert_array_equal(L @ np.array([1.0, 2.0, 3.0, 4.0]), [2.0, 3.0, 4.0, 0.0])
    assert Bbar[4:].tolist() == [0, 0, 0, 0] and Qbar[4:, 4:].max() == 0
