"""Worked solutions of lesson 9's exercises (shown by `slamedu.exercises.solution(9, name)`)."""
import numpy as np


def marginal_information(information, keep):
    eliminate = np.setdiff1d(np.arange(len(information)), keep)
    h_aa = information[np.ix_(eliminate, eliminate)]
    h_ba = information[np.ix_(keep, eliminate)]
    return information[np.ix_(keep, keep)] - h_ba @ np.linalg.inv(h_aa) @ h_ba.T


def predicted_flattening_lag(data, lags):
    """How long a landmark stays in view (the median run of consecutive steps that see it), on the grid."""
    lengths = []
    for j in range(data.n_landmarks):
        steps = np.unique(data.obs_step[data.obs_landmark == j])
        if len(steps):
            runs = np.split(steps, np.flatnonzero(np.diff(steps) > 1) + 1)
            lengths += [run[-1] - run[0] + 1 for run in runs]
    lags = np.asarray(lags)
    return int(lags[np.argmin(np.abs(lags - np.median(lengths)))])
