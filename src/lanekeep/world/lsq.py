r"""Closed-form least squares of the camera's marker fits (the same in C, operation by operation).

``np.polyfit``/``np.linalg.lstsq`` (SVD through LAPACK) cannot be mirrored by the C
plant core, and the problems are tiny, so both use the normal equations solved in
closed form, summing in index order:

* :func:`line_fit` — :math:`y \approx a_0 + a_1 x` about the means,
  :math:`\bar x = \frac1n\sum x_i`, :math:`\bar y = \frac1n\sum y_i`,
  :math:`a_1 = \sum (x_i-\bar x)(y_i-\bar y) / \sum (x_i-\bar x)^2`,
  :math:`a_0 = \bar y - a_1 \bar x` (the centring keeps it well conditioned).
* :func:`cubic_terms` — :math:`r \approx a_2 x^2 + a_3 x^3` (the curvature terms of
  Eq. 1 once offset and heading are removed): with :math:`S_p = \sum x_i^p`,
  :math:`T_p = \sum x_i^p r_i`, Cramer's rule on
  :math:`\begin{bmatrix}S_4 & S_5\\ S_5 & S_6\end{bmatrix}
  \begin{bmatrix}a_2\\ a_3\end{bmatrix} = \begin{bmatrix}T_2\\ T_3\end{bmatrix}`.
  Over the camera's x in [0, 40] m the correlation of :math:`x^2` and :math:`x^3`
  is 0.986, so the determinant keeps about 14 of 16 digits: agreement with
  ``lstsq`` to ~1e-13 relative.
"""

from __future__ import annotations

from collections.abc import Sequence


def line_fit(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """``(a1, a0)``: slope and intercept of the least-squares line (``np.polyfit(x, y, 1)``
    order). ``x`` needs two distinct values."""
    n = len(x)
    sx = sy = 0.0
    for i in range(n):
        sx += x[i]
        sy += y[i]
    mx, my = sx / n, sy / n
    sxx = sxy = 0.0
    for i in range(n):
        dx = x[i] - mx
        sxx += dx * dx
        sxy += dx * (y[i] - my)
    a1 = sxy / sxx
    return a1, my - a1 * mx


def cubic_terms(x: Sequence[float], r: Sequence[float]) -> tuple[float, float]:
    """``(a2, a3)`` minimising :math:`\\sum (r_i - a_2 x_i^2 - a_3 x_i^3)^2`."""
    s4 = s5 = s6 = t2 = t3 = 0.0
    for i in range(len(x)):
        x2 = x[i] * x[i]
        x3 = x2 * x[i]
        s4 += x2 * x2
        s5 += x2 * x3
        s6 += x3 * x3
        t2 += x2 * r[i]
        t3 += x3 * r[i]
    det = s4 * s6 - s5 * s5
    return (t2 * s6 - s5 * t3) / det, (s4 * t3 - s5 * t2) / det
