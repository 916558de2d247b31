"""Worked solutions of lesson 10's exercises (shown by `slamedu.exercises.solution(10, name)`)."""
import numpy as np
from scipy import stats


def passes_gate(innovation, S, probability=0.99):
    d2 = innovation @ np.linalg.solve(S, innovation)  # the squared Mahalanobis distance y' S^-1 y
    return bool(d2 < stats.chi2.ppf(probability, 2))  # 2 degrees of freedom: range and bearing


def can_prune(paired, decided, n_measurements, best_paired):
    # at best, every measurement still to decide is paired; a tie is kept (it may have a lower D^2)
    return paired + (n_measurements - decided) < best_paired


def cauchy_weight(e2, c):
    # the derivative of rho(s) = c^2 log(1 + s / c^2) at s = e^2: what IRLS multiplies the residual's row by
    return 1.0 / (1.0 + e2 / c**2)
