r"""The pieces of the fixed-lag smoother: Gaussian factors on a window, the prior's two forms, the results.

A factor with whitened residual :math:`r(x)` and Jacobian :math:`J` adds, linearised at
:math:`x`, the quadratic :math:`\tfrac12\lVert r + J\delta\rVert^2`, that is
:math:`J^\top J` to the information and :math:`J^\top r` to the gradient of the window's cost
:math:`c + g^\top\delta + \tfrac12\delta^\top H\delta`. Each factor touches a few variables
(a motion factor two poses, a measurement a pose and a landmark), so :func:`sum_blocks` adds
small blocks into the dense window matrix (at the flat positions :func:`block_indices` gives).

Marginalising variables :math:`a` out of that quadratic (integrating them out of the Gaussian
it defines) leaves, on the rest :math:`b`,

.. math::

    H' = H_{bb} - H_{ba} H_{aa}^{-1} H_{ab}, \qquad g' = g_b - H_{ba} H_{aa}^{-1} g_a

(:func:`schur_complement`): the information of the marginal, dense on every variable that
shared a factor with :math:`a` (the fill-in). The smoother keeps the same Gaussian in moment
form, :math:`N(\mu, P)` with :math:`P = H'^{-1}`: multiplying a linearised factor into it is a
Kalman update (:func:`condition`), and integrating a variable out is dropping its rows.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg
from scipy.linalg import lapack

from ...linalg.symmetric import subtract_gram


def block_indices(columns, n):
    """Flat positions in an (n, n) matrix of the (c, c) blocks of factors at ``columns`` (k, c): (k c c,)."""
    return (columns[:, :, None] * n + columns[:, None, :]).ravel()


def sum_blocks(n, index, blocks):
    """The (n, n) matrix with the flattened ``blocks`` (a list of arrays) added at the flat positions ``index``."""
    return np.bincount(index, np.concatenate(blocks), minlength=n * n).reshape(n, n)


def cholesky(matrix, overwrite=False):
    """The lower Cholesky factor of a symmetric positive definite ``matrix`` (LAPACK's dpotrf, its lower triangle;
    the upper one is zero). ``overwrite``: factor a Fortran-ordered ``matrix`` in place.

    Raises :class:`scipy.linalg.LinAlgError` when it is not positive definite.
    """
    factor, status = lapack.dpotrf(matrix, lower=True, clean=True, overwrite_a=overwrite)
    if status != 0:
        raise linalg.LinAlgError(f"the matrix is not positive definite (leading minor {status})")
    return factor


def cholesky_solve(factor, rhs):
    """:math:`A^{-1} b` from the lower Cholesky ``factor`` of :math:`A` (LAPACK's dpotrs)."""
    solution, _ = lapack.dpotrs(factor, rhs, lower=True)
    return solution


def spd_inverse(matrix):
    """The inverse of a symmetric positive definite ``matrix``, from its Cholesky factor (LAPACK's dpotri)."""
    inverse, status = lapack.dpotri(cholesky(matrix), lower=True)
    if status != 0:
        raise linalg.LinAlgError("the matrix is singular")
    full = inverse + inverse.T  # dpotri fills the lower triangle; the factor's upper one is zero
    full.flat[::len(full) + 1] *= 0.5
    return full


def condition(mean, cov, index, jacobian, innovation) -> None:
    r"""Multiply a linear-Gaussian factor on ``x[index]`` into :math:`N(\text{mean}, \text{cov})`, in place.

    The factor :math:`\tfrac12\lVert J x_I - b\rVert^2` is a measurement :math:`b = J x_I + v`,
    :math:`v \sim N(0, I)`, with ``innovation`` :math:`y = b - J\mu_I`; the Kalman update

    .. math::

        U = P_{:,I} J^\top, \quad S = J U_I + I = L L^\top, \quad V = U L^{-\top}, \qquad
        \mu \leftarrow \mu + V L^{-1} y, \quad P \leftarrow P - V V^\top

    is the exact product (:math:`O(n^2 m)` for m rows of :math:`J`, the EKF's update). ``index``
    may repeat a variable (its columns of :math:`J` add up).
    """
    u = cov[:, index] @ jacobian.T
    inverse_lower, _ = lapack.dtrtri(cholesky(jacobian @ u[index] + np.eye(len(jacobian))), lower=True)
    v = u @ inverse_lower.T
    mean += v @ (inverse_lower @ innovation)
    if cov.flags.f_contiguous:  # in place, one triangle, mirrored: exactly symmetric
        subtract_gram(cov, v)
    else:
        cov -= v @ v.T


def schur_complement(information, gradient, eliminate):
    r"""Marginalise the variables ``eliminate`` (indices) out of :math:`(H, g)`: ``(H', g', keep)``.

    :math:`H' = H_{bb} - H_{ba} H_{aa}^{-1} H_{ab}` and :math:`g' = g_b - H_{ba} H_{aa}^{-1} g_a`,
    with ``keep`` the indices :math:`b` of the other variables, in order. :math:`H_{aa}` must be
    positive definite (the variables are determined by the factors that touch them).
    """
    information = np.asarray(information, dtype=float)
    n = information.shape[0]
    eliminate = np.asarray(eliminate, dtype=int)
    keep = np.setdiff1d(np.arange(n), eliminate)
    h_aa = information[np.ix_(eliminate, eliminate)]
    h_ba = information[np.ix_(keep, eliminate)]
    factor = linalg.cho_factor(h_aa)
    solved = linalg.cho_solve(factor, np.column_stack([h_ba.T, gradient[eliminate]]))
    reduced = information[np.ix_(keep, keep)] - h_ba @ solved[:, :-1]
    return 0.5 * (reduced + reduced.T), gradient[keep] - h_ba @ solved[:, -1], keep


@dataclass(frozen=True, eq=False)
class WindowGaussian:
    r"""The Gaussian over one window of the fixed-lag smoother, :math:`N(\text{mean}, \text{information}^{-1})`.

    ``steps`` (n_p,): the poses in the window, oldest first; ``landmark_ids`` (n_l,): every
    landmark seen so far, in the order they were first seen; ``mean``: the window vector, poses
    (3 each) then landmarks (2 each); ``information``: the dense information matrix there (the
    marginalisation prior plus every factor in the window, linearised at the mean).
    """

    steps: np.ndarray
    landmark_ids: np.ndarray
    mean: np.ndarray
    information: np.ndarray

    @property
    def poses(self) -> np.ndarray:
        return self.mean[: 3 * len(self.steps)].reshape(-1, 3)

    @property
    def landmarks(self) -> np.ndarray:
        return self.mean[3 * len(self.steps):].reshape(-1, 2)

    def covariance(self) -> np.ndarray:
        """The dense joint covariance of the window."""
        return linalg.cho_solve(linalg.cho_factor(self.information), np.eye(len(self.mean)))

    def pose_index(self, step: int) -> np.ndarray:
        """Indices of pose ``step`` in the window vector (a step outside the window is an error)."""
        where = np.flatnonzero(self.steps == step)
        if not len(where):
            raise ValueError(f"step: {step} is not in this window (steps {self.steps[0]}..{self.steps[-1]})")
        return 3 * where[0] + np.arange(3)

    def landmark_index(self, landmark: int) -> np.ndarray:
        """Indices of ``landmark`` in the window vector (an unseen landmark is an error)."""
        where = np.flatnonzero(self.landmark_ids == landmark)
        if not len(where):
            raise ValueError(f"landmark: {landmark} has not been seen by this window")
        return 3 * len(self.steps) + 2 * where[0] + np.arange(2)


@dataclass(frozen=True, eq=False)
class FixedLagPosterior:
    """What a :class:`~slamedu.estimators.smoothers.fixed_lag.FixedLagSmoother` knows beyond its online estimate.

    ``lag``: L. ``lagged_poses`` (T, 3), ``lagged_pose_covs`` (T, 3, 3): pose t given the data up
    to step min(t + L, T - 1), the classic fixed-lag smoothed estimate (the poses that left the
    window, at the moment they left, and the final window's poses). ``final``: the
    :class:`WindowGaussian` of the last window, at the end of the run (its poses and every
    landmark given all the data; for L >= T - 1 it is the whole path).
    """

    lag: int
    lagged_poses: np.ndarray
    lagged_pose_covs: np.ndarray
    final: WindowGaussian
