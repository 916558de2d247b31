r"""The algebra of EKF-SLAM on its block structure: prediction, a new landmark, the updates.

The state is the pose and every landmark seen so far, :math:`x = (s, m_1, \dots, m_M)`, with one
joint covariance :math:`P`. These functions update ``mean`` and a Fortran-ordered ``cov`` in place,
touching only the blocks the algebra needs: the prediction :math:`O(M)`, each update
:math:`O(M^2)`. :mod:`slamedu.estimators.filters.ekf` (the estimator: the loop over steps, gating,
results) explains the equations and uses them; so does the iterated EKF.
"""
from __future__ import annotations

import numpy as np
from ...geometry import wrap_angle
from ...linalg.symmetric import add_signed_gram, subtract_gram

POSE = slice(0, 3)


def landmark_slice(j: int) -> slice:
    """Rows of landmark ``j`` in the state: ``3 + 2j`` and ``3 + 2j + 1``."""
    return slice(3 + 2 * j, 5 + 2 * j)


def predict_covariance(cov: np.ndarray, jacobian: np.ndarray, motion_noise: np.ndarray) -> np.ndarray:
    r"""The ``O(M)`` covariance prediction, in place; returns ``cov``.

    Equal to :math:`\bar F P \bar F^\top + \bar Q` with
    :math:`\bar F = \mathrm{diag}(F, I)` and :math:`\bar Q = \mathrm{diag}(Q, 0)`,
    without forming :math:`\bar F`: the pose block becomes :math:`F P_{ss} F^\top + Q`,
    the pose-landmark rows :math:`F P_{sm}` (and the columns their transpose).
    """
    cross = jacobian @ cov[POSE, 3:]
    pose_block = jacobian @ cov[POSE, POSE] @ jacobian.T + motion_noise
    cov[POSE, POSE] = 0.5 * (pose_block + pose_block.T)
    cov[POSE, 3:] = cross
    cov[3:, POSE] = cross.T
    return cov


def add_landmark(mean, cov, j, z, sensor, obs_noise) -> None:
    """Insert landmark ``j`` seen as ``z`` into ``mean, cov`` (in place), from the inverse model."""
    pose = mean[POSE]
    rows = landmark_slice(j)
    g_pose, g_z = sensor.inverse_jacobians(pose, z)
    mean[rows] = sensor.inverse(pose, z)
    cross = g_pose @ cov[POSE, :]  # G_s P_{s,x}: zero in its own (not yet active) columns
    cov[rows, :] = cross
    cov[:, rows] = cross.T
    block = g_pose @ cov[POSE, POSE] @ g_pose.T + g_z @ obs_noise @ g_z.T
    cov[rows, rows] = 0.5 * (block + block.T)


def innovation(mean, cov, j, z, sensor, obs_noise):
    """``(y, S, P H^T)``: innovation, its covariance and the cross term, for a measurement ``z`` of active landmark ``j``."""
    rows = landmark_slice(j)
    pose, landmark = mean[POSE], mean[rows]
    predicted = sensor.h(pose, landmark)
    y = sensor.residual(z, predicted)
    h_pose, h_landmark = sensor.jacobians(pose, landmark)
    cov_ht = cov[:, POSE] @ h_pose.T + cov[:, rows] @ h_landmark.T  # P H^T, O(M): H is sparse
    s = h_pose @ cov_ht[POSE] + h_landmark @ cov_ht[rows] + obs_noise
    return y, 0.5 * (s + s.T), cov_ht


def batch_innovation(mean, cov, landmarks, zs, sensor, obs_noise):
    """``(y (k, 2), S (2k, 2k), P H^T (n, 2k), S_i (k, 2, 2))`` for measurements ``zs`` (k, 2) of active ``landmarks`` (k,).

    The stacked innovation, its joint covariance and cross term, and each measurement's own
    innovation covariance (the diagonal blocks of ``S``, for its NIS); every model evaluated
    once over the k measurements.
    """
    k = len(landmarks)
    cols = 3 + 2 * np.asarray(landmarks)[:, None] + np.arange(2)  # (k, 2)
    pose, points = mean[POSE], mean[cols]
    y = sensor.residual(zs, sensor.h(pose, points))
    h_pose, h_landmark = sensor.jacobians(pose, points)  # (k, 2, 3), (k, 2, 2)
    p_cols = cov[:, cols]  # (n, k, 2)
    cov_ht = cov[:, POSE] @ h_pose.reshape(2 * k, 3).T  # (n, 2k)
    cov_ht += np.einsum("nkc,kbc->nkb", p_cols, h_landmark).reshape(-1, 2 * k)
    lead = cov_ht.reshape(-1, k, 2)
    s = (h_pose.reshape(2 * k, 3) @ cov_ht[POSE]).reshape(k, 2, k, 2)
    s += np.einsum("ibc,iclq->iblq", h_landmark, lead[cols]) if k else 0.0
    s = s.reshape(2 * k, 2 * k) + np.kron(np.eye(k), obs_noise)
    s = 0.5 * (s + s.T)
    blocks = s.reshape(k, 2, k, 2)[np.arange(k), :, np.arange(k), :]
    return y, s, cov_ht, blocks


def batch_update(mean, cov, y, s, cov_ht) -> None:
    r"""The joint update of a batch, ``y`` (2k,), ``s`` (2k, 2k), ``cov_ht`` (n, 2k), in place.

    :math:`P \leftarrow P - WW^\top` with :math:`W = KL`, :math:`S = LL^\top`: the Joseph form
    of :func:`joseph_update` without its gain-residual terms :math:`KE^\top + EK^\top`, which for a
    gain computed as :math:`PH^\top S^{-1}` are of the order of the rounding of the product itself
    (:math:`E = PH^\top - KS` is a rounding residual). One rank-2k product instead of rank 6k:
    the batch's whole point is the cost, and this is a third of the flops. Symmetric by
    construction like :func:`joseph_update`: one triangle is computed, the other copied from it
    (:mod:`slamedu.linalg.symmetric`).
    """
    factor = np.linalg.cholesky(s)
    gain = cov_ht @ np.linalg.inv(s)
    mean += gain @ y
    mean[2] = wrap_angle(mean[2])
    subtract_gram(cov, gain @ factor)


def joseph_update(mean, cov, y, s, cov_ht) -> None:
    r"""Apply the update of one measurement, or of a stacked batch, to ``mean, cov`` in place (Joseph form).

    With :math:`K = PH^\top S^{-1}`, :math:`S = LL^\top`, :math:`W = KL` and the gain's
    rounding residual :math:`E = PH^\top - KS`, the Joseph form is exactly

    .. math:: P \leftarrow P - WW^\top - (KE^\top + EK^\top)
              = P - WW^\top - \tfrac12 (K+E)(K+E)^\top + \tfrac12 (K-E)(K-E)^\top,

    one rank-6 product :math:`X D X^\top` with :math:`X = [W, K+E, K-E]` and
    :math:`D = \mathrm{diag}(-1, -1, -\tfrac12, -\tfrac12, \tfrac12, \tfrac12)` (rank 6k for a
    batch of k measurements: ``y`` (2k,), ``s`` (2k, 2k), ``cov_ht`` (n, 2k)), computed for one
    triangle and copied onto the other, so ``P`` stays exactly symmetric on every BLAS
    (:mod:`slamedu.linalg.symmetric`). ``cov`` must be a Fortran-ordered float64 array so that
    BLAS (``beta = 1``) updates it in place.
    """
    gain = cov_ht @ np.linalg.inv(s)
    residual = cov_ht - gain @ s
    mean += gain @ y
    mean[2] = wrap_angle(mean[2])
    factors = np.hstack([gain @ np.linalg.cholesky(s), gain + residual, gain - residual])
    signs = np.repeat([-1.0, -0.5, 0.5], len(y))
    add_signed_gram(cov, factors, signs)


def sequential_updates(mean, cov, landmarks, zs, sensor, obs_noise, threshold=None):
    r"""The sequential updates of one step's measurements ``zs`` (k, 2) of active ``landmarks`` (k,),
    in place, with one covariance product at the end: ``(nis (k,), gated (k,) bool)``.

    Each measurement is linearised at the mean the previous ones left, gated on its own NIS there,
    and moves the mean at once, exactly as k updates one after another. Only the covariance is
    deferred: after i updates it is :math:`P_i = P_0 - W_i W_i^\top`, :math:`W_i = [w_1, \dots, w_i]`,
    :math:`w_l = K_l L_l` (:math:`S_l = L_l L_l^\top`), so the next cross term is
    :math:`P_i H^\top = P_0 H^\top - W_i (W_i^\top H^\top)`: :math:`O(n)` for H's five non-zero
    columns. The covariance is written once, :math:`P \leftarrow P_0 - W W^\top`, one rank-2k
    product (the form of :func:`batch_update`) instead of k rank-6 ones, exactly symmetric.
    """
    k = len(landmarks)
    nis, gated = np.zeros(k), np.zeros(k, dtype=bool)
    columns = np.empty((cov.shape[0], 2 * k), order="F")
    used = 0
    for i in range(k):
        rows = landmark_slice(int(landmarks[i]))
        pose, landmark = mean[POSE], mean[rows]
        y = sensor.residual(zs[i], sensor.h(pose, landmark))
        h_pose, h_landmark = sensor.jacobians(pose, landmark)
        cov_ht = cov[:, POSE] @ h_pose.T + cov[:, rows] @ h_landmark.T
        if used:
            w = columns[:, :used]
            cov_ht -= w @ (h_pose @ w[POSE] + h_landmark @ w[rows]).T
        s = h_pose @ cov_ht[POSE] + h_landmark @ cov_ht[rows] + obs_noise
        s = 0.5 * (s + s.T)
        nis[i] = y @ np.linalg.solve(s, y)
        if threshold is not None and nis[i] > threshold:
            gated[i] = True
            continue
        gain = cov_ht @ np.linalg.inv(s)
        mean += gain @ y
        mean[2] = wrap_angle(mean[2])
        columns[:, used:used + 2] = gain @ np.linalg.cholesky(s)
        used += 2
    if used:
        subtract_gram(cov, columns[:, :used])
    return nis, gated
