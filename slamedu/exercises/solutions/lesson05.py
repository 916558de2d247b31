"""Worked solutions of lesson 5's exercises (shown by `slamedu.exercises.solution(5, name)`)."""
import math

import numpy as np


def diagonal_entropy(log_std):
    return float(np.sum(0.5 * (1.0 + math.log(2 * math.pi)) + np.asarray(log_std)))


def reparameterised_sample(mean, log_std, eps):
    return mean + np.exp(log_std) * eps


def mean_field_variance(precision):
    return 1.0 / np.diag(precision)
