r"""Checking a Jacobian by finite differences: the test every hand-derived derivative should pass.

A Jacobian :math:`J = \partial f / \partial x` is checked column by column against the central
difference

.. math:: J_{:, i} \approx \frac{f(x + \varepsilon e_i) - f(x - \varepsilon e_i)}{2\varepsilon},

whose error is :math:`O(\varepsilon^2)` (the truncation) plus about :math:`10^{-16} |f| / \varepsilon`
(the rounding): with :math:`\varepsilon = 10^{-6}` and values of tens, a right Jacobian agrees to about
:math:`10^{-8}`, a wrong one is off by the size of its mistake. An output that is an angle (a bearing,
a heading) is wrapped to :math:`[-\pi, \pi)`, so its difference is wrapped too: near the seam
:math:`f(x + \varepsilon e_i)` may read :math:`-\pi + \delta` and :math:`f(x - \varepsilon e_i)`
:math:`\pi - \delta`, a difference of :math:`2\pi` that is really :math:`2\delta`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle


@dataclass(frozen=True)
class JacobianCheck:
    """What :func:`check_jacobian` found: ``ok`` when every entry agrees within the tolerances.

    ``max_error`` is the largest :math:`|J_{\text{yours}} - J_{\text{numeric}}|`, at ``where``
    (the batch index, then output row and input column); ``numeric`` the finite-difference Jacobian.
    """

    ok: bool
    max_error: float
    where: tuple
    numeric: np.ndarray
    analytic: np.ndarray

    def __bool__(self) -> bool:
        return self.ok

    def __str__(self) -> str:
        row, col = self.where[-2:]
        verdict = "agrees" if self.ok else "DIFFERS"
        return (f"Jacobian {verdict} with finite differences: largest difference {self.max_error:.2e} "
                f"at output {row}, input {col} (yours {self.analytic[self.where]:.6g}, "
                f"numeric {self.numeric[self.where]:.6g})")

    __repr__ = __str__


def numeric_jacobian(f, x, eps: float = 1e-6, angle_outputs=()) -> np.ndarray:
    """The central-difference Jacobian of ``f`` at ``x``: ``(..., m, n)`` for ``x`` of shape ``(..., n)``.

    ``f`` maps ``(..., n)`` to ``(..., m)`` (or to ``(...)``, one output) and may be evaluated on a
    batch of points at once; the outputs listed in ``angle_outputs`` have their differences wrapped.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        raise ValueError("x: expected a vector (n,) or a batch of vectors (..., n), got a single number")
    if not np.all(np.isfinite(x)):
        raise ValueError("x: contains NaN or inf")
    if not (np.isfinite(eps) and eps > 0):
        raise ValueError(f"eps: expected a small positive step such as 1e-6, got {eps!r}")
    columns = []
    for i in range(x.shape[-1]):
        step = np.zeros(x.shape[-1])
        step[i] = eps
        ahead, behind = np.asarray(f(x + step), dtype=float), np.asarray(f(x - step), dtype=float)
        if ahead.shape == x.shape[:-1]:            # a scalar function: one output
            ahead, behind = ahead[..., None], behind[..., None]
        if ahead.shape[:-1] != x.shape[:-1]:
            raise ValueError(f"f: expected outputs of shape {x.shape[:-1]} + (m,) for x of shape {x.shape}, "
                             f"got {ahead.shape}")
        difference = ahead - behind
        for k in angle_outputs:
            if not 0 <= k < difference.shape[-1]:
                raise ValueError(f"angle_outputs: output {k} does not exist, f has {difference.shape[-1]} outputs")
            difference[..., k] = wrap_angle(difference[..., k])
        if not np.all(np.isfinite(difference)):
            raise ValueError(f"f: returned NaN or inf near x (input {i} moved by ±{eps:g})")
        columns.append(difference / (2 * eps))
    return np.stack(columns, axis=-1)


def check_jacobian(f, x, jacobian, eps: float = 1e-6, angle_outputs=(), atol: float = 1e-6,
                   rtol: float = 1e-6) -> JacobianCheck:
    """Compare ``jacobian`` (an array, or a function of ``x`` returning one) with finite differences of ``f``.

    ``f(x)`` maps the inputs ``(..., n)`` to the outputs ``(..., m)``; ``jacobian`` is
    :math:`\\partial f / \\partial x` at ``x``, ``(..., m, n)``; ``angle_outputs`` the outputs that are
    angles (their differences are wrapped). An entry agrees when
    :math:`|J - J_{\\text{numeric}}| \\le` ``atol`` + ``rtol`` :math:`|J_{\\text{numeric}}|`.
    Returns a :class:`JacobianCheck`, true when every entry agrees, that names the largest difference:

    >>> import slamedu as se, numpy as np
    >>> sensor, landmark = se.RangeBearingSensor(), np.array([20.0, 0.0])
    >>> bool(se.check_jacobian(lambda p: sensor.h(p, landmark), np.array([0.0, -5.0, 0.0]),
    ...                        lambda p: sensor.jacobians(p, landmark)[0], angle_outputs=(1,)))
    True
    """
    x = np.asarray(x, dtype=float)
    analytic = np.asarray(jacobian(x) if callable(jacobian) else jacobian, dtype=float)
    numeric = numeric_jacobian(f, x, eps=eps, angle_outputs=angle_outputs)
    if analytic.shape != numeric.shape:
        raise ValueError(f"jacobian: expected shape {numeric.shape} (outputs × inputs of f at x), "
                         f"got {analytic.shape}")
    if not np.all(np.isfinite(analytic)):
        raise ValueError("jacobian: contains NaN or inf")
    error = np.abs(analytic - numeric)
    where = tuple(int(i) for i in np.unravel_index(np.argmax(error), error.shape))
    ok = bool(np.all(error <= atol + rtol * np.abs(numeric)))
    return JacobianCheck(ok, float(error[where]), where, numeric, analytic)
