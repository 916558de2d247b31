"""Worked solutions of lesson 4's exercises (shown by `slamedu.exercises.solution(4, name)`)."""
import numpy as np


def normalise_log_weights(log_w):
    shifted = np.exp(log_w - np.max(log_w))
    weights = shifted / shifted.sum()
    return weights, 1.0 / np.sum(weights**2)


def systematic_resample(weights, u):
    n = len(weights)
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, (u + np.arange(n)) / n, side="right")


def weighted_mean_heading(headings, weights):
    angle = np.arctan2(np.sum(weights * np.sin(headings)), np.sum(weights * np.cos(headings)))
    return (angle + np.pi) % (2 * np.pi) - np.pi
