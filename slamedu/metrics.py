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
from scipy import stats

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


def chi2_band(dof: int, n_runs: int = 1, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the average of ``n_runs`` independent NEES values of ``dof`` dimensions."""
    alpha = 1.0 - confidence
    total = dof * n_runs
    return (stats.chi2.ppf(alpha / 2, total) / n_runs, stats.chi2.ppf(1 - alpha / 2, total) / n_runs)


def rmse(values) -> float:
    """Root mean square of the finite entries."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values**2))) if values.size else float("nan")


def summary(est: Estimate, data: Dataset) -> dict:
    """One row of the comparison table.

    ``pose_rmse`` (m) and ``heading_rmse`` (rad) over all steps; ``landmark_rmse``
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
    return {
        "method": "dead reckoning",
        "pose_rmse": rmse(np.linalg.norm(error[:, :2], axis=1)),
        "heading_rmse": rmse(wrap_angle(error[:, 2])),
    }


#: (key, title, width, number format) of each column of the comparison table.
_COLUMNS = (("method", "method", -24, ""), ("kind", "kind", -9, ""), ("pose_rmse", "pose [m]", 9, ".3f"),
            ("heading_rmse", "head [rad]", 10, ".4f"), ("landmark_rmse", "map [m]", 9, ".3f"),
            ("nees", "NEES (3)", 10, ".4g"), ("runtime_s", "time [s]", 10, ".3f"))


def format_table(rows) -> str:
    """A plain-text table of ``summary`` rows; missing entries stay blank."""
    def cell(text, width):
        return f"{text:<{-width}}" if width < 0 else f"{text:>{width}}"

    header = "  ".join(cell(title, width) for _, title, width, _ in _COLUMNS)
    lines = [header, "-" * len(header)]
    for row in rows:
        lines.append("  ".join(cell(format(row[key], spec) if key in row else "", width)
                               for key, _, width, spec in _COLUMNS))
    return "\n".join(lines)
