r"""How good is an estimate? Errors against the truth, and whether the reported
uncertainty is honest (NEES against its chi-square band).

The normalised estimation error squared of a pose is
:math:`\epsilon_t = e_t^\top P_t^{-1} e_t` with :math:`e_t = \hat s_t - s_t`
(heading wrapped). If the estimator is consistent, :math:`\epsilon_t \sim \chi^2_3`,
so its mean is 3; the average of N independent runs, times N, is
:math:`\chi^2_{3N}`, which gives the band a consistent filter stays inside.
"""
from __future__ import annotations

import numpy as np
from scipy import special

from .data import Dataset, Estimate
from .geometry import wrap_angle


def _require_truth(data: Dataset):
    if not data.has_truth:
        raise ValueError("data: metrics need true_poses and true_landmarks; this dataset has no ground truth")


def _check_sizes(est: Estimate, data: Dataset):
    _require_truth(data)
    if est.n_steps != data.n_steps or est.n_landmarks != data.n_landmarks:
        raise ValueError(
            f"est: estimate has T={est.n_steps}, M={est.n_landmarks} but the dataset has "
            f"T={data.n_steps}, M={data.n_landmarks}"
        )


def pose_errors(est: Estimate, data: Dataset) -> np.ndarray:
    """(T, 3) estimate minus truth, heading wrapped."""
    _check_sizes(est, data)
    error = est.poses - data.true_poses
    error[:, 2] = wrap_angle(error[:, 2])
    return error


def position_errors(est: Estimate, data: Dataset) -> np.ndarray:
    """(T,) Euclidean distance between estimated and true position, metres."""
    return np.linalg.norm(pose_errors(est, data)[:, :2], axis=1)


def landmark_errors(est: Estimate, data: Dataset) -> np.ndarray:
    """(M,) distance between estimated and true landmark; NaN for landmarks never observed."""
    _check_sizes(est, data)
    errors = np.linalg.norm(est.landmarks - data.true_landmarks, axis=1)
    return np.where(data.landmark_observed, errors, np.nan)


def pose_nees(est: Estimate, data: Dataset) -> np.ndarray:
    """(T,) NEES of each pose: 3 degrees of freedom."""
    error = pose_errors(est, data)
    return np.einsum("ti,ti->t", error, np.linalg.solve(est.pose_covs, error[..., None])[..., 0])


def landmark_nees(est: Estimate, data: Dataset) -> np.ndarray:
    """(M,) NEES of each observed landmark (2 degrees of freedom); NaN for unobserved ones."""
    _check_sizes(est, data)
    error = est.landmarks - data.true_landmarks
    nees = np.einsum("mi,mi->m", error, np.linalg.solve(est.landmark_covs, error[..., None])[..., 0])
    return np.where(data.landmark_observed, nees, np.nan)


def align_rigid(estimated, reference):
    r"""The rotation and translation that best map ``estimated`` (N, 2) points onto ``reference`` (N, 2).

    Least squares over all points (Horn 1987; Umeyama 1991 without scale): with the centroids
    :math:`\bar p, \bar q` and the SVD :math:`U \Sigma V^\top` of
    :math:`\sum_i (q_i - \bar q)(p_i - \bar p)^\top`, the rotation is
    :math:`R = U\,\mathrm{diag}(1, \det UV^\top)\,V^\top` (a proper rotation, never a
    reflection) and the translation :math:`\bar q - R \bar p`. Returns ``(R (2, 2), t (2,))``:
    ``estimated @ R.T + t`` is the aligned trajectory.
    """
    p = np.asarray(estimated, dtype=float)
    q = np.asarray(reference, dtype=float)
    if p.shape != q.shape or p.ndim != 2 or p.shape[1] != 2 or len(p) == 0:
        raise ValueError(f"estimated, reference: expected two (N, 2) arrays, got {p.shape} and {q.shape}")
    p_mean, q_mean = p.mean(axis=0), q.mean(axis=0)
    u, _, vt = np.linalg.svd((q - q_mean).T @ (p - p_mean))
    rotation = u @ np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0]) @ vt
    return rotation, q_mean - rotation @ p_mean


def ate(est: Estimate, data: Dataset) -> float:
    """Absolute trajectory error (m): position RMSE after the best rigid alignment of the whole path.

    The estimate's positions are rotated and translated (:func:`align_rigid`, no scale) onto the
    true ones before the RMSE, so an error that is one rigid motion of the whole run (where the
    map's frame is anchored) does not count; the usual metric for recorded runs (Sturm et al.,
    2012). ``pose_rmse`` is the same RMSE without the alignment, so ``ate <= pose_rmse``.
    """
    _check_sizes(est, data)
    rotation, translation = align_rigid(est.poses[:, :2], data.true_poses[:, :2])
    aligned = est.poses[:, :2] @ rotation.T + translation
    return rmse(np.linalg.norm(aligned - data.true_poses[:, :2], axis=1))


def chi2_band(dof: int, n_runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the average of ``n_runs`` independent NEES values of ``dof`` dimensions."""
    alpha = 1.0 - confidence
    total = dof * n_runs
    # chi2.ppf(q, k) is 2 gammaincinv(k / 2, q): the same numbers without scipy.stats (40-80 MB resident)
    lo, hi = special.gammaincinv(total / 2, alpha / 2), special.gammaincinv(total / 2, 1 - alpha / 2)
    return (2 * lo / n_runs, 2 * hi / n_runs)


def rmse(values) -> float:
    """Root mean square of the finite entries."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values**2))) if values.size else float("nan")


def summary(est: Estimate, data: Dataset) -> dict:
    """One row of the comparison table.

    ``pose_rmse`` (m) and ``heading_rmse`` (rad) over all steps; ``ate`` (m) the position RMSE
    after the best rigid alignment of the whole trajectory (:func:`ate`); ``landmark_rmse``
    (m) over observed landmarks; ``nees`` the mean pose NEES (3 if honest) and
    ``nees_in_band`` the fraction of steps whose NEES lies in the single-run
    95% chi-square band; ``landmark_nees`` the mean over observed landmarks.
    """
    nees = pose_nees(est, data)
    lo, hi = chi2_band(3)
    return {
        "method": est.method,
        "kind": est.kind,
        "pose_rmse": rmse(position_errors(est, data)),
        "heading_rmse": rmse(pose_errors(est, data)[:, 2]),
        "ate": ate(est, data),
        "landmark_rmse": rmse(landmark_errors(est, data)),
        "nees": float(np.mean(nees)),
        "nees_in_band": float(np.mean((nees >= lo) & (nees <= hi))),
        "landmark_nees": float(np.nanmean(landmark_nees(est, data))),
        "runtime_s": est.runtime_s,
    }


def dead_reckoning_summary(data: Dataset) -> dict:
    """Errors of the dead-reckoning path, the baseline every estimator must beat."""
    _require_truth(data)
    error = data.dead_reckoning - data.true_poses
    rotation, translation = align_rigid(data.dead_reckoning[:, :2], data.true_poses[:, :2])
    aligned = data.dead_reckoning[:, :2] @ rotation.T + translation
    return {
        "method": "dead reckoning",
        "pose_rmse": rmse(np.linalg.norm(error[:, :2], axis=1)),
        "ate": rmse(np.linalg.norm(aligned - data.true_poses[:, :2], axis=1)),
        "heading_rmse": rmse(wrap_angle(error[:, 2])),
    }


#: (key, title, width, number format) of each column of the comparison table.
_COLUMNS = (("label", "method", -26, ""), ("kind", "kind", -9, ""), ("pose_rmse", "pose [m]", 9, ".3f"),
            ("ate", "ATE [m]", 8, ".3f"), ("heading_rmse", "head [rad]", 10, ".4f"), ("landmark_rmse", "map [m]", 9, ".3f"),
            ("nees", "NEES (3)", 10, ".4g"), ("runtime_s", "time [s]", 10, ".3f"))


def format_table(rows) -> str:
    """A plain-text table of ``summary`` rows; missing entries stay blank. The method column shows each
    row's ``label`` (what the estimate is, the name figures use too), else its ``method``."""
    def cell(text, width):
        return f"{text:<{-width}}" if width < 0 else f"{text:>{width}}"

    header = "  ".join(cell(title, width) for _, title, width, _ in _COLUMNS)
    lines = [header, "-" * len(header)]
    for row in rows:
        row = {"label": row.get("method", ""), **row}
        lines.append("  ".join(cell(format(row[key], spec) if key in row else "", width)
                               for key, _, width, spec in _COLUMNS))
    return "\n".join(lines)
