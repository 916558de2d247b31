"""Small geometric helpers shared by the models, the estimators and the plots.

Every function here works on Python floats, numpy arrays and torch tensors alike,
so that the numpy estimators and the torch smoother evaluate the same formulas.
"""
from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def is_torch(x) -> bool:
    """True when ``x`` is a torch tensor (checked without importing torch)."""
    return type(x).__module__.startswith("torch")


def array_namespace(*xs):
    """The module (numpy or torch) whose functions apply to ``xs``.

    torch is returned as soon as one argument is a tensor; numpy otherwise.
    torch is never imported here: if a tensor was passed, it is already loaded.
    """
    for x in xs:
        if is_torch(x):
            import torch

            return torch
    return np


def wrap_angle(angle):
    """Wrap angles to the half-open interval [-pi, pi).

    Works for floats, numpy arrays and torch tensors (gradients pass through:
    the derivative of a wrapped angle is 1 almost everywhere).

    ``(a + pi) mod 2 pi - pi`` can round up to exactly ``+pi`` when ``a`` is a
    hair below an odd multiple of pi; those values are folded back to ``-pi``
    so that the interval really is half-open.
    """
    if is_torch(angle):
        import torch

        wrapped = torch.remainder(angle + math.pi, TWO_PI) - math.pi
        return torch.where(wrapped >= math.pi, wrapped - TWO_PI, wrapped)
    if isinstance(angle, (float, int, np.floating, np.integer)):
        wrapped = math.fmod(float(angle) + math.pi, TWO_PI)
        if wrapped < 0.0:
            wrapped += TWO_PI
        wrapped -= math.pi
        return -math.pi if wrapped >= math.pi else wrapped
    angle = np.asarray(angle, dtype=float)
    if angle.ndim == 0:
        wrapped = np.remainder(angle + math.pi, TWO_PI) - math.pi
        return np.where(wrapped >= math.pi, wrapped - TWO_PI, wrapped)
    wrapped = np.remainder(angle + math.pi, TWO_PI)
    wrapped -= math.pi
    high = wrapped >= math.pi
    if high.any():
        wrapped[high] -= TWO_PI
    return wrapped


def circular_mean(angles, weights=None, axis=-1):
    """Weighted mean of angles, taken on the circle (via the mean unit vector).

    The arithmetic mean of +3.1 and -3.1 rad is 0, pointing the wrong way; the
    circular mean is pi, which is what a particle filter's heading estimate needs.
    """
    angles = np.asarray(angles, dtype=float)
    if weights is None:
        weights = np.ones_like(angles)
    weights = np.asarray(weights, dtype=float)
    s = np.sum(weights * np.sin(angles), axis=axis)
    c = np.sum(weights * np.cos(angles), axis=axis)
    return wrap_angle(np.arctan2(s, c))
