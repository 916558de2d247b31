"""Worked solutions of lesson 6's exercises (shown by `slamedu.exercises.solution(6, name)`)."""
import numpy as np
from scipy import stats


def pose_nees(estimate, cov, truth):
    error = estimate - truth
    error[2] = (error[2] + np.pi) % (2 * np.pi) - np.pi
    return float(error @ np.linalg.solve(cov, error))


def nees_band(dof, n_runs, confidence):
    alpha = 1 - confidence
    return (stats.chi2.ppf(alpha / 2, dof * n_runs) / n_runs, stats.chi2.ppf(1 - alpha / 2, dof * n_runs) / n_runs)


def rts_backward(filtered_mean, filtered_var, predicted_mean, predicted_var, q):
    means, variances = filtered_mean.copy(), filtered_var.copy()
    for t in range(len(means) - 2, -1, -1):
        gain = filtered_var[t] / predicted_var[t + 1]
        means[t] = filtered_mean[t] + gain * (means[t + 1] - predicted_mean[t + 1])
        variances[t] = filtered_var[t] + gain**2 * (variances[t + 1] - predicted_var[t + 1])
    return means, variances
