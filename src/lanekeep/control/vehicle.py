r"""Vehicle parameters and lateral error dynamics, Eq. (6)-(8).

The state is :math:`x = [e_y, \dot e_y, e_\varphi, \dot e_\varphi]^T` (m, m/s,
rad, rad/s), the input the front-wheel angle :math:`\delta` (rad, positive to the
left) and the disturbance the road curvature :math:`c_R` (1/m, positive for a
left-hand curve).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields

import numpy as np

from lanekeep.control.ranges import check_ranges, ranged
from lanekeep.errors import check_range


@dataclass(frozen=True)
class VehicleParams:
    """Single-track vehicle parameters; defaults are Table 2 (Lincoln MKZ).

    Attributes
    ----------
    m : float
        Mass, kg.
    Iz : float
        Yaw moment of inertia, kg m^2.
    lf, lr : float
        Distance from the c.g. to the front / rear axle, m.
    Caf, Car : float
        Cornering stiffness of one front / rear wheel, N/rad (the model uses
        2 Caf and 2 Car per axle).
    steering_ratio : float
        Steering-wheel angle over front-wheel angle (kappa_s).
    """

    m: float = ranged(1800.0, 100.0, 1e5)
    Iz: float = ranged(3270.0, 10.0, 1e6)
    lf: float = ranged(1.20, 0.1, 10.0)
    lr: float = ranged(1.65, 0.1, 10.0)
    Caf: float = ranged(70000.0, 1e3, 1e6)
    Car: float = ranged(60000.0, 1e3, 1e6)
    steering_ratio: float = ranged(16.0, 1.0, 50.0)

    def __post_init__(self) -> None:
        check_ranges(self)

    def scaled(self, stiffness: float, mass: float) -> VehicleParams:
        """This vehicle with ``Caf``, ``Car`` times ``stiffness`` and ``m``, ``Iz`` times
        ``mass``, unchecked: a model of the robust safeguard's set (a hypothesis around
        this vehicle, not a parameter) may leave the parameters' ranges."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(Caf=self.Caf * stiffness, Car=self.Car * stiffness, m=self.m * mass,
                      Iz=self.Iz * mass)
        out = object.__new__(VehicleParams)
        for name, value in values.items():
            object.__setattr__(out, name, value)
        return out

    @functools.cached_property
    def sigma(self) -> tuple[float, float, float]:
        r"""Lumped coefficients of Eq. (7) (computed once per parameter set).

        .. math::
            \sigma_1 = 2(C_{\alpha f} + C_{\alpha r}),\quad
            \sigma_2 = 2(l_r C_{\alpha r} - l_f C_{\alpha f}),\quad
            \sigma_3 = -2(l_f^2 C_{\alpha f} + l_r^2 C_{\alpha r})
        """
        s1 = 2.0 * (self.Caf + self.Car)
        s2 = 2.0 * (self.lr * self.Car - self.lf * self.Caf)
        s3 = -2.0 * (self.lf ** 2 * self.Caf + self.lr ** 2 * self.Car)
        return s1, s2, s3


def continuous_error_model(vehicle: VehicleParams, vx: float
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Continuous-time error dynamics of Eq. (6), with the signs restored.

    .. math::
        \dot x = A_o x + B_o \delta + D_o c_R

    with

    .. math::
        A_o = \begin{bmatrix}
            0 & 1 & 0 & 0\\
            0 & -\frac{\sigma_1}{m v_x} & \frac{\sigma_1}{m} & \frac{\sigma_2}{m v_x}\\
            0 & 0 & 0 & 1\\
            0 & \frac{\sigma_2}{I_z v_x} & -\frac{\sigma_2}{I_z} & \frac{\sigma_3}{I_z v_x}
        \end{bmatrix},\;
        B_o = \begin{bmatrix}0\\ \frac{2C_{\alpha f}}{m}\\ 0\\
              \frac{2 l_f C_{\alpha f}}{I_z}\end{bmatrix},\;
        D_o = \begin{bmatrix}0\\ \frac{\sigma_2}{m} - v_x^2\\ 0\\ \frac{\sigma_3}{I_z}\end{bmatrix}.

    Parameters
    ----------
    vehicle : VehicleParams
    vx : float
        Longitudinal speed, m/s; must be positive (the model is singular at 0).

    Returns
    -------
    Ao : (4, 4) ndarray
    Bo : (4,) ndarray
    Do : (4,) ndarray

    Raises
    ------
    ParameterError
        If ``vx`` is not a positive finite number.

    Notes
    -----
    The printed Eq. (6) lost the minus signs and the unit entry of row 1; this is
    the form of Rajamani, *Vehicle Dynamics and Control*, Sec. 2.3, with the
    desired yaw rate :math:`\dot\varphi_{des} = v_x c_R` folded into :math:`D_o`:
    row 2 of :math:`D_o` is :math:`(\sigma_2/(m v_x) - v_x) v_x` and row 4 is
    :math:`\sigma_3/(I_z v_x) \cdot v_x`.
    """
    vx = check_range("vx", vx, 0.0, None, low_open=True)
    m, Iz, lf = vehicle.m, vehicle.Iz, vehicle.lf
    s1, s2, s3 = vehicle.sigma
    Ao = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [0.0, -s1 / (m * vx), s1 / m, s2 / (m * vx)],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, s2 / (Iz * vx), -s2 / Iz, s3 / (Iz * vx)],
    ])
    Bo = np.array([0.0, 2.0 * vehicle.Caf / m, 0.0, 2.0 * lf * vehicle.Caf / Iz])
    Do = np.array([0.0, s2 / m - vx * vx, 0.0, s3 / Iz])   # vx * vx: correctly rounded, as C
    return Ao, Bo, Do


def discrete_error_model(vehicle: VehicleParams, vx: float, dt: float
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Exact zero-order-hold discretisation of Eq. (6) at ``dt``: Eq. (8).

    .. math::
        x(k+1) = A x(k) + B \delta(k) + D c_R(k),\qquad
        \exp\!\left(\begin{bmatrix}A_o & B_o & D_o\\ 0 & 0 & 0\end{bmatrix}\Delta\tau\right)
        = \begin{bmatrix}A & B & D\\ 0 & I & \end{bmatrix}

    Both :math:`\delta` and :math:`c_R` are held constant over the step.

    Returns
    -------
    A : (4, 4) ndarray
    B : (4,) ndarray
    D : (4,) ndarray
    """
    import scipy.linalg  # here: importing lanekeep.control stays light

    dt = check_range("dt", dt, 0.0, None, low_open=True)
    Ao, Bo, Do = continuous_error_model(vehicle, vx)
    M = np.zeros((6, 6))
    M[:4, :4] = Ao
    M[:4, 4] = Bo
    M[:4, 5] = Do
    E = scipy.linalg.expm(M * dt)
    return E[:4, :4].copy(), E[:4, 4].copy(), E[:4, 5].copy()
