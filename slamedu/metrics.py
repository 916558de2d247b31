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
from scipy import optimize, special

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


def _check_steps(est: Estimate, data: Dataset):
    """Pose metrics need the same steps only: an estimate with a map of its own (unknown association)
    has its own number of landmarks."""
    _require_truth(data)
    if est.n_steps != data.n_steps:
        raise ValueError(f"est: estimate has T={est.n_steps} steps but the dataset has T={data.n_steps}")


def pose_errors(est: Estimate, data: Dataset) -> np.ndarray:
    """(T, 3) estimate minus truth, heading wrapped."""
    _check_steps(est, data)
    error = est.poses - data.true_poses
    error[:, 2] = wrap_angle(error[:, 2])
    return error


def position_errors(est: Estimate, data: Dataset) -> np.ndarray:
    """(T,) Euclidean distance between estimated and true position, metres."""
    return np.linalg.norm(pose_errors(est, data)[:, :2], axis=1)


def _map_on_truth(est: Estimate, data: Dataset):
    """``(landmarks (M, 2), covs (M, 2, 2), matched (M,) bool)``: the estimate's map in the true
    landmarks' order. With known association that is the map itself (matched where observed); an
    estimate with its own map (``info["association"]``) is matched by :func:`matched_landmarks`."""
    if "association" not in est.info:
        _check_sizes(est, data)
        return est.landmarks, est.landmark_covs, data.landmark_observed
    _require_truth(data)
    label = matched_landmarks(est, data)
    landmarks = np.zeros((data.n_landmarks, 2))
    covs = np.tile(np.eye(2), (data.n_landmarks, 1, 1))
    matched = np.zeros(data.n_landmarks, dtype=bool)
    mine = np.flatnonzero(label >= 0)
    landmarks[label[mine]], covs[label[mine]], matched[label[mine]] = est.landmarks[mine], est.landmark_covs[mine], True
    return landmarks, covs, matched


def landmark_errors(est: Estimate, data: Dataset) -> np.ndarray:
    """(M,) distance between estimated and true landmark; NaN for landmarks never observed (or, for an
    estimate with its own map, not matched to one of its landmarks)."""
    landmarks, _, matched = _map_on_truth(est, data)
    errors = np.linalg.norm(landmarks - data.true_landmarks, axis=1)
    return np.where(matched, errors, np.nan)


def pose_nees(est: Estimate, data: Dataset) -> np.ndarray:
    """(T,) NEES of each pose: 3 degrees of freedom."""
    error = pose_errors(est, data)
    return np.einsum("ti,ti->t", error, np.linalg.solve(est.pose_covs, error[..., None])[..., 0])


def landmark_nees(est: Estimate, data: Dataset) -> np.ndarray:
    """(M,) NEES of each observed landmark (2 degrees of freedom); NaN for unobserved (unmatched) ones."""
    landmarks, covs, matched = _map_on_truth(est, data)
    error = landmarks - data.true_landmarks
    nees = np.einsum("mi,mi->m", error, np.linalg.solve(covs, error[..., None])[..., 0])
    return np.where(matched, nees, np.nan)


def standardised_errors(est: Estimate, data: Dataset) -> np.ndarray:
    r"""Each coordinate's error in its reported standard deviations, :math:`(\hat x_i - x_i) / \sigma_i`:
    every pose's x and y (step by step), then every heading (wrapped), then the x and y of every observed
    (matched) landmark. An honest Gaussian gives standard normal values, coordinate by coordinate."""
    error = pose_errors(est, data)
    landmarks, covs, matched = _map_on_truth(est, data)
    pose_sd = np.sqrt(np.diagonal(est.pose_covs, axis1=1, axis2=2))
    values = np.concatenate([error[:, :2].ravel(), error[:, 2], (landmarks - data.true_landmarks)[matched].ravel()])
    sd = np.concatenate([pose_sd[:, :2].ravel(), pose_sd[:, 2],
                         np.sqrt(np.diagonal(covs, axis1=1, axis2=2))[matched].ravel()])
    return values / sd


def coverage(est: Estimate, data: Dataset, widths=(1.0, 1.96)) -> np.ndarray:
    """The fraction of coordinates (:func:`standardised_errors`) whose truth lies within ``width``
    reported standard deviations of the estimate, for each width: an honest Gaussian covers 68.3 % at
    1 sd, 95 % at 1.96 sd."""
    widths = np.asarray(widths, dtype=float)
    if widths.ndim != 1 or widths.size == 0 or not np.all(np.isfinite(widths)) or np.any(widths <= 0):
        raise ValueError(f"widths: positive numbers of standard deviations, got {widths.tolist()!r}")
    score = np.abs(standardised_errors(est, data))
    return np.mean(score[:, None] < widths, axis=0)


def _true_association(data: Dataset) -> np.ndarray:
    truth = data.true_association
    if truth is None:
        raise ValueError("true_obs_landmark: association metrics need the true association (a simulated "
                         "dataset, or a recorded run whose identities were withheld)")
    return truth


def _estimated_association(est: Estimate, data: Dataset) -> np.ndarray:
    association = est.info.get("association")
    if association is None:  # known association: the dataset's identities, the map in the truth's order
        return np.asarray(data.obs_landmark)
    association = np.asarray(association)
    if association.shape != (data.n_obs,):
        raise ValueError(f"est: info['association'] has shape {association.shape}, the dataset {data.n_obs} "
                         "measurements")
    return association


def matched_landmarks(est: Estimate, data: Dataset) -> np.ndarray:
    r"""(N,) the true landmark each of the estimate's N landmarks is matched to, -1 for none (spurious).

    The matching is one-to-one and shares the most measurements: with :math:`C_{ej}` the number of
    measurements the estimate gave its landmark e and the truth gives landmark j, it maximises
    :math:`\sum_e C_{e, \pi(e)}` (the Hungarian algorithm); a landmark sharing no measurement with
    its match is left unmatched. A twin (two estimated landmarks for one true) matches once.
    """
    truth, mine = _true_association(data), _estimated_association(est, data)
    both = (truth >= 0) & (mine >= 0)
    counts = np.zeros((est.n_landmarks, data.n_landmarks))
    np.add.at(counts, (mine[both], truth[both]), 1)
    rows, cols = optimize.linear_sum_assignment(counts, maximize=True)
    label = np.full(est.n_landmarks, -1)
    shared = counts[rows, cols] > 0
    label[rows[shared]] = cols[shared]
    return label


def association_scores(est: Estimate, data: Dataset) -> dict:
    r"""How right the estimate's association is, against the truth (``data.true_association``).

    A measurement is **correctly** associated when its landmark in the estimate is matched
    (:func:`matched_landmarks`) to its true landmark. ``precision`` = correct / associated (of the
    measurements the estimate gave a landmark, how many it gave the right one); ``recall`` =
    correct / measurements of real landmarks (clutter excluded: how many of them it used rightly).
    ``n_mapped``: the estimate's landmarks that took a measurement (a known-association map's slots
    never seen are not mapped); ``n_spurious``: those matched to no true landmark (clutter kept,
    twins); ``n_missed``: true landmarks measured but matched to none of the estimate's.
    """
    truth, mine = _true_association(data), _estimated_association(est, data)
    label = matched_landmarks(est, data)
    associated = mine >= 0
    correct = associated & (truth >= 0) & (label[np.where(associated, mine, 0)] == truth)
    measured = np.zeros(data.n_landmarks, dtype=bool)
    measured[truth[truth >= 0]] = True
    matched = np.zeros(data.n_landmarks, dtype=bool)
    matched[label[label >= 0]] = True
    used = np.zeros(est.n_landmarks, dtype=bool)
    used[mine[associated]] = True
    n_associated, n_real = int(associated.sum()), int((truth >= 0).sum())
    return {
        "precision": float(correct.sum() / n_associated) if n_associated else float("nan"),
        "recall": float(correct.sum() / n_real) if n_real else float("nan"),
        "n_mapped": int(used.sum()), "n_spurious": int(np.sum(used & (label < 0))),
        "n_missed": int(np.sum(measured & ~matched)),
    }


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
    _check_steps(est, data)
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
    95% chi-square band; ``landmark_nees`` the mean over observed landmarks. An estimate with its own
    map (unknown association) is matched to the truth first (:func:`matched_landmarks`), and its row
    adds :func:`association_scores` (``association_precision``, ``association_recall``, ``n_mapped``,
    ``n_spurious``, ``n_missed``).
    """
    nees = pose_nees(est, data)
    lo, hi = chi2_band(3)
    extra = {}
    if "association" in est.info:
        extra = {k if k.startswith("n_") else f"association_{k}": v for k, v in association_scores(est, data).items()}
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
        **extra,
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
#: shown only when some row has them (an estimate that associated on its own)
_ASSOCIATION_COLUMNS = (("association_precision", "precision", 9, ".3f"), ("association_recall", "recall", 7, ".3f"),
                        ("n_mapped", "mapped", 6, "d"), ("n_spurious", "spurious", 8, "d"))


def format_table(rows) -> str:
    """A plain-text table of ``summary`` rows; missing entries stay blank. The method column shows each
    row's ``label`` (what the estimate is, the name figures use too), else its ``method``. Rows of
    estimates that associated on their own add the association's precision and recall and the
    mapped and spurious landmarks (:func:`association_scores`)."""
    def cell(text, width):
        return f"{text:<{-width}}" if width < 0 else f"{text:>{width}}"

    rows = list(rows)
    columns = _COLUMNS + (_ASSOCIATION_COLUMNS if any("association_precision" in row for row in rows) else ())
    header = "  ".join(cell(title, width) for _, title, width, _ in columns)
    lines = [header, "-" * len(header)]
    for row in rows:
        row = {"label": row.get("method", ""), **row}
        lines.append("  ".join(cell(format(row[key], spec) if key in row else "", width)
                               for key, _, width, spec in columns))
    return "\n".join(lines)
