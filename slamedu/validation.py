"""Checks at the boundary: every public constructor validates its fields here.

These depend on numpy only (the model and data containers use them); the estimators' own
boundary, which checks a model and a dataset, is :mod:`slamedu.estimators.base`.

Each helper raises ``ValueError`` (or ``TypeError``) with a message that names the
field, says what was expected and what was received, so a student sees the fix.
"""
from __future__ import annotations

import math

import numpy as np


def all_finite(array) -> bool:
    """Whether every entry of ``array`` is finite, through one sum: a finite sum means every term is
    finite; only a sum that is not finite (a NaN, an inf, or an overflow) looks at each entry."""
    return bool(np.isfinite(array.sum()) or np.all(np.isfinite(array)))


def finite_array(name: str, value, shape=None, dtype=float) -> np.ndarray:
    """``value`` as a numpy array of ``dtype``, checked for shape and finiteness.

    ``shape`` is a tuple whose entries are ints or ``None`` (any length).
    """
    try:
        array = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as error:
        raise TypeError(f"{name}: expected numbers, got {type(value).__name__} ({error})") from None
    if shape is not None:
        expected = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        if array.ndim != len(shape) or any(
            s is not None and s != n for s, n in zip(shape, array.shape)
        ):
            raise ValueError(f"{name}: expected shape {expected}, got {array.shape}")
    if array.dtype.kind == "f" and not all_finite(array):
        bad = np.argwhere(~np.isfinite(array))
        where = tuple(int(i) for i in bad[0]) if array.ndim else ()
        raise ValueError(
            f"{name}: must be finite, found {array[where] if array.ndim else array} at index "
            f"{where} ({len(bad)} non-finite value(s) in all)"
        )
    return array


def index_array(name: str, value, upper: int, length: int | None = None, unknown: int | None = None) -> np.ndarray:
    """An int array of indices in ``0..upper-1`` (or equal to ``unknown``, e.g. -1, where that is allowed)."""
    array = np.asarray(value)
    if array.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array of indices, got shape {array.shape}")
    if array.size and array.dtype.kind not in "iu":
        if array.dtype.kind == "f" and np.all(np.isfinite(array)) and np.all(array == np.round(array)):
            array = array.astype(np.int64)
        else:
            raise TypeError(f"{name}: expected integer indices, got dtype {array.dtype}")
    array = array.astype(np.int64)
    if length is not None and array.shape[0] != length:
        raise ValueError(f"{name}: expected {length} entries, got {array.shape[0]}")
    if array.size and (array.min() < 0 or array.max() >= upper):
        bad = (array < 0) | (array >= upper)
        if unknown is not None:
            bad &= array != unknown
        if bad.any():
            also = f" or {unknown} (unknown)" if unknown is not None else ""
            expected = f"0..{upper - 1}" if upper else "no index (the number of landmarks is not known)"
            raise ValueError(f"{name}: index {int(array[bad][0])} is out of range, expected {expected}{also}")
    return array


def positive_scalar(name: str, value, allow_zero: bool = False) -> float:
    """A finite float that is > 0 (or >= 0 with ``allow_zero``)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name}: must be finite, got {number}")
    if number < 0 or (number == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}: must be {bound}, got {number}")
    return number


def positive_int(name: str, value, minimum: int = 1) -> int:
    """An int >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name}: expected an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


def covariance(name: str, value, dim: int) -> np.ndarray:
    """A symmetric positive-definite ``dim x dim`` covariance matrix.

    A vector of ``dim`` standard deviations is not accepted silently: the caller
    writes ``np.diag(std**2)`` so that it is clear what is meant.
    """
    matrix = finite_array(name, value, shape=(dim, dim))
    if not np.allclose(matrix, matrix.T, rtol=1e-10, atol=1e-14):
        raise ValueError(f"{name}: covariance must be symmetric, got\n{matrix}")
    eigenvalues = np.linalg.eigvalsh(matrix)
    if eigenvalues.min() <= 0:
        raise ValueError(
            f"{name}: covariance must be positive definite (smallest eigenvalue "
            f"{eigenvalues.min():.3g}); noise variances must be > 0"
        )
    return matrix


def choice(name: str, value, options) -> str:
    """One of ``options``."""
    if value not in options:
        raise ValueError(f"{name}: unknown value {value!r}, expected one of {sorted(options)}")
    return value


# --- seeds and step numbers -----------------------------------------------------------------------

def seed(name: str, value) -> int:
    """A non-negative integer seed (``True`` is not a seed)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name}: expected a non-negative integer, got {value!r}")
    return int(value)


def steps(name: str, value) -> tuple:
    """Step numbers (non-negative, or negative counting from the end) as a sorted tuple of distinct ints.

    Resolve them against a dataset's length with :func:`resolve_steps`.
    """
    if value is None:
        return ()
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        value = [value]
    try:
        items = list(value)
    except TypeError:
        raise TypeError(f"{name}: expected step numbers, got {value!r}") from None
    for item in items:
        if isinstance(item, bool) or not isinstance(item, (int, np.integer)):
            raise TypeError(f"{name}: expected integer steps, got {item!r}")
    return tuple(sorted({int(item) for item in items}))


def resolve_steps(name: str, values: tuple, n_steps: int) -> tuple:
    """``values`` (from :func:`steps`) as indices 0..T-1 of a run of ``n_steps`` steps."""
    resolved = set()
    for step in values:
        if not -n_steps <= step < n_steps:
            raise ValueError(f"{name}: step {step} is outside this dataset's 0..{n_steps - 1} "
                             f"(negative steps count from the end)")
        resolved.add(step % n_steps)
    return tuple(sorted(resolved))
