"""Stacks of 2x2 matrices, ``(..., 2, 2)``, multiplied and inverted entry by entry.

FastSLAM's per-landmark EKFs are tens of thousands of 2x2 problems per step.
``np.matmul`` and ``np.linalg.inv`` pay a per-matrix overhead that dominates at
this size; writing the four entries out is four to fifteen times faster and
gives the same numbers to rounding (tests compare them with numpy's).
"""
from __future__ import annotations

import numpy as np


def matmul(a, b):
    """``a @ b`` for stacks of 2x2 matrices (broadcasting leading dimensions)."""
    a00, a01, a10, a11 = a[..., 0, 0], a[..., 0, 1], a[..., 1, 0], a[..., 1, 1]
    b00, b01, b10, b11 = b[..., 0, 0], b[..., 0, 1], b[..., 1, 0], b[..., 1, 1]
    return _assemble(a00 * b00 + a01 * b10, a00 * b01 + a01 * b11,
                     a10 * b00 + a11 * b10, a10 * b01 + a11 * b11)


def transpose(a):
    return np.swapaxes(a, -1, -2)


def sandwich(a, b):
    """``a @ b @ a.T``, e.g. a covariance ``b`` mapped through the Jacobian ``a``."""
    return matmul(matmul(a, b), transpose(a))


def det(a):
    return a[..., 0, 0] * a[..., 1, 1] - a[..., 0, 1] * a[..., 1, 0]


def inv(a):
    """``(inverse, determinant)`` of 2x2 matrices by the adjugate formula."""
    determinant = det(a)
    scale = 1.0 / determinant
    inverse = _assemble(a[..., 1, 1] * scale, -a[..., 0, 1] * scale, -a[..., 1, 0] * scale, a[..., 0, 0] * scale)
    return inverse, determinant


def matvec(a, v):
    """``a @ v`` for stacks of 2x2 matrices and 2-vectors."""
    return np.stack([a[..., 0, 0] * v[..., 0] + a[..., 0, 1] * v[..., 1],
                     a[..., 1, 0] * v[..., 0] + a[..., 1, 1] * v[..., 1]], -1)


def quadratic_form(v, a):
    """``v.T @ a @ v`` per matrix: a Mahalanobis distance when ``a`` is an inverse covariance."""
    return np.sum(v * matvec(a, v), axis=-1)


def _assemble(e00, e01, e10, e11):
    e00, e01, e10, e11 = np.broadcast_arrays(e00, e01, e10, e11)
    out = np.empty(e00.shape + (2, 2))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = e00, e01, e10, e11
    return out
